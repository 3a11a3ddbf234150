"""The MBD path's cost per IDA step and per output, native driver against scikit-sundae, in one process.

For each case (scene, formulation GGL, rtol) and each (backend, linear solver):

* per step: (CPU of a full run - CPU of a run to a tenth of its end time) / (difference of their
  steps), both with two outputs: the fixed cost of a run (set-up, consistent start, the Result)
  cancels;
* per output: (CPU with --outputs outputs - CPU with two - the per-step cost times the
  difference of steps) / (difference of outputs): outputs are interpolated, but the first output
  after a restart sets IDA's first step there, so a dense grid can change the steps slightly;
* the native driver's breakdown per step (profile mode, steady clock in C++, the cost of reading
  the clock subtracted): residual, Jacobian, linear solver set-up and solve, outputs, and "own",
  what is left: IDA's own work (predictor, error test, vector operations) and the driver's loop.

CPU is process time; every figure is the median over --repeats runs.

    python benchmarks/native_ida.py [--repeats 5] [--outputs 3000] [--cases squeezer-testset robot chain-20]
    python benchmarks/native_ida.py --per-tolerance robot [--rtols 1e-6 1e-8 1e-10] [--formulations ggl index1]

--per-tolerance SCENE: for each formulation and rtol, IDA's counts (steps, residuals, Jacobians,
Newton iterations, error-test failures) and the profile-mode cost per step of the residual, the
Jacobian, the linear solver's set-up and solve and the rest ("own"), and the CPU of the whole
``tb.simulate`` call, with the scene's default linear solver and outputs every 0.05 s (the
profile's parts: medians over --repeats profiled runs).

    python benchmarks/native_ida.py --scaling [--ns 30 100 300 1000] [--t-end 1]

--scaling: issue 13's chain-N target with the sparse solver: chain-N (GGL, rtol 1e-6, our sparse
LU) over --t-end s for each N, CPU per simulated second, steps, Jacobians, CPU per step, and the
least-squares exponents of CPU per simulated second, CPU per step and steps against nq (3 N
coordinates); one run each (the CPU is seconds, not microseconds).
"""
from __future__ import annotations

import argparse
import statistics
import time

import twinbody as tb
from twinbody.solvers import ida_backends

CASES = {  # scene: (t_end, rtol)
    "squeezer-testset": (0.03, 1e-8),
    "squeezer": (0.5, 1e-6),
    "robot": (2.0, 1e-8),
    "chain-20": (1.0, 1e-6),
    "chain-100": (1.0, 1e-6),
}
CONFIGS = [("sksundae", "sundials-dense"), ("native", "sundials-dense"), ("native", "eigen-dense"),
           ("sksundae", "superlumt"), ("native", "superlumt"), ("native", "eigen-sparse")]


def cpu_of(scene, backend, ls, t_end, rtol, outputs):
    res = tb.simulate(scene, t_end=t_end, rtol=rtol, backend=backend, linear_solver=ls,
                      output_times=None if outputs is None else [t_end * k / (outputs - 1) for k in range(outputs)],
                      energy="off")
    return res.stats["cpu_time"], res.stats["steps"], res


def measure(scene, backend, ls, repeats, n_out):
    t_end, rtol = CASES[scene]
    per_step, per_out, steps = [], [], None
    for _ in range(repeats):
        c_full, s_full, _ = cpu_of(scene, backend, ls, t_end, rtol, 2)
        c_short, s_short, _ = cpu_of(scene, backend, ls, t_end / 10, rtol, 2)
        c_dense, s_dense, _ = cpu_of(scene, backend, ls, t_end, rtol, n_out)
        ps = (c_full - c_short) / (s_full - s_short)
        per_step.append(ps)
        per_out.append((c_dense - c_full - ps * (s_dense - s_full)) / (n_out - 2))
        steps = s_full
    return steps, statistics.median(per_step), statistics.median(per_out)


def breakdown(scene, ls, repeats, n_out):
    t_end, rtol = CASES[scene]
    ida_backends.PROFILE = True
    try:
        rows = []
        for _ in range(repeats):
            _, steps, res = cpu_of(scene, "native", ls, t_end, rtol, n_out)
            p = res.stats["ida_profile"]
            reads = 2 * (p["residual_calls"] + p["jacobian_calls"] + p["setup_calls"] + p["solve_calls"]
                         + p["output_calls"])
            parts = {k: p[k] for k in ("residual", "jacobian", "setup", "solve", "outputs")}
            parts["own"] = p["total"] - sum(parts.values()) - reads * p["clock_read"]
            rows.append({k: v / steps for k, v in parts.items()})
        return {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    finally:
        ida_backends.PROFILE = False


def per_tolerance(scene, rtols, formulations, repeats, linear_solver="auto"):
    sc = tb.load_scene(scene)
    t_end = sc.t_end
    times = [0.05 * k for k in range(int(round(t_end / 0.05)) + 1)]
    print(f"{scene}: IDA's counts and the cost per step (profile mode, us; CPU: whole simulate call, median of "
          f"{repeats}, ms)")
    print(f"{'formulation':11s} {'rtol':>7s} {'steps':>6s} {'res':>6s} {'Jac':>5s} {'Newton':>6s} {'ETF':>4s} "
          f"{'res/st':>7s} {'Jac/st':>7s} {'LSset/st':>8s} {'LSsol/st':>8s} {'own/st':>7s} {'us/Jac':>7s} {'CPU':>7s}")
    for form in formulations:
        for rtol in rtols:
            cpu = []
            for _ in range(repeats):
                c0 = time.process_time()
                tb.simulate(sc, rtol=rtol, formulation=form, output_times=times, energy="off",
                            linear_solver=linear_solver)
                cpu.append(time.process_time() - c0)
            parts = []  # per profiled run: residual, Jacobian, set-up, solve, own (s), then s per Jacobian
            ida_backends.PROFILE = True
            try:
                for _ in range(repeats):
                    res = tb.simulate(sc, rtol=rtol, formulation=form, output_times=times, energy="off",
                                      linear_solver=linear_solver)
                    p = res.stats["ida_profile"]
                    reads = 2 * (p["residual_calls"] + p["jacobian_calls"] + p["setup_calls"] + p["solve_calls"]
                                 + p["output_calls"])
                    own = p["total"] - sum(p[k] for k in ("residual", "jacobian", "setup", "solve", "outputs")) \
                        - reads * p["clock_read"]
                    parts.append([p["residual"], p["jacobian"], p["setup"], p["solve"], own,
                                  p["jacobian"] / max(1, p["jacobian_calls"])])
            finally:
                ida_backends.PROFILE = False
            st = res.stats
            n = st["steps"]
            med = [statistics.median(r[i] for r in parts) for i in range(6)]
            print(f"{form:11s} {rtol:7.0e} {n:6d} {st['residual_evals']:6d} {st['jacobian_evals']:5d} "
                  f"{st.get('ida_newton_iterations', '-')!s:>6s} {st.get('ida_error_test_fails', '-')!s:>4s} "
                  + " ".join(f"{1e6 * x / n:{w}.2f}" for x, w in zip(med[:5], (7, 7, 8, 8, 7)))
                  + f" {1e6 * med[5]:7.1f} {1e3 * statistics.median(cpu):7.2f}", flush=True)


def scaling(ns, t_end: float) -> None:
    import math

    import numpy as np

    print(f"chain-N, GGL rtol 1e-6, linear_solver='sparse', {t_end:g} s; CPU per simulated second [s]")
    print(f"{'N':>5s} {'nq':>5s} {'CPU/s':>8s} {'steps':>6s} {'Jacobians':>9s} {'us/step':>9s}  linear solver")
    rows = []
    for n in ns:
        scene = tb.load_scene(f"chain-{n}")
        tb.simulate(scene, rtol=1e-6, t_end=1e-4, linear_solver="sparse")  # compiled, the start memoized
        c0 = time.process_time()
        r = tb.simulate(scene, rtol=1e-6, t_end=t_end, linear_solver="sparse")
        cpu = time.process_time() - c0
        st = r.stats
        rows.append((3 * n, cpu / t_end, st["steps"]))
        print(f"{n:5d} {3 * n:5d} {cpu / t_end:8.4g} {st['steps']:6d} {st['jacobian_evals']:9d} "
              f"{1e6 * cpu / st['steps']:9.1f}  {r.meta['linear_solver_impl']}", flush=True)
    lq = [math.log(x[0]) for x in rows]
    fit = {k: float(np.polyfit(lq, [math.log(f(x)) for x in rows], 1)[0])
           for k, f in (("CPU/s", lambda x: x[1]), ("CPU/step", lambda x: x[1] / x[2]), ("steps", lambda x: x[2]))}
    print("least squares over N = " + ", ".join(map(str, ns)) + ": "
          + ", ".join(f"{k} ~ nq^{v:.2f}" for k, v in fit.items()) + " (target: CPU/s no faster than nq^1.2)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-tolerance", dest="per_tolerance", default=None, metavar="SCENE")
    ap.add_argument("--rtols", nargs="+", type=float, default=[1e-4, 1e-6, 1e-8, 1e-10])
    ap.add_argument("--formulations", nargs="+", default=["ggl", "index1"])
    ap.add_argument("--linear-solver", dest="linear_solver", default="auto")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--outputs", type=int, default=3000)
    ap.add_argument("--cases", nargs="+", default=["squeezer-testset", "robot", "chain-20"], choices=sorted(CASES))
    ap.add_argument("--scaling", action="store_true", help="chain-N with the sparse solver (issue 13's target)")
    ap.add_argument("--ns", nargs="+", type=int, default=[30, 100, 300, 1000])
    ap.add_argument("--t-end", dest="t_end", type=float, default=1.0)
    args = ap.parse_args(argv)
    tb.simulate("pendulum", t_end=0.01)  # imports, library loading
    if args.scaling:
        scaling(args.ns, args.t_end)
        return
    if args.per_tolerance:
        per_tolerance(args.per_tolerance, args.rtols, args.formulations, args.repeats, args.linear_solver)
        return
    print(f"CPU per IDA step and per output (median of {args.repeats}); us")
    print(f"{'case':34s} {'backend':9s} {'linear solver':15s} {'steps':>6s} {'us/step':>8s} {'us/output':>9s}")
    for scene in args.cases:
        t_end, rtol = CASES[scene]
        label = f"{scene} GGL rtol {rtol:g}"
        for backend, ls in CONFIGS:
            if scene.startswith("chain-100") and "dense" in ls:
                continue
            steps, ps, po = measure(scene, backend, ls, args.repeats, args.outputs)
            print(f"{label:34s} {backend:9s} {ls:15s} {steps:6d} {1e6 * ps:8.2f} {1e6 * po:9.2f}", flush=True)
    print("\nnative driver, per step (profile mode, wall clock; us): where the time goes")
    print(f"{'case':34s} {'linear solver':15s} {'residual':>8s} {'Jacobian':>8s} {'LS setup':>8s} {'LS solve':>8s} "
          f"{'outputs':>8s} {'own':>8s}")
    for scene in args.cases:
        t_end, rtol = CASES[scene]
        for _, ls in CONFIGS[1:3] + CONFIGS[4:]:
            if scene.startswith("chain-100") and "dense" in ls:
                continue
            b = breakdown(scene, ls, args.repeats, args.outputs)
            print(f"{scene + ' GGL rtol ' + format(rtol, 'g'):34s} {ls:15s} " +
                  " ".join(f"{1e6 * b[k]:8.2f}" for k in ("residual", "jacobian", "setup", "solve", "outputs", "own")),
                  flush=True)


if __name__ == "__main__":
    main()
