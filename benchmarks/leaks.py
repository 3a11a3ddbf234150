"""A process that never leaks (issue 17 item 4): many short runs in one process, both paths, both
MBD backends, successes and provoked failures (an IDA failure on either backend, an FE blow-up, a
refused scene, a refused run, an exception from the progress callback, Ctrl-C, a run streamed to a
file and read back from it), and what they leave behind after a warm-up: the growth of the
resident memory and of the bytes malloc holds in use (glibc's mallinfo2: no page or arena noise),
the open file descriptors and HDF5 objects, the SUNDIALS objects the native IDA drivers have not
freed (``_core.ida_live_objects()``, checked after every run, beyond the 10 of each driver a
compiled scene keeps for its next run: ida.DriverPool). tests/test_longruns.py runs a few rounds
of the same cases.

    python benchmarks/leaks.py [--runs 10000]           # writes benchmarks/leaks.md
    python benchmarks/leaks.py --valgrind [--runs 300]  # the same under valgrind memcheck: the
                                                        # bytes definitely lost in twinbody's core
                                                        # or SUNDIALS
"""
from __future__ import annotations

import argparse
import ctypes
import gc
import os
import re
import resource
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import sigint_at  # noqa: E402  (tests/helpers.py: SIGINT at a progress call)

HERE = Path(__file__).resolve().parent


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(k, ctypes.c_size_t) for k in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                                               "uordblks", "fordblks", "keepcost")]


def malloc_in_use() -> float:
    """Bytes malloc has handed out and not taken back (glibc: chunks in use plus mmapped ones), MB."""
    libc = ctypes.CDLL(None)
    libc.mallinfo2.restype = _Mallinfo2
    m = libc.mallinfo2()
    return (m.uordblks + m.hblkhd) / 2 ** 20


def hdf5_objects() -> int:
    """HDF5 files, datasets, groups and attributes open in this process (not h5py's datatypes)."""
    from h5py import h5f

    return h5f.get_obj_count(h5f.OBJ_ALL, h5f.OBJ_FILE | h5f.OBJ_DATASET | h5f.OBJ_GROUP | h5f.OBJ_ATTR)


class CallbackError(Exception):
    """What a user's progress callback raises in the case 'exception from the callback'."""


def _raising(f):
    if f > 0.3:
        raise CallbackError("a progress callback that fails")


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
        "fe Ctrl-C": lambda: tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.01, progress=sigint_at(3)),
        "mbd native callback raises": lambda: tb.simulate("squeezer", t_end=0.01, progress=_raising),
        "fe callback raises": lambda: tb.simulate("squeezer", method="fe", dt=4e-6, t_end=2e-3, progress=_raising),
        "mbd Ctrl-C": lambda: tb.simulate("squeezer", t_end=0.05, output_times=np.linspace(0, 0.05, 5),
                                          progress=sigint_at(1)),
        "fe streamed to a file": streamed,
    }


def unkept_objects() -> int:
    """SUNDIALS objects alive beyond those of the drivers kept for the next runs (10 each,
    ida.DriverPool: bounded by its SIZE per compiled scene and the compiled scenes' cache)."""
    from twinbody.solvers.ida import DriverPool

    return _core.ida_live_objects() - 10 * DriverPool.count()


def state() -> dict:
    gc.collect()
    return dict(rss=rss_mb(), malloc=malloc_in_use(), fds=open_fds(), hdf5=hdf5_objects(), live=unkept_objects())


def run_many(runs: int, warm: int | None = None, report_every: int = 0) -> dict:
    """``runs`` runs, the cases in turn; the state after the first ``warm`` ones (default: a tenth,
    at least 20 of each case) and at the end; ``live_after_runs``: the most SUNDIALS objects left
    alive after any run beyond the kept drivers' (unkept_objects)."""
    with warnings.catch_warnings(), tempfile.TemporaryDirectory(prefix="twinbody-leaks-") as folder:
        warnings.simplefilter("ignore")
        return _run_many(list(cases(Path(folder)).items()), runs, warm, report_every)


def _run_many(todo, runs, warm, report_every) -> dict:
    outcomes: dict[str, set] = {name: set() for name, _ in todo}
    warm = max(len(todo) * 20, runs // 10) if warm is None else warm
    before = None
    live = 0
    t0 = time.perf_counter()
    samples = []
    for i in range(runs):
        name, fn = todo[i % len(todo)]
        try:
            fn()
            outcomes[name].add("ok")
        except (tb.TwinbodyError, KeyboardInterrupt, CallbackError) as e:
            outcomes[name].add(type(e).__name__)
        live = max(live, unkept_objects())
        if i + 1 == warm:
            before = state()
        if report_every and (i + 1) % report_every == 0:
            samples.append((i + 1, state()))
            print(f"{i + 1} runs: " + ", ".join(f"{k} {v:.2f}" for k, v in samples[-1][1].items()), flush=True)
    end = state()
    return dict(runs=runs, warm=warm, before=before, end=end, live_after_runs=live,
                peak=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, wall=time.perf_counter() - t0,
                outcomes={k: sorted(v) for k, v in outcomes.items()}, samples=samples)


def valgrind(runs: int) -> str:
    """This script's runs under valgrind memcheck (PYTHONMALLOC=malloc: every allocation goes
    through malloc and is followed), summarized by :func:`summarize`."""
    log = Path(tempfile.mkdtemp()) / "vg.log"
    env = dict(os.environ, PYTHONMALLOC="malloc")
    cmd = ["valgrind", "--tool=memcheck", "--leak-check=full", "--show-leak-kinds=definite", "--num-callers=30",
           f"--log-file={log}", sys.executable, __file__, "--runs", str(runs), "--quiet"]
    subprocess.run(cmd, env=env, check=True)
    return summarize(log.read_text(), runs)


OURS = re.compile(r"twinbody/_core\.cpython|libsundials|twinbody::")  # a frame in twinbody's core or SUNDIALS


def summarize(text: str, runs: int) -> str:
    """The loss records and the error records (invalid reads, uninitialised values...) of a
    memcheck log, in all and those with a frame in twinbody's core or SUNDIALS (the others are
    the interpreter's, the dynamic loader's and other extensions', which valgrind reports without
    their suppression files), with the first few of ours in full."""
    records = [r.strip() for r in re.split(r"==\d+== \n", text) if r.strip()]
    lost = [r for r in records if "are definitely lost" in r]
    errors = [r for r in records if re.search(r"==\d+== (Invalid|Use of uninit|Conditional jump|Mismatched|"
                                              r"Syscall param|Source and destination|Argument)", r)]
    mine_lost = [r for r in lost if OURS.search(r)]
    mine_err = [r for r in errors if OURS.search(r)]

    def nbytes(rs):
        return sum(int(m.group(1).replace(",", "")) for r in rs
                   for m in [re.search(r"([\d,]+) (?:\([\d,]+ direct, [\d,]+ indirect\) )?bytes in [\d,]+ blocks "
                                       r"are definitely lost", r)] if m)

    total = re.search(r"definitely lost: ([\d,]+) bytes in ([\d,]+) blocks", text)
    summary = re.search(r"ERROR SUMMARY: ([\d,]+) errors from ([\d,]+) contexts", text)
    return (f"valgrind memcheck, {runs} runs (every case above): definitely lost {total.group(1) if total else '0'} "
            f"bytes in all ({len(lost)} records), {nbytes(mine_lost)} bytes in {len(mine_lost)} records through "
            f"twinbody's core or SUNDIALS; {summary.group(1) if summary else '?'} errors from "
            f"{summary.group(2) if summary else '?'} contexts in all (the loss records counted; {len(errors)} error "
            f"records), "
            f"{len(mine_err)} with a frame in twinbody's core or SUNDIALS"
            + "".join("\n\n```\n" + r[:3000] + "\n```" for r in (mine_lost + mine_err)[:3]))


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
    r = run_many(args.runs, report_every=0 if args.quiet else max(1, args.runs // 10))
    if args.quiet:
        return
    b, e = r["before"], r["end"]
    text = (f"{r['runs']} short runs in one process, {r['wall']:.1f} s; the cases in turn (and how they ended): "
            + "; ".join(f"{k}: {', '.join(v)}" for k, v in r["outcomes"].items()) + "\n\n"
            f"| | after {r['warm']} runs (warm-up) | after {r['runs']} | growth |\n|---|---:|---:|---:|\n"
            f"| resident memory (RSS) | {b['rss']:.1f} MB | {e['rss']:.1f} MB | {e['rss'] - b['rss']:+.2f} MB |\n"
            f"| malloc in use | {b['malloc']:.2f} MB | {e['malloc']:.2f} MB | {e['malloc'] - b['malloc']:+.3f} MB |\n"
            f"| open file descriptors | {b['fds']} | {e['fds']} | {e['fds'] - b['fds']:+d} |\n"
            f"| open HDF5 objects | {b['hdf5']} | {e['hdf5']} | {e['hdf5'] - b['hdf5']:+d} |\n\n"
            f"Peak RSS {r['peak']:.1f} MB. SUNDIALS objects left alive by the native drivers after any run (beyond the drivers kept for the next runs): "
            f"{r['live_after_runs']}\n\n"
            "RSS / malloc in use on the way (MB): "
            + ", ".join(f"{n}: {m['rss']:.1f} / {m['malloc']:.2f}" for n, m in r["samples"]) + "\n")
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
