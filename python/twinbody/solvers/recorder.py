"""What both solvers share around their integration: the output grid and the run recorder.

:class:`OutputGrid` is the sorted set of output times of a run: the requested ones (or a uniform
grid, computed on demand: a grid of 10 million times takes no memory) plus t0, t_end and every
breakpoint.

:class:`RunRecorder` holds the buffers a solver writes its output rows into, streams the rows to
an HDF5 file while the run goes on (twinbody.stream), handles Ctrl-C (the solvers look at
``recorder.stop_requested`` between calls) and makes the Result at the end, the partial one of a
failure or an interruption included. ``keep="memory"`` (default): every row stays in memory (and
goes to the file too when there is one). ``keep="file"``: the buffers hold one chunk; each full
chunk is written and the buffers reused, so memory does not grow with the run, and the Result
reads from the file (Result.open).
"""
from __future__ import annotations

import math
from typing import Callable, Iterable, Sequence

import numpy as np

from ..errors import SolverError
from . import row_blocks

KEEP = ("memory", "file")
CHUNK_BYTES = 8 << 20  # keep="file": the buffers of one chunk hold about this much
# output_times of at most this many values are checked and merged in Python floats (OutputGrid:
# numpy's unique, isfinite and comparisons cost ~60 us a grid of two times, the floats ~3 us)
SHORT_GRID = 64
# given output times of at most this many values: the grid is kept on the compiled scene for the next
# runs with the same times (output_grid), their Python floats for the meta with it (requested_times)
KEPT_GRID = 10_000
# the meta records up to this many requested times as a list of floats, more as an array
META_LIST = 100_000


class OutputGrid:
    """Output times: the requested ones (``output_times``) or a uniform grid (``interval``, else
    500 intervals), plus t0, t_end and every breakpoint; sorted, without repeats.

    A uniform grid is the values of ``np.linspace(t0, t_end, n + 1)`` (bit for bit: i * step + t0,
    the last one t_end), made when asked for (``values``), with the extra times merged in."""

    def __init__(self, t0: float, t_end: float, output_times: Sequence[float] | None, interval: float | None,
                 breakpoints: Sequence[float] = ()):
        self.t0, self.t_end = float(t0), float(t_end)
        extra = [self.t0, self.t_end] + [float(b) for b in breakpoints if t0 < b < t_end]
        self._asked = None  # the requested times as the meta records them (requested_times)
        if output_times is not None:
            ts = np.asarray(output_times, float)
            vals = ts.tolist() if ts.ndim == 1 and len(ts) <= SHORT_GRID else None  # (Python floats: cheaper)
            finite, lo, hi = False, t0, t0
            if vals is not None:
                finite, lo, hi = all(map(math.isfinite, vals)), min(vals, default=t0), max(vals, default=t0)
            elif ts.ndim == 1:
                finite, lo, hi = bool(np.all(np.isfinite(ts))), float(ts.min(initial=t0)), float(ts.max(initial=t0))
            if not finite:
                raise SolverError("output_times must be a 1-D list of finite times")
            if lo < t0 or hi > t_end:
                raise SolverError(f"output_times must lie in [{t0:g}, {t_end:g}] s (t_end is the run's end time)")
            self._given = (np.array(sorted(set(vals + extra)), float) if vals is not None else
                           np.unique(np.concatenate([ts, extra])))
            self._n = len(self._given)
            self._asked = tuple(vals if vals is not None else ts.tolist()) if len(ts) <= META_LIST else ts.copy()
            return
        self._given = None
        n = max(1, int(round((t_end - t0) / interval))) if interval else 500
        if not n < 2 ** 53:
            raise SolverError(f"an output grid of {n:.3g} intervals cannot be counted in floating point")
        self._num = n + 1
        self._step = (self.t_end - self.t0) / n
        # the extra times that are not grid values, with their places among them
        xs = [x for x in sorted(set(extra)) if self._lin(self._below(x)) != x or self._below(x) >= self._num]
        self._extra = np.array(xs, float)
        below = np.array([self._below(x) for x in xs], np.int64)
        self._extra_at = below + np.arange(len(xs), dtype=np.int64)  # their indices in the merged grid
        self._n = self._num + len(xs)

    # ---- the uniform part ------------------------------------------------------------------------
    def _lin(self, j):
        """linspace value(s) of index j (np.linspace's arithmetic)."""
        j = np.asarray(j)
        y = j.astype(float) * self._step + self.t0
        return np.where(j == self._num - 1, self.t_end, y) if y.ndim else (self.t_end if j == self._num - 1 else float(y))

    def _below(self, x: float) -> int:
        """How many linspace values are < x."""
        j = int(min(max(math.ceil((x - self.t0) / self._step), 0), self._num)) if self._step > 0 else 0
        while j < self._num and self._lin(j) < x:
            j += 1
        while j > 0 and self._lin(j - 1) >= x:
            j -= 1
        return j

    # ---- the grid --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._n

    @property
    def explicit(self) -> bool:
        """Whether the times were given (output_times) rather than a uniform grid."""
        return self._given is not None

    def values(self, i0: int = 0, i1: int | None = None) -> np.ndarray:
        """Times i0 .. i1 - 1 (a new array)."""
        i1 = self._n if i1 is None else min(int(i1), self._n)
        i0 = max(0, min(int(i0), i1))
        if self._given is not None:
            return self._given[i0:i1].copy()
        idx = np.arange(i0, i1, dtype=np.int64)
        at = self._extra_at
        out = self._lin(idx - np.searchsorted(at, idx, side="left")) if len(at) else self._lin(idx)
        out = np.asarray(out, float)
        if len(at):
            k0, k1 = np.searchsorted(at, [i0, i1])
            out[at[k0:k1] - i0] = self._extra[k0:k1]
        return out

    def __getitem__(self, i: int) -> float:
        i = int(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(i)
        return float(self.values(i, i + 1)[0])

    def count_upto(self, x: float) -> int:
        """How many output times are <= x (searchsorted(..., side='right'))."""
        if self._given is not None:
            return int(np.searchsorted(self._given, x, side="right"))
        lin = self._below(np.nextafter(x, math.inf)) if math.isfinite(x) else (self._num if x > 0 else 0)
        return lin + int(np.searchsorted(self._extra, x, side="right"))

    def chunks(self, size: int = 1 << 16, start: int = 0):
        """(first index, times) over the grid in pieces of ``size``."""
        for i in range(start, self._n, size):
            yield i, self.values(i, i + size)


GRIDS_KEPT = 8  # output grids a compiled scene keeps (output_grid)


def output_grid(cs, t0: float, t_end: float, output_times, breakpoints=()) -> OutputGrid:
    """The OutputGrid of a run of compiled scene ``cs`` (its output_interval), kept on it for the
    next runs with the same times (cs.memo: the last GRIDS_KEPT; an OutputGrid is never changed);
    given times are keyed by their bytes, up to KEPT_GRID of them (longer ones are made anew)."""
    if output_times is None:
        times = None
    else:
        ts = np.asarray(output_times, float)
        if ts.ndim != 1 or len(ts) > KEPT_GRID:
            return OutputGrid(t0, t_end, output_times, cs.scene.output_interval, breakpoints)
        times = ts.tobytes()
    key = (float(t0), float(t_end), tuple(breakpoints), times)
    kept = cs.memo.setdefault("output-grids", {})
    grid = kept.get(key)
    if grid is None:
        grid = OutputGrid(t0, t_end, output_times, cs.scene.output_interval, breakpoints)
        kept[key] = grid
        for k in list(kept)[:-GRIDS_KEPT]:  # the oldest beyond GRIDS_KEPT
            kept.pop(k, None)
    return grid


def requested_times(grid: OutputGrid):
    """The output times a run of ``grid`` was asked for, as its meta records them: None (a uniform
    grid), a new list of up to META_LIST floats, else an array (a results file keeps it in a dataset
    of its own: stream.meta_json). The floats are the grid's, made once per grid (a run's 4,001
    new floats, dropped with its Result, cost ~0.07 us an output in allocations and the heap pages
    they take)."""
    asked = grid._asked
    return list(asked) if isinstance(asked, tuple) else asked


def run_meta(cs, meta: dict, model_options: dict | None = None) -> dict:
    """A run's meta with what repeats it: resultfile.scene_meta (the scene's text and hash, the version,
    the provenance) and the options its model was compiled with (a Result read from its file
    derives its columns through them)."""
    from ..resultfile import scene_meta

    return dict(meta, **scene_meta(cs), model_options=dict(model_options or {}))


def make_result(cs, *, stats: dict, meta: dict, derive=None, columns: dict | None = None, store=None, outputs=None):
    """The Result of a run of compiled scene ``cs`` (both solvers): stored columns in memory
    (``columns``, columns.STORED names) or a file's (``store``), derived ones through ``derive``."""
    from ..result import Result

    c = columns or {}
    if "joint_violation" in c:  # the FE path's penalty deflections
        outputs = dict(outputs or {}, violation=c["joint_violation"])
    return Result(t=c.get("t"), q=c.get("q"), v=c.get("v"), a=c.get("a"), multipliers=c.get("multipliers"),
                  inputs=c.get("inputs"), work=c.get("energy/work"), dissipated=c.get("energy/dissipated"),
                  penalty_energy=c.get("energy/penalty"), outputs=outputs, store=store, derive=derive,
                  names=names_of(cs), joint_rows=cs.joint_rows, stats=stats, meta=meta, body_layout=cs.body_layout,
                  body_kinds=cs.body_kinds, dim=cs.dim)


def names_of(cs) -> dict:
    """The names a Result of compiled scene ``cs`` indexes by."""
    return dict(bodies=cs.body_names, joints=cs.joint_names, springs=cs.spring_names,
                joint_types=[j.type for j in cs.scene.joints], drives=cs.drive_names)


def stored_shapes(cs, extra: dict | None = None) -> dict[str, tuple]:
    """Row shapes of the stored columns of a run of compiled scene ``cs`` (plus ``extra``)."""
    nq, nv = len(cs.q0), len(cs.v0)
    nc = sum(n for _, n in cs.joint_rows)
    out = {"t": (), "q": (nq,), "v": (nv,), "a": (nv,), "multipliers": (nc,), "energy/work": (),
           "energy/dissipated": (), "energy/penalty": ()}
    if cs.inputs:
        out["inputs"] = (len(cs.inputs),)
    out.update(extra or {})
    return out


def input_columns(cs, buf: dict, lo: int, hi: int) -> dict:
    """The stored column of the inputs held at rows lo .. hi - 1 (scenes with ``{input = v}``
    drives; the drive values derive from them): the buffer ``inputs`` (a Simulation sets them
    between rows), else the scene's values (a run of simulate holds them throughout)."""
    if not cs.inputs:
        return {}
    if "inputs" in buf:
        return {"inputs": buf["inputs"][lo:hi]}
    return {"inputs": np.broadcast_to(np.asarray(cs.model.inputs, float), (hi - lo, len(cs.inputs)))}


def check_size(cs, method: str, rows: int, row_bytes: int, keep: str, output, max_output_bytes: float) -> None:
    """Refuse a run whose outputs would not fit before it allocates anything: in memory above
    ``max_output_bytes``; in the file (keep="file") above the free space of its disk (and
    ``max_output_bytes``), with the estimate and the way out."""
    need = float(rows) * row_bytes
    if keep == "memory" and need <= max_output_bytes:
        return
    import shutil
    from pathlib import Path

    est = f"{rows:.4g} outputs of {row_bytes} bytes (about {need / 1e6:.4g} MB)"
    if keep == "memory":
        raise SolverError(f"scene {cs.scene.name!r}: the outputs of the {method} run would not fit: {est}, above "
                          f"max_output_bytes = {max_output_bytes:.3g} B. Ask for fewer output times, stream them to a "
                          f"file with output='run.h5', keep='file' (memory then stays bounded), or pass "
                          f"max_output_bytes= to run it anyway.")
    if keep == "file":
        folder = Path(output).resolve().parent
        while not folder.exists():
            folder = folder.parent
        free = shutil.disk_usage(folder).free
        limit = min(float(free), max_output_bytes)
        if need > limit:
            why = (f"the free space of {folder} ({free / 1e6:.4g} MB)" if free <= max_output_bytes else
                   f"max_output_bytes = {max_output_bytes:.3g} B")
            raise SolverError(f"scene {cs.scene.name!r}: the {method} run's file would not fit: {est}, above {why}. "
                              "Ask for fewer output times, or free space (max_output_bytes= raises the limit of the "
                              "estimate, not the disk's).")


class RunRecorder:
    """The rows of one run: buffers, the file they stream to, Ctrl-C, the Result (module docstring).

    ``buffers``: name -> the shape of one row (the solver's own arrays: the FE path's q, v, a,
    multipliers, deflections and totals; the MBD path's T, Y, Y'). ``columns(lo, hi)`` returns
    the stored columns (columns.STORED names, ``shapes``) of buffer rows lo .. hi - 1 of the
    buffers it is given (``columns(buf, lo, hi)``: a closure over the recorder itself would be a
    reference cycle that keeps the run's buffers, megabytes, until the cyclic collector runs, and the
    next run's buffers on fresh pages). ``rows``:
    how many output rows the run makes at most (keep="memory": the buffers' size).
    ``snapshot()``: the stepper's state at the last row (FE checkpoints). ``derive``: the
    Result's Deriver."""

    def __init__(self, cs, *, buffers: dict[str, tuple], rows: int, columns: Callable[[dict, int, int], dict],
                 shapes: dict[str, tuple], meta: dict, output=None, flush_seconds: float | None = None,
                 keep: str = "memory", snapshot: Callable[[], np.ndarray] | None = None, derive=None,
                 model_options: dict | None = None):
        from ..stream import open_sink

        if keep not in KEEP:
            raise SolverError(f"unknown keep={keep!r}: 'memory' (the Result holds every output) or 'file' (the Result "
                              "reads from the output file; memory stays bounded)")
        if keep == "file" and output is None:
            raise SolverError("keep='file' needs an output file: output='run.h5'")
        self.cs = cs
        self.keep = keep
        self.columns = columns
        self.shapes = shapes
        self.snapshot = snapshot
        self.derive = derive
        self.base_meta = run_meta(cs, {}, model_options)
        self.meta = dict(meta, **self.base_meta)
        self.sink = open_sink(output, flush_seconds)
        per_row = sum(8 * math.prod(s) for s in buffers.values())  # (math.prod: np.prod costs ~9 us a call)
        cap = rows if keep == "memory" else max(16, min(rows, CHUNK_BYTES // max(per_row, 1)))
        self.capacity = int(cap)
        self.buf = row_blocks.buffers(self.capacity, buffers)  # (large ones: one block of huge pages)
        self.base = 0     # global index of buffer row 0 (keep="file": the rows before went to the file)
        self.count = 0    # rows in the buffers
        self.written = 0  # global rows written to the file
        self._last = {}   # the last row of each buffer, kept across reuse
        self.interrupt = None  # the catch_interrupt flag while the run goes on

    @property
    def output(self):
        return None if self.sink is None else self.sink.path

    @property
    def rows(self) -> int:
        """Output rows recorded so far."""
        return self.base + self.count

    @property
    def stop_requested(self) -> bool:
        return self.interrupt is not None and self.interrupt.requested

    def room(self) -> int:
        """How many rows the solver may write into the buffers now (0: call :meth:`make_room`)."""
        free = self.capacity - self.count
        if self.sink is not None:
            free = min(free, self.sink.room(self.rows))
        return free

    def budget(self, seconds: float) -> float:
        """The wall time a solver's native call may run before it returns (``seconds``, or the file's
        flush interval when that is shorter: a streamed run writes its chunks that often)."""
        return seconds if self.sink is None else min(seconds, max(self.sink.flush_seconds, 0.0))

    def commit(self, n: int) -> None:
        """The solver wrote n more rows at buffer rows count .. count + n - 1."""
        if n:
            self.count += int(n)
            for k, b in self.buf.items():
                self._last[k] = b[self.count - 1].copy()

    def seed_last(self, rows: dict) -> None:
        """The last row before the buffers' first (a resumed run: the file's last row)."""
        self._last.update({k: np.asarray(v, float) for k, v in rows.items()})

    def last(self, name: str) -> np.ndarray:
        """The last recorded row of a buffer (also after its chunk went to the file)."""
        return self._last[name]

    def start(self, snapshot_size: int = 0, copy_from=None) -> None:
        """The file (when there is one), with the metadata and the rows recorded so far (the
        initial state): it exists before the first step."""
        if self.sink is None:
            return
        from ..resultfile import layout_attrs

        cs = self.cs
        attrs = layout_attrs(names_of(cs), cs.joint_rows, cs.body_layout, cs.body_kinds, cs.dim)
        self.sink.start(attrs=attrs, meta=self.meta, columns=self.shapes, snapshot_size=snapshot_size,
                        copy_from=copy_from)
        self.written = self.base = self.sink.rows
        self.flush()

    def flush(self, upto: int | None = None) -> None:
        """Write the rows not yet in the file (keep="file": then reuse the buffers); ``upto``
        (keep="memory"): only the rows before that one (a Simulation's last row may still change)."""
        if self.sink is None or self.sink.closed:
            return
        lo = self.written - self.base
        end = self.rows if upto is None or self.keep == "file" else min(int(upto), self.rows)
        if end > self.written:
            self.sink.append(self.columns(self.buf, lo, end - self.base), self.snapshot() if self.snapshot is not None else None)
            self.written = end
        if self.keep == "file":
            self.base += self.count
            self.count = 0

    def grow(self) -> None:
        """keep="memory": twice the buffers' rows (a run whose row count is not known ahead: a
        Simulation)."""
        cap = 2 * self.capacity
        for k, b in self.buf.items():
            nb = np.empty((cap, *b.shape[1:]))
            nb[:self.count] = b[:self.count]
            self.buf[k] = nb
        self.capacity = cap

    def make_room(self) -> None:
        """Flush when the solver cannot write another row or the file is due a chunk."""
        if self.sink is not None and (self.room() <= 0 or self.sink.due(self.rows)):
            self.flush()

    def result(self, stats: dict, meta: dict | None = None):
        """The Result of the rows so far: in memory, or read from the file (keep="file": its rows
        flushed first)."""
        meta = dict(meta or {}, **self.base_meta)
        if self.sink is not None:
            meta["output"] = str(self.sink.path)
        if self.keep == "file":
            self.flush()
            return make_result(self.cs, stats=stats, meta=meta, derive=self.derive, store=self.sink.reader())
        return make_result(self.cs, stats=stats, meta=meta, derive=self.derive, columns=self.columns(self.buf, 0, self.count))

    def close(self, res, status: str, error: str | None = None) -> None:
        """The run is over: its last rows, status and statistics to the file."""
        if self.sink is not None:
            self.flush()
            self.sink.close(res.meta, res.stats, status, error)

    def abort(self) -> None:
        if self.sink is not None:
            self.sink.abort()


def run(rec: RunRecorder, stepping: Iterable[float], progress: Callable[[float], None] | None = None, *,
        snapshot_size: int = 0, copy_from=None) -> bool:
    """The run loop of both solvers. ``stepping`` is a solver's integration as an iterable: each item
    is one native call's rows written into the buffers (the solver makes room before a call), and
    yields the share of the run done; between items the loop calls ``progress`` and looks at Ctrl-C.
    The file is started first (its metadata and the rows recorded so far exist before the first
    step). A SolverError raised inside closes the file as failed, with the error's partial Result (or
    the rows so far); any other exception aborts the file. Returns whether Ctrl-C stopped the run."""
    from ..stream import catch_interrupt

    try:
        with catch_interrupt() as stop_flag:
            rec.interrupt = stop_flag
            rec.start(snapshot_size=snapshot_size, copy_from=copy_from)
            for done in stepping:
                if progress:
                    progress(done)
                if stop_flag.requested:
                    return True
            return False
    except SolverError as e:
        part = e.partial if e.partial is not None else rec.result({}, rec.meta)
        rec.close(part, "failed", str(e))
        raise
    except BaseException:
        rec.abort()
        raise


def finish(rec: RunRecorder, stats: dict, meta: dict, *, method: str, t_last: float, interrupted: bool,
           failure: Callable[[object], tuple[str, float]] | None = None, check: Callable[[object], str] | None = None,
           check_time: Callable[[object], float] | None = None):
    """The end of both solvers' runs: the Result of the rows recorded, then in this order Ctrl-C
    (RunInterrupted), the stepper's failure (``failure(res)`` -> (message, time of the failure): a
    SolverError) and the a-posteriori ``check(res)`` (a message: a SolverError at ``check_time(res)``,
    else at ``t_last``), each carrying the partial Result with the file closed with its status; else
    the file closed "ok" and the Result returned. ``method``: "MBD" or "FE" (in the messages)."""
    from ..stream import RunInterrupted, interrupted_message

    res = rec.result(stats, meta)
    if interrupted:
        msg = interrupted_message(rec.cs.scene.name, method, t_last, rec.rows, rec.output)
        rec.close(res, "interrupted", msg)
        raise RunInterrupted(msg, time=t_last, partial=res, output=rec.output)
    if failure is not None:
        msg, t_fail = failure(res)
        rec.close(res, "failed", msg)
        raise SolverError(msg, time=t_fail, partial=res)
    msg = check(res) if check is not None else ""
    if msg:
        res.meta.update(status="failed", error=msg)
        rec.close(res, "failed", msg)
        raise SolverError(msg, time=check_time(res) if check_time is not None else t_last, partial=res)
    rec.close(res, "ok")
    return res
