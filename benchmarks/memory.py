"""Peak memory of a long FE run against the number of outputs (guard rails, point 5): the squeezer,
0.5 s at dt = 1e-6 (500,000 steps), with 1,000 and with 100,000 outputs, each in a fresh process
(ru_maxrss). Memory grows with the outputs requested, not with the steps taken.

    python benchmarks/memory.py [--steps-too]   # writes benchmarks/memory.md
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
import numpy as np
import twinbody as tb
n, t_end, dt = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
res = tb.simulate("squeezer", method="fe", dt=dt, t_end=t_end, output_times=np.linspace(0, t_end, n))
print(json.dumps(dict(outputs=len(res.t), steps=res.stats["steps"], wall=time.perf_counter() - t0,
                      rss_before_mb=base / 1024, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def measure(n: int, t_end: float = 0.5, dt: float = 1e-6) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(t_end), str(dt)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    rows = [measure(n) for n in (1000, 100_000)]
    if "--steps-too" in sys.argv:
        rows.append(measure(1000, t_end=2.0))
    lines = ["# Peak memory of FE runs (squeezer, dt = 1e-6)", "",
             "| t_end [s] | steps | outputs | peak RSS [MB] | RSS after import [MB] | wall [s] |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['steps'] * 1e-6:g} | {r['steps']} | {r['outputs']} | {r['peak_mb']:.1f} | "
                     f"{r['rss_before_mb']:.1f} | {r['wall']:.2f} |")
    text = "\n".join(lines) + "\n"
    Path(__file__).with_name("memory.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
