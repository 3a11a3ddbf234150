"""The MBD path: joints as algebraic constraints with multipliers, integrated by SUNDIALS IDA
(variable-order BDF) through scikit-sundae. Residual and Jacobian are one call into C++ each.

Formulations (``formulation=``):

* ``"ggl"`` (default): stabilized index 2 (Gear-Gupta-Leimkuhler): C(q) = 0 and G v = 0, with a
  second multiplier mu in q' = v - G^T mu. No drift at either level.
* ``"index1"``: acceleration level, the paper's eq. 8, G v' = gamma; optional Baumgarte terms
  ``baumgarte=(alpha, beta)``: G v' - gamma + 2 alpha G v + beta^2 C = 0. Drifts without them.
* ``"index3"``: position level C(q) = 0. scikit-sundae cannot suppress the error test of algebraic
  variables, so velocities and multipliers get an absolute tolerance of 1e10 (effectively out of the
  error test): positions are accurate, velocities come from the BDF formula of positions.

In every formulation the multipliers are out of the error test (absolute tolerance 1e10): they are
algebraic, and their accuracy follows from that of positions and velocities.
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..errors import AssemblyError, SolverError
from ..model import FORMULATIONS, CompiledScene
from ..result import Result, scene_meta

ALGEBRAIC_ATOL = 1e10


def mass_matrix(sys, cs: CompiledScene) -> np.ndarray:
    """The (constant) mass matrix in velocity coordinates, dense."""
    return sys.mass_matrix() if cs.dim == 3 else np.diag(sys.mass())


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


def consistent_state(sys: "_core.DaeSystem", cs: CompiledScene, t: float, q: np.ndarray, v: np.ndarray,
                     *, tol: float = 1e-12, max_iter: int = 50):
    """Project (q, v) onto the position and velocity constraints (mass-weighted least change) and
    solve the accelerations and multipliers at t. Returns q, v, a, lambda."""
    M = mass_matrix(sys, cs)
    Minv = np.linalg.inv(M)
    q = displace(cs, np.array(q, float), np.zeros(len(v)))  # spatial: unit quaternions
    C = sys.constraints(q)
    worst0 = _worst_joint(cs, C)
    pos = np.concatenate([q[iq:iq + cs.dim] for iq, _, _, _ in cs.body_layout]) if cs.body_layout else np.zeros(0)
    scale = 1.0 + float(np.max(np.abs(pos))) if len(pos) else 1.0
    for _ in range(max_iter):
        C = sys.constraints(q)
        if not np.all(np.isfinite(C)):
            break
        if np.max(np.abs(C), initial=0.0) <= tol * scale:
            break
        G = sys.constraint_jacobian(q)
        with np.errstate(all="ignore"):
            A = G @ Minv @ G.T
        if not np.all(np.isfinite(A)):  # a point or a body out at 1e300 m: overflow, not a configuration
            break
        try:
            y = np.linalg.lstsq(A, C, rcond=1e-12)[0]
        except np.linalg.LinAlgError:
            break
        q = displace(cs, q, -Minv @ (G.T @ y))
    else:
        C = sys.constraints(q)
    if not np.all(np.isfinite(C)) or np.max(np.abs(C), initial=0.0) > max(tol * scale, 1e-9):
        name, val = _worst_joint(cs, C if np.all(np.isfinite(C)) else sys.constraints(np.asarray(cs.q0)))
        raise AssemblyError(
            f"the configuration at t = {t:g} s cannot be assembled: after {max_iter} Newton iterations joint "
            f"{name!r} is still violated by {val:.3g} m (initially the worst was joint {worst0[0]!r}, "
            f"{worst0[1]:.3g} m). Check that joint's points and the initial body positions and angles.")
    G = sys.constraint_jacobian(q)
    v = np.array(v, float)
    if G.shape[0]:
        A = G @ Minv @ G.T
        try:
            v = v - Minv @ (G.T @ np.linalg.lstsq(A, G @ v, rcond=1e-12)[0])
        except np.linalg.LinAlgError:
            raise AssemblyError(f"the initial velocities at t = {t:g} s cannot be projected onto the joints (the "
                                "constraint Jacobian is not finite): check the scene's velocities and points") from None
    a, lam = accelerations(sys, cs, t, q, v, G)
    return q, v, a, lam


def accelerations(sys, cs: CompiledScene, t: float, q: np.ndarray, v: np.ndarray, G: np.ndarray | None = None):
    """Solve [M G^T; G 0][a; lambda] = [Q; gamma] at (t, q, v) (least squares if redundant). Rows
    the system has removed (sys.removed_rows) get lambda = 0 and are left out of the solve."""
    if G is None:
        G = sys.constraint_jacobian(q)
    Q, _, _ = sys.applied_forces(t, q, v)
    nv, nc = len(v), G.shape[0]
    keep = np.ones(nc, bool)
    keep[list(getattr(sys, "removed_rows", []))] = False
    Gk = G[keep]
    nk = Gk.shape[0]
    K = np.zeros((nv + nk, nv + nk))
    K[:nv, :nv] = mass_matrix(sys, cs)
    K[:nv, nv:] = Gk.T
    K[nv:, :nv] = Gk
    rhs = np.concatenate([Q, sys.gamma(q, v)[keep]])
    try:
        x = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        x = np.linalg.lstsq(K, rhs, rcond=1e-12)[0]
    lam = np.zeros(nc)
    lam[keep] = x[nv:]
    return x[:nv], lam


def _worst_joint(cs: CompiledScene, C: np.ndarray) -> tuple[str, float]:
    best = ("-", 0.0)
    for name, (r0, n) in zip(cs.joint_names, cs.joint_rows):
        val = float(np.max(np.abs(C[r0:r0 + n]))) if n else 0.0
        if val >= best[1]:
            best = (name, val)
    return best


def output_grid(t0: float, t_end: float, output_times: Sequence[float] | None, interval: float | None,
                breakpoints: Sequence[float]) -> np.ndarray:
    """Output times: the requested ones (or a uniform grid), plus t0, t_end and every breakpoint."""
    if output_times is None:
        n = max(1, int(round((t_end - t0) / interval))) if interval else 500
        ts = np.linspace(t0, t_end, n + 1)
    else:
        ts = np.asarray(output_times, float)
        if ts.ndim != 1 or not np.all(np.isfinite(ts)):
            raise SolverError("output_times must be a 1-D list of finite times")
        if np.any(ts < t0) or np.any(ts > t_end):
            raise SolverError(f"output_times must lie in [{t0:g}, {t_end:g}] s (t_end is the run's end time)")
    extra = [t0, t_end] + [b for b in breakpoints if t0 < b < t_end]
    return np.unique(np.concatenate([ts, extra]))


def length_scale(cs: CompiledScene) -> float:
    """A characteristic length of the scene: the largest distance of a body centre or ground point
    from their centroid (at least 1 mm)."""
    pts = [b.position for b in cs.scene.bodies] + list(cs.scene.ground_points.values())
    P = np.array(pts, float)
    return max(1e-3, float(np.max(np.linalg.norm(P - P.mean(axis=0), axis=1)))) if len(P) else 1.0


def absolute_tolerances(cs: CompiledScene, sys, rtol: float, atol: float | None, velocity_scale: float):
    """Per-component absolute tolerances: ``atol`` (default rtol x the scene's length scale) for
    positions in m, ``atol / length scale`` for angles (planar) and quaternion components (spatial),
    and ``velocity_scale`` (1/s) times those for the velocities; the energy integrals get ``atol`` (J)."""
    L = sys.layout
    ell = length_scale(cs)
    a_pos = rtol * ell if atol is None else float(atol)
    per_q, per_v = [], []
    for kind in cs.body_kinds:
        if kind == "particle":
            per_q += [a_pos] * cs.dim
            per_v += [a_pos] * cs.dim
        elif cs.dim == 3:
            per_q += [a_pos] * 3 + [a_pos / ell] * 4
            per_v += [a_pos] * 3 + [a_pos / ell] * 3
        else:
            per_q += [a_pos, a_pos, a_pos / ell]
            per_v += [a_pos, a_pos, a_pos / ell]
    per_q, per_v = np.array(per_q), np.array(per_v)
    out = np.full(L["n"], a_pos)
    out[L["iq"]:L["iq"] + sys.nq] = per_q
    out[L["iv"]:L["iv"] + sys.nv] = per_v * velocity_scale
    return out


# DAE size (unknowns) from which the sparse linear solver (SuperLU_MT) is faster than the dense
# one, measured on chain-N scenes by benchmarks/hard_cases.py (chain-N at rtol 1e-6, 1 s):
# sparse/dense CPU 1.29 at 100 unknowns, 0.86 at 120 and 150, 0.50 at 200, 0.25 at 500 (dense
# grows as nq^2.4, sparse as nq^1.3). 150 is inside the band where sparse wins.
SPARSE_CROSSOVER = 150

# Where IDA stalls in a singular configuration (the constraint Jacobian loses rank, e.g. the
# N-four-bar chain lying flat), the stretch from the last output is redone at this rtol, whose
# larger steps cross the passage (measured on four-bar-chain: GGL at rtol <= 1e-7 crosses all 20
# passages of 20 s on the physical branch, at 1e-8 and below it stalls), then the run goes on at
# the requested rtol. Result.stats["singular_passages"] lists (stall time, resume time, rtol).
SINGULAR_RTOL = 1e-7
RESUME_CUT = 1e-3  # back to the requested rtol once no singular value of G is below this x the largest (as detected)

REDUNDANT_NOTE = ("redundant constraint rows were removed from the DAE (their multipliers are zero); the "
                  "reactions of the joints they belong to are one admissible distribution of the load, not unique")


def choose_linear_solver(linear_solver: str, n: int) -> str:
    """'auto': dense below SPARSE_CROSSOVER unknowns, sparse from there on."""
    if linear_solver == "auto":
        return "sparse" if n >= SPARSE_CROSSOVER else "dense"
    return linear_solver


LARGE_DENSE = 300  # DAE unknowns above which a dense IDA run gets a cost note before it starts


def large_dense_note(cs: CompiledScene, n: int, linear_solver: str) -> str | None:
    """Guard rail before long work: a large scene on the dense linear solver costs about n^3/3
    flops per factorization and n^2 per Newton iteration; say so on stderr before the run."""
    if linear_solver != "dense" or n <= LARGE_DENSE:
        return None
    import sys as _sys

    note = (f"twinbody: MBD run of scene {cs.scene.name!r}: {n} DAE unknowns on the dense linear solver: "
            f"each Jacobian factorization costs about {n ** 3 / 3:.2g} flops and the run may take long; "
            f"linear_solver='sparse' (or 'auto') scales far better here")
    print(note, file=_sys.stderr)
    return note


def redundant_rows(sys, cs: CompiledScene, q: np.ndarray, rule: str) -> tuple[list[int], dict]:
    """The rows to take out of the DAE at the assembled initial state q (rule "remove"), or a
    SolverError naming them (rule "error"). Returns (rows, a description for the Result's meta)."""
    from .. import dof

    G = sys.constraint_jacobian(q)
    if dof.clearly_full_rank(G):
        return [], {}
    if G.shape[0] > dof.DENSE_LIMIT:
        return [], {"redundancy": f"not analysed ({G.shape[0]} rows > {dof.DENSE_LIMIT}): run `twinbody check` "
                                  "if IDA fails to start"}
    rep = dof.analyse(cs, q=q)
    if rep.singular:
        return [], {"singular_start": f"the initial configuration is singular (rank {rep.rank} here, "
                                      f"{rep.generic_rank} nearby)"}
    if not rep.redundant_rows:
        return [], {}
    if rule == "error":
        raise SolverError(
            f"scene {cs.scene.name!r} has redundant constraints: Grubler count {rep.grubler}, rank {rep.rank}, "
            f"true mobility {rep.mobility}; rows {', '.join(rep.row_names)} depend on the others in every "
            "configuration near the initial one, and the MBD equations are singular with them. Use "
            "redundant='remove' (the default) to take them out: the motion is unique, but the reactions of "
            f"joints {', '.join(map(repr, rep.redundant_joints))} are then one admissible distribution, not unique.")
    return rep.redundant_rows, {"redundant_rows": rep.row_names, "redundant_note": REDUNDANT_NOTE,
                                "grubler": rep.grubler, "mobility": rep.mobility}


def solve(cs: CompiledScene, *, rtol: float = 1e-6, atol: float | None = None, formulation: str = "ggl",
          baumgarte: tuple[float, float] = (0.0, 0.0), t_end: float | None = None,
          output_times: Sequence[float] | None = None, linear_solver: str = "auto",
          velocity_scale: float = 1.0, max_order: int = 5, max_step: float = 0.0,
          redundant: str = "remove", singular: str = "relax",
          progress: Callable[[float], None] | None = None, output=None,
          flush_seconds: float | None = None, max_num_steps: int = 10 ** 7, energy: str = "raise") -> Result:
    """Integrate a compiled scene on the MBD path; see the module docstring."""
    if formulation not in FORMULATIONS:
        raise SolverError(f"unknown formulation {formulation!r}; choose one of {sorted(FORMULATIONS)}")
    if linear_solver not in ("auto", "dense", "sparse"):
        raise SolverError(f"unknown linear_solver {linear_solver!r}; choose 'auto', 'dense' or 'sparse'")
    if singular not in ("relax", "error"):
        raise SolverError(f"unknown singular={singular!r}: 'relax' (cross a singular passage where IDA stalls at "
                          f"rtol {SINGULAR_RTOL:g}, then go on) or 'error' (raise there)")
    if energy not in ("raise", "warn", "off"):
        raise SolverError(f"unknown energy={energy!r}: 'raise' (a SolverError when the energy balance drifts by more "
                          f"than {ENERGY_RAISE:g} of the energy scale, a warning above {ENERGY_WARN:g}), 'warn' or 'off'")
    if redundant not in ("remove", "error"):
        raise SolverError(f"unknown redundant={redundant!r}: 'remove' (take redundant rows out of the DAE) or "
                          "'error' (refuse scenes that have them)")
    if not (rtol > 0 and math.isfinite(rtol)):
        raise SolverError(f"rtol must be a positive number, got {rtol!r}")
    import sksundae

    t0 = 0.0
    t_end = float(cs.scene.t_end if t_end is None else t_end)
    if not t_end > t0:
        raise SolverError(f"t_end must be > {t0:g} s, got {t_end!r}")
    alpha, beta = baumgarte
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], float(alpha), float(beta))
    q, v, a, lam = consistent_state(sys, cs, t0, cs.q0, cs.v0)
    cpu_check = time.process_time()
    removed, red_meta = redundant_rows(sys, cs, q, redundant)
    cpu_check = time.process_time() - cpu_check
    if removed:
        sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], float(alpha), float(beta), removed)
        a, lam = accelerations(sys, cs, t0, q, v)
    L = sys.layout
    linear_solver_used = choose_linear_solver(linear_solver, L["n"])
    large_dense_note(cs, L["n"], linear_solver_used)
    y0, yp0 = _pack(sys, t0, q, v, a, lam)

    def atols(rtol_):
        atol_arr = absolute_tolerances(cs, sys, rtol_, None if atol is None else atol * rtol_ / rtol, velocity_scale)
        atol_arr[L["il"]:L["il"] + sys.nc] = ALGEBRAIC_ATOL
        if L["im"] >= 0:
            atol_arr[L["im"]:L["im"] + sys.nc] = ALGEBRAIC_ATOL
        if L["in"] >= 0:
            atol_arr[L["in"]:L["in"] + sys.nnorm] = ALGEBRAIC_ATOL
        if formulation == "index3":
            atol_arr[L["iv"]:L["iv"] + sys.nv] = ALGEBRAIC_ATOL
        return atol_arr

    def resfn(t, y, yp, res):
        sys.residual(t, y, yp, res)

    # A step below the resolution of t does not advance t: without this floor IDA can loop for ever
    # taking zero-length steps (e.g. a law that is NaN just past some t). With it, IDA fails instead.
    # (scikit-sundae refuses max_step = 0, "unbounded", with a min_step: pass inf, which IDA takes alike.)
    min_step = 4.0 * float(np.spacing(max(abs(t0), abs(t_end))))
    if not (isinstance(max_num_steps, int) and max_num_steps > 0):
        raise SolverError(f"max_num_steps must be a positive integer (IDA steps between two outputs), got {max_num_steps!r}")
    opts = dict(rtol=rtol, atol=atols(rtol), max_order=max_order, max_num_steps=int(max_num_steps),
                max_step=max_step if max_step > 0 else math.inf,
                min_step=min(min_step, max_step) if max_step > 0 else min_step)
    if linear_solver_used == "dense":
        def jacfn(t, y, yp, res, cj, JJ):
            sys.jacobian(t, y, yp, cj, JJ)
        opts.update(linsolver="dense", jacfn=jacfn)
    else:
        import scipy.sparse as sp

        colptr, rowind = sys.sparsity()
        pattern = sp.csc_matrix((np.ones(len(rowind)), rowind, colptr), shape=(L["n"], L["n"]))

        def jacfn(t, y, yp, res, cj, JJ):
            sys.jacobian_sparse(t, y, yp, cj, JJ)
        opts.update(linsolver="sparse", jacfn=jacfn, sparsity=pattern)

    def make_solver(rtol_):
        with warnings.catch_warnings():  # "custom sparse Jacobian approximation ignored": we give jacfn
            warnings.filterwarnings("ignore", message="Custom sparse Jacobian")
            return sksundae.ida.IDA(resfn, **dict(opts, rtol=rtol_, atol=atols(rtol_)))

    solver = make_solver(rtol)
    passages = []  # (t_stall, t_resumed, rtol of the crossing)
    from .. import dof
    from .singular import PassageMonitor

    monitor = PassageMonitor(sys, q, dof.DENSE_LIMIT)

    def watch() -> None:
        """After each output: did the run pass a singular configuration since the one before?"""
        tp = monitor.check(T[-1], Y[-1], L["iq"])
        if tp is not None and singular == "error":
            part = _result(sys, cs, np.array(T), np.array(Y), np.array(YP), {}, dict(meta, status="failed"))
            raise SolverError(
                f"scene {cs.scene.name!r} passed a singular configuration at t = {tp:.6g} s (seen at the output "
                f"{T[-1]:.6g} s): the constraint Jacobian loses rank there, the mobility jumps and the "
                f"motion may change branch (formulation {formulation!r}, rtol {rtol:g}); singular='error' stops here. "
                "Results up to that output are in .partial; singular='relax' (the default) goes on and lists the "
                "passages in stats['singular_configurations'].", time=tp, partial=part)

    def cross_singular(r, k, b):
        """IDA stalled in a singular configuration: redo the stretch from the last output with the
        looser rtol SINGULAR_RTOL (larger steps step across the passage) until G is regular again
        past the stall, then go on at rtol. Returns the next output index."""
        t_fail = float(r.t)
        loose = make_solver(SINGULAR_RTOL)
        r0 = loose.init_step(T[-1], Y[-1], YP[-1])
        if not r0.success:
            return None
        sys.start_counter(T[-1])
        delta = max(t_fail - T[-1], 1e-9 * (t_end - t0))
        target = t_fail
        for _ in range(1000):
            target = min(b, target + delta)
            is_out = k < len(grid) and grid[k] <= target
            tout = float(grid[k]) if is_out else target
            r2 = loose.step(tout, tstop=b)
            if not r2.success:
                _fail(sys, cs, r2, T[-1], T, Y, YP, SINGULAR_RTOL, formulation, cpu0, wall0)
            if is_out:
                T.append(float(r2.t))
                Y.append(r2.y)
                YP.append(r2.yp)
                watch()
                k += 1
            q_ = r2.y[L["iq"]:L["iq"] + sys.nq]
            if r2.t > t_fail and not _singular_diagnosis(sys, cs, q_, cut=RESUME_CUT):
                break
            if r2.t >= b:
                break
        r3 = solver.init_step(float(r2.t), r2.y, r2.yp)
        if not r3.success:
            return None
        sys.start_counter(float(r2.t))
        passages.append((t_fail, float(r2.t), SINGULAR_RTOL))
        return k

    bps = [(b, jump) for b, jump in cs.breakpoints if t0 < b < t_end]
    grid = output_grid(t0, t_end, output_times, cs.scene.output_interval, [b for b, _ in bps])
    jumps = {b for b, jump in bps if jump}
    bounds = [b for b, _ in bps] + [t_end]

    T, Y, YP = [t0], [y0], [yp0]
    init = solver.init_step(t0, y0, yp0)
    if not init.success:
        raise SolverError(f"IDA could not start at t = {t0:g} s: {init.message}"
                          + (f" ({red_meta['redundancy']})" if "redundancy" in red_meta else ""))
    sys.start_counter(t0)
    reinits, hit = 0, []
    k = 0  # index of the next output in grid
    while k < len(grid) and grid[k] <= t0:
        k += 1
    meta = dict(method="mbd", formulation=formulation, rtol=rtol,
                atol=atol, velocity_scale=velocity_scale, linear_solver=linear_solver_used,
                linear_solver_option=linear_solver, baumgarte=list(baumgarte), t_end=t_end, status="running",
                options=dict(rtol=rtol, atol=atol, formulation=formulation, baumgarte=list(baumgarte), t_end=t_end,
                             output_times=None if output_times is None else np.asarray(output_times).tolist(),
                             linear_solver=linear_solver, velocity_scale=velocity_scale, max_order=max_order,
                             max_step=max_step, redundant=redundant, singular=singular, max_num_steps=max_num_steps,
                             energy=energy),
                redundant_rows=red_meta.get("redundant_rows", []),
                **{k: v for k, v in red_meta.items() if k != "redundant_rows"})
    from ..stream import open_sink

    sink = open_sink(output, flush_seconds)

    def write(upto: int) -> None:
        if sink is not None:
            sink.write_upto(upto, lambda sl: _result(sys, cs, np.array(T[sl]), np.array(Y[sl]), np.array(YP[sl]), {},
                                                     meta))

    from ..stream import RunInterrupted, catch_interrupt, interrupted_message

    interrupted = False
    try:
        with catch_interrupt() as stop_flag:
            write(1)
            try:
                seg_start = t0
                for b in bounds:
                    while k < len(grid) and grid[k] <= b:
                        r = solver.step(float(grid[k]), tstop=b)
                        if not r.success:
                            if singular == "relax" and rtol < SINGULAR_RTOL and len(passages) < 10000 and \
                                    _singular_diagnosis(sys, cs, np.asarray(r.y)[L["iq"]:L["iq"] + sys.nq]):
                                k_next = cross_singular(r, k, b)
                                if k_next is not None:
                                    k = k_next
                                    continue
                            _fail(sys, cs, r, seg_start, T, Y, YP, rtol, formulation, cpu0, wall0)
                        T.append(float(r.t))
                        Y.append(r.y)
                        YP.append(r.yp)
                        watch()
                        k += 1
                        if progress:
                            progress((T[-1] - t0) / (t_end - t0))
                        if stop_flag.requested:
                            raise _Stop
                        if sink is not None and sink.due(len(T)):
                            write(len(T))
                    sys.settle_counter(b)
                    if b < t_end:
                        hit.append((b, T[-1]))
                        if b in jumps:  # a jump in a drive law: accelerations and multipliers jump, restart BDF
                            yb = Y[-1]
                            qb, vb = yb[L["iq"]:L["iq"] + sys.nq], yb[L["iv"]:L["iv"] + sys.nv]
                            ab, lb = accelerations(sys, cs, b, qb, vb)
                            y1, yp1 = _pack(sys, b, qb, vb, ab, lb, energy=yb)
                            r = solver.init_step(b, y1, yp1)
                            if not r.success:
                                raise SolverError(f"IDA could not restart at the breakpoint t = {b:g} s: {r.message}")
                            sys.start_counter(b)
                            reinits += 1
                    seg_start = b
            except _Stop:
                interrupted = True
    except SolverError as e:
        if sink is not None:
            write(len(T))
            part = e.partial if e.partial is not None else _result(sys, cs, np.array(T), np.array(Y), np.array(YP),
                                                                     {}, meta)
            sink.close(part, "failed", str(e))
            if e.partial is not None:
                e.partial.meta["output"] = str(sink.path)
        raise
    except BaseException:
        if sink is not None:
            sink.abort()
        raise
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    stats = dict(sys.counts, cpu_time=cpu, wall_time=wall, reinitializations=reinits,
                 breakpoints=[b for b, _ in hit], breakpoints_reached=[t for _, t in hit],
                 redundancy_check_cpu=cpu_check, singular_passages=[list(p) for p in passages],
                 singular_configurations=[list(p) for p in monitor.passages],
                 singular_candidates=monitor.candidates)
    meta["status"] = "interrupted" if interrupted else "ok"
    if monitor.passages:
        from ..errors import SingularPassageWarning

        meta["singular_note"] = monitor.message(cs.scene.name, formulation)
        warnings.warn(meta["singular_note"], SingularPassageWarning, stacklevel=3)
    res = _result(sys, cs, np.array(T), np.array(Y), np.array(YP), stats, meta)
    if sink is not None:
        res.meta["output"] = str(sink.path)
        write(len(T))
    if interrupted:
        msg = interrupted_message(cs.scene.name, "MBD", T[-1], len(T), sink and sink.path)
        if sink is not None:
            sink.close(res, "interrupted", msg)
        raise RunInterrupted(msg, time=T[-1], partial=res, output=sink and sink.path)
    msg = energy_check(res, cs, formulation, rtol, atol, energy)
    if msg:
        res.meta.update(status="failed", error=msg)
        if sink is not None:
            sink.close(res, "failed", msg)
        raise SolverError(msg, time=res.stats["energy_balance_worst_time"], partial=res)
    if sink is not None:
        sink.close(res, "ok")
    return res


# The a-posteriori check of every MBD run: the energy balance K + V - W + D (drive work W and
# damper dissipation D integrated with the DAE) is constant in an exact solution, whatever the
# scene. Measured (largest drift / energy scale): GGL 2.4e-6 .. 4e-4 at rtol 1e-6 on the built-in
# scenes (the four-bar chain 2.7e-4), 0.14 on the squeezer at the paper's 1e-3 (63 rad of phase
# error over 0.5 s); index-3 0.34 on the squeezer at rtol 1e-6 (its velocities are not
# error-controlled through scikit-sundae), index-1 and index-3 0.084 on the four-bar chain at 1e-6
# (B0 2 m off, the oracle's chain moves 20 m), index-1 0.94 on the pendulum at 1e-3.
ENERGY_WARN = 0.01    # an AccuracyWarning above this share of the energy scale
ENERGY_RAISE = 0.05   # a SolverError above this one (energy="raise", the default)


def energy_check(res: Result, cs: CompiledScene, formulation: str, rtol: float, atol: float | None,
                 mode: str) -> str:
    """stats["energy_balance_error"] (largest |balance - balance(t0)| / energy scale, the scale being
    max|K| + max|V - V0| + max|W| + max|D|) and its time; a warning or the message of a SolverError.
    A drift within 10 x what the position tolerance allows (atol x (sum m |g| + the springs'
    largest forces): a short run whose motion is below the tolerance) is not reported."""
    E = res.energy
    b = np.abs(E.balance - E.balance[0])
    scale = (np.max(np.abs(E.kinetic)) + np.max(np.abs(E.potential - E.potential[0])) + np.max(np.abs(E.work))
             + np.max(np.abs(E.dissipated)))
    share = float(np.max(b) / scale) if scale > 0 and len(b) else 0.0
    k = int(np.argmax(b)) if len(b) else 0
    a_pos = rtol * length_scale(cs) if atol is None else float(atol)
    g = float(np.linalg.norm(cs.model["gravity"]))
    forces = g * sum(float(bd["mass"]) for bd in cs.model["bodies"])
    forces += sum(float(np.max(np.abs(res.spring(n).force))) for n in res.names["springs"])
    e_tol = a_pos * forces
    res.stats.update(energy_balance_error=share, energy_balance_worst_time=float(res.t[k]) if len(b) else 0.0,
                     energy_balance_tolerance=e_tol)
    if mode == "off" or share <= ENERGY_WARN or float(np.max(b, initial=0.0)) <= 10.0 * e_tol:
        return ""
    hint = {"index3": "index-3 does not control the velocities' error through scikit-sundae: use formulation 'ggl'",
            "index1": "index-1 drifts off the position constraints: use formulation 'ggl' (or Baumgarte terms)"}.get(
        formulation, "tighten rtol")
    msg = (f"the MBD run of scene {cs.scene.name!r} (formulation {formulation!r}, rtol {rtol:g}) does not keep its "
           f"energy balance: K + V - W + D moved by {np.max(b):.3g} J = {share:.1%} of the energy scale "
           f"({scale:.3g} J), the most at t = {res.t[k]:.6g} s, so the integration did not meet its tolerance; "
           f"{hint}")
    if mode == "raise" and share > ENERGY_RAISE:
        return msg + ". The results are in .partial; energy='warn' returns them."
    from ..errors import AccuracyWarning

    warnings.warn(msg + ".", AccuracyWarning, stacklevel=4)
    return ""


class _Stop(Exception):
    """Ctrl-C was pressed: leave the output loop."""




def _pack(sys, t, q, v, a, lam, energy=None):
    L = sys.layout
    y, yp = np.zeros(L["n"]), np.zeros(L["n"])
    y[L["iq"]:L["iq"] + sys.nq], yp[L["iq"]:L["iq"] + sys.nq] = q, sys.qdot(q, v)
    y[L["iv"]:L["iv"] + sys.nv], yp[L["iv"]:L["iv"] + sys.nv] = v, a
    y[L["il"]:L["il"] + sys.nc] = lam
    if energy is not None:  # carry the work / dissipation integrals across a restart
        for key in ("iw", "id"):
            if L[key] >= 0:
                y[L[key]] = energy[L[key]]
    if L["iw"] >= 0 or L["id"] >= 0:
        _, power, dissipation = sys.applied_forces(t, q, v)
        if L["iw"] >= 0:
            yp[L["iw"]] = power
        if L["id"] >= 0:
            yp[L["id"]] = dissipation
    return y, yp


def _fail(sys, cs: CompiledScene, r, seg_start, T, Y, YP, rtol, formulation, cpu0, wall0):
    """IDA gave up: raise a SolverError with the time, step size, flag and the worst components,
    carrying the Result up to the last good output."""
    counts = sys.counts
    t_fail = float(r.t)
    y = np.asarray(r.y, float)
    L = sys.layout
    h = sys.last_attempt_step
    # The y' IDA hands back after a failure is not consistent with y (its kinematics rows fail):
    # rebuild it from the state, and evaluate the residual where IDA was trying to step to, t + h.
    q, v = y[L["iq"]:L["iq"] + sys.nq], y[L["iv"]:L["iv"] + sys.nv]
    try:
        a, _ = accelerations(sys, cs, t_fail, q, v)
        _, yp = _pack(sys, t_fail, q, v, a, y[L["il"]:L["il"] + sys.nc], energy=y)
    except (np.linalg.LinAlgError, ValueError):
        yp = np.asarray(r.yp, float)
    res = np.zeros(sys.n)
    sys.residual(t_fail + h, y, yp, res)
    worst = np.argsort(-np.abs(np.nan_to_num(res, nan=np.inf)))[:3]
    names = ", ".join(f"{_component_name(sys, cs, int(i))} ({res[i]:.3g})" for i in worst)
    C = sys.constraints(y[L["iq"]:L["iq"] + sys.nq])
    jname, jval = _worst_joint(cs, C)
    singular = _singular_diagnosis(sys, cs, y[L["iq"]:L["iq"] + sys.nq])
    partial = _result(sys, cs, np.array(T), np.array(Y), np.array(YP),
                      dict(counts, cpu_time=time.process_time() - cpu0, wall_time=time.perf_counter() - wall0),
                      dict(method="mbd", formulation=formulation, rtol=rtol, status="failed", error=r.message,
                           **({"singular_passage": t_fail} if singular else {})))
    if singular:
        raise SolverError(
            f"IDA stalled at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}) in a singular configuration "
            f"of scene {cs.scene.name!r}: {singular}. There the multipliers are not unique and the mechanism may "
            f"change branch; formulation {formulation!r}, rtol {rtol:g}. Results up to t = {T[-1]:.6g} s are in "
            ".partial; a looser rtol (larger steps) may step across the passage, the FE path passes it by design.",
            time=t_fail, partial=partial)
    raise SolverError(
        f"IDA failed at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}: {r.message}) with "
        f"formulation {formulation!r}, rtol {rtol:g}. Largest residual components at t + h: {names}; largest "
        f"constraint violation: joint {jname!r} ({jval:.3g} m). Try a looser rtol, another formulation, "
        f"or check the scene near t = {t_fail:.6g} s (results up to t = {T[-1]:.6g} s are in .partial).",
        time=t_fail, partial=partial)


def _singular_diagnosis(sys, cs: CompiledScene, q: np.ndarray, cut: float = 1e-3) -> str:
    """'' unless q is (close to) a singular configuration: G has singular values below ``cut`` x
    the largest beyond the rows the DAE removed; then a sentence that says how many."""
    from .. import dof

    try:
        G = sys.constraint_jacobian(np.asarray(q, float))
        if not np.all(np.isfinite(G)) or G.shape[0] > dof.DENSE_LIMIT:
            return ""
        s = np.linalg.svd(G, compute_uv=False)
        if not len(s):
            return ""
        # ranks at a looser cut: near (not only at) the singular point
        rank_here = int(np.sum(s > cut * s[0]))
        generic = G.shape[0] - len(getattr(sys, "removed_rows", []))
        if rank_here < generic:
            return (f"the constraint Jacobian has {generic - rank_here} singular values below {cut:g} of the largest "
                    f"({s[rank_here]:.2g} of {s[0]:.3g}), so the mobility jumps from {sys.nv - generic} to about "
                    f"{sys.nv - rank_here}")
    except Exception:  # a diagnosis must never hide the original failure
        return ""
    return ""


def _component_name(sys, cs: CompiledScene, i: int) -> str:
    L = sys.layout
    if i < L["iv"]:
        return "kinematics of " + cs.coordinate_name(i - L["iq"])
    if i < L["il"]:
        return "dynamics of " + cs.coordinate_name(i - L["iv"], velocity=True)
    if i < L["il"] + sys.nc:
        return "constraint " + cs.row_name(i - L["il"])
    if L["im"] >= 0 and L["im"] <= i < L["im"] + sys.nc:
        return "velocity constraint " + cs.row_name(i - L["im"])
    if L["in"] >= 0 and L["in"] <= i < L["in"] + sys.nnorm:
        rigid = [n for n, k in zip(cs.body_names, cs.body_kinds) if k != "particle"]
        return f"quaternion normalization of body {rigid[i - L['in']]!r}"
    return "energy integral"


def _result(sys, cs: CompiledScene, T, Y, YP, stats, meta) -> Result:
    L = sys.layout
    q = Y[:, L["iq"]:L["iq"] + sys.nq]
    v = Y[:, L["iv"]:L["iv"] + sys.nv]
    a = YP[:, L["iv"]:L["iv"] + sys.nv]
    lam = Y[:, L["il"]:L["il"] + sys.nc]
    outs = sys.outputs(T, q, v, lam)
    zeros = np.zeros(len(T))
    work = Y[:, L["iw"]] if L["iw"] >= 0 else zeros
    diss = Y[:, L["id"]] if L["id"] >= 0 else zeros
    meta = dict(meta, **scene_meta(cs.scene))
    return Result(t=T, q=q, v=v, a=a, multipliers=lam, outputs=outs, work=work, dissipated=diss,
                  names=dict(bodies=cs.body_names, joints=cs.joint_names, springs=cs.spring_names,
                             joint_types=[j.type for j in cs.scene.joints],
                             drives=cs.drive_names),
                  joint_rows=cs.joint_rows, stats=stats, meta=meta, body_layout=cs.body_layout,
                  body_kinds=cs.body_kinds)
