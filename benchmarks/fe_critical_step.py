"""How tight the FE critical step is: the largest stable step found by bisection over the planner's.

    python benchmarks/fe_critical_step.py [CASES]   # default 60; writes benchmarks/fe_critical_step.md

The cases are the property test's (tests/test_fuzz.py::test_fe_critical_step_holds_on_random_damped_chains,
drawn by hypothesis from test_fe_critical.CASES with a fixed seed): random planar and spatial chains with
spring-dampers and penalty joints given kp. For each case, bisection on dt / reported critical step in
[0.95, 4]: stable = a run of 1e5 steps with allow_unstable that the instability checks do not stop,
to 0.5 %. The table splits the cases by what limits the step (element kind, stiffness or damping) and
gives the ratio of the undamped-penalty critical step (the same model with damping_ratio 0) as the
explanation of ratios above 1 where penalty damping limits: eq. 6 damps along the deflection only,
and a joint closed to rounding (as in these unloaded chains) below the direction floor not at all."""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, settings

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import twinbody as tb  # noqa: E402
from twinbody.solvers import explicit  # noqa: E402
from test_fe_critical import CASES, STEPS, damped_chain, run  # noqa: E402


def stable(case, dt) -> bool:
    try:
        run(case, dt, STEPS, allow_unstable=True)
        return True
    except tb.SolverError:
        return False


def largest_stable(case, crit, lo=0.95, hi=4.0, rel=5e-3) -> float:
    if not stable(case, lo * crit):
        return float("nan")  # the property test would fail: reported as such
    if stable(case, hi * crit):
        return hi
    while hi / lo > 1 + rel:
        mid = (lo * hi) ** 0.5
        lo, hi = (mid, hi) if stable(case, mid * crit) else (lo, mid)
    return lo


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    rows = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(CASES)
    def collect(case):
        s = damped_chain(case)
        kp = 10.0 ** case["log_kp"]
        p = explicit.plan(s, kp=kp, damping_ratio=case["zeta"])
        p0 = explicit.plan(s, kp=kp, damping_ratio=0.0)
        t = time.perf_counter()
        ratio = largest_stable(case, p.critical_dt)
        kind = p.limiting.split()[0]
        rows.append(dict(dim=case["dim"], links=len(case["links"]), crit=p.critical_dt, kind=kind,
                         by=p.limited_by, zeta=case["zeta"], ratio=ratio, undamped=p0.critical_dt / p.critical_dt,
                         sec=time.perf_counter() - t))

    t0 = time.perf_counter()
    collect()
    wall = time.perf_counter() - t0
    out = [f"# FE critical step: largest stable step over the reported one ({len(rows)} cases)", "",
           f"`python benchmarks/fe_critical_step.py {n}`: {wall:.0f} s wall. Cases of the property test "
           "(random damped chains, kp given); stable = 1e5 steps that the instability checks let through; "
           "bisection to 0.5 % in [0.95, 4] x the reported critical step.", "",
           "| limited by | cases | ratio min | median | max | undamped-penalty ratio median |",
           "|---|---:|---:|---:|---:|---:|"]
    groups = {}
    for r in rows:
        groups.setdefault(f"{r['kind']} ({r['by']})", []).append(r)
    for name, g in sorted(groups.items()) + [("all", rows)]:
        rs = [r["ratio"] for r in g]
        out.append(f"| {name} | {len(g)} | {min(rs):.3f} | {statistics.median(rs):.3f} | {max(rs):.3f} | "
                   f"{statistics.median(r['undamped'] for r in g):.3f} |")
    out += ["", "| dim | links | critical dt [s] | limited by | zeta | largest stable / reported | "
            "undamped-penalty / reported |", "|---:|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['dim']} | {r['links']} | {r['crit']:.3g} | {r['kind']} ({r['by']}) | {r['zeta']:.2f} | "
                   f"{r['ratio']:.3f} | {r['undamped']:.3f} |")
    text = "\n".join(out) + "\n"
    (ROOT / "benchmarks" / "fe_critical_step.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
