"""The peers (twinbody/peers/: MuJoCo, Exudyn, Drake) model the benchmarks they are compared on:
checked against the independent oracles of tests/oracles/, never against twinbody.

A model error (a wrong inertia, point, axis or drive) shows as an error that does not shrink with
the step at the method's order; a correct model converges to the oracle at that order. The robot's
drives change in time: MuJoCo holds each force at its step average (second order whatever the
integrator), Drake evaluates them in every stage (RK5 order 5, BS3 order 3), Exudyn's
generalized-alpha is second order. Halving the step then divides the error by 2^p, within a
factor 1.5 (pre-asymptotic) either way; measured ratios in the tests' docstrings.
"""
from __future__ import annotations

import numpy as np
import pytest

from twinbody import peers
from oracles import andrews, robot

ROBOT_GRID = peers.robot_grid(2.0)


@pytest.fixture(scope="module")
def robot_ref():
    return robot.solve(ROBOT_GRID).q


def robot_error(peer, setting, ref):
    r = peers.run(peer, "robot", setting, repeats=1)
    assert np.allclose(r.t, ROBOT_GRID, rtol=0, atol=1e-12)
    return float(np.max(np.abs(r.y - ref)))


@pytest.mark.parametrize("peer, coarse, fine, order", [
    ("mujoco", ("RK4", 2e-3), ("RK4", 1e-3), 2),             # measured ratio 4.00
    ("drake", ("BS3", 0.05, None), ("BS3", 0.025, None), 3),  # 8.03
    ("exudyn", ("GA", 1e-2), ("GA", 5e-3), 2),                # 4.00
])
def test_robot_peer_converges_to_the_oracle_at_its_order(peer, coarse, fine, order, robot_ref):
    e1, e2 = robot_error(peer, coarse, robot_ref), robot_error(peer, fine, robot_ref)
    assert 2 ** order / 1.5 < e1 / e2 < 2 ** order * 1.5, (e1, e2)


def test_drake_rk5_on_the_robot(robot_ref):
    """RK5 at fixed h 0.05 / 0.025: 4.8e-9 / 6.1e-11 (ratio 79, above the asymptotic 32: at these
    steps the leading error terms still fall faster); at least order 4 and within 1e-8 at h 0.05
    (the oracle itself is good to ~1e-11: DOP853 at rtol 1e-12)."""
    e1 = robot_error("drake", ("RK5", 0.05, None), robot_ref)
    e2 = robot_error("drake", ("RK5", 0.025, None), robot_ref)
    assert e1 < 1e-8 and e1 / e2 > 16, (e1, e2)


def test_mujoco_squeezer_mass_matrix_is_the_test_sets():
    """MuJoCo's joint-space mass matrix of the squeezer's tree at t = 0 against the test set's
    M(q0) (tests/oracles/andrews.py): the hinges are the oracle's relative angles (O beta, F Theta,
    B gamma, G Phi, A5 delta, H Omega, A7 epsilon), so the matrices agree to rounding."""
    import mujoco

    from twinbody.peers import mujoco_models as mm

    m = mujoco.MjModel.from_xml_string(mm.squeezer_xml("squeezer-testset", 3e-5, "RK4"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    names = [m.joint(i).name for i in range(m.njnt)]
    order = [names.index(j) for j in ("O", "F", "B", "G", "A5", "H", "A7")]
    q0 = andrews.initial_state()[0]
    Mo = andrews.mass_matrix(q0)
    assert np.max(np.abs(M[np.ix_(order, order)] - Mo)) < 1e-12 * np.max(np.abs(Mo))


def test_exudyn_squeezer_converges_at_second_order():
    """Generalized-alpha, h 2e-5 / 1e-5: crank angle at 0.03 s off the IVP test set's reference by
    3.4e-4 / 8.3e-5 (ratio 4.1)."""
    beta = 0.1581077119629904e+02
    e = [abs(peers.run("exudyn", "squeezer-testset", ("GA", h), repeats=1).y[-1, 0] - beta) for h in (2e-5, 1e-5)]
    assert 4 / 1.5 < e[0] / e[1] < 4 * 1.5, e


def test_mujoco_squeezer_error_falls_with_dt():
    """MuJoCo's constraints are soft with a stiffness set by dt (solref = 2 dt), so there is no
    clean order: RK4 dt 6e-5 / 3e-5 give 3.9e-5 / 1.2e-6. The error must fall, and the model's
    inertia is checked exactly above."""
    beta = 0.1581077119629904e+02
    e = [abs(peers.run("mujoco", "squeezer-testset", ("RK4", dt), repeats=1).y[-1, 0] - beta) for dt in (6e-5, 3e-5)]
    assert e[1] < e[0] / 4, e


def test_every_peer_is_installed_with_the_extra():
    """pip install ".[test]" brings the peers (the test extra includes .[peers])."""
    assert peers.available() == list(peers.PEERS)
