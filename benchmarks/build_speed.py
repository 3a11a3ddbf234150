"""What the portable build costs against a build tuned for this CPU: the hot kernels of both paths.

Kernels (thread CPU time, medians over --repeats):
* FE bare loop (``ExplicitSystem.advance``, no outputs), us per step: the squeezer at dt = 4e-6 and
  the spatial robot at dt = 3.75e-5 (kp planned from dt);
* MBD: one residual and one Jacobian call of the GGL DAE (``DaeSystem.residual`` / ``jacobian``),
  us per call, for the squeezer (planar) and the robot (spatial), and the robot's index-1 Jacobian.

    python benchmarks/build_speed.py                       # the installed core
    python benchmarks/build_speed.py --vs OTHER/bin/python  # and another environment's core, in turn

With --vs the two interpreters run alternately (A B A B ...), each run printing its medians; the
table gives the median over runs and the ratio A/B per kernel. Build the other environment with,
for example, ``pip install . --config-settings=cmake.define.TWINBODY_NATIVE=ON``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

KERNELS = ("squeezer FE us/step", "robot FE us/step", "squeezer MBD residual us", "squeezer MBD Jacobian us",
           "robot MBD residual us", "robot MBD Jacobian us", "robot MBD index-1 Jacobian us")


def _fe_loop(name: str, dt: float, steps: int, repeats: int) -> float:
    """us per step of the FE bare loop (bench_fe.bare_loop: thread CPU time, median)."""
    import twinbody as tb
    from bench_fe import bare_loop  # (benchmarks/ is on sys.path: this file runs as a script)

    return 1e6 * bare_loop(tb.load_scene(name), dt, steps, repeats)[0]


def _dae_calls(name: str, calls: int, repeats: int, formulation: str = "ggl") -> tuple[float, float]:
    import numpy as np

    import twinbody as tb
    from twinbody import _core
    from twinbody.model import FORMULATIONS, compile_scene

    cs = compile_scene(tb.load_scene(name))
    dae = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0)
    rng = np.random.default_rng(0)
    L = dae.layout
    y, yp = rng.normal(size=dae.n), rng.normal(size=dae.n)
    y[L["iq"]:L["iq"] + dae.nq] = cs.q0
    res, J = np.zeros(dae.n), np.zeros((dae.n, dae.n))
    out = []
    for fn in (lambda: dae.residual(0.01, y, yp, res), lambda: dae.jacobian(0.01, y, yp, 1e3, J)):
        per = []
        for _ in range(repeats):
            c0 = time.thread_time()
            for _ in range(calls):
                fn()
            per.append((time.thread_time() - c0) / calls)
        out.append(1e6 * statistics.median(per))
    return out[0], out[1]


def measure(repeats: int) -> dict:
    from twinbody import _core

    r = {"build": dict(_core.build_info)}
    r[KERNELS[0]] = _fe_loop("squeezer", 4e-6, 100_000, repeats)
    r[KERNELS[1]] = _fe_loop("robot", 3.75e-5, 20_000, repeats)
    r[KERNELS[2]], r[KERNELS[3]] = _dae_calls("squeezer", 20_000, repeats)
    r[KERNELS[4]], r[KERNELS[5]] = _dae_calls("robot", 5_000, repeats)
    r[KERNELS[6]] = _dae_calls("robot", 5_000, repeats, "index1")[1]
    return r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats inside one run (median)")
    ap.add_argument("--runs", type=int, default=5, help="runs of each interpreter with --vs")
    ap.add_argument("--vs", default=None, help="another environment's python: run both in turn")
    ap.add_argument("--json", action="store_true", help="print one JSON line (used by --vs)")
    args = ap.parse_args(argv)
    if args.json or not args.vs:
        r = measure(args.repeats)
        print(json.dumps(r) if args.json else "\n".join(f"{k}: {v}" for k, v in r.items()))
        return
    runs = {"A": [], "B": []}
    for _ in range(args.runs):
        for tag, py in (("A", sys.executable), ("B", args.vs)):
            out = subprocess.run([py, __file__, "--json", "--repeats", str(args.repeats)], check=True,
                                 capture_output=True, text=True).stdout
            runs[tag].append(json.loads(out.strip().splitlines()[-1]))
    a, b = runs["A"][0]["build"], runs["B"][0]["build"]
    print(f"A: {a}\nB: {b}\nmedians over {args.runs} runs of each, alternating\n")
    print("| kernel | A | B | A/B (median of pairs) |\n|---|---|---|---|")
    for k in KERNELS:
        va, vb = [r[k] for r in runs["A"]], [r[k] for r in runs["B"]]
        ratio = statistics.median(x / y for x, y in zip(va, vb))
        print(f"| {k} | {statistics.median(va):.3f} | {statistics.median(vb):.3f} | {ratio:.2f} |")


if __name__ == "__main__":
    main()
