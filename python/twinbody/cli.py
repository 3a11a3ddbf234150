"""The ``twinbody`` command line: ``scenes``, ``run``, ``status``, ``check``, ``compare``, ``bench``, ``sweep``,
``view``.

Exit codes: 0 success, 1 a solver failed (partial results are still written; ``compare`` and
``bench`` write their report with the failure recorded), 2 bad input (scene file, options).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cliargs import FRACTION, NONNEGATIVE, POSITIVE, BadOutput, _count, check_output_file, check_output_folder
from .errors import AssemblyError, SceneError, SolverError, TwinbodyError

SCENE_HELP = "a built-in scene name, a scene file (.toml) or a URDF (.urdf) or MJCF (.xml) model"


def _progress_bar(label: str, enabled: bool):
    """A rich progress bar on a terminal; a no-op callback elsewhere."""
    if not enabled:
        return None, None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn(label), BarColumn(), TextColumn("{task.percentage:>5.1f}%"), TimeElapsedColumn(),
                    transient=False)
    task = prog.add_task(label, total=1.0)
    prog.start()

    def update(fraction: float) -> None:
        prog.update(task, completed=min(max(fraction, 0.0), 1.0))

    return prog, update


def _solver_options(args) -> dict:
    opts = {"assembly": args.assembly}
    if args.method == "mbd":
        opts.update(rtol=args.rtol, formulation=args.formulation, linear_solver=args.linear_solver,
                    redundant=args.redundant)
        if args.jacobian != "exact":
            opts["jacobian"] = args.jacobian
        if args.atol is not None:
            opts["atol"] = args.atol
    else:
        for key in ("dt", "kp", "damping_ratio", "safety", "smoothing", "smoothing_shape", "equilibrium_start"):
            val = getattr(args, key, None)
            if val is not None and val is not False:
                opts[key] = val
    return opts


def cmd_scenes(args) -> int:
    from .scenes.registry import builtin_scenes

    for name, desc in builtin_scenes().items():
        print(f"{name:20s} {desc}")
    return 0


def cmd_run(args) -> int:
    from .scenes.registry import load_scene
    from .solvers.simulate import resume, simulate

    if args.resume is not None:
        if args.scene is not None or args.output is not None:
            raise BadOutput("--resume FILE continues the run in FILE: give no scene and no -o")
        if not args.resume.is_file():
            raise BadOutput(f"--resume {args.resume}: no such file")
        scene_name, stream, args.output = str(args.resume), True, args.resume
    else:
        if args.scene is None:
            raise BadOutput("give a scene (a built-in name or a .toml file), or --resume FILE")
        if args.output is not None:
            check_output_file(args.output)
        scene = load_scene(args.scene)
        scene_name = scene.name
        # an .h5 output is streamed while the run goes on (it survives a kill); a .csv one is written at the end
        stream = args.output is not None and args.output.suffix in (".h5", ".hdf5")
    show = sys.stderr.isatty() and not args.quiet
    prog, update = _progress_bar(f"{scene_name} ({'resumed' if args.resume else args.method})", show)
    from .stream import RunInterrupted

    opts = _solver_options(args)
    if stream:
        opts["output"] = args.output
        if args.keep is not None:
            opts["keep"] = args.keep
    if stream and args.flush_seconds is not None:
        opts["flush_seconds"] = args.flush_seconds
    if getattr(args, "max_steps", None) is not None and args.method == "fe":
        opts["max_steps"] = args.max_steps
    try:
        if args.resume is not None:
            res = resume(args.resume, progress=update, keep=args.keep or "file",
                         **({} if args.flush_seconds is None else {"flush_seconds": args.flush_seconds}))
        else:
            res = simulate(scene, method=args.method, t_end=args.t_end, progress=update, **opts)
    except RunInterrupted as e:
        if prog:
            prog.stop()
        print(f"interrupted: {e}", file=sys.stderr)
        if not stream and args.output and e.partial is not None:
            e.partial.save(args.output)
            print(f"partial results up to t = {e.partial.t[-1]:.6g} s written to {args.output}", file=sys.stderr)
        return 130
    except SolverError as e:
        if prog:
            prog.stop()
        print(f"error: {e}", file=sys.stderr)
        if e.partial is not None and args.output:
            if not stream:
                e.partial.save(args.output)
            print(f"partial results up to t = {e.partial.t[-1]:.6g} s written to {args.output}", file=sys.stderr)
        return 1
    if prog:
        prog.stop()
    st = res.stats
    print(f"{res.meta.get('scene', scene_name)}: {res.meta.get('method', args.method)} t = 0..{res.t[-1]:g} s, "
          f"{len(res)} outputs, {st.get('steps')} steps, cpu {st['cpu_time']:.4g} s"
          + (f" (resumed at t = {res.meta['resumed'][-1]['time']:.6g} s)" if res.meta.get("resumed") else ""))
    if args.output:
        if not stream:
            try:
                res.save(args.output)
            except OSError as e:
                print(f"error: the run succeeded but {args.output} could not be written: {e.strerror or e}",
                      file=sys.stderr)
                return 1
        print(f"written {args.output}")
    return 0


def cmd_status(args) -> int:
    """What a results file says now: also a file a run is writing, or one a killed run left."""
    import json

    from .result import status

    if not args.file.is_file():
        raise BadOutput(f"{args.file}: no such file")
    st = status(args.file)
    if args.json:
        print(json.dumps(st, indent=1))
        return 0
    reached = "no outputs yet" if st["time"] is None else f"t = {st['time']:.6g} s of {st['t_end']:g} s"
    print(f"{st['path']}: {st['method']} run of scene {st['scene']!r}, status {st['status']}; {reached}, "
          f"{st['outputs']} outputs on disk")
    if st["error"]:
        print(f"  error: {st['error']}")
    for k, v in st["latest"].items():
        print(f"  {k:<32s} {v}")
    if st["status"] in ("running", "interrupted"):
        print(f"  continue it with: twinbody run --resume {st['path']}" if st["status"] == "interrupted" else
              "  (still running, or killed: if its process is gone, twinbody run --resume continues it)")
    return 0


def cmd_check(args) -> int:
    from .solvers import dof
    from .scenes.registry import load_scene

    scene = load_scene(args.scene).check_laws()
    print(f"{scene}: valid")
    prog, update = _progress_bar(f"{scene.name}: degrees of freedom", sys.stderr.isatty() and not args.quiet)
    try:
        rep = dof.analyse(scene, assembly=args.assembly, progress=(lambda stage, f: update(f)) if update else None)
    finally:
        if prog:
            prog.stop()
    print(rep.assembly.describe())
    print(rep.describe())
    if args.method == "fe":
        from .solvers import explicit

        opts = _solver_options(args)
        if args.dt is None and args.kp is None:  # the step `twinbody compare` would take
            from .studies.profiles import profile_for_run

            fe = {k: getattr(args, k) for k in ("safety", "damping_ratio") if getattr(args, k) is not None}
            prog, update = _progress_bar(f"{scene.name}: MBD run to plan the FE step",
                                         sys.stderr.isatty() and not args.quiet)
            try:
                profile = profile_for_run(scene, scene.t_end, progress=update, **fe)
            finally:
                if prog:
                    prog.stop()
            opts["dt"] = profile.fe_dts[0]
            why = (profile.plan.describe() + ", from an MBD run over the scene's t_end" if profile.plan else
                   "the paper's step for this benchmark")
            print(f"no --dt or --kp: recommended dt = {opts['dt']:.3g} s, the step `twinbody compare` takes ({why}). "
                  "With it:")
        print(explicit.describe(scene, **opts))
    return 0


class _Bars:
    """Progress bars on the terminal (rich), one per run; a no-op elsewhere."""

    def __init__(self, enabled: bool):
        self.prog = None
        self.tasks = {}
        if enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.prog = Progress(TextColumn("{task.description:<48}"), BarColumn(),
                                 TextColumn("{task.percentage:>5.1f}%"), TimeElapsedColumn(), transient=False)
            self.prog.start()

    def plan(self, labels) -> None:
        if self.prog:
            for lab in labels:
                lab = getattr(lab, "label", lab)
                self.tasks[lab] = self.prog.add_task(lab[:48], total=1.0)

    def __call__(self, label: str, fraction: float) -> None:
        if self.prog:
            if label not in self.tasks:
                self.tasks[label] = self.prog.add_task(label[:48], total=1.0)
            self.prog.update(self.tasks[label], completed=min(max(fraction, 0.0), 1.0))

    def stop(self) -> None:
        if self.prog:
            self.prog.stop()
            self.prog = None


def _command_line(argv) -> str:
    import shlex

    return "twinbody " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))


def cmd_compare(args) -> int:
    import time

    from .studies import bench as bm
    from .studies.compare import compare
    from .studies.comparison_report import comparison_report
    from .studies.report import write_report
    from .scenes.registry import load_scene

    scene = load_scene(args.scene)
    out = args.out or Path("reports") / scene.name
    check_output_folder(out, "the report folder")
    if args.bench and args.cache is not None:
        check_output_folder(args.cache, "the reference cache")
    bars = _Bars(sys.stderr.isatty() and not args.quiet)
    try:
        cmp = compare(scene, rtol=args.rtol, formulation=args.formulation, dts=args.dt, kp=args.kp,
                      damping_ratio=args.damping_ratio, safety=args.safety, smoothing=args.smoothing,
                      equilibrium_start=args.equilibrium_start, t_end=args.t_end, repeats=args.repeats,
                      progress=bars, on_plan=bars.plan, assembly=args.assembly)
        study = None
        if args.bench:
            cfg = bm.BenchConfig.for_profile(cmp.profile, repeats=args.repeats)
            study = bm.bench(scene, cfg, t_end=args.t_end, cache_dir=args.cache, progress=bars, on_plan=bars.plan,
                             workers=args.workers, scheduler=args.scheduler, profile=cmp.profile)
    finally:
        bars.stop()
    report = comparison_report(cmp, command=_command_line(args.argv))
    if study is not None:
        report.sections += bm.bench_sections(study)
        report.notes += [f"Failed: {r.label}: {r.message}" for r in study.failed]
    w0 = time.perf_counter()
    write_report(report, out)
    for r in cmp.runs.values():
        state = f"CPU {r.cpu_median:.4g} s (median of {len(r.cpu)})" if r.ok else f"FAILED: {r.error}"
        print(f"  {r.label:<52s} {state}")
    failed = len(cmp.failed) + (len(study.failed) if study else 0)
    print(f"{scene.name}: runs took {cmp.wall:.3g} s wall; report written to {out}/index.html "
          f"({time.perf_counter() - w0:.3g} s)" + (f"; {failed} run(s) failed" if failed else ""))
    return 1 if failed else 0


def cmd_bench(args) -> int:
    import time

    from .studies import bench as bm
    from .studies.profiles import profile_for_run
    from .studies.report import write_report
    from .scenes.registry import load_scene

    scene = load_scene(args.scene)
    out = args.out or Path("reports") / f"{scene.name}-bench"
    check_output_folder(out, "the report folder")
    if args.cache is not None:
        check_output_folder(args.cache, "the reference cache")
    fe = {k: getattr(args, k) for k in ("damping_ratio", "safety") if getattr(args, k) is not None}
    profile = profile_for_run(scene, scene.t_end if args.t_end is None else args.t_end, **fe)
    cfg = bm.BenchConfig.for_profile(profile, rtols=args.rtols, formulations=args.formulations,
                                     dts=args.dts, repeats=args.repeats, ref_rtol=args.reference_rtol,
                                     windows=args.windows)
    cfg.fe_options = fe
    bars = _Bars(sys.stderr.isatty() and not args.quiet)
    try:
        study = bm.bench(scene, cfg, t_end=args.t_end, cache_dir=args.cache, progress=bars, on_plan=bars.plan,
                         workers=args.workers, scheduler=args.scheduler, profile=profile)
    finally:
        bars.stop()
    if args.peers:
        bm.add_peers(study)
        for p in study.peers:
            print(f"  {p.setting:<28s} CPU {p.cpu_median:.4g} s  motion {p.motion:.3g}")
        if study.peer_note:
            print(f"twinbody bench: peers: {study.peer_note}", file=sys.stderr)
    w0 = time.perf_counter()
    write_report(bm.bench_report(study, command=_command_line(args.argv)), out)
    for r in study.runs:
        state = (f"CPU {r.cpu_median:.4g} s  motion {r.motion:.3g}  reaction {r.reaction:.3g} N  energy {r.energy:.3g}"
                 if r.ok else f"FAILED: {r.message}")
        print(f"  {r.label:<28s} {state}")
    ref = study.reference_info
    how = "cached" if ref["cached"] else f"computed, CPU {ref['cpu']:.3g} s"
    print(f"{scene.name}: reference rtol {ref['rtol']:g} ({how}); study took {study.wall:.3g} s wall; report written "
          f"to {out}/index.html ({time.perf_counter() - w0:.3g} s)"
          + (f"; {len(study.failed)} run(s) failed" if study.failed else ""))
    return 1 if study.failed else 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="twinbody", description="Rigid multibody systems two ways: "
                                "constraints + IDA (mbd) and penalty joints + explicit stepping (fe).")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)

    def solver_args(sp, optional_scene=False):
        sp.add_argument("scene", nargs="?" if optional_scene else None, help=SCENE_HELP)
        sp.add_argument("--method", choices=("mbd", "fe"), default="mbd")
        sp.add_argument("--rtol", type=POSITIVE, default=1e-6, help="MBD: relative tolerance (default 1e-6)")
        sp.add_argument("--atol", type=POSITIVE, default=None, help="MBD: absolute tolerance of positions, m")
        sp.add_argument("--formulation", choices=("ggl", "index1", "index3"), default="ggl")
        sp.add_argument("--linear-solver", dest="linear_solver", choices=("auto", "dense", "sparse"), default="auto",
                        help="MBD: IDA's linear solver (auto: sparse for large scenes)")
        sp.add_argument("--jacobian", choices=("exact", "first-order"), default="exact",
                        help="MBD: IDA's Newton matrix, exact (default) or without the joints' second-order terms")
        sp.add_argument("--redundant", choices=("remove", "error"), default="remove",
                        help="MBD: take redundant constraint rows out (default) or refuse such scenes")
        sp.add_argument("--dt", type=POSITIVE, default=None, help="FE: time step, s")
        sp.add_argument("--kp", type=POSITIVE, default=None, help="FE: penalty stiffness (then dt follows)")
        sp.add_argument("--damping-ratio", dest="damping_ratio", type=NONNEGATIVE, default=None)
        sp.add_argument("--safety", type=FRACTION, default=None, help="FE: fraction of the critical step")
        sp.add_argument("--smoothing", type=POSITIVE, default=None, help="FE: ramp drives and springs over this time")
        sp.add_argument("--smoothing-shape", dest="smoothing_shape", choices=("linear", "cosine"), default=None,
                        help="FE: shape of the smoothing ramp (default linear, as in the paper)")
        sp.add_argument("--equilibrium-start", dest="equilibrium_start", action="store_true",
                        help="FE: preload penalty joints with the MBD reactions at t0")
        sp.add_argument("--assembly", choices=("raise", "accept"), default="raise",
                        help="when assembling the initial state moves a body by more than 1 %% of the scene's size: "
                             "refuse (default) or run from the assembled state")

    run = sub.add_parser("run", help="simulate a scene on one path and write the results")
    solver_args(run, optional_scene=True)
    run.add_argument("--resume", type=Path, default=None, metavar="FILE",
                     help="continue the killed or interrupted run in FILE (.h5) to its end time (no scene, no -o)")
    run.add_argument("--keep", choices=("memory", "file"), default=None,
                     help="with -o run.h5: keep the outputs in memory too (default) or only in the file (memory "
                          "then stays bounded however long the run)")
    run.add_argument("--t-end", dest="t_end", type=POSITIVE, default=None, help="end time, s (default: the scene's)")
    run.add_argument("-o", "--output", type=Path, default=None, help="results file (.h5 or .csv)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.add_argument("--flush-seconds", dest="flush_seconds", type=NONNEGATIVE, default=None,
                     help="with -o run.h5: write a chunk of outputs to the file at least this often (default 1 s)")
    run.add_argument("--max-steps", dest="max_steps", type=POSITIVE, default=None,
                     help="FE: refuse runs of more steps than this (default 1e9)")
    run.set_defaults(func=cmd_run)

    stp = sub.add_parser("status", help="what a results file says now (a running, killed or finished run): status, "
                         "simulated time reached, the latest values")
    stp.add_argument("file", type=Path, help="a results file (.h5)")
    stp.add_argument("--json", action="store_true", help="as JSON")
    stp.set_defaults(func=cmd_status)

    chk = sub.add_parser("check", help="validate a scene, report its assembly, count its degrees of freedom (Grubler, "
                         "rank, mobility, redundant rows); with --method fe report penalties and critical step")
    solver_args(chk)
    chk.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    chk.set_defaults(func=cmd_check)

    cmp = sub.add_parser("compare", help="solve a scene on both paths and write the comparison report")
    cmp.add_argument("scene", help=SCENE_HELP)
    cmp.add_argument("--out", type=Path, default=None, help="report folder (default reports/SCENE/)")
    cmp.add_argument("--t-end", dest="t_end", type=POSITIVE, default=None, help="end time, s (default: the scene's)")
    cmp.add_argument("--rtol", type=POSITIVE, default=None, help="MBD: relative tolerance (default 1e-6)")
    cmp.add_argument("--formulation", choices=("ggl", "index1", "index3"), default="ggl")
    cmp.add_argument("--dt", type=POSITIVE, nargs="+", default=None,
                     help="FE: time step(s), s; the first is the main run (squeezer default: 4e-6 1e-6)")
    cmp.add_argument("--kp", type=POSITIVE, default=None, help="FE: penalty stiffness, N/m (then dt follows)")
    cmp.add_argument("--damping-ratio", dest="damping_ratio", type=NONNEGATIVE, default=None)
    cmp.add_argument("--safety", type=FRACTION, default=None, help="FE: fraction of the critical step")
    cmp.add_argument("--smoothing", type=NONNEGATIVE, default=None,
                     help="FE: the Fig. 8 run ramps drives and springs over this time, s (squeezer default "
                          "5e-4, the paper's; 0: no such run)")
    cmp.add_argument("--equilibrium-start", dest="equilibrium_start", action="store_true",
                     help="FE: a Fig. 8 run with penalty joints preloaded with the MBD reactions at t0")
    cmp.add_argument("--assembly", choices=("raise", "accept"), default="raise",
                     help="when assembling the initial state moves a body by more than 1 %% of the scene's size: "
                          "refuse (default) or run from the assembled state")
    cmp.add_argument("--repeats", type=_count, default=3, help="timed runs per configuration (median, spread)")
    cmp.add_argument("--bench", action="store_true", help="add the speed-against-error study (twinbody bench)")
    cmp.add_argument("--cache", type=Path, default=None, help="reference cache folder (with --bench)")
    cmp.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    cmp.set_defaults(func=cmd_compare)

    bn = sub.add_parser("bench", help="speed against error: MBD over tolerances, FE over time steps")
    bn.add_argument("scene", help=SCENE_HELP)
    bn.add_argument("--out", type=Path, default=None, help="report folder (default reports/SCENE-bench/)")
    bn.add_argument("--t-end", dest="t_end", type=POSITIVE, default=None, help="end time, s (default: the scene's)")
    bn.add_argument("--rtols", type=POSITIVE, nargs="+", default=None, help="MBD tolerances")
    bn.add_argument("--formulations", nargs="+", choices=("ggl", "index1", "index3"), default=None)
    bn.add_argument("--dts", type=POSITIVE, nargs="+", default=None, help="FE time steps, s")
    bn.add_argument("--repeats", type=_count, default=3, help="timed runs per configuration (median, spread)")
    bn.add_argument("--reference-rtol", dest="reference_rtol", type=POSITIVE, default=None,
                    help="tolerance of the MBD reference solution (squeezer default 1e-11)")
    bn.add_argument("--windows", type=_count, default=None, help="number of reaction averaging windows (20)")
    bn.add_argument("--damping-ratio", dest="damping_ratio", type=NONNEGATIVE, default=None)
    bn.add_argument("--safety", type=FRACTION, default=None, help="FE: fraction of the critical step")
    bn.add_argument("--cache", type=Path, default=None,
                    help="reference cache folder (default $TWINBODY_CACHE or ~/.cache/twinbody)")
    bn.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    bn.add_argument("--workers", type=_count, default=None,
                    help="run the study on N local worker processes (twinbody sweep's executors; default: serial)")
    bn.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run the study on a Dask cluster")
    bn.add_argument("--peers", action="store_true",
                    help="add the points of the installed peers (pip install \"twinbody[peers]\": MuJoCo, Exudyn, "
                         "Drake) on the built-in squeezer, squeezer-testset and robot")
    bn.set_defaults(func=cmd_bench)

    from .sweep.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    from .view.cli import add_parser as add_view_parser

    add_view_parser(sub)
    return p


_python_showwarning = __import__("warnings").showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """twinbody's own warnings as one line on stderr ("warning: ..."), the others as Python prints them."""
    from .errors import TwinbodyWarning

    if issubclass(category, TwinbodyWarning):
        print(f"warning: {message}", file=sys.stderr if file is None else file)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


def main(argv=None) -> int:
    import warnings

    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return args.func(args)
    except (SceneError, AssemblyError, BadOutput) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except TwinbodyError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
