"""``twinbody sweep SWEEP``: the command-line face of :mod:`twinbody.sweep`.

Exit codes: 0 every run succeeded; 1 some run failed (its row has the message; the table is
complete); 2 bad input (the sweep file, an option); 130 interrupted (the finished rows are kept:
run the same command with --resume to finish).
"""
from __future__ import annotations

import signal
import sys
import tomllib
from pathlib import Path


def add_parser(sub) -> None:
    sp = sub.add_parser("sweep", help="run a parameter sweep (a sweep file or a built-in study) into one table",
                        description="Run every combination a sweep file names, on local worker processes or a "
                                    "Dask cluster, into one table (HDF5) written as runs finish.")
    sp.add_argument("sweep", help="a sweep file (.toml) or a built-in study (see --list)", nargs="?")
    sp.add_argument("-o", "--output", type=Path, default=None, help="the table (.h5; default: <sweep name>.h5)")
    sp.add_argument("--workers", type=int, default=None,
                    help="local worker processes (default: the cores, at most the runs; 1: in this process)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on the Dask distributed cluster of this scheduler (e.g. tcp://host:8786)")
    sp.add_argument("--resume", action="store_true", help="skip the runs already in the table")
    sp.add_argument("--retry-failed", dest="retry_failed", action="store_true",
                    help="with --resume: run the table's failed runs again")
    sp.add_argument("--overwrite", action="store_true", help="replace an existing table")
    sp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="fix a key path for every run (VALUE in TOML: 1e-3, \"fe\", [1, 2]); repeatable")
    sp.add_argument("--dry-run", dest="dry_run", action="store_true", help="list the runs and exit")
    sp.add_argument("--list", action="store_true", help="list the built-in studies and exit")
    sp.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_sweep)


def _overrides(items: list[str]) -> dict:
    from ..errors import SweepError

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise SweepError(f"--set {item!r}: write KEY=VALUE, e.g. --set options.t_end=0.01")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word: a string
        out[key.strip()] = value
    return out


def _bar(total: int, enabled: bool):
    if not enabled:
        return None, None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn("sweep"), BarColumn(),
                    TextColumn("[green]{task.fields[ok]} ok[/] [red]{task.fields[failed]} failed[/] "
                               "{task.fields[remaining]} remaining"), TimeElapsedColumn(), transient=False)
    task = prog.add_task("sweep", total=max(total, 1), ok=0, failed=0, remaining=total)
    prog.start()

    def update(p) -> None:
        prog.update(task, total=max(p.total - p.skipped, 1), completed=p.ok + p.failed, ok=p.ok, failed=p.failed,
                    remaining=p.remaining)

    return prog, update


def _label(row: dict, params: list[str]) -> str:
    return ", ".join(f"{k} = {row[k]!r}" for k in params if row.get(k) not in (None, "")) or "the only run"


def cmd_sweep(args) -> int:
    from .. import sweep as sw

    if args.list:
        for name, desc in sw.studies().items():
            print(f"{name:24s} {desc}")
        return 0
    if not args.sweep:
        print("error: name a sweep file or a built-in study (twinbody sweep --list)", file=sys.stderr)
        return 2
    spec = sw.load(args.sweep, overrides=_overrides(args.overrides))
    if args.dry_run:
        print(f"{spec.name}: {len(spec.runs)} runs of scene {spec.scene_ref!r}; metrics: "
              f"{[m.name for m in spec.metrics]}")
        for r in spec.runs:
            print(f"  {r.index:4d} {r.part:10s} {_label(r.params, spec.parameters)}")
        return 0
    out = args.output or Path(f"{spec.name}.h5")
    show = sys.stderr.isatty() and not args.quiet
    prog, update = _bar(len(spec.runs), show)
    last = {}

    def progress(p) -> None:
        last["p"] = p
        if update:
            update(p)

    def terminate(signum, frame):  # a polite kill stops like Ctrl-C: rows kept, workers ended
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, terminate)
    try:
        table = sw.run(spec, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                       retry_failed=args.retry_failed, overwrite=args.overwrite, progress=progress)
    except KeyboardInterrupt:
        if prog:
            prog.stop()
        p = last.get("p")
        done = p.skipped + p.ok + p.failed if p else 0
        print(f"interrupted: {done} of {len(spec.runs)} runs are in {out}; run the same command with --resume "
              "to finish", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
        if prog:
            prog.stop()
    p = last["p"]
    failed = table.failed
    print(f"{spec.name}: {len(table)} runs, {len(table) - len(failed)} ok, {len(failed)} failed"
          + (f" ({p.skipped} were already in the table)" if p.skipped else "") + f"; table {out}")
    for row in failed[:20]:
        msg = row["error"].splitlines()[0] if row["error"] else "failed"
        print(f"  run {row['index']} ({_label(row, spec.parameters)}): {msg[:300]}", file=sys.stderr)
    if len(failed) > 20:
        print(f"  ... and {len(failed) - 20} more (the table's error column has them all)", file=sys.stderr)
    return 1 if failed else 0
