"""Checks shared by several test files: the IDA Jacobian against central finite differences of
the residual (dense and sparse), and the FE inner loop's allocation count (tools/check_fe_noalloc.py)."""
from __future__ import annotations

import importlib.util
import io
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np

from twinbody import _core

# Two code paths that do the same arithmetic (the dense and the sparse Jacobian, the FE path's fast
# and generic joint loops, a law in Python and in C++) are bit-identical in the default build,
# which forbids fused multiply-adds (CMakeLists.txt, -ffp-contract=off). A build that allows them
# (CI's second pass) may fuse a product into a sum in one path and not in the other: then they agree
# to a few roundings of the magnitudes involved, not to the bit.
CONTRACTED = bool(_core.build_info["fp_contract"])
ROUNDINGS = 64  # a few roundings of each of the terms summed: 64 eps of the scale (1.4e-14 relative)


def assert_same_arithmetic(a, b, scale=None):
    """a == b bit for bit in the default build; within ROUNDINGS eps of ``scale`` (default: the
    largest magnitude in a and b, per row for 2-D arrays) where FMA contraction is allowed."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if not CONTRACTED:
        assert np.array_equal(a, b, equal_nan=True), np.max(np.abs(a - b))
        return
    if scale is None:
        m = np.maximum(np.abs(a), np.abs(b))
        scale = np.max(m, axis=-1, keepdims=True) if a.ndim > 1 else np.max(m, initial=0.0)
    tol = ROUNDINGS * np.finfo(float).eps * np.asarray(scale)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    d = np.abs(np.nan_to_num(a) - np.nan_to_num(b))
    assert np.all(d <= tol), np.max(d - tol)


def joint_fields(dim: int, jtype: str, axis, key: str = "axis") -> dict:
    """The keys a joint type takes besides its points, as the core's joint list declares them
    (scene.JOINT_FIELDS), for a joint with axis ``axis`` (``key`` "axis": the world frame at t = 0;
    "axis1": body1's frame, then body1 must start unrotated where axis2 is needed): axis2 where the
    type needs one, a unit vector perpendicular to the axis. Distances take their default length."""
    from twinbody.scene import JOINT_FIELDS

    spec = JOINT_FIELDS[dim][jtype]
    keys = spec["required"] + spec["optional"]
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    out = {key: a.tolist()} if "axis" in keys else {}
    if "axis2" in keys:
        n = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        out["axis2"] = (n / np.linalg.norm(n)).tolist()
    return out


def fd_jacobian(sys, t, y, yp, cj):
    """dF/dy + cj dF/dy' by central differences, h = 1e-6 max(|y_j|, 0.01)."""
    n = sys.n
    J = np.empty((n, n))
    rp, rm = np.empty(n), np.empty(n)
    for j in range(n):
        h = 1e-6 * max(abs(y[j]), 1e-2)
        e = np.zeros(n)
        e[j] = h
        sys.residual(t, y + e, yp + cj * e, rp)
        sys.residual(t, y - e, yp - cj * e, rm)
        J[:, j] = (rp - rm) / (2 * h)
    return J


def check_ida_jacobian(sys, t, y, yp, cj, tol=1e-6):
    """The dense Jacobian equals finite differences to ``tol`` of each row's largest entry; the
    sparse one has the same numbers on its recorded CSC pattern, which holds every non-zero.
    Returns the dense Jacobian."""
    n = sys.n
    J = np.full((n, n), np.nan)  # scikit-sundae reuses JJ without clearing it
    sys.jacobian(t, y, yp, cj, J)
    Jfd = fd_jacobian(sys, t, y, yp, cj)
    row_scale = np.maximum(np.max(np.abs(Jfd), axis=1, keepdims=True), 1e-300)
    err = np.abs(J - Jfd) / row_scale
    i, j = np.unravel_index(np.argmax(err), err.shape)
    assert err[i, j] < tol, (i, j, J[i, j], Jfd[i, j], sys.layout)
    colptr, rowind = sys.sparsity()
    data = np.full(len(rowind), np.nan)
    sys.jacobian_sparse(t, y, yp, cj, data)
    S = np.zeros((n, n))
    mask = np.zeros((n, n), bool)
    for c in range(n):
        rows = rowind[colptr[c]:colptr[c + 1]]
        S[rows, c] = data[colptr[c]:colptr[c + 1]]
        mask[rows, c] = True
    assert_same_arithmetic(S, J)
    assert not np.any(J[~mask]), "a non-zero of the dense Jacobian is outside the sparsity pattern"
    assert np.all(np.diff(colptr) >= 0) and colptr[-1] == len(rowind)
    for c in range(n):  # sorted, unique row indices per column (CSC as scipy/SuperLU want it)
        assert np.all(np.diff(rowind[colptr[c]:colptr[c + 1]]) > 0)
    return J


def check_jacobian_near_start(cs, formulation: int, seed: int, states: int = 3) -> None:
    """check_ida_jacobian at random states near a compiled scene's start (positions within ~0.05
    of q0, spatial quaternions normalized, velocities ~3), for the given DAE formulation."""
    sys = _core.DaeSystem(cs.model, formulation, 2.0, 3.0)
    rng = np.random.default_rng(seed)
    L = sys.layout
    for _ in range(states):
        y, yp = rng.normal(size=sys.n), rng.normal(size=sys.n)
        q = y[L["iq"]:L["iq"] + sys.nq]
        q[:] = cs.q0 + 0.05 * rng.normal(size=sys.nq)
        for iq, nq, _, _ in cs.body_layout:
            if nq == 7:  # a spatial rigid body: a unit quaternion
                q[iq + 3:iq + 7] /= np.linalg.norm(q[iq + 3:iq + 7])
        y[L["iv"]:L["iv"] + sys.nv] *= 3.0
        check_ida_jacobian(sys, rng.uniform(0.0, 1.0), y, yp, 10.0 ** rng.uniform(0.0, 6.0))


def fe_allocations(args: list[str]) -> tuple[int, str]:
    """tools/check_fe_noalloc.py with these arguments: (exit code, what it printed)."""
    path = Path(__file__).resolve().parents[1] / "tools" / "check_fe_noalloc.py"
    spec = importlib.util.spec_from_file_location("check_fe_noalloc", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = io.StringIO()
    with redirect_stdout(out):
        rc = mod.main(args)
    return rc, out.getvalue()


def amplification_matrix(sys, q, v, kp, cp, offset, dt, t=0.0) -> np.ndarray:
    """The FE scheme's linearized one-step map on (x_n, v_{n-1/2}, a_n), built from the stepper's
    rules as explicit.hpp states them (not from the planner's crossing condition):
        v_{n+1/2} = v_{n-1/2} + dt a_n,  x_{n+1} = x_n + dt v_{n+1/2},
        M a_{n+1} = -K x_{n+1} - C_p v_{n+1/2} - C_d (v_{n+1/2} + dt/2 a_n),
    K, C_p (penalty dampers) and C_d (physical dampers) from the C++ linearization at (t, q, v)."""
    def dense(tr):
        r, c, val, n = tr
        A = np.zeros((n, n))
        np.add.at(A, (np.asarray(r), np.asarray(c)), np.asarray(val))
        return A

    Kt, Ct = sys.linearization(t, q, v, kp, cp, offset)
    _, Dt = sys.linearization(t, q, v, kp, 0.0 * np.asarray(cp, float), offset)
    K, C, Cd = dense(Kt), dense(Ct), dense(Dt)
    n = K.shape[0]
    M = np.diag(np.asarray(sys.mass(), float))
    for i0, J in sys.inertia_blocks():
        M[i0:i0 + 3, i0:i0 + 3] = np.asarray(J)
    Mi = np.linalg.inv(M)
    I, Z = np.eye(n), np.zeros((n, n))
    # rows: x' = x + dt v + dt^2 a; v' = v + dt a; a' = -M^-1 (K x' + C v' + C_d dt/2 a)
    X = np.hstack([I, dt * I, dt * dt * I])
    Vr = np.hstack([Z, I, dt * I])
    Ar = -Mi @ (K @ X + C @ Vr + np.hstack([Z, Z, 0.5 * dt * Cd]))
    return np.vstack([X, Vr, Ar])


def flutter_radius(A: np.ndarray) -> float:
    """The largest |lambda| over the eigenvalues of A with negative real part: the ones that leave
    the unit circle through -1 as the step grows (the physical motion's stay near +1)."""
    w = np.linalg.eigvals(A)
    w = w[w.real < 0]
    return float(np.max(np.abs(w))) if len(w) else 0.0


def imported(path, **opts):
    """A URDF or MJCF model (twinbody.importers.load_model) without its ModelImportWarning, for
    tests that check something else."""
    import warnings

    import twinbody as tb

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.ModelImportWarning)
        return tb.importers.load_model(path, **opts)


def write_file(folder: Path, text: str, name: str) -> Path:
    path = Path(folder) / name
    path.write_text(text)
    return path


def sigint_at(call: int):
    """A progress callback that sends this process SIGINT (Ctrl-C) at its call-th call."""
    import os
    import signal

    calls = []

    def progress(f):
        calls.append(f)
        if len(calls) == call:
            os.kill(os.getpid(), signal.SIGINT)

    return progress
