"""FE-path speed (issue: the FE path): CPU time per step and per run, squeezer and chains.

* squeezer, 0.5 s at dt = 4e-6 (125,000 steps) and 1e-6 (500,000 steps): the whole
  ``tb.simulate(..., method="fe")`` call (process CPU time: scene compilation, penalty planning with
  the critical-step eigenproblem, the stepping with 500 outputs, the Result), the stepping alone
  (thread CPU time of the C++ loop calls, stats["cpu_time_stepping"]) and the bare loop
  (``ExplicitSystem.advance(n)``: no outputs) per step; crank-angle error against the MBD path
  (rtol 1e-9) for reference;
* chains of N = 10, 100, 1000 links (twinbody.scenes.builders.chain_scene, dt = 1e-5): the bare
  loop per step and per body-step, to show the linear growth.

Medians over --repeats runs (at least 5). BLAS helper threads are switched off so that process CPU
time measures this thread's work.

    python benchmarks/bench_fe.py [--repeats 5] [--out table.md]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import twinbody as tb  # noqa: E402
from twinbody.scenes.builders import chain_scene  # noqa: E402
from twinbody.solvers import explicit  # noqa: E402


def bare_loop(scene, dt, steps, repeats):
    """Median thread CPU time per step of ExplicitSystem.advance(steps), from t0 each time."""
    S = explicit._Setup(scene, dt=dt, kp=None, damping_ratio=explicit.DEFAULT_DAMPING_RATIO,
                        safety=explicit.DEFAULT_SAFETY, smoothing=None, equilibrium_start=False)
    p, sys = S.plan, S.sys
    # the penalties and limits a run sets (explicit.configure), the blow-up checks out of the way
    explicit.configure(S, max_separation=1e300, energy_growth=1e300, max_angle=1e300, max_dissipation=None,
                       follow_masses=None, generic=False)
    per = []
    for _ in range(repeats):
        sys.reset(S.t0, S.q0, S.v0, p.dt)
        c0 = time.thread_time()
        done = sys.advance(steps)
        per.append((time.thread_time() - c0) / done)
        assert done == steps and sys.status == 0
    return statistics.median(per), p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--chains", nargs="+", type=int, default=[10, 100, 1000])
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown)")
    args = ap.parse_args(argv)
    reps = max(5, args.repeats)
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    lines = [f"machine: {cpu}, {os.cpu_count()} cores, python {platform.python_version()}, twinbody {tb.__version__}",
             f"medians over {reps} runs", "",
             "## squeezer, 0.5 s (7 bodies, 10 joints, 1 spring, 1 torque)", "",
             "| dt [s] | steps | whole run CPU [ms] | stepping CPU [ms] | us/step (run) | us/step (bare loop) "
             "| K1 angle error vs MBD [rad] |",
             "|---|---|---|---|---|---|---|"]
    scene = tb.load_scene("squeezer")
    ts = np.linspace(0, 0.5, 501)
    mbd = tb.simulate(scene, method="mbd", rtol=1e-9, output_times=ts)
    for dt in (4e-6, 1e-6):
        whole, step, res = [], [], None
        for _ in range(reps):
            c0 = time.process_time()
            res = tb.simulate(scene, method="fe", dt=dt, output_times=ts)
            whole.append(time.process_time() - c0)
            step.append(res.stats["cpu_time_stepping"])
        n = res.stats["steps"]
        bare, _ = bare_loop(scene, dt, n, reps)
        err = float(np.max(np.abs(res.body("K1").angle - mbd.body("K1").angle)))
        lines.append(f"| {dt:g} | {n} | {1e3 * statistics.median(whole):.1f} | {1e3 * statistics.median(step):.1f} | "
                     f"{1e6 * statistics.median(step) / n:.3f} | {1e6 * bare:.3f} | {err:.3g} |")
    lines += ["", "## chains (N rods, N revolute joints, gravity; dt = 1e-5, kp from dt)", "",
              "| N | steps timed | us/step | ns per body-step | critical dt [s] (method) |", "|---|---|---|---|---|"]
    for n in args.chains:
        steps = max(2000, 2_000_000 // n)
        bare, p = bare_loop(chain_scene(n), 1e-5, steps, reps)
        lines.append(f"| {n} | {steps} | {1e6 * bare:.3f} | {1e9 * bare / n:.1f} | {p.critical_dt:.4g} ({p.method}) |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
