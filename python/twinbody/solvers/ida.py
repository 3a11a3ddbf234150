"""The MBD path: joints as algebraic constraints with multipliers, integrated by SUNDIALS IDA
(variable-order BDF), driven from C++ (``backend="native"``, the default) or through
scikit-sundae's Python interface (``backend="sksundae"``): ida_backends.py. Residual and
Jacobian are one call into C++ each; this module drives the run (consistent start, redundant
rows, breakpoints and restarts, singular passages, the energy check, streaming, Ctrl-C, the Result).

Formulations (``formulation=``):

* ``"ggl"`` (default): stabilized index 2 (Gear-Gupta-Leimkuhler): C(q) = 0 and G v = 0, with a
  second multiplier mu in q' = v - G^T mu. No drift at either level.
* ``"index1"``: acceleration level, the paper's eq. 8, G v' = gamma; optional Baumgarte terms
  ``baumgarte=(alpha, beta)``: G v' - gamma + 2 alpha G v + beta^2 C = 0. Drifts without them.
* ``"index3"``: position level C(q) = 0. Velocities and multipliers get an absolute tolerance of
  1e10 (out of the error test and of the Newton convergence test): positions are accurate,
  velocities come from the BDF formula of positions. IDA cannot control them: with the velocities
  in its error test it fails at the first step (INDEX3_ERROR_TEST below, measured).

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
from ..errors import SolverError
from ..model import FORMULATIONS, CompiledScene
from .recorder import OutputGrid, RunRecorder, check_size, input_columns, requested_times, stored_shapes
from ..columns import Deriver
from ..result import Result
from . import assembly as asm, dof
from .constraints import accelerations, jacobian, length_scale, worst_joint
from .ida_backends import CANDIDATE, LINEAR_SOLVERS, STRUCTURE, choose_backend, implementation, make_integrator

ALGEBRAIC_ATOL = 1e10
MAX_OUTPUT_BYTES = 8e9  # runs whose outputs would take more memory than this are refused (recorder.check_size)


def consistent_start(cs: CompiledScene, formulation: str, baumgarte, t0: float, assembly: str, redundant: str):
    """The run's start: the assembled initial state (solvers/assembly.py, judged by ``assembly``),
    the redundant rows taken out (``redundant``), the accelerations and multipliers at t0. Derived
    from the scene alone, so computed once per compiled scene and options (cs.memo); a later run
    gets the same numbers and the assembly's warning again. Returns q, v, a, lambda, the assembly
    report, the removed rows, their description and the CPU time of the redundancy check."""
    key = ("mbd-start", formulation, tuple(map(float, baumgarte)), float(t0), assembly, redundant)
    if key in cs.memo:
        start = cs.memo[key]
        asm.judge(start[4], assembly)  # its warning, again
        return start[:-1] + (0.0,)   # no redundancy check run this time
    alpha, beta = map(float, baumgarte)
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], alpha, beta)
    q, v, assembled = asm.assemble(sys, cs, t0, mode=assembly)
    cpu_check = time.process_time()
    removed, red_meta = redundant_rows(sys, cs, q, redundant)
    cpu_check = time.process_time() - cpu_check
    if removed:
        sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], alpha, beta, removed)
    a, lam = accelerations(sys, cs, t0, q, v)
    for x in (q, v, a, lam):
        x.setflags(write=False)  # shared by every run of this start
    cs.memo[key] = start = (q, v, a, lam, assembled, removed, red_meta, cpu_check)
    return start


def consistent_state(sys: "_core.DaeSystem", cs: CompiledScene, t: float, q: np.ndarray, v: np.ndarray,
                     *, exact=(), tol: float = 1e-12, max_iter: int = 50):
    """Project (q, v) onto the position and velocity constraints (mass-weighted least change of the
    bodies not in ``exact``, solvers/assembly.py) and solve the accelerations and multipliers at t.
    Returns q, v, a, lambda."""
    q, v, _ = asm.project(sys, cs, t, q, v, exact=exact, tol=tol, max_iter=max_iter)
    a, lam = accelerations(sys, cs, t, q, v)
    return q, v, a, lam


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
RTOL_FLOOR = 100 * float(np.finfo(float).eps)  # 2.2e-14: the smallest rtol a run accepts
RESUME_CUT = 1e-3  # back to the requested rtol once no singular value of G is below this x the largest (as detected)
# A failure NEAR such a configuration is the same ill-conditioning: on the four-bar chain at rtol
# 1e-8 IDA also fails 0.01-0.02 s past a passage (the links 0.05-0.07 rad from flat, G's smallest
# singular values 0.8-1.2e-2 of the largest), in 2 of 10 runs perturbed at the bit level
# (docs/testing.md). Such a failure is crossed the same way when the passage monitor has seen the
# run pass a singular configuration and G has singular values below NEAR_CUT of the largest:
# 0.2 rad from flat there (a regular scene may sit below it everywhere: the squeezer's G does, so
# the monitor's passage is required).
NEAR_CUT = 3e-2

REDUNDANT_NOTE = ("redundant constraint rows were removed from the DAE (their multipliers are zero); the "
                  "reactions of the joints they belong to are one admissible distribution of the load, not unique")


def choose_linear_solver(linear_solver: str, n: int) -> str:
    """'auto': 'dense' below SPARSE_CROSSOVER unknowns, 'sparse' from there on; other values as
    given (ida_backends.implementation() says which solver a backend runs for each)."""
    if linear_solver == "auto":
        return "sparse" if n >= SPARSE_CROSSOVER else "dense"
    return linear_solver


# What IDA's error test covers on index 3. The velocities and multipliers of the index-3 form are
# index-2 and index-3 variables: their BDF error estimates do not shrink with the step (they
# carry 1/h, 1/h^2 factors), so in the error test they drive the step to zero. Measured with the
# native driver (benchmarks/index3_error_test.py): with the velocities in the test at their
# tolerance (multipliers suppressed, IDASetId + suppress-alg) IDA fails at t = 0 with h ~ 1e-15 s
# on the squeezer and its test set at rtol 1e-6 and 1e-8; with both suppressed exactly (instead
# of an absolute tolerance of ALGEBRAIC_ATOL, which also takes them out of the Newton
# convergence test) it runs at 1e-6 but with 16x the test set's angle error, and fails at 1e-8.
# So index 3 keeps positions-only error control ("off"); the energy check flags what that costs.
# The other values exist for that benchmark; they need the native backend.
INDEX3_ERROR_TEST = "off"   # "off" | "velocities" | "suppress"


def index3_error_test(sys, formulation: str, backend: str):
    """The components the index-3 error test leaves out via suppress-alg (None: none), per
    INDEX3_ERROR_TEST."""
    mode = INDEX3_ERROR_TEST
    if formulation != "index3" or mode == "off":
        return None
    if backend != "native":
        raise SolverError("INDEX3_ERROR_TEST needs backend='native' (scikit-sundae cannot suppress the error test "
                          "of algebraic components)")
    L = sys.layout
    idx = list(range(L["il"], L["il"] + sys.nc))
    if mode == "suppress":
        idx += range(L["iv"], L["iv"] + sys.nv)
    return np.array(sorted(idx), int)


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
    if dof.clearly_full_rank(jacobian(sys, q)):
        return [], {}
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


def integrator_maker(cs: CompiledScene, sys, *, formulation: str, rtol: float, atol, velocity_scale: float,
                     backend: str, linear_solver: str, max_order: int, max_step: float, max_num_steps: int,
                     t0: float, t_end: float):
    """(make_solver(rtol) -> a fresh IDA integrator of sys with the run's tolerances and options, the
    linear solver's implementation): what solve() and a Simulation integrate with."""
    backend_used = backend
    L = sys.layout
    linear_solver_used = implementation(backend_used, choose_linear_solver(linear_solver, L["n"]), formulation)
    large_dense_note(cs, L["n"], STRUCTURE[linear_solver_used])
    algebraic = index3_error_test(sys, formulation, backend_used)

    def atols(rtol_):
        key = ("mbd-atol", formulation, tuple(getattr(sys, "removed_rows", [])), float(rtol_), rtol, atol,
               velocity_scale, INDEX3_ERROR_TEST)
        if key not in cs.memo:  # from the scene and the options alone: once per compiled scene
            cs.memo[key] = tolerances(rtol_)
        return cs.memo[key].copy()

    def tolerances(rtol_):
        atol_arr = absolute_tolerances(cs, sys, rtol_, None if atol is None else atol * rtol_ / rtol, velocity_scale)
        atol_arr[L["il"]:L["il"] + sys.nc] = ALGEBRAIC_ATOL
        if L["im"] >= 0:
            atol_arr[L["im"]:L["im"] + sys.nc] = ALGEBRAIC_ATOL
        if L["in"] >= 0:
            atol_arr[L["in"]:L["in"] + sys.nnorm] = ALGEBRAIC_ATOL
        if formulation == "index3" and INDEX3_ERROR_TEST == "off":
            atol_arr[L["iv"]:L["iv"] + sys.nv] = ALGEBRAIC_ATOL
            if cs.motion_rows and L["iw"] >= 0:  # a motion's work rate is lambda (G v): out of the test as lambda is
                atol_arr[L["iw"]] = ALGEBRAIC_ATOL
        return atol_arr

    # A step below the resolution of t does not advance t: without this floor IDA can loop for ever
    # taking zero-length steps (e.g. a law that is NaN just past some t). With it, IDA fails instead.
    # (scikit-sundae refuses max_step = 0, "unbounded", with a min_step: pass inf, which IDA takes alike.)
    min_step = 4.0 * float(np.spacing(max(abs(t0), abs(t_end))))
    if not (isinstance(max_num_steps, int) and max_num_steps > 0):
        raise SolverError(f"max_num_steps must be a positive integer (IDA steps between two outputs), got {max_num_steps!r}")
    ida_opts = dict(impl=linear_solver_used, max_order=max_order, max_num_steps=int(max_num_steps),
                    max_step=max_step if max_step > 0 else math.inf,
                    min_step=min(min_step, max_step) if max_step > 0 else min_step, algebraic=algebraic)

    def make_solver(rtol_):
        return make_integrator(backend_used, sys, rtol=rtol_, atol=atols(rtol_), **ida_opts)

    return make_solver, linear_solver_used


def solve(cs: CompiledScene, *, rtol: float = 1e-6, atol: float | None = None, formulation: str = "ggl",
          baumgarte: tuple[float, float] = (0.0, 0.0), t_end: float | None = None,
          output_times: Sequence[float] | None = None, linear_solver: str = "auto",
          velocity_scale: float = 1.0, max_order: int = 5, max_step: float = 0.0,
          redundant: str = "remove", singular: str = "relax",
          progress: Callable[[float], None] | None = None, output=None,
          flush_seconds: float | None = None, max_num_steps: int = 10 ** 7, energy: str = "raise",
          assembly: str = "raise", backend: str = "native", keep: str = "memory",
          max_output_bytes: float = MAX_OUTPUT_BYTES, _resume=None) -> Result:
    """Integrate a compiled scene on the MBD path; see the module docstring. ``output``, ``keep``:
    twinbody.solvers.recorder (``keep="file"``: the Result reads from the file)."""
    if formulation not in FORMULATIONS:
        raise SolverError(f"unknown formulation {formulation!r}; choose one of {sorted(FORMULATIONS)}")
    if linear_solver not in LINEAR_SOLVERS:
        raise SolverError(f"unknown linear_solver {linear_solver!r}; choose one of {', '.join(map(repr, LINEAR_SOLVERS))}")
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
    if rtol < RTOL_FLOOR:
        raise SolverError(f"rtol {rtol:g} is below what double-precision arithmetic can resolve ({RTOL_FLOOR:.2g}, "
                          "100 x the machine epsilon: IDA's error estimates are rounding there, and whether it fails at "
                          f"once or crawls depends on the last bits); use rtol >= {RTOL_FLOOR:.2g}")
    backend_used = choose_backend(backend)

    t0 = 0.0
    t_end = float(cs.scene.t_end if t_end is None else t_end)
    if not t_end > t0:
        raise SolverError(f"t_end must be > {t0:g} s, got {t_end!r}")
    alpha, beta = baumgarte
    wall0, cpu0 = time.perf_counter(), time.process_time()
    q, v, a, lam, assembled, removed, red_meta, cpu_check = consistent_start(cs, formulation, baumgarte, t0,
                                                                             assembly, redundant)
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], float(alpha), float(beta), removed)
    L = sys.layout
    make_solver, linear_solver_used = integrator_maker(
        cs, sys, formulation=formulation, rtol=rtol, atol=atol, velocity_scale=velocity_scale, backend=backend_used,
        linear_solver=linear_solver, max_order=max_order, max_step=max_step, max_num_steps=max_num_steps, t0=t0,
        t_end=t_end)
    if STRUCTURE[linear_solver_used] == "sparse":  # the Jacobian's pattern, once per compiled scene
        key = ("sparsity", FORMULATIONS[formulation], float(alpha), float(beta), tuple(removed))
        pattern = cs.memo.get(key)
        if pattern is None:
            cs.memo[key] = pattern = sys.sparsity()
            for x in pattern:
                x.setflags(write=False)  # shared by every run of the scene
        else:
            sys.set_sparsity(*pattern)
    y0, yp0 = _pack(sys, t0, q, v, a, lam)

    passages = []  # (t_stall, t_resumed, rtol of the crossing)
    from . import dof
    from .singular import DEPTH, PassageMonitor

    monitor = PassageMonitor(sys, q, dof.DENSE_LIMIT, memo=cs.memo)

    def on_candidate(tp) -> None:
        """The monitor confirmed a singular passage at tp since the output before the last one."""
        if tp is not None and singular == "error":
            part = rec.result({}, dict(meta, status="failed"))
            raise SolverError(
                f"scene {cs.scene.name!r} passed a singular configuration at t = {tp:.6g} s (seen at the output "
                f"{float(rec.last('T')):.6g} s): the constraint Jacobian loses rank there, the mobility jumps and the "
                f"motion may change branch (formulation {formulation!r}, rtol {rtol:g}); singular='error' stops here. "
                "Results up to that output are in .partial; singular='relax' (the default) goes on and lists the "
                "passages in stats['singular_configurations'].", time=tp, partial=part)

    def cross_singular(r, k, b):
        """IDA stalled in a singular configuration: redo the stretch from the last output with the
        looser rtol SINGULAR_RTOL (larger steps step across the passage) until G is regular again
        past the stall, then go on at rtol. Returns the next output index."""
        t_fail = float(r.t)
        loose = make_solver(SINGULAR_RTOL)
        try:
            t_last, y_last, yp_last = float(rec.last("T")), rec.last("Y").copy(), rec.last("YP").copy()
            r0 = loose.init(t_last, y_last, yp_last)
            if not r0.success:
                return None
            sys.start_counter(t_last)
            delta = max(t_fail - t_last, 1e-9 * (t_end - t0))
            target = t_fail
            for _ in range(1000):
                target = min(b, target + delta)
                is_out = k < len(grid) and grid[k] <= target
                tout = float(grid[k]) if is_out else target
                r2 = loose.step(tout, b)
                if not r2.success:
                    _fail(sys, cs, r2, rec, SINGULAR_RTOL, formulation, cpu0, wall0, meta, monitor)
                if is_out:
                    out.append(r2.t, r2.y, r2.yp)
                    on_candidate(monitor.check(r2.t, r2.y, L["iq"]))
                    k += 1
                q_ = r2.y[L["iq"]:L["iq"] + sys.nq]
                if r2.t > t_fail and not _singular_diagnosis(sys, cs, q_, cut=RESUME_CUT):
                    break
                if r2.t >= b:
                    break
            r3 = solver.init(float(r2.t), r2.y, r2.yp)
            if not r3.success:
                return None
            sys.start_counter(float(r2.t))
            passages.append((t_fail, float(r2.t), SINGULAR_RTOL))
            return k
        finally:
            loose.close()  # its SUNDIALS objects, now (passages may be many)

    bps = [(b, jump) for b, jump in cs.breakpoints if t0 < b < t_end]
    grid = OutputGrid(t0, t_end, output_times, cs.scene.output_interval, [b for b, _ in bps])
    jumps = {b for b, jump in bps if jump}
    t_start = t0 if _resume is None else _resume.time
    bounds = [b for b, _ in bps if b > t_start] + [t_end]
    # a row in memory: t, y, y'; in the file: the stored columns (t, q, v, a, multipliers, 3 energies, inputs)
    row_bytes = (8 * (1 + 2 * L["n"]) if keep == "memory" else
                 8 * (1 + sys.nq + 2 * sys.nv + sys.nc + 3 + len(cs.inputs)))
    check_size(cs, "MBD", len(grid) + 1, row_bytes, keep, output, max_output_bytes)
    meta = dict(method="mbd", formulation=formulation, rtol=rtol,
                atol=atol, velocity_scale=velocity_scale, linear_solver=STRUCTURE[linear_solver_used],
                linear_solver_impl=linear_solver_used, backend=backend_used,
                linear_solver_option=linear_solver, baumgarte=list(baumgarte), t_end=t_end, status="running",
                options=dict(rtol=rtol, atol=atol, formulation=formulation, baumgarte=list(baumgarte), t_end=t_end,
                             output_times=requested_times(output_times),
                             linear_solver=linear_solver, velocity_scale=velocity_scale, max_order=max_order,
                             max_step=max_step, redundant=redundant, singular=singular, max_num_steps=max_num_steps,
                             energy=energy, assembly=assembly, backend=backend, keep=keep),
                assembly=assembled.as_meta(), redundant_rows=red_meta.get("redundant_rows", []),
                **{k: v for k, v in red_meta.items() if k != "redundant_rows"})
    if _resume is not None:
        meta["resumed"] = _resume.note

    rec = RunRecorder(cs, buffers=row_buffers(L), rows=len(grid) + 1,
                      columns=lambda lo, hi: columns(sys, cs, rec.buf, lo, hi),
                      shapes=stored_shapes(cs), meta=meta, output=output, flush_seconds=flush_seconds, keep=keep,
                      derive=Deriver(system=sys))
    out = _Rows(rec)
    if _resume is not None:
        q, v = _resume.q, _resume.v
        a, lam = accelerations(sys, cs, t_start, q, v)
        y0, yp0 = _pack(sys, t_start, q, v, a, lam, energy=_resume.energy(L))
        monitor = PassageMonitor(sys, q, dof.DENSE_LIMIT)
        rec.seed_last({"T": np.float64(t_start), "Y": y0, "YP": yp0})
    else:
        out.append(t0, y0, yp0)
    solver = make_solver(rtol)  # freed on every way out (close() below), not when an exception's frames go
    init = solver.init(t_start, y0, yp0)
    if not init.success:
        solver.close()
        raise SolverError(f"IDA could not start at t = {t_start:g} s: {init.message}")
    sys.start_counter(t_start)
    reinits, hit = 0, []
    k = grid.count_upto(t_start)  # index of the next output in grid

    from ..stream import RunInterrupted, catch_interrupt, interrupted_message

    interrupted = False
    try:
        with catch_interrupt() as stop_flag:
            rec.interrupt = stop_flag
            rec.start(copy_from=None if _resume is None else _resume.store)
            try:
                for b in bounds:
                    kend = grid.count_upto(b)  # the outputs up to b
                    while k < kend:
                        rec.make_room()
                        upto = min(kend, k + rec.room())
                        k1, status, code, r = solver.advance(grid.values(k, upto), 0, upto - k, b, out,
                                                             monitor.active, DEPTH)
                        k += k1
                        if status < 0:
                            q_fail = np.asarray(r.y)[L["iq"]:L["iq"] + sys.nq]
                            if singular == "relax" and rtol < SINGULAR_RTOL and len(passages) < 10000 and (
                                    _singular_diagnosis(sys, cs, q_fail) or
                                    (monitor.passages and _singular_diagnosis(sys, cs, q_fail, cut=NEAR_CUT))):
                                k_next = cross_singular(r, k, b)
                                if k_next is not None:
                                    k = k_next
                                    continue
                            _fail(sys, cs, r, rec, rtol, formulation, cpu0, wall0, meta, monitor)
                        if status == CANDIDATE:
                            on_candidate(monitor.confirm(code, float(rec.last("T"))))
                        if progress:
                            progress((float(rec.last("T")) - t0) / (t_end - t0))
                        if stop_flag.requested:
                            raise _Stop
                    sys.settle_counter(b)
                    if b < t_end:
                        hit.append((b, float(rec.last("T"))))
                        if b in jumps:  # a jump in a drive law: accelerations and multipliers jump, restart BDF
                            yb = rec.last("Y")
                            qb, vb = yb[L["iq"]:L["iq"] + sys.nq], yb[L["iv"]:L["iv"] + sys.nv]
                            ab, lb = accelerations(sys, cs, b, qb, vb)
                            y1, yp1 = _pack(sys, b, qb, vb, ab, lb, energy=yb)
                            r = solver.init(b, y1, yp1)
                            if not r.success:
                                raise SolverError(f"IDA could not restart at the breakpoint t = {b:g} s: {r.message}")
                            sys.start_counter(b)
                            reinits += 1
            except _Stop:
                interrupted = True
    except SolverError as e:
        part = e.partial if e.partial is not None else rec.result({}, meta)
        rec.close(part, "failed", str(e))
        raise
    except BaseException:
        rec.abort()
        raise
    finally:
        solver.close()
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    stats = dict(sys.counts, cpu_time=cpu, wall_time=wall, reinitializations=reinits,
                 breakpoints=[b for b, _ in hit], breakpoints_reached=[t for _, t in hit],
                 redundancy_check_cpu=cpu_check, singular_passages=[list(p) for p in passages],
                 singular_configurations=[list(p) for p in monitor.passages],
                 singular_candidates=monitor.candidates, singular_monitor_evaluations=list(monitor.evaluations()),
                 **solver.stats())
    meta["status"] = "interrupted" if interrupted else "ok"
    if monitor.passages:
        from ..errors import SingularPassageWarning

        meta["singular_note"] = monitor.message(cs.scene.name, formulation, passages)
        warnings.warn(meta["singular_note"], SingularPassageWarning, stacklevel=3)
    res = rec.result(stats, meta)
    if interrupted:
        t_stop = float(rec.last("T"))
        msg = interrupted_message(cs.scene.name, "MBD", t_stop, rec.rows, rec.output)
        rec.close(res, "interrupted", msg)
        raise RunInterrupted(msg, time=t_stop, partial=res, output=rec.output)
    msg = energy_check(res, cs, formulation, rtol, atol, energy, velocity_scale)
    if msg:
        res.meta.update(status="failed", error=msg)
        rec.close(res, "failed", msg)
        raise SolverError(msg, time=res.stats["energy_balance_worst_time"], partial=res)
    rec.close(res, "ok")
    return res


def row_buffers(L: dict) -> dict[str, tuple]:
    """The RunRecorder buffers of an MBD run of layout L: times, y, y'."""
    return {"T": (), "Y": (L["n"],), "YP": (L["n"],)}


def columns(sys, cs: CompiledScene, B: dict, lo: int, hi: int) -> dict:
    """The stored columns (columns.STORED) of buffer rows lo .. hi - 1 of an MBD run."""
    L = sys.layout
    T, Y, YP = B["T"][lo:hi], B["Y"][lo:hi], B["YP"][lo:hi]
    zeros = np.zeros(hi - lo)
    return {"t": T, "q": Y[:, L["iq"]:L["iq"] + sys.nq], "v": Y[:, L["iv"]:L["iv"] + sys.nv],
            "a": YP[:, L["iv"]:L["iv"] + sys.nv], "multipliers": Y[:, L["il"]:L["il"] + sys.nc],
            "energy/work": Y[:, L["iw"]] if L["iw"] >= 0 else zeros,
            "energy/dissipated": Y[:, L["id"]] if L["id"] >= 0 else zeros, "energy/penalty": zeros,
            **input_columns(cs, B, lo, hi)}


class _Rows:
    """A RunRecorder's buffers T, Y, YP as the integrators write them (ida_backends.Outputs):
    rows 0 .. count - 1; committed to the recorder as they come."""

    def __init__(self, rec):
        self.rec = rec

    T = property(lambda self: self.rec.buf["T"])
    Y = property(lambda self: self.rec.buf["Y"])
    YP = property(lambda self: self.rec.buf["YP"])

    @property
    def count(self) -> int:
        return self.rec.count

    @count.setter
    def count(self, n: int) -> None:
        self.rec.commit(n - self.rec.count)

    def append(self, t, y, yp) -> None:
        if self.rec.room() <= 0:
            self.rec.make_room()
        i = self.rec.count
        self.T[i], self.Y[i], self.YP[i] = t, y, yp
        self.rec.commit(1)


# The a-posteriori check of every MBD run: the energy balance K + V - W + D (drive work W and
# damper dissipation D integrated with the DAE) is constant in an exact solution, whatever the
# scene. Measured (largest drift / energy scale): GGL 2.4e-6 .. 4e-4 at rtol 1e-6 on the built-in
# scenes (the four-bar chain 2.7e-4), 0.14 on the squeezer at the paper's 1e-3 (63 rad of phase
# error over 0.5 s); index-3 0.1-0.34 on the squeezer at rtol 1e-6 (its velocities are not
# error-controlled through scikit-sundae), index-1 and index-3 0.084 on the four-bar chain at 1e-6
# (B0 2 m off, the oracle's chain moves 20 m), index-1 0.94 on the pendulum at 1e-3.
ENERGY_WARN = 0.01    # an AccuracyWarning above this share of the energy scale
ENERGY_RAISE = 0.05   # a SolverError above this one (energy="raise", the default)


def energy_check(res: Result, cs: CompiledScene, formulation: str, rtol: float, atol: float | None,
                 mode: str, velocity_scale: float = 1.0) -> str:
    """stats["energy_balance_error"] (largest |balance - balance(t0)| / energy scale, the scale being
    max|K| + max|V - V0| + max|W| + max|D|) and its time; a warning or the message of a SolverError.
    A drift within 10 x what the tolerances allow is not reported: the position tolerance times the
    forces (atol x (sum m |g| + the springs' largest forces): a short run whose motion is below the
    tolerance) plus the kinetic energy the velocity tolerance cannot resolve (sum m x atol_v^2: a
    scene at rest without gravity or springs, whose balance is all rounding)."""
    E = res.derived("energy", "springs").energy
    bal, V = E.balance, E.potential
    b0, V0 = bal[0], V[0]
    bmax, k = -math.inf, 0
    names = res.names["springs"]
    peaks = []  # per block: max |K|, |V - V0|, |W|, |D| and each spring's max |tension|
    for lo, hi in res.row_blocks():  # maxima block by block (NaN propagates, as np.max over the run)
        b = np.abs(bal[lo:hi] - b0)
        i = int(np.argmax(b))
        if b[i] > bmax or (b[i] != b[i] and bmax == bmax):  # the first largest (or NaN), as np.argmax
            bmax, k = float(b[i]), lo + i
        cols = [E.kinetic[lo:hi], V[lo:hi] - V0, E.work[lo:hi], E.dissipated[lo:hi]]
        peaks.append(np.max(np.abs(np.stack(cols + [res.spring(n).force[lo:hi] for n in names])), axis=1))
    peak = np.max(peaks, axis=0).tolist()
    scale = sum(peak[:4])
    share = float(bmax / scale) if scale > 0 and len(res) else 0.0
    a_pos = rtol * length_scale(cs) if atol is None else float(atol)
    key = "energy-check-constants"
    if key not in cs.memo:  # sum m |g| and sum m of the scene
        mass = sum(bd.mass for bd in cs.model.bodies)
        cs.memo[key] = (float(np.linalg.norm(cs.model.gravity)) * mass, mass)
    weight, mass = cs.memo[key]
    forces = weight + sum(peak[4:])
    e_tol = a_pos * forces + mass * (a_pos * velocity_scale) ** 2
    res.stats.update(energy_balance_error=share, energy_balance_worst_time=float(res.t[k]) if len(res) else 0.0,
                     energy_balance_tolerance=e_tol)
    if mode == "off" or share <= ENERGY_WARN or max(bmax, 0.0) <= 10.0 * e_tol:
        return ""
    hint = {"index3": "index-3 does not control the velocities' error (IDA cannot: with them in its error test it "
                      "fails at the first step): use formulation 'ggl'",
            "index1": "index-1 drifts off the position constraints: use formulation 'ggl' (or Baumgarte terms)"}.get(
        formulation, "tighten rtol")
    msg = (f"the MBD run of scene {cs.scene.name!r} (formulation {formulation!r}, rtol {rtol:g}) does not keep its "
           f"energy balance: K + V - W + D moved by {bmax:.3g} J = {share:.1%} of the energy scale "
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


def _fail(sys, cs: CompiledScene, r, rec, rtol, formulation, cpu0, wall0, meta, monitor):
    """IDA gave up: raise a SolverError with the time, step size, flag and the worst components,
    carrying the Result up to the last good output (with the singular passages seen before it:
    after one, the branch the run failed on is not guaranteed to be the physical one)."""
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
    C = sys.constraints(y[L["iq"]:L["iq"] + sys.nq], t_fail)
    jname, jval = worst_joint(cs, C)
    singular = _singular_diagnosis(sys, cs, y[L["iq"]:L["iq"] + sys.nq])
    t_last = float(rec.last("T"))
    partial = rec.result(dict(counts, cpu_time=time.process_time() - cpu0, wall_time=time.perf_counter() - wall0,
                           singular_configurations=[list(p) for p in monitor.passages],
                           singular_candidates=monitor.candidates),
                      dict(meta, method="mbd", formulation=formulation, rtol=rtol, status="failed", error=r.message,
                           **({"singular_passage": t_fail} if singular else {}),
                           **({"singular_note": monitor.message(cs.scene.name, formulation)} if monitor.passages
                              else {})))
    before = ""
    if monitor.passages:
        ts = ", ".join(f"{p[0]:.4g}" for p in monitor.passages[:5]) + (", ..." if len(monitor.passages) > 5 else "")
        before = (f" The run had passed {len(monitor.passages)} singular configuration(s) before (t = {ts} s): the "
                  "branch it failed on is not guaranteed to be the physical one.")
    if singular:
        raise SolverError(
            f"IDA stalled at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}) in a singular configuration "
            f"of scene {cs.scene.name!r}: {singular}. There the multipliers are not unique and the mechanism may "
            f"change branch; formulation {formulation!r}, rtol {rtol:g}. Results up to t = {t_last:.6g} s are in "
            ".partial; a looser rtol (larger steps) may step across the passage, the FE path passes it by design."
            + before, time=t_fail, partial=partial)
    raise SolverError(
        f"IDA failed at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}: {r.message}) with "
        f"formulation {formulation!r}, rtol {rtol:g}. Largest residual components at t + h: {names}; largest "
        f"constraint violation: joint {jname!r} ({jval:.3g} m). Try a looser rtol, another formulation, "
        f"or check the scene near t = {t_fail:.6g} s (results up to t = {t_last:.6g} s are in .partial)." + before,
        time=t_fail, partial=partial)


def _singular_diagnosis(sys, cs: CompiledScene, q: np.ndarray, cut: float = 1e-3) -> str:
    """'' unless q is (close to) a singular configuration: G has singular values below ``cut`` x
    the largest beyond the rows the DAE removed; then a sentence that says how many."""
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
