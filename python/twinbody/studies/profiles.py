"""What the comparison shows for a scene: the paper's figures and tables for its two benchmarks
(Jayakumar & Wasfy; the squeezer and the robot), and a generic choice for any other scene.

A profile names quantities of a Result as channels, tuples that :func:`channel` reads:

* ``("body", name, attr)``: a :class:`~twinbody.result.BodyView` field (``angle``, ``angular_velocity``);
* ``("spring", name, attr)``: a :class:`~twinbody.result.SpringView` field (``force``, ``length``);
* ``("joint", name, attr)``: a :class:`~twinbody.result.JointView` field (``force``, ``total_force``);
* ``("coord", joint, k)`` / ``("rate", joint, k)``: joint coordinate k (m or rad) and its rate;
* ``("energy", attr)``: an :class:`~twinbody.result.Energy` field (``potential``, ``total``).

The generic profile (any scene that is not one of the paper's benchmarks) plans its FE time step
and its averaging window from the scene and the run (:func:`planned`, from the MBD run of the
comparison; docs/report.md):

* FE time step: the largest step (two significant digits, rounded down) at which the penalty
  joints planned from it (kp from dt, the FE path's default) hold every joint to
  ``DEFLECTION_TARGET`` of the scene's length scale under the largest MBD reactions of the run
  (deflection = |lambda| / kp per row group; kp grows as 1/dt^2, so one plan at a trial step and
  one correction at the result give it). The paper's squeezer step, 4e-6 s, holds its joints to
  3.7e-5 of its size (predicted so from the MBD reactions: 3.72e-5; the FE run measures 3.72e-5),
  and the FE path's own accuracy check warns at 1e-3: the target is 3e-5. The step is also at
  most: the motion's time scale T_m over ``MOTION_STEPS`` (central differences lose (dt/T)^2/24 of
  a motion's frequency: 4e-6 at T/100); the step whose penalty oscillation fits
  ``PENALTY_PERIODS`` periods into the averaging window below (so that the time average separates
  the oscillation from the reactions); the springs' own stable step (x safety); the run over
  ``MIN_STEPS``. T_m = max |v|_M / max |a|_M over the run (M-norms: the time in which the motion
  changes by its own size; a harmonic oscillator's 1/omega).
* Averaging window of the FE reactions: at least ``PENALTY_PERIODS`` periods of the penalty
  oscillation (2 pi / omega_p, omega_p dt = the planned 2 safety (sqrt(1 + zeta^2) - zeta)), so that
  it averages out, and otherwise ``DISTORTION`` of the reactions' own time scale T_r = RMS |F| /
  RMS |dF/dt| (a centred average of width w moves a smooth curve by about (w/T_r)^2/24 of itself:
  1e-3 at 0.15 T_r), at most a tenth of the run. The oscillation amplitudes are measured over the
  run's second to last tenth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..scenes.scene import Scene

PAPER_MACHINE = "Dell Optiplex 760, Intel Core 2 Duo 3.16 GHz (2009)"

DEFLECTION_TARGET = 3e-5   # planned joint deflection / length scale (module docstring)
MOTION_STEPS = 100         # FE steps per motion time scale, at least
MIN_STEPS = 1000           # FE steps per run, at least
PENALTY_PERIODS = 20       # penalty oscillation periods per averaging window, at least
DISTORTION = 0.15          # the window's largest share of the reactions' time scale


@dataclass
class PlotSpec:
    """A figure of time histories: one panel per (channel, component, y label)."""
    key: str
    title: str
    caption: str
    panels: list
    roles: tuple = ("mbd", "fe")       # which runs it shows (those that exist)


@dataclass
class ReactionSpec:
    """The reaction figures (raw and time-averaged FE against MBD) of one joint."""
    joint: str
    quantity: str = "force"            # or "total_force" (constraint + actuators)
    what: str = "reaction"
    figures: tuple = ()                # (key, title, roles, caption) per figure


@dataclass
class Handbook:
    """Paper, Table 2: the crank angle at the Handbook's times (Kane's method) and the paper's values."""
    channel: tuple = ("body", "K1", "angle")
    times: tuple = (0.0, 0.005, 0.010, 0.015)
    values: tuple = (-6.1994e-02, 2.10881e-01, 2.16040e+00, 5.65556e+00)
    paper_mbd: tuple = (-6.2017e-02, 2.06715e-01, 2.14057e+00, 5.64598e+00)
    paper_fe: tuple = (-6.19953e-02, 2.10215e-01, 2.15981e+00, 5.65841e+00)


@dataclass
class Profile:
    name: str
    fe_dts: tuple                      # FE time steps of `compare` (the first is the main one)
    window: float                      # moving-average window for FE reactions (s)
    plots: list
    reaction: ReactionSpec | None
    motion: tuple                      # channels of the bench's motion error
    rtol: float = 1e-6                 # MBD tolerance of `compare`
    zoom: tuple | None = None          # time window of the reaction figures' right column
    line_zoom: float | None = 0.04     # the time histories' right column: the last fraction of the run
    osc: tuple | None = None           # window where oscillation amplitudes are measured
    smoothing: float | None = None     # default ramp of the Fig. 8 run (None: no such run by default)
    energy_from: float | None = None   # the total energy must be constant after this time
    handbook: Handbook | None = None
    paper_timing: dict = field(default_factory=dict)   # role -> (time step, CPU s, tolerance)
    paper_timing_of: float | None = None               # the paper's numbers hold for this t_end
    timing_key: str = "table1"
    timing_title: str = "Time step and CPU time per path (paper, Table 1)"
    bench_rtols: tuple = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
    bench_formulations: tuple = ("ggl", "index1", "index3")
    bench_dts: tuple = ()
    ref_rtol: float = 1e-11
    report_points: int = 5000          # intervals of the report grid ...
    min_report_step: float = 0.0       # ... but not closer than this (s)
    generic: bool = False
    plan: "FePlan | None" = None       # generic profiles: how the FE step and the window were chosen


@dataclass
class FePlan:
    """The generic profile's FE time step and averaging window, with what set them (module docstring)."""
    dt: float                  # s
    dt_reason: str             # "joint 'j2' deflection", "motion time scale", "the run's length", "given"
    deflection: float          # predicted largest joint deflection at dt / length scale (rad for rotational rows)
    window: float              # s
    window_reason: str
    motion_time: float         # T_m, s (inf: nothing moves)
    reaction_time: float       # T_r of the reaction channel, s (inf: no reaction)
    reactions_from: str        # "the MBD run" or "the initial state"

    def describe(self) -> str:
        return (f"FE time step {self.dt:.3g} s ({self.dt_reason}; the penalties hold the joints to "
                f"{self.deflection:.2g} of the scene's size under {self.reactions_from}'s largest reactions), averaging "
                f"window {self.window:.3g} s ({self.window_reason}); motion time scale {self.motion_time:.3g} s")

def channel(res, ch: tuple) -> np.ndarray:
    kind = ch[0]
    if kind == "body":
        return getattr(res.body(ch[1]), ch[2])
    if kind == "spring":
        return getattr(res.spring(ch[1]), ch[2])
    if kind == "joint":
        return getattr(res.joint(ch[1]), ch[2])
    if kind == "coord":
        return res.joint(ch[1]).coordinates[:, int(ch[2])]
    if kind == "rate":
        return res.joint(ch[1]).coordinate_rates[:, int(ch[2])]
    if kind == "energy":
        return getattr(res.energy, ch[1])
    raise ValueError(f"unknown channel {ch!r}")


def values_at(res, ch: tuple, times) -> np.ndarray:
    """Channel values at ``times``: the nearest output, moved to the exact time with its rate (and
    acceleration for body angles) when they differ (FE outputs are step times, up to dt/2 away)."""
    times = np.asarray(times, float)
    k = np.clip(np.searchsorted(res.t, times), 1, len(res.t) - 1)
    k = np.where(np.abs(res.t[k - 1] - times) <= np.abs(res.t[k] - times), k - 1, k)
    d = times - res.t[k]
    x = np.asarray(channel(res, ch))[k]
    if not np.any(d):
        return x
    if ch[0] == "body" and ch[2] == "angle":
        b = res.body(ch[1])
        return x + b.angular_velocity[k] * d + 0.5 * b.angular_acceleration[k] * d * d
    if ch[0] == "body" and ch[2] == "angular_velocity":
        return x + res.body(ch[1]).angular_acceleration[k] * d
    if ch[0] == "coord":
        return x + res.joint(ch[1]).coordinate_rates[k, int(ch[2])] * d
    return x


def _energy_balance() -> PlotSpec:
    """The energy balance of every run, the quantity an exact solution keeps constant."""
    return PlotSpec("energy-balance", "Energy balance", "Kinetic + potential (+ penalty) energy - drive work + "
                    "energy dissipated: constant in an exact solution, so its change is the run's error (on the FE "
                    "path, with the penalty dampers' dissipation counted).",
                    [(("energy", "balance"), None, "energy balance [J]")], roles=("mbd", "fe", "fe2"))


def _squeezer(name: str) -> Profile:
    full = name == "squeezer"
    bodies = ("K1", "K3", "K5")
    plots = [
        PlotSpec("fig03-angles", "Rotation angles of K1, K3, K5 (paper, Fig. 3)",
                 "Absolute angles of the links; K1 is the crank (beta).",
                 [(("body", b, "angle"), None, f"{b} angle [rad]") for b in bodies]),
        PlotSpec("fig04-angular-velocities", "Angular velocities of K1, K3, K5 (paper, Fig. 4)", "",
                 [(("body", b, "angular_velocity"), None, f"{b} angular velocity [rad/s]") for b in bodies]),
        PlotSpec("fig05-spring-force", "Spring force (paper, Fig. 5)", "Tension positive (the spring is "
                 "compressed, so the force is negative).", [(("spring", "spring", "force"), None, "spring force [N]")]),
        PlotSpec("fig09-potential-energy", "Potential energy (paper, Fig. 9)", "Spring potential energy (no gravity).",
                 [(("energy", "potential"), None, "potential energy [J]")]),
        PlotSpec("fig10-total-energy", "Total energy (paper, Fig. 10)",
                 "Kinetic + potential (+ penalty energy on the FE path). After the drive torque is removed "
                 "(0.1 s) it must stay constant; the FE path's penalty dampers take some out.",
                 [(("energy", "total"), None, "total energy [J]")], roles=("mbd", "fe", "fe2")),
        _energy_balance(),
    ]
    reaction = ReactionSpec("B", figures=(
        ("fig06-reaction-B", "Reaction at joint B, ground on K3 (paper, Fig. 6)", ("fe",),
         "Raw FE penalty force (light) and its moving time average (dark) against MBD."),
        ("fig07-reaction-B-two-dt", "Reaction at joint B for two FE time steps (paper, Fig. 7)", ("fe", "fe2"),
         "The oscillation is smaller, dies out faster and has a higher frequency at the smaller time step."),
        ("fig08-reaction-B-smoothed", "Reaction at joint B with smoothed inputs or equilibrium start (paper, Fig. 8)",
         ("fe-smooth", "fe-eq"), "Ramped drive and spring preload (shifted in time by half the ramp), or penalty "
                                 "joints preloaded with the MBD reactions at t0."),
    ))
    return Profile(
        name=name, fe_dts=(4e-6, 1e-6), window=5e-4, plots=plots, reaction=reaction,
        motion=(("body", "K1", "angle"),), zoom=(0.0, 0.01), osc=(0.75e-3, 9.5e-3), smoothing=5e-4,
        energy_from=0.1 if full else None, handbook=Handbook(),
        paper_timing={"mbd": (1.0e-5, 20.875, "1e-3 (position/velocity)"), ("fe", 4e-6): (4e-6, 4.955, None),
                      ("fe", 1e-6): (1e-6, 19.820, None)} if full else {},
        paper_timing_of=0.5 if full else None,
        bench_rtols=(1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10) if full else (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10),
        bench_dts=(8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7, 1.25e-7, 6.25e-8) if full else
        (8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7, 1.25e-7),
        ref_rtol=1e-11, min_report_step=1e-5)


def _robot() -> Profile:
    coords = [(("coord", "base", 1), None, "GA1 [rad]"), (("coord", "base", 0), None, "Z1 [m]"),
              (("coord", "arm", 0), None, "Y2 [m]")]
    rates = [(("rate", "base", 1), None, "GA1 rate [rad/s]"), (("rate", "base", 0), None, "Z1 rate [m/s]"),
             (("rate", "arm", 0), None, "Y2 rate [m/s]")]
    plots = [
        PlotSpec("fig13-15-joint-coordinates", "GA1, Z1, Y2 (paper, Figs. 13-15)",
                 "Rotation of body 1 about z, height of body 1, extension of body 2 along body 1's y axis.", coords),
        PlotSpec("fig16-18-joint-rates", "GA1, Z1, Y2 rates (paper, Figs. 16-18)", "", rates),
        PlotSpec("energy-potential", "Potential energy", "Gravity.", [(("energy", "potential"), None, "potential energy [J]")]),
        PlotSpec("energy-total", "Total energy", "Kinetic + potential (+ penalty on the FE path); the drives work on "
                 "the arm throughout.", [(("energy", "total"), None, "total energy [J]")]),
        _energy_balance(),
    ]
    reaction = ReactionSpec("base", quantity="total_force", what="load on the base", figures=(
        ("fig19-base-reaction", "Load on the base, ground on body 1 (paper, Fig. 19)", ("fe",),
         "Constraint reaction plus actuator force F1Z (the cylindrical joint itself carries no z force)."),))
    return Profile(
        name="robot", fe_dts=(3.75e-5,), window=0.01, plots=plots, reaction=reaction,
        motion=(("coord", "base", 0), ("coord", "base", 1), ("coord", "arm", 0), ("coord", "arm", 1),
                ("coord", "wrist", 0)),
        zoom=(0.45, 0.6), osc=(0.02, 0.45), energy_from=None, line_zoom=None,
        paper_timing={"mbd": (0.01, 0.172, None), ("fe", 3.75e-5): (3.75e-5, 1.29, None)}, paper_timing_of=2.0,
        timing_key="table3", timing_title="Time step and CPU time per path (paper, Table 3)",
        bench_rtols=(1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
        bench_dts=(1.5e-4, 7.5e-5, 3.75e-5, 1.875e-5, 9.375e-6), ref_rtol=1e-11, report_points=2000)


def generic(scene: Scene) -> Profile:
    """Any scene: angles of the first bodies (planar) or all joint coordinates (spatial), the first
    joint's reaction, spring forces and the energies."""
    planar = scene.dimension == 2
    bodies = [b.name for b in scene.bodies if not b.is_particle][:3] if planar else []
    particles = [b.name for b in scene.bodies if b.is_particle][:3]
    axes = "xyz"[:scene.dimension]
    plots = []
    if bodies:
        plots.append(PlotSpec("angles", "Body angles", "", [(("body", b, "angle"), None, f"{b} angle [rad]") for b in bodies]))
        plots.append(PlotSpec("angular-velocities", "Body angular velocities", "",
                              [(("body", b, "angular_velocity"), None, f"{b} angular velocity [rad/s]") for b in bodies]))
    if particles:  # point masses: position and velocity components
        plots.append(PlotSpec("positions", "Particle positions", "",
                              [(("body", b, "position"), k, f"{b} {a} [m]") for b in particles for k, a in enumerate(axes)]))
        plots.append(PlotSpec("velocities", "Particle velocities", "",
                              [(("body", b, "velocity"), k, f"{b} v{a} [m/s]") for b in particles
                               for k, a in enumerate(axes)]))
    from ..scenes.elements import COORDINATE_LABELS

    coords = [(j.name, k, label.split("[")[1].rstrip("]")) for j in scene.joints
              for k, label in enumerate(COORDINATE_LABELS.get(j.type, ()))]
    if not planar and coords:
        plots.append(PlotSpec("joint-coordinates", "Joint coordinates", "",
                              [(("coord", j, k), None, f"{j} coordinate {k} [{u}]") for j, k, u in coords[:6]]))
        plots.append(PlotSpec("joint-rates", "Joint coordinate rates", "",
                              [(("rate", j, k), None, f"{j} rate {k} [{u}/s]") for j, k, u in coords[:6]]))
    rigid3 = [b.name for b in scene.bodies if not b.is_particle][:2] if not planar and len(coords) < 2 else []
    if rigid3:  # spatial joints without coordinates (spherical, fixed, distance): the bodies' centres
        plots.append(PlotSpec("body-positions", "Body positions", "Centres of mass, world frame.",
                              [(("body", b, "position"), k, f"{b} {a} [m]") for b in rigid3 for k, a in enumerate(axes)]))
    if scene.springs:
        plots.append(PlotSpec("spring-forces", "Spring forces", "Tension positive.",
                              [(("spring", s.name, "force"), None, f"spring {s.name} force [N]") for s in scene.springs[:4]]))
    plots.append(PlotSpec("energy-potential", "Potential energy", "", [(("energy", "potential"), None, "potential energy [J]")]))
    plots.append(PlotSpec("energy-total", "Total energy", "", [(("energy", "total"), None, "total energy [J]")]))
    plots.append(_energy_balance())
    reaction = None
    if scene.joints:
        j = scene.joints[0].name
        reaction = ReactionSpec(j, quantity="force" if planar else "total_force", figures=(
            (f"reaction-{_slug(j)}", f"Reaction at joint {j}", ("fe",), "Raw FE penalty force (light) and its moving "
             "time average (dark) against MBD."),))
    if planar:
        motion = tuple(("body", b.name, "position" if b.is_particle else "angle") for b in scene.bodies)
    else:
        motion = (tuple(("coord", j, k) for j, k, _ in coords)
                  + tuple(("body", b, "position") for b in particles + rigid3))
    # FE steps and the window: planned from the run (planned())
    return Profile(name=scene.name, fe_dts=(), window=math.nan, plots=plots, reaction=reaction, motion=motion,
                   bench_rtols=(1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8), ref_rtol=1e-10, generic=True,
                   timing_key="timing", timing_title="Time step and CPU time per path")


def _round_down(x: float, digits: int = 2) -> float:
    """x rounded down to ``digits`` significant digits (a float as written in decimal: 1.2e-4)."""
    e = math.floor(math.log10(x)) - digits + 1
    return float(f"{math.floor(x / 10.0 ** e * (1 + 1e-12))}e{e}")


def _largest_reactions(cs, mbd, t_end: float) -> tuple[np.ndarray, str]:
    """Per constraint row, the largest |multiplier| over the MBD run (or at the assembled start)."""
    if mbd is not None and len(mbd.t) > 1:
        return np.max(np.abs(mbd.multipliers), axis=0), "the MBD run"
    from .. import _core
    from ..solvers import assembly

    sys = _core.DaeSystem(cs.model)
    q, v, _ = assembly.assemble(sys, cs, 0.0, mode="accept")
    return np.abs(sys.accelerations(0.0, q, v)[1]), "the initial state"


def _deflection(plan, lam_rows: np.ndarray, groups, ell: float) -> tuple[float, str]:
    """Largest joint deflection under the reactions lam_rows with the plan's kp, over the length
    scale (translational rows: their Euclidean deflection; rotational rows: rad), and the joint."""
    worst, name = 0.0, "-"
    e = lam_rows / plan.kp_rows
    for j, ((nt, nr), jname) in enumerate(zip(groups, plan.joint_names)):
        r0 = sum(a + b for a, b in groups[:j])
        d = max(float(np.linalg.norm(e[r0:r0 + nt])) / ell, float(np.max(np.abs(e[r0 + nt:r0 + nt + nr]), initial=0.0)))
        if d > worst:
            worst, name = d, jname
    return worst, name


def motion_time(cs, mbd) -> float:
    """T_m = max |v|_M / max |a|_M over the run (module docstring); inf when nothing moves."""
    from .. import _core
    from ..solvers import constraints

    M, _ = constraints.mass_matrices(_core.DaeSystem(cs.model), cs)
    vn = np.sqrt(np.max(np.einsum("ij,ij->i", mbd.v, (M @ mbd.v.T).T), initial=0.0))
    an = np.sqrt(np.max(np.einsum("ij,ij->i", mbd.a, (M @ mbd.a.T).T), initial=0.0))
    return float(vn / an) if an > 0 else math.inf


def plan_fe(scene: Scene, t_end: float, mbd=None, *, dt: float | None = None, kp=None, safety: float | None = None,
            damping_ratio: float | None = None, reaction: tuple | None = None) -> FePlan:
    """The FE time step (unless ``dt`` or ``kp`` is given) and the averaging window for the
    generic profile, from the MBD Result ``mbd`` of the run (None: the reactions at the assembled
    start, and no motion time scale). Module docstring."""
    import warnings

    from ..errors import AssemblyWarning

    with warnings.catch_warnings():  # the run itself reports its assembly; planning repeats it
        warnings.simplefilter("ignore", AssemblyWarning)
        return _plan_fe(scene, t_end, mbd, dt=dt, kp=kp, safety=safety, damping_ratio=damping_ratio,
                        reaction=reaction)


def _plan_fe(scene, t_end, mbd, *, dt, kp, safety, damping_ratio, reaction) -> FePlan:
    from .. import _core
    from ..model import compile_scene
    from ..solvers import constraints, explicit, penalty

    cs = compile_scene(scene)
    ell = constraints.length_scale(cs)
    opts = {k: v for k, v in (("safety", safety), ("damping_ratio", damping_ratio)) if v is not None}
    opts["assembly"] = "accept"  # judged by the runs (and compare) themselves
    groups = penalty.row_groups(_core.ExplicitSystem(cs.model))
    lam, source = _largest_reactions(cs, mbd, t_end)
    t_m = motion_time(cs, mbd) if mbd is not None and len(mbd.t) > 1 else math.inf
    t_r = reaction_time(mbd, reaction) if mbd is not None and reaction is not None else math.inf
    smooth = DISTORTION * min(t_r, t_m)  # the longest window that leaves the reactions as they are
    omega_dt = (explicit.DEFAULT_SAFETY if safety is None else safety) * penalty.stable_omega_dt(
        explicit.DEFAULT_DAMPING_RATIO if damping_ratio is None else damping_ratio)
    if kp is not None or dt is not None:
        p = explicit.plan(scene, dt=dt, kp=kp, **opts)
        step, why = p.dt, "given" if dt is not None else "from the given kp"
        defl, _ = _deflection(p, lam, groups, ell)
    else:
        caps = {"the run's length": t_end / MIN_STEPS, "the motion's time scale": t_m / MOTION_STEPS,
                # PENALTY_PERIODS of the penalty oscillation fit in that window
                "the reactions' time scale": smooth * omega_dt / (PENALTY_PERIODS * 2 * math.pi)}
        springs = explicit.plan(scene, kp=1.0, **opts)  # the springs' own stable steps (soft penalties)
        if len(springs.spring_dt) and np.isfinite(np.min(springs.spring_dt)):
            k = int(np.argmin(springs.spring_dt))
            caps[f"spring {springs.spring_names[k]!r}'s own stable step"] = springs.safety * float(springs.spring_dt[k])
        trial = min(caps.values())
        p = explicit.plan(scene, dt=trial, **opts)
        step, why = trial, min(caps, key=caps.get)
        for _ in range(2):  # kp ~ 1/dt^2: scale to the target, then correct for the coupling once
            defl, jname = _deflection(p, lam, groups, ell)
            if not defl > 0:
                break
            target = step * math.sqrt(DEFLECTION_TARGET / defl)
            if target >= min(caps.values()):
                break
            step, why = target, f"joint {jname!r} held to {DEFLECTION_TARGET:g} of the size"
            p = explicit.plan(scene, dt=step, **opts)
        step = _round_down(min(step, min(caps.values())))
        p = explicit.plan(scene, dt=step, **opts)
        defl, _ = _deflection(p, lam, groups, ell)
    omega = p.safety * penalty.stable_omega_dt(p.damping_ratio) / p.dt
    periods = PENALTY_PERIODS * 2 * math.pi / omega
    if not math.isfinite(smooth):
        smooth = t_end / 10
    if smooth >= periods:
        window, wwhy = min(smooth, t_end / 10), f"{DISTORTION:g} of the reactions' time scale"
    else:
        window, wwhy = periods, (f"{PENALTY_PERIODS} penalty periods: longer than {DISTORTION:g} of the reactions' "
                                 f"time scale ({smooth:.3g} s), so the average also smooths the reactions")
    window = min(window, t_end / 10)
    return FePlan(float(step), why, float(defl), float(window), wwhy, t_m, t_r, source)


def reaction_time(mbd, channel_: tuple) -> float:
    """T_r = RMS |F| / RMS |dF/dt| of a reaction channel over the run (module docstring)."""
    F = np.asarray(channel(mbd, channel_), float)
    F = F.reshape(len(mbd.t), -1)
    if len(mbd.t) < 3:
        return math.inf
    dF = np.gradient(F, mbd.t, axis=0)
    num, den = np.mean(np.sum(F ** 2, axis=1)), np.mean(np.sum(dF ** 2, axis=1))
    return float(math.sqrt(num / den)) if den > 0 else math.inf


def planned(profile: Profile, scene: Scene, t_end: float, mbd=None, **options) -> Profile:
    """The generic profile with its FE step(s), bench steps, averaging window and oscillation
    window planned for a run to ``t_end`` (plan_fe; ``options``: dt, kp, safety, damping_ratio);
    the paper's profiles unchanged."""
    if not profile.generic:
        return profile
    reaction = (("joint", profile.reaction.joint, profile.reaction.quantity) if profile.reaction else None)
    p = plan_fe(scene, t_end, mbd, reaction=reaction, **options)
    return replace(profile, fe_dts=(p.dt,), window=p.window, plan=p, osc=(t_end / 10, 0.9 * t_end),
                   bench_dts=tuple(_round_down(p.dt * 2.0 ** k) for k in (2, 1, 0, -1, -2)))


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in s)


def profile_for(scene: Scene) -> Profile:
    """The paper's profile when the scene is one of its benchmarks (by name, with the bodies and
    joints the figures use), else the generic one."""
    bodies = {b.name for b in scene.bodies}
    joints = {j.name for j in scene.joints}
    springs = {s.name for s in scene.springs}
    if scene.name in ("squeezer", "squeezer-testset") and {"K1", "K3", "K5"} <= bodies and "B" in joints \
            and "spring" in springs:
        return _squeezer(scene.name)
    if scene.name == "robot" and {"base", "arm", "wrist"} <= joints:
        return _robot()
    return generic(scene)


def profile_for_run(scene: Scene, t_end: float, progress=None, **options) -> Profile:
    """profile_for(scene), planned for a run to ``t_end``: a generic profile from an MBD run of its
    own (rtol of the profile, ``progress`` as for tb.simulate; ``options`` as for :func:`planned`).
    ``twinbody bench`` and ``check --method fe`` use it; ``compare`` plans from its own MBD run."""
    profile = profile_for(scene)
    if not profile.generic:
        return profile
    from ..errors import SolverError
    from ..solvers.simulate import simulate

    try:
        mbd = simulate(scene, t_end=t_end, rtol=profile.rtol, progress=progress)
    except SolverError as e:  # plan from the initial state: the study will report the failure itself
        mbd = e.partial
    return planned(profile, scene, t_end, mbd, **options)
