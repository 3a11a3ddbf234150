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

Medians over --repeats (default 3). Other load on the machine slows the parallel runs more than
the serial one; the load average and the cores the runs obtained (sum of their CPU times / wall
time: 1 and 2 on an idle machine) are printed, and the ratio is only meaningful when they are.

    python benchmarks/bench_sweep.py [--repeats 3] [--tiny 200] [--out table.md]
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


def timed(spec, **kw):
    t0 = time.perf_counter()
    table = tb.sweep(spec, **kw)
    wall = time.perf_counter() - t0
    assert all(s == "ok" for s in table["status"]), table.failed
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
        for k in range(args.repeats):
            w1, t1 = timed(spec, workers=1)
            w2, t2 = timed(spec, workers=2)
            serial.append(w1)
            local.append(w2)
            cores["serial"].append(float(sum(t1["cpu_time"])) / w1)
            cores["local"].append(float(sum(t2["cpu_time"])) / w2)
            assert t2.differences(t1) == []
            ref = t1
            msg = f"repeat {k + 1}: serial {w1:.2f} s, 2 local workers {w2:.2f} s (ratio {w2 / w1:.3f})"
            if cluster is not None:
                w3, t3 = timed(spec, scheduler=cluster.scheduler_address)
                dask.append(w3)
                cores["dask"].append(float(sum(t3["cpu_time"])) / w3)
                assert t3.differences(t1) == []
                msg += f", Dask 2 workers {w3:.2f} s (ratio {w3 / w1:.3f})"
            print(msg, flush=True)
        per_run = float(sum(ref["wall_time"])) / len(ref)
        say(f"## {args.runs}-run FE sweep (squeezer 0.5 s, dt = {args.dt:g} s, {per_run:.2f} s per run), "
            f"medians of {args.repeats}")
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
        ov_local, ov_dask, wl, wd = [], [], [], []
        for _ in range(args.repeats):
            w, t = timed(tiny, workers=2)
            wl.append(w)
            ov_local.append(overhead(w, 2, t))
            if cluster is not None:
                w, t = timed(tiny, scheduler=cluster.scheduler_address)
                wd.append(w)
                ov_dask.append(overhead(w, 2, t))
        say(f"## per-run overhead, {args.tiny} tiny FE runs (0.1 ms of the test-set problem), 2 workers, "
            f"medians of {args.repeats}")
        say("")
        say("| executor | wall s | wall per run ms | overhead per run ms |")
        say("|---|---|---|---|")
        say(f"| local pool (start-up included) | {statistics.median(wl):.2f} | "
            f"{1e3 * statistics.median(wl) / args.tiny:.1f} | {1e3 * statistics.median(ov_local):.1f} |")
        if wd:
            say(f"| Dask LocalCluster (running) | {statistics.median(wd):.2f} | "
                f"{1e3 * statistics.median(wd) / args.tiny:.1f} | {1e3 * statistics.median(ov_dask):.1f} |")
            say("")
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
