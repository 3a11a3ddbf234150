"""Motion drives (a joint coordinate prescribed in time) and the planar prismatic joint, against
independent answers: the slider-crank's closed-form kinematics and its virtual-work torque, the
squeezer's torque-driven run given back by a motion through its angle history, analytic spatial
drives, finite differences of the laws' derivatives and of the IDA Jacobian."""
from __future__ import annotations

import math

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.solvers import dof
from twinbody.errors import SceneError
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.timelaw import compile_law, derivative
from twinbody.solvers import constraints

from helpers import check_ida_jacobian

R, L = 0.1, 0.3          # slider-crank: crank and rod lengths (scenes/slider-crank.toml)
M = (1.0, 1.5, 0.5)      # crank, rod, slider masses
J_ROD = 1.5 * L ** 2 / 12
W = 2 * math.pi          # crank speed, rad/s
G = 9.81


def closed_form(t):
    """Slider-crank at theta = W t: rod angle phi and its rates, slider x and its rates."""
    th = W * np.asarray(t, float)
    s, c = np.sin(th), np.cos(th)
    sp = -R / L * s
    cp = np.sqrt(1 - sp ** 2)
    phd = -R * c * W / (L * cp)
    phdd = (R * s * W ** 2 + L * sp * phd ** 2) / (L * cp)
    x = R * c + L * cp
    xd = -R * s * W - L * sp * phd
    xdd = -R * c * W ** 2 - L * cp * phd ** 2 - L * sp * phdd
    return th, np.arcsin(sp), phd, phdd, x, xd, xdd


def closed_form_torque(t):
    """Virtual work: tau W = sum over the bodies of (m a . v + J alpha w - m g . v), each body's
    velocity and acceleration from the closed form (the crank turns uniformly: no J alpha)."""
    th, ph, phd, phdd, x, xd, xdd = closed_form(t)
    e = np.array([np.cos(th), np.sin(th)])
    n = np.array([-np.sin(th), np.cos(th)])
    er = np.array([np.cos(ph), np.sin(ph)])
    nr = np.array([-np.sin(ph), np.cos(ph)])
    vc, ac = 0.5 * R * W * n, -0.5 * R * W ** 2 * e
    vr = R * W * n + 0.5 * L * phd * nr
    ar = -R * W ** 2 * e + 0.5 * L * (phdd * nr - phd ** 2 * er)
    power = (M[0] * (ac * vc).sum(0) + M[1] * (ar * vr).sum(0) + M[2] * xdd * xd + J_ROD * phdd * phd
             + G * (M[0] * vc[1] + M[1] * vr[1]))
    return power / W


T = np.linspace(0.0, 1.0, 41)


@pytest.fixture(scope="module")
def ggl():
    return tb.simulate("slider-crank", method="mbd", rtol=1e-10, output_times=T)


def test_slider_crank_kinematics_and_torque_mbd(ggl):
    """GGL at rtol 1e-10: the slider's position and velocity (the motion and the joints hold them:
    GGL enforces C = 0 and dC/dt = 0 to Newton's tolerance) within 1e-9 of the closed form, its
    acceleration from the state (the saddle-point solve with gamma + L'') within 1e-9, the reported
    drive torque (IDA's multiplier, which is not in its error test: its error follows the step path,
    1.8e-7 .. 1.5e-5 N m over rtol = (0.6 .. 1.6) x 1e-10, against 1.45 N m) within 1e-4 of the
    largest torque (10x that spread), the saddle-point multiplier's within 1e-9; power = torque x crank speed; the
    energy balance counts the motion's work (spread 1e-8 J against a work of up to 1.5 J)."""
    _, _, _, _, x, xd, xdd = closed_form(T)
    s = ggl.body("slider")
    np.testing.assert_allclose(s.position[:, 0], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.velocity[:, 0], xd, rtol=0, atol=1e-9)
    tq = closed_form_torque(T)
    np.testing.assert_allclose(ggl.drive("crank-speed"), tq, rtol=0, atol=1e-4 * np.abs(tq).max())
    np.testing.assert_allclose(ggl.power("crank-speed"), W * ggl.drive("crank-speed"), rtol=1e-9, atol=1e-9)
    cs = compile_scene(tb.load_scene("slider-crank"))
    sys = _core.DaeSystem(cs.model)
    slider = cs.body_slices(2)[1].start
    motion_row = cs.motion_rows[0][1]
    for k in range(0, len(T), 8):
        a, lam = sys.accelerations(T[k], ggl.q[k], ggl.v[k])
        assert abs(a[slider] - xdd[k]) < 1e-9
        assert abs(-lam[motion_row] - closed_form_torque(T[k])) < 1e-9
    np.testing.assert_allclose(ggl.joint("rail").coordinates[:, 0], x, rtol=0, atol=1e-9)  # the prismatic's
    np.testing.assert_allclose(ggl.joint("crank").coordinates[:, 0], W * T, rtol=0, atol=1e-9)
    assert np.abs(ggl.energy.work).max() > 1.0
    assert np.ptp(ggl.energy.balance) < 1e-7


def test_slider_crank_index1_and_index3():
    """Index 1 (Baumgarte, rtol 1e-10): position and velocity within 1e-8 (the velocity rows are
    integrated, not enforced); index 3 (rtol 1e-8; its velocities and multipliers are outside the
    error test, the energy check would reject the run): the positions within 1e-7."""
    _, _, _, _, x, xd, _ = closed_form(T)
    r1 = tb.simulate("slider-crank", method="mbd", formulation="index1", rtol=1e-10, output_times=T)
    np.testing.assert_allclose(r1.body("slider").position[:, 0], x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(r1.body("slider").velocity[:, 0], xd, rtol=0, atol=1e-8)
    r3 = tb.simulate("slider-crank", method="mbd", formulation="index3", rtol=1e-8, output_times=T, energy="off")
    np.testing.assert_allclose(r3.body("slider").position[:, 0], x, rtol=0, atol=1e-7)


def test_slider_crank_fe_converges_to_the_closed_form():
    """FE with the MBD start (equilibrium_start: penalty offsets -lambda0/kp): the motion is a penalty
    row planned with the joints, so kp ~ 1/dt^2 and the penalty deflections, hence the slider's
    position and velocity errors, fall as dt^2 (measured 1.46e-7 m, 3.66e-8 m at 2e-5, 1e-5 s:
    ratio 4.0; asserted 3..5), and the torque after t = 0 approaches the closed form (mean error
    measured 1.7e-6, 2.2e-7 N m; at t = 0 the lagged penalty damping shows, 2.6e-4, and decays
    over the first outputs); the energy balance with
    the anchor's work holds to (omega dt)^2 (measured 3.3e-9, 8.1e-10 J)."""
    errs, terr = [], []
    for dt in (2e-5, 1e-5):
        f = tb.simulate("slider-crank", method="fe", dt=dt, output_times=T, equilibrium_start=True)
        _, _, _, _, x, xd, _ = closed_form(f.t)
        errs.append((np.abs(f.body("slider").position[:, 0] - x).max(), np.abs(f.body("slider").velocity[:, 0] - xd).max()))
        terr.append(np.abs(f.drive("crank-speed") - closed_form_torque(f.t))[1:].mean())
        assert np.ptp(f.energy.balance) < 4e-8 * (dt / 2e-5) ** 2 * np.abs(f.energy.work).max()
        assert f.stats["limiting"] in ("motion 'crank-speed'", "joint 'rail'", "joint 'crank'", "joint 'pin'",
                                       "joint 'wrist'")
    for k in range(2):
        assert 3.0 < errs[0][k] / errs[1][k] < 5.0
    assert errs[1][0] < 1e-7
    assert terr[0] / terr[1] > 3.0 and terr[1] < 1e-6
    # follow_masses rescales kp as the effective masses change, booking the penalty energy it
    # releases as dissipated: the motion row's deflection there is taken at the current time
    f = tb.simulate("slider-crank", method="fe", dt=2e-5, output_times=T, equilibrium_start=True, follow_masses=True)
    assert np.ptp(f.energy.balance) < 4e-8 * np.abs(f.energy.work).max()


def _quintic(T, b, bd, bdd):
    """The C^2 piecewise quintic through (b, b', b'') at the times T, as a piecewise law."""
    segs = []
    for k in range(len(T) - 1):
        h = float(T[k + 1] - T[k])
        p0, p1, m0, m1 = float(b[k]), float(b[k + 1]), float(bd[k]) * h, float(bd[k + 1]) * h
        c0, c1 = float(bdd[k]) * h * h, float(bdd[k + 1]) * h * h
        dp = p1 - p0
        d3 = 10 * dp - 6 * m0 - 4 * m1 - 1.5 * c0 + 0.5 * c1
        d4 = -15 * dp + 8 * m0 + 7 * m1 + 1.5 * c0 - c1
        d5 = 6 * dp - 3 * m0 - 3 * m1 - 0.5 * c0 + 0.5 * c1
        s = f"((t - {float(T[k])!r})*{1 / h!r})"
        segs.append([float(T[k]), f"{p0!r} + {s}*({m0!r} + {s}*({0.5 * c0!r} + {s}*({d3!r} + {s}*({d4!r} + {s}*{d5!r}))))"])
    return {"piecewise": segs}


def test_squeezer_motion_gives_back_the_torque():
    """The squeezer test set driven by its torque (0.033 N m, MBD rtol 1e-10), then by a motion of
    its crank: the C^2 quintic Hermite interpolant of the torque run's crank angle, rate and
    acceleration at N + 1 nodes (value error O(h^6), acceleration O(h^4)). The motion run
    reproduces the angle history (max error measured 4.8e-4, 2.9e-5 rad at N = 30, 60: asserted
    ratio > 8 and < 1e-4 at 60), gives back the torque (mean |tau - 0.033| measured 1.8e-3, 1.9e-4
    N m: ratio > 5, < 1e-3 at 60) and the torque's work (equal to the torque run's to 1e-7 relative:
    both energy balances hold to 1e-8 J of 0.52 J); the FE path with the same motion (dt = 4e-6 s,
    equilibrium start) reports the MBD motion torque to 1e-3 N m (measured 8.2e-4: penalty
    vibrations at the nodes, where the acceleration law has kinks)."""
    grid = np.linspace(0, 0.03, 241)
    ref = tb.simulate("squeezer-testset", method="mbd", rtol=1e-10, output_times=grid)
    crank = ref.joint("O")
    err_angle, err_torque = [], []
    for N in (30, 60):
        nodes = np.linspace(0, 0.03, N + 1)
        idx = np.searchsorted(ref.t, nodes)
        s = tb.load_scene("squeezer-testset")
        s.torques = []
        s.add_motion("crank", "O", _quintic(nodes, crank.coordinates[idx, 0], crank.coordinate_rates[idx, 0],
                                            ref.a[idx, 2]))
        r = tb.simulate(s, method="mbd", rtol=1e-10, output_times=grid)
        err_angle.append(np.abs(r.joint("O").coordinates[:, 0] - crank.coordinates[:, 0]).max())
        err_torque.append(np.abs(r.drive("crank") - 0.033).mean())
        assert r.energy.work[-1] == pytest.approx(ref.energy.work[-1], rel=1e-7)
    assert err_angle[0] / err_angle[1] > 8 and err_angle[1] < 1e-4
    assert err_torque[0] / err_torque[1] > 5 and err_torque[1] < 1e-3
    f = tb.simulate(s, method="fe", dt=4e-6, output_times=grid, equilibrium_start=True)
    assert np.abs(f.drive("crank")[1:] - r.drive("crank")[1:]).max() < 1e-3


def _spatial_scene(jtype: str, coordinate: str, law: str) -> tb.Scene:
    """A 2 kg body on a spatial joint to the ground along z, gravity -y: a rod of 1 m from the
    pivot (revolute, cylindrical rotation) or a block sliding along x (prismatic, cylindrical
    translation)."""
    s = tb.Scene(f"{jtype}-{coordinate}", dimension=3, gravity=[0.0, -G, 0.0], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    s.add_body("b", mass=2.0, inertia=[0.01, 2.0 / 12, 2.0 / 12], position=[0.5, 0.0, 0.0],
               points={"o": [-0.5, 0.0, 0.0]})
    axis = [0.0, 0.0, 1.0] if coordinate == "rotation" else [1.0, 0.0, 0.0]
    if jtype == "cylindrical" and coordinate == "rotation":  # the translation along z locked by a second motion
        s.add_joint("j", jtype, "ground", "b", point1="O", point2="o", axis=axis)
        s.add_motion("lock", "j", "0", coordinate="translation")
    else:
        s.add_joint("j", jtype, "ground", "b", point1="O", point2="o", axis=axis)
    s.add_motion("m", "j", law, coordinate=coordinate if jtype == "cylindrical" else None)
    return s


@pytest.mark.parametrize("jtype,coordinate", [("revolute", "rotation"), ("cylindrical", "rotation"),
                                              ("prismatic", "translation"), ("cylindrical", "translation")])
def test_spatial_motions_against_newton(jtype, coordinate):
    """Spatial motions, both paths: a rod about z with theta = 0.5 sin 2t takes the torque
    J_O theta'' + m g (l/2) cos theta (J_O = m l^2 / 3); a block along x with x = 0.1 sin 3t the
    force m x''. MBD (GGL, rtol 1e-10): the drive from the state (the saddle-point multiplier at
    the output (q, v): measured 7.9e-11 for the rod, 2e-16 for the block) within 1e-9 of Newton; the reported drive (IDA's multiplier,
    outside its error test and Newton test: its error follows the step path, from 7e-9 to 9.3e-6
    over rtol = (0.6 .. 1.6) x 1e-10, measured on every case here) within 1e-4 of the largest
    value. FE (dt 1e-4 s) within 1e-3 relative."""
    law = "0.5*sin(2*t)" if coordinate == "rotation" else "0.1*sin(3*t)"
    s = _spatial_scene(jtype, coordinate, law)
    times = np.linspace(0, 1, 21)
    if coordinate == "rotation":
        th, thdd = 0.5 * np.sin(2 * times), -2.0 * np.sin(2 * times)
        exact = 2.0 / 3.0 * thdd + 2.0 * G * 0.5 * np.cos(th)
    else:
        exact = 2.0 * (-0.9 * np.sin(3 * times))
    m = tb.simulate(s, method="mbd", rtol=1e-10, output_times=times)
    cs = compile_scene(s)
    sys = _core.DaeSystem(cs.model)
    row = dict(cs.motion_rows)["m"]
    state = [-sys.accelerations(t, q, v)[1][row] for t, q, v in zip(times, m.q, m.v)]
    np.testing.assert_allclose(state, exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.drive("m"), exact, rtol=0, atol=1e-4 * np.abs(exact).max())
    assert np.ptp(m.energy.balance) < 1e-7
    f = tb.simulate(s, method="fe", dt=1e-4, output_times=times, equilibrium_start=True)
    np.testing.assert_allclose(f.drive("m"), exact, rtol=0, atol=1e-3 * np.abs(exact).max())


@pytest.mark.parametrize("form", ["ggl", "index1", "index3"])
@pytest.mark.parametrize("scene", ["slider-crank", "spatial"])
def test_motion_ida_jacobian_matches_finite_differences(form, scene):
    """The IDA Jacobian with motion rows (their work rate lambda (G v) in the energy row too)
    against central differences of the residual at a random state, t and cj."""
    s = tb.load_scene("slider-crank") if scene == "slider-crank" else _spatial_scene("cylindrical", "rotation",
                                                                                       "0.5*sin(2*t) + t^2")
    cs = compile_scene(s)
    rng = np.random.default_rng(3)
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0)
    y, yp = rng.normal(size=sys.n), rng.normal(size=sys.n)
    q = constraints.displace(cs, cs.q0, 0.1 * rng.normal(size=sys.nv))
    y[:sys.nq] = q
    check_ida_jacobian(sys, 0.37, y, yp, 11.3)


@pytest.mark.parametrize("law", ["2*pi*t + 0.3*sin(5*t)^2", "exp(-t)*cos(3*t) + t^1.5", "atan2(t, 2 - t) + tan(t/2)",
                                 "asin(t/3) - acos(t/4) + atan(t) + log(1 + t) + sqrt(2 + t)",
                                 "tanh(t) * sinh(t) / cosh(t) + 2^t + t/(1 + t^2)",
                                 {"piecewise": [[0.0, "t^3"], [0.5, "0.125 + 0.75*(t - 0.5)"]]}])
def test_law_derivatives_match_finite_differences(law):
    """timelaw.derivative (the expression tree differentiated) against central differences of the
    law and of its derivative, h = 1e-5 (error h^2 f'''/6 < 1e-9 here), at points inside segments."""
    c = compile_law(law)
    d1 = derivative(c)
    d2 = derivative(d1)
    h = 1e-5
    for t in (0.13, 0.41, 0.77, 1.3):
        assert d1.eval_py(t) == pytest.approx((c.eval_py(t + h) - c.eval_py(t - h)) / (2 * h), rel=1e-8, abs=1e-8)
        assert d2.eval_py(t) == pytest.approx((d1.eval_py(t + h) - d1.eval_py(t - h)) / (2 * h), rel=1e-8, abs=1e-8)
    assert d1.seg_t0 == c.seg_t0


def test_motion_validation_names_the_motion_and_the_joint():
    """Bad motions: unknown joint, a joint type without that coordinate, a cylindrical joint with no
    coordinate given, two motions on one coordinate, min() in the law, a rate that jumps, a rate
    that is not finite over the run."""
    def problems(edit):
        s = tb.load_scene("slider-crank")
        edit(s)
        with pytest.raises(SceneError) as e:
            s.validate()
        return str(e.value)

    assert "motion[1].joint: 'crank2' (motion 'm2'): no such joint" in problems(lambda s: s.add_motion("m2", "crank2", "t"))
    msg = problems(lambda s: s.add_motion("m2", "rail", "t", coordinate="rotation"))
    assert "motion[1].coordinate: 'rotation' (motion 'm2'): joint 'rail' (prismatic) has the coordinate 'translation'" in msg
    msg = problems(lambda s: s.add_motion("m2", "crank", "3*t"))
    assert "motion 'm2' prescribes the rotation of joint 'crank', which motion[0] ('crank-speed') prescribes already" in msg
    msg = problems(lambda s: setattr(s.motions[0], "value", "min(t, 0.5)"))
    assert "motion[0].value: motion 'crank-speed' (joint 'crank'):" in msg and "uses min()" in msg
    msg = problems(lambda s: setattr(s.motions[0], "value", {"ramp": {"t1": 0.5, "to": 1.0}}))
    assert "motion[0].value: motion 'crank-speed' (joint 'crank'): its rate jumps at t = 0 s" in msg
    s = tb.load_scene("slider-crank")
    s.motions[0].value = "sqrt(t)"  # compiles and is finite, but its rate is not at t = 0
    with pytest.raises(SceneError, match=r"motion\[0\].value: the rate of 'sqrt\(t\)' \(motion 'crank-speed'\) is inf "
                                         r"at t = 0 s"):
        tb.simulate(s, t_end=0.1)
    s3 = _spatial_scene("cylindrical", "translation", "t")
    s3.motions[-1].coordinate = None
    with pytest.raises(SceneError, match=r"motion\[0\].coordinate: motion 'm': joint 'j' \(cylindrical\) has two"):
        s3.validate()


def test_prismatic_and_motion_in_the_builder_and_the_file():
    """Scene.add_prismatic / add_motion give the scene the file describes (the TOML round trip
    is the same scene), and the DOF analysis counts the motion as a constraint row: the
    slider-crank has 9 coordinates, 9 rows (4 joints of 2, one motion) and mobility 0; without the
    motion, mobility 1."""
    f = tb.load_scene("slider-crank")
    s = tb.Scene("slider-crank", dimension=2, gravity=[0.0, -G], t_end=1.0,
                 description=f.description)
    s.ground_points = dict(f.ground_points)
    s.bodies = f.bodies
    s.add_revolute("crank", "ground", "O", "crank", "O")
    s.add_revolute("pin", "crank", "B", "rod", "B")
    s.add_revolute("wrist", "rod", "C", "slider", "centre")
    s.add_prismatic("rail", "ground", "O", "slider", "centre", axis=[1.0, 0.0])
    s.add_motion("crank-speed", "crank", "2*pi*t")
    assert s.to_toml() == f.to_toml()
    assert tb.Scene.from_dict(s.to_dict()).to_toml() == f.to_toml()
    rep = dof.analyse(s)
    assert (rep.n_coordinates, rep.n_rows, rep.grubler, rep.mobility) == (9, 9, 0, 0)
    s.motions = []
    assert dof.analyse(s).mobility == 1


def _bead_on_a_spinning_rod() -> tb.Scene:
    """A rod spun about the ground pivot at omega = 3 rad/s by a motion (horizontal plane), and a
    bead (a rigid body) on a planar prismatic joint along the rod (axis1: the rod's x axis),
    released 0.2 m out with no sliding speed."""
    w, r0 = 3.0, 0.2
    s = tb.Scene("bead", dimension=2, t_end=0.5)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("rod", mass=1.0, inertia=0.1, position=[0.5, 0.0], angular_velocity=w,
               velocity=[0.0, 0.5 * w], points={"O": [-0.5, 0.0]})
    s.add_body("bead", mass=0.3, inertia=1e-3, position=[r0, 0.0], velocity=[0.0, r0 * w], angular_velocity=w)
    s.add_revolute("pivot", "ground", "O", "rod", "O")
    s.add_prismatic("slide", "rod", "O", "bead", "centre", axis1=[1.0, 0.0])
    s.add_motion("spin", "pivot", f"{w!r}*t")
    return s


def test_bead_on_a_spinning_rod():
    """The prismatic joint on a moving body: in the rod's frame the bead obeys r'' = omega^2 r, so
    r = r0 cosh(omega t), and the motion's torque is the rate of the angular momentum
    (J_rod + J_bead + m r^2) omega about O: tau = 2 m r r' omega. The bead has a degree of freedom,
    so IDA's error follows rtol (r: measured 6.2e-8, 1.6e-9, 2.5e-12 at rtol 1e-8, 1e-10, 1e-12);
    at 1e-12 the joint coordinate within 5e-10, its rate within 2e-9, the torque within 2e-7 (about
    10x the spread of runs at rtol = (0.6 .. 1.6) x 1e-12: 2.5e-12 .. 4.1e-11 m, 1.2e-11 .. 1.5e-10
    m/s, 2.7e-10 .. 1.2e-8 N m; the multiplier's error follows the step path), and the joint's
    reaction is the Coriolis force 2 m r' omega normal to the rod (spread up to 2.7e-8 N). FE (dt 1e-4 s, equilibrium start): r within 1e-6."""
    w, r0, m = 3.0, 0.2, 0.3
    times = np.linspace(0, 0.5, 11)
    r_exact, rd_exact = r0 * np.cosh(w * times), r0 * w * np.sinh(w * times)
    res = tb.simulate(_bead_on_a_spinning_rod(), method="mbd", rtol=1e-12, output_times=times)
    j = res.joint("slide")
    np.testing.assert_allclose(j.coordinates[:, 0], r_exact, rtol=0, atol=5e-10)
    np.testing.assert_allclose(j.coordinate_rates[:, 0], rd_exact, rtol=0, atol=2e-9)
    np.testing.assert_allclose(res.drive("spin"), 2 * m * r_exact * rd_exact * w, rtol=0, atol=2e-7)
    th = w * times
    normal = np.column_stack([-np.sin(th), np.cos(th)])
    np.testing.assert_allclose(np.sum(j.force * normal, axis=1), 2 * m * rd_exact * w, rtol=0, atol=1e-6)
    f = tb.simulate(_bead_on_a_spinning_rod(), method="fe", dt=1e-4, output_times=times, equilibrium_start=True)
    np.testing.assert_allclose(f.joint("slide").coordinates[:, 0], r_exact, rtol=0, atol=1e-6)
