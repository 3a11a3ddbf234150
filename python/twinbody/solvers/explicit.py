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
  ``max_angle``, when the energy balance K + V + V_pen - W + D has moved by more than
  ``energy_growth`` x (|K0| + |V0| + V_pen0 + |W| + D + |K| + |V| + V_pen) (checked every 256 steps),
  or when the state is not finite. The Result up to the last output before that is in ``.partial``.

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

import math
import time
from typing import Callable, Sequence

import numpy as np

from .. import _core
from ..errors import SolverError
from ..model import CompiledScene, compile_scene
from ..result import Result, scene_meta
from ..scene import Scene, load_scene
from .ida import consistent_state, length_scale, output_grid
from . import penalty
from .penalty import PenaltyPlan, plan_penalties

DEFAULT_DAMPING_RATIO = 0.1
DEFAULT_SAFETY = 0.9
DEFAULT_ENERGY_GROWTH = 0.5
SEPARATION_FRACTION = 0.1  # default max_separation as a fraction of the scene's length scale
DIRECTION_FLOOR = 1e-10    # eq. 6's damping direction: |e|^2 + eps^2, eps this x the length scale
MAX_ANGLE = 0.1            # rad: default limit of a spatial joint's rotational penalty deflection
MAX_STEPS = 1e9          # runs of more steps are refused unless max_steps is raised (guard rails)
MAX_OUTPUT_BYTES = 8e9   # ... and runs whose outputs would take more memory than this
LONG_STEPS = 5e7         # runs of more steps get a cost estimate on stderr before they start
_STATUS = {1: "a joint's penalty deflection exceeded max_separation", 2: "the energy balance grew without bound",
           3: "the state is no longer finite (NaN or inf)",
           4: "the penalty dampers absorbed more than max_dissipation of the energy (the joints jammed the motion)"}
DEFAULT_MAX_DISSIPATION = 0.1  # of the energy scale; scenes with physical dampers are not checked


class _Setup:
    """Everything a run needs before the first step (shared by solve() and describe())."""

    def __init__(self, scene, *, dt, kp, damping_ratio, safety, smoothing, equilibrium_start, method=None,
                 smoothing_shape="linear"):
        if not isinstance(scene, Scene):
            scene = load_scene(scene)
        if smoothing is not None and not (smoothing > 0 and math.isfinite(smoothing)):
            raise SolverError(f"smoothing must be a ramp time > 0 s (or None), got {smoothing!r}")
        if smoothing_shape not in ("linear", "cosine"):
            raise SolverError(f"smoothing_shape must be 'linear' (the paper's ramp) or 'cosine', got {smoothing_shape!r}")
        self.cs: CompiledScene = compile_scene(scene, startup_ramp=smoothing, spring_ramp=smoothing,
                                               ramp_shape=smoothing_shape)
        try:
            self.sys = _core.ExplicitSystem(self.cs.model)
        except ValueError as e:  # what the stepper does not support (spatial bodies, actuators)
            raise SolverError(f"scene {self.cs.scene.name!r}: {e}; use method='mbd'") from None
        self.t0 = 0.0
        self.q0, self.v0, self.lam0 = initial_state(self.cs, self.sys, self.t0, need_lambda=equilibrium_start)
        self.plan: PenaltyPlan = plan_penalties(
            self.sys, self.cs, self.q0, self.v0, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety,
            lam0=self.lam0 if equilibrium_start else None, t0=self.t0, method=method)


def initial_state(cs: CompiledScene, sys, t0: float, *, need_lambda: bool, tol: float = 1e-12):
    """The scene's initial state, projected onto the joints (as the MBD path does) only when it does
    not close them already; with ``need_lambda`` also the MBD multipliers at t0 (consistent_state)."""
    q0, v0 = np.asarray(cs.q0, float), np.asarray(cs.v0, float)
    C, Cd, _ = sys.joint_values(q0, v0)
    scale = length_scale(cs)
    closed = np.max(np.abs(C), initial=0.0) <= tol * scale and np.max(np.abs(Cd), initial=0.0) <= tol * scale
    if closed and not need_lambda:
        return q0, v0, None
    dae = _core.DaeSystem(cs.model)
    q, v, _, lam = consistent_state(dae, cs, t0, q0, v0)
    return q, v, (lam if need_lambda else None)


def solve(scene, *, dt: float | None = None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO,
          safety: float = DEFAULT_SAFETY, smoothing: float | None = None, smoothing_shape: str = "linear",
          equilibrium_start: bool = False, t_end: float | None = None, output_times: Sequence[float] | None = None,
          progress: Callable[[float], None] | None = None, allow_unstable: bool = False,
          max_separation: float | None = None, energy_growth: float = DEFAULT_ENERGY_GROWTH,
          max_dissipation: float | None = DEFAULT_MAX_DISSIPATION,
          generic: bool = False, critical_method: str | None = None, max_angle: float = MAX_ANGLE,
          follow_masses: bool | None = None, output=None, flush_seconds: float | None = None,
          max_steps: float = MAX_STEPS, max_output_bytes: float = MAX_OUTPUT_BYTES) -> Result:
    """Run a scene on the FE path (module docstring). ``generic`` routes every joint through the
    core's generic joint evaluation instead of the specialised point-coincidence loop (a cross-check)."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    S = _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
               equilibrium_start=equilibrium_start, method=critical_method, smoothing_shape=smoothing_shape)
    cs, sys, plan = S.cs, S.sys, S.plan
    if dt is not None and kp is not None and dt > plan.critical_dt and not allow_unstable:
        raise SolverError(
            f"dt = {dt:.4g} s is above the critical time step of scene {cs.scene.name!r} with these penalties "
            f"(kp = {_kp_text(kp)}, damping ratio {plan.damping_ratio:g}): the largest stable dt is "
            f"{plan.critical_dt:.4g} s ({plan.limiting} limits it; with the safety factor {plan.safety:g}: "
            f"{plan.safety * plan.critical_dt:.4g} s). Use a smaller dt, a smaller kp, or give only dt so "
            f"that kp follows from it.", time=S.t0)
    t0 = S.t0
    t_end = float(cs.scene.t_end if t_end is None else t_end)
    if not t_end > t0:
        raise SolverError(f"t_end must be > {t0:g} s, got {t_end!r}")
    sep = SEPARATION_FRACTION * length_scale(cs) if max_separation is None else float(max_separation)
    follow = plan.policy == "dt" if follow_masses is None else bool(follow_masses)
    sys.set_penalty(plan.kp_rows, plan.cp_rows, plan.offset, bool(generic))
    sys.set_follow(follow, plan.safety)
    sys.set_limits(sep, float(energy_growth), DIRECTION_FLOOR * length_scale(cs), float(max_angle),
                   1e300 if max_dissipation is None else float(max_dissipation))
    h = plan.dt
    sys.reset(t0, S.q0, S.v0, h)

    grid = output_grid(t0, t_end, output_times, cs.scene.output_interval,
                       [b for b, _ in cs.breakpoints if t0 < b < t_end])
    steps_at = np.unique(np.rint((grid - t0) / h).astype(np.int64))
    n_total = int(steps_at[-1])
    n_out = len(steps_at)
    nq, nv, nc = sys.nq, sys.nv, sys.nc
    guard_rails(cs, n_total, n_out, h, nq, nv, nc, max_steps=max_steps, max_output_bytes=max_output_bytes)
    Q, V, A = np.empty((n_out, nq)), np.empty((n_out, nv)), np.empty((n_out, nv))
    L, E, T = np.empty((n_out, nc)), np.empty((n_out, nc)), np.empty((n_out, 5))
    first = sys.record()
    Q[0], V[0], A[0], L[0], E[0] = first["q"], first["v"], first["a"], first["lam"], first["e"]
    T[0] = [first[k] for k in ("work", "dissipated", "penalty_energy", "kinetic", "potential")]
    deltas = np.diff(steps_at)
    # chunks of about 1 % of the run each (progress and responsiveness), each one C++ call
    bounds = np.searchsorted(np.cumsum(deltas), np.linspace(0, n_total, 101)[1:], side="left")
    bounds = np.unique(np.minimum(bounds + 1, len(deltas)))
    meta = dict(method="fe", dt=h, kp=None if kp is None else _kp_text(kp), damping_ratio=plan.damping_ratio,
                safety=plan.safety, smoothing=smoothing,
                smoothing_shape=smoothing_shape if smoothing else None, equilibrium_start=bool(equilibrium_start),
                generic=bool(generic), follow_masses=follow, t_end=t_end, status="running",
                options=dict(dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
                             smoothing_shape=smoothing_shape, equilibrium_start=equilibrium_start, t_end=t_end,
                             output_times=None if output_times is None else np.asarray(output_times).tolist(),
                             allow_unstable=allow_unstable, max_separation=max_separation,
                             energy_growth=energy_growth, generic=generic, critical_method=critical_method,
                             max_angle=max_angle, follow_masses=follow_masses, max_dissipation=max_dissipation),
                penalty_offset=dict(zip(cs.joint_names, [plan.offset[r0:r0 + n].tolist() for r0, n in cs.joint_rows])),
                velocity="full-step v_n = (v_{n-1/2} + v_{n+1/2})/2; penalty damping uses v_{n-1/2}",
                output_times="nearest step times (at most dt/2 from the requested ones)")
    dae = _core.DaeSystem(cs.model)
    groups = penalty.row_groups(sys)
    bps = np.array([b for b, _ in cs.breakpoints if t0 < b < t_end])

    def out_times(i0: int, i1: int) -> np.ndarray:
        """Output times of rows i0..i1: the step times, except that a requested time (a breakpoint
        first: several requested times may round to its step) that is a step time up to rounding
        (t0 + n dt in floating point) is reported as requested, so that outputs at breakpoints
        carry the laws' right limits as on the MBD path."""
        times = t0 + steps_at[i0:i1] * h
        for cands in (bps, grid):
            if len(cands) == 0:
                continue
            near = np.minimum(np.clip(np.searchsorted(cands, times), 1, max(len(cands) - 1, 1)), len(cands) - 1)
            near = np.where(np.abs(cands[near - 1] - times) <= np.abs(cands[near] - times), near - 1, near)
            snap = (np.abs(cands[near] - times) <= 1e-9 * h) & (times == t0 + steps_at[i0:i1] * h)
            times = np.where(snap, cands[near], times)
        return times

    from ..stream import open_sink

    sink = open_sink(output, flush_seconds)

    def write(upto: int) -> None:
        if sink is not None:
            sink.write_upto(upto, lambda sl: _result(cs, out_times(sl.start, sl.stop), Q[sl], V[sl], A[sl], L[sl], E[sl],
                                                     T[sl], {}, meta, groups, dae=dae))

    from ..stream import catch_interrupt

    rows, start, cpu_step = 1, 0, 0.0
    interrupted = False
    try:
        with catch_interrupt() as stop_flag:
            write(1)  # the file exists, with its metadata and the initial state, before the first step
            for stop in bounds:
                if stop <= start:
                    continue
                c0 = time.thread_time()  # the C++ loop runs on this thread (BLAS helper threads not counted)
                got = sys.run(deltas[start:stop], Q[rows:], V[rows:], A[rows:], L[rows:], E[rows:], T[rows:])
                cpu_step += time.thread_time() - c0
                rows += got
                if got < stop - start:
                    break
                start = stop
                if progress:
                    progress(float(steps_at[rows - 1]) / max(n_total, 1))
                if stop_flag.requested:
                    interrupted = True
                    break
                if sink is not None and sink.due(rows):
                    write(rows)
    except BaseException:
        if sink is not None:
            sink.abort()
        raise
    failed = sys.status != 0
    times = out_times(0, rows)
    stats = dict(steps=int(sys.steps), cpu_time=time.process_time() - cpu0,
                 wall_time=time.perf_counter() - wall0, cpu_time_stepping=cpu_step,
                 us_per_step=1e6 * cpu_step / max(int(sys.steps), 1), max_separation=sep,
                 energy_growth=float(energy_growth), **plan.as_stats())
    stats["follow_masses"] = follow
    kp_end, _ = sys.penalty_in_use()
    stats["kp_end"] = {name: float(kp_end[r0]) for name, (r0, _) in zip(cs.joint_names, cs.joint_rows)}
    if any(nr for _, nr in groups):
        stats["max_angle"] = float(max_angle)
        stats["max_angle_deflection"] = {
            name: float(np.max(np.linalg.norm(E[:rows, r0 + nt:r0 + n], axis=1), initial=0.0))
            for name, (r0, n), (nt, nr) in zip(cs.joint_names, cs.joint_rows, groups) if nr}
    meta["status"] = "failed" if failed else ("interrupted" if interrupted else "ok")
    res = _result(cs, times, Q[:rows], V[:rows], A[:rows], L[:rows], E[:rows], T[:rows], stats, meta, groups,
                  dae=dae)
    if sink is not None:
        res.meta["output"] = str(sink.path)
    if interrupted:
        from ..stream import RunInterrupted, interrupted_message

        write(rows)
        msg = interrupted_message(cs.scene.name, "FE", float(times[-1]), rows, sink and sink.path)
        if sink is not None:
            sink.close(res, "interrupted", msg)
        raise RunInterrupted(msg, time=float(times[-1]), partial=res, output=sink and sink.path)
    if failed:
        t_fail = float(sys.time)
        j = sys.fail_joint
        jname = cs.joint_names[j] if 0 <= j < len(cs.joint_names) else "-"
        what = _STATUS.get(sys.status, "unstable")
        if sys.status == 2:
            detail = (f"the energy balance moved by {sys.fail_value:.3g} J; joint {jname!r} has the largest "
                      f"penalty deflection")
        elif sys.status == 4:
            detail = (f"{sys.fail_value:.3g} J dissipated by the penalty dampers, the largest penalty deflection at "
                      f"joint {jname!r} (max_dissipation={max_dissipation:g} of the energy; a smaller dt, or "
                      f"max_dissipation=None to go on)")
        else:
            detail = f"joint {jname!r} has the largest penalty deflection, {sys.fail_value:.3g} m (limit {sep:.3g} m)"
        res.meta["error"] = what
        res.meta.update(fail_time=t_fail, fail_joint=jname, fail_step=int(sys.steps))
        msg = (f"the FE run of scene {cs.scene.name!r} {'stopped' if sys.status == 4 else 'went unstable'} at "
               f"t = {t_fail:.6g} s (step {sys.steps}, "
               f"dt = {h:.4g} s): {what}; {detail}. The critical step estimated at t0 is {plan.critical_dt:.4g} s "
               f"({plan.limiting} limits it). {_advice(dt, kp, plan)}; results up to t = {times[-1]:.6g} s "
               f"are in .partial" + (f" and in {sink.path}" if sink is not None else "") + ".")
        if sink is not None:
            write(rows)
            sink.close(res, "failed", msg)
        raise SolverError(msg, time=t_fail, partial=res)
    if sink is not None:
        write(rows)
        sink.close(res, "ok")
    return res


def guard_rails(cs: CompiledScene, n_steps: int, n_out: int, h: float, nq: int, nv: int, nc: int, *,
                max_steps: float, max_output_bytes: float) -> None:
    """Refuse absurd requests (more than ``max_steps`` steps, outputs above ``max_output_bytes``)
    with the estimate and how to override; print an estimate for long runs (stderr)."""
    import sys as _sys

    nj, ns = len(cs.joint_names), len(cs.spring_names)
    per_row = 8 * (2 * nq + 2 * nv + 2 * nc + 5) + 8 * (nj * 12 + ns * 4 + 16)
    out_bytes = float(n_out) * per_row * 2  # the run's arrays and the derived outputs built from them
    est = (f"{n_steps:.3g} steps of dt = {h:.3g} s (about {n_steps * 0.3e-6 * max(1, nq / 12):.3g} s of CPU at "
           f"0.3 us per step and 12 coordinates), {n_out} outputs (about {out_bytes / 1e6:.3g} MB)")
    if n_steps > max_steps:
        raise SolverError(f"scene {cs.scene.name!r}: the FE run would take {est}: more than max_steps = "
                          f"{max_steps:.3g}. Use a larger dt, a shorter t_end, or pass max_steps= (CLI "
                          f"--max-steps) to run it anyway.")
    if out_bytes > max_output_bytes:
        raise SolverError(f"scene {cs.scene.name!r}: the outputs of the FE run would not fit: {est}, above "
                          f"max_output_bytes = {max_output_bytes:.3g} B. Ask for fewer output times, or pass "
                          f"max_output_bytes= to run it anyway.")
    if n_steps > LONG_STEPS:
        print(f"twinbody: FE run of scene {cs.scene.name!r}: {est}", file=_sys.stderr)


def _advice(dt, kp, plan: PenaltyPlan) -> str:
    if kp is not None and dt is not None:
        return (f"Use dt <= {plan.safety * plan.critical_dt:.4g} s (the safety factor {plan.safety:g} of the "
                f"critical step) or a smaller kp")
    if kp is not None:
        return f"Try a smaller safety factor (now {plan.safety:g}) or a smaller kp"
    return (f"Try a smaller safety factor (now {plan.safety:g}; kp follows from dt and it) or a smaller dt; "
            f"if the configuration changes a lot during the run, the critical step at t0 may not hold later")


def _kp_text(kp) -> str:
    def one(v):
        return f"({float(v[0]):.4g}, {float(v[1]):.4g})" if isinstance(v, (tuple, list)) else f"{float(v):.4g}"

    if isinstance(kp, dict):
        return "{" + ", ".join(f"{k}: {one(v)}" for k, v in kp.items()) + "}"
    return f"{one(kp)} N/m"


def _result(cs: CompiledScene, t, Q, V, A, L, E, T, stats, meta, groups, dae=None) -> Result:
    outs = (dae or _core.DaeSystem(cs.model)).outputs(t, Q, V, L)
    sep = np.zeros((len(t), len(cs.joint_names)))
    for j, ((r0, n), (nt, _)) in enumerate(zip(cs.joint_rows, groups)):
        sep[:, j] = np.sqrt(np.sum(E[:, r0:r0 + nt] ** 2, axis=1))
    outs["violation"] = sep
    meta = dict(meta, **scene_meta(cs.scene))
    return Result(t=t, q=Q, v=V, a=A, multipliers=L, outputs=outs, work=T[:, 0], dissipated=T[:, 1],
                  names=dict(bodies=cs.body_names, joints=cs.joint_names, springs=cs.spring_names,
                             joint_types=[j.type for j in cs.scene.joints], drives=cs.drive_names),
                  joint_rows=cs.joint_rows, stats=stats, meta=meta, penalty_energy=T[:, 2],
                  body_layout=cs.body_layout, body_kinds=cs.body_kinds)


def plan(scene, *, dt=None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO, safety: float = DEFAULT_SAFETY,
         smoothing=None, smoothing_shape: str = "linear", equilibrium_start: bool = False,
         critical_method: str | None = None) -> PenaltyPlan:
    """The penalty parameters and time step a run with these options would use."""
    return _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
                  equilibrium_start=equilibrium_start, method=critical_method, smoothing_shape=smoothing_shape).plan


def describe(scene, *, dt=None, kp=None, damping_ratio: float = DEFAULT_DAMPING_RATIO,
             safety: float = DEFAULT_SAFETY, smoothing=None, smoothing_shape: str = "linear",
             equilibrium_start: bool = False, **_ignored) -> str:
    """A report of the FE path's penalties and critical step (``twinbody check SCENE --method fe``)."""
    S = _Setup(scene, dt=dt, kp=kp, damping_ratio=damping_ratio, safety=safety, smoothing=smoothing,
               equilibrium_start=equilibrium_start, smoothing_shape=smoothing_shape)
    p, cs = S.plan, S.cs
    lines = [f"FE path (penalty joints, central differences), policy: "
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
        sp = cs.model["springs"][i]
        share = p.shares.get(f"spring {name!r}", 0.0)
        lines.append(f"  spring {name:<3s} {p.spring_m_eff[i]:11.4g} {sp['k']:11.4g} {sp['c']:11.4g} "
                     f"{p.spring_dt[i]:11.4g} {'':11s} {share:10.3f}")
    lines.append(f"  critical time step of the model at t0: {p.critical_dt:.5g} s ({p.method}); "
                 f"limited by {p.limiting} ({100 * p.limiting_share:.0f} % of the critical mode)")
    lines.append(f"  time step used: {p.dt:.5g} s = {p.dt / p.critical_dt:.3f} x critical"
                 + (f"; kp = {p.scale:.3f} x each joint's solo maximum (coupling)" if p.policy == "dt" else ""))
    if dt is not None and kp is not None and dt > p.critical_dt:
        raise SolverError("\n".join(lines) + f"\ndt = {dt:g} s is above the critical time step: the largest stable "
                          f"dt is {p.critical_dt:.4g} s (with the safety factor {p.safety:g}: "
                          f"{p.safety * p.critical_dt:.4g} s); use a smaller dt or a smaller kp", time=S.t0)
    return "\n".join(lines)
