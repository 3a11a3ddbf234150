"""Where a sweep's runs execute: in this process, in a local process pool, or on a Dask cluster.

An executor maps a picklable function over payloads (plain data: dicts, lists, arrays) and yields
``(index, result)`` as runs finish, in any order; a result is the function's return value or the
exception that the executor met (a worker that died, a cancelled task): the sweep turns those into
failed rows, so nothing an executor meets ends the sweep.

* ``Serial``: one run after another in this process.
* ``LocalPool(n)``: ``n`` worker processes (``spawn``: fresh interpreters, one BLAS/OpenMP thread
  each). At most 2n runs are in flight; when a worker process dies, the runs in flight are tried
  once more in a new pool and recorded as failed if it dies again.
* ``DaskCluster(address)``: a running dask.distributed scheduler (``pip install "twinbody[cluster]"``);
  workers need twinbody installed and should run one thread each (``dask worker ADDRESS --nthreads 1``):
  a worker process with more threads runs that many runs at once, which share its CPU time count
  and, on the MBD path, the GIL.
"""
from __future__ import annotations

import copy
import math
import os
import signal
import socket
import sys
import time
import warnings
from collections import Counter, deque
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import SweepError
from .metrics import error_signals, evaluate

MAX_LOCAL_WORKERS = 32
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class WorkerDied(RuntimeError):
    """A worker process ended while running a run (twice: the run was retried once)."""


def worker_id() -> str:
    """Who runs this: the Dask worker's address, or host:pid."""
    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            return get_worker().address
        except ValueError:  # not inside a Dask worker
            pass
    return f"{socket.gethostname()}:{os.getpid()}"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class Serial:
    name = "serial"
    workers = 1

    def map(self, fn: Callable, payloads: list) -> Iterator[tuple[int, object]]:
        for i, p in enumerate(payloads):
            try:
                yield i, fn(p)
            except Exception as e:  # noqa: BLE001 - reported as a failed row
                yield i, e

    def close(self) -> None:
        pass


def _init_worker() -> None:
    # Ctrl-C goes to the whole process group: the parent stops the sweep and ends the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a parent killed outright cannot end its workers, and the pool's queues do not tell them (every
    # worker holds both ends): watch the parent and leave with it
    import multiprocessing
    import threading
    from multiprocessing.connection import wait

    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=lambda: (wait([parent.sentinel]), os._exit(1)), daemon=True,
                         name="twinbody-parent-watch").start()


class LocalPool:
    """``workers`` spawned processes, kept for every ``map`` until ``close``."""
    name = "local"

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._pool = None
        self._saved_env: dict | None = None

    def _get_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            if self._saved_env is None:  # inherited by the spawned workers: one thread each
                self._saved_env = {k: os.environ.get(k) for k in _THREAD_VARS}
                for k in _THREAD_VARS:
                    os.environ.setdefault(k, "1")
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker)
        return self._pool

    def _drop_pool(self, clean: bool) -> None:
        if self._pool is not None:
            _shutdown(self._pool, clean)
            self._pool = None

    def map(self, fn: Callable, payloads: list) -> Iterator[tuple[int, object]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = deque(range(len(payloads)))
        crashes: Counter = Counter()
        while pending:
            pool = self._get_pool()
            inflight: dict = {}
            finished = False
            try:
                broken = False
                while (pending or inflight) and not broken:
                    while pending and len(inflight) < 2 * self.workers:
                        i = pending.popleft()
                        inflight[pool.submit(fn, payloads[i])] = i
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for f in done:
                        exc = f.exception()
                        if isinstance(exc, BrokenProcessPool):
                            broken = True
                            continue
                        i = inflight.pop(f)
                        yield i, (exc if exc is not None else f.result())
                if broken:
                    self._drop_pool(clean=False)
                    for i in inflight.values():  # these were running or queued when a worker died
                        crashes[i] += 1
                        if crashes[i] >= 2:
                            yield i, WorkerDied("the worker process died while running this run (twice). If every "
                                                "run fails so: a script that starts a sweep with workers > 1 needs "
                                                "'if __name__ == \"__main__\":' (worker processes import it)")
                        else:
                            pending.appendleft(i)
                finished = True
            finally:
                if not finished:  # interrupted (Ctrl-C, or the caller stopped): do not wait for the runs
                    self._drop_pool(clean=False)

    def close(self) -> None:
        self._drop_pool(clean=True)
        if self._saved_env is not None:
            for k, v in self._saved_env.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
            self._saved_env = None


def _shutdown(pool, clean: bool) -> None:
    if clean:
        pool.shutdown(wait=True)
        return
    # interrupted or broken: do not wait for runs in progress
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


class DaskCluster:
    name = "dask"

    def __init__(self, scheduler: str | None = None, client=None):
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--scheduler needs dask.distributed: pip install \"twinbody[cluster]\"") from None
        self._own = client is None
        if client is None:
            try:
                client = Client(scheduler, timeout="20s", set_as_default=False)
            except (OSError, TimeoutError) as e:
                raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r}: {e}") from None
        self.client = client
        workers = client.scheduler_info().get("workers", {})
        threads = [w.get("nthreads", 1) for w in workers.values()]
        self.workers = sum(threads)
        if not workers:
            warnings.warn(f"the Dask scheduler {self.address} has no workers yet: runs wait for them", stacklevel=2)
        elif max(threads) > 1:
            warnings.warn(f"Dask workers with {max(threads)} threads run that many runs at once in one process "
                          "(their CPU times add up, MBD runs share the GIL): start workers with --nthreads 1",
                          stacklevel=2)

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def map(self, fn: Callable, payloads: list) -> Iterator[tuple[int, object]]:
        from distributed import as_completed

        futures = {self.client.submit(fn, p, pure=False): i for i, p in enumerate(payloads)}
        try:
            for f in as_completed(futures, loop=self.client.loop):
                i = futures[f]
                try:
                    yield i, f.result()
                except Exception as e:  # noqa: BLE001 - a lost worker, a cancelled task: a failed row
                    yield i, e
                f.release()
        finally:
            left = [f for f in futures if not f.done()]
            if left:
                self.client.cancel(left)

    def close(self) -> None:
        if self._own:
            self.client.close()


# ---- what runs in a worker ----------------------------------------------------------------------

def output_times(scene, options: dict, extra: list[float]) -> list[float] | None:
    """The run's output times with the metrics' times added (None: leave the solver's default)."""
    if not extra:
        return options.get("output_times")
    from ..solvers.recorder import OutputGrid

    t_end = float(scene.t_end if options.get("t_end") is None else options["t_end"])
    base = options.get("output_times")
    grid = (np.asarray(base, float) if base is not None else
            OutputGrid(0.0, t_end, None, scene.output_interval).values())
    return np.union1d(grid, np.asarray(extra, float)).tolist()


def execute(payload: dict) -> dict:
    """Run one payload (plain data) and return its part of a row, with the signals that the error
    metrics compare (for a reference run only those). Never raises: a failure is a row with its message."""
    from ..scenes.scene import Scene
    from ..solvers.simulate import simulate

    wall0 = time.perf_counter()
    out: dict = {"worker": worker_id(), "status": "ok", "error": "", "metrics": {}}
    try:
        scene = Scene.from_dict(copy.deepcopy(payload["scene"]))
        opts = dict(payload["options"])
        method = opts.pop("method", "mbd")
        times = output_times(scene, opts, payload.get("times") or [])
        if times is not None:
            opts["output_times"] = times
        res = simulate(scene, method=method, **opts)
    except Exception as e:  # noqa: BLE001 - the row says what went wrong
        out.update(status="failed", error=f"{type(e).__name__}: {e}")
        out["wall_time"] = time.perf_counter() - wall0
        return out
    # error metrics need the reference run, which may still be running: the signals they compare go
    # back with the row and the sweep evaluates them when both are there (finish_errors)
    out["signals"] = error_signals(payload["metrics"], res)
    problems = []
    for m in [] if payload.get("reference_run") else payload["metrics"]:
        if m.kind == "error":
            continue
        try:
            out["metrics"][m.name] = evaluate(m, res)
        except Exception as e:  # noqa: BLE001
            out["metrics"][m.name] = math.nan
            problems.append(f"metric {m.name!r}: {type(e).__name__}: {e}")
    if problems:
        out.update(status="failed", error="; ".join(problems))
    out["steps"] = res.stats.get("steps")
    out["cpu_time"] = res.stats.get("cpu_time")
    out["wall_time"] = time.perf_counter() - wall0
    return out


def simulate_payload(payload: tuple) -> Any:
    """(scene dict, options with method, reduce or None) -> the Result, or reduce(Result)."""
    from ..scenes.scene import Scene
    from ..solvers.simulate import simulate

    scene, options, reduce = payload
    opts = dict(options)
    res = simulate(Scene.from_dict(copy.deepcopy(scene)), method=opts.pop("method", "mbd"), **opts)
    return reduce(res) if reduce is not None else res


def make_executor(workers: int | None = None, scheduler: str | None = None, client=None, runs: int = 1):
    """Dask when given a scheduler address or a client; else a local pool of ``workers`` processes
    (default: the available cores, at most the number of runs and MAX_LOCAL_WORKERS); ``workers=1``
    runs in this process."""
    if scheduler is not None or client is not None:
        return DaskCluster(scheduler, client)
    if workers is None:
        workers = min(available_cores(), max(runs, 1), MAX_LOCAL_WORKERS)
    if not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be a whole number >= 1, got {workers!r}")
    return Serial() if workers == 1 else LocalPool(workers)
