"""Degrees of freedom of a scene: Grubler's count, the rank of the constraint Jacobian, the true
mobility and the redundant constraint rows.

* Grubler's count: the bodies' velocity coordinates (planar rigid body 3, spatial rigid body 6,
  particle 2 or 3) minus the joints' constraint rows.
* The rank of G = dC/dv at the assembled initial state (the MBD path's consistent start), by SVD:
  singular values above ``tol`` x the largest count. The true mobility is n_v - rank.
* Redundant rows: going through the rows in scene order (joint by joint), a row is redundant when
  it lies in the span of the rows kept before it (Gram-Schmidt with re-orthogonalization, the same
  relative tolerance). The redundant rows are therefore the last ones of each dependent set: in a
  closed loop, rows of the joint that closes it.
* Redundant everywhere or singular here? When G is rank deficient at the initial state, the
  analysis is repeated at a nearby assembled state (a small random motion compatible with the
  joints, then projected back onto them). Rows dependent at both states are redundant (Bricard's
  loop); rows dependent only at the initial state mark a singular configuration (a four-bar chain
  stretched flat), which removing rows would not cure.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from .model import CompiledScene, compile_scene
from .scene import Scene, load_scene

RANK_TOL = 1e-8      # singular values below RANK_TOL x the largest count as zero
DENSE_LIMIT = 1200   # constraint rows up to which the MBD path checks redundancy before it starts
PROBE_STEP = 1e-3    # size of the nearby state's motion, x the scene's length scale


@dataclass
class DofReport:
    scene: str
    n_coordinates: int           # velocity coordinates n_v
    n_rows: int                  # constraint rows
    grubler: int                 # n_v - n_rows
    rank: int                    # rank of G at the initial state
    mobility: int                # n_v - rank
    singular_values: np.ndarray  # of G at the initial state, descending
    redundant_rows: list[int]    # rows dependent at a generic nearby state too (redundant everywhere)
    row_names: list[str]         # "joint 'j6' row 4" for every redundant row
    singular_rows: list[int] = field(default_factory=list)  # dependent only at the initial state
    generic_rank: int | None = None  # rank at the nearby state (when it was probed)
    tolerance: float = RANK_TOL

    @property
    def redundant_joints(self) -> list[str]:
        return sorted({n.split("'")[1] for n in self.row_names})

    @property
    def singular(self) -> bool:
        """The initial configuration is singular: the rank is lower there than nearby."""
        return bool(self.singular_rows)

    def describe(self) -> str:
        s = self.singular_values
        lines = [f"degrees of freedom of scene {self.scene!r}:",
                 f"  Grubler count      {self.grubler} = {self.n_coordinates} velocity coordinates - "
                 f"{self.n_rows} constraint rows",
                 f"  rank of G (SVD)    {self.rank} of {self.n_rows} rows at the assembled initial state "
                 f"(singular values > {self.tolerance:g} x {s[0] if len(s) else 0.0:.4g})",
                 f"  true mobility      {self.mobility} = {self.n_coordinates} - {self.rank}"]
        if len(s) and self.rank < len(s):
            lines.append(f"  singular values    smallest kept {s[self.rank - 1]:.3g}, largest dropped {s[self.rank]:.3g}"
                         if self.rank else f"  singular values    largest {s[0]:.3g}")
        if self.redundant_rows:
            lines.append(f"  redundant rows     {len(self.redundant_rows)}: " + ", ".join(self.row_names))
            lines.append("  (dependent on the rows before them in every nearby configuration: the MBD path "
                         "removes them and reports the reactions of joints " + ", ".join(map(repr, self.redundant_joints))
                         + " as one admissible distribution, not unique)")
        else:
            lines.append("  redundant rows     none")
        if self.singular_rows:
            lines.append(f"  singular here      {len(self.singular_rows)} rows depend on the others only at "
                         f"this configuration (rank {self.rank} here, {self.generic_rank} nearby): a singular "
                         "configuration, where the mobility jumps")
        return "\n".join(lines)


def independent_rows(G: np.ndarray, tol: float = RANK_TOL) -> tuple[list[int], list[int]]:
    """Rows of G kept and dropped in order: a row is dropped when its distance from the span of
    the rows kept before it is at most tol x the largest singular value of G."""
    G = np.asarray(G, float)
    if G.shape[0] == 0:
        return [], []
    smax = float(np.linalg.norm(G, 2))
    thr = tol * max(smax, 1e-300)
    basis = np.zeros((0, G.shape[1]))
    kept, dropped = [], []
    for i, g in enumerate(G):
        r = g.copy()
        for _ in range(2):  # re-orthogonalize
            r -= basis.T @ (basis @ r)
        nr = float(np.linalg.norm(r))
        if nr > thr:
            basis = np.vstack([basis, r / nr])
            kept.append(i)
        else:
            dropped.append(i)
    return kept, dropped


def _rank(G: np.ndarray, tol: float) -> tuple[int, np.ndarray]:
    if G.size == 0:
        return 0, np.zeros(0)
    s = np.linalg.svd(G, compute_uv=False)
    return int(np.sum(s > tol * s[0])) if s[0] > 0 else 0, s


def _nearby_state(sys, cs: CompiledScene, q: np.ndarray, rng) -> np.ndarray:
    """A small random motion compatible with the joints from q, projected back onto them."""
    from .solvers import ida

    G = sys.constraint_jacobian(q)
    v = rng.normal(size=sys.nv)
    if G.shape[0]:
        v -= np.linalg.pinv(G, rcond=1e-10) @ (G @ v)
    nv = float(np.linalg.norm(v))
    if nv == 0:
        return q
    dq = v / nv * PROBE_STEP * ida.length_scale(cs)
    q1 = ida.displace(cs, q, dq)
    q1, _, _, _ = ida.consistent_state(sys, cs, 0.0, q1, np.zeros(sys.nv))
    return q1


def analyse(scene: Scene | CompiledScene | str, *, tol: float = RANK_TOL, q=None, seed: int = 0) -> DofReport:
    """Grubler's count, rank, mobility and redundant rows of a scene at its assembled initial state
    (or at coordinates ``q``)."""
    from .solvers import ida

    cs = scene if isinstance(scene, CompiledScene) else compile_scene(load_scene(scene))
    sys = _core.DaeSystem(cs.model)
    if q is None:
        q, _, _, _ = ida.consistent_state(sys, cs, 0.0, cs.q0, cs.v0)
    G = sys.constraint_jacobian(np.asarray(q, float))
    rank, s = _rank(G, tol)
    report = DofReport(cs.scene.name, sys.nv, sys.nc, sys.nv - sys.nc, rank, sys.nv - rank, s, [], [],
                       tolerance=tol)
    if rank == sys.nc:
        return report
    q1 = _nearby_state(sys, cs, np.asarray(q, float), np.random.default_rng(seed))
    G1 = sys.constraint_jacobian(q1)
    report.generic_rank, _ = _rank(G1, tol)
    _, dropped_here = independent_rows(G, tol)
    _, dropped_near = independent_rows(G1, tol)
    redundant = dropped_near if report.generic_rank < sys.nc else []
    report.redundant_rows = list(redundant)
    report.row_names = [cs.row_name(r) for r in redundant]
    report.singular_rows = [r for r in dropped_here if r not in set(redundant)] \
        if report.generic_rank > rank else []
    return report


def clearly_full_rank(G: np.ndarray, tol: float = 1e-10) -> bool:
    """A cheap sufficient test that G has full row rank: a sparse LU of G G^T with diagonal pivots
    (a Cholesky in effect) whose pivots all exceed tol x the largest diagonal entry (an exactly
    dependent row leaves a pivot of order 1e-16 of it). False means "look closer" (analyse()
    decides with the SVD), not "rank deficient"."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    if G.shape[0] == 0:
        return True
    Gs = sp.csr_matrix(G)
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
