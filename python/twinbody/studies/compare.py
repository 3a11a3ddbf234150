"""Side by side: one scene solved on the MBD path and the FE path, with the paper's figures and tables.

:func:`compare` runs the paths (MBD at one tolerance; FE at one or more time steps and, for the
paper's Fig. 8, with smoothed inputs or an equilibrium start), times them honestly and builds the
comparison as data; comparison_report.py turns it into a :class:`twinbody.studies.report.Report`.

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
from .profiles import Profile, channel, planned, profile_for
from ..result import Result
from ..scenes.registry import load_scene
from ..scenes.scene import Scene
from ..solvers.simulate import simulate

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


def report_grid(t_end: float, points: int, extra=(), min_step: float = 0.0) -> np.ndarray:
    h = max(an.nice_step(t_end / points), min_step)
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
