"""The planar pin-in-slot joint (joints/slot2d.hpp) against closed forms: a rod whose end pin slides
in a horizontal slot, released at rest under gravity. The slot's reaction is normal to it (vertical),
so no horizontal force acts: the centre of mass stays on its vertical line, and the rod's angle
follows the one-coordinate equation of motion (Lagrange, x_c fixed, y_c = -(L/2) cos(theta)):

    (I + m a^2 sin^2 th) th'' + m a^2 sin th cos th th'^2 + m g a sin th = 0,   a = L/2,

integrated by scipy (DOP853, rtol 1e-12) as the oracle; the reaction N = m (g + y_c''). The generic
checks (rows, Jacobian, gamma against finite differences; FE generic rows) run over the joint list
in the generic tests."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import twinbody as tb

L, M, G, TH0 = 1.0, 1.0, 9.81, 0.6
I = M * L**2 / 12
A = L / 2
T = np.linspace(0.0, 2.0, 201)


def _scene() -> tb.Scene:
    s = tb.Scene("slot-rod", dimension=2, gravity=[0.0, -G], t_end=2.0)
    s.add_ground_point("O", [0.0, 0.0])
    centre = [A * np.sin(TH0), -A * np.cos(TH0)]
    s.add_body("rod", mass=M, inertia=I, position=centre, angle=TH0, points={"pin": [0.0, A]})
    s.add_joint("slot", "slot", "ground", "rod", point1="O", point2="pin", axis=[1.0, 0.0])
    return s


def _rhs(t, y):
    th, w = y
    s, c = np.sin(th), np.cos(th)
    return [w, -(M * A * A * s * c * w * w + M * G * A * s) / (I + M * A * A * s * s)]


@pytest.fixture(scope="module")
def oracle():
    sol = solve_ivp(_rhs, (0.0, 2.0), [TH0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=T)
    th, w = sol.y
    thdd = np.array([_rhs(0.0, y)[1] for y in sol.y.T])
    ydd = A * (np.cos(th) * w * w + np.sin(th) * thdd)  # y_c = -A cos(th)
    return th, M * (G + ydd)


@pytest.fixture(scope="module")
def mbd():
    return tb.simulate(_scene(), rtol=1e-9, output_times=T)


def test_slot_rod_mbd_against_the_minimal_coordinates(mbd, oracle):
    """MBD (GGL, rtol 1e-9): the angle within 1e-6 rad of the oracle over two swings (global error a
    few hundred x rtol at most); the centre of mass on its vertical line (no horizontal force in the
    equations: x_c'' = 0, which BDF integrates exactly, so rounding alone: 1e-12 m); the pin on the
    slot; the reaction vertical and equal to m (g + y_c'') within 1e-5 of m g; the joint's
    coordinates the pin's travel along the slot and the rod's rotation."""
    th, N = oracle
    b = mbd.body("rod")
    assert np.max(np.abs(b.angle - th)) < 1e-6
    assert np.ptp(b.position[:, 0]) < 1e-12
    f = mbd.joint("slot").force
    assert np.max(np.abs(f[:, 0])) < 1e-9 * M * G
    assert np.max(np.abs(f[:, 1] - N)) < 1e-5 * M * G
    c = mbd.joint("slot").coordinates
    pin_x = b.position[:, 0] - A * np.sin(b.angle)  # the pin's x = its travel along the slot from O
    assert np.max(np.abs(c[:, 0] - pin_x)) < 1e-12 and np.max(np.abs(c[:, 1] - b.angle)) < 1e-12
    assert np.ptp(mbd.energy.balance) < 1e-6 * M * G * L


def test_slot_rod_fe_is_second_order(oracle):
    """FE (the penalty planned from dt): the angle's error against the oracle falls as dt^2 (the
    central-difference step and the penalty's compliance, kp ~ 1/dt^2): the ratio for dt halved
    between 3.5 and 4.5 (4 for second order); the reaction stays vertical (the penalty force along
    n)."""
    th, _ = oracle
    err = []
    for dt in (2e-4, 1e-4):
        r = tb.simulate(_scene(), method="fe", dt=dt, output_times=T)
        err.append(np.max(np.abs(r.body("rod").angle - th)))
        assert np.max(np.abs(r.joint("slot").force[:, 0])) < 1e-9 * M * G
    assert 3.5 < err[0] / err[1] < 4.5
