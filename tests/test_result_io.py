"""Result files: HDF5 (everything, with metadata) round trip, and CSV (columns with units)."""
from __future__ import annotations

import csv
import json
import tomllib

import h5py
import numpy as np
import pytest

import twinbody as tb
from twinbody.result import COORDINATE_LABELS

GRID = tuple(k / 10000 for k in range(301))


@pytest.fixture(scope="module")
def res(mbd_run):
    return mbd_run("squeezer-testset", output_times=GRID, rtol=1e-8)


def test_hdf5_round_trip(res, tmp_path):
    path = res.save(tmp_path / "run.h5")
    back = tb.Result.load(path)
    for k in tb.Result._ARRAYS:
        a, b = getattr(res, k), getattr(back, k)
        assert a.shape == b.shape and np.array_equal(a, b), k
    for k in ("kinetic", "potential", "work", "dissipated", "penalty"):
        assert np.array_equal(getattr(res.energy, k), getattr(back.energy, k)), k
    assert back.names == res.names
    assert back.joint_rows == res.joint_rows
    assert back.stats == json.loads(json.dumps(res.stats))
    assert back.meta == json.loads(json.dumps(res.meta))
    # the views by name read the same numbers
    assert np.array_equal(back.body("K3").angular_acceleration, res.body("K3").angular_acceleration)
    assert np.array_equal(back.joint("B").force, res.joint("B").force)
    assert np.array_equal(back.spring("spring").force, res.spring("spring").force)
    assert np.array_equal(back.energy.total, res.energy.total)
    assert np.array_equal(back.constraint_violation, res.constraint_violation)


def test_hdf5_metadata(res, tmp_path):
    path = res.save(tmp_path / "run.h5")
    with h5py.File(path, "r") as f:
        meta = json.loads(f.attrs["meta"])
        units = json.loads(f.attrs["units"])
        stats = json.loads(f.attrs["stats"])
    scene = tb.load_scene("squeezer-testset")
    assert meta["scene"] == "squeezer-testset"
    assert meta["scene_hash"] == scene.content_hash()
    assert meta["version"] == tb.__version__
    assert (meta["method"], meta["formulation"], meta["rtol"], meta["linear_solver"]) == ("mbd", "ggl", 1e-8, "dense")
    assert meta["baumgarte"] == [0.0, 0.0] and meta["t_end"] == 0.03 and meta["status"] == "ok"
    # the scene itself travels with the result, and is the same scene
    again = tb.Scene.from_dict(tomllib.loads(meta["scene_toml"]))
    assert again.content_hash() == scene.content_hash()
    assert units["t"] == "s" and units["reaction_force"] == "N" and units["energy"] == "J"
    assert stats["steps"] == res.stats["steps"] and "cpu_time" in stats


def test_csv_has_units_and_the_same_numbers(res, tmp_path):
    path = res.save(tmp_path / "run.csv")
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], float)
    cols = res.columns()
    assert header == list(cols)
    assert all(h.endswith("]") and " [" in h for h in header), [h for h in header if not h.endswith("]")]
    for h in ("t [s]", "K1.angle [rad]", "K3.ax [m/s^2]", "joint B.Fx [N]", "spring spring.force [N]",
              "drive drive.power [W]", "energy.total [J]", "constraint_violation [m]"):
        assert h in header
    assert body.shape == (len(res.t), len(header))
    for j, (name, values) in enumerate(cols.items()):
        assert np.array_equal(body[:, j], values), name        # repr() floats: exact
    # the CSV and the HDF5 file hold the same numbers
    back = tb.Result.load(res.save(tmp_path / "run.h5"))
    assert np.array_equal(body[:, header.index("joint B.Fy [N]")], back.joint("B").force[:, 1])
    assert np.array_equal(body[:, header.index("K5.angle [rad]")], back.body("K5").angle)


def test_unknown_format(res, tmp_path):
    with pytest.raises(tb.TwinbodyError, match=r"unknown output format '.txt'"):
        res.save(tmp_path / "run.txt")


@pytest.mark.parametrize("case", ["squeezer-mbd", "robot-fe", "particles"])
def test_csv_reads_back(case, tmp_path):
    """Issue 18: Result.load('x.csv') failed. It reads back what the columns hold, exactly (repr
    floats): bodies of every kind, joint reactions (spatial: moments too), joint coordinates (the
    joint types follow from them), violations, springs, drives and energies; the rest is NaN (no
    multiplier rows) and named in meta['not_in_csv']."""
    import warnings

    from test_particles import _mixed_planar

    if case == "squeezer-mbd":
        res = tb.simulate("squeezer-testset", rtol=1e-6, t_end=0.005, output_times=np.linspace(0, 0.005, 11))
    elif case == "robot-fe":
        res = tb.simulate("robot", method="fe", dt=3.75e-5, t_end=0.01, output_times=np.linspace(0, 0.01, 11))
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", tb.AssemblyWarning)
            res = tb.simulate(_mixed_planar(), t_end=0.05, assembly="accept")
    back = tb.Result.load(res.save(tmp_path / "run.csv"))
    assert back.names["bodies"] == res.names["bodies"] and back.body_kinds == res.body_kinds
    assert back.body_layout == res.body_layout and back.names["drives"] == res.names["drives"]
    # a CSV names a joint's type by its coordinate columns: types without coordinates are "unknown"
    assert back.names["joint_types"] == [t if COORDINATE_LABELS.get(t) else "unknown" for t in res.names["joint_types"]]
    assert np.array_equal(back.t, res.t) and np.array_equal(back.q, res.q) and np.array_equal(back.v, res.v)
    for j in res.names["joints"]:
        for attr in ("force", "torque", "violation", "coordinates"):
            assert np.array_equal(getattr(back.joint(j), attr), getattr(res.joint(j), attr)), (j, attr)
        assert back.joint(j).multipliers.shape == (len(res.t), 0)
    for sp in res.names["springs"]:
        assert np.array_equal(back.spring(sp).force, res.spring(sp).force)
        assert np.all(np.isnan(back.spring(sp).rate))
    for d in res.names["drives"]:  # each drive's value and its power (W), a column each
        assert np.array_equal(back.drive(d), res.drive(d)) and np.array_equal(back.power(d), res.power(d))
    for k in ("kinetic", "potential", "work", "dissipated", "penalty", "total", "balance"):
        assert np.array_equal(getattr(back.energy, k), getattr(res.energy, k)), k
    assert back.meta["format"] == "csv" and "multipliers" in back.meta["not_in_csv"]
    assert np.array_equal(back.columns()["t [s]"], res.columns()["t [s]"])
    with pytest.raises(tb.TwinbodyError, match="not a twinbody results file"):
        (tmp_path / "other.csv").write_text("a,b\n1,2\n")
        tb.Result.load(tmp_path / "other.csv")


def test_no_body_named_says_body(res):
    with pytest.raises(tb.TwinbodyError, match=r"no body named 'K9' in this result; bodies: \['K1'"):
        res.body("K9")
    with pytest.raises(tb.TwinbodyError, match=r"no spring named 'x'"):
        res.spring("x")
