"""Long runs (issue 17): Results that read from their file (keep="file": memory bounded), files read
while a run writes them, runs resumed after a kill (FE bit for bit, MBD within its tolerance),
and a process that frees what its runs made."""
from __future__ import annotations

import gc
import os
import pickle
import random
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import twinbody as tb
import twinbody.stream  # noqa: F401  (tb.stream.RunInterrupted; tb.result.status)
from twinbody import columns
from twinbody.solvers.recorder import OutputGrid

from helpers import CONTRACTED, sigint_at


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _all_equal(res, ref) -> None:
    for k in tb.Result._ARRAYS:
        assert _same(getattr(res, k), getattr(ref, k)), k
    for k in ("kinetic", "potential", "work", "dissipated", "penalty", "total", "balance"):
        assert _same(getattr(res.energy, k), getattr(ref.energy, k)), k


# ---- the output grid ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n, extra", [(1, ()), (500, ()), (7, (0.3, 0.5)), (1000, (0.25, 0.2505, 0.999999))])
def test_uniform_grid_is_linspace_with_the_extra_times(n, extra):
    """OutputGrid computes a uniform grid on demand: the values np.linspace gives (bit for bit),
    merged with t0, t_end and the breakpoints as np.unique does; windows and counts agree."""
    t_end = 1.0
    grid = OutputGrid(0.0, t_end, None, t_end / n, extra)
    ref = np.unique(np.concatenate([np.linspace(0.0, t_end, n + 1), [0.0, t_end], list(extra)]))
    assert len(grid) == len(ref) and _same(grid.values(), ref)
    for i0, i1 in ((0, 1), (3, 5), (len(ref) - 2, len(ref) + 7)):
        assert _same(grid.values(i0, i1), ref[i0:i1])
    for x in (0.0, 0.25, 0.2505, 0.5, 1e-9, t_end, 2.0, -1.0):
        assert grid.count_upto(x) == np.searchsorted(ref, x, side="right"), x


@pytest.mark.parametrize("n", [0, 1, 2, 63, 64, 65, 200])
def test_given_times_are_merged_as_np_unique_does_on_either_side_of_the_short_grid(n):
    """OutputGrid with output_times: up to recorder.SHORT_GRID (64) of them are checked and merged in
    Python floats, more through numpy; both give np.unique's array of the times with t0, t_end and
    the breakpoints, bit for bit (repeats, times equal to t0 and to a breakpoint, unsorted input
    included)."""
    from twinbody.solvers import recorder

    assert recorder.SHORT_GRID == 64
    rng = np.random.default_rng(n)
    ts = np.round(rng.uniform(0.0, 1.0, n), 2)  # repeats
    if n:
        ts[0], ts[-1] = 0.0, 0.5
    bps = (0.5, 0.25, 0.999)
    grid = OutputGrid(0.0, 1.0, ts, None, bps)
    ref = np.unique(np.concatenate([ts, [0.0, 1.0], list(bps)]))
    assert len(grid) == len(ref) and _same(grid.values(), ref)
    assert grid.count_upto(0.5) == np.searchsorted(ref, 0.5, side="right")


def test_a_compiled_scene_keeps_its_last_output_grids():
    """recorder.output_grid: the same times (their bytes), end and breakpoints give the grid made
    before (an OutputGrid is never changed); other times a new one; at most GRIDS_KEPT kept; more
    than KEPT_GRID given times are not kept; bad times are refused every time. The meta's list of
    requested times is a new list each run, of the grid's floats (no 4,001 new floats a run)."""
    from twinbody.solvers import recorder

    cs = tb.compile_scene(tb.load_scene("robot"))
    ts = np.linspace(0.0, 2.0, 41)
    g = recorder.output_grid(cs, 0.0, 2.0, ts, (0.5, 1.5))
    assert recorder.output_grid(cs, 0.0, 2.0, list(ts), (0.5, 1.5)) is g
    assert recorder.output_grid(cs, 0.0, 2.0, ts, (0.5,)) is not g
    assert recorder.output_grid(cs, 0.0, 1.5, ts[ts <= 1.5], (0.5,)) is not g
    assert recorder.output_grid(cs, 0.0, 2.0, None) is recorder.output_grid(cs, 0.0, 2.0, None)
    for k in range(2 * recorder.GRIDS_KEPT):
        recorder.output_grid(cs, 0.0, 2.0, ts[: k + 2])
    assert len(cs.memo["output-grids"]) == recorder.GRIDS_KEPT
    many = np.linspace(0.0, 2.0, 4001)
    g1 = recorder.output_grid(cs, 0.0, 2.0, many)
    assert recorder.output_grid(cs, 0.0, 2.0, many.copy()) is g1
    m1, m2 = recorder.requested_times(g1), recorder.requested_times(g1)
    assert m1 == many.tolist() and m1 is not m2 and all(a is b for a, b in zip(m1, m2))
    assert recorder.requested_times(recorder.output_grid(cs, 0.0, 2.0, None)) is None
    long = np.linspace(0.0, 2.0, recorder.KEPT_GRID + 1)
    assert recorder.output_grid(cs, 0.0, 2.0, long) is not recorder.output_grid(cs, 0.0, 2.0, long)
    huge = recorder.OutputGrid(0.0, 2.0, np.linspace(0.0, 2.0, recorder.META_LIST + 1), None)
    assert isinstance(recorder.requested_times(huge), np.ndarray) and len(recorder.requested_times(huge)) == len(huge)
    for _ in range(2):
        with pytest.raises(tb.SolverError, match="must lie in"):
            recorder.output_grid(cs, 0.0, 2.0, [0.0, 3.0])
    assert _same(g.values(), np.unique(np.concatenate([ts, [0.5, 1.5]])))


def test_a_grid_of_a_billion_times_takes_no_memory():
    grid = OutputGrid(0.0, 1.0, None, 1e-9, (0.5,))
    assert len(grid) == 10 ** 9 + 1 and grid[-1] == 1.0 and grid[500_000_000] == 0.5
    step = 1.0 / 10 ** 9  # np.linspace's values: j * step + start, the last one the end
    assert _same(grid.values(10 ** 9 - 2, 10 ** 9 + 1), [(10 ** 9 - 2) * step, (10 ** 9 - 1) * step, 1.0])


# ---- keep="file": the Result reads from the file ---------------------------------------------------------
@pytest.mark.parametrize("method, opts", [("fe", dict(dt=2e-6)), ("mbd", dict(rtol=1e-7))])
def test_file_backed_result_equals_the_one_in_memory(method, opts, tmp_path, monkeypatch):
    """keep="file" returns a Result whose columns are read (and derived) from the file when
    indexed; every array equals the in-memory run's bit for bit, also when read in blocks much
    smaller than the run (the crank's rotation unwrapped across blocks: 15.9 rad by 0.03 s)."""
    monkeypatch.setattr(columns, "BLOCK", 64)
    ts = np.linspace(0, 0.03, 1001)
    ref = tb.simulate("squeezer-testset", method=method, t_end=0.03, output_times=ts, **opts)
    out = tmp_path / f"{method}.h5"
    with tb.simulate("squeezer-testset", method=method, t_end=0.03, output_times=ts, output=out, keep="file",
                     flush_seconds=0.02, **opts) as res:
        assert res.file_backed and isinstance(res.q, columns.Column) and len(res) == len(ref)
        assert res.meta["status"] == "ok" and res.stats["steps"] == ref.stats["steps"]
        assert np.ptp(np.asarray(res.joint("O").coordinates)) > 4 * np.pi  # unwrapped over several turns
        _all_equal(res, ref)
        # slices load only their rows, derived ones included
        assert _same(res.joint("B").force[300:305], ref.joint("B").force[300:305])
        assert _same(res.body("K1").angle[-1], ref.body("K1").angle[-1])
        assert _same(res.joint_coordinates[130:200:7, 0], ref.joint_coordinates[130:200:7, 0])
        assert _same(res.spring("spring").force[[5, 900, 63]], ref.spring("spring").force[[5, 900, 63]])
        assert res.at(0.00505) == ref.at(0.00505)
        assert _same(res.energy.balance[::100], ref.energy.balance[::100])
        # pickled, a file-backed Result is self-contained: it needs neither the file nor the scene
        blob = pickle.dumps(res)
    os.remove(out)
    back = pickle.loads(blob)
    assert not back.file_backed
    _all_equal(back, ref)


def test_pickled_result_carries_its_derived_columns(tmp_path):
    """A Result in memory derives its columns when first read; pickled, it carries them all."""
    res = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.002)
    back = pickle.loads(pickle.dumps(res))
    assert back._deriver is None and "reaction_force" in back._src
    _all_equal(back, res)


def test_with_columns_derives_again_from_the_new_columns():
    """Result.with_columns replaces recorded columns; what is derived follows them: twice the
    velocities, four times the kinetic energy (scaling by a power of 2 is exact: bit for bit),
    the potential energy (positions only) unchanged; a wrong name or shape is refused."""
    res = tb.simulate("squeezer", t_end=0.002)
    fast = res.with_columns(v=2 * np.asarray(res.v))
    assert _same(fast.energy.kinetic, 4 * np.asarray(res.energy.kinetic))
    assert _same(fast.energy.potential, res.energy.potential) and _same(fast.q, res.q)
    assert _same(res.take([3, 1]).with_columns(t=[9.0, 8.0]).q, np.asarray(res.q)[[3, 1]])
    with pytest.raises(tb.TwinbodyError, match="'kinetic' are not recorded columns"):
        res.with_columns(kinetic=res.t)
    with pytest.raises(tb.TwinbodyError, match=r"q has shape \(2,\)"):
        res.with_columns(q=[1.0, 2.0])


def test_a_result_pays_only_for_what_it_reads():
    """An MBD run derives the energies and springs (its energy check), not the reactions or
    coordinates until they are read; then they equal a pass over every group at once."""
    res = tb.simulate("squeezer", t_end=0.002)
    assert "energy/kinetic" in res._src and "spring_values" in res._src
    assert "reaction_force" not in res._src and "joint_coordinates" not in res._src
    F = res.joint("B").force
    assert "reaction_force" in res._src and "joint_coordinates" not in res._src
    outs = tb._core.DaeSystem(tb.model.compile_scene(tb.load_scene("squeezer")).model).outputs(
        res.t, np.ascontiguousarray(res.q), np.ascontiguousarray(res.v), np.ascontiguousarray(res.multipliers))
    assert _same(F, outs["reaction_force"][:, res.names["joints"].index("B")])
    assert _same(res.energy.kinetic, outs["energy"][:, 0])


@pytest.mark.parametrize("scene", ["squeezer", "robot"])
def test_derived_reactions_from_the_joints_G_alone(scene):
    """The reactions derived alone evaluate only the joints' G (eval_joint_G: the same expressions as
    eval_joints, which the violations need; a type's own G() where it has one): they equal the reactions of a pass over the joints'
    whole rows up to rounding (exactly on the baseline build; a fused multiply-add may round a
    term of the sum G^T lambda differently: 1e-13 of the largest reaction, some 500 ulp). The
    stored rows are read in place: column ranges of the MBD path's rows of y (a row stride wider
    than the row) give what contiguous copies of them give, bit for bit."""
    res = tb.simulate(scene, t_end=0.01, output_times=np.linspace(0.0, 0.01, 21))
    sys_ = tb._core.DaeSystem(tb.model.compile_scene(tb.load_scene(scene)).model)
    g = tb._core.OUTPUT_GROUPS
    args = (res.t, res.q, res.v, res.multipliers)
    assert res.q.strides[0] > 8 * res.q.shape[1]  # (views into the rows of y)
    alone = sys_.outputs(*args, g["reactions"])
    full = sys_.outputs(*args, g["reactions"] | g["violations"])
    assert np.max(np.abs(full["reaction_force"])) > 0
    for key in ("reaction_force", "reaction_torque"):  # (the squeezer's revolute joints carry no torque)
        assert np.max(np.abs(alone[key] - full[key])) <= 1e-13 * np.max(np.abs(full[key]))
        # (the planar revolute joint's own G(), joints/revolute2d.hpp, writes eval()'s entries)
        assert CONTRACTED or np.array_equal(alone[key], full[key]), key
    copies = sys_.outputs(*(np.ascontiguousarray(x) for x in args), g["reactions"] | g["energy"])
    strided = sys_.outputs(*args, g["reactions"] | g["energy"])
    assert all(_same(strided[k], copies[k]) for k in copies)
    with pytest.raises(ValueError, match=r"outputs: v must be \(n, \d+\)"):
        sys_.outputs(res.t, res.q, res.v[:, :2], res.multipliers, g["energy"])


# ---- reading a running file ------------------------------------------------------------------------------
def test_a_reader_polls_a_running_fe_run(tmp_path):
    """Another process reads the file while the run writes it (HDF5 SWMR): every poll sees whole
    rows only (t increasing from 0, every column as long, finite), the status 'running' until
    the end, and never disturbs the writer, whose file ends equal to an uninterrupted run. 0.2 s of
    the squeezer (200,000 steps, ~0.1-0.2 s of writing in 0.01 s flushes): with 0.04 s the writer
    finished within two polls on a loaded machine once the FE output rows got cheaper."""
    out = tmp_path / "run.h5"
    p = subprocess.Popen([sys.executable, "-m", "twinbody.cli", "run", "squeezer", "--method", "fe", "--dt", "1e-6",
                          "--t-end", "0.2", "-q", "-o", str(out), "--flush-seconds", "0.01", "--keep", "file"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen, polls = [], 0
    while p.poll() is None or polls == 0:
        try:
            with tb.open_result(out) as r:
                n = len(r)
                if n:
                    t = np.asarray(r.t)
                    assert len(t) == n and t[0] == 0.0 and np.all(np.diff(t) > 0)
                    for col in (r.q, r.v, r.multipliers, r.energy.work):
                        block = np.asarray(col)
                        assert len(block) == n and np.all(np.isfinite(block))
                    assert r.meta["status"] in ("running", "ok")
                    seen.append(n)
        except tb.TwinbodyError:
            pass  # not created yet
        polls += 1
        time.sleep(0.005)
    assert p.wait(60) == 0, p.communicate()
    assert len(set(seen)) >= 3 and seen == sorted(seen)  # several chunks seen, never fewer rows later
    st = tb.result.status(out)
    ref = tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.2)
    assert st["status"] == "ok" and st["outputs"] == len(ref) and st["time"] == 0.2
    back = tb.Result.load(out)
    assert _same(back.q, ref.q) and _same(back.joint("B").force, ref.joint("B").force)


def test_status_command(tmp_path, capsys):
    from twinbody.cli import main

    out = tmp_path / "s.h5"
    tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.002, output=out)
    assert main(["status", str(out)]) == 0
    text = capsys.readouterr().out
    assert "fe run of scene 'squeezer', status ok; t = 0.002 s of 0.002 s, 501 outputs on disk" in text
    assert "K1.angle [rad]" in text and "energy.kinetic [J]" in text


# ---- resume --------------------------------------------------------------------------------------------
def _kill_and_resume(tmp_path, monkeypatch, method, run, rows, trials, seed, check):
    """Fork a run streaming to a file in chunks of ``rows`` outputs (by count, not time: the same
    chunks and progress calls on every machine) and SIGKILL it at a random time: its progress
    callback tells this process (through a pipe) when it makes its k-th call, k drawn at random
    from the calls the run makes, and goes on; this process kills it after a further random
    delay of up to 2 ms (mid-step or mid-write). Resume, check against the reference (the run
    that counted the calls). Returns how many kills left rows to resume from, and the reference."""
    monkeypatch.setattr(tb.stream, "FLUSH_ROWS", rows)
    calls = []
    ref = run(tmp_path / "ref.h5", calls.append)
    calls = len(calls)
    rng = random.Random(seed)
    killed = 0
    for trial in range(trials):
        path = tmp_path / f"{method}-{trial}.h5"
        k, delay = rng.randrange(1, calls), rng.uniform(0.0, 2e-3)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: the run, then out without pytest's exit handlers
            try:
                os.close(r)
                seen = []

                def progress(f):
                    seen.append(f)
                    if len(seen) == k:
                        os.write(w, b"k")
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    run(path, progress)
            finally:
                os._exit(0)
        os.close(w)
        os.read(r, 1)  # b"" if the run ended first
        os.close(r)
        time.sleep(delay)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        try:
            st = tb.result.status(path)
        except tb.TwinbodyError:
            continue  # killed before the file was made: nothing to resume
        if st["status"] == "ok":
            continue  # it had finished
        res = tb.resume(path)  # (no rows on disk yet: the run again)
        assert res.meta["status"] == "ok"
        if st["outputs"]:
            killed += 1
            assert res.meta["resumed"][-1]["from_row"] == st["outputs"]
        check(res, st, ref)
    return killed, ref


def test_fe_run_killed_and_resumed_equals_the_uninterrupted_one(tmp_path, monkeypatch):
    """SIGKILL at 20 random times, resume: the FE result equals an uninterrupted run bit for bit
    (the file holds the stepper's whole state at every chunk). (The 20 kills the issue asks for,
    each a forked run and its resume: about 2 s.)"""
    ts = np.linspace(0, 0.003, 61)
    opts = dict(method="fe", dt=1e-6, t_end=0.003, output_times=ts)
    plain = tb.simulate("squeezer", **opts)

    def run(path, progress):
        return tb.simulate("squeezer", output=path, flush_seconds=1e9, progress=progress, **opts)

    def check(res, st, ref):
        _all_equal(res, ref)
        assert res.stats["steps"] == ref.stats["steps"] and not st["outputs"] or res.meta["resumed"]
        for k in ("max_deflection_ratio", "penalty_energy_share", "kp_end"):
            assert res.stats[k] == ref.stats[k], k

    killed, ref = _kill_and_resume(tmp_path, monkeypatch, "fe", run, 4, 20, 17, check)
    assert killed >= 15
    _all_equal(ref, plain)  # the reference, streamed in chunks, is the plain run


def test_mbd_run_killed_and_resumed_meets_its_tolerance(tmp_path, monkeypatch):
    """SIGKILL at 20 random times, resume (IDA restarted at the last output on disk): the outputs
    before the kill are the uninterrupted run's; the whole run meets the accuracy the uninterrupted
    one is held to (test_mbd_squeezer.py: the 7 angles within 1e-7 normwise of the oracle at rtol
    1e-10). (The 20 kills the issue asks for, each a forked run and its resume: about 3 s.)"""
    from oracles import andrews as ao

    check_t = (0.005, 0.01, 0.015)
    ts = [k / 10000 for k in range(151)]
    opts = dict(method="mbd", rtol=1e-10, output_times=ts)
    oracle = ao.solve((0.0,) + check_t)
    bodies = [f"K{k}" for k in range(1, 8)]

    def run(path, progress):
        return tb.simulate("squeezer-testset", output=path, flush_seconds=1e9, progress=progress, **opts)

    def check(res, st, ref):
        n = st["outputs"]
        assert _same(res.t, ref.t) and _same(res.q[:n], ref.q[:n])
        assert not n or res.meta["resumed"][-1]["time"] == ref.t[n - 1]
        phi = np.column_stack([np.asarray(res.body(b).angle) for b in bodies])
        phi = phi[[int(np.flatnonzero(res.t == t)[0]) for t in check_t]]
        want = oracle.phi[[int(np.flatnonzero(oracle.t == t)[0]) for t in check_t]]
        norm = np.abs(phi - want).max(axis=1) / np.abs(want).max(axis=1)
        assert np.all(norm < 1e-7), (n, norm)

    assert _kill_and_resume(tmp_path, monkeypatch, "mbd", run, 8, 20, 21, check)[0] >= 15


def test_resume_refuses_finished_and_failed_runs(tmp_path):
    out = tmp_path / "ok.h5"
    tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.001, output=out)
    with pytest.raises(tb.TwinbodyError, match="finished .status 'ok'.: there is nothing to resume"):
        tb.resume(out)
    from twinbody.solvers import explicit

    plan = explicit.plan("squeezer", kp=1e6)
    bad = tmp_path / "blow.h5"
    with pytest.raises(tb.SolverError):
        tb.simulate("squeezer", method="fe", kp=1e6, dt=1.2 * plan.critical_dt, allow_unstable=True, t_end=0.05,
                    output=bad)
    with pytest.raises(tb.TwinbodyError, match="failed .* resuming it would meet the same failure"):
        tb.resume(bad)


def test_interrupted_run_resumes_from_the_cli(tmp_path):
    """Ctrl-C, then `twinbody run --resume`: the run goes on to its end, bit for bit (FE)."""
    from twinbody.cli import main

    out = tmp_path / "i.h5"
    with pytest.raises(tb.stream.RunInterrupted):
        tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.005, output=out, progress=sigint_at(30))
    assert tb.result.status(out)["status"] == "interrupted"
    assert main(["run", "--resume", str(out), "-q"]) == 0
    ref = tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.005)
    back = tb.Result.load(out)
    assert back.meta["status"] == "ok" and _same(back.q, ref.q) and _same(back.joint("B").force, ref.joint("B").force)


def test_resume_refuses_a_checkpoint_of_another_size(tmp_path, monkeypatch):
    """A file whose FE checkpoint holds another count of numbers than this version keeps (the
    stepper's state and the accuracy check's maxima, explicit_checks.EnergyMaxima: as a file of an
    older version would) is refused with both counts, not read into the wrong fields."""
    from twinbody.solvers import explicit_checks

    out = tmp_path / "i.h5"
    with pytest.raises(tb.stream.RunInterrupted):
        tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.005, output=out, progress=sigint_at(30))
    size = explicit_checks.EnergyMaxima.size
    monkeypatch.setattr(explicit_checks.EnergyMaxima, "size", size + 1)
    with pytest.raises(tb.TwinbodyError, match=r"stepper state holds (\d+) numbers where this version keeps (\d+) "
                                               r".*run it again") as ei:
        tb.resume(out)
    held, kept = map(int, re.search(r"holds (\d+) numbers where this version keeps (\d+)", str(ei.value)).groups())
    assert kept == held + 1
    monkeypatch.setattr(explicit_checks.EnergyMaxima, "size", size)
    assert tb.resume(out).meta["status"] == "ok"


# ---- a process that frees what its runs made ---------------------------------------------------------
def _leaks_module():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "leaks.py"
    spec = importlib.util.spec_from_file_location("twinbody_benchmark_leaks", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_native_driver_frees_its_sundials_objects_on_every_way_out():
    """_core.ida_live_objects() counts the SUNDIALS objects the native drivers hold: 10 per driver
    (a context, 6 vectors, the Jacobian matrix, the linear solver, the IDA memory:
    cpp/src/ida_native.cpp). 10 while a run goes; after a run that ends well, its driver is kept
    for the next run of the same compiled scene and options (ida.DriverPool: 10 each) and the next
    such run takes it (still 10); after every other way out (an IDA failure, an exception from the
    progress callback, Ctrl-C) the run's driver is freed, also while the exception is still held
    (pytest.raises keeps its traceback, and with it the solve's frame: ida.solve closes its driver
    itself); DriverPool.release() frees the kept ones: 0."""
    from twinbody.model import compile_scene
    from twinbody.solvers import ida

    live = tb._core.ida_live_objects
    ida.DriverPool.release()
    gc.collect()  # drivers of earlier tests' objects still in reference cycles (freed by the collector)
    assert live() == 0
    during = []
    tb.simulate("squeezer", t_end=1e-3, progress=lambda f: during.append(live()))
    assert during and set(during) == {10} and live() == 10 and ida.DriverPool.count() == 1
    tb.simulate("squeezer", t_end=1e-3, progress=lambda f: during.append(live()))  # the kept driver again
    assert set(during) == {10} and live() == 10 and ida.DriverPool.count() == 1
    assert ida.DriverPool.release() == 1 and live() == 0

    nan = tb.load_scene("squeezer-testset")
    nan.torques[0].value = "0.033 + 0*sqrt(0.0002 - t)"  # NaN past 0.2 ms (ida.solve: the law is not checked)
    with pytest.raises(tb.SolverError, match="IDA failed at t = 0.0002 s") as failure:
        ida.solve(compile_scene(nan), rtol=1e-8, t_end=4e-4)
    assert live() == 0 and failure.value.partial is not None

    def raising(f):
        during.append(live())
        raise ZeroDivisionError("a callback that fails")

    during.clear()
    with pytest.raises(ZeroDivisionError):
        tb.simulate("squeezer", t_end=1e-3, progress=raising)
    assert during == [10] and live() == 0

    def interrupting(f):
        during.append(live())
        os.kill(os.getpid(), signal.SIGINT)

    during.clear()
    with pytest.raises(tb.stream.RunInterrupted) as stop:
        tb.simulate("squeezer", t_end=0.05, output_times=np.linspace(0, 0.05, 5), progress=interrupting)
    assert during == [10] and live() == 0 and stop.value.partial.meta["status"] == "interrupted"


def test_many_runs_leave_nothing_behind():
    """benchmarks/leaks.py's cases (both paths, both MBD backends; successes, IDA failures, an FE
    blow-up, a refused scene and a refused run, exceptions from the progress callback, Ctrl-C, a
    run streamed to a file and read back), two rounds of warm-up and three measured: no SUNDIALS
    object alive after any run, as many descriptors and HDF5 objects open as before (none), and
    the bytes malloc holds in use grow by less than the issue's budget per run (20 MB over 10,000
    runs: 2 kB a run; what grows here is bounded, caches filling (numpy's small blocks among
    them): measured 0.6 kB a run over these rounds, 100 kB over 1,000 runs of one case, then
    flat). The
    10,000 runs: benchmarks/leaks.py (benchmarks/leaks.md)."""
    leaks = _leaks_module()
    gc.collect()  # as above: what earlier tests left in reference cycles is not these runs' doing
    n_cases = len(leaks.cases(Path()))  # (the folder is used when a case runs)
    r = leaks.run_many(5 * n_cases, warm=2 * n_cases)
    b, e, measured = r["before"], r["end"], r["runs"] - r["warm"]
    expected = {"ok", "SolverError", "SceneError", "RunInterrupted", "CallbackError"}
    assert all(len(v) == 1 and v[0] in expected for v in r["outcomes"].values()), r["outcomes"]
    assert r["live_after_runs"] == 0  # beyond the kept drivers' (leaks.unkept_objects)
    assert e["fds"] == b["fds"] and e["hdf5"] == b["hdf5"] == 0
    assert e["malloc"] - b["malloc"] < measured * 2 / 1024, (b, e)  # MB
    assert e["rss"] - b["rss"] < 20, (b, e)


@pytest.mark.parametrize("scene,method,opts", [("squeezer", "mbd", {}), ("squeezer", "fe", dict(dt=4e-6)),
                                               ("robot", "mbd", {}), ("robot", "fe", dict(dt=3.75e-5))])
def test_a_result_is_freed_when_its_last_reference_goes(scene, method, opts):
    """A run and its Result make no reference cycle: with the cyclic collector off, dropping the
    Result frees its rows at once (a cycle held a 4,001-output squeezer run's 3.4 MB of buffers
    until the collector ran, and every next run's rows came on fresh pages: 900 page faults, half
    of the MBD cost per output on this machine). The Result's energies, reactions and joint views
    are read first, as a user does."""
    cs = tb.compile_scene(tb.load_scene(scene))
    t_end = 0.002 if scene == "squeezer" else 0.02
    res = tb.simulate(cs, method=method, t_end=t_end, **opts)  # (imports, caches: before the count)
    del res
    gc.collect()
    gc.disable()
    try:
        res = tb.simulate(cs, method=method, t_end=t_end, **opts)
        assert np.all(np.isfinite(res.energy.balance)) and np.all(np.isfinite(res.reaction_force))
        res.joint(res.names["joints"][0]).coordinates
        res.body(res.names["bodies"][0])
        del res
        assert gc.collect() == 0
    finally:
        gc.enable()


def test_large_row_buffers_share_one_block_that_later_runs_reuse_after_its_last_view_goes():
    """solvers/row_blocks.py: buffers of BLOCK_MIN bytes or more are views of one block (each
    64-byte aligned, the first on a huge-page boundary); the block is kept for a later run only once
    no view of it is alive, never handed out while a Result holds it, and not to a run under half
    its size; POOL_BYTES bounds what is kept; smaller buffers are numpy's own."""
    from twinbody.solvers import row_blocks as rb

    rb.release()
    small = rb.buffers(10, {"T": (), "Y": (84,)})
    assert all(b.flags.owndata for b in small.values()) and rb.kept_bytes() == 0
    shapes = {"T": (), "Y": (84,), "A": (21,)}
    rows = 4001  # the squeezer's 4,001-output MBD run: 3.4 MB
    b1 = rb.buffers(rows, shapes)
    base = b1["T"].base
    assert all(b.base is base and b.ctypes.data % rb.ALIGN == 0 for b in b1.values())
    assert b1["T"].ctypes.data % rb.HUGE == 0
    ends = sorted((b.ctypes.data, b.ctypes.data + b.nbytes) for b in b1.values())
    assert all(e0 <= s1 for (_, e0), (s1, _) in zip(ends, ends[1:]))  # no overlap
    for k in b1:
        b1[k][...] = len(k)
    assert _huge_page_eligible(b1["Y"].ctypes.data) == _huge_pages_on()
    y = b1["Y"][10:20]  # a view of a view (a Result's column) keeps the block
    del b1, base
    assert rb.kept_bytes() == 0
    b2 = rb.buffers(rows, shapes)  # the first block still in use: a new one
    assert not np.shares_memory(b2["Y"], y) and np.all(y == 1)
    addr = b2["T"].ctypes.data
    del y
    assert rb.kept_bytes() == 4 << 20  # the first block: 3.4 MB in whole huge pages
    del b2
    assert rb.kept_bytes() == 8 << 20
    b3 = rb.buffers(rows, shapes)  # one of the two kept blocks
    assert rb.kept_bytes() == 4 << 20
    del b3
    rb.release()
    eight = rb.buffers(10_000, {"Y": (84,)})  # 6.7 MB: an 8 MB block
    del eight
    tiny = rb.buffers(1000, {"Y": (84,)})  # 0.67 MB (a 2 MB block): not given the 8 MB one
    assert rb.kept_bytes() == 8 << 20
    del tiny
    assert rb.kept_bytes() == 10 << 20
    big = [rb.buffers(60_000, {"Y": (84,)}) for _ in range(2)]  # 40 MB each: above POOL_BYTES, not kept
    del big
    assert rb.kept_bytes() <= rb.POOL_BYTES
    rb.release()
    assert rb.kept_bytes() == 0


def test_a_result_held_keeps_its_rows_while_later_runs_reuse_freed_blocks():
    """Runs whose rows come in blocks (4,001 outputs of the squeezer, both paths): a Result still
    held never shares memory with a later run's, and its values stay as they were; once dropped,
    its block serves the next run (solvers/row_blocks.py)."""
    from twinbody.solvers import row_blocks as rb

    cs = tb.compile_scene(tb.load_scene("squeezer"))
    for method, opts in (("mbd", {}), ("fe", dict(dt=4e-6))):
        def run(t_end):
            return tb.simulate(cs, method=method, t_end=t_end, output_times=np.linspace(0.0, t_end, 4001), **opts)
        rb.release()
        r1 = run(0.02)  # (the FE path: a row per step of dt, at most: 4,001 here)
        q1 = r1.q.copy()
        r2 = run(0.016)  # other values in the same shapes
        assert not np.shares_memory(r1.q, r2.q) and np.array_equal(r1.q, q1) and not np.array_equal(r2.q, q1)
        kept = rb.kept_bytes()
        del r1
        assert rb.kept_bytes() > kept
        r3 = run(0.016)
        assert rb.kept_bytes() == kept and np.array_equal(r3.q, r2.q)
        del r2, r3


def _huge_pages_on() -> bool:
    """Whether this kernel gives transparent huge pages to a mapping that asks (madvise or always)."""
    try:
        return "[never]" not in Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:  # (no such kernel: not Linux, or built without them)
        return False


def _huge_page_eligible(addr: int) -> bool:
    """Whether the mapping holding address addr may be backed by huge pages (/proc/self/smaps)."""
    try:
        text = Path("/proc/self/smaps").read_text()
    except OSError:
        return False
    inside = False
    for line in text.splitlines():
        head = line.split()[0]
        if "-" in head and ":" not in head:
            lo, hi = (int(x, 16) for x in head.split("-"))
            inside = lo <= addr < hi
        elif inside and head == "THPeligible:":
            return line.split()[1] == "1"
    return False
