"""Degrees of freedom of a scene: Grubler's count, the rank of the constraint Jacobian, the true
mobility and the redundant constraint rows.

* Grubler's count: the bodies' velocity coordinates (planar rigid body 3, spatial rigid body 6,
  particle 2 or 3) minus the joints' constraint rows (and one row per motion).
* Redundant rows: going through the rows in scene order (joint by joint), a row is redundant when
  its distance from the span of the rows kept before it is at most ``tol`` x ||G||_2 (Gram-Schmidt
  with dropping). It is computed as a Q-less QR of the sparse G^T by Givens rotations (the core's
  ``independent_rows``, cpp/bindings/bind_linalg.cpp), whose cost follows the nonzeros of G and
  of its R factor (linear in the size for chains), not the size of G: the redundant rows are the
  last ones of each dependent set, in a closed loop rows of the joint that closes it. ||G||_2
  comes from power iteration on G^T G from a fixed start vector (deterministic).
* The rank of G = dC/dv at the assembled initial state (the MBD path's consistent start): up to
  ``SVD_LIMIT`` rows by the singular values (above ``tol`` x the largest; they are printed too),
  beyond that the number of rows the QR keeps. The true mobility is n_v - rank.
* Redundant everywhere or singular here? When G is rank deficient at the initial state, the
  analysis is repeated at a nearby assembled state (a small random motion compatible with the
  joints, from a fixed seed, then projected back onto them). Rows dependent at both states are
  redundant (Bricard's loop); rows dependent only at the initial state mark a singular
  configuration (a four-bar chain stretched flat), which removing rows would not cure.

``benchmarks/bench_dof.py`` measures the analysis on chain-N up to 10,000 bodies.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import _core
from ..model import CompiledScene, compile_scene
from . import assembly as asm
from .constraints import displace, jacobian, length_scale
from ..scenes.registry import load_scene
from ..scenes.scene import Scene

RANK_TOL = 1e-8      # singular values (QR pivots) below RANK_TOL x ||G||_2 count as zero
SVD_LIMIT = 600      # constraint rows up to which the rank comes from a dense SVD (and is printed with it)
DENSE_LIMIT = 1200   # constraint rows up to which the MBD path's dense diagnostics of G run (solvers/singular.py)
PROBE_STEP = 1e-3    # size of the nearby state's motion, x the scene's length scale
NORM_ITERATIONS = 40  # power iterations for ||G||_2


@dataclass
class DofReport:
    scene: str
    n_coordinates: int           # velocity coordinates n_v
    n_rows: int                  # constraint rows
    grubler: int                 # n_v - n_rows
    rank: int                    # rank of G at the initial state
    mobility: int                # n_v - rank
    singular_values: np.ndarray  # of G at the initial state, descending (empty above SVD_LIMIT rows)
    redundant_rows: list[int]    # rows dependent at a generic nearby state too (redundant everywhere)
    row_names: list[str]         # "joint 'j6' row 4" for every redundant row
    singular_rows: list[int] = field(default_factory=list)  # dependent only at the initial state
    generic_rank: int | None = None  # rank at the nearby state (when it was probed)
    tolerance: float = RANK_TOL
    norm: float = 0.0            # ||G||_2
    assembly: object = None      # the AssemblyReport of the initial state (when it was assembled here)

    @property
    def redundant_joints(self) -> list[str]:
        return sorted({n.split("'")[1] for n in self.row_names})

    @property
    def singular(self) -> bool:
        """The initial configuration is singular: the rank is lower there than nearby."""
        return bool(self.singular_rows)

    def describe(self) -> str:
        s = self.singular_values
        how = "SVD" if len(s) or not self.n_rows else "sparse QR"
        what = "singular values" if how == "SVD" else "QR pivots in scene order"
        lines = [f"degrees of freedom of scene {self.scene!r}:",
                 f"  Grubler count      {self.grubler} = {self.n_coordinates} velocity coordinates - "
                 f"{self.n_rows} constraint rows",
                 f"  rank of G ({how})    {self.rank} of {self.n_rows} rows at the assembled initial state "
                 f"({what} > {self.tolerance:g} x {self.norm:.4g})",
                 f"  true mobility      {self.mobility} = {self.n_coordinates} - {self.rank}"]
        if len(s) and self.rank < len(s):
            lines.append(f"  singular values    smallest kept {s[self.rank - 1]:.3g}, largest dropped {s[self.rank]:.3g}"
                         if self.rank else f"  singular values    largest {s[0]:.3g}")
        if self.redundant_rows:
            lines.append(f"  redundant rows     {len(self.redundant_rows)}: " + _names(self.row_names))
            lines.append("  (dependent on the rows before them in every nearby configuration: the MBD path "
                         "removes them and reports the reactions of joints " + _names(self.redundant_joints, repr)
                         + " as one admissible distribution, not unique)")
        else:
            lines.append("  redundant rows     none")
        if self.singular_rows:
            lines.append(f"  singular here      {len(self.singular_rows)} rows depend on the others only at "
                         f"this configuration (rank {self.rank} here, {self.generic_rank} nearby): a singular "
                         "configuration, where the mobility jumps")
        return "\n".join(lines)


def _names(items, fmt=str, limit: int = 20) -> str:
    shown = ", ".join(fmt(x) for x in items[:limit])
    return shown + (f" and {len(items) - limit} more" if len(items) > limit else "")


def _csr(G):
    import scipy.sparse as sp

    return G if sp.issparse(G) else sp.csr_matrix(np.asarray(G, float))


def norm2(G) -> float:
    """||G||_2 by power iteration on G^T G (NORM_ITERATIONS steps from a fixed random start: a
    lower bound within a few per cent, enough for a relative rank threshold)."""
    G = _csr(G)
    if G.shape[0] == 0 or G.nnz == 0:
        return 0.0
    x = np.random.default_rng(12345).standard_normal(G.shape[1])
    x /= np.linalg.norm(x)
    lam = 0.0
    for _ in range(NORM_ITERATIONS):
        y = G.T @ (G @ x)
        lam = float(np.linalg.norm(y))
        if lam == 0.0:
            return float(np.sqrt(np.max(np.asarray(G.multiply(G).sum(axis=1)))))
        x = y / lam
    return float(np.sqrt(lam))


def independent_rows(G, tol: float = RANK_TOL, norm: float | None = None) -> tuple[list[int], list[int]]:
    """Rows of G kept and dropped in order: a row is dropped when its distance from the span of
    the rows kept before it is at most tol x ||G||_2 (sparse QR of G^T, module docstring)."""
    G = _csr(G)
    nc = G.shape[0]
    if nc == 0:
        return [], []
    norm = norm2(G) if norm is None else norm
    Gc = G.tocsc()
    dep, _ = _core.independent_rows(Gc.indptr.astype(np.int32), Gc.indices.astype(np.int32), Gc.data,
                                    nc, Gc.shape[1], tol * max(norm, 1e-300))
    return np.flatnonzero(~dep).tolist(), np.flatnonzero(dep).tolist()


def _rank(G, tol: float, norm: float) -> tuple[int, np.ndarray, list[int]]:
    """(rank, singular values (dense SVD up to SVD_LIMIT rows, else empty), dropped rows)."""
    _, dropped = independent_rows(G, tol, norm)
    if G.shape[0] == 0:
        return 0, np.zeros(0), dropped
    if G.shape[0] <= SVD_LIMIT:
        s = np.linalg.svd(_csr(G).toarray(), compute_uv=False)
        return (int(np.sum(s > tol * s[0])) if s[0] > 0 else 0), s, dropped
    return G.shape[0] - len(dropped), np.zeros(0), dropped


def _nearby_state(sys, cs: CompiledScene, q: np.ndarray, rng) -> np.ndarray:
    """A small random motion compatible with the joints from q, projected back onto them."""
    v = rng.normal(size=sys.nv)
    _, v, _ = asm.project(sys, cs, 0.0, q, v)  # q is assembled: only v moves, onto G v = 0
    nv = float(np.linalg.norm(v))
    if nv == 0:
        return q
    dq = v / nv * PROBE_STEP * length_scale(cs)
    q1, _, _ = asm.project(sys, cs, 0.0, displace(cs, q, dq), np.zeros(sys.nv))
    return q1


def analyse(scene: Scene | CompiledScene | str, *, tol: float = RANK_TOL, q=None, seed: int = 0,
            assembly: str = "raise", progress: Callable[[str, float], None] | None = None) -> DofReport:
    """Grubler's count, rank, mobility and redundant rows of a scene at its assembled initial state
    (assembled as the solvers do, ``assembly`` as their option; the report's ``.assembly`` says what
    moved) or at coordinates ``q``. ``progress(stage, fraction)`` is called as the stages go."""
    def step(stage: str, fraction: float) -> None:
        if progress:
            progress(stage, fraction)

    cs = scene if isinstance(scene, CompiledScene) else compile_scene(load_scene(scene))
    sys = _core.DaeSystem(cs.model)
    rep_asm = None
    if q is None:
        step("assembling the initial state", 0.0)
        q, _, rep_asm = asm.assemble(sys, cs, 0.0, mode=assembly)
    q = np.asarray(q, float)
    step("rank of the constraint Jacobian", 0.25)
    G = jacobian(sys, q)
    norm = norm2(G)
    rank, s, dropped_here = _rank(G, tol, norm)
    report = DofReport(cs.scene.name, sys.nv, sys.nc, sys.nv - sys.nc, rank, sys.nv - rank, s, [], [],
                       tolerance=tol, norm=float(s[0]) if len(s) else norm, assembly=rep_asm)
    if rank == sys.nc:
        step("done", 1.0)
        return report
    step("a nearby assembled state", 0.5)
    q1 = _nearby_state(sys, cs, q, np.random.default_rng(seed))
    step("rank at the nearby state", 0.75)
    G1 = jacobian(sys, q1)
    report.generic_rank, _, dropped_near = _rank(G1, tol, norm2(G1))
    redundant = dropped_near if report.generic_rank < sys.nc else []
    report.redundant_rows = list(redundant)
    report.row_names = [cs.row_name(r) for r in redundant]
    report.singular_rows = [r for r in dropped_here if r not in set(redundant)] \
        if report.generic_rank > rank else []
    step("done", 1.0)
    return report


def clearly_full_rank(G, tol: float = 1e-10) -> bool:
    """A cheap sufficient test that G has full row rank: a sparse LU of G G^T with diagonal pivots
    (a Cholesky in effect) whose pivots all exceed tol x the largest diagonal entry (an exactly
    dependent row leaves a pivot of order 1e-16 of it). False means "look closer" (analyse()
    decides), not "rank deficient"."""
    import scipy.sparse.linalg as spla

    if G.shape[0] == 0:
        return True
    Gs = _csr(G)
    A = (Gs @ Gs.T).tocsc()
    scale = float(A.diagonal().max())
    if not scale > 0:
        return False
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return False
    piv = np.abs(lu.U.diagonal())
    return bool(np.all(np.isfinite(piv)) and piv.min() > tol * scale)
