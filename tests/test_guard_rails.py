"""Guard rails before long work: absurd FE requests are refused with the estimate and how to
override; long ones print their estimate; memory grows with the outputs, not with the steps
(benchmarks/memory.py measures the peak RSS of 0.5 s runs with 1,000 and 100,000 outputs)."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody.solvers import explicit


def test_billions_of_steps_are_refused():
    with pytest.raises(tb.SolverError) as ei:
        tb.simulate("squeezer", method="fe", dt=1e-9, t_end=10.0)
    msg = str(ei.value)
    assert "1e+10 steps of dt = 1e-09 s" in msg and "more than max_steps = 1e+09" in msg
    assert "pass max_steps=" in msg and "--max-steps" in msg


def test_outputs_that_would_not_fit_are_refused():
    with pytest.raises(tb.SolverError, match=r"would not fit: .* outputs \(about [\d.e+]+ MB\).*max_output_bytes"):
        tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.5, output_times=np.linspace(0, 0.5, 400001),
                    max_output_bytes=1e8)


def test_the_override_runs_it(capsys, monkeypatch):
    monkeypatch.setattr(explicit, "LONG_STEPS", 1000)  # this short run counts as long: its estimate is printed
    res = tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.002, max_steps=2000)
    assert res.stats["steps"] == 2000
    err = capsys.readouterr().err
    assert "FE run of scene 'squeezer': 2e+03 steps of dt = 1e-06 s" in err and "outputs (about" in err
    with pytest.raises(tb.SolverError, match=r"more than max_steps = 1e\+03"):
        tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.002, max_steps=1000)


def test_cli_max_steps(tmp_path):
    from twinbody.cli import main

    assert main(["run", "squeezer", "--method", "fe", "--dt", "1e-6", "--t-end", "0.002", "--max-steps", "100",
                 "-q"]) == 1


def test_a_billion_outputs_are_refused_before_anything_is_allocated(tmp_path, time_limit):
    """An output grid of 1e9 points (issue 17, hostile sizes): the grid is made as the run goes, so
    nothing is allocated for it; the MBD run's outputs would take 1.4 TB in memory and 0.7 TB in a
    file, refused at once with the estimate and the ways out. The FE path records at most one
    output per step: the same grid runs in 250,001 rows."""
    scene = tb.load_scene("squeezer")
    scene.output_interval = 1e-9
    with time_limit(60):
        with pytest.raises(tb.SolverError, match=r"would not fit: 1e\+09 outputs .*keep='file'.*max_output_bytes="):
            tb.simulate(scene, t_end=1.0)
        with pytest.raises(tb.SolverError, match=r"run's file would not fit: 1e\+09 outputs .*free space"):
            tb.simulate(scene, t_end=1.0, output=tmp_path / "big.h5", keep="file", max_output_bytes=1e30)
        assert not (tmp_path / "big.h5").exists()
        res = tb.simulate(scene, method="fe", dt=4e-6, t_end=1e-3)
        assert len(res) == 251 and res.t[-1] == 1e-3


def test_an_expression_of_100000_terms_is_refused_before_it_is_read(time_limit):
    scene = tb.load_scene("squeezer")
    scene.torques[0].value = "0.033 + " + " + ".join(f"{k % 7}e-9*t" for k in range(100_000))
    with time_limit(10), pytest.raises(tb.SceneError) as ei:
        tb.simulate(scene, t_end=1e-3)
    msg = str(ei.value)
    assert "torque" in msg and "100,001 terms" in msg and "MAX_EXPRESSION_LENGTH = 20,000" in msg
    assert "table law" in msg and len(msg) < 600  # the expression is not echoed


def test_a_scene_of_100000_bodies_is_refused_before_it_is_compiled(monkeypatch, time_limit):
    """A chain of 100,000 bodies (issue 17, hostile sizes) is refused before anything is built
    for it (model._compile is never reached) on either path, with its counts, what compiling it
    and each MBD output would cost (16 MB an output: t, y, y' over 300,000 coordinates and
    velocities and 2 x 200,000 multipliers), and the override (twinbody.model.MAX_BODIES), which
    lets it through."""
    from twinbody import model

    class Compiled(Exception):
        pass

    def compile_(*args, **kwargs):
        raise Compiled

    monkeypatch.setattr(model, "_compile", compile_)
    scene = tb.load_scene("chain-100000")  # building the Scene: about 1 s
    for method in ("mbd", "fe"):
        with time_limit(10), pytest.raises(tb.SceneError) as ei:
            tb.simulate(scene, method=method)
        msg = str(ei.value)
        assert msg.startswith("scene 'chain-100000': 100,000 bodies and 100,000 joints (300,000 coordinates, "
                              "200,000 constraint rows), more than twinbody.model.MAX_BODIES = 20,000"), msg
        assert "each output of an MBD run 16 MB in memory" in msg and "raise that limit" in msg
    monkeypatch.setattr(model, "MAX_BODIES", 100_000)
    model.check_scene_size(scene)  # (compiling it would take 10 s)
