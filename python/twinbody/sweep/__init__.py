"""Parameter sweeps: many runs of one scene, on this machine or a Dask cluster, into one table.

A sweep file (TOML; docs/sweeps.md explains it key by key)::

    [sweep]
    name = "spring-rate"
    scene = "squeezer-testset"            # a built-in scene, or a path relative to this file

    [set]                                 # fixed for every run: key path = value
    "options.t_end" = 0.01

    [grid]                                # every combination of these
    "spring.spring.stiffness" = [4000.0, 4530.0, 5000.0]
    "options.rtol" = { geomspace = [1e-5, 1e-8], num = 4 }

    [[metric]]
    value = "body.K1.angle"
    at = 0.01

Key paths follow the TOML layout of ``Scene.to_dict()`` (``body.K1.mass`` by name or
``body[0].mass`` by index, ``spring.spring.stiffness``, ``scene.t_end``, ``ground.points.C[0]``) or
name solver options (``options.method``, ``options.dt``, ``options.rtol``, ``options.kp.B``).
``[zip]`` varies its parameters together, ``[random]`` draws ``samples`` values with a ``seed``,
``[[part]]`` tables are sub-sweeps with their own ``set``/``grid``/``zip``/``random`` (their runs
are concatenated), ``[reference]`` says how to solve the reference run of ``error`` metrics.

Every run is a scene dict plus an options dict; its key is the sha256 of their canonical JSON. The
worker rebuilds the scene from that plain data, so nothing unpicklable crosses a process boundary,
and the solvers are deterministic: the same sweep gives the same table, value for value, on any
executor (all but the timing columns cpu_time, wall_time, worker).

This module is callable: ``tb.sweep(path_or_spec, output=..., workers=..., scheduler=...)`` is
:func:`run`; ``tb.sweep.load``, ``tb.sweep.Sweep``, ``tb.sweep.read_table`` are the parts.
"""
from __future__ import annotations

import math
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .executors import execute, make_executor, simulate_payload
from .metrics import error_value
from .table import TIMING_COLUMNS, Column, SweepTable, TableWriter, column_kind, read_table  # noqa: F401
from .spec import Run, Sweep, _plain, expand_values, load, run_key, studies  # noqa: F401  (tb.sweep.load, ...)


def _lost(out: Any) -> dict:
    """What the executor gave for a run: its output, or the exception that lost it (a worker that
    died, a cancelled task) as a failed run."""
    if isinstance(out, BaseException):
        return {"status": "failed", "error": f"{type(out).__name__}: {out}", "metrics": {}}
    return out


def finish_errors(sweep: Sweep, out: dict, reference: dict) -> dict:
    """The run's error metrics, from its signals and its reference run's output."""
    errors = [m for m in sweep.metrics if m.kind == "error"]
    if not errors or "signals" not in out:  # no error metrics, or the run itself failed
        return out
    out = dict(out, metrics=dict(out["metrics"]))
    problems = [out["error"]] if out["error"] else []
    if reference["status"] != "ok":
        problems.append(f"reference run failed: {reference['error']}")
    for m in errors:
        out["metrics"][m.name] = math.nan
        if reference["status"] == "ok":
            try:
                out["metrics"][m.name] = error_value(m, out["signals"][m.signal.text],
                                                     reference["signals"][m.signal.text])
            except Exception as e:  # noqa: BLE001
                problems.append(f"metric {m.name!r}: {type(e).__name__}: {e}")
    if problems:
        out.update(status="failed", error="; ".join(problems))
    return out


def _row(sweep: Sweep, run: Run, out: dict) -> dict:
    row = {"index": run.index, "run_key": run.key, "part": run.part, **run.params, "status": out["status"]}
    row.update({m.name: out["metrics"].get(m.name, math.nan) for m in sweep.metrics})
    row.update(steps=out.get("steps"), cpu_time=out.get("cpu_time"), wall_time=out.get("wall_time"),
               worker=out.get("worker", ""), error=out.get("error", ""))
    return row


# ---- the whole sweep ----------------------------------------------------------------------------

@dataclass
class Progress:
    """What the progress callback receives after every finished run."""
    total: int       # runs of the sweep
    skipped: int     # already in the table (resume)
    ok: int
    failed: int

    @property
    def remaining(self) -> int:
        return self.total - self.skipped - self.ok - self.failed


def run(sweep: Sweep | str | Path | dict, output: str | Path | None = None, *, workers: int | None = None,
        scheduler: str | None = None, client=None, resume: bool = False, retry_failed: bool = False,
        overwrite: bool = False, overrides: dict | None = None,
        progress: Callable[[Progress], None] | None = None, interval: float = 1.0) -> SweepTable:
    """Run a sweep and return its table (also written to ``output``, .h5, as runs finish).

    Executors: ``scheduler="tcp://host:8786"`` (or ``client=``, a dask.distributed Client) runs on a
    Dask cluster; otherwise a local pool of ``workers`` processes (default: the cores, at most the
    runs), ``workers=1`` in this process. ``resume``: skip the runs already in ``output`` (by run key;
    with ``retry_failed`` also run its failed ones again). A failed run is a row with its error;
    ``progress`` is called with a :class:`Progress` after each run."""
    sw = load(sweep, overrides=overrides)
    writer = TableWriter(output, sw.columns, sw.meta(), resume=resume, overwrite=overwrite, interval=interval)
    by_key = {r.key: r for r in sw.runs}
    for k, old in writer.previous.items():
        if k in by_key and (old.get("status") == "ok" or not retry_failed):
            r = by_key[k]
            writer.keep({**{c.name: old.get(c.name) for c in sw.columns},
                         "index": r.index, "run_key": r.key, "part": r.part, **r.params})
    if writer.previous:
        writer.write(force=True)
    pending = [r for r in sw.runs if r.key not in writer.rows]
    state = Progress(len(sw.runs), len(sw.runs) - len(pending), 0, 0)
    if progress:
        progress(state)
    if not pending:
        writer.close()
        return writer.table()
    executor = make_executor(workers, scheduler, client, len(pending))
    refs = sw.reference_payloads(pending)
    ref_keys = list(refs)          # submitted first, so that they start first
    payloads = [refs[k] for k in ref_keys] + [sw.payload(r) for r in pending]
    ref_out: dict[str, dict] = {}
    waiting: dict[str, list] = {}  # reference key -> [(run, output)] of runs done before their reference

    def finish(run_: Run, out: dict) -> None:
        if run_.reference_key is not None:
            out = finish_errors(sw, out, ref_out[run_.reference_key])
        row = _row(sw, run_, out)
        writer.add(row)
        if row["status"] == "ok":
            state.ok += 1
        else:
            state.failed += 1
        if progress:
            progress(state)

    stream = executor.map(execute, payloads)
    try:
        for i, out in stream:
            out = _lost(out)
            if i < len(ref_keys):
                ref_out[ref_keys[i]] = out
                for run_, o in waiting.pop(ref_keys[i], []):
                    finish(run_, o)
                continue
            run_ = pending[i - len(ref_keys)]
            if run_.reference_key is not None and run_.reference_key not in ref_out:
                waiting.setdefault(run_.reference_key, []).append((run_, out))
            else:
                finish(run_, out)
    finally:
        stream.close()
        executor.close()
        writer.close()
    return writer.table()


def map_runs(runs: list, *, workers: int | None = None, scheduler: str | None = None, client=None,
             reduce: Callable | None = None):
    """Run ``(scene, options)`` pairs (a Scene or its dict; options of tb.simulate with ``method``) on
    the sweep's executors and yield ``(index, Result or the exception it raised)`` as they finish,
    in any order. ``reduce``: a picklable function of the Result, applied in the worker, whose value
    is yielded instead (to send back less). For callers that need whole Results (compare, bench)."""
    from ..scenes.scene import Scene

    payloads = [(s.to_dict() if isinstance(s, Scene) else _plain(s), _plain(o), reduce) for s, o in runs]
    executor = make_executor(workers, scheduler, client, len(payloads))
    stream = executor.map(simulate_payload, payloads)
    try:
        yield from stream
    finally:
        stream.close()
        executor.close()


class _CallableModule(types.ModuleType):
    """``tb.sweep(...)`` runs a sweep; ``tb.sweep.load`` etc. are this module's functions."""

    def __call__(self, *args, **kwargs) -> SweepTable:
        return run(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
