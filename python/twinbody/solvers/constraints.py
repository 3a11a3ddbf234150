"""The constrained system at one state, shared by the assembly, both paths and the DOF analysis:
the constraint Jacobian G, the mass matrices, coordinates displaced along a velocity-space step,
the joint that is most open, and the scene's length scale (the yardstick of the assembly's and the
DOF analysis' tolerances). The accelerations and multipliers at a state, the saddle-point solve
[M G^T; G 0], are the core's: ``DaeSystem.accelerations`` (cpp/src/saddle.cpp)."""
from __future__ import annotations

import numpy as np

from ..model import CompiledScene

REG = 1e-12          # regularization of G M^-1 G^T, x its largest diagonal entry (saddle.cpp: the same)


def jacobian(sys, q: np.ndarray, *, dense: bool = False):
    """G = dC/dv at q as a sparse CSR matrix (nc x nv), or a dense array (the entries summed alike)."""
    rows, cols, vals = sys.constraint_jacobian_coo(np.asarray(q, float))
    if dense:
        G = np.zeros((sys.nc, sys.nv))
        np.add.at(G, (rows, cols), vals)
        return G
    import scipy.sparse as sp

    return sp.csr_matrix((vals, (rows, cols)), shape=(sys.nc, sys.nv))


def mass_matrices(sys, cs: CompiledScene):
    """(M, M^-1) in velocity coordinates, sparse CSR: the masses on the diagonal, a spatial rigid
    body's (constant, body-frame) inertia as a 3x3 block. Made once per compiled scene (cs.memo:
    the assembly's projections ask for them); callers do not modify them."""
    if "mass_matrices" in cs.memo:
        return cs.memo["mass_matrices"]
    import scipy.sparse as sp

    m = np.asarray(sys.mass(), float)
    diag = np.ones(len(m), bool)
    r, c, v, ri, ci, vi = [], [], [], [], [], []
    if cs.dim == 3:
        for body in cs.model.bodies:
            if body.particle:
                continue
            iv, J = body.iv, np.array(body.inertia3, float)
            Ji = np.linalg.inv(J)
            idx = np.arange(iv + 3, iv + 6)
            diag[idx] = False
            rr, cc = np.meshgrid(idx, idx, indexing="ij")
            r.append(rr.ravel()), c.append(cc.ravel()), v.append(J.ravel())
            ri.append(rr.ravel()), ci.append(cc.ravel()), vi.append(Ji.ravel())
    d = np.flatnonzero(diag)
    r, c, ri, ci = ([d] + r, [d] + c, [d] + ri, [d] + ci)
    v, vi = [m[d]] + v, [1.0 / m[d]] + vi
    n = len(m)
    M = sp.csr_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(c))), shape=(n, n))
    Minv = sp.csr_matrix((np.concatenate(vi), (np.concatenate(ri), np.concatenate(ci))), shape=(n, n))
    cs.memo["mass_matrices"] = (M, Minv)
    return M, Minv


def _regularized(A):
    """b -> (A + eps I)^-1 b for the symmetric positive semi-definite sparse A, eps = REG x its
    largest diagonal entry (why: solvers/assembly.py's module docstring), one sparse LU for every
    right-hand side."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    if A.shape[0] == 0:
        return lambda b: np.zeros(0)
    dmax = float(A.diagonal().max())
    eps = REG * (dmax if dmax > 0 else 1.0)
    lu = spla.splu((A + eps * sp.identity(A.shape[0], format="csr")).tocsc())
    return lambda b: lu.solve(np.asarray(b, float))


def displace(cs: CompiledScene, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """q moved by a displacement dv given in velocity coordinates (spatial rigid bodies: dr in the
    world, a rotation vector in the body frame, applied as e <- e * exp(dpi / 2); planar bodies and
    particles: q + dv)."""
    if cs.dim == 2:
        return q + dv
    q = np.array(q, float)
    for b, (iq, nq, iv, nv) in enumerate(cs.body_layout):
        if cs.body_kinds[b] == "particle":
            q[iq:iq + nq] += dv[iv:iv + nv]
            continue
        q[iq:iq + 3] += dv[iv:iv + 3]
        phi = dv[iv + 3:iv + 6]
        ang = float(np.linalg.norm(phi))
        d = np.concatenate([[np.cos(ang / 2)], np.sinc(ang / (2 * np.pi)) * 0.5 * phi])
        e = q[iq + 3:iq + 7]
        w0, x0, y0, z0 = e
        w1, x1, y1, z1 = d
        e = np.array([w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                      w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1])
        q[iq + 3:iq + 7] = e / np.linalg.norm(e)
    return q


def worst_joint(cs: CompiledScene, C: np.ndarray) -> tuple[str, float]:
    best = ("-", 0.0)
    for name, (r0, n) in zip(cs.element_names, cs.element_rows):
        val = float(np.max(np.abs(C[r0:r0 + n]))) if n else 0.0
        if val >= best[1]:
            best = (name, val)
    return best


def length_scale(cs: CompiledScene) -> float:
    """A characteristic length of the scene: the largest distance of a body centre or ground point
    from their centroid (at least 1 mm)."""
    if "length_scale" not in cs.memo:
        pts = [b.position for b in cs.scene.bodies] + list(cs.scene.ground_points.values())
        P = np.array(pts, float)
        cs.memo["length_scale"] = max(1e-3, float(np.max(np.linalg.norm(P - P.mean(axis=0), axis=1)))) if len(P) else 1.0
    return cs.memo["length_scale"]
