"""Results that survive: an HDF5 sink the solvers append to while they run, and Ctrl-C handling.

``simulate(..., output="run.h5")`` opens a :class:`Sink`; the solver hands it a Result for every
few completed outputs (a chunk: its derived outputs computed from that chunk's (t, q, v, lambda)).
Each chunk is appended to resizable datasets (the layout of :meth:`Result.to_hdf5`) and the file is
flushed, so a file read after the process was killed (SIGKILL) holds every completed chunk and its
metadata. ``meta["status"]`` is "running" while the run goes on, then "ok", "failed" (with
``meta["error"]``) or "interrupted" (Ctrl-C). The attribute ``rows`` counts the complete outputs.

Nothing is touched between two flushes (rows are buffered in memory and written together), so the
file on disk is always the state of the last flush.
"""
from __future__ import annotations

import json
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import TwinbodyError

FLUSH_SECONDS = 1.0   # a chunk is written at least this often (wall clock) while outputs come in
FLUSH_ROWS = 10000    # ... and whenever this many outputs are waiting

ENERGY_KEYS = ("kinetic", "potential", "work", "dissipated", "penalty")


class RunInterrupted(TwinbodyError, KeyboardInterrupt):
    """The run was stopped by Ctrl-C (SIGINT). ``partial`` holds the Result computed until then;
    ``output`` the file it was written to (or None)."""

    def __init__(self, message: str, *, time: float | None = None, partial=None, output=None):
        self.time = time
        self.partial = partial
        self.output = output
        super().__init__(message)


def _arrays(res) -> dict:
    from .result import Result

    out = {k: np.asarray(getattr(res, k)) for k in Result._ARRAYS}
    for k in ENERGY_KEYS:
        out["energy/" + k] = np.asarray(getattr(res.energy, k))
    return out


class Sink:
    """Appends Result chunks to an HDF5 file; see the module docstring."""

    def __init__(self, path, *, flush_seconds: float = FLUSH_SECONDS, flush_rows: int = FLUSH_ROWS,
                 extra_meta: dict | None = None):
        self.path = Path(path)
        if self.path.suffix not in (".h5", ".hdf5"):
            raise TwinbodyError(f"streamed output must be an HDF5 file (.h5), got {self.path}")
        self.flush_seconds = float(flush_seconds)
        self.flush_rows = int(flush_rows)
        self.extra_meta = dict(extra_meta or {})
        self.file = None
        self.rows = 0          # rows on disk
        self.written = 0       # outputs of the run written so far (write_upto)
        self.chunks = 0        # flushes that wrote rows
        self._last = time.perf_counter()
        self.closed = False

    def due(self, rows: int) -> bool:
        """Whether the outputs computed so far (``rows``) beyond those written should be written now."""
        pending = rows - self.written
        return pending > 0 and (pending >= self.flush_rows or time.perf_counter() - self._last >= self.flush_seconds)

    def room(self, rows: int) -> int:
        """How many more outputs a solver may compute in one go before the sink is due by its row
        count (at least 1; flush_seconds <= 0, write every output: 1)."""
        if self.flush_seconds <= 0:
            return 1
        return max(1, self.flush_rows - (rows - self.written))

    def write_upto(self, rows: int, chunk) -> None:
        """Append outputs [written, rows), ``chunk(slice)`` building their Result; the first call
        creates the file (metadata and the initial state) even with nothing new."""
        if rows > self.written or self.file is None:
            self.append(chunk(slice(self.written, rows)))
            self.written = rows

    def _open(self, res) -> None:
        import h5py

        from .result import _jsonable

        self.path.parent.mkdir(parents=True, exist_ok=True)
        # default (earliest) format: readable after a kill, no h5clear needed; no file lock, so that the
        # file can be read while the run goes on (h5py.File(path, "r", locking=False))
        try:
            f = h5py.File(self.path, "w", locking=False)
        except TypeError:  # h5py < 3.5
            f = h5py.File(self.path, "w")
        for k, a in _arrays(res).items():
            shape = (0,) + a.shape[1:]
            rowbytes = max(8 * int(np.prod(a.shape[1:], dtype=np.int64)), 8)
            chunk_rows = int(max(1, min(4096, (1 << 16) // rowbytes)))
            # an empty trailing dimension (a scene without springs, say) needs a positive chunk
            # size, which HDF5 allows only along a resizable dimension
            f.create_dataset(k, shape=shape, maxshape=(None,) + tuple(d if d else None for d in a.shape[1:]),
                             dtype="f8", chunks=(chunk_rows,) + tuple(max(d, 1) for d in a.shape[1:]))
        f.attrs["names"] = json.dumps(res.names)
        f.attrs["joint_rows"] = json.dumps(res.joint_rows)
        f.attrs["body_layout"] = json.dumps(res.body_layout)
        f.attrs["body_kinds"] = json.dumps(res.body_kinds)
        f.attrs["units"] = json.dumps({"t": "s", "q": "m, rad", "v": "m/s, rad/s", "a": "m/s^2, rad/s^2",
                                       "reaction_force": "N", "reaction_torque": "N m",
                                       "joint_violation": "m", "spring_values": "m, m/s, N, m",
                                       "drive_values": "N m", "energy": "J"})
        f.attrs["stats"] = json.dumps({})
        f.attrs["meta"] = json.dumps(_jsonable(dict(res.meta, **self.extra_meta, status="running",
                                                    streamed=True)))
        f.attrs["rows"] = 0
        self.file = f

    def append(self, res) -> None:
        """Write the rows of ``res`` (a Result of the new outputs only) and flush."""
        if self.closed:
            return
        if self.file is None:
            self._open(res)
        n = len(res.t)
        if n:
            f = self.file
            for k, a in _arrays(res).items():
                d = f[k]
                d.resize(self.rows + n, axis=0)
                d[self.rows:self.rows + n] = a
            self.rows += n
            f.attrs["rows"] = self.rows
            self.chunks += 1
        self.file.flush()
        self._last = time.perf_counter()

    def close(self, res, status: str, error: str | None = None) -> None:
        """Final metadata and statistics of the whole run (``res`` is the full Result or the last
        chunk's; only its meta and stats are used)."""
        from .result import _jsonable

        if self.closed:
            return
        if self.file is None:
            self._open(res)
        meta = dict(res.meta, **self.extra_meta, status=status, streamed=True, chunks=self.chunks)
        if error:
            meta["error"] = error
        self.file.attrs["meta"] = json.dumps(_jsonable(meta))
        self.file.attrs["stats"] = json.dumps(_jsonable(res.stats))
        self.file.flush()
        self.file.close()
        self.closed = True

    def abort(self) -> None:
        """Close the file without new metadata (an unexpected exception: status stays "running")."""
        if self.file is not None and not self.closed:
            try:
                self.file.close()
            finally:
                self.closed = True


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
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum, frame):
        if flag.requested:
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        flag.requested = True

    try:
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not possible here (e.g. embedded interpreter)
        yield flag
        return
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def interrupted_message(scene: str, method: str, t_stop: float, rows: int, output) -> str:
    where = f"written to {output}" if output else "in .partial"
    return (f"the {method} run of scene {scene!r} was interrupted (Ctrl-C) at t = {t_stop:.6g} s; the "
            f"{rows} outputs computed up to then are {where} (status 'interrupted')")


def open_sink(output, flush_seconds: float | None = None) -> "Sink | None":
    """The sink a solver streams to when the caller asked for a file (``output``), else None."""
    if output is None:
        return None
    return Sink(output, **({} if flush_seconds is None else {"flush_seconds": flush_seconds}))
