"""The cost around the solver: what a simulate() call pays besides its integration.

For every built-in scene and both paths (process CPU time, medians over --repeats):

* fixed cost: a whole ``tb.simulate`` call of a run too short to integrate much (MBD: t_end = 1e-6 s;
  FE: 3 steps), two outputs; "first" is the first call of a scene (compiling it, assembling its
  start, planning its penalties), "again" every later call of the same scene (model.compile_scene
  keeps what depends on the scene alone);
* cost per output: (CPU with N outputs - CPU with 2 outputs) / (the rows the N outputs made - 2)
  over the same run (the same IDA steps: the native driver interpolates the outputs; the same FE
  steps, an output per step at most), N = --outputs, the two runs back to back, the median of the
  differences; monitors included;
  then the share of it that the checks take: the singular-passage monitor (MBD; the runs again with
  the monitor inactive) and the a-posteriori check (the CPU of ida.energy_check / explicit.
  accuracy_check in the same runs: the MBD check's energies and springs, derived for every
  output and kept by the Result; the FE check reads maxima its run kept while recording, from
  the stepper's own energies and reactions: their cost is in the rows', not in this column).

``--cold``: instead, the cost per output of a process's first many-outputs run (a fresh process
each time: two short runs, then the 2-output and the N-output run of the same stretch, one each;
the median over --repeats processes): the rows' pages are touched for the first time there, as in
a user's single run, where the table above (one process for every scene) mostly reuses freed ones.

``--slope``: instead, the MBD runs of ``twinbody bench squeezer-testset`` (GGL, rtol 1e-4 .. 1e-10, over
the bench's output grid: the coarse grid and the reaction windows), CPU against IDA steps and the
fitted slope of the work-precision curve.

    python benchmarks/overhead.py [--repeats 15] [--scenes squeezer robot ...] [--out overhead.md] [--slope | --cold]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import twinbody as tb  # noqa: E402
from twinbody import model  # noqa: E402
from twinbody.solvers import explicit, ida, singular  # noqa: E402

# per scene: the FE step (s) and the stretch (s) over which the cost per output is measured
SCENES = {"squeezer-testset": (4e-6, 0.02), "squeezer": (4e-6, 0.02), "robot": (3.75e-5, 0.2),
          "pendulum": (1e-3, 2.0), "bricard": (5e-5, 0.1), "four-bar-chain": (1e-4, 0.1),
          "chain-100": (1e-5, 0.01)}


def _cpu(fn) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def measure(name: str, method: str, repeats: int, n_out: int) -> dict:
    dt, stretch = SCENES[name]
    scene = tb.load_scene(name)
    opts = dict(dt=dt) if method == "fe" else {}
    short = 3 * dt if method == "fe" else 1e-6

    def run(t_end, n_out, **more):
        return tb.simulate(scene, method=method, t_end=t_end, output_times=np.linspace(0.0, t_end, n_out),
                           **opts, **more)

    rows = len(run(stretch, n_out)) - 2
    mod, check = (ida, "energy_check") if method == "mbd" else (explicit, "accuracy_check")
    inner = getattr(mod, check)
    spent = [0.0]

    def timed(*a, **k):
        c0 = time.process_time()
        try:
            return inner(*a, **k)
        finally:
            spent[0] += time.process_time() - c0

    def per_output(**more):
        """(CPU per output of the run, of it the check's) over back-to-back pairs of runs."""
        whole, checks = [], []
        setattr(mod, check, timed)
        try:
            for _ in range(repeats):
                spent[0] = 0.0
                many = _cpu(lambda: run(stretch, n_out, **more))
                c_many = spent[0]
                few = _cpu(lambda: run(stretch, 2, **more))
                whole.append(many - few)
                checks.append(c_many - (spent[0] - c_many))
        finally:
            setattr(mod, check, inner)
        return statistics.median(whole) / rows, statistics.median(checks) / rows

    model._compiled.clear()
    first = _cpu(lambda: run(short, 2))
    again = statistics.median(_cpu(lambda: run(short, 2)) for _ in range(repeats))
    out = dict(first=first, again=again, rows=rows + 2)
    out["per_output"], out["check"] = per_output()
    if method == "mbd":
        start = singular.PassageMonitor._start
        singular.PassageMonitor._start = lambda self, cols, q, t: False  # no minor to watch: inactive
        try:
            out["monitor"] = out["per_output"] - per_output()[0]
        finally:
            singular.PassageMonitor._start = start
    return out


def slope(repeats: int) -> list[str]:
    """The MBD work-precision data of ``twinbody bench squeezer-testset`` (module docstring)."""
    from twinbody.studies import bench
    from twinbody.studies.profiles import profile_for_run

    scene = tb.load_scene("squeezer-testset")
    t_end = float(scene.t_end)
    prof = profile_for_run(scene, t_end)
    cfg = bench.BenchConfig.for_profile(prof)
    times = bench.bench_grids(prof, t_end, cfg.windows, [b for b, _ in model.compile_scene(scene).breakpoints]).times()
    lines = [f"squeezer-testset, GGL, {len(times)} outputs (the bench's grid), CPU of the solve, median of {repeats}",
             "", "| rtol | steps | CPU [ms] |", "|---|---|---|"]
    tb.simulate(scene, method="mbd", t_end=t_end, output_times=times)  # the first call's compile and start
    steps, cpu = [], []
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        runs = [tb.simulate(scene, method="mbd", rtol=rtol, formulation="ggl", energy="off", t_end=t_end,
                            output_times=times) for _ in range(repeats)]
        steps.append(runs[-1].stats["steps"])
        cpu.append(1e3 * statistics.median(r.stats["cpu_time"] for r in runs))
        lines.append(f"| {rtol:g} | {steps[-1]} | {cpu[-1]:.2f} |")
        print(lines[-1], flush=True)
    b, a = np.polyfit(steps, cpu, 1)
    ll = np.polyfit(np.log(steps), np.log(cpu), 1)[0]
    lines += ["", f"CPU = {a:.2f} ms + {1e3 * b:.2f} us x steps; d log CPU / d log steps = {ll:.3f}"]
    return lines


def cold_one(name: str, method: str, n_out: int) -> float:
    """Seconds per output of this process's first N-output run (--cold)."""
    dt, stretch = SCENES[name]
    scene = tb.load_scene(name)
    opts = dict(dt=dt) if method == "fe" else {}
    few = np.linspace(0.0, stretch, 2)
    for _ in range(2):
        tb.simulate(scene, t_end=stretch, method=method, output_times=few, **opts)
    a = _cpu(lambda: tb.simulate(scene, t_end=stretch, method=method, output_times=few, **opts))
    res = []
    b = _cpu(lambda: res.append(tb.simulate(scene, t_end=stretch, method=method,
                                            output_times=np.linspace(0.0, stretch, n_out), **opts)))
    return (b - a) / (len(res[0].t) - 2)


def cold(scenes, repeats: int, n_out: int) -> list[str]:
    import subprocess
    import sys

    lines = [f"cost per output of a process's first {n_out}-output run [us], median of {repeats} fresh processes", "",
             "| scene | MBD | FE |", "|---|---|---|"]
    for name in scenes:
        row = []
        for method in ("mbd", "fe"):
            code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import warnings; "
                    f"warnings.simplefilter('ignore'); import overhead; "
                    f"print(overhead.cold_one({name!r}, {method!r}, {n_out}))")
            out = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                        check=True).stdout.split()[-1]) for _ in range(repeats)]
            row.append(f"{1e6 * statistics.median(out):.2f}")
        lines.append(f"| {name} | {row[0]} | {row[1]} |")
        print(lines[-1], flush=True)
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--outputs", type=int, default=4001, help="N: output times of the many-outputs run")
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown)")
    ap.add_argument("--slope", action="store_true", help="the MBD work-precision curve of the bench instead")
    ap.add_argument("--cold", action="store_true", help="the cost per output of a fresh process's first run instead")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.slope:
        print("\n".join(slope(args.repeats)))
        return
    if args.cold:
        text = "\n".join(cold(args.scenes, args.repeats, args.outputs))
        print(text)
        if args.out:
            args.out.write_text(text + "\n")
        return
    lines = [f"twinbody {tb.__version__}, core {dict(tb._core.build_info)}; process CPU, medians over "
             f"{args.repeats} calls; {args.outputs} output times", "",
             "| scene | path | fixed cost, first call [ms] | fixed cost, again [ms] | rows | per output [us] | "
             "of it the passage monitor [us] | of it the energy/accuracy check [us] |",
             "|---|---|---|---|---|---|---|---|"]
    for name in args.scenes:
        for method in ("mbd", "fe"):
            try:
                r = measure(name, method, args.repeats, args.outputs)
            except tb.TwinbodyError as e:
                lines.append(f"| {name} | {method} | failed: {str(e)[:80]} | | | | | |")
                continue
            mon = f"{1e6 * r['monitor']:.2f}" if "monitor" in r else "-"
            lines.append(f"| {name} | {method} | {1e3 * r['first']:.2f} | {1e3 * r['again']:.3f} | {r['rows']} | "
                         f"{1e6 * r['per_output']:.2f} | {mon} | {1e6 * r['check']:.2f} |")
            print(lines[-1], flush=True)
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
