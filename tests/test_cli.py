"""The ``twinbody`` command line: scenes, run (writes loadable files), check, exit codes."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import twinbody as tb
from twinbody import cli


def test_scenes_lists_the_built_ins():
    out = subprocess.run([sys.executable, "-m", "twinbody.cli", "scenes"], capture_output=True, text=True,
                         check=True).stdout
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert "squeezer" in names and "squeezer-testset" in names
    assert "paper scenario" in out and "IVP test-set problem" in out


def test_run_writes_a_loadable_hdf5_file(tmp_path, capsys, mbd_run):
    out = tmp_path / "out.h5"
    assert cli.main(["run", "squeezer-testset", "-o", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "squeezer-testset: mbd t = 0..0.03 s" in text and f"written {out}" in text
    res = tb.Result.load(out)
    assert res.meta["scene"] == "squeezer-testset" and res.meta["rtol"] == 1e-6
    ref = mbd_run("squeezer-testset", rtol=1e-6)                 # the CLI's defaults
    assert np.array_equal(res.t, ref.t) and np.array_equal(res.q, ref.q)
    assert f"{res.stats['steps']} steps" in text


def test_run_options_and_csv(tmp_path):
    out = tmp_path / "out.csv"
    assert cli.main(["run", "squeezer-testset", "--rtol", "1e-7", "--formulation", "index1", "--t-end", "0.01",
                     "-o", str(out), "-q"]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "t [s]" and "K1.angle [rad]" in header
    t = np.loadtxt(out, delimiter=",", skiprows=1)[:, 0]
    assert t[0] == 0.0 and t[-1] == 0.01


def test_check(capsys):
    assert cli.main(["check", "squeezer"]) == 0
    assert "7 bodies, 10 joints, 1 springs, 1 drives): valid" in capsys.readouterr().out


def test_bad_scene_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    text = tb.load_scene("squeezer-testset").to_toml().replace("mass = 0.02373", "mass = -0.02373")
    path.write_text(text)
    assert cli.main(["run", str(path), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(path) in err and "body[2].mass" in err
    assert cli.main(["check", str(tmp_path / "missing.toml")]) == 2


def test_solver_failure_exits_1_and_writes_partial(tmp_path, capsys, time_limit):
    scene = tb.load_scene("squeezer-testset")
    scene.torques[0].value = {"piecewise": [[0.0, 0.033], [0.01, 1e12]]}  # IDA cannot restart past the jump
    path = tmp_path / "nan.toml"
    path.write_text(scene.to_toml())
    out = tmp_path / "partial.h5"
    with time_limit(60):
        assert cli.main(["run", str(path), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "error: IDA failed at t = 0.01 s" in err and "partial results up to t = " in err
    part = tb.Result.load(out)
    assert part.meta["status"] == "failed" and 0.0095 < part.t[-1] <= 0.01


def test_bad_option_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as ei:
        cli.main(["run", "squeezer", "--formulation", "index2"])
    assert ei.value.code == 2
    assert "invalid choice: 'index2'" in capsys.readouterr().err


def test_run_prints_twinbody_warnings_as_one_line(tmp_path, capsys):
    """The MBD path's warnings (here: the four-bar chain's first 2 singular passages, at 0.7216 and
    1.244 s by the passage monitor) reach the terminal as one 'warning:' line, without a traceback
    location."""
    out = tmp_path / "fb.csv"
    assert cli.main(["run", "four-bar-chain", "--t-end", "2", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    line, = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert "passed 2 singular configuration(s)" in line and "0.7216, 1.244 s" in line
    assert "cli.py" not in err and out.exists()
