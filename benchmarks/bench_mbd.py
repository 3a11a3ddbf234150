"""MBD-path speed against error on the squeezer scenes (issue: the MBD path).

For `squeezer-testset` (0.03 s) and `squeezer` (0.5 s): CPU time (median of --repeats runs), steps,
residual and Jacobian evaluations and the crank-angle error against the minimal-coordinate oracle
(tests/oracles/andrews.py, scipy at rtol 1e-12) at rtol 1e-4 .. 1e-10, for each formulation, with
the dense and the sparse linear solver. CPU time is process time of the solve alone.

    python benchmarks/bench_mbd.py [--repeats 5] [--scenes squeezer-testset squeezer] [--out table.md]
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
from oracles import andrews  # noqa: E402

TIMES = {"squeezer-testset": [0.005, 0.01, 0.015, 0.03], "squeezer": [0.005, 0.01, 0.015] + list(np.linspace(0.05, 0.5, 10))}
SWITCH = {"squeezer-testset": None, "squeezer": 0.1}


def run(scene, times, reference, repeats, **opts):
    cpu, res = [], None
    for _ in range(repeats):
        try:
            res = tb.simulate(scene, method="mbd", output_times=times, **opts)
        except tb.SolverError as e:
            return dict(error=str(e).split(".")[0])
        cpu.append(res.stats["cpu_time"])
    beta = res.body("K1").angle[1:]
    err = float(np.max(np.abs(beta - reference)))
    st = res.stats
    return dict(cpu_ms=1e3 * statistics.median(cpu), spread_ms=1e3 * (max(cpu) - min(cpu)), err=err,
                steps=st["steps"], fails=st["failed_steps"], res=st["residual_evals"], jac=st["jacobian_evals"],
                viol=float(res.constraint_violation.max()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scenes", nargs="+", default=["squeezer-testset", "squeezer"])
    ap.add_argument("--rtols", nargs="+", type=float, default=[1e-4, 1e-6, 1e-8, 1e-10])
    ap.add_argument("--formulations", nargs="+", default=["ggl", "index1", "index3"])
    ap.add_argument("--solvers", nargs="+", default=["dense", "sparse"])
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown)")
    args = ap.parse_args(argv)
    lines = [f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
             f"twinbody {tb.__version__}", ""]
    for name in args.scenes:
        scene = tb.load_scene(name)
        times = TIMES[name]
        ref = andrews.solve(times, switch_off=SWITCH[name]).phi[:, 0]
        lines += [f"## {name} (t_end {scene.t_end} s), crank-angle error = max over {len(times)} output times",
                  "", "| formulation | solver | rtol | CPU ms (median) | spread ms | error rad | steps | failed | "
                  "residuals | Jacobians | max |C| m |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for form in args.formulations:
            for solver in args.solvers:
                for rtol in args.rtols:
                    r = run(scene, times, ref, args.repeats, rtol=rtol, formulation=form, linear_solver=solver)
                    if "error" in r:
                        row = f"| {form} | {solver} | {rtol:g} | failed: {r['error']} |"
                    else:
                        row = (f"| {form} | {solver} | {rtol:g} | {r['cpu_ms']:.1f} | {r['spread_ms']:.1f} | "
                               f"{r['err']:.2e} | {r['steps']} | {r['fails']} | {r['res']} | {r['jac']} | "
                               f"{r['viol']:.1e} |")
                    print(row, flush=True)
                    lines.append(row)
        lines.append("")
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
