"""Metrics of a sweep: numbers taken from each run's Result (and from its reference run).

A metric is one table of a sweep file's ``[[metric]]`` array with exactly one kind key, whose
value names a signal of the Result (docs/sweeps.md lists them):

    value = "body.K1.angle", at = 0.01      the signal at t = 0.01 s (the time is added to the outputs)
    final = "body.K1.angle"                 at the end of the run
    max / min / max_abs = "joint.B.force"   over the outputs in [from, to] (default: the whole run)
    mean / rms = "joint.B.force[1]"         time average / root mean square over [from, to]
    energy_drift = "balance"                max |E(t) - E(from)| over [from, to], J (relative = true: / |E(from)|)
    error = "body.K1.angle"                 max |x - x_ref| over [from, to] against the reference run;
                                            window = w compares moving averages over w seconds;
                                            relative = true divides by max |x_ref|
    stat = "steps"                          a number from Result.stats (dotted: "kp.B"); NaN where absent

A signal path is ``body.NAME.ATTR``, ``joint.NAME.ATTR``, ``spring.NAME.ATTR``, ``drive.NAME``,
``energy.WHICH``, ``constraint_violation``, ``velocity_violation`` or ``t``, optionally with a
component ``[k]``; a vector signal without a component stands for its Euclidean norm.

The key-path grammar (``body.K1.points.O[0]``) is shared with the sweep's parameter paths.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .. import analysis
from ..errors import SweepError

# ---- key paths ----------------------------------------------------------------------------------

_TOKEN = re.compile(r"\.?([^.\[\]]+)|\[(-?\d+)\]")


def parse_path(text: str, *, where: str = "") -> list[str | int]:
    """``"body.K1.points.O[0]"`` -> ``["body", "K1", "points", "O", 0]`` (names, then list indices)."""
    if not isinstance(text, str) or not text:
        raise SweepError(f"{text!r}: a key path is a non-empty string such as \"options.dt\"", path=where or None)
    out: list[str | int] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or (pos == 0 and text[0] == ".") or (pos > 0 and m.group(1) is not None and text[pos] != "."):
            raise SweepError(f"{text!r}: not a key path (names joined by '.', list indices as [k], e.g. "
                             "\"body.K1.mass\" or \"spring[0].stiffness\")", path=where or None)
        out.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return out


# ---- signals ------------------------------------------------------------------------------------

SIGNALS = {
    "body": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "angle": "rad",
             "angular_velocity": "rad/s", "angular_acceleration": "rad/s^2", "orientation": "-"},
    "joint": {"force": "N", "torque": "N m", "violation": "m", "velocity_violation": "m/s",
              "multipliers": "N or N m", "coordinates": "m or rad", "coordinate_rates": "m/s or rad/s",
              "actuator_force": "N", "actuator_torque": "N m", "total_force": "N", "total_torque": "N m"},
    "spring": {"length": "m", "rate": "m/s", "force": "N", "free_length": "m"},
}
ENERGIES = ("kinetic", "potential", "work", "dissipated", "penalty", "total", "balance")
TOP_SIGNALS = {"t": "s", "constraint_violation": "m", "velocity_violation": "m/s"}
STAT_UNITS = {"cpu_time": "s", "wall_time": "s", "cpu_time_stepping": "s", "dt": "s", "critical_dt": "s",
              "us_per_step": "us"}
KINDS = ("value", "final", "max", "min", "max_abs", "mean", "rms", "energy_drift", "error", "stat")
_OPTIONAL = {"value": {"at"}, "error": {"window", "from", "to", "relative"}, "energy_drift": {"from", "to", "relative"},
             "final": set(), "stat": set()}
_WINDOWED = ("max", "min", "max_abs", "mean", "rms")


@dataclass(frozen=True)
class Signal:
    """A named signal of a Result: ``raw`` gives (n,) or (n, k), ``values`` a component or the norm."""
    text: str
    section: str          # body, joint, spring, drive, energy, or "" for the top-level signals
    name: str | None
    attr: str
    component: int | None
    unit: str

    def raw(self, res) -> np.ndarray:
        if self.section == "":
            x = res.t if self.attr == "t" else getattr(res, self.attr)
        elif self.section == "energy":
            x = getattr(res.energy, self.attr)
        elif self.section == "drive":
            x = res.drive(self.name)
        else:
            x = getattr(getattr(res, self.section)(self.name), self.attr)
        if x is None:
            raise SweepError(f"{self.text}: not available in this result (planar bodies have angle, spatial "
                             "ones orientation)")
        x = np.asarray(x, float)
        if self.component is not None:
            if x.ndim != 2 or not -x.shape[1] <= self.component < x.shape[1]:
                raise SweepError(f"{self.text}: component [{self.component}] does not exist (the signal has "
                                 f"shape {x.shape[1:] or 'scalar'})")
            x = x[:, self.component]
        return x

    def values(self, res) -> np.ndarray:
        return scalar(self.raw(res))


def scalar(x: np.ndarray) -> np.ndarray:
    """A (n,) signal as it is, a (n, k) one as its Euclidean norm."""
    return np.linalg.norm(x, axis=1) if x.ndim == 2 else x


def parse_signal(text: str, names: dict[str, list[str]] | None, *, where: str) -> Signal:
    """Check a signal path (against the scene's names when given) and say what it reads."""
    toks = parse_path(text, where=where)
    comp = None
    if len(toks) > 1 and isinstance(toks[-1], int):
        comp = toks.pop()
    if any(isinstance(t, int) for t in toks):
        raise SweepError(f"{text!r}: a component index [k] may only end a signal path", path=where)

    def bad(msg: str):
        return SweepError(f"{text!r}: {msg}", path=where)

    head = toks[0]
    if head in TOP_SIGNALS and len(toks) == 1:
        return Signal(text, "", None, head, comp, TOP_SIGNALS[head])
    if head == "energy":
        if len(toks) != 2 or toks[1] not in ENERGIES:
            raise bad(f"energy signals are energy.<one of {list(ENERGIES)}>")
        return Signal(text, "energy", None, toks[1], comp, "J")
    if head == "drive":
        if len(toks) != 2:
            raise bad("a drive signal is drive.<name>")
        if names is not None and toks[1] not in names["drive"]:
            raise bad(f"no drive named {toks[1]!r}; drives: {names['drive']}")
        return Signal(text, "drive", toks[1], "value", comp, "N m or N")
    if head in SIGNALS:
        attrs = SIGNALS[head]
        if len(toks) != 3 or toks[2] not in attrs:
            raise bad(f"{head} signals are {head}.<name>.<one of {sorted(attrs)}>")
        if names is not None and toks[1] not in names[head]:
            raise bad(f"no {head} named {toks[1]!r}; {head}s: {names[head]}")
        return Signal(text, head, toks[1], toks[2], comp, attrs[toks[2]])
    raise bad("unknown signal; use body.<name>.<attr>, joint.<name>.<attr>, spring.<name>.<attr>, "
              f"drive.<name>, energy.<which> or one of {sorted(TOP_SIGNALS)}")


# ---- metrics ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Metric:
    """One column of the table computed from each run's Result (plain data: it crosses processes)."""
    name: str
    kind: str
    signal: Signal | None       # None for stat
    stat: str | None = None
    at: float | None = None
    t_from: float | None = None
    t_to: float | None = None
    window: float | None = None
    relative: bool = False

    @property
    def unit(self) -> str:
        if self.kind == "stat":
            return STAT_UNITS.get(self.stat, "")
        if self.relative:
            return "-"
        return self.signal.unit

    @property
    def times(self) -> list[float]:
        """Times that must be output times of a run for this metric."""
        return [self.at] if self.kind == "value" else []


def parse_metric(spec: dict, names: dict[str, list[str]] | None, *, where: str) -> Metric:
    if not isinstance(spec, dict):
        raise SweepError("a metric is a table, e.g. { max = \"joint.B.force\" }", path=where)
    kinds = [k for k in spec if k in KINDS]
    if len(kinds) != 1:
        raise SweepError(f"{spec!r}: a metric needs exactly one of {list(KINDS)}", path=where)
    kind = kinds[0]
    allowed = {"name", kind} | _OPTIONAL.get(kind, {"from", "to"} if kind in _WINDOWED else set())
    for k in spec:
        if k not in allowed:
            raise SweepError(f"unknown key for a {kind!r} metric; allowed: {sorted(allowed)}", path=f"{where}.{k}")

    def number(key: str, positive: bool = False) -> float | None:
        v = spec.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
            raise SweepError(f"{v!r}: must be a {'positive ' if positive else ''}number of seconds",
                             path=f"{where}.{key}")
        return float(v)

    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        raise SweepError(f"{relative!r}: must be true or false", path=f"{where}.relative")
    target = spec[kind]
    if kind == "stat":
        if not isinstance(target, str) or not target:
            raise SweepError(f"{target!r}: name a number of Result.stats, e.g. \"steps\"", path=f"{where}.stat")
        m = Metric(str(spec.get("name", f"stats.{target}")), kind, None, stat=target)
    else:
        if kind == "energy_drift" and isinstance(target, str) and target in ENERGIES:
            target = f"energy.{target}"
        sig = parse_signal(target, names, where=f"{where}.{kind}")
        if kind == "energy_drift" and sig.section != "energy":
            raise SweepError(f"{target!r}: energy_drift takes one of {list(ENERGIES)}", path=f"{where}.{kind}")
        at = number("at")
        if kind == "value" and at is None:
            raise SweepError("a value metric needs at = <time in s>", path=f"{where}.at")
        default = {"value": f"{target}@{at if at is None else f'{at:g}'}"}.get(kind, f"{kind}({target})")
        m = Metric(str(spec.get("name", default)), kind, sig, at=at, t_from=number("from"), t_to=number("to"),
                   window=number("window", positive=True), relative=relative)
    if not m.name or "/" in m.name:
        raise SweepError(f"{m.name!r}: a metric name must be non-empty and without '/'", path=f"{where}.name")
    if m.t_from is not None and m.t_to is not None and not m.t_from < m.t_to:
        raise SweepError(f"from = {m.t_from:g} s must be before to = {m.t_to:g} s", path=where)
    return m


def _window(m: Metric, t: np.ndarray) -> np.ndarray:
    lo = t[0] if m.t_from is None else m.t_from
    hi = t[-1] if m.t_to is None else m.t_to
    sel = (t >= lo - 1e-12 * max(1.0, abs(lo))) & (t <= hi + 1e-12 * max(1.0, abs(hi)))
    if not sel.any():
        raise SweepError(f"metric {m.name!r}: no output time in [{lo:g}, {hi:g}] s (the run covers "
                         f"{t[0]:g}..{t[-1]:g} s)")
    return sel


def evaluate(m: Metric, res, reference: dict | None = None) -> float:
    """The metric's value for one Result; ``reference`` maps signal text to (t, raw values)."""
    if m.kind == "stat":
        v = res.stats
        for part in m.stat.split("."):
            v = v.get(part) if isinstance(v, dict) else None
        return float(v) if isinstance(v, (int, float)) else math.nan
    t = res.t
    if m.kind == "value":
        return float(m.signal.values(res)[res.at(m.at)])
    if m.kind == "final":
        return float(m.signal.values(res)[-1])
    if m.kind in ("max", "min", "max_abs"):
        x = m.signal.values(res)[_window(m, t)]
        return float({"max": np.max, "min": np.min, "max_abs": lambda a: np.max(np.abs(a))}[m.kind](x))
    if m.kind in ("mean", "rms"):
        x = m.signal.values(res)
        lo = t[0] if m.t_from is None else m.t_from
        hi = t[-1] if m.t_to is None else m.t_to
        if m.kind == "mean":
            return float(analysis.window_mean(t, x, lo, hi))
        return float(math.sqrt(analysis.window_mean(t, x * x, lo, hi)))
    if m.kind == "energy_drift":
        E = m.signal.values(res)
        sel = _window(m, t)
        k = int(np.flatnonzero(sel)[0])
        ref = E[k]
        drift = float(np.max(np.abs(E[sel] - ref)))
        return drift / abs(ref) if m.relative else drift
    if m.kind == "error":
        if reference is None or m.signal.text not in reference:
            raise SweepError(f"metric {m.name!r} needs the reference run's {m.signal.text}")
        return error_value(m, (t, m.signal.raw(res)), reference[m.signal.text])
    raise SweepError(f"unknown metric kind {m.kind!r}")  # pragma: no cover - parse_metric checks


def error_value(m: Metric, run: tuple, reference: tuple) -> float:
    """An error metric from the run's and the reference's (t, raw values) of its signal."""
    from scipy.interpolate import CubicSpline

    t, x = (np.asarray(a, float) for a in run)
    t_ref, x_ref = (np.asarray(a, float) for a in reference)
    if m.window is not None:
        x = analysis.moving_average(t, x, m.window)
        x_ref = analysis.moving_average(t_ref, x_ref, m.window)
    sel = _window(m, t) & (t >= t_ref[0] - 1e-12) & (t <= t_ref[-1] + 1e-12)
    r = CubicSpline(t_ref, x_ref, axis=0)(np.clip(t[sel], t_ref[0], t_ref[-1]))
    err = float(np.max(np.abs(scalar(x[sel] - r))))
    if m.relative:
        return err / float(np.max(np.abs(scalar(r))))
    return err


def error_signals(metrics: list[Metric], res) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """What the error metrics need from a run (and from its reference run): signal text -> (t, raw values)."""
    out = {}
    for m in metrics:
        if m.kind == "error" and m.signal.text not in out:
            out[m.signal.text] = (res.t.copy(), m.signal.raw(res).copy())
    return out
