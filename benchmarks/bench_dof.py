"""Set-up at scale (issue 18, item 8): the degree-of-freedom and redundancy analysis of
``twinbody check`` on chain-N up to 10,000 bodies, and the MBD path's set-up before its first step.

For each N a fresh process (so that the peak memory is the case's own) runs

* ``check``: ``twinbody.solvers.dof.analyse("chain-N")`` (scene building, compilation, assembly, the sparse
  Q-less QR of G in scene order): wall time, CPU time and the process's peak resident memory;
* ``check, first joint doubled`` (``--redundant``): the same with the first joint repeated at the
  end, so that G is rank deficient (2 redundant rows) and the nearby state is probed too;
* ``mbd set-up`` (with ``--mbd``): ``tb.simulate("chain-N", t_end=1e-6, output_times=[0, 1e-6])``,
  a run of a few IDA steps whose time is the set-up's (assembly, accelerations, the redundancy
  check, IDA's start), outputs included.

The issue's numbers before this change (the dense SVD, dense projections): ``check chain-1000``
12.7 s and 0.7 GB, ``check chain-2000`` over 60 s and 2.7 GB, ``run chain-2000`` over 60 s before
stepping. Medians over ``--repeats``.

    python benchmarks/bench_dof.py [--sizes 1000 2000 5000 10000] [--redundant 10000] [--mbd 2000]
                                   [--repeats 3] [--out benchmarks/bench_dof.md]
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
import twinbody as tb
from twinbody import dof
kind, n = sys.argv[1], int(sys.argv[2])
w0, c0 = time.perf_counter(), time.process_time()
if kind in ("check", "redundant"):
    scene = tb.load_scene(f"chain-{n}")
    if kind == "redundant":  # the first joint twice: its 2 rows are redundant, the nearby state is probed
        j = scene.joints[0]
        scene.add_revolute("again", j.body1, j.point1, j.body2, j.point2)
    rep = dof.analyse(scene)
    extra = dict(rank=rep.rank, rows=rep.n_rows, redundant=len(rep.redundant_rows))
else:
    res = tb.simulate(f"chain-{n}", t_end=1e-6, output_times=[0.0, 1e-6])
    extra = dict(steps=res.stats["steps"])
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
print(json.dumps(dict(wall=wall, cpu=cpu, rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **extra)))
"""


def measure(kind: str, n: int, repeats: int) -> dict:
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", CHILD, kind, str(n)], capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    med = {k: statistics.median(r[k] for r in runs) for k in ("wall", "cpu", "rss_mb")}
    return dict(runs[0], **med)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000])
    ap.add_argument("--redundant", type=int, nargs="*", default=[10000])
    ap.add_argument("--mbd", type=int, nargs="*", default=[2000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    lines = ["# Set-up at scale: `twinbody check` and the MBD set-up on chain-N", "",
             f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}; "
             f"medians of {args.repeats} fresh processes (`python benchmarks/bench_dof.py`).", "",
             "| what | bodies | constraint rows | wall [s] | CPU [s] | peak memory [MB] | result |",
             "|---|---|---|---|---|---|---|"]
    for n in args.sizes:
        r = measure("check", n, args.repeats)
        lines.append(f"| check | {n} | {r['rows']} | {r['wall']:.3g} | {r['cpu']:.3g} | {r['rss_mb']:.0f} | "
                     f"rank {r['rank']}, {r['redundant']} redundant rows |")
        print(lines[-1], flush=True)
    for n in args.redundant:
        r = measure("redundant", n, args.repeats)
        lines.append(f"| check, first joint doubled | {n} | {r['rows']} | {r['wall']:.3g} | {r['cpu']:.3g} | "
                     f"{r['rss_mb']:.0f} | rank {r['rank']}, {r['redundant']} redundant rows |")
        print(lines[-1], flush=True)
    for n in args.mbd:
        r = measure("mbd", n, args.repeats)
        lines.append(f"| mbd set-up (t_end 1e-6 s) | {n} | {2 * n} | {r['wall']:.3g} | {r['cpu']:.3g} | "
                     f"{r['rss_mb']:.0f} | {r['steps']} IDA steps |")
        print(lines[-1], flush=True)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
