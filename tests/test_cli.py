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
    h5 = tmp_path / "fo.h5"  # --jacobian reaches the run: its options say so
    assert cli.main(["run", "squeezer-testset", "--formulation", "index1", "--jacobian", "first-order", "--t-end",
                     "0.002", "-o", str(h5), "-q"]) == 0
    assert tb.Result.load(h5).meta["options"]["jacobian"] == "first-order"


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


@pytest.mark.parametrize("args,option", [
    (["run", "squeezer", "--t-end", "-1"], "--t-end"), (["run", "squeezer", "--t-end", "inf"], "--t-end"),
    (["run", "squeezer", "--rtol", "-1"], "--rtol"), (["run", "squeezer", "--atol", "nan"], "--atol"),
    (["run", "squeezer", "--method", "fe", "--dt", "0"], "--dt"),
    (["run", "squeezer", "--method", "fe", "--kp", "-5"], "--kp"),
    (["run", "squeezer", "--method", "fe", "--safety", "5"], "--safety"),
    (["run", "squeezer", "--method", "fe", "--damping-ratio", "-0.1"], "--damping-ratio"),
    (["run", "squeezer", "-o", "x.h5", "--flush-seconds", "-1"], "--flush-seconds"),
    (["run", "squeezer", "--method", "fe", "--max-steps", "0"], "--max-steps"),
    (["compare", "squeezer", "--dt", "4e-6", "-0.5"], "--dt"), (["compare", "squeezer", "--repeats", "0"], "--repeats"),
    (["bench", "squeezer", "--rtols", "1e-6", "0"], "--rtols"), (["bench", "squeezer", "--workers", "0"], "--workers"),
])
def test_bad_numbers_exit_2_naming_the_option(args, option, capsys):
    """Issue 18: these exited 1 from inside a solver, or ran (--t-end inf into an IDA failure,
    --flush-seconds -1 accepted); docs/cli.md says bad input is exit code 2."""
    with pytest.raises(SystemExit) as ei:
        cli.main(args)
    assert ei.value.code == 2
    assert f"argument {option}" in capsys.readouterr().err


def test_unreadable_scenes_exit_2_without_a_traceback(tmp_path, capsys):
    """A non-UTF-8 file, a folder, a scene with no bodies: one 'error:' line each, exit 2 (before:
    UnicodeDecodeError, IsADirectoryError, 'Cannot create cython.array from NULL pointer')."""
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe[scene]\n")
    empty = tmp_path / "empty.toml"
    empty.write_text('[scene]\nname = "empty"\n')
    cases = {binary: "not a text file in UTF-8", tmp_path: "is a folder, not a scene file",
             empty: "body: the scene has no bodies"}
    for path, what in cases.items():
        for cmd in ("check", "run"):
            assert cli.main([cmd, str(path), "-q"]) == 2
            err = capsys.readouterr().err
            assert err.startswith("error: ") and what in err and "Traceback" not in err


def test_outputs_are_checked_before_the_run(tmp_path, capsys):
    """-o with an unknown extension, in a folder that does not exist or cannot be written (/proc),
    --out on a file: exit 2 before anything runs (before: the run went, then the write failed and
    lost it)."""
    (tmp_path / "file").write_text("x")
    for args, what in ((["run", "squeezer-testset", "-o", str(tmp_path / "out.txt")], "unknown output format '.txt'"),
                       (["run", "squeezer-testset", "-o", str(tmp_path / "no" / "x.csv")], "does not exist"),
                       (["run", "squeezer-testset", "-o", "/proc/x.csv"], "cannot write the results file x.csv in /proc"),
                       (["run", "squeezer-testset", "-o", str(tmp_path)], "is a folder"),
                       (["compare", "squeezer-testset", "--out", str(tmp_path / "file")], "exists and is not a folder"),
                       (["compare", "squeezer-testset", "--out", "/proc/report"], "cannot write the report folder"),
                       (["bench", "squeezer-testset", "--cache", "/proc/cache"], "cannot write the reference cache")):
        assert cli.main(args + ["-q"]) == 2
        out = capsys.readouterr()
        assert out.err.startswith("error: ") and what in out.err and out.out == "", (args, out)


def test_check_fe_without_dt_recommends_one(tmp_path, capsys):
    """Issue 18: `check SCENE --method fe` without --dt exited 1 ('e.g. dt=4e-6 for the squeezer').
    Now it prints the step compare would take, and with it the critical step and the limiting joint:
    the squeezer the paper's 4e-6 s (critical 4.4444e-6 s by the dense quadratic eigenproblem, joint
    B), a scene of one's own the planned step (profiles.plan_fe, from an MBD run)."""
    assert cli.main(["check", "squeezer", "--method", "fe", "-q"]) == 0
    out = capsys.readouterr().out
    assert "recommended dt = 4e-06 s, the step `twinbody compare` takes (the paper's step" in out
    assert "critical time step of the model at t0: 4.4444e-06 s" in out and "limited by joint 'B'" in out
    s = tb.Scene("dp", gravity=[0.0, -9.81], t_end=2.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1 / 12, position=[0.5, 0.0], points={"a": [-0.5, 0.0], "b": [0.5, 0.0]})
    s.add_body("bar2", mass=1.0, inertia=1 / 12, position=[1.5, 0.0], points={"a": [-0.5, 0.0]})
    s.add_revolute("j1", "ground", "O", "bar", "a")
    s.add_revolute("j2", "bar", "b", "bar2", "a")
    path = tmp_path / "dp.toml"
    path.write_text(s.to_toml())
    assert cli.main(["check", str(path), "--method", "fe", "-q"]) == 0
    out = capsys.readouterr().out
    from twinbody.studies.profiles import profile_for_run

    dt = profile_for_run(s, 2.0).fe_dts[0]
    assert f"recommended dt = {dt:.3g} s, the step `twinbody compare` takes (FE time step" in out
    assert f"time step used: {dt:.5g} s = 0.900 x critical" in out and "limited by joint" in out


@pytest.mark.parametrize("name", ["SingularPassageWarning", "AccuracyWarning", "AssemblyWarning", "BackendWarning",
                                  "ModelImportWarning"])
def test_every_twinbody_warning_is_one_line(name, capsys):
    """All of twinbody's warnings derive from tb.TwinbodyWarning, which the CLI prints as one
    'warning:' line without Python's file and source line (an importer's warning showed the
    console script's sys.exit(main()) line)."""
    import io

    category = getattr(tb, name)
    assert issubclass(category, tb.TwinbodyWarning)
    buf = io.StringIO()
    cli._show_warning(category("what happened"), category, "/some/file.py", 12, file=buf)
    assert buf.getvalue() == "warning: what happened\n"
