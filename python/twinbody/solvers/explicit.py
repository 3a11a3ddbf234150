"""The FE path: joints as penalty spring-dampers, an explicit central-difference stepper in C++.

The same scene as the MBD path; every joint row becomes a penalty spring-damper (paper, eq. 6 for
point coincidence: F = (kp |d| + cp d_hat . d_dot) d_hat, d = x_p1 - x_p2; -G^T (kp C + cp C_dot)
for other rows), the bodies are advanced by central differences with half-step velocities and
lumped masses (paper, eqs. 1-2; the C++ header cpp/include/twinbody/explicit.hpp states the scheme,
the choice of the damping velocity and the energy bookkeeping). Python only plans the penalties
(solvers/penalty.py), drives the C++ loop between output times and builds the Result.

Spatial scenes: bodies carry a unit quaternion and their body-frame angular momentum; the rotation
is the symplectic NO_SQUISH splitting (kick: applied torque; drift: the free rigid body by exact
rotations about the principal axes), which keeps |e| = 1, the free body's angular momentum
exactly and its energy to a bounded O(dt^2). Spatial joints' translational rows (m) and
rotational rows (dimensionless) have their own kp and cp (penalty.py, "Row groups"). Drive laws
are averaged over the kick interval where a jump falls inside it (explicit.hpp).

Options of :func:`solve` (and ``tb.simulate(scene, method="fe", ...)``):

* ``dt``: time step (s). Without ``kp`` the penalties follow from it: the largest stable ones for
  that step with the safety factor (the paper's FE code: "the maximum allowable for a stable
  solution for the time-step used").
* ``kp``: penalty stiffness (N/m; one number or a dict per joint). Then dt = ``safety`` x the
  model's critical step, or the given ``dt``, which must not exceed the critical step. A spatial
  joint's rotational rows get kp I_eff / m_eff (N m/rad: the same penalty frequency), or give the
  joint a pair (kp, kp_rot).
* ``damping_ratio`` (default 0.1): penalty damping as a fraction of each joint's critical damping,
  cp = 2 zeta sqrt(kp m_eff).
* ``safety`` (default 0.9): the fraction of the critical step used.
* ``smoothing``: ramp time (s): drive laws ramp up from 0 and springs' free lengths from their
  initial lengths over that time (the paper's Fig. 8 run, which used 0.0005 s).
  ``smoothing_shape``: "linear" (default, the paper's ramp) or "cosine" ((1 - cos(pi t/T))/2: the
  same duration with zero slope at both ends). A linear ramp of duration T leaves
  |sin(pi f T) / (pi f T)| of a step's oscillation in a mode of frequency f, the cosine ramp a
  fraction falling off as 1/(f T)^2.
* ``follow_masses`` (default: True when kp comes from dt, False when kp is given): the penalties
  soften where a joint's effective mass falls as the configuration changes (every 256 steps, each
  row group's kp and cp scaled by min(1, m_eff(q) / (safety m_eff(q0)))), so that the critical step
  stays above dt; the penalty energy this changes is counted as dissipated (explicit.hpp). The
  robot needs it: its arm's effective mass falls 10x as the arm extends; the squeezer's stays
  within a few % and is left alone. ``stats["kp_end"]`` has the final kp.
* ``equilibrium_start``: pre-load every penalty joint with the reaction the MBD path's consistent
  start computes at t0 (a constant penalty offset -lambda0 / kp), so that step inputs excite no
  penalty oscillation and nothing is delayed.
* ``allow_unstable``: skip the dt <= critical step check (to test the estimate; the instability
  detector still stops the run).
* ``max_dissipation`` (default 0.1; None: off): in a scene without physical dampers, the run also
  stops when the penalty dampers have taken more than this fraction of the energy scale (|K0| +
  |V0| + V_pen0 + |W| + the largest |K| + |V| + V_pen so far): the joints then absorb the motion instead of guiding it
  (the stiff squeezer's 1436 J preload at dt = 4e-6 loses 902 J in 0.05 s and jams; the squeezer,
  robot and four-bar chain lose 5e-4 or less of it).
* ``max_separation`` (m, default 0.1 x the scene's length scale), ``max_angle`` (rad, default 0.1,
  spatial joints' rotational rows) and ``energy_growth`` (default 0.5): the instability criterion.
  The run stops with a SolverError when a joint's penalty deflection exceeds ``max_separation`` or
  ``max_angle``, when the energy balance K~ + V + V_pen - W + D (K~ the scheme's shadow kinetic
  energy, explicit.hpp) has moved by more than ``energy_growth`` x (|K0| + |V0| + V_pen0 + |W| + D +
  |K| + |V| + V_pen), when the dampers feed energy in or the energy runs away, or when the state is
  not finite (checked every 256 steps and at every output: runs of any length). The Result up to
  the last output before that is in ``.partial``.
* ``accuracy`` (default "raise"; "warn", "off"): the a-posteriori check of the run (explicit_checks.accuracy_check:
  the joints' largest deflection and the penalties' largest energy against the scene's length and
  energy scales; an AccuracyWarning above 1e-3, a SolverError with ``.partial`` above 1e-2).
* ``critical_method``: "dense" or "lanczos" (penalty.py; default by the model's size).

Output times are rounded to the nearest step (times in the Result are the step times, at most
dt/2 from the requested ones; on a grid of multiples of dt they coincide, and are reported as
requested). At a drive law's jump, v_n is continuous and a_n and the drive values are the right
limits, as on the MBD path. Velocities in the Result
are full-step velocities v_n = (v_{n-1/2} + v_{n+1/2}) / 2; multipliers are the penalty forces
actually applied at that step (damping on the lagged half-step velocity), so ``res.joint(name).force``
is the raw penalty reaction; ``res.joint(name).violation`` is the penalty deflection |C - c| (m,
Euclidean over the joint's translational rows: the distance between the joint's points when c = 0);
``res.stats["max_angle_deflection"]`` holds the largest rotational deflection per spatial joint (rad).
"""
from __future__ import annotations

import functools
import math
import time
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..errors import SolverError
from ..model import CompiledScene, compile_scene
from .recorder import OutputGrid, RunRecorder, finish, input_columns, output_grid, requested_times, run, stored_shapes
from ..columns import Deriver
from ..result import Result
from ..scenes.registry import load_scene
from ..scenes.scene import Scene
from .assembly import assemble, judge
from .constraints import length_scale
from . import penalty
from .penalty import PenaltyPlan, plan_penalties
from .explicit_checks import Deflections, EnergyMaxima, accuracy_check, failure_message

DEFAULT_DAMPING_RATIO = 0.1
DEFAULT_SAFETY = 0.9
DEFAULT_ENERGY_GROWTH = 0.5
SEPARATION_FRACTION = 0.1  # default max_separation as a fraction of the scene's length scale
DIRECTION_FLOOR = 1e-10    # eq. 6's damping direction: |e|^2 + eps^2, eps this x the length scale
MAX_ANGLE = 0.1            # rad: default limit of a spatial joint's rotational penalty deflection
CALL_SECONDS = 0.05  # a C++ run call returns after this much wall time at the latest (without progress)
MAX_STEPS = 1e9          # runs of more steps are refused unless max_steps is raised (guard rails)
MAX_OUTPUT_BYTES = 8e9   # ... and runs whose outputs would take more memory than this
LONG_STEPS = 5e7         # runs of more steps get a cost estimate on stderr before they start
DEFAULT_MAX_DISSIPATION = 0.1  # of the energy scale; scenes with physical dampers are not checked


class _Setup:
    """Everything a run needs before the first step (shared by solve() and describe())."""

    def __init__(self, scene, *, dt, kp, damping_ratio, safety, smoothing, equilibrium_start, method=None,
                 smoothing_shape="linear", assembly="raise"):
        if isinstance(scene, CompiledScene):  # simulate() compiled it already (a pickle of the scene saved)
            scene = scene if smoothing is None else scene.scene
        elif not isinstance(scene, Scene):
            scene = load_scene(scene)
        if smoothing is not None and not (smoothing > 0 and math.isfinite(smoothing)):
            raise SolverError(f"smoothing must be a ramp time > 0 s (or None), got {smoothing!r}")
        if smoothing_shape not in ("linear", "cosine"):
            raise SolverError(f"smoothing_shape must be 'linear' (the paper's ramp) or 'cosine', got {smoothing_shape!r}")
        self.cs: CompiledScene = scene if isinstance(scene, CompiledScene) else compile_scene(
            scene, startup_ramp=smoothing, spring_ramp=smoothing, ramp_shape=smoothing_shape)
        # a stepper of an earlier run of this compiled scene (released()), else a new one (0.08-0.14 ms)
        idle = self.cs.memo.setdefault(("fe", "idle steppers"), [])
        try:
            self.sys = idle.pop()
        except IndexError:
            try:
                self.sys = _core.ExplicitSystem(self.cs.model)
            except ValueError as e:  # what the stepper does not support (spatial bodies, actuators)
                raise SolverError(f"scene {self.cs.scene.name!r}: {e}; use method='mbd'") from None
        self.t0 = 0.0
        # the start and the plan depend on the scene and these options alone: once per compiled scene
        key = ("fe-setup", dt, repr(sorted(kp.items())) if isinstance(kp, dict) else repr(kp), damping_ratio,
               safety, bool(equilibrium_start), method, assembly)
        hit = self.cs.memo.get(key)
        if hit is not None:
            self.q0, self.v0, self.lam0, self.assembly, self.plan = hit
            judge(self.assembly, assembly)  # its warning, again
            return
        self.q0, self.v0, self.lam0, self.assembly = initial_state(self.cs, self.sys, self.t0,
                                                                   need_lambda=equilibrium_start, assembly=assembly)
        self.plan: PenaltyPlan = plan_penalties(
            self.sys, self.cs, self.q0, self.v0, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety,
            lam0=self.lam0 if equilibrium_start else None, t0=self.t0, method=method)
        for x in (self.q0, self.v0) + ((self.lam0,) if self.lam0 is not None else ()):
            x.setflags(write=False)  # shared by every run of this set-up
        self.cs.memo[key] = (self.q0, self.v0, self.lam0, self.assembly, self.plan)

    def release(self) -> None:
        """The stepper back to the compiled scene's idle ones once a run is over: configure() sets
        everything a run reads (penalties, limits, policy, reset()), so the next run of any options
        starts from the same state as on a new stepper (bit for bit: tests/test_fe_stepper.py).
        solve() alone releases (a Simulation keeps its stepper and its inputs); a pop per run, so
        runs in threads at the same time never share one."""
        idle = self.cs.memo[("fe", "idle steppers")]
        if len(idle) < 4:
            idle.append(self.sys)


def configure(S: _Setup, *, max_separation, energy_growth, max_angle, max_dissipation, follow_masses,
              generic) -> tuple[float, bool]:
    """The stepper of a set-up given its penalties, limits and policy, and reset to the start (a
    run's or a Simulation's); returns (max_separation used, follow_masses used)."""
    cs, sys, plan = S.cs, S.sys, S.plan
    sep = SEPARATION_FRACTION * length_scale(cs) if max_separation is None else float(max_separation)
    follow = plan.policy == "dt" if follow_masses is None else bool(follow_masses)
    sys.set_penalty(plan.kp_rows, plan.cp_rows, plan.offset, bool(generic))
    sys.set_follow(follow, plan.safety)
    # the energy scale's floor: lifting the scene by its length scale (a pendulum released at rest
    # at its potential's datum starts with no energy, yet moves)
    floor = sum(b.mass for b in cs.scene.bodies) * float(np.linalg.norm(cs.scene.gravity)) * length_scale(cs)
    sys.set_limits(sep, float(energy_growth), DIRECTION_FLOOR * length_scale(cs), float(max_angle),
                   1e300 if max_dissipation is None else float(max_dissipation), floor)
    sys.reset(S.t0, S.q0, S.v0, plan.dt)
    return sep, follow


def derive_system(cs: CompiledScene):
    """The DaeSystem that FE Results derive their groups with (energies, reactions: Deriver), made
    once per compiled scene (0.1 ms of a short call's fixed cost)."""
    key = ("fe", "derive system")
    if key not in cs.memo:
        cs.memo[key] = _core.DaeSystem(cs.model)
    return cs.memo[key]


def initial_state(cs: CompiledScene, sys, t0: float, *, need_lambda: bool, assembly: str = "raise"):
    """The scene's initial state assembled onto the joints as on the MBD path (solvers/assembly.py:
    nothing moves when the joints are closed, exact bodies are kept, what moved is reported and
    judged); with ``need_lambda`` also the MBD multipliers at t0. Returns q, v, lambda, the report."""
    dae = _core.DaeSystem(cs.model)
    q, v, report = assemble(dae, cs, t0, mode=assembly)
    lam = dae.accelerations(t0, q, v)[1] if need_lambda else None
    return q, v, lam, report


def solve(scene, *, dt: float | None = None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO,
          safety: float = DEFAULT_SAFETY, smoothing: float | None = None, smoothing_shape: str = "linear",
          equilibrium_start: bool = False, t_end: float | None = None, output_times: Sequence[float] | None = None,
          progress: Callable[[float], None] | None = None, allow_unstable: bool = False,
          max_separation: float | None = None, energy_growth: float = DEFAULT_ENERGY_GROWTH,
          max_dissipation: float | None = DEFAULT_MAX_DISSIPATION,
          generic: bool = False, critical_method: str | None = None, max_angle: float = MAX_ANGLE,
          follow_masses: bool | None = None, output=None, flush_seconds: float | None = None,
          max_steps: float = MAX_STEPS, max_output_bytes: float = MAX_OUTPUT_BYTES,
          accuracy: str = "raise", assembly: str = "raise", keep: str = "memory", _resume=None) -> Result:
    """Run a scene (a Scene, a built-in scene's name or simulate()'s CompiledScene) on the FE path
    (module docstring). ``generic`` routes every joint through the
    core's generic joint evaluation instead of the specialised point-coincidence loop (a cross-check).
    ``output``, ``keep``: twinbody.solvers.recorder (``keep="file"``: the Result reads from the file)."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    S = _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
               equilibrium_start=equilibrium_start, method=critical_method, smoothing_shape=smoothing_shape,
               assembly=assembly)
    cs, sys, plan = S.cs, S.sys, S.plan
    if dt is not None and kp is not None and dt > plan.critical_dt and not allow_unstable:
        raise SolverError(
            f"dt = {dt:.4g} s is above the critical time step of scene {cs.scene.name!r} with these penalties "
            f"(kp = {_kp_text(kp)}, damping ratio {plan.damping_ratio:g}): the largest stable dt is "
            f"{plan.critical_dt:.4g} s ({plan.limit_text}; with the safety factor {plan.safety:g}: "
            f"{plan.safety * plan.critical_dt:.4g} s). Use a smaller dt, a smaller kp, or give only dt so "
            f"that kp follows from it.", time=S.t0)
    t0 = S.t0
    t_end = float(cs.scene.t_end if t_end is None else t_end)
    if not t_end > t0:
        raise SolverError(f"t_end must be > {t0:g} s, got {t_end!r}")
    if accuracy not in ("raise", "warn", "off"):
        raise SolverError(f"unknown accuracy={accuracy!r}: 'raise' (a SolverError when the joints open or the "
                          "penalties hold too much energy, the default), 'warn' (an AccuracyWarning) or 'off'")
    if plan.dt > t_end - t0:
        raise SolverError(f"dt = {plan.dt:.4g} s is longer than the run of scene {cs.scene.name!r} (t_end - t0 = "
                          f"{t_end - t0:g} s): it would not take a single step. Use a dt below the run's length "
                          f"(the critical step is {plan.critical_dt:.4g} s).", time=t0)
    sep, follow = configure(S, max_separation=max_separation, energy_growth=energy_growth, max_angle=max_angle,
                            max_dissipation=max_dissipation, follow_masses=follow_masses, generic=generic)
    h = plan.dt
    bps = np.array([b for b, _ in cs.breakpoints if t0 < b < t_end])
    grid = output_grid(cs, t0, t_end, output_times, bps)
    n_total = int(np.rint((t_end - t0) / h))  # the step of the last output (t_end is one)
    n_out = min(len(grid), n_total + 1)       # rows at most: one per requested time, one per step
    nq, nv, nc = sys.nq, sys.nv, sys.nc
    guard_rails(cs, n_total, n_out, h, nq, nv, nc, max_steps=max_steps, max_output_bytes=max_output_bytes, keep=keep,
                output=output)
    meta = dict(method="fe", dt=h, kp=None if kp is None else _kp_text(kp), damping_ratio=plan.damping_ratio,
                safety=plan.safety, smoothing=smoothing,
                smoothing_shape=smoothing_shape if smoothing else None, equilibrium_start=bool(equilibrium_start),
                generic=bool(generic), follow_masses=follow, t_end=t_end, status="running",
                options=dict(dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
                             smoothing_shape=smoothing_shape, equilibrium_start=equilibrium_start, t_end=t_end,
                             output_times=requested_times(grid),
                             allow_unstable=allow_unstable, max_separation=max_separation,
                             energy_growth=energy_growth, generic=generic, critical_method=critical_method,
                             max_angle=max_angle, follow_masses=follow_masses, max_dissipation=max_dissipation,
                             accuracy=accuracy, assembly=assembly, keep=keep),
                assembly=S.assembly.as_meta(),
                penalty_offset=dict(zip(cs.joint_names, [plan.offset[r0:r0 + n].tolist() for r0, n in cs.joint_rows])),
                velocity="full-step v_n = (v_{n-1/2} + v_{n+1/2})/2; penalty damping uses v_{n-1/2}",
                output_times="nearest step times (at most dt/2 from the requested ones)")
    groups = penalty.row_groups(sys)
    defl, energies = Deflections(cs, groups, length_scale(cs)), EnergyMaxima()
    nj = len(cs.joint_names)

    rec = RunRecorder(cs, buffers=row_buffers(sys, nj), rows=n_out,
                      columns=functools.partial(columns, cs),
                      shapes=stored_shapes(cs, {"joint_violation": (nj,)}), meta=meta,
                      output=output, flush_seconds=flush_seconds, keep=keep,
                      snapshot=lambda: np.concatenate([sys.snapshot(), defl.state(), energies.state()]),
                      derive=Deriver(system=derive_system(cs)),
                      model_options=dict(startup_ramp=smoothing, spring_ramp=smoothing, ramp_shape=smoothing_shape))
    B = rec.buf

    def recorded(c0: int, c1: int, times: np.ndarray) -> None:
        """Rows c0 .. c1 - 1 of the buffers were stepped to: their times, the check's maxima."""
        B["t"][c0:c1] = times
        defl.update(B["sep"][c0:c1], B["e"][c0:c1])
        energies.update(B["tot"][c0:c1])
        rec.commit(c1 - c0)

    rows_iter = _step_rows(grid, t0, h, bps)
    first_steps, first_times = next(rows_iter)
    if _resume is None:
        sys.record_into(*rows_at(B, 0))
        recorded(0, 1, first_times[:1])
        pending = [(first_steps[1:], first_times[1:], int(first_steps[0]))]
    else:
        pending = _resume.skip(sys, (defl, energies), first_steps, first_times, rows_iter)
        rec.seed_last({"t": _resume.time})
    # steps per C++ call: with a progress callback 1 % of the run (the same calls on every machine),
    # else a call returns after CALL_SECONDS or a streamed file's flush interval (Ctrl-C and
    # streaming are served between calls)
    per_call = max(1, n_total // 100) if progress else n_total + 1
    stepping = _Stepping(sys, rec, recorded, _chunks(pending, rows_iter), per_call, n_total)
    interrupted = run(rec, stepping, progress, snapshot_size=len(sys.snapshot()) + defl.size + energies.size,
                      copy_from=None if _resume is None else _resume.store)  # the file before the first step
    failed = sys.status != 0
    stats = dict(steps=int(sys.steps), cpu_time=time.process_time() - cpu0,
                 wall_time=time.perf_counter() - wall0, cpu_time_stepping=stepping.cpu,
                 us_per_step=1e6 * stepping.cpu / max(int(sys.steps), 1), max_separation=sep,
                 energy_growth=float(energy_growth), **plan.as_stats())
    stats["follow_masses"] = follow
    kp_end, _ = sys.penalty_in_use()
    stats["kp_end"] = {name: float(kp_end[r0]) for name, (r0, _) in zip(cs.joint_names, cs.joint_rows)}
    if any(nr for _, nr in groups):
        stats["max_angle"] = float(max_angle)
        stats["max_angle_deflection"] = defl.angle_maxima()
    meta["status"] = "failed" if failed else ("interrupted" if interrupted else "ok")
    if _resume is not None:
        meta["resumed"] = _resume.note
    t_last = float(rec.last("t")[()])

    def failure(res):
        return failure_message(cs, sys, plan, res, dt=dt, kp=kp, sep=sep, max_dissipation=max_dissipation,
                               t_last=t_last, output=rec.output), float(sys.time)

    res = finish(rec, stats, meta, method="FE", t_last=t_last, interrupted=interrupted,
                 failure=failure if failed else None,
                 check=functools.partial(accuracy_check, cs=cs, defl=defl, energies=energies, mode=accuracy, dt=h))
    S.release()  # (a run that raised keeps its stepper: the next run makes a new one)
    return res


class _Stepping:
    """The stepping of an FE run, as recorder.run drives it: the step rows chunk by chunk to the C++
    stepper, at most ``per_call`` steps (and the buffers' room) a call, until the stepper fails
    (sys.status != 0) or the rows end. Each item: the share of the run done. ``cpu``: the stepping's
    CPU time (this thread's: the C++ loop runs on it; BLAS helper threads are not counted)."""

    def __init__(self, sys, rec, recorded: Callable[[int, int, np.ndarray], None], chunks, per_call: int,
                 n_total: int):
        self.sys, self.rec, self.recorded, self.chunks = sys, rec, recorded, chunks
        self.per_call, self.n_total = per_call, n_total
        self.cpu = 0.0

    def __iter__(self):
        sys, rec = self.sys, self.rec
        B = rec.buf
        for steps, times, prev in self.chunks:
            j = 0
            while j < len(steps):
                if rec.room() <= 0:
                    rec.make_room()
                k = min(rec.room(), len(steps) - j,
                        max(1, int(np.searchsorted(steps, steps[j] + self.per_call, side="right")) - j))
                deltas = np.diff(np.concatenate([[prev if j == 0 else steps[j - 1]], steps[j:j + k]]))
                c0 = rec.count
                t_c = time.thread_time()
                got = sys.run(deltas, *rows_at(B, c0), budget=rec.budget(CALL_SECONDS))
                self.cpu += time.thread_time() - t_c
                self.recorded(c0, c0 + got, times[j:j + got])
                j += got
                yield float(steps[j - 1]) / max(self.n_total, 1) if j else 0.0
                rec.make_room()
                if sys.status != 0:
                    return


def row_buffers(sys, nj: int) -> dict[str, tuple]:
    """The RunRecorder buffers of an FE run (the rows stepper.run writes, their times, the joints'
    penalty deflections) of a stepper ``sys`` with nj joints."""
    nq, nv, nc = sys.nq, sys.nv, sys.nc
    return {"t": (), "q": (nq,), "v": (nv,), "a": (nv,), "lam": (nc,), "e": (nc,), "tot": (_core.FE_TOTALS_WIDTH,),
            "sep": (nj,)}


def rows_at(B: dict, i: int) -> tuple:
    """The buffers from row i on, in the order stepper.run and stepper.record_into write them."""
    return B["q"][i:], B["v"][i:], B["a"][i:], B["lam"][i:], B["e"][i:], B["tot"][i:], B["sep"][i:]


def columns(cs: CompiledScene, B: dict, lo: int, hi: int) -> dict:
    """The stored columns (columns.STORED) of buffer rows lo .. hi - 1 of an FE run."""
    return {"t": B["t"][lo:hi], "q": B["q"][lo:hi], "v": B["v"][lo:hi], "a": B["a"][lo:hi],
            "multipliers": B["lam"][lo:hi], "energy/work": B["tot"][lo:hi, 0],
            "energy/dissipated": B["tot"][lo:hi, 1], "energy/penalty": B["tot"][lo:hi, 2],
            "joint_violation": B["sep"][lo:hi], **input_columns(cs, B, lo, hi)}


def _step_rows(grid: OutputGrid, t0: float, h: float, bps: np.ndarray, size: int = 1 << 16):
    """The FE output rows, chunk by chunk: (steps, times). A row per distinct step nearest to a
    requested time (np.rint((t - t0) / h)); its time t0 + step h, except that a requested time (a
    breakpoint first: several requested times may round to its step) that is a step time up to
    rounding (t0 + n dt in floating point) is reported as requested, so that outputs at
    breakpoints carry the laws' right limits as on the MBD path. A chunk ends where the step
    changes, so that every requested time nearest to its rows' step times is in it (plus one
    requested time on either side: the neighbours a search of the whole grid would see)."""
    def step_of(t):  # the step nearest to requested time(s) t (the same in fe_output_rows)
        return np.rint((t - t0) / h).astype(np.int64)

    n = len(grid)
    i0 = 0
    while i0 < n:
        lo = max(0, i0 - 1)
        i1 = min(n, i0 + size)
        vals = grid.values(lo, min(n, i1 + 1))
        if i1 < n and step_of(vals[i1 - lo]) == step_of(vals[i1 - 1 - lo]):
            # the last step's requested times continue past the chunk: take them
            st = step_of(vals)
            while i1 < n and st[i1 - lo] == st[i1 - 1 - lo]:
                other = np.flatnonzero(st[i1 - lo:] != st[i1 - 1 - lo])
                if len(other):
                    i1 += int(other[0])
                    break
                i1 = lo + len(vals)
                if i1 >= n:
                    break
                more = grid.values(i1, min(n, i1 + size))
                vals = np.concatenate([vals, more])
                st = np.concatenate([st, step_of(more)])
        # the distinct steps of vals[i0 - lo:i1 - lo], their times snapped to the breakpoints, then to
        # vals[:i1 + 1 - lo] (one pass in C++: explicit_rows.hpp)
        yield _core.fe_output_rows(vals, i0 - lo, i1 - lo, min(len(vals), i1 + 1 - lo), t0, h, bps)
        i0 = i1


def _chunks(pending: list, rows_iter):
    """(steps, times, the step before them) of the rows still to run: ``pending`` first."""
    prev = None
    for steps, times, p in pending:
        yield steps, times, p
        prev = steps[-1] if len(steps) else p
    for steps, times in rows_iter:
        yield steps, times, prev
        prev = steps[-1]


def guard_rails(cs: CompiledScene, n_steps: int, n_out: int, h: float, nq: int, nv: int, nc: int, *,
                max_steps: float, max_output_bytes: float, keep: str = "memory", output=None) -> None:
    """Refuse absurd requests (more than ``max_steps`` steps, outputs above ``max_output_bytes`` in
    memory or above the free disk space in the file of keep="file") with the estimate and how to
    override; print an estimate for long runs (stderr)."""
    import sys as _sys

    from .recorder import check_size

    nj, ns = len(cs.joint_names), len(cs.spring_names)
    per_row = 8 * (2 * nq + 2 * nv + 2 * nc + 5) + 8 * (nj * 12 + ns * 4 + 16)
    out_bytes = float(n_out) * per_row * 2  # the run's arrays and the derived outputs built from them
    if keep == "file":  # memory holds one chunk; the file the stored columns
        check_size(cs, "FE", n_out, 8 * (1 + nq + 2 * nv + nc + 3 + nj + len(cs.inputs)), keep, output,
                   max_output_bytes)
        out_bytes = 0.0
    if n_steps <= min(max_steps, LONG_STEPS) and out_bytes <= max_output_bytes:
        return  # (the estimate's text costs 20 us: made only when it is needed)
    est = (f"{n_steps:.3g} steps of dt = {h:.3g} s (about {n_steps * 0.3e-6 * max(1, nq / 12):.3g} s of CPU at "
           f"0.3 us per step and 12 coordinates), {n_out} outputs (about {out_bytes / 1e6:.3g} MB)")
    if n_steps > max_steps:
        raise SolverError(f"scene {cs.scene.name!r}: the FE run would take {est}: more than max_steps = "
                          f"{max_steps:.3g}. Use a larger dt, a shorter t_end, or pass max_steps= (CLI "
                          f"--max-steps) to run it anyway.")
    if out_bytes > max_output_bytes:
        raise SolverError(f"scene {cs.scene.name!r}: the outputs of the FE run would not fit: {est}, above "
                          f"max_output_bytes = {max_output_bytes:.3g} B. Ask for fewer output times, stream them with "
                          f"output='run.h5', keep='file' (memory then stays bounded), or pass max_output_bytes= to "
                          "run it anyway.")
    if n_steps > LONG_STEPS:
        print(f"twinbody: FE run of scene {cs.scene.name!r}: {est}", file=_sys.stderr)


def _kp_text(kp) -> str:
    def one(v):
        return f"({float(v[0]):.4g}, {float(v[1]):.4g})" if isinstance(v, (tuple, list)) else f"{float(v):.4g}"

    if isinstance(kp, dict):
        return "{" + ", ".join(f"{k}: {one(v)}" for k, v in kp.items()) + "}"
    return f"{one(kp)} N/m"


def plan(scene, *, dt=None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO, safety: float = DEFAULT_SAFETY,
         smoothing=None, smoothing_shape: str = "linear", equilibrium_start: bool = False,
         critical_method: str | None = None, assembly: str = "raise") -> PenaltyPlan:
    """The penalty parameters and time step a run with these options would use."""
    return _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
                  equilibrium_start=equilibrium_start, method=critical_method, smoothing_shape=smoothing_shape,
                  assembly=assembly).plan


def describe(scene, *, dt=None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO,
             safety: float = DEFAULT_SAFETY, smoothing=None, smoothing_shape: str = "linear",
             equilibrium_start: bool = False, assembly: str = "raise", **_ignored) -> str:
    """A report of the FE path's penalties and critical step (``twinbody check SCENE --method fe``)."""
    S = _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
               equilibrium_start=equilibrium_start, smoothing_shape=smoothing_shape, assembly=assembly)
    p, cs = S.plan, S.cs
    lines = ["FE path (penalty joints, central differences), policy: "
             + ("kp from dt" if p.policy == "dt" else "dt from kp"),
             f"  damping ratio {p.damping_ratio:g} of critical, safety factor {p.safety:g}"
             + (f", {smoothing_shape} smoothing ramp {smoothing:g} s" if smoothing else "")
             + (", equilibrium start (penalty offsets -lambda0/kp)" if equilibrium_start else ""),
             f"  {'joint':<10s} {'m_eff [kg]':>11s} {'kp [N/m]':>11s} {'cp [N s/m]':>11s} "
             f"{'own dt [s]':>11s} {'offset [m]':>11s} {'mode share':>10s}"]
    rot = [j for j in range(len(cs.joint_names)) if np.isfinite(p.kp_rot[j])]
    for j, name in enumerate(cs.joint_names):
        r0, n = cs.joint_rows[j]
        off = float(np.linalg.norm(p.offset[r0:r0 + n]))
        share = p.shares.get(f"joint {name!r}", 0.0)
        lines.append(f"  {name:<10s} {p.m_eff[j]:11.4g} {p.kp[j]:11.4g} {p.cp[j]:11.4g} {p.joint_dt[j]:11.4g} "
                     f"{off:11.3g} {share:10.3f}")
    if rot:
        lines.append(f"  rotational rows: {'joint':<10s} {'I_eff [kg m^2]':>14s} {'kp [N m/rad]':>13s} "
                     f"{'cp [N m s/rad]':>14s}")
        for j in rot:
            lines.append(f"                   {cs.joint_names[j]:<10s} {p.i_eff[j]:14.4g} {p.kp_rot[j]:13.4g} "
                         f"{p.cp_rot[j]:14.4g}")
    for i, name in enumerate(cs.spring_names):
        share = p.shares.get(f"spring {name!r}", 0.0)
        lines.append(f"  spring {name:<3s} {p.spring_m_eff[i]:11.4g} {p.spring_k[i]:11.4g} {p.spring_c[i]:11.4g} "
                     f"{p.spring_dt[i]:11.4g} {'':11s} {share:10.3f}")
    lines.append(f"  critical time step of the model at t0: {p.critical_dt:.5g} s ({p.method}); "
                 f"limited by {p.limiting}, its {p.limited_by} ({100 * p.limiting_share:.0f} % of the critical mode)")
    lines.append(f"  time step used: {p.dt:.5g} s = {p.dt / p.critical_dt:.3f} x critical"
                 + (f"; kp = {p.scale:.3f} x each joint's solo maximum (coupling)" if p.policy == "dt" else ""))
    if dt is not None and kp is not None and dt > p.critical_dt:
        raise SolverError("\n".join(lines) + f"\ndt = {dt:g} s is above the critical time step: the largest stable "
                          f"dt is {p.critical_dt:.4g} s (with the safety factor {p.safety:g}: "
                          f"{p.safety * p.critical_dt:.4g} s); use a smaller dt or a smaller kp", time=S.t0)
    return "\n".join(lines)
