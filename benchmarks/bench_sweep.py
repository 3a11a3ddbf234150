"""Sweep speed (issue: parameter sweeps): parallel speed-up of the local pool and the per-run
overhead of the Dask path over it.

1. A 20-run FE sweep (the paper's squeezer, 0.5 s at dt = 1.5e-7 s, kp from dt, 20 spring rates
   from 4000 to 5000 N/m: runs of equal cost, about 1 s each) run serially (``workers=1``: one
   after another in this process) and on 2 local worker processes (``workers=2``, pool start-up
   included). Ratio = median wall time on 2 workers / median serial wall time; the issue asks for
   at most 0.6 on the 2-core machine.
2. The same sweep on a dask.distributed LocalCluster of 2 single-threaded worker processes started
   beforehand (a running cluster; the client's connection is included).
3. Per-run overhead, from many tiny runs (``--tiny`` FE runs of 0.1 ms of the test-set problem):
   overhead per run = (wall time x workers - sum of the runs' own wall times) / runs, i.e. the time
   per run that goes to dispatching, pickling, the table and idle workers, for the local pool and
   for Dask; their difference is the Dask path's per-run overhead over the local pool.

Medians over --repeats (default 3). On a shared machine other processes take CPU time from the
parallel runs (and, with the kernel's autogroup scheduling, a session gets one share however many
processes it runs), so each repeat waits until other processes use less than 0.15 cores, measures
the cores they used meanwhile (from /proc/stat minus this process tree) and only undisturbed repeats
count; the cores the runs obtained (sum of their CPU times / wall time) are printed too.

    python benchmarks/bench_sweep.py [--repeats 5] [--tiny 200] [--out benchmarks/bench_sweep.md]

benchmarks/bench_sweep.md is the report of the last run on the development machine.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import twinbody as tb


def fe_sweep(runs: int, dt: float) -> dict:
    return {"sweep": {"name": "bench-fe", "scene": "squeezer"},
            "set": {"options.method": "fe", "options.dt": dt},
            "grid": {"spring.spring.stiffness": {"linspace": [4000.0, 5000.0], "num": runs}},
            "metric": [{"final": "body.K1.angle"}, {"max": "joint.B.force"}]}


def tiny_sweep(runs: int) -> dict:
    return {"sweep": {"name": "bench-tiny", "scene": "squeezer-testset"},
            "set": {"options.method": "fe", "options.dt": 2e-6, "options.t_end": 1e-4},
            "grid": {"spring.spring.stiffness": {"linspace": [4000.0, 5000.0], "num": runs}},
            "metric": [{"final": "body.K1.angle"}]}


def _busy() -> float:
    """CPU seconds all processes of the machine have used (from /proc/stat)."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:9]]
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


def _mine() -> float:
    """CPU seconds of this process, its live descendants and its finished children."""
    import psutil

    me = psutil.Process()
    total = sum(me.cpu_times()[:2])
    for p in me.children(recursive=True):
        try:
            total += sum(p.cpu_times()[:2])
        except psutil.Error:
            pass
    t = os.times()
    return total + t.children_user + t.children_system


class Foreign:
    """Cores used by other processes while a measurement runs (another user's work on the machine)."""

    def __enter__(self):
        self.t, self.busy, self.mine = time.perf_counter(), _busy(), _mine()
        return self

    def __exit__(self, *exc):
        self.cores = max(0.0, (_busy() - self.busy) - (_mine() - self.mine)) / (time.perf_counter() - self.t)


def wait_until_quiet(limit: float = 0.15, patience: float = 900.0) -> float:
    """Wait (at most ``patience`` s) until other processes use less than ``limit`` cores for 3 s."""
    t0 = time.monotonic()
    while True:
        with Foreign() as f:
            time.sleep(3.0)
        if f.cores < limit or time.monotonic() - t0 > patience:
            return f.cores


def timed(spec, **kw):
    with Foreign() as f:
        t0 = time.perf_counter()
        table = tb.sweep(spec, **kw)
        wall = time.perf_counter() - t0
    assert all(s == "ok" for s in table["status"]), table.failed
    table.foreign = f.cores
    return wall, table


def overhead(wall: float, workers: int, table) -> float:
    """Per-run time not spent inside the runs: (wall x workers - sum of run wall times) / runs."""
    return (wall * workers - float(sum(table["wall_time"]))) / len(table)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--dt", type=float, default=1.5e-7)
    ap.add_argument("--tiny", type=int, default=200, help="tiny runs for the per-run overhead")
    ap.add_argument("--no-dask", dest="dask", action="store_false")
    ap.add_argument("--out", type=Path, default=None, help="also write the report (Markdown)")
    args = ap.parse_args(argv)
    from distributed import LocalCluster

    lines = [f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, python "
             f"{platform.python_version()}, twinbody {tb.__version__}; load average before: "
             f"{os.getloadavg()[0]:.2f}", ""]

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    spec = fe_sweep(args.runs, args.dt)
    serial, local, dask, cores = [], [], [], {"serial": [], "local": [], "dask": []}
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) \
        if args.dask else None
    try:
        ref = None
        foreign = []
        for k in range(args.repeats):
            wait_until_quiet()
            w1, t1 = timed(spec, workers=1)
            w2, t2 = timed(spec, workers=2)
            foreign.append(max(t1.foreign, t2.foreign))
            serial.append(w1)
            local.append(w2)
            cores["serial"].append(float(sum(t1["cpu_time"])) / w1)
            cores["local"].append(float(sum(t2["cpu_time"])) / w2)
            assert t2.differences(t1) == []
            ref = t1
            msg = f"repeat {k + 1}: serial {w1:.2f} s, 2 local workers {w2:.2f} s (ratio {w2 / w1:.3f})"
            if cluster is not None:
                w3, t3 = timed(spec, scheduler=cluster.scheduler_address)
                foreign[-1] = max(foreign[-1], t3.foreign)
                dask.append(w3)
                cores["dask"].append(float(sum(t3["cpu_time"])) / w3)
                assert t3.differences(t1) == []
                msg += f", Dask 2 workers {w3:.2f} s (ratio {w3 / w1:.3f})"
            say(msg + f"; other processes used up to {foreign[-1]:.2f} cores")
        say("")
        per_run = float(sum(ref["wall_time"])) / len(ref)
        clean = [k for k, f in enumerate(foreign) if f < 0.15]
        if clean:  # repeats during which other processes took CPU time do not measure this machine
            serial, local, dask = ([x[k] for k in clean] if x else x for x in (serial, local, dask))
            cores = {n: [v[k] for k in clean] if v else v for n, v in cores.items()}
        say(f"## {args.runs}-run FE sweep (squeezer 0.5 s, dt = {args.dt:g} s, {per_run:.2f} s per run), "
            f"medians of {len(serial)} repeats" + ("" if clean else " (all disturbed by other processes: "
                                                 f"they used up to {max(foreign):.2f} cores)"))
        say("")
        say("| executor | wall s | ratio to serial | cores used (sum of run CPU times / wall) |")
        say("|---|---|---|---|")
        ms = statistics.median(serial)
        med = statistics.median
        say(f"| serial (workers=1) | {ms:.2f} | 1 | {med(cores['serial']):.2f} |")
        say(f"| local pool, 2 workers | {med(local):.2f} | {med(local) / ms:.3f} | {med(cores['local']):.2f} |")
        if dask:
            say(f"| Dask LocalCluster, 2 workers | {med(dask):.2f} | {med(dask) / ms:.3f} | {med(cores['dask']):.2f} |")
        say("")
        tiny = tiny_sweep(args.tiny)
        ov_local, ov_dask, wl, wd, start = [], [], [], [], []
        for _ in range(args.repeats):
            wait_until_quiet()
            w0, t0 = timed(tiny_sweep(2), workers=2)      # the pool's start-up: 2 runs of a few ms
            w, t = timed(tiny, workers=2)
            f = max(t0.foreign, t.foreign)
            if cluster is not None:
                w_d, t_d = timed(tiny, scheduler=cluster.scheduler_address)
                f = max(f, t_d.foreign)
            say(f"overhead repeat: local {w:.2f} s, dask {w_d if cluster else float('nan'):.2f} s; other "
                f"processes used up to {f:.2f} cores")
            if f >= 0.15 and not (_ == args.repeats - 1 and not wl):
                continue
            start.append(w0)
            wl.append(w)
            ov_local.append(overhead(w, 2, t))
            if cluster is not None:
                wd.append(w_d)
                ov_dask.append(overhead(w_d, 2, t_d))
        say(f"## per-run overhead, {args.tiny} tiny FE runs (0.1 ms of the test-set problem), 2 workers, "
            f"medians of {len(wl)} undisturbed repeats")
        say("")
        say("| executor | wall s | wall per run ms | overhead per run ms |")
        say("|---|---|---|---|")
        say(f"| local pool (start-up included) | {statistics.median(wl):.2f} | "
            f"{1e3 * statistics.median(wl) / args.tiny:.1f} | {1e3 * statistics.median(ov_local):.1f} |")
        if wd:
            say(f"| Dask LocalCluster (running) | {statistics.median(wd):.2f} | "
                f"{1e3 * statistics.median(wd) / args.tiny:.1f} | {1e3 * statistics.median(ov_dask):.1f} |")
            say("")
            say(f"local pool start-up (a 2-run sweep): {statistics.median(start):.2f} s, i.e. "
                f"{1e3 * statistics.median(start) / args.tiny:.1f} ms of the local pool's per-run overhead above")
            say(f"Dask per-run overhead over the local pool: "
                f"{1e3 * (statistics.median(ov_dask) - statistics.median(ov_local)):.1f} ms per run")
        say(f"load average after: {os.getloadavg()[0]:.2f}")
    finally:
        if cluster is not None:
            cluster.close()
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
