"""The ``twinbody`` command line: ``scenes``, ``run``, ``check``, ``sweep`` (and later ``compare``, ``bench``).

Exit codes: 0 success, 1 a solver failed (partial results are still written), 2 bad input
(scene file, options).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import SceneError, SolverError, TwinbodyError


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
    opts = {}
    if args.method == "mbd":
        opts.update(rtol=args.rtol, formulation=args.formulation, linear_solver=args.linear_solver)
        if args.atol is not None:
            opts["atol"] = args.atol
    else:
        for key in ("dt", "kp", "damping_ratio", "safety", "smoothing", "smoothing_shape", "equilibrium_start"):
            val = getattr(args, key, None)
            if val is not None and val is not False:
                opts[key] = val
    return opts


def cmd_scenes(args) -> int:
    from .scene import builtin_scenes

    for name, desc in builtin_scenes().items():
        print(f"{name:20s} {desc}")
    return 0


def cmd_run(args) -> int:
    from .scene import load_scene
    from .simulate import simulate

    scene = load_scene(args.scene)
    show = sys.stderr.isatty() and not args.quiet
    prog, update = _progress_bar(f"{scene.name} ({args.method})", show)
    try:
        res = simulate(scene, method=args.method, t_end=args.t_end, progress=update, **_solver_options(args))
    except SolverError as e:
        if prog:
            prog.stop()
        print(f"error: {e}", file=sys.stderr)
        if e.partial is not None and args.output:
            e.partial.save(args.output)
            print(f"partial results up to t = {e.partial.t[-1]:.6g} s written to {args.output}", file=sys.stderr)
        return 1
    if prog:
        prog.stop()
    st = res.stats
    print(f"{scene.name}: {args.method} t = 0..{res.t[-1]:g} s, {len(res.t)} outputs, {st.get('steps')} steps, "
          f"cpu {st['cpu_time']:.4g} s")
    if args.output:
        res.save(args.output)
        print(f"written {args.output}")
    return 0


def cmd_check(args) -> int:
    from .scene import load_scene

    scene = load_scene(args.scene)
    print(f"{scene}: valid")
    if args.method == "fe":
        from .solvers import explicit

        print(explicit.describe(scene, **_solver_options(args)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="twinbody", description="Rigid multibody systems two ways: "
                                "constraints + IDA (mbd) and penalty joints + explicit stepping (fe).")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)

    def solver_args(sp):
        sp.add_argument("scene", help="a built-in scene name or a scene file (.toml)")
        sp.add_argument("--method", choices=("mbd", "fe"), default="mbd")
        sp.add_argument("--rtol", type=float, default=1e-6, help="MBD: relative tolerance (default 1e-6)")
        sp.add_argument("--atol", type=float, default=None, help="MBD: absolute tolerance of positions, m")
        sp.add_argument("--formulation", choices=("ggl", "index1", "index3"), default="ggl")
        sp.add_argument("--linear-solver", dest="linear_solver", choices=("dense", "sparse"), default="dense")
        sp.add_argument("--dt", type=float, default=None, help="FE: time step, s")
        sp.add_argument("--kp", type=float, default=None, help="FE: penalty stiffness (then dt follows)")
        sp.add_argument("--damping-ratio", dest="damping_ratio", type=float, default=None)
        sp.add_argument("--safety", type=float, default=None, help="FE: fraction of the critical step")
        sp.add_argument("--smoothing", type=float, default=None, help="FE: ramp drives and springs over this time")
        sp.add_argument("--smoothing-shape", dest="smoothing_shape", choices=("linear", "cosine"), default=None,
                        help="FE: shape of the smoothing ramp (default linear, as in the paper)")
        sp.add_argument("--equilibrium-start", dest="equilibrium_start", action="store_true",
                        help="FE: preload penalty joints with the MBD reactions at t0")

    run = sub.add_parser("run", help="simulate a scene on one path and write the results")
    solver_args(run)
    run.add_argument("--t-end", dest="t_end", type=float, default=None, help="end time, s (default: the scene's)")
    run.add_argument("-o", "--output", type=Path, default=None, help="results file (.h5 or .csv)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    chk = sub.add_parser("check", help="validate a scene; with --method fe report penalties and critical step")
    solver_args(chk)
    chk.set_defaults(func=cmd_check)

    from .sweep_cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except TwinbodyError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
