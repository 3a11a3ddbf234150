"""The MBD path: joints as algebraic constraints with multipliers, integrated by SUNDIALS IDA
(variable-order BDF), driven from C++ (``backend="native"``, the default) or through
scikit-sundae's Python interface (``backend="sksundae"``): ida_backends.py. Residual and
Jacobian are one call into C++ each; this module drives the run (consistent start, redundant
rows, breakpoints and restarts, singular passages) through recorder.run and recorder.finish
(streaming, Ctrl-C, the Result); ida_checks.py holds the energy check and the report of a failure.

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

import functools
import math
import time
import warnings
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..errors import SolverError
from ..model import FORMULATIONS, CompiledScene
from .mbd_rows import Rows, columns, row_buffers
from .recorder import OutputGrid, RunRecorder, check_size, finish, output_grid, requested_times, run, stored_shapes
from ..columns import Deriver
from ..result import Result
from . import assembly as asm, dof
from .constraints import jacobian, length_scale
from .ida_backends import CANDIDATE, LINEAR_SOLVERS, STRUCTURE, choose_backend, implementation, make_integrator, pack
from .ida_checks import ENERGY_RAISE, ENERGY_WARN, energy_check, raise_failure
from .driver_pool import DriverPool
from .singular import DEPTH, PassageMonitor, diagnosis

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
    a, lam = sys.accelerations(t0, q, v)
    for x in (q, v, a, lam):
        x.setflags(write=False)  # shared by every run of this start
    cs.memo[key] = start = (q, v, a, lam, assembled, removed, red_meta, cpu_check)
    return start


def start_vectors(cs: CompiledScene, sys, formulation: str, baumgarte, t0: float, assembly: str, redundant: str,
                  q, v, a, lam) -> tuple[np.ndarray, np.ndarray]:
    """IDA's y, y' at the consistent start (q, v, a, lambda of consistent_start with these options),
    packed once per compiled scene and options (cs.memo; read-only: the runs copy them)."""
    key = ("mbd-start-vectors", formulation, tuple(map(float, baumgarte)), float(t0), assembly, redundant)
    if key not in cs.memo:
        y0, yp0 = pack(sys, t0, q, v, a, lam)
        for x in (y0, yp0):
            x.setflags(write=False)
        cs.memo[key] = (y0, yp0)
    return cs.memo[key]


def consistent_state(sys: "_core.DaeSystem", cs: CompiledScene, t: float, q: np.ndarray, v: np.ndarray,
                     *, exact=(), tol: float = 1e-12, max_iter: int = 50):
    """Project (q, v) onto the position and velocity constraints (mass-weighted least change of the
    bodies not in ``exact``, solvers/assembly.py) and solve the accelerations and multipliers at t.
    Returns q, v, a, lambda."""
    q, v, _ = asm.project(sys, cs, t, q, v, exact=exact, tol=tol, max_iter=max_iter)
    a, lam = sys.accelerations(t, q, v)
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


def check_options(*, formulation: str, linear_solver: str, singular: str, energy: str, redundant: str,
                  rtol: float, jacobian: str = "exact") -> None:
    """A SolverError for an option of solve() that names no choice it has, or an rtol it cannot meet."""
    check_jacobian(jacobian)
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


def set_jacobian(sys, jacobian: str) -> None:
    """The Newton matrix IDA iterates with (option ``jacobian``): "exact" (dF/dy + cj dF/dy') or
    "first-order" (without the joints' second-order terms: d(G^T lambda)/dq, d(G v)/dq, d(G a)/dq,
    d gamma/d(q, v); DaeLayout::first_order). The residual is the same, so is the solution Newton
    converges to within IDA's tests; the matrix changes how fast it converges and what a Jacobian
    costs (benchmarks/native_ida.md, "The first-order Newton matrix")."""
    check_jacobian(jacobian)
    sys.first_order_jacobian = jacobian == "first-order"


def check_jacobian(jacobian: str) -> None:
    if jacobian not in ("exact", "first-order"):
        raise SolverError(f"unknown jacobian={jacobian!r}: 'exact' (the Newton matrix dF/dy + cj dF/dy') or "
                          "'first-order' (without the joints' second-order terms: cheaper Jacobians, the same "
                          "solution, maybe more Newton iterations)")


def share_sparsity(cs: CompiledScene, sys, formulation: str, alpha: float, beta: float, removed,
                   jacobian: str = "exact") -> None:
    """The sparse Jacobian's pattern of sys: found once per compiled scene and options (cs.memo), then
    handed to every later run's system."""
    key = ("sparsity", FORMULATIONS[formulation], float(alpha), float(beta), tuple(removed), jacobian)
    pattern = cs.memo.get(key)
    if pattern is None:
        cs.memo[key] = pattern = sys.sparsity()
        for x in pattern:
            x.setflags(write=False)  # shared by every run of the scene
    else:
        sys.set_sparsity(*pattern)


def solve(cs: CompiledScene, *, rtol: float = 1e-6, atol: float | None = None, formulation: str = "ggl",
          baumgarte: tuple[float, float] = (0.0, 0.0), t_end: float | None = None,
          output_times: Sequence[float] | None = None, linear_solver: str = "auto",
          velocity_scale: float = 1.0, max_order: int = 5, max_step: float = 0.0,
          redundant: str = "remove", singular: str = "relax",
          progress: Callable[[float], None] | None = None, output=None,
          flush_seconds: float | None = None, max_num_steps: int = 10 ** 7, energy: str = "raise",
          assembly: str = "raise", backend: str = "native", keep: str = "memory",
          max_output_bytes: float = MAX_OUTPUT_BYTES, jacobian: str = "exact", _resume=None) -> Result:
    """Integrate a compiled scene on the MBD path; see the module docstring. ``output``, ``keep``:
    twinbody.solvers.recorder (``keep="file"``: the Result reads from the file)."""
    check_options(formulation=formulation, linear_solver=linear_solver, singular=singular, energy=energy,
                  redundant=redundant, rtol=rtol, jacobian=jacobian)
    backend_used = choose_backend(backend)

    t0 = 0.0
    t_end = float(cs.scene.t_end if t_end is None else t_end)
    if not t_end > t0:
        raise SolverError(f"t_end must be > {t0:g} s, got {t_end!r}")
    alpha, beta = baumgarte
    wall0, cpu0 = time.perf_counter(), time.process_time()
    q, v, a, lam, assembled, removed, red_meta, cpu_check = consistent_start(cs, formulation, baumgarte, t0,
                                                                             assembly, redundant)
    # a driver kept by the last run of these options (DriverPool), else a new system and driver
    pool_key = None if _resume is not None or backend_used != "native" else DriverPool.key(
        formulation, float(alpha), float(beta), tuple(removed), jacobian, float(rtol), atol, velocity_scale,
        linear_solver, max_order, max_step, type(max_num_steps), max_num_steps, float(t_end), INDEX3_ERROR_TEST,
        ALGEBRAIC_ATOL, SPARSE_CROSSOVER)
    kept = DriverPool.take(cs, pool_key)
    if kept is None:
        sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], float(alpha), float(beta), removed)
        set_jacobian(sys, jacobian)
        solver = None
    else:
        sys, solver = kept.sys, kept.solver
        sys.begin_run()
        solver.begin_run()
    make_solver, linear_solver_used = integrator_maker(
        cs, sys, formulation=formulation, rtol=rtol, atol=atol, velocity_scale=velocity_scale, backend=backend_used,
        linear_solver=linear_solver, max_order=max_order, max_step=max_step, max_num_steps=max_num_steps, t0=t0,
        t_end=t_end)
    if kept is None and (STRUCTURE[linear_solver_used] == "sparse" or linear_solver_used == "eigen-schur"):
        share_sparsity(cs, sys, formulation, alpha, beta, removed, jacobian)  # (its blocks: the pattern)
    L = sys.layout
    try:  # the driver is freed on every way out (here, and close() below) but into the pool, not when an
        # exception's frames go
        y0, yp0 = start_vectors(cs, sys, formulation, baumgarte, t0, assembly, redundant, q, v, a, lam)

        monitor = PassageMonitor(sys, q, dof.DENSE_LIMIT, memo=cs.memo)
        bps = [(b, jump) for b, jump in cs.breakpoints if t0 < b < t_end]
        grid = output_grid(cs, t0, t_end, output_times, [b for b, _ in bps])
        t_start = t0 if _resume is None else _resume.time
        # a row in memory: t, y, the accelerations; in the file: the stored columns (t, q, v, a, multipliers,
        # 3 energies, inputs)
        row_bytes = (8 * (1 + L["n"] + sys.nv) if keep == "memory" else
                     8 * (1 + sys.nq + 2 * sys.nv + sys.nc + 3 + len(cs.inputs)))
        check_size(cs, "MBD", len(grid) + 1, row_bytes, keep, output, max_output_bytes)
        meta = dict(method="mbd", formulation=formulation, rtol=rtol,
                    atol=atol, velocity_scale=velocity_scale, linear_solver=STRUCTURE[linear_solver_used],
                    linear_solver_impl=linear_solver_used, backend=backend_used,
                    linear_solver_option=linear_solver, baumgarte=list(baumgarte), t_end=t_end, status="running",
                    options=dict(rtol=rtol, atol=atol, formulation=formulation, baumgarte=list(baumgarte), t_end=t_end,
                                 output_times=requested_times(grid),
                                 linear_solver=linear_solver, velocity_scale=velocity_scale, max_order=max_order,
                                 max_step=max_step, redundant=redundant, singular=singular, max_num_steps=max_num_steps,
                                 energy=energy, assembly=assembly, backend=backend, keep=keep, jacobian=jacobian),
                    assembly=assembled.as_meta(), redundant_rows=red_meta.get("redundant_rows", []),
                    **{k: v for k, v in red_meta.items() if k != "redundant_rows"})
        if _resume is not None:
            meta["resumed"] = _resume.note

        rec = RunRecorder(cs, buffers=row_buffers(L, sys.nv), rows=len(grid) + 1,
                          columns=functools.partial(columns, sys, cs),
                          shapes=stored_shapes(cs), meta=meta, output=output, flush_seconds=flush_seconds, keep=keep,
                          derive=Deriver(system=sys))
        out = Rows(rec, L["iv"], sys.nv)
        if _resume is not None:
            q, v = _resume.q, _resume.v
            a, lam = sys.accelerations(t_start, q, v)
            y0, yp0 = pack(sys, t_start, q, v, a, lam, energy=_resume.energy(L))
            monitor = PassageMonitor(sys, q, dof.DENSE_LIMIT)
            rec.seed_last({"T": np.float64(t_start), "Y": y0, "YP": yp0})
        else:
            out.append(t0, y0, yp0)
        if solver is None:
            solver = make_solver(rtol)
    except BaseException:
        if solver is not None:
            solver.close()
        raise
    init = solver.init(t_start, y0, yp0)
    if not init.success:
        solver.close()
        raise SolverError(f"IDA could not start at t = {t_start:g} s: {init.message}")
    sys.start_counter(t_start)
    stepping = _Stepping(sys, cs, rec, out, solver, make_solver, monitor, grid, grid.count_upto(t_start),
                         bounds=[b for b, _ in bps if b > t_start] + [t_end], jumps={b for b, jump in bps if jump},
                         t0=t0, t_end=t_end, rtol=rtol, formulation=formulation, singular=singular,
                         cpu0=cpu0, wall0=wall0, meta=meta)
    interrupted = True
    try:
        interrupted = run(rec, stepping, progress, copy_from=None if _resume is None else _resume.store)
        ida_stats = solver.stats()
    finally:
        if interrupted or pool_key is None or not DriverPool.keep(cs, pool_key, sys, solver, linear_solver_used):
            solver.close()
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    passages = stepping.passages
    stats = dict(sys.counts, cpu_time=cpu, wall_time=wall, reinitializations=stepping.reinits,
                 breakpoints=[b for b, _ in stepping.hit], breakpoints_reached=[t for _, t in stepping.hit],
                 redundancy_check_cpu=cpu_check, singular_passages=[list(p) for p in passages],
                 singular_configurations=[list(p) for p in monitor.passages],
                 singular_candidates=monitor.candidates, singular_monitor_evaluations=list(monitor.evaluations()),
                 **ida_stats)
    meta["status"] = "interrupted" if interrupted else "ok"
    if monitor.passages:
        from ..errors import SingularPassageWarning

        meta["singular_note"] = monitor.message(cs.scene.name, formulation, passages)
        warnings.warn(meta["singular_note"], SingularPassageWarning, stacklevel=3)
    return finish(rec, stats, meta, method="MBD", t_last=float(rec.last("T")), interrupted=interrupted,
                  check=None if energy == "off" else  # (no check: no energy column derived, no stats)
                  functools.partial(energy_check, cs=cs, formulation=formulation, rtol=rtol, atol=atol, mode=energy,
                                    velocity_scale=velocity_scale),
                  check_time=lambda res: res.stats["energy_balance_worst_time"])


class _Stepping:
    """The integration of an MBD run, as recorder.run drives it: native calls of the integrator over
    the outputs up to each breakpoint, IDA restarted at a breakpoint where a drive law jumps, a stall
    in a singular configuration crossed at SINGULAR_RTOL (singular="relax"), a confirmed singular
    passage refused (singular="error"). Each item: the share of the run done."""

    def __init__(self, sys, cs: CompiledScene, rec, out, solver, make_solver, monitor, grid: OutputGrid, k: int, *,
                 bounds, jumps, t0, t_end, rtol, formulation, singular, cpu0, wall0, meta):
        self.sys, self.cs, self.rec, self.out, self.solver, self.make_solver = sys, cs, rec, out, solver, make_solver
        self.monitor, self.grid, self.k, self.bounds, self.jumps = monitor, grid, k, bounds, jumps
        self.t0, self.t_end, self.rtol, self.formulation, self.singular = t0, t_end, rtol, formulation, singular
        self.cpu0, self.wall0, self.meta = cpu0, wall0, meta
        self.passages = []  # (t_stall, t_resumed, rtol of the crossing)
        self.reinits, self.hit = 0, []  # restarts; (breakpoint, the output time reached there)

    def __iter__(self):
        sys, rec, grid, monitor = self.sys, self.rec, self.grid, self.monitor
        L = sys.layout
        k = self.k  # index of the next output in grid
        for b in self.bounds:
            kend = grid.count_upto(b)  # the outputs up to b
            while k < kend:
                rec.make_room()
                upto = min(kend, k + rec.room())
                k1, status, code, r = self.solver.advance(grid.values(k, upto), 0, upto - k, b, self.out,
                                                          monitor.active, DEPTH)
                k += k1
                if status < 0:
                    q_fail = np.asarray(r.y)[L["iq"]:L["iq"] + sys.nq]
                    if self.singular == "relax" and self.rtol < SINGULAR_RTOL and len(self.passages) < 10000 and (
                            diagnosis(sys, q_fail) or
                            (monitor.passages and diagnosis(sys, q_fail, cut=NEAR_CUT))):
                        k_next = self.cross_singular(r, k, b)
                        if k_next is not None:
                            k = k_next
                            continue
                    self.fail(r, self.rtol)
                if status == CANDIDATE:
                    self.on_candidate(monitor.confirm(code, float(rec.last("T"))))
                yield (float(rec.last("T")) - self.t0) / (self.t_end - self.t0)
            sys.settle_counter(b)
            if b < self.t_end:
                self.hit.append((b, float(rec.last("T"))))
                if b in self.jumps:
                    self.restart(b)

    def fail(self, r, rtol: float):
        raise_failure(self.sys, self.cs, r, self.rec, rtol, self.formulation, self.cpu0, self.wall0, self.meta, self.monitor)

    def restart(self, b: float) -> None:
        """A jump in a drive law at breakpoint b: the accelerations and multipliers jump, restart BDF."""
        r = self.solver.restart(b, self.rec.last("Y"))
        if not r.success:
            raise SolverError(f"IDA could not restart at the breakpoint t = {b:g} s: {r.message}")
        self.sys.start_counter(b)
        self.reinits += 1

    def on_candidate(self, tp) -> None:
        """The monitor confirmed a singular passage at tp since the output before the last one."""
        if tp is not None and self.singular == "error":
            rec = self.rec
            part = rec.result({}, dict(self.meta, status="failed"))
            raise SolverError(
                f"scene {self.cs.scene.name!r} passed a singular configuration at t = {tp:.6g} s (seen at the output "
                f"{float(rec.last('T')):.6g} s): the constraint Jacobian loses rank there, the mobility jumps and the "
                f"motion may change branch (formulation {self.formulation!r}, rtol {self.rtol:g}); singular='error' "
                "stops here. Results up to that output are in .partial; singular='relax' (the default) goes on and "
                "lists the passages in stats['singular_configurations'].", time=tp, partial=part)

    def cross_singular(self, r, k: int, b: float):
        """IDA stalled in a singular configuration: redo the stretch from the last output with the
        looser rtol SINGULAR_RTOL (larger steps step across the passage) until G is regular again
        past the stall, then go on at rtol. Returns the next output index."""
        sys, rec, grid, L = self.sys, self.rec, self.grid, self.sys.layout
        t_fail = float(r.t)
        loose = self.make_solver(SINGULAR_RTOL)
        try:
            t_last, y_last, yp_last = float(rec.last("T")), rec.last("Y").copy(), rec.last("YP").copy()
            r0 = loose.init(t_last, y_last, yp_last)
            if not r0.success:
                return None
            sys.start_counter(t_last)
            delta = max(t_fail - t_last, 1e-9 * (self.t_end - self.t0))
            target = t_fail
            for _ in range(1000):
                target = min(b, target + delta)
                is_out = k < len(grid) and grid[k] <= target
                tout = float(grid[k]) if is_out else target
                r2 = loose.step(tout, b)
                if not r2.success:
                    self.fail(r2, SINGULAR_RTOL)
                if is_out:
                    self.out.append(r2.t, r2.y, r2.yp)
                    self.on_candidate(self.monitor.check(r2.t, r2.y, L["iq"]))
                    k += 1
                q_ = r2.y[L["iq"]:L["iq"] + sys.nq]
                if r2.t > t_fail and not diagnosis(sys, q_, cut=RESUME_CUT):
                    break
                if r2.t >= b:
                    break
            r3 = self.solver.init(float(r2.t), r2.y, r2.yp)
            if not r3.success:
                return None
            sys.start_counter(float(r2.t))
            self.passages.append((t_fail, float(r2.t), SINGULAR_RTOL))
            return k
        finally:
            loose.close()  # its SUNDIALS objects, now (passages may be many)
