"""`twinbody bench`: the work-precision study (speed against error), on the short IVP test-set scene.

The data must be monotone where they must: the MBD (GGL) motion error falls as rtol falls and the
FE motion error falls as dt falls. The reference (MBD, GGL, rtol 1e-11) is checked against the
independent minimal-coordinate oracle, and it is computed once and then taken from the cache.
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

import twinbody as tb
from twinbody import bench as bm, cli
from twinbody.profiles import profile_for
from oracles import andrews as ao

RTOLS = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
DTS = (8e-6, 4e-6, 2e-6, 1e-6, 5e-7)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    scene = tb.load_scene("squeezer-testset")
    cfg = bm.BenchConfig.for_profile(profile_for(scene), rtols=RTOLS, formulations=("ggl",), dts=DTS, repeats=2)
    return bm.bench(scene, cfg, cache_dir=cache), cache


def test_mbd_error_falls_with_rtol(study):
    """Measured (rad, crank angle, max over 0.03 s): 1.9e-3, 2.6e-5, 1.7e-5, 2.9e-6, 3.9e-7, 2.4e-8
    (-march=native build: 2.2e-3, 1.2e-4, 1.8e-5, 2.3e-6, 4.0e-7, 2.4e-8).
    (At rtol 1e-4 the error is 1.8e-3, below the 1e-5 run's: loose tolerances are not ordered.)"""
    b, _ = study
    mbd = [r for r in b.runs if r.path == "MBD"]
    assert [r.rtol for r in mbd] == list(RTOLS) and all(r.ok for r in mbd)
    err = [r.motion for r in mbd]
    assert all(a > b for a, b in zip(err, err[1:])), err
    assert err[-1] < 1e-7
    assert all(a > b for a, b in zip([r.reaction for r in mbd], [r.reaction for r in mbd][1:]))


def test_fe_error_falls_with_dt(study):
    """Measured (rad): 1.7e-2, 4.1e-3, 9.8e-4, 2.4e-4, 5.9e-5: second order in dt (ratio about 4 per
    halving); the reaction error (time averages) and the energy drift fall too."""
    b, _ = study
    fe = [r for r in b.runs if r.path == "FE"]
    assert [r.dt for r in fe] == list(DTS) and all(r.ok for r in fe)
    for key in ("motion", "reaction", "energy"):
        e = [getattr(r, key) for r in fe]
        assert all(a > b for a, b in zip(e, e[1:])), (key, e)
    ratios = np.array([r.motion for r in fe[:-1]]) / np.array([r.motion for r in fe[1:]])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios
    assert all(len(r.cpu) == 2 and r.steps == round(0.03 / r.dt) == r.fevals for r in fe)


def test_matching_answers_the_papers_question(study):
    """Which FE dt gives the MBD motion accuracy at a given rtol, and what each costs."""
    b, _ = study
    rows = {m["rtol"]: m for m in bm.matching(b)}
    # MBD rtol 1e-8: 2.3e-6 .. 2.9e-6 rad, 20x below FE 5e-7 (5.9e-5), the smallest dt here. (At
    # rtol 1e-6 the error is 2.6e-5 or 1.2e-4 depending on the build's rounding (FMA contraction
    # changes IDA's step sequence): not a stable example.)
    m = rows[1e-8]
    assert m["fe_dt"] is None and "more accurate" in m["note"]
    m = rows[1e-5]                     # 1.9e-3 .. 2.2e-3: between FE 4e-6 (4.1e-3) and 2e-6 (9.8e-4)
    assert 2e-6 < m["fe_dt"] < 4e-6 and m["fe_cpu"] > 0 and m["ratio"] == pytest.approx(m["mbd_cpu"] / m["fe_cpu"])


def test_reference_against_the_oracle(study):
    """The reference (MBD, GGL, rtol 1e-11) against the minimal-coordinate oracle (scipy DOP853,
    rtol 1e-12) on the study's grid, all seven absolute angles. Measured: 3.8e-9 rad."""
    b, _ = study
    ref = b.reference
    ts = b.grids.coarse
    sol = ao.solve(ts)
    phi = np.column_stack([ref.body(f"K{i}").angle[[ref.at(t) for t in ts]] for i in range(1, 8)])
    assert np.max(np.abs(phi - sol.phi)) < 5e-8
    assert b.reference_info["rtol"] == 1e-11 and not b.reference_info["cached"]


def test_peers_on_the_work_precision_plot(study):
    """bench.add_peers (twinbody bench --peers): every installed peer at its settings for the scene,
    its motion error against the study's reference on its own output times. That reference is
    within 5e-8 rad of the oracle (above), so the peer's error against the oracle is the same
    to 5e-8; the plot's motion panel gets one series per peer."""
    from twinbody import peers

    b, _ = study
    b.peers, b.peer_note = [], ""
    bm.add_peers(b)
    want = [(p, st) for p in peers.available() for st in peers.settings(p, "squeezer-testset")]
    assert [pt.peer for pt in b.peers] == [p for p, _ in want] == ["mujoco", "mujoco", "exudyn", "exudyn"]
    assert b.peer_note == ""
    r = peers.run("mujoco", "squeezer-testset", ("RK4", 3e-5), repeats=1)
    against_oracle = float(np.max(np.abs(r.y[:, 0] - ao.solve(r.t).phi[:, 0])))
    assert abs(b.peers[0].motion - against_oracle) < 5e-8
    assert all(len(pt.cpu) == 2 and pt.motion > 0 for pt in b.peers)
    fig = bm.wp_figure(b)
    labels = [s.label for s in fig.rows[0][0].series]
    assert "MuJoCo" in labels and "Exudyn" in labels
    assert any(t.key == "bench-peers" for t in bm.bench_sections(b)[0].tables)


def test_peers_need_a_builtin_scene(study):
    b, _ = study
    other = bm.Bench(tb.load_scene("pendulum"), b.profile, b.config, b.t_end, b.grids, b.reference,
                     b.reference_info, [])
    bm.add_peers(other)
    assert other.peers == [] and "no peer models scene 'pendulum'" in other.peer_note


def test_reference_is_cached(study):
    b, cache = study
    files = list(cache.glob("reference-squeezer-testset-*.h5"))
    assert len(files) == 1 and b.reference_info["path"] == str(files[0])
    cfg = b.config
    again, info = bm.reference(b.scene, b.profile, cfg, b.t_end, b.grids, cache)
    assert info["cached"] and info["key"] == b.reference_info["key"]
    assert np.array_equal(again.q, b.reference.q)
    # another end time (or scene content, or version) is another key
    g = bm.bench_grids(b.profile, 0.01, cfg.windows)
    _, other = bm.reference(b.scene, b.profile, cfg, 0.01, g, cache)
    assert not other["cached"] and other["key"] != info["key"]


def test_a_failed_run_is_recorded_and_the_rest_go_on(tmp_path):
    """kp fixed at 1e9 N/m: dt = 1e-4 s is above its critical step and fails at once, 1e-6 runs."""
    scene = tb.load_scene("squeezer-testset")
    cfg = bm.BenchConfig(rtols=(1e-6,), formulations=("ggl",), dts=(1e-4, 1e-6), repeats=1, windows=4,
                         fe_options={"kp": 1e9})
    b = bm.bench(scene, cfg, t_end=0.004, cache_dir=tmp_path)
    st = {r.label: r for r in b.runs}
    assert st["FE dt 0.0001 s"].status == "failed" and "critical" in st["FE dt 0.0001 s"].message
    assert st["FE dt 1e-06 s"].ok and st["MBD ggl rtol 1e-06"].ok
    assert b.failed == [st["FE dt 0.0001 s"]]


def test_cli_bench_writes_the_report(tmp_path):
    out = tmp_path / "b"
    code = cli.main(["bench", "squeezer-testset", "--t-end", "0.01", "--rtols", "1e-5", "1e-7", "--formulations",
                     "ggl", "index1", "--dts", "4e-6", "2e-6", "--repeats", "3", "--cache", str(tmp_path / "c"),
                     "--out", str(out), "-q"])
    assert code == 0
    assert (out / "figures" / "bench-work-precision.png").stat().st_size > 10_000
    with open(out / "tables" / "bench-runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and all(r["status"] == "ok" and r["repeats"] == "3" for r in rows)
    assert all(float(r["CPU min [s]"]) <= float(r["CPU median [s]"]) <= float(r["CPU max [s]"]) for r in rows)
    page = (out / "index.html").read_text()
    assert "data:image/png;base64," in page and "Intel" in page or "cpu" in page



def test_bench_runs_the_native_driver(tmp_path, monkeypatch):
    """Its MBD runs and its reference go through the native IDA driver, not scikit-sundae: with the
    scikit-sundae integrator made unusable the study still finishes (the compare report's fixture,
    tests/test_compare.py, checks the same)."""
    from twinbody.solvers import ida_backends

    def refuse(*a, **k):
        raise AssertionError("the scikit-sundae path was used")

    monkeypatch.setattr(ida_backends.SksundaeIntegrator, "__init__", refuse)
    cfg = bm.BenchConfig(rtols=(1e-6,), formulations=("ggl", "index1"), dts=(1e-6,), repeats=1, windows=4)
    b = bm.bench(tb.load_scene("squeezer-testset"), cfg, t_end=0.002, cache_dir=tmp_path)
    assert len(b.runs) == 3 and all(r.ok for r in b.runs)
