"""A process that never leaks (issue 17 item 4): many short runs in one process, both paths, both
MBD backends, successes and provoked failures (an IDA failure, an FE blow-up, a refused scene, a
refused run, Ctrl-C, a run streamed to a file read back from it), and what they leave behind: the
growth of the resident memory after a warm-up, the open file descriptors, the SUNDIALS objects the
native IDA drivers have not freed (``_core.ida_live_objects()``).

    python benchmarks/leaks.py [--runs 10000]           # RSS, descriptors, live solver objects
    python benchmarks/leaks.py --valgrind [--runs 300]  # the same under valgrind memcheck: the
                                                        # bytes definitely lost in twinbody's core
                                                        # or SUNDIALS (writes benchmarks/leaks.md)
"""
from __future__ import annotations

import argparse
import gc
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import twinbody as tb
from twinbody import _core
from twinbody.model import compile_scene
from twinbody.solvers import explicit, ida

HERE = Path(__file__).resolve().parent


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _interrupting(after: int):
    calls = []

    def progress(f):
        calls.append(f)
        if len(calls) == after:
            os.kill(os.getpid(), signal.SIGINT)
    return progress


def cases(folder: Path):
    """name -> a function making one short run (it may raise a TwinbodyError: expected)."""
    nan_scene = tb.load_scene("squeezer-testset")
    nan_scene.torques[0].value = "0.033 + 0*sqrt(0.0002 - t)"  # NaN past 0.2 ms: IDA fails
    nan_cs = compile_scene(nan_scene)
    plan = explicit.plan("squeezer", kp=1e6)
    bad = tb.load_scene("squeezer").to_dict()
    bad["joint"][0]["body1"] = "nobody"  # a refused scene
    path = folder / "leak.h5"

    def streamed():
        with tb.simulate("squeezer", method="fe", dt=4e-6, t_end=4e-4, output=path, keep="file") as r:
            np.asarray(r.joint("B").force[-3:])
        tb.Result.load(path)

    return {
        "fe ok": lambda: tb.simulate("squeezer", method="fe", dt=4e-6, t_end=2e-4),
        "mbd native ok": lambda: tb.simulate("squeezer", t_end=1e-4),
        "mbd sksundae ok": lambda: tb.simulate("squeezer", t_end=1e-4, backend="sksundae"),
        "mbd native IDA failure": lambda: ida.solve(nan_cs, rtol=1e-8, t_end=4e-4),
        "mbd sksundae IDA failure": lambda: ida.solve(nan_cs, rtol=1e-8, t_end=4e-4, backend="sksundae"),
        "fe blow-up": lambda: tb.simulate("squeezer", method="fe", kp=1e6, dt=1.2 * plan.critical_dt,
                                          allow_unstable=True, t_end=0.01),
        "refused scene": lambda: tb.simulate(tb.Scene.from_dict(bad)),
        "refused run": lambda: tb.simulate("squeezer", method="fe", dt=1e-9, t_end=10.0),
        "fe Ctrl-C": lambda: tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.01, progress=_interrupting(3)),
        "mbd Ctrl-C": lambda: tb.simulate("squeezer", t_end=0.05, output_times=np.linspace(0, 0.05, 5),
                                          progress=_interrupting(1)),
        "fe streamed to a file": streamed,
    }


def run_many(runs: int, report_every: int = 0) -> dict:
    warnings.simplefilter("ignore")
    folder = Path(tempfile.mkdtemp(prefix="twinbody-leaks-"))
    todo = list(cases(folder).items())
    outcomes: dict[str, set] = {name: set() for name, _ in todo}
    warm = max(len(todo) * 20, runs // 10)
    rss0 = fds0 = None
    t0 = time.perf_counter()
    samples = []
    for i in range(runs):
        name, fn = todo[i % len(todo)]
        try:
            fn()
            outcomes[name].add("ok")
        except (tb.TwinbodyError, KeyboardInterrupt) as e:
            outcomes[name].add(type(e).__name__)
        if i + 1 == warm:
            gc.collect()
            rss0, fds0 = rss_mb(), open_fds()
        if report_every and (i + 1) % report_every == 0:
            gc.collect()
            samples.append((i + 1, rss_mb()))
            print(f"{i + 1} runs: RSS {samples[-1][1]:.1f} MB, fds {open_fds()}, live SUNDIALS objects "
                  f"{_core.ida_live_objects()}", flush=True)
    gc.collect()
    return dict(runs=runs, warm=warm, rss_after_warmup=rss0, rss_end=rss_mb(), growth=rss_mb() - (rss0 or 0.0),
                fds_after_warmup=fds0, fds_end=open_fds(), live=_core.ida_live_objects(),
                peak=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, wall=time.perf_counter() - t0,
                outcomes={k: sorted(v) for k, v in outcomes.items()}, samples=samples)


def valgrind(runs: int) -> str:
    """This script's runs under valgrind memcheck; the loss records that involve twinbody's core or
    SUNDIALS (Python's own allocations are not followed: PYTHONMALLOC=malloc, all of them are in
    the report, most are interpreter caches)."""
    log = Path(tempfile.mkdtemp()) / "vg.log"
    env = dict(os.environ, PYTHONMALLOC="malloc")
    cmd = ["valgrind", "--tool=memcheck", "--leak-check=full", "--show-leak-kinds=definite", "--num-callers=30",
           f"--log-file={log}", sys.executable, __file__, "--runs", str(runs), "--quiet"]
    subprocess.run(cmd, env=env, check=True)
    text = log.read_text()
    ours, total = 0, re.search(r"definitely lost: ([\d,]+) bytes in ([\d,]+) blocks", text)
    records = re.split(r"==\d+== \n", text)
    mine = [r for r in records if "definitely lost" in r and re.search(r"_core\.cpython|libsundials|twinbody::", r)]
    for r in mine:
        m = re.search(r"([\d,]+) bytes in [\d,]+ blocks are definitely lost", r)
        ours += int(m.group(1).replace(",", "")) if m else 0
    return (f"valgrind memcheck, {runs} runs: definitely lost in total {total.group(1) if total else '0'} bytes "
            f"(the interpreter's); in records through twinbody's core or SUNDIALS: {ours} bytes in {len(mine)} "
            f"records" + ("".join("\n\n" + r.strip()[:3000] for r in mine[:3])))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--valgrind", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.valgrind:
        text = valgrind(args.runs)
        print(text)
        _write_section("Under valgrind", text)
        return
    r = run_many(args.runs, 0 if args.quiet else max(1, args.runs // 10))
    if args.quiet:
        return
    text = (f"{r['runs']} short runs in one process, {r['wall']:.1f} s; the cases in turn: "
            + "; ".join(f"{k}: {', '.join(v)}" for k, v in r["outcomes"].items()) + "\n\n"
            f"| after {r['warm']} runs (warm-up) | after {r['runs']} | growth | peak |\n|---|---|---|---|\n"
            f"| RSS {r['rss_after_warmup']:.1f} MB, {r['fds_after_warmup']} fds | RSS {r['rss_end']:.1f} MB, "
            f"{r['fds_end']} fds | {r['growth']:+.1f} MB, {r['fds_end'] - r['fds_after_warmup']:+d} fds | "
            f"{r['peak']:.1f} MB |\n\nSUNDIALS objects left alive by the native drivers: {r['live']}\n\n"
            "RSS on the way (MB): " + ", ".join(f"{n}: {m:.1f}" for n, m in r["samples"]) + "\n")
    print(text)
    _write_section("Many runs in one process", text)


def _write_section(title: str, text: str) -> None:
    """benchmarks/leaks.md: this section replaced, the other kept."""
    path = HERE / "leaks.md"
    old = path.read_text() if path.exists() else ""
    sections = dict(re.findall(r"^## (.+?)\n(.*?)(?=^## |\Z)", old, flags=re.S | re.M))
    sections[title] = f"core {dict(_core.build_info)}\n\n{text.strip()}\n\n"
    order = ["Many runs in one process", "Under valgrind"]
    path.write_text("# Leaks under load (`python benchmarks/leaks.py`, `--valgrind`)\n\n"
                    + "".join(f"## {k}\n{sections[k]}" for k in order if k in sections))


if __name__ == "__main__":
    main()
