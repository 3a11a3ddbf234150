"""What IDA's error test can cover on the index-3 formulation (issue: the MBD path at native speed, item 4).

The index-3 velocities and multipliers are index-2 and index-3 variables. For each way of
treating them in IDA's error test (native driver, twinbody.solvers.ida.INDEX3_ERROR_TEST):

* off:        velocities and multipliers with an absolute tolerance of 1e10 (out of the error test
              and, through the weights, of the Newton convergence test): the default;
* velocities: velocities in the error test at their tolerance, multipliers suppressed (IDASetId +
              suppress-alg);
* suppress:   velocities and multipliers suppressed exactly (suppress-alg), weights as tolerances;

it prints steps, CPU, the test set's angle and angular-velocity errors against the
minimal-coordinate oracle (tests/oracles/andrews.py) and the 0.5 s squeezer's energy-balance
drift, next to GGL.

    python benchmarks/index3_error_test.py
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import twinbody as tb  # noqa: E402
from twinbody.solvers import ida  # noqa: E402
from oracles import andrews  # noqa: E402

BODIES = ["K1", "K2", "K3", "K4", "K5", "K6", "K7"]


def main():
    warnings.simplefilter("ignore")
    times = [k / 10000 for k in range(301)]
    o = andrews.solve(times)
    print(f"{'scene':18s} {'rtol':>6s} {'form':7s} {'error test':11s} {'steps':>6s} {'cpu ms':>7s} {'angle err':>10s} "
          f"{'omega err':>10s} {'energy':>9s}")
    for rtol in (1e-6, 1e-8):
        for form, mode in (("ggl", "off"), ("index3", "off"), ("index3", "velocities"), ("index3", "suppress")):
            ida.INDEX3_ERROR_TEST = mode
            for scene in ("squeezer-testset", "squeezer"):
                row = f"{scene:18s} {rtol:6.0e} {form:7s} {mode:11s}"
                try:
                    r = tb.simulate(scene, rtol=rtol, formulation=form, energy="warn",
                                    output_times=times if scene == "squeezer-testset" else None)
                except tb.SolverError as e:
                    print(row, "fails:", str(e).split(" with formulation")[0])
                    continue
                err = ""
                if scene == "squeezer-testset":
                    phi = np.column_stack([r.body(b).angle for b in BODIES])
                    w = np.column_stack([r.body(b).angular_velocity for b in BODIES])
                    err = (f"{np.max(np.abs(phi - o.phi)) / np.max(np.abs(o.phi)):10.2e} "
                           f"{np.max(np.abs(w - o.omega)) / np.max(np.abs(o.omega)):10.2e}")
                else:
                    err = f"{'':10s} {'':10s}"
                print(f"{row} {r.stats['steps']:6d} {1e3 * r.stats['cpu_time']:7.1f} {err} "
                      f"{r.stats['energy_balance_error']:9.2e}", flush=True)
    ida.INDEX3_ERROR_TEST = "off"


if __name__ == "__main__":
    main()
