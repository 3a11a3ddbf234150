"""``twinbody view SCENE``: the command-line face of :mod:`twinbody.view`.

Exit codes: 0 written; 2 bad input (the scene, a results file that is not of it, an option).
"""
from __future__ import annotations

import json
import time
from pathlib import Path


def add_parser(sub) -> None:
    from ..cliargs import POSITIVE, _count

    sp = sub.add_parser("view", help="draw a scene (and animate results) in one self-contained HTML page; "
                        "--png/--gif for pictures",
                        description="Draw the mechanism of a scene in one HTML page that opens offline: planar "
                                    "scenes in 2D, spatial ones in 3D (orbit, zoom); with --result, animate the "
                                    "motion (two results overlaid in two colours).")
    sp.add_argument("scene", help="a built-in scene name or a scene file (.toml)")
    sp.add_argument("--result", "-r", dest="results", action="append", default=[], type=Path, metavar="RUN",
                    help="a results file (.h5 or .csv from twinbody run -o or Result.save) or a report folder "
                         "(its results/*.h5); repeat to overlay results")
    sp.add_argument("--label", dest="labels", action="append", default=[], metavar="TEXT",
                    help="the label of each --result in turn (default: its method and file name)")
    sp.add_argument("--out", type=Path, default=None,
                    help="folder of the page view.html (default reports/SCENE-view/; with --png or --gif alone "
                         "no page is written)")
    sp.add_argument("--png", type=Path, default=None, help="also write a still picture (PNG) of the mechanism")
    sp.add_argument("--gif", type=Path, default=None, help="also write the motion as an animated GIF (needs --result)")
    sp.add_argument("--time", type=float, default=None, help="the time of the --png still, s (default: the first output)")
    sp.add_argument("--trace", dest="traces", action="append", default=[], metavar="BODY[.POINT]",
                    help="trace this point's path (a body alone: its centre of mass); repeatable")
    sp.add_argument("--max-frames", dest="max_frames", type=_count, default=None,
                    help="frames the page keeps of each result (default 20000; fewer when the page would hold "
                         "more than 1,000,000 pose numbers)")
    sp.add_argument("--gif-frames", dest="gif_frames", type=_count, default=None, help="pictures in the GIF (60)")
    sp.add_argument("--gif-seconds", dest="gif_seconds", type=POSITIVE, default=None,
                    help="playing time of the GIF, s (6)")
    sp.add_argument("--no-names", dest="names", action="store_const", const=False, default=None,
                    help="no names in the --png still (default: names when the scene has at most 40 named "
                         "elements; the page has a switch)")
    sp.set_defaults(func=cmd_view)


def _report_results(folder: Path) -> list[tuple[Path, str, str]]:
    """(file, role, label) of a report folder's results, in its run order."""
    meta = {}
    if (folder / "report.json").is_file():
        meta = json.loads((folder / "report.json").read_text()).get("runs", {})
    files = sorted((folder / "results").glob("*.h5")) if (folder / "results").is_dir() else []
    if not files:
        from ..cliargs import BadOutput

        raise BadOutput(f"--result {folder}: a folder, but no report folder (no results/*.h5 in it)")
    order = {role: i for i, role in enumerate(meta)}
    files.sort(key=lambda f: order.get(f.stem, len(order)))
    return [(f, f.stem, meta.get(f.stem, {}).get("label") or f.stem.upper()) for f in files]


def cmd_view(args) -> int:
    from ..cliargs import BadOutput, check_output_folder
    from ..errors import TwinbodyError
    from ..result import Result
    from ..scenes.registry import load_scene
    from . import VISIBLE_ROLES, animated_gif, drawing, still_png, tracks, view_data, write_page
    from .page import MAX_FRAMES

    scene = load_scene(args.scene)
    d = drawing(scene)
    want_page = args.out is not None or (args.png is None and args.gif is None)
    out = args.out or Path("reports") / f"{scene.name}-view"
    if want_page:
        check_output_folder(out, "the view folder")
    for p in (args.png, args.gif):
        if p is not None and not (p.parent if str(p.parent) else Path(".")).is_dir():
            raise BadOutput(f"{p}: the folder {p.parent} does not exist")
    if args.gif is not None and not args.results:
        raise BadOutput("--gif needs a result to animate: --result RUN.h5 (twinbody run SCENE -o RUN.h5)")
    items = []  # (Result, role or None, label or None)
    for given in args.results:
        if given.is_dir():
            for f, role, label in _report_results(given):
                items.append((f, role, label))
        elif not given.exists():
            raise BadOutput(f"--result {given}: no such file")
        else:
            items.append((given, None, None))
    results = []
    for f, _, _ in items:
        try:
            results.append(Result.load(f))
        except (TwinbodyError, KeyError, OSError) as e:
            raise BadOutput(f"--result {f}: not a twinbody results file ({e})") from None
    if len(args.labels) > len(items):
        raise BadOutput(f"{len(args.labels)} --label for {len(items)} result(s): give one --label per --result")
    labels = [args.labels[i] if i < len(args.labels) else
              lab or f"{str(r.meta.get('method') or r.meta.get('format') or 'result').upper()} ({f.name})"
              for i, ((f, _, lab), r) in enumerate(zip(items, results))]
    roles = [role for _, role, _ in items]
    if None in roles:
        roles = None
    if args.time is not None and not results:
        raise BadOutput("--time picks an output of a result: give --result RUN.h5 too")
    if args.time is not None:
        lo, hi = min(float(r.t[0]) for r in results), max(float(r.t[-1]) for r in results)
        if not lo <= args.time <= hi:
            raise BadOutput(f"--time {args.time:g}: outside the results' times {lo:g}..{hi:g} s")
    shown = tracks(results, labels=labels, roles=roles)
    if roles:
        for tr, role in zip(shown, roles):
            tr.visible = role in VISIBLE_ROLES
    w0 = time.perf_counter()
    if want_page:
        data = view_data(d, shown, traces=args.traces, max_frames=args.max_frames or MAX_FRAMES)
        path = write_page(out / "view.html", data, footer=f"Written by twinbody view from {scene.name}"
                          + "".join(f"; {tr.label}" for tr in shown) + ".")
        size = path.stat().st_size
        kept = "; ".join(f"{tr.label}: {r['note']}" for tr, r in zip(shown, data["results"]))
        print(f"{scene.name}: view written to {path} ({size / 1e6:.2f} MB" + (f"; {kept}" if kept else "") + ")")
    if args.png is not None:
        still_png(d, shown, args.png, time=args.time, labels=args.names)
        print(f"still written to {args.png}")
    if args.gif is not None:
        kw = {k: v for k, v in (("frames", args.gif_frames), ("seconds", args.gif_seconds)) if v is not None}
        animated_gif(d, shown, args.gif, **kw)
        print(f"animation written to {args.gif}")
    print(f"took {time.perf_counter() - w0:.2g} s")
    return 0
