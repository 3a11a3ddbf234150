"""Results that survive (twinbody.stream): outputs streamed to HDF5 in flushed chunks, read back
after SIGKILL, Ctrl-C stops a run cleanly, a failure keeps what came before on disk."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import twinbody as tb
from twinbody.stream import RunInterrupted


def _status(path):
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["meta"])


def test_streamed_file_equals_the_in_memory_result(tmp_path):
    """A streamed run (chunks every output: flush_seconds=0) writes the same numbers the in-memory
    Result holds, status 'ok'; both paths."""
    for method, opts in (("fe", dict(dt=1e-6, t_end=0.002)), ("mbd", dict(t_end=0.003))):
        out = tmp_path / f"{method}.h5"
        res = tb.simulate("squeezer", method=method, output_times=np.linspace(0, opts["t_end"], 41),
                          output=out, flush_seconds=0.0, **opts)
        back = tb.Result.load(out)
        assert back.meta["status"] == "ok" and back.meta["streamed"] and back.meta["chunks"] > 5
        assert np.array_equal(back.t, res.t) and np.array_equal(back.q, res.q)
        assert np.array_equal(back.joint("B").force, res.joint("B").force)
        assert np.array_equal(back.energy.kinetic, res.energy.kinetic)
        assert np.array_equal(back.joint_coordinates, res.joint_coordinates)  # unwrapped across chunks
        assert back.stats["cpu_time"] == res.stats["cpu_time"]


def _start(tmp_path, *extra):
    out = tmp_path / "run.h5"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "twinbody.cli", "run", "squeezer", "--method", "fe", "--dt", "1e-7",
                          "--t-end", "5", "-q", "-o", str(out), "--flush-seconds", "0", *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    return p, out


def _wait_rows(p, out, rows: int, timeout: float = 60.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert p.poll() is None, p.communicate()
        if out.exists():
            try:
                with tb.Result.open(out) as r:  # a reader of the running file (SWMR)
                    n = len(r)
                if n >= rows:
                    return n
            except tb.TwinbodyError:
                pass  # the file is being created
        time.sleep(0.05)
    p.kill()
    raise AssertionError("the run wrote no chunks in time")


def test_sigkill_keeps_every_flushed_chunk(tmp_path):
    """Kill -9 part-way: the file holds every chunk flushed before (t increasing from 0, all
    arrays of that length, the right shapes) and its meta says status 'running'."""
    p, out = _start(tmp_path)
    seen = _wait_rows(p, out, 3)  # the initial state and >= 2 chunks
    p.send_signal(signal.SIGKILL)
    p.wait(10)
    res = tb.Result.load(out)
    assert res.meta["status"] == "running" and res.meta["method"] == "fe" and res.meta["scene"] == "squeezer"
    n = len(res.t)
    assert n >= seen >= 3
    assert res.t[0] == 0.0 and np.all(np.diff(res.t) > 0) and res.t[-1] < 5.0
    assert res.q.shape == (n, 21) and res.v.shape == (n, 21) and res.reaction_force.shape[:2] == (n, 10)
    assert res.energy.kinetic.shape == (n,) and np.all(np.isfinite(res.q))
    # the surviving outputs are those of an uninterrupted run (to the last bit: the same steps)
    ref = tb.simulate("squeezer", method="fe", dt=1e-7, t_end=float(res.t[min(n - 1, 3)]),
                      output_times=res.t[:min(n, 4)])
    assert np.array_equal(ref.q, res.q[:len(ref.t)])


def test_sigint_stops_cleanly_and_says_so(tmp_path):
    p, out = _start(tmp_path)
    _wait_rows(p, out, 3)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted (Ctrl-C) at t = " in err and f"written to {out}" in err
    res = tb.Result.load(out)
    assert res.meta["status"] == "interrupted" and "interrupted" in res.meta["error"]
    assert len(res.t) >= 3 and np.all(np.diff(res.t) > 0) and res.stats["steps"] > 0
    assert res.t[-1] == pytest.approx(float(err.split("at t = ")[1].split(" s")[0]), rel=1e-5)


def test_sigint_in_process_raises_run_interrupted(tmp_path):
    """In Python: RunInterrupted (a TwinbodyError and a KeyboardInterrupt) with .partial."""
    import threading

    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(RunInterrupted) as ei:
            tb.simulate("squeezer", method="fe", dt=1e-7, t_end=5.0, output=tmp_path / "i.h5", flush_seconds=0.0)
    finally:
        timer.cancel()
    e = ei.value
    assert isinstance(e, tb.TwinbodyError) and isinstance(e, KeyboardInterrupt)
    assert e.partial.meta["status"] == "interrupted" and 0 < e.time < 5.0
    back = tb.Result.load(tmp_path / "i.h5")
    assert np.array_equal(back.t, e.partial.t) and back.meta["status"] == "interrupted"


def test_fe_blow_up_keeps_results_on_disk(tmp_path):
    """dt above the critical step: SolverError; the file holds the outputs before, status
    'failed', and the failure (joint, time) in its metadata."""
    from twinbody.solvers import explicit

    plan = explicit.plan("squeezer", kp=1e6)
    out = tmp_path / "blow.h5"
    with pytest.raises(tb.SolverError) as ei:
        tb.simulate("squeezer", method="fe", kp=1e6, dt=1.2 * plan.critical_dt, allow_unstable=True, t_end=0.05,
                    output_times=np.linspace(0, 0.05, 501), output=out, flush_seconds=0.0)
    back = tb.Result.load(out)
    assert back.meta["status"] == "failed" and "went unstable" in back.meta["error"]
    assert back.meta["fail_joint"] in back.names["joints"] and back.meta["fail_time"] == ei.value.time
    assert np.array_equal(back.t, ei.value.partial.t) and len(back.t) > 1


def test_mbd_failure_keeps_results_on_disk(tmp_path, time_limit):
    scene = tb.load_scene("squeezer-testset")
    scene.torques[0].value = "0.033 + 0*sqrt(0.00995 - t)"  # NaN past t = 0.00995 s (test_mbd_errors.py)
    out = tmp_path / "nan.h5"
    from twinbody.model import compile_scene
    from twinbody.solvers import ida

    # simulate() refuses the law before the run (Scene.check_laws): the solver meets the NaN itself
    with time_limit(60), pytest.raises(tb.SolverError) as ei:
        ida.solve(compile_scene(scene), rtol=1e-8, output_times=[k / 10000 for k in range(301)], output=out)
    back = tb.Result.load(out)
    assert back.meta["status"] == "failed" and "IDA failed at t = 0.00995 s" in back.meta["error"]
    assert len(back.t) == 100 and back.t[-1] == 0.0099
    assert np.array_equal(back.q, ei.value.partial.q)


def test_load_refuses_a_broken_file(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(tb.TwinbodyError, match="cannot read results file"):
        tb.Result.load(bad)


def test_streamed_spatial_scene_without_springs(tmp_path):
    """Regression: a scene with no springs (empty trailing dimension of the spring arrays), here the
    spatial robot on both paths, streams and reads back equal to the in-memory Result."""
    for method, opts in (("mbd", dict(rtol=1e-6)), ("fe", dict(dt=3.75e-5))):
        out = tmp_path / f"robot-{method}.h5"
        res = tb.simulate("robot", method=method, t_end=0.2, output_times=np.linspace(0, 0.2, 21),
                          output=out, flush_seconds=0.0, **opts)
        back = tb.Result.load(out)
        assert back.meta["status"] == "ok" and back.spring_values.shape == (len(res.t), 0, 4)
        assert np.array_equal(back.t, res.t) and np.array_equal(back.joint("base").force, res.joint("base").force)


def _datasets(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, x: out.__setitem__(name, x[()]) if isinstance(x, h5py.Dataset) else None)
        return out, sorted(f.attrs)


def test_a_saved_file_is_the_file_a_run_streams(tmp_path):
    """Result.save writes through the writer a streamed run uses (stream.Sink, in one go): the same
    datasets and attributes as the file the run streamed, the same recorded numbers, and both read
    back to the same columns (the derived ones derived from the scene the file records); both
    paths. A Result that records no scene (from a CSV file) keeps its derived columns as datasets."""
    for method, opts in (("fe", dict(dt=1e-6, t_end=0.0005)), ("mbd", dict(t_end=0.002))):
        out = tmp_path / f"{method}-streamed.h5"
        res = tb.simulate("squeezer", method=method, output_times=np.linspace(0, opts["t_end"], 11),
                          output=out, flush_seconds=0.0, **opts)
        saved = res.save(tmp_path / f"{method}-saved.h5")
        (a, attrs_a), (b, attrs_b) = _datasets(out), _datasets(saved)
        assert sorted(a) == sorted(b) and attrs_a == attrs_b
        assert "reaction_force" not in b and "q" in b and "energy/penalty" in b
        for k in a:
            if k != "_rows":
                assert np.array_equal(a[k], b[k]), k
        A, B = tb.Result.load(out), tb.Result.load(saved)
        for k in tb.Result._ARRAYS:
            assert np.array_equal(getattr(A, k), getattr(B, k)) and np.array_equal(getattr(B, k), getattr(res, k)), k
        assert B.meta == json.loads(json.dumps(res.meta))
    csv = tb.Result.load(res.save(tmp_path / "run.csv"))
    again = tb.Result.load(csv.save(tmp_path / "from-csv.h5"))
    assert "reaction_force" in _datasets(tmp_path / "from-csv.h5")[0]
    assert np.array_equal(again.joint("B").force, csv.joint("B").force)
    assert np.array_equal(again.joint("B").force, res.joint("B").force)


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_an_error_between_calls_closes_the_file_by_its_kind(tmp_path, method):
    """The shared run loop (recorder.run) on both paths: a SolverError raised between two native
    calls (here by the progress callback, after the first) closes the file as failed, with its
    message and the rows before it; any other exception leaves it as a kill would (status
    'running', every row written so far readable)."""
    opts = dict(dt=1e-3) if method == "fe" else {}

    def stop_with(exc):
        def progress(done):
            if done > 0:
                raise exc
        return progress

    out = tmp_path / "failed.h5"
    with pytest.raises(tb.SolverError, match="stopped by the caller"):
        tb.simulate("pendulum", method=method, t_end=1.0, output=out, flush_seconds=0.0,
                    progress=stop_with(tb.SolverError("stopped by the caller")), **opts)
    back = tb.Result.load(out)
    assert back.meta["status"] == "failed" and back.meta["error"] == "stopped by the caller"
    assert 1 < len(back.t) and back.t[-1] <= 1.0

    out = tmp_path / "aborted.h5"
    with pytest.raises(ValueError, match="not a SolverError"):
        tb.simulate("pendulum", method=method, t_end=1.0, output=out, flush_seconds=0.0,
                    progress=stop_with(ValueError("not a SolverError")), **opts)
    back = tb.Result.load(out)
    assert back.meta["status"] == "running" and len(back.t) >= 1


_REWRITER = r"""
import sys, time
import numpy as np
from twinbody.stream import Sink
s = Sink(sys.argv[1])
s.start(attrs=dict(names='{"bodies": []}'), meta=dict(i=0), columns=dict(t=()))
s.append(dict(t=np.zeros(1)))
print("started", flush=True)
for i in range(1, int(sys.argv[2])):
    s._write_json("_meta", dict(i=i, pad="x" * (i * 7919 % 20000)))  # lengths up and down
    s._write_json("_stats", dict(i=i))
s.close(dict(i=-1), dict(i=-1), "ok")
"""


def test_a_reader_never_sees_a_half_rewritten_metadata(tmp_path):
    """A writer rewrites the running file's metadata and statistics 1,500 times with lengths
    going up and down (as a run's start and end do once) while this process reads the file again
    and again: every read parses and sees the versions in order, then the final one. Rewriting the
    bytes in place, a reader could get the new bytes under the old length (an unterminated JSON
    string: seen once in CI's poll of a running FE run)."""
    out = tmp_path / "m.h5"
    p = subprocess.Popen([sys.executable, "-c", _REWRITER, str(out), "1500"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "started", p.communicate()
    from twinbody.stream import FileStore
    seen = []
    while p.poll() is None:
        st = FileStore(out)
        try:
            # two logs read one after the other: the writer wrote stats i - 1 before meta i, so the
            # stats read after meta i are at least version i - 1 (the final ones, i = -1, count as 1,500)
            m, s = (1500 if x == -1 else x for x in (st.meta["i"], st.stats.get("i", 0)))
            assert s >= m - 1, (m, s)
            seen.append(m)
        finally:
            st.close()
    assert p.wait(60) == 0, p.communicate()
    final = FileStore(out)
    assert final.meta["i"] == -1 and final.meta["status"] == "ok" and final.stats == {"i": -1}
    final.close()
    assert seen == sorted(seen) and len(set(seen)) >= 10, seen[-20:]
