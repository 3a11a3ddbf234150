"""The spatial robot (benchmark 2), 2 s: CPU time (median of --repeats) and the largest error in
Z1, GA1, Y2 over the run (201 output times; the FE path's at the nearest step times, compared with
the oracle at those times) against the minimal-coordinate oracle (tests/oracles/robot.py, scipy
DOP853 at rtol 1e-12), for the MBD path at rtol 1e-4 .. 1e-10 and the FE path at dt = 3.75e-5 and
smaller.

    python benchmarks/bench_robot.py [--repeats 5] [--out table.md]
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import twinbody as tb  # noqa: E402
from oracles import robot  # noqa: E402

TIMES = np.linspace(0.0, 2.0, 201)


def coordinates(res):
    base, arm = res.joint("base"), res.joint("arm")
    return np.column_stack([base.coordinates[:, 0], base.coordinates[:, 1], arm.coordinates[:, 0]])


def run(reference, repeats, **opts):
    cpu, res = [], None
    for _ in range(repeats):
        try:
            res = tb.simulate("robot", output_times=TIMES, **opts)
        except (tb.SolverError, NotImplementedError) as e:
            return dict(error=str(e).splitlines()[0][:80])
        cpu.append(res.stats["cpu_time"])
    # the FE path reports its outputs at the nearest step times (up to dt/2 from TIMES: 1.9e-5 s,
    # 2.7e-5 m in Z1 at dt = 3.75e-5): the oracle at the times the Result holds
    if not np.allclose(res.t, TIMES, rtol=0, atol=1e-12):
        reference = robot.solve(res.t).q[:, :3]
    err = float(np.max(np.abs(coordinates(res) - reference)))
    return dict(cpu_ms=1e3 * statistics.median(cpu), spread_ms=1e3 * (max(cpu) - min(cpu)), err=err,
                steps=res.stats.get("steps"), jac=res.stats.get("jacobian_evals", "-"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rtols", nargs="+", type=float, default=[1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10])
    ap.add_argument("--dts", nargs="+", type=float, default=[3.75e-5, 1.875e-5, 9.375e-6])
    ap.add_argument("--formulations", nargs="+", default=["ggl", "index1"])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    ref = robot.solve(TIMES).q[:, :3]
    lines = [f"machine: {platform.processor() or platform.machine()}, twinbody {tb.__version__}", "",
             "| path | setting | CPU ms (median) | spread ms | max error Z1, GA1, Y2 | steps | Jacobians |",
             "|---|---|---|---|---|---|---|"]
    for form in args.formulations:
        for rtol in args.rtols:
            r = run(ref, args.repeats, method="mbd", rtol=rtol, formulation=form)
            lines.append(f"| mbd {form} | rtol {rtol:g} | " + (
                f"failed: {r['error']} |" if "error" in r else
                f"{r['cpu_ms']:.1f} | {r['spread_ms']:.1f} | {r['err']:.1e} | {r['steps']} | {r['jac']} |"))
            print(lines[-1], flush=True)
    for dt in args.dts:
        r = run(ref, args.repeats, method="fe", dt=dt)
        lines.append(f"| fe | dt {dt:g} | " + (
            f"failed: {r['error']} |" if "error" in r else
            f"{r['cpu_ms']:.1f} | {r['spread_ms']:.1f} | {r['err']:.1e} | {r['steps']} | - |"))
        print(lines[-1], flush=True)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
