"""A sweep file read into the runs it stands for (module docstring of twinbody.sweep): the
values (lists, ranges, samples), the key paths into a run's scene and options, the Sweep and its
runs; the built-in studies."""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SceneError, SweepError
from ..solvers.simulate import solver_options
from .metrics import Metric, parse_metric, parse_path
from .table import TIMING_COLUMNS, Column, column_kind

SCENE_SECTIONS = ("scene", "ground", "body", "joint", "spring", "torque", "force", "actuator")
METHODS = ("mbd", "fe")
_TOP = ("sweep", "set", "grid", "zip", "random", "part", "metric", "reference")
_PART = ("name", "set", "grid", "zip", "random")
_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")


# ---- values -------------------------------------------------------------------------------------

def _plain(v: Any) -> Any:
    """TOML-like plain data (numpy scalars to Python numbers, tuples to lists)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def canonical_json(obj: Any) -> str:
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"))


def run_key(scene: dict, options: dict) -> str:
    """The identity of a run: sha256 of the canonical JSON of its scene and options."""
    return hashlib.sha256(canonical_json({"scene": scene, "options": options}).encode()).hexdigest()


def _round12(x: float) -> float:
    return float(f"{x:.12g}")


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def expand_values(spec: Any, where: str) -> list:
    """A list of values from a list or { values | linspace | geomspace | range } (generated floats are
    rounded to 12 significant digits: 1e-05, not 9.999999999999999e-06)."""
    if isinstance(spec, list):
        if not spec:
            raise SweepError("an empty list of values", path=where)
        return _plain(spec)
    if not isinstance(spec, dict):
        raise SweepError(f"{spec!r}: give a list of values or a table {{ values | linspace | geomspace | range }}"
                         " (a value for every run goes in [set])", path=where)
    forms = [k for k in ("values", "linspace", "geomspace", "range") if k in spec]
    if len(forms) != 1:
        raise SweepError(f"{spec!r}: give exactly one of values = [...], linspace = [a, b], geomspace = [a, b] "
                         "(with num = n), range = [start, stop, step]", path=where)
    form = forms[0]
    allowed = {form, "num"} if form in ("linspace", "geomspace") else {form}
    for k in spec:
        if k not in allowed:
            raise SweepError(f"unknown key with {form}; allowed: {sorted(allowed)}", path=f"{where}.{k}")
    arg = spec[form]
    if form == "values":
        return expand_values(arg, f"{where}.values")
    n = None
    if form in ("linspace", "geomspace"):
        n = spec.get("num")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SweepError(f"{n!r}: {form} needs num = a whole number >= 1", path=f"{where}.num")
    size = 3 if form == "range" else 2
    if not isinstance(arg, list) or len(arg) != size or not all(_number(x) for x in arg):
        raise SweepError(f"{arg!r}: {form} takes a list of {size} finite numbers", path=f"{where}.{form}")
    if form == "linspace":
        return [_round12(x) for x in np.linspace(arg[0], arg[1], n)]
    if form == "geomspace":
        if arg[0] == 0 or arg[1] == 0 or (arg[0] > 0) != (arg[1] > 0):
            raise SweepError(f"{arg!r}: geomspace needs two non-zero numbers of the same sign", path=f"{where}.{form}")
        return [_round12(x) for x in np.geomspace(arg[0], arg[1], n)]
    start, stop, step = arg
    if step == 0 or (stop - start) * step < 0:
        raise SweepError(f"{arg!r}: range = [start, stop, step] needs a step that goes from start towards stop",
                         path=f"{where}.range")
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    if count > 100_000:
        raise SweepError(f"{arg!r}: {count} values; that is too many for one axis", path=f"{where}.range")
    if all(isinstance(x, int) for x in arg):
        return [start + k * step for k in range(count)]
    return [_round12(start + k * step) for k in range(count)]


def _sample(spec: Any, rng: np.random.Generator, n: int, where: str) -> list:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
        raise SweepError(f"{spec!r}: give one of {{ uniform = [a, b] }}, {{ loguniform = [a, b] }}, "
                         "{ normal = [mean, sd] }, { integers = [a, b] } (both included), { choice = [...] }",
                         path=where)
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise SweepError(f"{arg!r}: choice takes a non-empty list", path=f"{where}.choice")
        return [_plain(arg[int(i)]) for i in rng.integers(0, len(arg), n)]
    if not isinstance(arg, list) or len(arg) != 2 or not all(_number(x) for x in arg):
        raise SweepError(f"{arg!r}: {kind} takes a list of two finite numbers", path=f"{where}.{kind}")
    a, b = arg
    if kind == "uniform":
        return [float(x) for x in rng.uniform(a, b, n)]
    if kind == "loguniform":
        if not (a > 0 and b > 0):
            raise SweepError(f"{arg!r}: loguniform needs two positive numbers", path=f"{where}.{kind}")
        return [float(x) for x in np.exp(rng.uniform(math.log(a), math.log(b), n))]
    if kind == "normal":
        return [float(x) for x in rng.normal(a, b, n)]
    if not (isinstance(a, int) and isinstance(b, int) and a <= b):
        raise SweepError(f"{arg!r}: integers takes two whole numbers a <= b", path=f"{where}.{kind}")
    return [int(x) for x in rng.integers(a, b, n, endpoint=True)]


# ---- key paths into a run -----------------------------------------------------------------------

def _check_key(key: Any, where: str) -> list:
    if not isinstance(key, str) or ("." not in key and "[" not in key):
        raise SweepError(f"{key!r} is not a key path. Quote key paths (\"options.dt\" = ...): TOML reads an "
                         "unquoted options.dt as a nested table", path=where)
    toks = parse_path(key, where=where)
    if toks[0] != "options" and toks[0] not in SCENE_SECTIONS:
        raise SweepError(f"{key!r}: a key path starts with options (solver options) or a scene section "
                         f"{list(SCENE_SECTIONS)}", path=where)
    if toks[0] == "options" and not isinstance(toks[1], str):
        raise SweepError(f"{key!r}: name an option, e.g. options.dt", path=where)
    return toks


def _child(node: Any, tok: str | int, here: str, create: bool) -> Any:
    if isinstance(node, list):
        if isinstance(tok, int):
            if not -len(node) <= tok < len(node):
                raise SweepError(f"{here}[{tok}]: index out of range ({here} has {len(node)} entries)")
            return node[tok]
        named = [x for x in node if isinstance(x, dict) and x.get("name") == tok]
        if not named:
            names = [x.get("name") for x in node if isinstance(x, dict)]
            raise SweepError(f"no {here} named {tok!r}; {here}: {names}" if names else
                             f"{here} is a list: index it as {here}[k]")
        return named[0]
    if isinstance(node, dict):
        if isinstance(tok, int):
            raise SweepError(f"{here} is a table, not a list: name one of its keys {sorted(node)}")
        if tok not in node:
            if not create:
                raise SweepError(f"{here} has no key {tok!r}; keys: {sorted(node)}")
            node[tok] = {}
        return node[tok]
    raise SweepError(f"{here} is a value ({node!r}), not a table or a list")


def _join(here: str, tok: str | int) -> str:
    return f"{here}[{tok}]" if isinstance(tok, int) else f"{here}.{tok}"


def _assign(scene: dict, options: dict, toks: list, value: Any) -> None:
    """Set the value at a key path in a run's scene dict or options dict (in place)."""
    if toks[0] == "options":
        node, rest, create, here = options, toks[1:], True, "options"
    else:
        if toks[0] not in scene:
            raise SweepError(f"the scene has no {toks[0]!r} section; sections: {sorted(scene)}")
        node, rest, create, here = scene[toks[0]], toks[1:], False, toks[0]
    for tok in rest[:-1]:
        node = _child(node, tok, here, create)
        here = _join(here, tok)
    last = rest[-1]
    if isinstance(node, list):
        if not isinstance(last, int):
            last = node.index(_child(node, last, here, False))
        elif not -len(node) <= last < len(node):
            raise SweepError(f"{here}[{last}]: index out of range ({here} has {len(node)} entries)")
        node[last] = copy.deepcopy(value)
    elif isinstance(node, dict):
        if isinstance(last, int):
            raise SweepError(f"{here} is a table, not a list")
        node[last] = copy.deepcopy(value)
    else:
        raise SweepError(f"{here} is a value ({node!r}), not a table or a list")


def _lookup(scene: dict, options: dict, toks: list) -> Any:
    """The value at a key path, or None where there is none (an option not given)."""
    node: Any = options if toks[0] == "options" else scene
    for tok in toks[1:] if toks[0] == "options" else toks:
        try:
            node = _child(node, tok, "", False)
        except SweepError:
            return None
    return node


# ---- the sweep ----------------------------------------------------------------------------------

@dataclass
class Run:
    index: int
    part: str
    params: dict          # column (key path) -> value in this run
    scene: dict
    options: dict         # includes method
    key: str
    reference_key: str | None = None


@dataclass
class _Part:
    name: str
    fixed: list           # [(where, key path, tokens, value)]
    axes: list            # [[{key path: (where, tokens, value)}, ...], ...]


class Sweep:
    """A validated sweep: its runs, metrics, reference and table columns. ``Sweep(spec)`` takes the
    TOML layout as a dict; :func:`load` reads a file or a built-in study."""

    def __init__(self, spec: dict, *, file: str | None = None, base_dir: str | Path | None = None,
                 overrides: dict | None = None):
        self.file = file
        self.base_dir = base_dir
        self.spec = _plain(spec)
        self.overrides = _plain(overrides or {})
        try:
            self._parse(self.spec, Path(base_dir) if base_dir is not None else None)
        except SweepError as e:
            if file and not getattr(e, "file", None):
                raise SweepError(str(e), file=file) from None
            raise

    # parsing ------------------------------------------------------------------------------------
    def _parse(self, d: dict, base_dir: Path | None) -> None:
        from ..scenes.registry import load_scene

        if not isinstance(d, dict):
            raise SweepError("a sweep must be a table")
        for k in d:
            if k not in _TOP:
                raise SweepError(f"unknown section; allowed: {list(_TOP)}", path=k)
        head = d.get("sweep")
        if not isinstance(head, dict) or "scene" not in head:
            raise SweepError("missing: a [sweep] table with scene = \"<built-in name or path>\"", path="sweep.scene")
        for k in head:
            if k not in ("name", "description", "scene"):
                raise SweepError("unknown key; allowed: ['description', 'name', 'scene']", path=f"sweep.{k}")
        self.name = str(head.get("name") or (Path(self.file).stem if self.file else "sweep"))
        self.description = str(head.get("description", ""))
        ref = head["scene"]
        self.scene_ref = str(ref)
        try:
            path = (base_dir / ref) if base_dir is not None and isinstance(ref, str) else None
            scene = load_scene(str(path) if path is not None and path.exists() else ref)
        except SceneError as e:
            raise SweepError(f"cannot load the scene: {e}", path="sweep.scene") from None
        self.base_scene = scene.to_dict()
        names = {"body": [b.name for b in scene.bodies], "joint": [j.name for j in scene.joints],
                 "spring": [s.name for s in scene.springs],
                 "drive": [t.name for t in scene.torques] + [a.name for a in scene.actuators]
                 + [m.name for m in scene.motions]}
        metrics = d.get("metric", [])
        if not isinstance(metrics, list):
            raise SweepError("metrics are an array of tables: [[metric]]", path="metric")
        self.metrics: list[Metric] = [parse_metric(m, names, where=f"metric[{i}]") for i, m in enumerate(metrics)]
        seen = set()
        for m in self.metrics:
            if m.name in seen:
                raise SweepError(f"two metrics are named {m.name!r}: give one a name = ...", path="metric")
            seen.add(m.name)
        self.reference = self._fixed(d.get("reference"), "reference") if "reference" in d else None
        if any(m.kind == "error" for m in self.metrics) and self.reference is None:
            raise SweepError("error metrics compare with a reference run: add a [reference] table, e.g. "
                             "\"options.method\" = \"mbd\", \"options.rtol\" = 1e-10", path="reference")
        top = _Part("", self._fixed(d.get("set"), "set"), self._axes(d, ""))
        parts = d.get("part")
        if parts is None:
            parts_parsed = [_Part("", [], [])]
        else:
            if not isinstance(parts, list) or not parts or not all(isinstance(p, dict) for p in parts):
                raise SweepError("parts are an array of tables: [[part]]", path="part")
            parts_parsed = []
            for i, p in enumerate(parts):
                where = f"part[{i}]"
                for k in p:
                    if k not in _PART:
                        raise SweepError(f"unknown key; allowed: {list(_PART)}", path=f"{where}.{k}")
                parts_parsed.append(_Part(str(p.get("name", f"part{i}")), self._fixed(p.get("set"), f"{where}.set"),
                                          self._axes(p, f"{where}.")))
        override = self._fixed(self.overrides, "--set")
        self.runs = self._expand(top, parts_parsed, override)
        self._check_metric_times()
        self._columns(parts_parsed)

    def _fixed(self, table: Any, where: str) -> list:
        if table is None:
            return []
        if not isinstance(table, dict):
            raise SweepError("must be a table of \"key path\" = value", path=where)
        return [(f"{where}.\"{k}\"", k, _check_key(k, f"{where}.\"{k}\""), _plain(v)) for k, v in table.items()]

    def _axes(self, table: dict, prefix: str) -> list:
        axes = []
        grid = table.get("grid", {})
        if not isinstance(grid, dict):
            raise SweepError("must be a table of \"key path\" = values", path=f"{prefix}grid")
        for k, spec in grid.items():
            where = f"{prefix}grid.\"{k}\""
            toks = _check_key(k, where)
            axes.append([{k: (where, toks, v)} for v in expand_values(spec, where)])
        z = table.get("zip", {})
        if not isinstance(z, dict):
            raise SweepError("must be a table of \"key path\" = values", path=f"{prefix}zip")
        if z:
            cols = {}
            for k, spec in z.items():
                where = f"{prefix}zip.\"{k}\""
                cols[k] = (where, _check_key(k, where), expand_values(spec, where))
            lengths = {k: len(c[2]) for k, c in cols.items()}
            if len(set(lengths.values())) != 1:
                raise SweepError(f"zipped parameters need lists of one length; lengths: {lengths}", path=f"{prefix}zip")
            n = next(iter(lengths.values()))
            axes.append([{k: (c[0], c[1], c[2][i]) for k, c in cols.items()} for i in range(n)])
        r = table.get("random")
        if r is not None:
            where = f"{prefix}random"
            if not isinstance(r, dict):
                raise SweepError("must be a table with samples = n, seed = s and \"key path\" = distribution",
                                 path=where)
            n, seed = r.get("samples"), r.get("seed", 0)
            if not isinstance(n, int) or isinstance(n, bool) or n < 1:
                raise SweepError(f"{n!r}: samples must be a whole number >= 1", path=f"{where}.samples")
            if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
                raise SweepError(f"{seed!r}: seed must be a whole number >= 0", path=f"{where}.seed")
            rng = np.random.default_rng(seed)
            cols = {}
            for k, spec in r.items():
                if k in ("samples", "seed"):
                    continue
                w = f"{where}.\"{k}\""
                cols[k] = (w, _check_key(k, w), _sample(spec, rng, n, w))
            if not cols:
                raise SweepError("no parameter to draw", path=where)
            axes.append([{k: (c[0], c[1], c[2][i]) for k, c in cols.items()} for i in range(n)])
        seen: dict[str, str] = {}
        for ax in axes:
            for k, (where, _, _) in ax[0].items():
                if k in seen:
                    raise SweepError(f"{k!r} is varied twice (also in {seen[k]})", path=where)
                seen[k] = where
        return axes

    def _expand(self, top: _Part, parts: list, override: list) -> list[Run]:
        from ..scenes.scene import Scene

        runs: list[Run] = []
        by_key: dict[str, Run] = {}
        self.varied: list[str] = []
        for part in parts:
            axes = top.axes + part.axes
            both = {k for ax in top.axes for k in ax[0]} & {k for ax in part.axes for k in ax[0]}
            if both:
                raise SweepError(f"{sorted(both)} varied both at the top and in part {part.name!r}")
            for k in [k for ax in axes for k in ax[0]]:
                if k not in self.varied:
                    self.varied.append(k)
            for combo in itertools.product(*axes) if axes else [()]:
                scene, options = copy.deepcopy(self.base_scene), {"method": "mbd"}
                assignments = [(w, k, t, v) for w, k, t, v in top.fixed + part.fixed]
                assignments += [(w, k, t, v) for a in combo for k, (w, t, v) in a.items()]
                assignments += override
                for where, _, toks, v in assignments:
                    try:
                        _assign(scene, options, toks, v)
                    except SweepError as e:
                        raise SweepError(str(e), path=where) from None
                self._check_options(options, assignments)
                index = len(runs)
                label = ", ".join(f"{k} = {v!r}" for a in combo for k, (_, _, v) in a.items()) or "the only run"
                try:
                    Scene.from_dict(copy.deepcopy(scene))
                except SceneError as e:
                    raise SweepError(f"run {index} ({label}): the scene is not valid: {e}") from None
                run = Run(index, part.name, {}, scene, options, run_key(scene, options))
                if run.key in by_key:
                    raise SweepError(f"run {index} ({label}) is the same run as run {by_key[run.key].index} "
                                     "(same scene and options): remove the duplicate")
                by_key[run.key] = run
                if self.reference is not None:
                    rs, ro = self._reference_of(run)
                    run.reference_key = run_key(rs, ro)
                runs.append(run)
        return runs

    def _check_options(self, options: dict, assignments: list) -> None:
        method = options.get("method")
        where = {k.split(".")[1].split("[")[0]: w for w, k, t, _ in assignments if t[0] == "options"}
        if method not in METHODS:
            raise SweepError(f"{method!r}: options.method must be one of {list(METHODS)}", path=where.get("method"))
        allowed = solver_options(method)
        for k in options:
            if k != "method" and k not in allowed:
                raise SweepError(f"options.{k}: not an option of method {method!r}; its options: {allowed}",
                                 path=where.get(k))

    def _reference_of(self, run: Run) -> tuple[dict, dict]:
        """The reference run of a run: its scene and end time and output times, solved as [reference] says."""
        scene = copy.deepcopy(run.scene)
        options = {"method": "mbd", **{k: run.options[k] for k in ("t_end", "output_times") if k in run.options}}
        for where, _, toks, v in self.reference:
            try:
                _assign(scene, options, toks, v)
            except SweepError as e:
                raise SweepError(str(e), path=where) from None
        self._check_options(options, self.reference)
        return scene, options

    def _check_metric_times(self) -> None:
        for r in self.runs:
            t_end = run_end_time(r.scene, r.options)
            for i, m in enumerate(self.metrics):
                for label, t in (("at", m.at), ("from", m.t_from), ("to", m.t_to)):
                    if t is not None and not 0.0 <= t <= t_end:
                        raise SweepError(f"{label} = {t:g} s is outside run {r.index}'s time span 0..{t_end:g} s",
                                         path=f"metric[{i}].{label}")

    def _columns(self, parts: list) -> None:
        params = list(self.varied)
        for part in parts:  # values a part fixes differ between parts: they are parameters too
            for _, k, _, _ in part.fixed:
                if k not in params and len(parts) > 1:
                    params.append(k)
        for r in self.runs:
            r.params = {k: _lookup(r.scene, r.options, parse_path(k)) for k in params}
        cols = [Column("index", "int"), Column("run_key", "str"), Column("part", "str")]
        cols += [Column(k, column_kind([r.params[k] for r in self.runs]), _param_unit(k)) for k in params]
        cols += [Column("status", "str")]
        cols += [Column(m.name, "float", m.unit) for m in self.metrics]
        cols += [Column("steps", "float", "-"), Column("cpu_time", "float", "s"), Column("wall_time", "float", "s"),
                 Column("worker", "str"), Column("error", "str")]
        names = [c.name for c in cols]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise SweepError(f"column names used twice: {sorted(dup)} (rename the metric)", path="metric")
        self.columns = cols
        self.parameters = params

    # identity -----------------------------------------------------------------------------------
    @property
    def metrics_hash(self) -> str:
        """What a table's rows depend on besides the run itself: metrics and reference."""
        spec = {"metrics": [asdict(m) for m in self.metrics],
                "reference": [(k, v) for _, k, _, v in self.reference] if self.reference else None}
        return hashlib.sha256(canonical_json(spec).encode()).hexdigest()

    def meta(self) -> dict:
        from .. import __version__

        return {"name": self.name, "description": self.description, "scene": self.scene_ref,
                "file": self.file, "version": __version__, "runs": len(self.runs),
                "metrics_hash": self.metrics_hash, "spec": self.spec, "overrides": self.overrides,
                "timing_columns": list(TIMING_COLUMNS)}

    def __repr__(self) -> str:
        return (f"Sweep({self.name!r}: scene {self.scene_ref!r}, {len(self.runs)} runs, "
                f"{len(self.metrics)} metrics)")

    # payloads -----------------------------------------------------------------------------------
    def payload(self, run: Run) -> dict:
        return {"scene": run.scene, "options": run.options, "metrics": self.metrics,
                "times": sorted({t for m in self.metrics for t in m.times})}

    def reference_payloads(self, runs: list[Run]) -> dict[str, dict]:
        """The distinct reference runs of these runs, by reference key."""
        out = {}
        for r in runs:
            if r.reference_key is not None and r.reference_key not in out:
                scene, options = self._reference_of(r)
                out[r.reference_key] = {"scene": scene, "options": options, "metrics": self.metrics,
                                        "times": sorted({t for m in self.metrics for t in m.times}),
                                        "reference_run": True}
        return out


def _param_unit(key: str) -> str:
    last = key.split(".")[-1].split("[")[0]
    return {"dt": "s", "t_end": "s", "stiffness": "N/m", "damping": "N s/m", "mass": "kg", "free_length": "m",
            "smoothing": "s", "max_step": "s", "atol": "m", "kp": "N/m", "inertia": "kg m^2"}.get(last, "")


def run_end_time(scene: dict, options: dict) -> float:
    t = options.get("t_end")
    return float(scene["scene"].get("t_end", 1.0) if t is None else t)


def load(source: str | Path | dict, *, overrides: dict | None = None) -> Sweep:
    """A sweep from a file, a built-in study (``studies()``) or a dict in the file's layout.
    ``overrides`` (key path -> value) apply to every run last, as ``--set`` does."""
    if isinstance(source, Sweep):
        return source if not overrides else Sweep(source.spec, file=source.file, base_dir=source.base_dir,
                                                  overrides={**source.overrides, **overrides})
    if isinstance(source, dict):
        return Sweep(source, overrides=overrides)
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise SweepError(f"sweep file not found: {path}")
        text, file, base = path.read_text(), str(path), path.parent
    else:
        res = resources.files("twinbody.studies") / f"{source}.toml"
        if not res.is_file():
            raise SweepError(f"unknown sweep {str(source)!r}: not a file and not a built-in study; "
                             f"built-in: {sorted(studies())}")
        text, file, base = res.read_text(), f"<built-in study {source}>", None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"not valid TOML: {e}", file=file) from None
    return Sweep(d, file=file, base_dir=base, overrides=overrides)


def studies() -> dict[str, str]:
    """Built-in sweep files (studies) and their descriptions."""
    out = {}
    for f in sorted(resources.files("twinbody.studies").iterdir(), key=lambda f: f.name):
        if f.name.endswith(".toml"):
            out[f.name[:-5]] = tomllib.loads(f.read_text()).get("sweep", {}).get("description", "")
    return out
