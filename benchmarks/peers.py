"""Peers side by side: each peer's setting, CPU and error beside our fastest setting at that error,
timed in one run, with the ratios (issue 13 item 5, issue 22).

Cases and errors (against the independent references of tests/oracles/, never against a peer):

* squeezer-testset: |beta(0.03 s) - the IVP test set's reference| (PSIDE at 1e-14);
* squeezer (0.5 s, torque off at 0.1 s): |beta(0.5 s) - the minimal-coordinate oracle's|
  (tests/oracles/andrews.py, DOP853 at rtol 1e-12);
* robot (2 s): max |q - q_ref| of Z1, GA1, Y2 on the 0.05 s grid against the minimal-coordinate
  oracle (tests/oracles/robot.py).

Peers (``pip install ".[peers]"``; those not installed are left out and said so): MuJoCo, Exudyn,
Drake (the robot only), modelled as twinbody/peers/*_models.py says. Ours: the MBD path (GGL and
index-1 over a range of rtol) and the FE path (over a range of dt), each the CPU of the whole
``tb.simulate`` call (the scene loaded and compiled before the clock starts, ``tb.compile_scene``,
as each peer's model is built before its clock starts) with the outputs the error reads.
"Ours" in a row is the fastest MBD setting whose error is at most the peer's; the FE column
likewise. CPU is process time, the median of --repeats. The MBD settings: formulation x rtol x
IDA_SETTINGS (IDA's defaults, and the settings of the native driver that benchmarks/ida_options.py
found better at equal error on the robot and the squeezer test set; the label names the setting);
each target's verdict also gives the ratio with IDA's defaults only. An MBD row is rated by the
largest of its own error and those of its neighbours at rtol x NEAR (same formulation and setting,
one run each): the squeezer test set's error at one time scatters 10-100x between neighbouring
settings (benchmarks/native_ida.md, "IDA's options, swept"), so a single run can be a lucky point
that no user could choose in advance; the error near a setting is what its user gets.
A target's verdict (and its IDA's-defaults ratio) is then the median ratio of --paired alternating
pairs of blocks (3 peer solves, then 3 simulate calls of the row chosen; each block the median of
its last two): the separate medians are minutes apart, and on this shared machine the load moves
between them by up to 2x (both are printed).

    python benchmarks/peers.py [--repeats 5] [--cases robot squeezer-testset squeezer] [--out FILE]
        [--ida-settings default "first step 1e-5"] [--paired 9]
"""
from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import twinbody as tb  # noqa: E402
from twinbody import peers  # noqa: E402
from twinbody.solvers import ida_backends  # noqa: E402

TESTSET_BETA = 0.1581077119629904e+02  # IVP test set "andrews", beta(0.03) (tests/test_oracle_andrews.py)

CASES = {
    "squeezer-testset": dict(rtols=[1e-5, 1e-6, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 1e-11],
                             dts=[4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7]),
    "squeezer": dict(rtols=[1e-6, 1e-7, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10], dts=[]),
    "robot": dict(rtols=[1e-4, 1e-5, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11],
                  dts=[7.5e-5, 3.75e-5, 1.875e-5, 9.375e-6]),
}
# The native driver's settings (ida_backends.TUNING) our MBD rows run at, besides IDA's defaults:
# label -> TUNING. benchmarks/ida_options.py (benchmarks/native_ida.md, "IDA's options, swept"):
# IDA's own first step at tight tolerances is ~1e-10 s, then ~20 doublings each with a Jacobian at
# every start and restart; a first step of 1e-5 s (too long steps are cut by IDA's error test) and a
# tighter Newton convergence test (coefficient 0.1 for 0.33: fewer error-test failures) take
# fewer steps and Jacobians at equal error on both scenes.
IDA_SETTINGS = {
    "default": {},
    "first step 1e-5": {"init_step": 1e-5},
    "nonlinear coefficient 0.1": {"nonlin_conv_coef": 0.1},
    "first step 1e-5, nonlinear coefficient 0.1": {"init_step": 1e-5, "nonlin_conv_coef": 0.1},
    # + the first-order Newton matrix (simulate's jacobian="first-order", not a TUNING key)
    "first step 1e-5, first-order Jacobian": {"init_step": 1e-5, "jacobian": "first-order"},
    "first step 1e-5, nonlinear coefficient 0.1, first-order Jacobian": {"init_step": 1e-5, "nonlin_conv_coef": 0.1,
                                                                        "jacobian": "first-order"},
}
OPTION_KEYS = ("jacobian",)  # IDA_SETTINGS keys that are simulate() options


def split_setting(setting: str) -> tuple[dict, dict]:
    """(ida_backends.TUNING, simulate() options) of an IDA_SETTINGS entry."""
    st = IDA_SETTINGS[setting]
    return ({k: v for k, v in st.items() if k not in OPTION_KEYS}, {k: v for k, v in st.items() if k in OPTION_KEYS})
NEAR = (0.8, 1.25)  # an MBD row's neighbours (rtol factors) whose errors rate it with its own

# (scene, peer, setting) -> the largest ratio ours / peer the issues set as target
TARGETS = {
    ("squeezer-testset", "MuJoCo RK4 dt 3e-05"): 0.4,
    ("squeezer", "MuJoCo RK4 dt 1e-05"): 0.5,
    ("robot", "MuJoCo RK4 dt 0.001"): 0.5,
    ("robot", "Exudyn generalized-alpha h 0.01"): 0.3,
    ("robot", "Drake RK5 fixed h 0.05"): 1.0,
    ("robot", "Drake BS3 fixed h 0.05"): 1.0,
}


class Case:
    """The scene, its output times and the error of a run (ours or a peer's)."""

    def __init__(self, name: str):
        self.name = name
        # compiled once, as each peer's model is built once (a Drake diagram, a MuJoCo model): the
        # timed calls pay for the run, not for compiling the scene again (tb.compile_scene)
        self.scene = tb.compile_scene(tb.load_scene(name))
        self.t_end = peers.end_time(name, None)
        if name == "robot":
            from oracles import robot

            self.times = peers.robot_grid(self.t_end)
            self.ref = robot.solve(self.times).q[:, :3]
        elif name == "squeezer":
            from oracles import andrews

            self.times = np.array([0.0, self.t_end])
            self.ref = float(andrews.solve([self.t_end], switch_off=0.1).q[-1, 0])
        else:
            self.times = np.array([0.0, self.t_end])
            self.ref = TESTSET_BETA

    def error_of(self, t: np.ndarray, y: np.ndarray) -> float:
        """y: the channels of peers.CHANNELS[scene] at t."""
        if self.name == "robot":
            if len(t) != len(self.times) or not np.allclose(t, self.times, atol=1e-9):
                raise ValueError("robot outputs must be on the 0.05 s grid")
            return float(np.max(np.abs(y[:, :3] - self.ref)))
        k = int(np.argmin(np.abs(np.asarray(t) - self.t_end)))
        return abs(float(y[k, 0]) - self.ref)

    def ours(self, repeats: int, **opts) -> dict:
        cpu, res = [], None
        for _ in range(repeats):
            c0 = time.process_time()
            try:
                res = tb.simulate(self.scene, output_times=self.times, **opts)
            except tb.SolverError as e:
                return dict(error=float("nan"), cpu=float("nan"), failed=str(e).split(".")[0][:70])
            cpu.append(time.process_time() - c0)
        if self.name == "robot":
            y = np.column_stack([res.joint("base").coordinates[:, 0], res.joint("base").coordinates[:, 1],
                                 res.joint("arm").coordinates[:, 0]])
            t = res.t
            if opts.get("method") == "fe":  # outputs at the nearest steps: the oracle there
                from oracles import robot

                return dict(error=float(np.max(np.abs(y - robot.solve(t).q[:, :3]))), cpu=statistics.median(cpu),
                            steps=res.stats.get("steps"), jac=res.stats.get("jacobian_evals"))
        else:
            y, t = res.body("K1").angle[:, None], res.t
        return dict(error=self.error_of(t, y), cpu=statistics.median(cpu), steps=res.stats.get("steps"),
                    jac=res.stats.get("jacobian_evals"), stats=res.stats)


def paired_ratio(case: Case, name: str, pr: dict, o: dict, n: int, block: int = 3) -> float:
    """Our row o against the peer's row pr in n alternating pairs of blocks (``block`` peer solves,
    then ``block`` simulate calls of the row, each timed alone; a block's time: the median of its
    runs after the first, so each side runs warm as in the tables): the median of the pairs'
    ratios. Both sides of a ratio see the same load (the machine is shared; the tables' separate
    medians are minutes apart)."""
    solver = peers.module(pr["peer"]).build(name, pr["setting"], None)
    setting, f, rtol = o["opts"]
    tuning, opts = split_setting(setting)

    def ours():
        ida_backends.TUNING = tuning
        try:
            tb.simulate(case.scene, output_times=case.times, method="mbd", formulation=f, rtol=rtol, energy="off",
                        **opts)
        finally:
            ida_backends.TUNING = {}

    def timed(fn):
        cpu = []
        for _ in range(block):
            c0 = time.process_time()
            fn()
            cpu.append(time.process_time() - c0)
        return statistics.median(cpu[1:] if block > 1 else cpu)

    return statistics.median(timed(ours) / timed(solver) for _ in range(n))


def fastest_at(rows: list, err: float, key: str = "error"):
    ok = [r for r in rows if r[key] <= err]
    return min(ok, key=lambda r: r["cpu"]) if ok else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paired", type=int, default=9,
                    help="a target's verdict: the median ratio of this many alternating peer / ours runs (0: off)")
    ap.add_argument("--cases", nargs="+", default=["robot", "squeezer-testset", "squeezer"], choices=sorted(CASES))
    ap.add_argument("--formulations", nargs="+", default=["ggl", "index1"])
    ap.add_argument("--no-fe", action="store_true", help="leave the FE path out")
    ap.add_argument("--out", type=Path, default=None, help="also write the tables (markdown) here")
    ap.add_argument("--ida-settings", nargs="+", default=list(IDA_SETTINGS), choices=list(IDA_SETTINGS),
                    help="the native driver's settings the MBD rows run at (IDA_SETTINGS)")
    args = ap.parse_args(argv)
    have = peers.available()
    lines = [f"twinbody {tb.__version__}; peers installed: {', '.join(have) or 'none'}"
             + "".join(f"; {p} not installed" for p in peers.PEERS if p not in have), ""]
    print(lines[0], flush=True)
    tb.simulate("pendulum", t_end=0.01)  # imports, library loading
    verdicts = []
    for name in args.cases:
        case = Case(name)
        prs = []
        for p in have:
            for st in peers.settings(p, name):
                r = peers.run(p, name, st, repeats=args.repeats)
                prs.append(dict(label=r.setting, cpu=r.cpu_median, error=case.error_of(r.t, r.y), steps=r.steps,
                                peer=p, setting=st))
                print(f"  {name}: {r.setting}: {1e3 * prs[-1]['cpu']:.2f} ms, error {prs[-1]['error']:.2g}", flush=True)
        mbd = []
        for setting, f, rtol in itertools.product(args.ida_settings, args.formulations, CASES[name]["rtols"]):
            ida_backends.TUNING, opts = split_setting(setting)
            try:
                r = case.ours(args.repeats if name != "squeezer" else max(1, args.repeats // 2), method="mbd",
                              formulation=f, rtol=rtol, energy="off", **opts)
                if "failed" not in r:  # the errors near it (a failed neighbour: not rated)
                    near = [case.ours(1, method="mbd", formulation=f, rtol=rtol * k, energy="off", **opts)["error"]
                            for k in NEAR]
                    errs = [r["error"], *near]
                    r["error_near"] = np.inf if any(e != e for e in errs) else max(errs)
            finally:
                ida_backends.TUNING = {}
            r["label"] = f"{'GGL' if f == 'ggl' else f} rtol {rtol:g}" + ("" if setting == "default" else
                                                                          f", {setting}")
            r["default"] = setting == "default"
            r["opts"] = (setting, f, rtol)
            mbd.append(r)
            print(f"  {name}: MBD {r['label']}: {1e3 * r['cpu']:.2f} ms, error {r['error']:.2g}"
                  + (f" ({r['failed']})" if "failed" in r else f", near it {r['error_near']:.2g}"), flush=True)
        fe = []
        for dt in ([] if args.no_fe else CASES[name]["dts"]):
            r = case.ours(max(1, args.repeats // 2), method="fe", dt=dt)
            r["label"] = f"FE dt {dt:g}"
            fe.append(r)
            print(f"  {name}: {r['label']}: {1e3 * r['cpu']:.2f} ms, error {r['error']:.2g}", flush=True)
        mbd_ok = [r for r in mbd if "failed" not in r]
        lines += [f"## {name}", "", "| peer setting | peer CPU ms, error | ours (fastest MBD at that error) | ratio | "
                  "FE path at that error |", "|---|---|---|---|---|"]
        for pr in prs:
            o = fastest_at(mbd_ok, pr["error"], "error_near")
            f = fastest_at([r for r in fe if "failed" not in r], pr["error"])
            ours = (f"{o['label']}: {1e3 * o['cpu']:.2f} ms, {o['error']:.2g} (near it {o['error_near']:.2g})" if o
                    else "not reached")
            ratio = f"{o['cpu'] / pr['cpu']:.2f}" if o else "-"
            fe_txt = (f"{f['label']}: {1e3 * f['cpu']:.1f} ms, {f['error']:.2g}" if f else
                      ("not reached at dt >= " + f"{CASES[name]['dts'][-1]:g}" if fe else "-"))
            lines.append(f"| {pr['label']} | {1e3 * pr['cpu']:.2f} ms, {pr['error']:.2g} | {ours} | {ratio} | {fe_txt} |")
            tgt = TARGETS.get((name, pr["label"]))
            if tgt is not None:
                got = o["cpu"] / pr["cpu"] if o else float("inf")
                sep = ""
                if o and args.paired:  # the machine's load moves between the peer's runs and ours: pair them
                    sep = f" (separate medians {got:.2f})"
                    got = paired_ratio(case, name, pr, o, args.paired)
                od = fastest_at([r for r in mbd_ok if r["default"]], pr["error"], "error_near")
                od_ratio = (paired_ratio(case, name, pr, od, args.paired) if od and args.paired else
                            od["cpu"] / pr["cpu"] if od else None)
                dflt = (f"; IDA's defaults only: {od_ratio:.2f} ({od['label']})" if od else
                        "; IDA's defaults only: not reached")
                verdicts.append(f"{name} at {pr['label']}'s error ({pr['error']:.2g}): ours/peer {got:.2f}"
                                f"{' (' + o['label'] + ')' if o else ''}"
                                f"{', the median of ' + str(args.paired) + ' alternating pairs' + sep if sep else ''}, "
                                f"target <= {tgt:g}: "
                                f"{'met' if got <= tgt else 'missed'}{dflt}")
        lines += ["", "| ours | CPU ms | error | error near it (rtol x 0.8, 1.25) | steps | Jacobians |",
                  "|---|---|---|---|---|---|"]
        for r in mbd + fe:
            near = f"{r['error_near']:.2g}" if "error_near" in r else "-"
            lines.append(f"| {r['label']} | " + (f"failed: {r['failed']} | | | | |" if "failed" in r else
                                                 f"{1e3 * r['cpu']:.2f} | {r['error']:.2g} | {near} | {r.get('steps')} | "
                                                 f"{r.get('jac') if r.get('jac') is not None else '-'} |"))
        lines.append("")
        print("\n".join(lines[lines.index(f"## {name}"):]), flush=True)
    lines += ["## Targets", ""] + [f"- {v}" for v in verdicts]
    print("\n".join(lines[-len(verdicts) - 2:]))
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
