"""Speed against error: a work-precision study of both paths on one scene.

A reference solution is computed once, on the MBD path at a tight tolerance (``Profile.ref_rtol``,
GGL formulation; a looser one is tried if IDA cannot meet it), and cached on disk under a key made
of the scene's content, the end time, the package version, the reference settings and the output
grid (``~/.cache/twinbody``, ``$TWINBODY_CACHE`` or ``cache_dir=``). Then the MBD path runs over a
range of tolerances for each formulation and the FE path over a range of time steps, each
``repeats`` times; for every run the study records

* CPU time: the solver's own process CPU time of the solve (median, min and max of the repeats);
  steps, residual (MBD) or force (FE: one per step) evaluations and Jacobian evaluations;
* motion error: the largest absolute difference from the reference over the run, on a uniform grid
  of about 1000 intervals, of the profile's motion channels (the crank angle for the squeezer, the
  joint coordinates for the robot, every body angle for other planar scenes);
* reaction error: the RMS over time windows spread over the run and over all joints of
  |time-averaged reaction - time-averaged reference reaction| (N). Each window is ``Profile.window``
  long and recorded at every FE step (the penalty oscillation aliases into coarser samples); the
  relative value divides by the RMS of the reference's averaged reactions;
* energy drift: the largest |dB(t) - dB_ref(t)| relative to max |total energy| + max |drive work|
  of the reference, where B = kinetic + potential (+ penalty) - drive work and dB(t) = B(t) - B(0):
  the departure from the energy balance that the reference keeps (zero without dampers), so the
  energy the FE path's penalty dampers take out counts as error.

A run that fails is recorded with its message and the study goes on (:attr:`Bench.failed`).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from .. import analysis as an
from .compare import report_grid
from ..errors import AssemblyError, SolverError
from ..model import compile_scene
from .profiles import Profile, profile_for_run, values_at
from .report import Figure, Panel, Section, Series, Table, machine_info, machine_table
from ..result import Result
from ..scenes.registry import load_scene
from ..scenes.scene import Scene
from ..solvers.simulate import simulate

CACHE_SCHEMA = 1
MARKERS = {"ggl": "o", "index1": "s", "index3": "^"}
MBD_COLORS = {"ggl": "black", "index1": "tab:gray", "index3": "tab:olive"}


def default_cache_dir() -> Path:
    if os.environ.get("TWINBODY_CACHE"):
        return Path(os.environ["TWINBODY_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "twinbody"


@dataclass
class BenchConfig:
    rtols: tuple
    formulations: tuple
    dts: tuple
    repeats: int = 3
    ref_rtol: float = 1e-11
    ref_formulation: str = "ggl"
    windows: int = 20
    fe_options: dict = field(default_factory=dict)

    @classmethod
    def for_profile(cls, p: Profile, **over) -> "BenchConfig":
        kw = dict(rtols=p.bench_rtols, formulations=p.bench_formulations, dts=p.bench_dts, ref_rtol=p.ref_rtol)
        kw.update({k: v for k, v in over.items() if v is not None})
        return cls(**kw)


@dataclass
class Grids:
    coarse: np.ndarray
    windows: list          # (a, b) time windows of the reaction averages
    width: float

    def times(self, dt: float | None = None) -> np.ndarray:
        """Output times: the coarse grid and the windows, at every step of dt (FE) or 40 samples
        per window (MBD)."""
        pts = [self.coarse]
        for a, b in self.windows:
            if dt is None:
                pts.append(np.linspace(a, b, 41))
            else:
                k0, k1 = math.floor(a / dt + 1e-9), math.ceil(b / dt - 1e-9)
                pts.append(dt * np.arange(k0, k1 + 1))
        end = self.coarse[-1]
        return np.unique(np.clip(np.round(np.concatenate(pts), 13), 0.0, end))


def bench_grids(profile: Profile, t_end: float, n_windows: int, breakpoints=()) -> Grids:
    coarse = report_grid(t_end, 1000, breakpoints)
    w = min(profile.window, t_end / (3.0 * max(n_windows, 1)))
    starts = np.linspace(w, t_end - 2 * w, n_windows) if n_windows > 0 else []
    return Grids(coarse, [(float(a), float(a + w)) for a in starts], w)


@dataclass
class BenchRun:
    path: str                # "MBD" or "FE"
    formulation: str | None
    rtol: float | None
    dt: float | None
    options: dict
    cpu: list = field(default_factory=list)
    status: str = "ok"
    message: str | None = None
    steps: int | None = None
    fevals: int | None = None
    jevals: int | None = None
    motion: float = float("nan")
    reaction: float = float("nan")
    reaction_rel: float = float("nan")
    energy: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def label(self) -> str:
        return f"MBD {self.formulation} rtol {self.rtol:g}" if self.path == "MBD" else f"FE dt {self.dt:g} s"

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu) if self.cpu else float("nan")


@dataclass
class Bench:
    scene: Scene
    profile: Profile
    config: BenchConfig
    t_end: float
    grids: Grids
    reference: Result
    reference_info: dict
    runs: list
    wall: float = float("nan")
    peers: list = field(default_factory=list)   # PeerPoint (add_peers)
    peer_note: str = ""                          # why there are no peer points, if there are none


    @property
    def failed(self) -> list:
        return [r for r in self.runs if not r.ok]


# ------------------------------------------------------------------------------------ reference
def reference(scene: Scene, profile: Profile, cfg: BenchConfig, t_end: float, grids: Grids,
              cache_dir: Path | None = None, progress: Callable[[str, float], None] | None = None):
    """The cached reference Result and a dict saying how it was obtained."""
    times = grids.times(None)
    key_src = dict(schema=CACHE_SCHEMA, scene=scene.content_hash(), t_end=t_end, version=__version__,
                   rtol=cfg.ref_rtol, formulation=cfg.ref_formulation,
                   grid=hashlib.sha256(np.ascontiguousarray(times).tobytes()).hexdigest())
    key = hashlib.sha256(json.dumps(key_src, sort_keys=True).encode()).hexdigest()[:20]
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = cache_dir / f"reference-{_slug(scene.name)}-{key}.h5"
    if path.exists():
        try:
            res = Result.load(path)
            if len(res.t) == len(times):
                return res, dict(path=str(path), key=key, cached=True, rtol=res.meta.get("rtol"),
                                 formulation=res.meta.get("formulation"), cpu=res.stats.get("cpu_time"))
        except Exception:  # a damaged cache file: compute again
            pass
    err = None
    for factor in (1.0, 3.0, 10.0, 30.0):
        rtol = cfg.ref_rtol * factor
        try:
            res = simulate(scene, method="mbd", rtol=rtol, formulation=cfg.ref_formulation, t_end=t_end,
                           output_times=times,
                           progress=(lambda f: progress("reference", f)) if progress else None)
            break
        except SolverError as e:
            err = e
    else:
        raise SolverError(f"the reference solution of scene {scene.name!r} failed at rtol {cfg.ref_rtol:g} to "
                          f"{30 * cfg.ref_rtol:g}: {err}") from err
    cache_dir.mkdir(parents=True, exist_ok=True)
    res.save(path)
    return res, dict(path=str(path), key=key, cached=False, rtol=rtol, formulation=cfg.ref_formulation,
                     cpu=res.stats["cpu_time"])


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in s)


# ------------------------------------------------------------------------------------ errors
def errors(res: Result, ref: Result, grids: Grids, profile: Profile) -> dict:
    ts = grids.coarse
    motion = 0.0
    for ch in profile.motion:
        d = np.abs(values_at(res, ch, ts) - values_at(ref, ch, ts))
        motion = max(motion, float(np.max(d)))
    sq, sq_ref, n = 0.0, 0.0, 0
    for j in ref.names["joints"]:
        mr = window_means(ref.t, ref.joint(j).force, grids.windows)
        mx = window_means(res.t, res.joint(j).force, grids.windows)
        sq += float(np.sum((mx - mr) ** 2))
        sq_ref += float(np.sum(mr ** 2))
        n += len(grids.windows)
    reaction = math.sqrt(sq / n) if n else float("nan")
    rel = math.sqrt(sq / sq_ref) if sq_ref > 0 else float("nan")

    def balance(r):
        k = _nearest(r.t, ts)
        e = r.energy
        b = (e.total - e.work)[k]
        return b - b[0]
    er = ref.energy
    scale = float(np.max(np.abs(er.total)) + np.max(np.abs(er.work)))
    energy = float(np.max(np.abs(balance(res) - balance(ref)))) / scale if scale > 0 else float("nan")
    return dict(motion=motion, reaction=reaction, reaction_rel=rel, energy=energy)


def window_means(t, x, windows) -> np.ndarray:
    """Time averages of x over each (a, b) window (analysis.window_mean for many windows at once)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if not windows:
        return np.zeros((0,) + x.shape[1:])
    w = np.asarray(windows, float)
    if w.min() < t[0] or w.max() > t[-1]:
        raise ValueError("averaging windows must lie inside the samples")
    I = an._cumulative(t, x)
    lo, hi = an._integral_at(t, x, I, w[:, 0]), an._integral_at(t, x, I, w[:, 1])
    return (hi - lo) / (w[:, 1] - w[:, 0]).reshape((-1,) + (1,) * (x.ndim - 1))


def _nearest(t, times):
    k = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    return np.where(np.abs(t[k - 1] - times) <= np.abs(t[k] - times), k - 1, k)


# ------------------------------------------------------------------------------------ the study
def _record(r: BenchRun, res: Result, ref: Result, grids: Grids, profile: Profile) -> None:
    """Counts and errors of a run's first repeat."""
    st = res.stats
    r.steps = int(st["steps"])
    r.fevals = int(st["residual_evals"]) if r.path == "MBD" else int(st["steps"])
    r.jevals = int(st["jacobian_evals"]) if r.path == "MBD" else None
    e = errors(res, ref, grids, profile)
    r.motion, r.reaction, r.reaction_rel, r.energy = e["motion"], e["reaction"], e["reaction_rel"], e["energy"]


def _run_parallel(scene: Scene, runs: list, cfg: BenchConfig, t_end: float, grids: Grids, ref: Result,
                  profile: Profile, workers, scheduler, progress) -> None:
    """Every repeat of every run on the sweep executors (twinbody.sweep.map_runs): local worker
    processes or a Dask cluster. CPU times are each worker's process time of its solve."""
    from ..sweep import map_runs

    reps = max(1, cfg.repeats)
    jobs = [(r, i) for r in runs for i in range(reps)]
    pairs = [(scene, dict(r.options, method=r.path.lower(), t_end=t_end, output_times=grids.times(r.dt)))
             for r, _ in jobs]
    done: dict[int, int] = {}
    for j, res in map_runs(pairs, workers=workers, scheduler=scheduler):
        r, i = jobs[j]
        done[id(r)] = done.get(id(r), 0) + 1
        if isinstance(res, BaseException):
            if r.status == "ok":
                r.status = "failed"
                r.message = str(res) if isinstance(res, (SolverError, AssemblyError)) else f"{type(res).__name__}: {res}"
        elif r.status == "ok":
            r.cpu.append(res.stats["cpu_time"])
            if r.steps is None:
                _record(r, res, ref, grids, profile)
        if progress:
            progress(r.label, done[id(r)] / reps)


def bench(scene: Scene | str, config: BenchConfig | None = None, *, t_end: float | None = None,
          cache_dir: Path | None = None, progress: Callable[[str, float], None] | None = None,
          on_plan: Callable[[list], None] | None = None, workers: int | None = None,
          scheduler: str | None = None, profile: Profile | None = None) -> Bench:
    """The study (module docstring). With ``workers`` (local processes) or ``scheduler`` (a Dask
    scheduler address) the runs go to the sweep executors, in parallel; otherwise one after another.
    ``profile``: the scene's (profiles.profile_for_run when None: a generic one is planned from an
    MBD run of its own)."""
    wall0 = time.perf_counter()
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t_end = float(scene.t_end if t_end is None else t_end)
    profile = profile if profile is not None else profile_for_run(scene, t_end)
    cfg = config or BenchConfig.for_profile(profile)
    cs = compile_scene(scene)
    grids = bench_grids(profile, t_end, cfg.windows, [b for b, _ in cs.breakpoints])
    # energy="off": the study measures every run's energy drift itself (an index-3 run that fails the
    # MBD path's own energy check is a data point here, not a failure)
    runs = [BenchRun("MBD", f, float(r), None, dict(rtol=float(r), formulation=f, energy="off"))
            for f in cfg.formulations for r in cfg.rtols]
    runs += [BenchRun("FE", None, None, float(d), dict(cfg.fe_options, dt=float(d))) for d in cfg.dts]
    if on_plan:
        on_plan(["reference"] + [r.label for r in runs])
    ref, info = reference(scene, profile, cfg, t_end, grids, cache_dir, progress)
    if progress:
        progress("reference", 1.0)
    if workers is not None or scheduler is not None:
        _run_parallel(scene, runs, cfg, t_end, grids, ref, profile, workers, scheduler, progress)
        return Bench(scene, profile, cfg, t_end, grids, ref, info, runs, time.perf_counter() - wall0)
    for r in runs:
        times = grids.times(r.dt)
        for i in range(max(1, cfg.repeats)):
            cb = (lambda f, i=i, r=r: progress(r.label, (i + f) / max(1, cfg.repeats))) if progress else None
            try:
                res = simulate(scene, method=r.path.lower(), t_end=t_end, output_times=times, progress=cb,
                               **r.options)
            except (SolverError, AssemblyError) as e:
                r.status, r.message = "failed", str(e)
                break
            r.cpu.append(res.stats["cpu_time"])
            if i == 0:
                _record(r, res, ref, grids, profile)
            del res
        if progress:
            progress(r.label, 1.0)
    return Bench(scene, profile, cfg, t_end, grids, ref, info, runs, time.perf_counter() - wall0)


# ------------------------------------------------------------------------------------ peers
@dataclass
class PeerPoint:
    """One peer at one setting (twinbody.peers), measured like the study's runs: CPU median, the
    motion error against the study's reference on the peer's own output times."""
    peer: str
    setting: str
    cpu: list
    motion: float
    steps: int | None = None

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu)


PEER_STYLE = {"mujoco": ("tab:blue", "v"), "exudyn": ("tab:green", "P"), "drake": ("tab:purple", "*")}


def add_peers(b: Bench, progress: Callable[[str, float], None] | None = None) -> None:
    """The installed peers' points (``pip install ".[peers]"``) for a built-in scene they model, or
    b.peer_note saying why there are none."""
    from .. import peers
    from ..scenes.registry import load_scene as _builtin

    name = b.scene.name
    if name not in peers.CHANNELS:
        b.peer_note = f"no peer models scene {name!r} (they model {', '.join(sorted(peers.CHANNELS))})"
        return
    try:
        same = _builtin(name).content_hash() == b.scene.content_hash()
    except Exception:
        same = False
    if not same:
        b.peer_note = f"scene {name!r} differs from the built-in scene the peers model: no peer points"
        return
    have = peers.available()
    if not have:
        b.peer_note = 'no peer package installed (pip install "twinbody[peers]": mujoco, exudyn, drake)'
        return
    chans = peers.CHANNELS[name]
    for p in have:
        for st in peers.settings(p, name):
            r = peers.run(p, name, st, repeats=b.config.repeats, t_end=b.t_end)
            motion = max(float(np.max(np.abs(r.y[:, i] - values_at(b.reference, ch, r.t))))
                         for i, ch in enumerate(chans) if ch in b.profile.motion)
            b.peers.append(PeerPoint(p, r.setting, r.cpu, motion, r.steps))
            if progress:
                progress(r.setting, 1.0)
    missing = [p for p in peers.PEERS if p not in have]
    if missing:
        b.peer_note = f"not installed: {', '.join(missing)}"


def peers_table(b: Bench) -> Table:
    cols = ["peer", "setting", "CPU median [s]", "motion error", "steps"]
    rows = [[p.peer, p.setting, p.cpu_median, p.motion, p.steps] for p in b.peers]
    return Table("bench-peers", "Peers", cols, rows,
                 caption="Other codes on the same scene (twinbody/peers/): CPU of their solve only, the motion "
                         "error against this study's reference on their own output times. " + b.peer_note)


# ------------------------------------------------------------------------------------ matching
def _loginterp(x, xs, ys):
    """y at x, log-log interpolation along the polyline (xs, ys) (first crossing); None outside."""
    lx, lxs, lys = math.log(x), np.log(xs), np.log(ys)
    for i in range(len(xs) - 1):
        a, b = lxs[i], lxs[i + 1]
        if min(a, b) <= lx <= max(a, b):
            f = 0.0 if a == b else (lx - a) / (b - a)
            return float(math.exp(lys[i] + f * (lys[i + 1] - lys[i])))
    return None


def matching(b: Bench) -> list[dict]:
    """For each successful MBD run: the FE time step with the same motion error (log-log
    interpolation between the FE runs) and the FE CPU time there."""
    fe = sorted([r for r in b.runs if r.path == "FE" and r.ok and r.motion > 0], key=lambda r: -r.dt)
    out = []
    for m in b.runs:
        if m.path != "MBD" or not m.ok or not m.motion > 0:
            continue
        row = dict(formulation=m.formulation, rtol=m.rtol, mbd_error=m.motion, mbd_cpu=m.cpu_median,
                   fe_dt=None, fe_cpu=None, ratio=None, note="")
        if len(fe) >= 2:
            errs = np.array([r.motion for r in fe])
            dt = _loginterp(m.motion, errs, np.array([r.dt for r in fe]))
            if dt is not None:
                cpu = _loginterp(dt, np.array([r.dt for r in fe]), np.array([r.cpu_median for r in fe]))
                row.update(fe_dt=dt, fe_cpu=cpu, ratio=m.cpu_median / cpu if cpu else None)
            elif m.motion < errs.min():
                row["note"] = f"more accurate than the FE run at the smallest dt ({fe[-1].dt:g} s)"
            else:
                row["note"] = f"less accurate than the FE run at the largest dt ({fe[0].dt:g} s)"
        else:
            row["note"] = "fewer than two successful FE runs"
        out.append(row)
    return out


# ------------------------------------------------------------------------------------ report
def runs_table(b: Bench) -> Table:
    cols = ["path", "formulation", "rtol", "dt [s]", "status", "CPU median [s]", "CPU min [s]", "CPU max [s]",
            "repeats", "steps", "function evaluations", "Jacobian evaluations", "motion error",
            "reaction error [N]", "reaction error (relative)", "energy drift (relative)", "message"]
    rows = []
    for r in b.runs:
        rows.append([r.path, r.formulation, r.rtol, r.dt, r.status, r.cpu_median if r.cpu else None,
                     min(r.cpu) if r.cpu else None, max(r.cpu) if r.cpu else None, len(r.cpu), r.steps, r.fevals,
                     r.jevals, r.motion, r.reaction, r.reaction_rel, r.energy, r.message])
    unit = _motion_unit(b.profile)
    return Table("bench-runs", "Work-precision runs", cols, rows,
                 caption=f"Motion error: max over the run of |{_motion_text(b.profile)} - reference| ({unit}). "
                         f"Reaction error: RMS over {len(b.grids.windows)} windows of {1e3 * b.grids.width:g} ms and "
                         f"all joints of the difference of the time-averaged reactions. Energy drift: see the text. "
                         f"CPU: process CPU time of the solve, {b.config.repeats} repeats.")


def _motion_text(p: Profile) -> str:
    if p.motion == (("body", "K1", "angle"),):
        return "crank angle (K1)"
    if all(c[0] == "coord" for c in p.motion):
        return "joint coordinates"
    return "body angles"


def _motion_unit(p: Profile) -> str:
    kinds = {c[0] for c in p.motion}
    return "rad" if kinds == {"body"} else "m or rad"


def matching_table(b: Bench) -> Table:
    cols = ["formulation", "rtol", "MBD motion error", "MBD CPU [s]", "FE dt with that error [s]",
            "FE CPU at that dt [s]", "CPU MBD / FE", "note"]
    rows = [[m["formulation"], m["rtol"], m["mbd_error"], m["mbd_cpu"], m["fe_dt"], m["fe_cpu"], m["ratio"], m["note"]]
            for m in matching(b)]
    return Table("bench-matching", "Which FE time step matches the MBD path's motion accuracy", cols, rows,
                 caption="The FE time step and CPU time are interpolated (log-log) between the FE runs.")


def reference_table(b: Bench) -> Table:
    i = b.reference_info
    rows = [["formulation", i.get("formulation")], ["rtol", i.get("rtol")], ["CPU of the solve [s]", i.get("cpu")],
            ["taken from the cache", i.get("cached")], ["cache file", i.get("path")],
            ["outputs", len(b.reference.t)], ["study wall time [s]", b.wall]]
    return Table("bench-reference", "Reference solution", ["item", "value"], rows,
                 caption="MBD path at a tight tolerance, computed once per scene content, end time and package "
                         "version; its own error against the independent minimal-coordinate oracle is checked "
                         "by the test suite (squeezer).")


def wp_figure(b: Bench) -> Figure:
    panels = []
    for key, lab in (("motion", f"motion error [{_motion_unit(b.profile)}]"), ("reaction", "reaction error [N]"),
                     ("energy", "energy drift (relative)")):
        series = []
        for f in b.config.formulations:
            rs = [r for r in b.runs if r.path == "MBD" and r.formulation == f and r.ok and getattr(r, key) > 0]
            if rs:
                series.append(Series(f"MBD {f} (rtol)", [getattr(r, key) for r in rs], [r.cpu_median for r in rs],
                                     color=MBD_COLORS.get(f), marker=MARKERS.get(f, "o"), lw=1.0,
                                     notes=[(getattr(r, key), r.cpu_median, f"{r.rtol:.0e}") for r in rs]))
        rs = [r for r in b.runs if r.path == "FE" and r.ok and getattr(r, key) > 0]
        if rs:
            series.append(Series("FE (dt, s)", [getattr(r, key) for r in rs], [r.cpu_median for r in rs],
                                 color="tab:red", marker="D", lw=1.0,
                                 notes=[(getattr(r, key), r.cpu_median, f"{r.dt:.3g}") for r in rs]))
        if key == "motion":
            for peer in dict.fromkeys(p.peer for p in b.peers):
                pts = [p for p in b.peers if p.peer == peer and p.motion > 0]
                color, marker = PEER_STYLE.get(peer, ("tab:brown", "x"))
                series.append(Series(pts[0].setting.split()[0] if pts else peer, [p.motion for p in pts],
                                     [p.cpu_median for p in pts], color=color, marker=marker, lw=0.0,
                                     notes=[(p.motion, p.cpu_median, " ".join(p.setting.split()[1:])) for p in pts]))
        panels.append(Panel("CPU time [s]", series, xlabel=lab, loglog=True,
                            message=None if series else "no successful run"))
    return Figure("bench-work-precision", f"Speed against error: {b.scene.name}",
                  "CPU time (median of the repeats) against the error of each run, both paths on log-log axes; "
                  "labels: MBD tolerance, FE time step.", [panels[:2], panels[2:]])


def summary_text(b: Bench) -> str:
    lines = [f"Reference: MBD ({b.reference_info.get('formulation')}, rtol {b.reference_info.get('rtol'):g}). "
             f"MBD runs: rtol {', '.join(f'{x:g}' for x in b.config.rtols)} for "
             f"{', '.join(b.config.formulations)}; FE runs: dt {', '.join(f'{x:g}' for x in b.config.dts)} s "
             f"(penalties the largest stable for each dt); {b.config.repeats} repeats each."]
    for m in matching(b):
        if m["formulation"] != "ggl" or m["fe_dt"] is None:
            continue
        lines.append(f"MBD at rtol {m['rtol']:g}: motion error {m['mbd_error']:.3g} for {m['mbd_cpu']:.3g} s CPU; "
                     f"the FE path reaches that error at dt = {m['fe_dt']:.3g} s for {m['fe_cpu']:.3g} s CPU "
                     f"(MBD/FE = {m['ratio']:.3g}).")
    if b.failed:
        lines.append(f"{len(b.failed)} run(s) failed: " + "; ".join(f"{r.label}: {(r.message or '').split('.')[0]}"
                                                                    for r in b.failed) + ".")
    return "\n\n".join(lines)


def bench_sections(b: Bench) -> list[Section]:
    tables = [matching_table(b), runs_table(b), reference_table(b)]
    if b.peers:
        tables.insert(2, peers_table(b))
    text = summary_text(b)
    if b.peer_note and not b.peers:
        text += "\n\nPeers: " + b.peer_note + "."
    return [Section("Speed against error", text, [wp_figure(b)], tables)]


def bench_report(b: Bench, *, command: str | None = None):
    from .report import Report

    info = machine_info()
    secs = bench_sections(b)
    secs[0].tables.append(machine_table(info))
    meta = dict(kind="bench", scene=b.scene.name, scene_hash=b.scene.content_hash(), t_end=b.t_end, command=command,
                written=time.strftime("%Y-%m-%d %H:%M:%S"), machine=info, reference=b.reference_info, wall=b.wall,
                config=dict(rtols=b.config.rtols, formulations=b.config.formulations, dts=b.config.dts,
                            repeats=b.config.repeats, ref_rtol=b.config.ref_rtol, windows=b.config.windows),
                runs=[dict(label=r.label, path=r.path, options=r.options, status=r.status, message=r.message,
                           cpu=r.cpu, motion=r.motion, reaction=r.reaction, energy=r.energy) for r in b.runs],
                peers=[dict(peer=p.peer, setting=p.setting, cpu=p.cpu, motion=p.motion, steps=p.steps) for p in b.peers],
                peer_note=b.peer_note)
    notes = [f"Failed: {r.label}: {r.message}" for r in b.failed]
    return Report(f"twinbody: {b.scene.name}, speed against error", secs, {"reference": b.reference}, meta, notes)
