"""Peak memory of long runs against the number of outputs, each run in a fresh process (ru_maxrss):

* in memory (keep="memory", the default): the FE squeezer over 0.5 s at dt = 1e-6 (500,000 steps)
  with 1,000 and 100,000 outputs: memory grows with the outputs requested, not with the steps;
* streamed to a file, the Result reading from it (``output="run.h5", keep="file"``): 10 million
  outputs on both paths (an output every step of the FE run; the MBD run interpolates them), with
  the file's size. Memory then holds one chunk of outputs, whatever the run's length.

    python benchmarks/memory.py [--outputs 10000000] [--scenes pendulum squeezer] [--methods fe mbd]
                                [--quick] [--dir /tmp]  # writes benchmarks/memory.md
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, resource, sys, time
import numpy as np
import twinbody as tb
scene, method, n, t_end, dt, keep, path = sys.argv[1:8]
n, t_end, dt = int(n), float(t_end), float(dt)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0, c0 = time.perf_counter(), time.process_time()
opts = dict(dt=dt) if method == "fe" else dict(rtol=1e-6)
sc = tb.load_scene(scene)
sc.output_interval = t_end / (n - 1)  # a uniform grid of n outputs, made as the run goes
kw = dict(output=path, keep=keep) if keep == "file" else {}
res = tb.simulate(sc, method=method, t_end=t_end, **opts, **kw)
out = dict(scene=scene, method=method, keep=keep, outputs=len(res), steps=res.stats.get("steps"),
           wall=time.perf_counter() - t0, cpu=time.process_time() - c0, rss_before_mb=base / 1024,
           peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           file_mb=os.path.getsize(path) / 1e6 if keep == "file" else None,
           last_t=float(res.t[len(res) - 1]), status=res.meta["status"])
res.close()
print(json.dumps(out))
"""

# per scene: FE step (s)
DT = {"pendulum": 1e-4, "squeezer": 1e-6, "robot": 3.75e-5}


def measure(scene: str, method: str, n: int, t_end: float, dt: float, keep: str, folder: Path) -> dict:
    path = folder / f"{scene}-{method}-{n}.h5"
    try:
        p = subprocess.run([sys.executable, "-c", CHILD, scene, method, str(n), str(t_end), str(dt), keep, str(path)],
                           capture_output=True, text=True)
        if p.returncode:
            raise SystemExit(f"{scene} {method} {n} outputs failed:\n{p.stderr}")
        out = p.stdout
    finally:
        if path.exists():
            path.unlink()
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--outputs", type=int, default=10_000_000, help="outputs of the streamed runs")
    ap.add_argument("--scenes", nargs="+", default=["pendulum", "squeezer"], help="scenes of the streamed runs")
    ap.add_argument("--methods", nargs="+", default=["fe", "mbd"], help="paths of the streamed runs")
    ap.add_argument("--quick", action="store_true", help="skip the in-memory runs")
    ap.add_argument("--dir", type=Path, default=None, help="where the files go (default: a temporary folder)")
    args = ap.parse_args(argv)
    folder = args.dir or Path(tempfile.mkdtemp(prefix="twinbody-memory-"))
    rows = []
    if not args.quick:
        for n in (1001, 100_001):
            rows.append(measure("squeezer", "fe", n, 0.5, 1e-6, "memory", folder))
            print(rows[-1], flush=True)
    for scene in args.scenes:
        dt = DT.get(scene, 1e-5)
        for method in args.methods:
            t_end = dt * (args.outputs - 1)  # FE: an output every step
            rows.append(measure(scene, method, args.outputs, t_end, dt, "file", folder))
            print(rows[-1], flush=True)
    write_table(rows)


def write_table(rows: list[dict]) -> None:
    """benchmarks/memory.md: one line per measured run."""
    lines = ["# Peak memory of long runs (fresh process each, ru_maxrss)", "",
             f"{os.cpu_count()} cores; `python benchmarks/memory.py`. Wall times on a machine shared with other work (the "
             "CPU column is the process's own); the file: what `output=` wrote.", "",
             "| scene | path | keep | outputs | steps | t_end [s] | peak RSS [MB] | RSS after import [MB] | file [MB] | "
             "wall [s] | CPU [s] |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['method']} | {r['keep']} | {r['outputs']:,} | {r['steps'] or '-'} | "
                     f"{r['last_t']:g} | {r['peak_mb']:.1f} | {r['rss_before_mb']:.1f} | "
                     f"{'-' if r['file_mb'] is None else format(r['file_mb'], '.0f')} | {r['wall']:.1f} | "
                     f"{r['cpu']:.1f} |")
    text = "\n".join(lines) + "\n"
    Path(__file__).with_name("memory.md").write_text(text)
    print(text)

if __name__ == "__main__":
    main()
