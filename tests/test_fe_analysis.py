"""twinbody.analysis on signals whose answers are known in closed form."""
import numpy as np
import pytest

from twinbody import analysis as an

F = 5432.0   # Hz
A = 3.0      # amplitude


def signal(t):
    return 2.0 + 40.0 * t + A * np.sin(2 * np.pi * F * t + 0.3)


def test_window_mean_is_exact_for_linear_signals():
    t = np.sort(np.random.default_rng(0).uniform(0, 1, 200))
    x = 1.5 - 4.0 * t
    t0, t1 = 0.2345, 0.8765  # between samples
    assert an.window_mean(t, x, t0, t1) == pytest.approx(1.5 - 4.0 * 0.5 * (t0 + t1), rel=1e-13)
    two = an.window_mean(t, np.column_stack([x, 2 * x]), t0, t1)
    assert two.shape == (2,) and two[1] == pytest.approx(2 * two[0], rel=1e-14)
    with pytest.raises(ValueError, match="inside the samples"):
        an.window_mean(t, x, -1.0, 0.5)


def test_moving_average_removes_whole_periods():
    t = np.arange(0, 0.01, 1e-7)
    w = 5 / F
    avg = an.moving_average(t, signal(t), w, edges="nan")
    ok = np.isfinite(avg)
    assert ok.sum() > 0.8 * len(t) and not ok[0] and not ok[-1]
    assert np.max(np.abs(avg[ok] - (2.0 + 40.0 * t[ok]))) < 1e-4 * A
    shrink = an.moving_average(t, signal(t), w)
    assert np.all(np.isfinite(shrink)) and np.allclose(shrink[ok], avg[ok], rtol=0, atol=1e-12)


def test_moving_average_does_not_depend_on_the_sampling():
    t1 = np.arange(0, 0.01, 1e-7)
    t2 = np.unique(np.concatenate([t1[::3], np.random.default_rng(1).uniform(0, 0.01, 5000)]))
    w = 5 / F
    a1 = np.interp(t2, t1, an.moving_average(t1, signal(t1), w))
    a2 = an.moving_average(t2, signal(t2), w)
    inner = (t2 > w) & (t2 < 0.01 - w)
    assert np.max(np.abs(a1 - a2)[inner]) < 2e-3 * A


def test_amplitude_and_frequency_of_a_known_oscillation():
    t = np.arange(0, 0.01, 1e-6)
    x = signal(t)
    w = 5 / F
    assert an.oscillation_amplitude(t, x, w) == pytest.approx(A, rel=0.01)
    assert an.oscillation_amplitude(t, x, w, kind="peak") == pytest.approx(A, rel=0.01)
    assert an.dominant_frequency(t, x, w) == pytest.approx(F, rel=2e-3)
    assert an.dominant_frequency(t, x - 40.0 * t) == pytest.approx(F, rel=2e-3)  # without a window
    two = an.oscillation_amplitude(t, np.column_stack([x, 0.5 * x]), w, 1e-3, 9e-3)
    assert two[1] == pytest.approx(0.5 * two[0], rel=1e-12)
    with pytest.raises(ValueError):
        an.oscillation_amplitude(t, x, 0.02)      # the window never fits


def test_energy_drift():
    t = np.linspace(0, 1, 11)
    E = np.where(t < 0.5, 1.0 + t, 2.0)
    E[-1] = 2.01
    assert an.energy_drift(t, E, 0.6) == pytest.approx(0.005)
