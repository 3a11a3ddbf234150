"""Signal analysis for comparing the two paths: moving averages, oscillation amplitude, dominant
frequency, energy drift.

The FE path's joint reactions oscillate at the penalty frequency about the MBD reaction (paper,
Figs. 6-7: "the time average of the forces predicted using FE is very close to the forces
predicted by MBD"); these helpers take the time average over a stated window, the oscillation
about it and its frequency. Signals are sampled at times ``t`` (s, increasing, not necessarily
uniform); a signal is (n,) or (n, k) with time along axis 0. Averages are time averages of the
piecewise-linear interpolant (trapezoidal rule), so they do not depend on the sampling.
:func:`nice_step` rounds a step to 1, 2 or 5 x 10^k (the comparison's time grid, the view's scale bar).
"""
from __future__ import annotations

import math

import numpy as np


def _cumulative(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """I(t_i) = integral of the piecewise-linear x from t_0 to t_i (axis 0)."""
    dt = np.diff(t).reshape((-1,) + (1,) * (x.ndim - 1))
    inc = 0.5 * dt * (x[1:] + x[:-1])
    return np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(inc, axis=0)])


def _integral_at(t: np.ndarray, x: np.ndarray, I: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Integral from t_0 to tau of the piecewise-linear x (tau inside [t_0, t_-1])."""
    k = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2)
    h = (tau - t[k]).reshape((-1,) + (1,) * (x.ndim - 1))
    dt = (t[k + 1] - t[k]).reshape(h.shape)
    slope = (x[k + 1] - x[k]) / np.where(dt > 0, dt, 1.0)
    return I[k] + h * x[k] + 0.5 * h * h * slope


def window_mean(t, x, t0: float, t1: float) -> np.ndarray:
    """Time average of x over [t0, t1] (within the sampled range)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if not (t[0] <= t0 < t1 <= t[-1]):
        raise ValueError(f"window [{t0:g}, {t1:g}] s must lie inside the samples [{t[0]:g}, {t[-1]:g}] s")
    I = _cumulative(t, x)
    a, b = _integral_at(t, x, I, np.array([t0, t1]))
    return (b - a) / (t1 - t0)


def moving_average(t, x, window: float, *, edges: str = "shrink") -> np.ndarray:
    """Centred moving time average of x over ``window`` seconds: mean over [t - w/2, t + w/2].

    ``edges``: "shrink" truncates the window at the ends of the record (the average over what is
    there), "nan" gives NaN where the full window does not fit."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if not window > 0:
        raise ValueError(f"window must be > 0 s, got {window!r}")
    if edges not in ("shrink", "nan"):
        raise ValueError("edges must be 'shrink' or 'nan'")
    I = _cumulative(t, x)
    lo, hi = t - 0.5 * window, t + 0.5 * window
    full = (lo >= t[0]) & (hi <= t[-1])
    lo_c, hi_c = np.clip(lo, t[0], t[-1]), np.clip(hi, t[0], t[-1])
    span = (hi_c - lo_c).reshape((-1,) + (1,) * (x.ndim - 1))
    avg = (_integral_at(t, x, I, hi_c) - _integral_at(t, x, I, lo_c)) / np.where(span > 0, span, 1.0)
    if edges == "nan":
        avg = np.where(full.reshape(span.shape), avg, np.nan)
    return avg


def oscillation(t, x, window: float, t0: float | None = None, t1: float | None = None):
    """The part of x that oscillates about its moving average (window seconds), on [t0, t1]
    (default: wherever the full window fits). Returns (times, deviation)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    avg = moving_average(t, x, window, edges="nan")
    sel = np.isfinite(avg).all(axis=tuple(range(1, x.ndim))) if x.ndim > 1 else np.isfinite(avg)
    if t0 is not None:
        sel &= t >= t0
    if t1 is not None:
        sel &= t <= t1
    if sel.sum() < 2:
        raise ValueError("no samples where the averaging window fits; use a longer record or a shorter window")
    return t[sel], (x - avg)[sel]


def oscillation_amplitude(t, x, window: float, t0: float | None = None, t1: float | None = None, *,
                          kind: str = "rms") -> np.ndarray:
    """Amplitude of the oscillation of x about its moving average over [t0, t1].

    ``kind="rms"`` (default): sqrt(2) x the RMS deviation (the amplitude of a sinusoid with that RMS;
    robust against single samples); ``kind="peak"``: the largest absolute deviation."""
    ts, dev = oscillation(t, x, window, t0, t1)
    if kind == "peak":
        return np.max(np.abs(dev), axis=0)
    if kind != "rms":
        raise ValueError("kind must be 'rms' or 'peak'")
    I = _cumulative(ts, dev ** 2)
    return np.sqrt(2.0 * I[-1] / (ts[-1] - ts[0]))


def dominant_frequency(t, x, window: float | None = None, t0: float | None = None, t1: float | None = None) -> float:
    """Frequency (Hz) of the largest peak of the spectrum of x on [t0, t1] (1-D x).

    With ``window``, the moving average over that window is removed first (the oscillation about
    it); otherwise only the mean. Non-uniform samples are resampled to their median spacing. A Hann
    taper and a parabolic fit through the peak bin and its neighbours refine the estimate."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if x.ndim != 1:
        raise ValueError("dominant_frequency takes a 1-D signal")
    if window is not None:
        t, x = oscillation(t, x, window, t0, t1)
    else:
        sel = np.ones(len(t), bool)
        if t0 is not None:
            sel &= t >= t0
        if t1 is not None:
            sel &= t <= t1
        t, x = t[sel], x[sel] - np.mean(x[sel])
    h = float(np.median(np.diff(t)))
    n = int(round((t[-1] - t[0]) / h)) + 1
    if n < 8:
        raise ValueError("too few samples for a spectrum")
    tu = t[0] + h * np.arange(n)
    xu = np.interp(tu, t, x)
    xu = (xu - xu.mean()) * np.hanning(n)
    spec = np.abs(np.fft.rfft(xu))
    spec[0] = 0.0
    k = int(np.argmax(spec))
    shift = 0.0
    if 0 < k < len(spec) - 1:
        a, b, c = np.log(spec[k - 1] + 1e-300), np.log(spec[k] + 1e-300), np.log(spec[k + 1] + 1e-300)
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
    return float((k + shift) / (n * h))


def energy_drift(t, energy, t_from: float) -> float:
    """Largest |E(t) - E(t_from)| / |E(t_from)| over t >= t_from (E sampled at t, t_from a sample)."""
    t, E = np.asarray(t, float), np.asarray(energy, float)
    k = int(np.argmin(np.abs(t - t_from)))
    ref = E[k]
    return float(np.max(np.abs(E[k:] - ref)) / abs(ref))


# ------------------------------------------------------------------------------------ grids
def nice_step(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above x."""
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0 ** e <= x * (1 + 1e-12):
            return m * 10.0 ** e
    return 10.0 ** e
