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
