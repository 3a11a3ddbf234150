"""The C++ cost of an FE output row: ``ExplicitSystem.run`` over one-step rows (advance one step,
record the row, check it) against ``advance`` over the same steps, per row, thread CPU time,
median over --repeats pairs (the scene's own penalties from dt, the blow-up checks out of the way).

    python benchmarks/fe_rows.py [--rows 2000] [--repeats 15] [--scenes squeezer robot]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import twinbody as tb
from twinbody.solvers import explicit

DT = {"squeezer": 4e-6, "squeezer-testset": 4e-6, "robot": 3.75e-5, "pendulum": 1e-3, "bricard": 5e-5,
      "four-bar-chain": 1e-4, "chain-100": 1e-5}


def row_cost(name: str, rows: int, repeats: int) -> tuple[float, float]:
    """(us per row, us per step) of scene ``name``."""
    S = explicit._Setup(tb.load_scene(name), dt=DT[name], kp=None, damping_ratio=explicit.DEFAULT_DAMPING_RATIO,
                        safety=explicit.DEFAULT_SAFETY, smoothing=None, equilibrium_start=False)
    explicit.configure(S, max_separation=1e300, energy_growth=1e300, max_angle=1e300, max_dissipation=None,
                       follow_masses=None, generic=False)
    sys = S.sys
    B = {k: np.zeros((rows,) + shape) for k, shape in explicit.row_buffers(sys, len(S.cs.joint_names)).items()}
    out = explicit.rows_at(B, 0)
    ones = np.ones(rows, dtype=np.int64)
    per_row, per_step = [], []
    for _ in range(repeats):
        sys.reset(S.t0, S.q0, S.v0, S.plan.dt)
        c0 = time.thread_time()
        sys.advance(rows)
        ta = time.thread_time() - c0
        sys.reset(S.t0, S.q0, S.v0, S.plan.dt)
        c0 = time.thread_time()
        done = sys.run(ones, *out)
        tr = time.thread_time() - c0
        assert done == rows and sys.status == 0
        per_row.append((tr - ta) / rows)
        per_step.append(ta / rows)
    return 1e6 * statistics.median(per_row), 1e6 * statistics.median(per_step)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--scenes", nargs="+", default=["squeezer", "robot"])
    args = ap.parse_args(argv)
    print("| scene | row [us] | step [us] |\n|---|---|---|")
    for name in args.scenes:
        r, s = row_cost(name, args.rows, args.repeats)
        print(f"| {name} | {r:.3f} | {s:.3f} |", flush=True)


if __name__ == "__main__":
    main()
