"""Parameter sweeps (twinbody.sweep): sweep files, run expansion, metrics, executors, the table.

Checks of the sweep issue: a 12-run sweep on a dask.distributed LocalCluster (2 workers, started
here) gives the same table as the same sweep run serially; a sweep killed part-way and run again
with --resume finishes only the missing runs and ends with the uninterrupted table; runs that fail
(an FE dt above the critical step) are rows with their messages and the rest finish. "The same
table" is value for value in every column except the timing columns (cpu_time, wall_time, worker),
which differ between executors by nature.

Expected numbers come from the oracle (tests/oracles/andrews.py) or from the same run done directly
with tb.simulate: a sweep must not change a run's answer.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import twinbody as tb
from twinbody import cli
from twinbody.sweep.table import TIMING_COLUMNS, journal_path
from oracles import andrews as ao

ROOT = Path(__file__).resolve().parents[1]
T_END = 0.01

METRICS = [
    {"name": "beta@5ms", "value": "body.K1.angle", "at": 0.005},
    {"final": "body.K1.angle"},
    {"max": "joint.B.force"},
    {"rms": "joint.B.force[1]", "from": 0.001},
    {"energy_drift": "balance"},
    {"name": "beta error", "error": "body.K1.angle"},
    {"name": "B error", "error": "joint.B.force", "window": 5e-4, "from": 1e-3, "relative": True},
    {"stat": "critical_dt"},
]


def twelve_runs() -> dict:
    """6 MBD runs (rtol x formulation), 6 FE runs (dt x spring rate, kp given); the two at dt = 8e-6
    are above the critical step of kp = 1e8 (5.66e-6 s) and fail."""
    return copy.deepcopy({
        "sweep": {"name": "twelve", "scene": "squeezer-testset"},
        "set": {"options.t_end": T_END},
        "part": [
            {"name": "mbd", "grid": {"options.rtol": [1e-5, 1e-8], "options.formulation": ["ggl", "index1", "index3"]}},
            {"name": "fe", "set": {"options.method": "fe", "options.kp": 1e8},
             "grid": {"options.dt": [1e-6, 4e-6, 8e-6], "spring.spring.stiffness": [4000.0, 4530.0]}},
        ],
        "reference": {"options.rtol": 1e-10},
        "metric": METRICS,
    })


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "twelve.h5"
    table = tb.sweep(twelve_runs(), out, workers=1)
    return out, table


# ----------------------------------------------------------------------------- the sweep file
@pytest.mark.parametrize("change, message", [
    (lambda d: d["part"][0]["grid"].update({"body.K9.mass": [1.0]}),
     r'part\[0\]\.grid\."body\.K9\.mass": no body named \'K9\'; body: \[\'K1\''),
    (lambda d: d.update(grid={"options": {"dt": [1e-6]}}),
     r'grid\."options": \'options\' is not a key path\. Quote key paths'),
    (lambda d: d["part"][0]["grid"].update({"options.dtt": [1.0]}),
     r"options\.dtt: not an option of method 'mbd'; its options: \['rtol'"),
    (lambda d: d["part"][1]["grid"].update({"spring.spring.stiffnes": [1.0]}),
     r"run 6 \(.*spring\.spring\.stiffnes = 1\.0\): the scene is not valid: .*spring\[0\]\.stiffnes: unknown key"),
    (lambda d: d["part"][0]["grid"].update({"body.K1.mass": [-1.0]}),
     r"run 0 \(.*body\.K1\.mass = -1\.0\): the scene is not valid: .*body\[0\]\.mass: -1\.0 \(body 'K1'\): must be a "
     r"positive number of kg"),
    (lambda d: d["metric"].append({"max": "joint.Q.force"}),
     r"metric\[8\]\.max: 'joint\.Q\.force': no joint named 'Q'"),
    (lambda d: d.pop("reference"), r"reference: error metrics compare with a reference run"),
    (lambda d: d["part"][0].update(zip={"options.atol": [1e-9, 1e-8], "options.max_order": [3]}),
     r"part\[0\]\.zip: zipped parameters need lists of one length"),
    (lambda d: d["part"][1]["grid"].update({"options.dt": [1e-6, 1e-6]}),
     r"run 8 .* is the same run as run 6"),
    (lambda d: d["metric"].append({"value": "body.K1.angle", "at": 0.5}),
     r"metric\[8\]\.at: at = 0\.5 s is outside run 0's time span 0\.\.0\.01 s"),
])
def test_sweep_file_errors_name_the_key_path(change, message):
    d = twelve_runs()
    change(d)
    with pytest.raises(tb.SweepError) as e:
        tb.sweep.load(d)
    assert re.search(message, str(e.value), re.S), str(e.value)


def test_sweep_file_errors_exit_2_and_name_the_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('[sweep]\nscene = "squeezer-testset"\n[grid]\n"spring[3].stiffness" = [1.0]\n')
    assert cli.main(["sweep", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}: grid.\"spring[3].stiffness\": spring[3]: index out of range (spring has 1 entries)" in err


def test_values_and_run_keys():
    ex = tb.sweep.expand_values
    assert ex({"geomspace": [1e-4, 1e-8], "num": 5}, "x") == [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    assert ex({"linspace": [0.0, 1.0], "num": 3}, "x") == [0.0, 0.5, 1.0]
    assert ex({"range": [1e-6, 4e-6, 1e-6]}, "x") == [1e-6, 2e-6, 3e-6, 4e-6]   # stop included when reached
    assert ex({"range": [1, 10, 4]}, "x") == [1, 5, 9]
    d = {"sweep": {"scene": "squeezer-testset"}, "set": {"options.t_end": T_END},
         "random": {"samples": 4, "seed": 7, "body.K1.mass": {"uniform": [0.04, 0.05]},
                    "options.formulation": {"choice": ["ggl", "index1"]}}}
    a, b = tb.sweep.load(d), tb.sweep.load(copy.deepcopy(d))
    masses = [r.params["body.K1.mass"] for r in a.runs]
    assert masses == [r.params["body.K1.mass"] for r in b.runs]           # the seed fixes the samples
    assert len(set(masses)) == 4 and all(0.04 <= m <= 0.05 for m in masses)
    rng = np.random.default_rng(7)
    assert masses == list(rng.uniform(0.04, 0.05, 4))                       # drawn in the order written
    r = a.runs[0]
    assert r.scene["body"][0]["mass"] == masses[0] and r.options == {"method": "mbd", "t_end": T_END,
                                                                      "formulation": r.params["options.formulation"]}
    canon = json.dumps({"scene": r.scene, "options": r.options}, sort_keys=True, separators=(",", ":"))
    assert r.key == hashlib.sha256(canon.encode()).hexdigest()
    shuffled = dict(reversed(list(r.options.items())))
    assert tb.sweep.run_key(r.scene, shuffled) == r.key                    # key order does not matter


def test_parts_and_columns():
    sw = tb.sweep.load(twelve_runs())
    assert len(sw.runs) == 12 and [r.part for r in sw.runs] == ["mbd"] * 6 + ["fe"] * 6
    assert sw.parameters == ["options.rtol", "options.formulation", "options.dt", "spring.spring.stiffness",
                             "options.method", "options.kp"]
    assert sw.runs[0].params == {"options.rtol": 1e-5, "options.formulation": "ggl", "options.dt": None,
                                 "spring.spring.stiffness": 4530.0, "options.method": "mbd", "options.kp": None}
    assert sw.runs[7].options == {"method": "fe", "t_end": T_END, "kp": 1e8, "dt": 1e-6}
    assert sw.runs[7].scene["spring"][0]["stiffness"] == 4530.0
    # one reference run per distinct scene: the spring rates 4000 and 4530 N/m
    assert len({r.reference_key for r in sw.runs}) == 2


# ----------------------------------------------------------------------------- metrics
def test_metrics_are_those_of_the_run_done_directly(serial):
    _, table = serial
    rows = table.rows()
    r = rows[4]                                                     # MBD, rtol 1e-8, index1
    assert (r["options.rtol"], r["options.formulation"], r["status"]) == (1e-8, "index1", "ok")
    res = tb.simulate("squeezer-testset", method="mbd", rtol=1e-8, formulation="index1", t_end=T_END,
                      output_times=np.union1d(np.linspace(0, T_END, 501), [0.005]))
    ref = tb.simulate("squeezer-testset", method="mbd", rtol=1e-10, t_end=T_END,
                      output_times=np.union1d(np.linspace(0, T_END, 501), [0.005]))
    beta = res.body("K1").angle
    assert r["beta@5ms"] == beta[res.at(0.005)]
    assert r["final(body.K1.angle)"] == beta[-1]
    assert r["max(joint.B.force)"] == np.max(np.linalg.norm(res.joint("B").force, axis=1))
    assert r["beta error"] == pytest.approx(np.max(np.abs(beta - ref.body("K1").angle)), rel=1e-9)
    assert r["steps"] == res.stats["steps"] and math.isnan(r["stats.critical_dt"])
    # against the oracle: beta(5 ms), beta(10 ms) within 2e-6 rad at rtol 1e-8 (measured 4e-7)
    orc = ao.solve([0.005, T_END])
    assert abs(r["beta@5ms"] - orc.phi[0, 0]) < 2e-6 and abs(r["final(body.K1.angle)"] - orc.phi[1, 0]) < 2e-6
    # the FE rows: kp = 1e8 N/m has the critical step 5.66e-6 s (stats), 10 ms at dt = 1e-6 is 10000 steps
    fe = rows[7]
    assert (fe["options.dt"], fe["spring.spring.stiffness"], fe["steps"]) == (1e-6, 4530.0, 10000)
    assert fe["stats.critical_dt"] == pytest.approx(5.66e-6, rel=1e-3)
    assert abs(fe["final(body.K1.angle)"] - orc.phi[1, 0]) < 0.01   # kp = 1e8 is 100x softer than kp from dt
    assert 0.05 < fe["B error"] < 0.1                               # 7 % (measured 0.073): the soft joints
    # a softer spring lets the crank turn faster: 1.930 rad at 10 ms with 4000 N/m, 2.156 with 4530 N/m
    assert rows[6]["final(body.K1.angle)"] == pytest.approx(1.9298, abs=1e-3)


# ----------------------------------------------------------------------------- failures
def test_failed_runs_are_rows_with_their_messages(serial):
    out, table = serial
    failed = table.failed
    assert [r["index"] for r in failed] == [10, 11]
    for r in failed:
        assert r["options.dt"] == 8e-6 and r["status"] == "failed"
        assert r["error"].startswith("SolverError: dt = 8e-06 s is above the critical time step")
        assert "the largest stable dt is 5.66e-06 s" in r["error"]
        assert math.isnan(r["final(body.K1.angle)"]) and math.isnan(r["cpu_time"])
    assert sum(r["status"] == "ok" for r in table.rows()) == 10
    # the file holds the same rows; the journal is gone after a clean end
    assert tb.sweep.read_table(out).differences(table, ignore=()) == []
    assert not journal_path(out).exists()


def test_cli_exits_1_when_a_run_failed(tmp_path, capsys):
    f = tmp_path / "fail.toml"
    f.write_text('[sweep]\nname = "fail"\nscene = "squeezer-testset"\n[set]\n"options.method" = "fe"\n'
                 '"options.kp" = 1e8\n"options.t_end" = 0.002\n[grid]\n"options.dt" = [2e-6, 6e-6]\n')
    assert cli.main(["sweep", str(f), "-o", str(tmp_path / "t.h5"), "--workers", "1"]) == 1
    captured = capsys.readouterr()
    assert "fail: 2 runs, 1 ok, 1 failed" in captured.out
    assert "run 1 (options.dt = 6e-06): SolverError: dt = 6e-06 s is above the critical time step" in captured.err
    # the table exists: rerunning without --resume or --overwrite is refused
    assert cli.main(["sweep", str(f), "-o", str(tmp_path / "t.h5")]) == 2


# ----------------------------------------------------------------------------- executors
def test_dask_local_cluster_gives_the_serial_table(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, table = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        addresses = set(c.workers[k].worker_address for k in c.workers)
        dask_table = tb.sweep(twelve_runs(), tmp_path / "dask.h5", scheduler=c.scheduler_address)
    assert dask_table.differences(table) == []                     # all but cpu_time, wall_time, worker
    assert set(dask_table["worker"]) <= addresses
    assert set(TIMING_COLUMNS) <= set(table.names)
    again = tb.sweep.read_table(tmp_path / "dask.h5")
    assert again.differences(table) == []


def test_local_pool_gives_the_serial_table(serial, tmp_path):
    _, table = serial
    pool = tb.sweep(twelve_runs(), tmp_path / "pool.h5", workers=2)
    assert pool.differences(table) == []
    # the runs went to worker processes (which of the 2 takes how many is the pool's affair: on a busy
    # machine one worker can take all 12)
    assert 1 <= len(set(pool["worker"])) <= 2 and str(os.getpid()) not in " ".join(pool["worker"])


# ----------------------------------------------------------------------------- interruption
def slow_sweep(path: Path) -> Path:
    """8 MBD runs of about 0.25 s each (the paper scenario's first 0.1 s at rtol 1e-8)."""
    path.write_text('[sweep]\nname = "slow"\nscene = "squeezer"\n[set]\n"options.rtol" = 1e-8\n"options.t_end" = 0.1\n'
                    '[grid]\n"spring.spring.stiffness" = { linspace = [4000.0, 5000.0], num = 8 }\n'
                    '[[metric]]\nfinal = "body.K1.angle"\n[[metric]]\nmax = "joint.B.force"\n')
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/status").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()


def test_killed_sweep_resumes_with_only_the_missing_runs(tmp_path):
    f = slow_sweep(tmp_path / "slow.toml")
    out = tmp_path / "slow.h5"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-m", "twinbody.cli", "sweep", str(f), "-o", str(out), "--workers", "2",
                             "-q"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.exists() and len(tb.sweep.read_table(out)) >= 3:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)                       # no chance to clean up
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    partial = tb.sweep.read_table(out)                         # the table and its journal
    done = {r["run_key"] for r in partial.rows()}
    assert 3 <= len(done) < 8, "the sweep should have been killed part-way"
    workers = {int(r["worker"].rsplit(":", 1)[1]) for r in partial.rows()}
    assert proc.pid not in workers and os.getpid() not in workers
    deadline = time.monotonic() + 20                           # the pool's workers leave with their parent
    while workers and time.monotonic() < deadline:
        workers = {p for p in workers if _alive(p)}
        time.sleep(0.1)
    assert not workers, f"worker processes {workers} outlived the killed sweep"
    assert cli.main(["sweep", str(f), "-o", str(out), "--resume", "--workers", "1", "-q"]) == 0
    final = tb.sweep.read_table(out)
    mine = [r for r in final.rows() if r["worker"].endswith(f":{os.getpid()}")]
    assert {r["run_key"] for r in mine} == {r.key for r in tb.sweep.load(f).runs} - done   # only the missing ones
    whole = tb.sweep(f, tmp_path / "whole.h5", workers=1)
    assert final.differences(whole) == []
    assert not journal_path(out).exists()


def test_interrupted_sweep_keeps_its_rows(tmp_path):
    """Ctrl-C (KeyboardInterrupt) after the second run: the table keeps both; --resume does the rest."""
    f = slow_sweep(tmp_path / "slow.toml")
    out = tmp_path / "slow.h5"

    def stop_after_two(p):
        if p.ok == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tb.sweep(f, out, workers=1, progress=stop_after_two)
    assert len(tb.sweep.read_table(out)) == 2
    seen = []
    table = tb.sweep(f, out, workers=1, resume=True, progress=seen.append)
    assert (seen[-1].skipped, seen[-1].ok, seen[-1].failed, seen[-1].remaining) == (2, 6, 0, 0)
    assert len(table) == 8 and list(table["index"]) == list(range(8))


# ----------------------------------------------------------------------------- the built-in study
def test_the_study_runs_and_shows_the_paper_trends():
    """The built-in study over 30 ms (--set options.t_end=0.03): every run succeeds; the FE path with
    kp from dt converges at second order (crank-angle error 4x per halving of dt; measured 2.6e-4,
    1.1e-3, 4.3e-3 rad), the MBD path (GGL) with rtol; a fixed kp is a model error that no dt removes."""
    sw = tb.sweep.load("squeezer-fe-vs-mbd", overrides={"options.t_end": 0.03})
    assert len(sw.runs) == 21 and tb.sweep.studies()["squeezer-fe-vs-mbd"].startswith("Andrews' squeezer")
    table = tb.sweep(sw, workers=1)
    rows = table.rows()
    assert all(r["status"] == "ok" for r in rows), table.failed
    fe = {r["options.dt"]: r["K1 angle error"] for r in rows if r["part"] == "fe"}
    assert 3.5 < fe[2e-6] / fe[1e-6] < 4.5 and 3.5 < fe[4e-6] / fe[2e-6] < 4.5
    ggl = [r["K1 angle error"] for r in rows if r["part"] == "mbd" and r["options.formulation"] == "ggl"]
    assert ggl[0] > ggl[1] > ggl[2]
    soft = [r["K1 angle error"] for r in rows if r["part"] == "fe-kp" and r["options.kp"] == 1e6]
    assert min(soft) > 1.0 and max(soft) - min(soft) < 1e-3 * min(soft)


def test_dry_run_lists_the_runs(capsys):
    assert cli.main(["sweep", "squeezer-fe-vs-mbd", "--dry-run", "--set", "options.t_end=0.03"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("squeezer-fe-vs-mbd: 21 runs of scene 'squeezer'")
    assert len(out) == 22 and "options.dt = 1e-06" in out[1]


# ----------------------------------------------------------------------------- docs/sweeps.md
def sweep_blocks():
    text = (ROOT / "docs" / "sweeps.md").read_text()
    return [pytest.param(m.group(1), id=f"sweeps.md-toml-sweep-{i}")
            for i, m in enumerate(re.finditer(r"```toml-sweep\n(.*?)```", text, re.S))]


@pytest.mark.parametrize("text", sweep_blocks())
def test_sweep_file_examples_in_the_docs_run(text, tmp_path):
    f = tmp_path / "example.toml"
    f.write_text(text)
    table = tb.sweep(f, tmp_path / "example.h5", workers=1)
    assert len(table) == len(tb.sweep.load(f).runs) > 1
    assert all(r["status"] == "ok" for r in table.rows())


def test_map_runs_gives_whole_results_from_workers():
    """The hook for compare/bench: (scene, options) pairs on the pool; Results come back whole."""
    scene = tb.load_scene("squeezer-testset")
    runs = [(scene, {"method": "mbd", "rtol": 1e-7, "t_end": 0.005}),
            (scene.to_dict(), {"method": "fe", "dt": 2e-6, "t_end": 0.005}),
            (scene, {"method": "fe", "dt": 1e-5, "kp": 1e8, "t_end": 0.005})]
    got = dict(tb.sweep.map_runs(runs, workers=2))
    direct = tb.simulate(scene, method="fe", dt=2e-6, t_end=0.005)
    assert np.array_equal(got[1].q, direct.q) and np.array_equal(got[1].reaction_force, direct.reaction_force)
    assert got[0].meta["method"] == "mbd" and got[0].t[-1] == 0.005
    assert isinstance(got[2], tb.SolverError) and "above the critical time step" in str(got[2])


def test_a_failed_reference_fails_only_the_error_metrics():
    d = {"sweep": {"scene": "squeezer-testset"}, "set": {"options.t_end": 0.002},
         "grid": {"options.rtol": [1e-5, 1e-6]}, "reference": {"options.rtol": -1.0},
         "metric": [{"final": "body.K1.angle"}, {"name": "err", "error": "body.K1.angle"}]}
    table = tb.sweep(d, workers=1)
    beta = ao.solve([0.002]).phi[0, 0]                                                  # -0.0311 rad
    for r in table.rows():
        assert r["status"] == "failed" and math.isnan(r["err"])
        assert r["error"] == "reference run failed: SolverError: rtol must be a positive number, got -1.0"
        assert abs(r["final(body.K1.angle)"] - beta) < 1e-5                          # the run itself is there


def test_bench_runs_its_study_on_the_sweep_executors(tmp_path):
    """twinbody bench --workers 2: the same work-precision numbers as the serial study (CPU times aside)."""
    from twinbody.studies import bench as bm
    from twinbody.studies.profiles import profile_for

    scene = tb.load_scene("squeezer-testset")
    cfg = bm.BenchConfig.for_profile(profile_for(scene), rtols=(1e-5, 1e-7), formulations=("ggl",),
                                     dts=(4e-6, 1e-5), repeats=2, fe_options={"kp": 1e8})
    serial = bm.bench(scene, cfg, t_end=0.01, cache_dir=tmp_path)
    par = bm.bench(scene, cfg, t_end=0.01, cache_dir=tmp_path, workers=2)
    for a, b in zip(serial.runs, par.runs):
        assert (a.label, a.status, a.steps, a.fevals) == (b.label, b.status, b.steps, b.fevals)
        assert (a.motion, a.reaction, a.energy) == (b.motion, b.reaction, b.energy) or not a.ok
        assert len(b.cpu) == (2 if b.ok else 0)
    assert [r.ok for r in par.runs] == [True, True, True, False]    # dt = 1e-5 s is above kp = 1e8's 5.66e-6 s
    assert "above the critical time step" in par.runs[-1].message
