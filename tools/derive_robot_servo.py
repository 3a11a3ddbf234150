#!/usr/bin/env python3
"""Write the built-in scene robot-servo: the paper's robot driven by PD servos that track its
joint trajectories instead of by the published force laws.

    python3 tools/derive_robot_servo.py           # (re)write python/twinbody/scenes/robot-servo.toml
    python3 tools/derive_robot_servo.py --check   # verify the committed file; exit 1 if it differs

The reference trajectories Z1(t), GA1(t), Y2(t), AL3(t) are the benchmark's motion under its force
laws, from the independent minimal-coordinate oracle's equations (tests/oracles/robot.py, scipy
DOP853 at 1e-12 with dense output, restarted at the laws' jumps), fitted on each of the pieces
SEGMENTS (the jumps at 0.5 and 1.5 s are piece boundaries) by a polynomial of degree DEGREE in the
piece's local time (least squares on 201 Chebyshev points); the rate reference is that
polynomial's derivative. The largest fit residual is printed (and checked below
FIT_TOL). Each actuator becomes

    value = -kp (q - q_ref(t)) - kd (qd - qd_ref(t))

with kp = m w^2, kd = 2 m w (critical damping, w = OMEGA rad/s) for the coordinate's effective
mass or inertia m (EFFECTIVE below; the base rotation's grows tenfold as the arm extends: its
largest value over the motion, so that the loop is critically damped there and overdamped before,
never oscillatory). The arm's rotation BE2 stays unactuated, as in the
benchmark.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
from oracles import robot as oracle  # noqa: E402  (the independent minimal-coordinate model)

import twinbody as tb  # noqa: E402
from generated import write_or_check  # noqa: E402  (tools/generated.py)

TARGET = REPO / "python" / "twinbody" / "scenes" / "robot-servo.toml"
DEGREE = 9
FIT_TOL = 1e-8     # m or rad: largest residual of a fit accepted
OMEGA = 100.0      # rad/s: each servo loop's natural frequency (critically damped)
SEGMENTS = tuple((0.25 * k, 0.25 * (k + 1)) for k in range(8))
# actuator -> (joint coordinate it reads, oracle coordinate, effective mass / inertia; None: the
# base rotation's, computed): base z: the three bodies (500 kg); arm y: bodies 2 and 3 (250 kg);
# wrist about x: 4 + 100 C^2 kg m^2; base rotation about z: 90 + 13 + 150 Y2^2 + 4.3 + 100 (Y2 + L + C)^2
EFFECTIVE = {"F1Z": ("q('base', 0)", "qd('base', 0)", 0, 500.0),
             "L1Z": ("q('base', 1)", "qd('base', 1)", 1, None),
             "F2Y": ("q('arm', 0)", "qd('arm', 0)", 2, 250.0),
             "L3X": ("q('wrist')", "qd('wrist')", 4, 4.25)}


def base_inertia(y2: float) -> float:
    return 90.0 + 13.0 + 150.0 * y2 ** 2 + 4.3 + 100.0 * (y2 + 0.55) ** 2

HEADER = """\
# The spatial robot of the paper's Benchmark Problem 2 (robot.toml) driven by PD servos that track
# its joint trajectories (the motion the published force laws produce) instead of by those laws:
# each actuator is -kp (q - q_ref(t)) - kd (qd - qd_ref(t)), critically damped at {omega:g} rad/s.
# q_ref: the independent oracle's motion (tests/oracles/robot.py) fitted per interval between the
# laws' jumps by polynomials of degree {degree} in the interval's local time (largest residual
# {resid:.2g} m or rad). Each actuator's reference is the published law it replaces (twinbody compare
# robot-servo shows the servo forces beside it). Written by tools/derive_robot_servo.py; regenerate
# with it, verify with --check.
"""


def _motion():
    """The oracle's motion as dense output: a function of t (0 <= t <= 2) giving q (5,)."""
    from scipy.integrate import solve_ivp

    y0 = np.concatenate([*oracle.initial_state(), [0.0]])
    pieces = []
    for phase, (a, b) in enumerate(((0.0, 0.5), (0.5, 1.5), (1.5, 2.0))):
        r = solve_ivp(oracle._rhs(phase), (a, b), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        pieces.append((a, b, r.sol))
        y0 = r.y[:, -1]
    return lambda t: next(sol for a, b, sol in pieces if a <= t <= b)(t)[:5]


def _fits():
    """Per actuator and segment: the polynomial coefficients (local time, low order first)."""
    motion = _motion()
    out, worst = {}, 0.0
    for name, (_, _, k, _) in EFFECTIVE.items():
        out[name] = []
        for t0, t1 in SEGMENTS:
            ts = t0 + (t1 - t0) * 0.5 * (1 - np.cos(np.pi * np.arange(201) / 200))
            q = np.array([motion(t)[k] for t in ts])
            p = np.polynomial.Polynomial.fit(ts - t0, q, DEGREE).convert()
            worst = max(worst, float(np.max(np.abs(p(ts - t0) - q))))
            out[name].append(p.coef)
    return out, worst


def _poly(c, t0: float) -> str:
    tau = "t" if t0 == 0.0 else f"(t - {t0!r})"
    terms = [repr(float(c[0]))] + [f"({float(a)!r})*{tau}" + (f"^{i}" if i > 1 else "")
                                   for i, a in enumerate(c[1:], start=1)]
    return " + ".join(terms)


def text() -> tuple[str, float]:
    fits, worst = _fits()
    motion = _motion()
    y2_max = max(motion(t)[2] for t in np.linspace(0.0, 2.0, 401))
    s = tb.load_scene("robot")
    s.name = "robot-servo"
    s.description = "the robot driven by PD servos tracking the benchmark's joint trajectories"
    for a in s.actuators:
        q, qd, _, m = EFFECTIVE[a.name]
        m = round(base_inertia(y2_max)) if m is None else m
        kp, kd = m * OMEGA ** 2, 2.0 * m * OMEGA
        pieces = []
        for (t0, _), c in zip(SEGMENTS, fits[a.name]):
            dc = np.polynomial.Polynomial(c).deriv().coef
            pieces.append([t0, f"-{kp!r}*({q} - ({_poly(c, t0)})) - {kd!r}*({qd} - ({_poly(dc, t0)}))"])
        a.reference = a.value  # the published force law the servo replaces: the compare report's reference
        a.value = {"piecewise": pieces}
    return HEADER.format(omega=OMEGA, degree=DEGREE, resid=worst) + s.to_toml(), worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="verify the committed file (exit 1 if it differs)")
    args = ap.parse_args(argv)
    t, worst = text()
    print(f"largest fit residual {worst:.3g} (limit {FIT_TOL:g})")
    if worst > FIT_TOL:
        print("the polynomial fits are not accurate enough: raise DEGREE")
        return 1
    tb.Scene.from_dict(__import__("tomllib").loads(t)).validate()
    return write_or_check(TARGET, t, args.check, __file__)


if __name__ == "__main__":
    sys.exit(main())
