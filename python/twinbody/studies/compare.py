"""Side by side: one scene solved on the MBD path and the FE path, with the paper's figures and tables.

:func:`compare` runs the paths (MBD at one tolerance; FE at one or more time steps and, for the
paper's Fig. 8, with smoothed inputs or an equilibrium start), times them honestly and builds the
comparison as data; :func:`comparison_report` turns it into a :class:`twinbody.studies.report.Report`.

Sampling. The MBD Result is kept on the report grid (``Profile.report_points`` intervals, plus
breakpoints and the Handbook's times). The FE path's joint reactions oscillate at the penalty
frequencies (paper, Figs. 6-7; several kHz), so its time averages need samples close together:
point samples every 5 steps alias the oscillation into the average (measured at B on the squeezer:
up to 2 N of a 100 N reaction), every 2 steps leave 0.08 N at dt = 4e-6 and 0.016 N at 1e-6. Each
FE run therefore records every ``SAMPLE_EVERY`` steps; the reaction figures and statistics are
computed from those samples, and the Result that is kept and saved is cut down to the report grid
plus the zoom window (``Profile.zoom``), where it holds every recorded sample.

Timing. A run's CPU time is the solver's own count (``Result.stats["cpu_time"]``: process CPU time
of the solve, scene compilation and output building excluded on the MBD path; on the FE path it
includes the penalty planning and the 0.2 ms scene compilation), taken as the median over
``repeats`` runs on the report grid (the densely sampled FE run is not timed). Loading and
compiling the scene is timed apart (``Comparison.build_cpu``).
"""
from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import analysis as an
from .. import _core
from ..errors import SolverError
from ..model import compile_scene
from .profiles import PAPER_MACHINE, Profile, channel, planned, profile_for, values_at
from .report import COLORS, Figure, Panel, Report, Section, Series, Table, machine_info, machine_table
from ..result import Result
from ..scenes.scene import Scene, load_scene
from ..solvers.simulate import simulate
from ..view import report_view

SAMPLE_EVERY = 2           # FE: record every 2nd step (see the module docstring)
MAX_DENSE_ROWS = 300_000   # FE: at most this many recorded samples per run (then fewer per step)


@dataclass
class RunSpec:
    role: str           # "mbd", "fe", "fe2", ..., "fe-smooth", "fe-eq"
    label: str
    method: str
    options: dict


@dataclass
class Run:
    spec: RunSpec
    result: Result | None = None          # on the report grid (+ the zoom window)
    error: str | None = None
    cpu: list = field(default_factory=list)   # solve CPU of each timed repeat (s)
    wall: float = float("nan")            # wall time of everything this run took (s)
    dense_t: np.ndarray | None = None     # the reaction channel at every recorded sample
    dense_f: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and self.result is not None

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu) if self.cpu else float("nan")

    @property
    def role(self) -> str:
        return self.spec.role

    @property
    def label(self) -> str:
        return self.spec.label


@dataclass
class Comparison:
    scene: Scene
    profile: Profile
    t_end: float
    grid: np.ndarray
    runs: dict                     # role -> Run, in run order
    build_cpu: float
    wall: float = float("nan")
    options: dict = field(default_factory=dict)

    @property
    def failed(self) -> list:
        return [r for r in self.runs.values() if not r.ok]

    def run(self, role: str) -> Run | None:
        r = self.runs.get(role)
        return r if r is not None and r.ok else None


# ------------------------------------------------------------------------------------ grids
def nice_step(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above x."""
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0 ** e <= x * (1 + 1e-12):
            return m * 10.0 ** e
    return 10.0 ** e


def report_grid(t_end: float, points: int, extra=(), min_step: float = 0.0) -> np.ndarray:
    h = max(nice_step(t_end / points), min_step)
    ts = np.arange(0.0, t_end + 0.5 * h, h)
    ts = np.concatenate([ts[ts < t_end * (1 - 1e-12)], [t_end], [x for x in extra if 0 <= x <= t_end]])
    return np.unique(np.round(ts, 12))


def fe_grid(grid: np.ndarray, t_end: float, dt: float) -> tuple[np.ndarray, int]:
    """FE output times: every k-th step (k = SAMPLE_EVERY, more if needed to stay under
    MAX_DENSE_ROWS) and the report grid; returns (times, k)."""
    n = int(round(t_end / dt))
    k = max(SAMPLE_EVERY, math.ceil(n / MAX_DENSE_ROWS))
    ts = np.concatenate([dt * np.arange(0, n + 1, k), grid])
    return np.unique(np.clip(ts, 0.0, t_end)), k


# ------------------------------------------------------------------------------------ results
def nearest_rows(t: np.ndarray, times) -> np.ndarray:
    times = np.asarray(times, float)
    k = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    return np.unique(np.where(np.abs(t[k - 1] - times) <= np.abs(t[k] - times), k - 1, k))


# ------------------------------------------------------------------------------------ runs
def plan_runs(profile: Profile, *, rtol=None, formulation="ggl", dts=None, kp=None, damping_ratio=None,
              safety=None, smoothing=None, equilibrium_start=False, assembly: str = "raise") -> list[RunSpec]:
    """The runs of a comparison. ``smoothing``: the Fig. 8 run's ramp time (None: the profile's
    default, 0: no such run); ``equilibrium_start``: add the equilibrium-start run (then the ramped
    run only when ``smoothing`` is given)."""
    rtol = profile.rtol if rtol is None else rtol
    base = {"assembly": assembly} if assembly != "raise" else {}
    specs = [RunSpec("mbd", f"MBD (IDA, {formulation}, rtol {rtol:g})", "mbd",
                     dict(base, rtol=rtol, formulation=formulation))]
    if damping_ratio is not None:
        base["damping_ratio"] = damping_ratio
    if safety is not None:
        base["safety"] = safety
    if kp is not None:  # one FE run: dt follows from kp, or is the (first) given dt
        fe = [dict(base, kp=float(kp), **({"dt": float(dts[0])} if dts else {}))]
    else:
        dts = list(profile.fe_dts if dts is None else dts)
        fe = [dict(base, dt=float(d)) for d in dts]
    for i, o in enumerate(fe):
        specs.append(RunSpec("fe" if i == 0 else f"fe{i + 1}", "FE " + _fe_text(o), "fe", o))
    if fe:
        if smoothing is None and not equilibrium_start:
            smoothing = profile.smoothing
        if smoothing:
            o = dict(fe[0], smoothing=float(smoothing))
            specs.append(RunSpec("fe-smooth", f"FE {_fe_text(fe[0])}, inputs ramped over {smoothing:g} s", "fe", o))
        if equilibrium_start:
            o = dict(fe[0], equilibrium_start=True)
            specs.append(RunSpec("fe-eq", f"FE {_fe_text(fe[0])}, equilibrium start", "fe", o))
    return specs


def _fe_text(o: dict) -> str:
    if "kp" in o:
        return f"kp {o['kp']:g} N/m" + (f", dt {o['dt']:g} s" if "dt" in o else "")
    return f"dt {o['dt']:g} s"


def execute(scene: Scene, spec: RunSpec, profile: Profile, t_end: float, grid: np.ndarray, *, repeats: int = 3,
            progress: Callable[[str, float], None] | None = None) -> Run:
    """One run: solved (densely sampled on the FE path), then timed ``repeats`` times; a solver
    failure is recorded in ``Run.error``, not raised."""
    run = Run(spec)
    wall0 = time.perf_counter()
    nrep = max(1, int(repeats))
    stage = {"k": 0}
    total = nrep + (1 if spec.method == "fe" else 0)

    def prog(f):
        if progress:
            progress(spec.label, (stage["k"] + min(max(f, 0.0), 1.0)) / total)

    try:
        if spec.method == "mbd":
            res = simulate(scene, method="mbd", t_end=t_end, output_times=grid, progress=prog, **spec.options)
            run.cpu.append(res.stats["cpu_time"])
            keep, dense = res, res
        else:
            from ..solvers import explicit

            dt = spec.options.get("dt")
            if "kp" in spec.options and dt is None:
                dt = explicit.plan(scene, **spec.options).dt
            times, k = fe_grid(grid, t_end, dt)
            dense = simulate(scene, method="fe", t_end=t_end, output_times=times, progress=prog, **spec.options)
            rows = nearest_rows(dense.t, grid)
            if profile.zoom is not None:
                z = np.nonzero((dense.t >= profile.zoom[0]) & (dense.t <= profile.zoom[1]))[0]
                rows = np.union1d(rows, z)
            keep = dense.take(rows)
            keep.meta["sampling"] = (f"report grid (nearest steps) and every {k} steps over "
                                     f"{profile.zoom} s" if profile.zoom else "report grid (nearest steps)")
            keep.meta["dense_sampling_steps"] = k
        if profile.reaction is not None:
            run.dense_t = np.array(dense.t)
            run.dense_f = np.array(channel(dense, ("joint", profile.reaction.joint, profile.reaction.quantity)))
        del dense
        stepping = []
        for _ in range(nrep - len(run.cpu)):
            stage["k"] += 1
            r = simulate(scene, method=spec.method, t_end=t_end, output_times=grid, progress=prog, **spec.options)
            run.cpu.append(r.stats["cpu_time"])
            if "cpu_time_stepping" in r.stats:
                stepping.append(r.stats["cpu_time_stepping"])
        keep.stats["cpu_time_repeats"] = list(run.cpu)
        keep.stats["cpu_time_median"] = run.cpu_median
        if stepping:  # of the timed runs (the densely sampled run's own count includes its recording)
            keep.stats["cpu_time_stepping_median"] = statistics.median(stepping)
        run.result = keep
    except SolverError as e:  # bad input (SceneError, AssemblyError) was refused before any run
        run.error = str(e)
        run.result = None
    run.wall = time.perf_counter() - wall0
    if progress:
        progress(spec.label, 1.0)
    return run


def compare(scene: Scene | str, *, rtol=None, formulation: str = "ggl", dts=None, kp=None, damping_ratio=None,
            safety=None, smoothing=None, equilibrium_start: bool = False, t_end: float | None = None,
            repeats: int = 3, progress: Callable[[str, float], None] | None = None,
            on_plan: Callable[[list], None] | None = None, assembly: str = "raise") -> Comparison:
    """Run ``scene`` on both paths (see :func:`plan_runs` for the runs) and return the Comparison.
    Bad input (a law that is not finite over the run, an initial state that does not assemble or
    moves too much: ``assembly`` as for tb.simulate) raises before any run."""
    wall0 = time.perf_counter()
    c0 = time.process_time()
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    cs = compile_scene(scene)
    build_cpu = time.process_time() - c0
    profile = profile_for(scene)
    t_end = float(scene.t_end if t_end is None else t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise SolverError(f"t_end must be a finite number of seconds > 0, got {t_end!r}")
    scene.check_laws(0.0, t_end)  # bad input: refused before any run (SceneError, AssemblyError)
    from ..solvers.assembly import assemble

    assemble(_core.DaeSystem(cs.model), cs, 0.0, mode=assembly)
    extra = [b for b, _ in cs.breakpoints]
    if profile.handbook:
        extra += list(profile.handbook.times)
    grid = report_grid(t_end, profile.report_points, extra, profile.min_report_step)
    specs = plan_runs(profile, rtol=rtol, formulation=formulation, dts=dts, kp=kp, damping_ratio=damping_ratio,
                      safety=safety, smoothing=smoothing, equilibrium_start=equilibrium_start, assembly=assembly)
    runs = {}
    if profile.generic:  # the FE step and the window are planned from the MBD run (profiles.planned)
        if on_plan:
            on_plan(specs[:1])
        runs["mbd"] = execute(scene, specs[0], profile, t_end, grid, repeats=repeats, progress=progress)
        fe = {k: v for k, v in (("dt", dts[0] if dts else None), ("kp", kp), ("safety", safety),
                                ("damping_ratio", damping_ratio)) if v is not None}
        profile = planned(profile, scene, t_end, runs["mbd"].result, **fe)
        specs = plan_runs(profile, rtol=rtol, formulation=formulation, dts=dts, kp=kp, damping_ratio=damping_ratio,
                          safety=safety, smoothing=smoothing, equilibrium_start=equilibrium_start,
                          assembly=assembly)[1:]
    if on_plan:
        on_plan(specs)
    for spec in specs:
        if spec.role not in runs:
            runs[spec.role] = execute(scene, spec, profile, t_end, grid, repeats=repeats, progress=progress)
    opts = dict(rtol=rtol, formulation=formulation, dts=dts, kp=kp, damping_ratio=damping_ratio, safety=safety,
                smoothing=smoothing, equilibrium_start=equilibrium_start, t_end=t_end, repeats=repeats,
                assembly=assembly)
    return Comparison(scene, profile, t_end, grid, runs, build_cpu, time.perf_counter() - wall0, opts)


# ------------------------------------------------------------------------------------ tables
def timing_table(cmp: Comparison) -> Table:
    """Time step and CPU time per run, with the paper's numbers beside ours where it has them
    (the solver's work per run is in work_table)."""
    p = cmp.profile
    paper_ok = p.paper_timing_of is not None and abs(cmp.t_end - p.paper_timing_of) < 1e-12
    cols = ["path", "run", "time step [s]", "steps", "CPU median [s]", "CPU min [s]", "CPU max [s]", "status"]
    if p.paper_timing:
        cols += ["paper time step [s]", "paper CPU [s]", "paper tolerance"]
    rows = []
    for r in cmp.runs.values():
        o, res = r.spec.options, r.result
        paper = None
        if paper_ok:
            key = "mbd" if r.spec.method == "mbd" else ("fe", o.get("dt"))
            if r.spec.method == "mbd" or not any(k in o for k in ("smoothing", "equilibrium_start", "kp")):
                paper = p.paper_timing.get(key)
        extra = list(paper or (None, None, None)) if p.paper_timing else []
        if res is None:
            rows.append([r.spec.method.upper(), r.label, None, None, None, None, None, f"failed: {r.error}", *extra])
            continue
        st = res.stats
        step = cmp.t_end / max(st["steps"], 1) if r.spec.method == "mbd" else st["dt"]
        rows.append([r.spec.method.upper(), r.label, step, st["steps"], r.cpu_median, min(r.cpu), max(r.cpu), "ok",
                     *extra])
    n = max((len(r.cpu) for r in cmp.runs.values()), default=0)
    cap = (f"CPU: process CPU time of the solve alone, median (min, max) of {n} repeats; MBD time step: the mean "
           f"step t_end/steps of IDA's variable step. Scene load and compile: {1e3 * cmp.build_cpu:.3g} ms CPU.")
    if p.paper_timing:
        cap += (f" The paper's columns: its runs on a {PAPER_MACHINE}, " + ("same scenario." if paper_ok else
                f"given only for the paper's {p.paper_timing_of} s scenario."))
    return Table(p.timing_key + "-timing", p.timing_title, cols, rows, caption=cap)


def work_table(cmp: Comparison) -> Table:
    """What each run's solver did: tolerance or penalty, evaluations, the FE stepping loop's share
    of the CPU time, repeats and the wall time of all of them."""
    cols = ["run", "tolerance or penalty", "steps", "function evaluations", "Jacobian evaluations",
            "FE stepping CPU median [s]", "repeats", "wall, all repeats [s]"]
    rows = []
    for r in cmp.runs.values():
        o, res = r.spec.options, r.result
        st = res.stats if res is not None else {}
        if r.spec.method == "mbd":
            tol = f"rtol {o['rtol']:g}" + (f", atol {o['atol']:g} m" if o.get("atol") else "")
        else:
            if "kp" in o:
                tol = f"kp {o['kp']:g} N/m"
            elif "kp_scale" in st:
                tol = f"kp from dt (x{st['kp_scale']:.3g} of each joint's solo maximum)"
            else:
                tol = "kp from dt"
            tol += f", damping ratio {st.get('damping_ratio', o.get('damping_ratio', 0.1)):g}"
        if res is None:
            rows.append([r.label, tol, None, None, None, None, len(r.cpu), r.wall])
        elif r.spec.method == "mbd":
            rows.append([r.label, tol, st["steps"], st["residual_evals"], st["jacobian_evals"], None, len(r.cpu), r.wall])
        else:
            rows.append([r.label, tol, st["steps"], st["steps"], None, st.get("cpu_time_stepping_median"), len(r.cpu),
                         r.wall])
    return Table("solver-work", "Solver work per run", cols, rows,
                 caption="FE function evaluations: one force evaluation per step. FE stepping CPU: the part of the CPU "
                         "median spent in the C++ stepping loop (the rest: penalty planning, outputs). Wall time: "
                         "every repeat plus, on the FE path, the densely sampled run that feeds the figures.")


def handbook_table(cmp: Comparison) -> Table | None:
    hb = cmp.profile.handbook
    if hb is None:
        return None
    runs = [r for r in cmp.runs.values() if r.ok and not any(k in r.spec.options for k in ("smoothing", "equilibrium_start"))]
    cols = ["t [s]", "Handbook beta [rad]"]
    for r in runs:
        cols += [f"{r.label} [rad]", f"{r.label} diff [%]"]
    cols += ["paper MBD [rad]", "paper FE dt 4e-6 [rad]", "paper MBD diff [%]", "paper FE diff [%]"]
    rows = []
    for i, t in enumerate(hb.times):
        if t > cmp.t_end + 1e-12:
            continue
        h = hb.values[i]
        row = [t, h]
        for r in runs:
            v = float(values_at(r.result, hb.channel, [t])[0])
            row += [v, 100.0 * (v - h) / h]
        row += [hb.paper_mbd[i], hb.paper_fe[i], 100 * (hb.paper_mbd[i] - h) / h, 100 * (hb.paper_fe[i] - h) / h]
        rows.append(row)
    return Table("table2-crank-angle", "Crank angle beta (K1) against the Handbook (paper, Table 2)", cols, rows,
                 digits=6, caption="Difference = 100 (value - Handbook) / Handbook. The Handbook (Kane's method) "
                 "started from beta0 = -0.061994 rad, the scene from the consistent -0.0617139 rad, so a few "
                 "tenths of a percent at 5 ms come from the start alone. FE values at the exact times (the "
                 "nearest step moved by its rate when dt does not divide the time).")


def _averaged(t, f, w):
    return an.moving_average(t, f, w) if len(t) > 2 else f


def reaction_table(cmp: Comparison) -> Table | None:
    rs = cmp.profile.reaction
    mbd = cmp.run("mbd")
    if rs is None or mbd is None:
        return None
    w = cmp.profile.window
    dim = mbd.dense_f.shape[1]
    comps = "xyz"[:dim]
    osc = cmp.profile.osc
    if osc is not None:
        osc = (osc[0], min(osc[1], cmp.t_end - w))
        if not osc[1] > osc[0] + 2 * w:
            osc = None
    tm, fm = mbd.dense_t, mbd.dense_f
    am = _averaged(tm, fm, w)
    sel = (tm >= 0.5 * w) & (tm <= cmp.t_end - 0.5 * w)
    cols = ["run", "RMS |time-averaged FE - MBD| [N]", "RMS |MBD| [N]"]
    cols += [f"oscillation amplitude F{c} [N]" for c in comps] + ["dominant frequency [Hz]"]
    rows = []
    for r in cmp.runs.values():
        if not r.ok or r.dense_t is None:
            continue
        row = [r.label]
        if r.role == "mbd":
            row += [0.0, float(np.sqrt(np.mean(np.sum(fm[sel] ** 2, axis=1))))]
        else:
            a = np.column_stack([np.interp(tm, r.dense_t, _averaged(r.dense_t, r.dense_f, w)[:, k]) for k in range(dim)])
            row += [float(np.sqrt(np.mean(np.sum((a - am)[sel] ** 2, axis=1)))),
                    float(np.sqrt(np.mean(np.sum(fm[sel] ** 2, axis=1))))]
        if osc is not None:
            amp = an.oscillation_amplitude(r.dense_t, r.dense_f, w, *osc)
            row += [float(x) for x in amp]
            kbig = int(np.argmax(amp))
            row.append(None if r.role == "mbd" else an.dominant_frequency(r.dense_t, r.dense_f[:, kbig], w, *osc))
        else:
            row += [None] * (dim + 1)
        rows.append(row)
    oc = f" over {osc[0]:g}-{osc[1]:g} s" if osc else ""
    return Table(f"reaction-{rs.joint}", f"{rs.what.capitalize()} at joint {rs.joint}: FE against MBD", cols, rows,
                 caption=f"Time averages: centred moving averages over {1e3 * w:g} ms of every recorded sample, "
                         f"the MBD curve averaged the same way, compared where the window fits. Oscillation "
                         f"amplitude: sqrt(2) x RMS of the deviation from that average{oc} (on the MBD row: the "
                         f"measure's floor, the reaction's own curvature); frequency: the spectrum's peak of "
                         f"the largest component.")


def energy_table(cmp: Comparison) -> Table:
    tf = cmp.profile.energy_from
    if tf is not None and not tf < cmp.t_end:
        tf = None
    cols = ["run", "total at t0 [J]", "total at end [J]", "drive work [J]", "dissipated by dampers [J]",
            "balance drift (relative)"]
    if tf is not None:
        cols.append(f"total-energy drift after {tf:g} s (relative)")
    rows = []
    for r in cmp.runs.values():
        if not r.ok:
            continue
        res = r.result
        e = res.energy
        bal = e.total - e.work + e.dissipated
        scale = np.max(np.abs(e.total)) + np.max(np.abs(e.work))
        row = [r.label, e.total[0], e.total[-1], e.work[-1], e.dissipated[-1],
               float(np.max(np.abs(bal - bal[0])) / scale) if scale > 0 else 0.0]
        if tf is not None:
            row.append(an.energy_drift(res.t, e.total, tf))
        rows.append(row)
    cap = ("Total = kinetic + potential (+ penalty energy on the FE path). Balance = total - work + dissipated "
           "(constant in an exact solution), its largest change over the run relative to max |total| + max |work|.")
    if tf is not None:
        cap += f" After {tf:g} s nothing works on the mechanism: the total energy must stay constant (paper, Fig. 10)."
    return Table("energy", "Energy balance of each run", cols, rows, caption=cap)


def difference_table(cmp: Comparison) -> Table | None:
    mbd = cmp.run("mbd")
    if mbd is None:
        return None
    chans = [(ch, comp, lab) for ps in cmp.profile.plots for ch, comp, lab in ps.panels if ch[0] != "energy"]
    cols = ["run"] + [f"max |FE - MBD| {lab}" for _, _, lab in chans]
    rows = []
    for r in cmp.runs.values():
        if r.role == "mbd" or not r.ok:
            continue
        row = [r.label]
        for ch, comp, _ in chans:
            d = np.abs(values_at(r.result, ch, mbd.result.t) - channel(mbd.result, ch))
            row.append(float(np.max(d if comp is None else d[:, comp])))
        rows.append(row)
    return Table("differences", "Largest differences between the paths", cols, rows,
                 caption="Over the report grid; FE values moved to the exact output times with their rates.")


# ------------------------------------------------------------------------------------ figures
def _color(role: str) -> str | None:
    return COLORS.get(role)


def line_figures(cmp: Comparison) -> list[Figure]:
    """One figure per PlotSpec: each channel's whole run (and its end), and the difference of each
    FE run from MBD at the MBD outputs (curves that lie on top of each other differ there)."""
    figs = []
    mbd = cmp.run("mbd")
    for ps in cmp.profile.plots:
        roles = [ro for ro in ps.roles if ro in cmp.runs]
        panels = []
        lz = cmp.profile.line_zoom
        xls = (None, ((1 - lz) * cmp.t_end, cmp.t_end)) if lz else (None,)
        for i, (ch, comp, lab) in enumerate(ps.panels):
            series, diffs = [], []
            for ro in roles:
                r = cmp.runs[ro]
                if not r.ok:
                    continue
                y = channel(r.result, ch)
                if comp is not None:
                    y = y[:, comp]
                is_mbd = ro == "mbd"
                series.append(Series(r.label, r.result.t, y, color=_color(ro), lw=1.6 if is_mbd else 1.0,
                                     ls="--" if is_mbd else "-", z=3 if is_mbd else 2))
                if mbd is not None and not is_mbd:
                    d = values_at(r.result, ch, mbd.result.t) - channel(mbd.result, ch)
                    diffs.append(Series(r.label, mbd.result.t, d if comp is None else d[:, comp], color=_color(ro),
                                        lw=1.0))
            msg = None if series else "no successful run to show"
            row = [Panel(lab, series, xlim=xl, message=msg,
                         title=(None if i else ("end of the run" if xl else "whole run")) if lz else None)
                   for xl in xls]
            if mbd is not None and len(roles) > 1:
                row.append(Panel(f"FE - MBD, {lab}", diffs, title=None if i else "FE - MBD", legend=i == 0,
                                 message=None if diffs else "no FE run to compare"))
            panels.append(row)
        cap = ps.caption + _failures_note(cmp, roles)
        figs.append(Figure(ps.key, ps.title, cap, panels))
    return figs


def _failures_note(cmp: Comparison, roles) -> str:
    bad = [cmp.runs[ro] for ro in roles if ro in cmp.runs and not cmp.runs[ro].ok]
    return "".join(f" Not shown: {r.label} failed ({(r.error or '').split('.')[0]})." for r in bad)


def reaction_figures(cmp: Comparison) -> list[Figure]:
    rs = cmp.profile.reaction
    if rs is None:
        return []
    mbd = cmp.run("mbd")
    w = cmp.profile.window
    figs = []
    any_run = mbd or next((r for r in cmp.runs.values() if r.ok), None)
    if any_run is None:
        return []
    dim = any_run.dense_f.shape[1]
    zoom = cmp.profile.zoom
    if zoom is not None and zoom[0] >= cmp.t_end:
        zoom = None
    if zoom is not None:
        zoom = (zoom[0], min(zoom[1], cmp.t_end))
    for key, title, roles, caption in rs.figures:
        present = [ro for ro in roles if ro in cmp.runs]
        if not present:
            continue
        rows = []
        for k in range(dim):
            comp = "xyz"[k]
            cols = []
            for xl in (None, zoom) if zoom else (None,):
                series = []
                for ro in present:
                    r = cmp.runs[ro]
                    if not r.ok:
                        continue
                    c = _color(ro)
                    te, ye = _envelope(r.dense_t, r.dense_f[:, k], 1500, xl)
                    series.append(Series(f"{r.label}, raw", te, ye, color=c, lw=0.5, alpha=0.35, z=1))
                    avg = _averaged(r.dense_t, r.dense_f[:, k], w)
                    ts, ys = _thin(r.dense_t, avg, 20000, xl)
                    series.append(Series(f"{r.label}, averaged over {1e3 * w:g} ms", ts, ys, color=c, lw=1.3, z=2))
                if mbd is not None:
                    series.append(Series(mbd.label, mbd.dense_t, mbd.dense_f[:, k], color="black", lw=1.0, ls="--", z=3))
                ylabel = f"F{comp} [N]"
                cols.append(Panel(ylabel, series, xlim=xl, title=("zoom" if xl else "whole run") if k == 0 else None,
                                  message=None if series else "no successful run to show"))
            rows.append(cols)
        figs.append(Figure(key, title, caption + _failures_note(cmp, present), rows))
    return figs


def _envelope(t, y, bins, xlim):
    """A dense oscillating signal as it looks at figure resolution: its minimum and maximum in each
    of ``bins`` time bins, alternately (all samples when there are not many more than that)."""
    if xlim is not None:
        sel = (t >= xlim[0]) & (t <= xlim[1])
        t, y = t[sel], y[sel]
    if len(t) <= 4 * bins:
        return t, y
    edges = np.linspace(t[0], t[-1], bins + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    starts = np.searchsorted(idx, np.arange(bins))
    starts = starts[starts < len(t)]
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    tc = 0.5 * (edges[idx[starts]] + edges[idx[starts] + 1])
    out_t = np.repeat(tc, 2)
    out_y = np.empty(2 * len(starts))
    out_y[0::2], out_y[1::2] = lo, hi
    return out_t, out_y


def _thin(t, y, n, xlim):
    """At most about n points of a smooth curve (inside xlim when given)."""
    if xlim is not None:
        sel = (t >= xlim[0]) & (t <= xlim[1])
        t, y = t[sel], y[sel]
    step = max(1, len(t) // n)
    return t[::step], y[::step]


# ------------------------------------------------------------------------------------ report
def comparison_report(cmp: Comparison, *, command: str | None = None) -> Report:
    s = cmp.scene
    lines = [f"Scene {s.name!r} ({s.description or 'no description'}), simulated 0-{cmp.t_end:g} s on both "
             f"paths. Runs: " + "; ".join(r.label for r in cmp.runs.values()) + "."]
    lines.append("MBD path: joints as algebraic constraints with multipliers, integrated by SUNDIALS IDA "
                 "(variable-order BDF). FE path: the same joints as penalty spring-dampers, explicit central "
                 "differences, penalties the largest stable ones for the time step.")
    if cmp.profile.generic:
        lines.append("This scene is not one of the paper's benchmarks: generic figures (first bodies or joint "
                     "coordinates, the first joint's reaction, the energies).")
        if cmp.profile.plan is not None:
            lines.append("Planned from the scene and the MBD run (docs/report.md): " + cmp.profile.plan.describe() + ".")
    tables = [timing_table(cmp), work_table(cmp)]
    info = machine_info()
    tables.append(machine_table(info, {"scene load + compile CPU [s]": cmp.build_cpu,
                                       "wall time of all runs [s]": cmp.wall}))
    sections = [Section("Runs and CPU time", "\n\n".join(lines), [], tables)]
    lf = {f.key: f for f in line_figures(cmp)}
    motion_keys = [k for k in lf if "energy" not in k]
    energy_keys = [k for k in lf if "energy" in k]
    mt = [t for t in (handbook_table(cmp), difference_table(cmp)) if t is not None]
    sections.append(Section("Body motion", "", [lf[k] for k in motion_keys], mt))
    rf = reaction_figures(cmp)
    rt = reaction_table(cmp)
    if rf or rt:
        sections.append(Section("Joint reaction forces",
                                "The FE path's reactions are the penalty forces; they oscillate at the penalty "
                                "frequencies about the MBD reactions, and their time average is what compares.",
                                rf, [rt] if rt else []))
    sections.append(Section("Energy conservation", "", [lf[k] for k in energy_keys], [energy_table(cmp)]))
    notes = [f"Failed: {r.label}: {r.error}" for r in cmp.failed]
    results = {r.role: r.result for r in cmp.runs.values() if r.ok}
    meta = dict(kind="compare", scene=s.name, scene_hash=s.content_hash(), t_end=cmp.t_end, command=command,
                written=time.strftime("%Y-%m-%d %H:%M:%S"), machine=info, options=cmp.options,
                build_cpu=cmp.build_cpu, wall=cmp.wall,
                runs={r.role: dict(label=r.label, method=r.spec.method, options=r.spec.options, ok=r.ok,
                                   error=r.error, cpu=r.cpu, cpu_median=r.cpu_median, wall=r.wall)
                      for r in cmp.runs.values()})
    head, files = report_view(s, results, {r.role: r.label for r in cmp.runs.values()})
    return Report(f"twinbody: {s.name}, MBD against FE", sections, results, meta, notes, head, files)
