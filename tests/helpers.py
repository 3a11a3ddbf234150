"""Checks shared by several test files: the IDA Jacobian against central finite differences of
the residual (dense and sparse), and the FE inner loop's allocation count (tools/check_fe_noalloc.py)."""
from __future__ import annotations

import importlib.util
import io
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np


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
    assert np.array_equal(S, J)
    assert not np.any(J[~mask]), "a non-zero of the dense Jacobian is outside the sparsity pattern"
    assert np.all(np.diff(colptr) >= 0) and colptr[-1] == len(rowind)
    for c in range(n):  # sorted, unique row indices per column (CSC as scipy/SuperLU want it)
        assert np.all(np.diff(rowind[colptr[c]:colptr[c + 1]]) > 0)
    return J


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
