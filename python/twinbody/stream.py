"""Results files a run writes while it goes on, that another process reads meanwhile, and that
survive a kill; and Ctrl-C handling.

``simulate(..., output="run.h5")`` streams the run to an HDF5 file in HDF5's single-writer /
multiple-reader mode (SWMR): the recorder (twinbody.solvers.recorder) appends a chunk of outputs every
``flush_seconds`` (and every ``FLUSH_ROWS`` outputs), each stored column (columns.STORED: the
state the derived quantities come from) to a resizable dataset, then the count of complete rows
to the dataset ``_rows``; SWMR flushes HDF5's metadata in dependency order, so the file on disk is
always consistent: a reader (:class:`FileStore`, ``Result.open``, ``twinbody status``) opened at
any moment sees every chunk up to ``_rows`` whole and never a half-written one, holds no lock and
never writes, and a file left by a killed process (SIGKILL) holds every chunk written before. The
run's metadata is in the attribute ``meta`` from the start (``status`` "running") and in the
dataset ``_meta`` as it changes ("ok", "failed" with ``error``, "interrupted"): each version is
appended to the bytes before it and ``_json_at`` then points at it (``_stats`` likewise), so a
reader never sees bytes rewritten under it. A reader that meets a file between steps a writer
takes outside SWMR (created, not yet in SWMR mode; the final attributes) tries again
(READ_ATTEMPTS, READ_PAUSE apart). At the end of the
run the attributes ``meta``, ``stats`` and ``rows`` get their final values and the datasets only a
running file needs go, so that a finished file reads like one :meth:`Result.save` wrote. FE runs also append the stepper's whole state at
the end of every chunk (``_checkpoint``: the output row, then ExplicitSystem.snapshot()), which
``resume`` continues from bit for bit.

A file a killed process was writing keeps HDF5's "open for writing" mark: h5py opens it only in
SWMR read mode (``h5py.File(path, "r", libver="latest", swmr=True)``), which FileStore does by
itself; ``resume`` copies it to a fresh file (which clears the mark).
"""
from __future__ import annotations

import json
import math
import os
import _signal  # signal's C functions: signal.signal/getsignal wrap them in enum conversions (catch_interrupt: 33 -> 5 us a run)
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .columns import DERIVED, STORED, Column
from .errors import TwinbodyError

JSON_LOGS = ("_meta", "_stats")  # a running file's metadata and statistics, each an append-only byte log
READ_ATTEMPTS, READ_PAUSE = 5, 0.01  # FileStore: tries to read a file a writer is between steps of
FLUSH_SECONDS = 1.0   # a chunk is written at least this often (wall clock) while outputs come in
FLUSH_ROWS = 10000    # ... and whenever this many outputs are waiting
FORMAT = "twinbody-results-2"
BIG_LIST = 10000      # meta lists longer than this (the output times) go to datasets of their own


class RunInterrupted(TwinbodyError, KeyboardInterrupt):
    """The run was stopped by Ctrl-C (SIGINT). ``partial`` holds the Result computed until then;
    ``output`` the file it was written to (or None)."""

    def __init__(self, message: str, *, time: float | None = None, partial=None, output=None):
        self.time = time
        self.partial = partial
        self.output = output
        super().__init__(message)


def _h5open(path, mode: str, **kw):
    import h5py

    try:
        return h5py.File(path, mode, locking=False, **kw)
    except TypeError:  # h5py < 3.5: no locking argument
        return h5py.File(path, mode, **kw)


def meta_json(f, meta: dict) -> str:
    """The meta as JSON for file ``f``: a list of more than BIG_LIST numbers (the output times of
    a long run) goes to the dataset ``_meta_<key>`` and the JSON holds ``"@_meta_<key>"`` instead
    (FileStore puts it back), so that attributes stay small."""
    def big(path: str, x):
        if isinstance(x, dict):
            return {k: big(f"{path}_{k}", v) for k, v in x.items()}
        if isinstance(x, (list, tuple, np.ndarray)) and len(x) > BIG_LIST:
            name = "_meta" + path
            if name not in f:
                f.create_dataset(name, data=np.asarray(x, float))
            return "@" + name
        return x

    return json.dumps(_jsonable(big("", meta)))


def _unbig(f, x):
    if isinstance(x, dict):
        return {k: _unbig(f, v) for k, v in x.items()}
    if isinstance(x, str) and x.startswith("@_meta") and x[1:] in f:
        return f[x[1:]][()]
    return x


class Sink:
    """Appends chunks of a run's stored columns to an HDF5 file in SWMR mode (module docstring).
    The one writer of results files: Result.save writes through it too, in one go
    (``streamed=False``: the metadata as the Result has it, without the run's status keys)."""

    def __init__(self, path, *, flush_seconds: float = FLUSH_SECONDS, flush_rows: int = FLUSH_ROWS,
                 extra_meta: dict | None = None, streamed: bool = True):
        self.path = Path(path)
        if self.path.suffix not in (".h5", ".hdf5"):
            raise TwinbodyError(f"streamed output must be an HDF5 file (.h5), got {self.path}")
        self.streamed = streamed
        self.flush_seconds = float(flush_seconds)
        self.flush_rows = int(flush_rows)
        self.extra_meta = dict(extra_meta or {})
        self.file = None
        self.header = None     # what start() was given
        self.rows = 0          # rows on disk
        self.chunks = 0        # flushes that wrote rows
        self._last = time.perf_counter()
        self.closed = False
        self._readers = []     # FileStores reading through this file while it is open
        self._datasets = {}    # the open file's column datasets, looked up once

    def due(self, rows: int) -> bool:
        """Whether the outputs computed so far (``rows``) beyond those written should be written now."""
        pending = rows - self.rows
        return pending > 0 and (pending >= self.flush_rows or time.perf_counter() - self._last >= self.flush_seconds)

    def room(self, rows: int) -> int:
        """How many more outputs a solver may compute in one go before the sink is due by its row
        count (at least 1; flush_seconds <= 0, write every output: 1)."""
        if self.flush_seconds <= 0:
            return 1
        return max(1, self.flush_rows - (rows - self.rows))

    def start(self, *, attrs: dict, meta: dict, columns: dict[str, tuple], snapshot_size: int = 0,
              copy_from: "FileStore | None" = None) -> None:
        """Create the file: the layout attributes, the metadata (status "running"), an empty
        resizable dataset per stored column (``columns``: name -> row shape), the FE checkpoint
        rows (``snapshot_size`` values each); ``copy_from``: first copy that file's rows and
        checkpoints (resume). Then SWMR mode: from here on only appends."""
        self.header = dict(attrs=attrs, meta=meta, columns=columns, snapshot_size=snapshot_size)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp") if copy_from is not None else self.path
        f = _h5open(tmp, "w", libver="latest")
        try:
            for k, v in attrs.items():
                f.attrs[k] = v
            f.attrs["format"] = FORMAT
            start_meta = dict(meta, **self.extra_meta, status="running", streamed=True) if self.streamed else meta
            f.attrs["meta"] = meta_json(f, start_meta)
            f.attrs["stats"] = json.dumps({})
            f.attrs["rows"] = 0
            for k, shape in columns.items():
                rowbytes = max(8 * int(np.prod(shape, dtype=np.int64)), 8)
                chunk_rows = int(max(1, min(4096, (1 << 16) // rowbytes)))
                # an empty trailing dimension (a scene without springs, say) needs a positive chunk
                # size, which HDF5 allows only along a resizable dimension
                f.create_dataset(k, shape=(0, *shape), maxshape=(None,) + tuple(d if d else None for d in shape),
                                 dtype="f8", chunks=(chunk_rows,) + tuple(max(d, 1) for d in shape))
            if snapshot_size:
                f.create_dataset("_checkpoint", shape=(0, 1 + snapshot_size), maxshape=(None, 1 + snapshot_size),
                                 dtype="f8", chunks=(4, 1 + snapshot_size))
            f.create_dataset("_rows", data=np.zeros(1, np.int64))
            for k in JSON_LOGS:
                f.create_dataset(k, shape=(0,), maxshape=(None,), dtype="u1", chunks=(1 << 14,))
            f.create_dataset("_json_at", data=np.zeros((len(JSON_LOGS), 2), np.int64))
            self.file = f
            if copy_from is not None:
                self._copy(copy_from)
            f.swmr_mode = True
            self._write_json("_meta", start_meta)
            self._commit()
        except BaseException:
            f.close()
            self.file = None
            raise
        if copy_from is not None:
            copy_from.close()
            os.replace(tmp, self.path)  # the open file follows its inode: the path now holds the copy

    def _copy(self, src: "FileStore") -> None:
        n = src.rows
        for k in self.header["columns"]:
            d = self.file[k]
            d.resize(n, axis=0)
            for lo in range(0, n, 1 << 15):
                d[lo:min(n, lo + (1 << 15))] = src.columns[k].rows(lo, lo + (1 << 15))
        cp = src.checkpoints()
        if cp is not None and "_checkpoint" in self.file:
            cp = cp[cp[:, 0] < n]
            self.file["_checkpoint"].resize(len(cp), axis=0)
            self.file["_checkpoint"][:] = cp
        self.rows = n

    def _write_json(self, key: str, value: dict) -> None:
        """Append the JSON after the versions before it, flush, then point ``_json_at`` at it: bytes a
        reader may be reading are never overwritten (rewriting them in place, a reader saw the new
        bytes under the old length), and SWMR flushes the bytes before the pointer."""
        b = np.frombuffer(json.dumps(_jsonable(value)).encode(), np.uint8)
        d = self.file[key]
        lo = d.shape[0]
        d.resize(lo + len(b), axis=0)
        d[lo:] = b
        d.flush()
        at = self.file["_json_at"]
        at[JSON_LOGS.index(key)] = (lo, lo + len(b))
        at.flush()

    def _commit(self) -> None:
        self.file["_rows"][0] = self.rows
        self.file["_rows"].flush()

    def append(self, cols: dict, snapshot: np.ndarray | None = None) -> None:
        """Append rows (``cols``: name -> the new rows of every stored column), the stepper's state
        after the last of them (FE), then the new row count; flushed in that order."""
        if self.closed:
            return
        f = self.file
        n = len(cols["t"])
        if n:
            for k in self.header["columns"]:
                d = self._datasets.get(k) or self._datasets.setdefault(k, f[k])  # (a lookup costs as much as a write)
                d.resize(self.rows + n, axis=0)
                d[self.rows:] = cols[k]
                d.flush()
            if snapshot is not None and "_checkpoint" in f:
                d = f["_checkpoint"]
                d.resize(d.shape[0] + 1, axis=0)
                d[-1] = np.concatenate([[self.rows + n - 1], snapshot])
                d.flush()
            self.rows += n
            self.chunks += 1
            self._commit()
        self._last = time.perf_counter()

    def reader(self) -> "FileStore":
        """A FileStore reading through this open file (the same process: checks at the end of a
        run); after close() it opens the file read-only itself."""
        store = FileStore(self.path, file=self.file)
        self._readers.append(store)
        return store

    def close(self, meta: dict, stats: dict, status: str, error: str | None = None) -> None:
        """Final metadata and statistics of the whole run, also as the file's attributes."""
        if self.closed or self.file is None:
            return
        if self.streamed:
            meta = dict(meta, **self.extra_meta, status=status, streamed=True, chunks=self.chunks)
            if error:
                meta["error"] = error
        self._write_json("_meta", meta)
        self._write_json("_stats", stats)
        self.file.close()
        for r in self._readers:
            r.detach()
        self.closed = True
        f = _h5open(self.path, "r+")  # the run is over: the attributes plain readers look at
        try:
            f.attrs["meta"] = meta_json(f, meta)
            f.attrs["stats"] = json.dumps(_jsonable(stats))
            f.attrs["rows"] = self.rows
            # what only a running file needs goes (the datasets left are the results); the checkpoints
            # stay in an interrupted one, which resume continues
            for k in JSON_LOGS + ("_json_at",) + (() if status == "interrupted" else ("_checkpoint",)):
                if k in f:
                    del f[k]
        finally:
            f.close()

    def abort(self) -> None:
        """Close the file without new metadata (an unexpected exception: status stays "running")."""
        if self.file is not None and not self.closed:
            try:
                self.file.close()
            finally:
                self.closed = True
                for r in self._readers:
                    r.detach()


class FileStore:
    """Reads a results file (streamed, finished, killed, or written by Result.save): its layout
    attributes, metadata, statistics and columns (columns.Column, loaded when indexed). Opens
    without a lock and, for a file still (or last) open for writing, in SWMR read mode."""

    def __init__(self, path, file=None):
        self.path = Path(path)
        self._f = file
        self._borrowed = borrowed = file is not None
        for attempt in range(READ_ATTEMPTS):
            try:
                self._load()
                return
            except (OSError, KeyError, ValueError) as e:
                # a file caught between a writer's steps outside SWMR (created but not yet in SWMR
                # mode, or the attributes a finished run gets): those steps take milliseconds (_load
                # closed the file)
                if borrowed or attempt == READ_ATTEMPTS - 1 or not self.path.exists():
                    raise TwinbodyError(f"cannot read results file {self.path}: {type(e).__name__}: {e} "
                                        f"({READ_ATTEMPTS} attempts {READ_PAUSE * 1e3:g} ms apart)") from e
                time.sleep(READ_PAUSE)

    def _load(self) -> None:
        if self._f is None:
            self._open()
        f = self._f
        try:
            a = f.attrs
            self.attrs = {k: json.loads(a[k]) for k in ("names", "joint_rows", "body_layout", "body_kinds") if k in a}
            if "dim" in a:
                self.attrs["dim"] = int(a["dim"])
            if "names" not in self.attrs or "t" not in f:
                raise TwinbodyError(f"{self.path} is not a twinbody results file (no names or no t)")
            self.meta = self._json("_meta", "meta")
            self.stats = self._json("_stats", "stats")
            self.rows = self._count()
            self.columns = {}
            for k in STORED + tuple(DERIVED):
                if k in f:
                    ds = f[k]
                    self.columns[k] = Column(self.rows, ds.shape[1:], self._fetcher(k), k)
        except Exception:
            self.close()
            raise

    @property
    def file(self):
        if self._f is None:
            try:
                self._open()
            except OSError as e:
                raise TwinbodyError(f"cannot read results file {self.path}: {e}") from None
        return self._f

    def _open(self) -> None:
        try:
            self._f = _h5open(self.path, "r")
        except OSError:  # open for writing, or killed while it was: SWMR read
            self._f = _h5open(self.path, "r", libver="latest", swmr=True)

    def _json(self, dset: str, attr: str) -> dict:
        """The latest version of a running file's JSON log (``_json_at`` says where it is; read
        before the bytes, which SWMR flushed before it), else the attribute of a finished file."""
        f = self.file
        if dset in f and "_json_at" in f:
            at = f["_json_at"]
            if self.swmr:
                at.refresh()
            lo, hi = (int(x) for x in at[JSON_LOGS.index(dset)])
            if hi > lo:
                d = f[dset]
                if self.swmr and d.shape[0] < hi:
                    d.refresh()
                return _unbig(f, json.loads(bytes(d[lo:hi]).decode()))
        return _unbig(f, json.loads(f.attrs[attr])) if attr in f.attrs else {}

    @property
    def swmr(self) -> bool:
        return bool(getattr(self.file, "swmr_mode", False))

    def _count(self) -> int:
        f = self.file
        if "_rows" in f:
            if self.swmr:
                f["_rows"].refresh()
            return int(f["_rows"][0])
        return int(f.attrs["rows"]) if "rows" in f.attrs else len(f["t"])

    def _fetcher(self, name: str):
        def fetch(lo: int, hi: int) -> np.ndarray:
            d = self.file[name]
            if self.swmr and d.shape[0] < hi:
                d.refresh()
            return d[lo:hi]
        return fetch

    def checkpoints(self) -> np.ndarray | None:
        """The FE checkpoints (row, state...) of rows on disk, or None."""
        f = self.file
        if "_checkpoint" not in f:
            return None
        d = f["_checkpoint"]
        if self.swmr:
            d.refresh()
        cp = d[:]
        return cp[cp[:, 0] < self.rows] if len(cp) else cp

    def detach(self) -> None:
        """The writer closed the file this store borrowed: open it read-only from now on."""
        if self._borrowed:
            self._f, self._borrowed = None, False

    def close(self) -> None:
        if self._f is not None and not self._borrowed:
            try:
                self._f.close()
            except Exception:  # already closed by h5py
                pass
        self._f, self._borrowed = None, False


class Interrupt:
    """A flag set by SIGINT while a run is in progress (the solvers look at it between outputs and
    stop cleanly); a second Ctrl-C raises KeyboardInterrupt at once."""

    def __init__(self):
        self.requested = False


@contextmanager
def catch_interrupt():
    flag = Interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = _signal.getsignal(_signal.SIGINT)

    def handler(signum, frame):
        if flag.requested:
            _signal.signal(_signal.SIGINT, previous)
            raise KeyboardInterrupt
        flag.requested = True

    try:
        _signal.signal(_signal.SIGINT, handler)
    except ValueError:  # not possible here (e.g. embedded interpreter)
        yield flag
        return
    try:
        yield flag
    finally:
        _signal.signal(_signal.SIGINT, previous)


def interrupted_message(scene: str, method: str, t_stop: float, rows: int, output) -> str:
    where = f"written to {output}" if output else "in .partial"
    return (f"the {method} run of scene {scene!r} was interrupted (Ctrl-C) at t = {t_stop:.6g} s; the "
            f"{rows} outputs computed up to then are {where} (status 'interrupted')")


def open_sink(output, flush_seconds: float | None = None) -> "Sink | None":
    """The sink a solver streams to when the caller asked for a file (``output``), else None."""
    if output is None:
        return None
    return Sink(output, flush_rows=FLUSH_ROWS, **({} if flush_seconds is None else {"flush_seconds": flush_seconds}))


def _jsonable(x: Any, nonfinite_to_none: bool = False) -> Any:
    """Plain JSON types for metadata (numpy arrays and scalars converted); with
    ``nonfinite_to_none`` non-finite float scalars become null (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v, nonfinite_to_none) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v, nonfinite_to_none) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        x = x.item()
    if nonfinite_to_none and isinstance(x, float) and not math.isfinite(x):
        return None
    return x
