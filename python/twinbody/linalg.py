"""Numerical helpers shared by the analyses.

Start vectors. ARPACK (scipy's eigsh, eigs, svds) starts from a random vector when none is given,
drawn from a generator whose state persists from call to call: two identical calls in one process
then differ in the last digits (chain-300's critical step moved by 1e-15 relative, its positions
by 3e-13 m), although two fresh processes agree. Every iterative eigen- or singular-value solver
in the package starts from :func:`start_vector` instead, so that results depend only on the scene
and the options.
"""
from __future__ import annotations

import numpy as np

START_SEED = 20240523  # any fixed seed; RandomState's stream is frozen (NEP 19)


def start_vector(n: int) -> np.ndarray:
    """The fixed start vector of length n for ARPACK and other Krylov solvers: pseudo-random
    entries in [-1, 1) (not a structured vector such as ones, which a symmetric scene's
    antisymmetric modes are orthogonal to), the same on every call and in every process."""
    return np.random.RandomState(START_SEED).uniform(-1.0, 1.0, int(n))
