"""What IDA's options change on the spatial robot and the squeezer test set (issue 22 item 2):
steps, residuals, Jacobians, Newton iterations, the error against the oracle and the CPU of the
whole ``tb.simulate`` call (native driver, default linear solver, the outputs of benchmarks/peers.py:
robot every 0.05 s, squeezer test set t0 and t_end; CPU the median of --repeats), per case,
formulation, rtol and setting:

* max order 3 / 4 (IDA's default and maximum: 5);
* the first step at the start and the two restarts at the law jumps: IDA's own (0.5 / |y'|_wrms,
  the default), the estimate of ida_backends.first_step (the order-1 local error at half the
  error test's bound), fixed steps;
* the nonlinear solver's convergence coefficient (IDASetNonlinConvCoef, default 0.33);
* the largest step growth (IDASetEtaMax, default 2: IDA's start doubles the step regardless);
* the Jacobian's reuse (IDASetDeltaCjLSetup, default 0.25: a new Jacobian when cj changed by more).

IDA has no "maximum steps between Jacobians" (CVODE's); its set-up is driven by the change of cj
and by convergence failures, hence the reuse row.

    python benchmarks/ida_options.py [--cases robot squeezer-testset] [--repeats 5] [--rtols 1e-7 1e-9 1e-10]
        [--formulations index1 ggl] [--settings default "initial step 1e-5"] [--first-steps 3e-6 1e-5 5e-5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peers import Case  # noqa: E402  (benchmarks/peers.py: the robot's grid, oracle and error)

from twinbody.solvers import ida_backends  # noqa: E402

SETTINGS = [  # (label, simulate options, native tuning)
    ("default", {}, {}),
    ("first step estimated", {}, {"init_step": "estimate"}),
    ("max order 4", {"max_order": 4}, {}),
    ("max order 3", {"max_order": 3}, {}),
    ("initial step 1e-6", {}, {"init_step": 1e-6}),
    ("initial step 1e-5", {}, {"init_step": 1e-5}),
    ("initial step 1e-4", {}, {"init_step": 1e-4}),
    ("initial step 1e-2", {}, {"init_step": 1e-2}),
    ("initial step 1e-5, nonlinear coefficient 0.1", {}, {"init_step": 1e-5, "nonlin_conv_coef": 0.1}),
    ("nonlinear coefficient 0.1", {}, {"nonlin_conv_coef": 0.1}),
    ("nonlinear coefficient 1.0", {}, {"nonlin_conv_coef": 1.0}),
    ("step growth 4", {}, {"eta_max": 4.0}),
    ("Jacobian reuse dcj 0.5", {}, {"dcj": 0.5}),
    ("Jacobian reuse dcj 0.9", {}, {"dcj": 0.9}),
    ("start-up dcj 0.9", {}, {"startup_dcj": 0.9}),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rtols", nargs="+", type=float, default=[1e-7, 1e-9, 1e-10])
    ap.add_argument("--formulations", nargs="+", default=["index1", "ggl"])
    ap.add_argument("--cases", nargs="+", default=["robot"], choices=["robot", "squeezer-testset"])
    ap.add_argument("--settings", nargs="+", default=None, help="labels of SETTINGS to run (default: all)")
    ap.add_argument("--first-steps", nargs="+", type=float, default=None,
                    help="instead of SETTINGS: IDA's own first step and these fixed ones (the error's scatter)")
    args = ap.parse_args(argv)
    settings = [s for s in SETTINGS if args.settings is None or s[0] in args.settings]
    if args.first_steps:
        settings = [("default", {}, {})] + [(f"initial step {h:g}", {}, {"init_step": h}) for h in args.first_steps]
    print("| case | formulation | rtol | setting | steps | residuals | Jacobians | Newton | error | CPU ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in args.cases:
        case = Case(name)
        for form in args.formulations:
            for rtol in args.rtols:
                for label, opts, tuning in settings:
                    ida_backends.TUNING = dict(tuning)
                    try:
                        r = case.ours(args.repeats, rtol=rtol, formulation=form, energy="off", backend="native",
                                      **opts)
                    finally:
                        ida_backends.TUNING = {}
                    row = f"| {name} | {form} | {rtol:.0e} | {label} |"
                    if "failed" in r:
                        print(f"{row} failed: {r['failed']} | | | | | |", flush=True)
                        continue
                    st = r["stats"]
                    print(f"{row} {st['steps']} | {st['residual_evals']} | {st['jacobian_evals']} "
                          f"| {st.get('ida_newton_iterations', '-')} | {r['error']:.1e} | {1e3 * r['cpu']:.2f} |",
                          flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
