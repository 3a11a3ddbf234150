"""Spring tension laws (docs/scene-format.md, "[[spring]]"; cpp/include/twinbody/forces/spring.hpp):
a spring's tension as a law of its deflection d, its rate v, t and the state.

* a mass on a cubic (Duffing) spring on both paths, planar and spatial: the period against the
  closed form 4 K(m) / sqrt(k + k3 A^2) (complete elliptic integral, and scipy quad of the energy
  integral), the energy K + V(d) with V = k d^2/2 + k3 d^4/4 in closed form against the Result's
  drive work; the FE period error falling as dt^2;
* the FE plan's critical step from the law's tangent stiffness at the start;
* the MBD Jacobian of laws reading d, v and the scene's state against finite differences;
* a linear law equal to the plain spring bit for bit (FE), and to IDA's tolerance (MBD);
* validation: the names a law may read, the key path in the message.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import ellipk

import twinbody as tb
from twinbody.errors import SceneError
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.solvers import explicit
from twinbody.timelaw import compile_law

from helpers import assert_same_arithmetic, check_jacobian_near_start

M, K1, K3, L0, A = 2.0, 400.0, 1e6, 0.5, 0.1   # kg, N/m, N/m^3, m (free length), m (amplitude)
DUFFING = "stiffness*d + 1e6*d^3"


def _v(d):
    return 0.5 * K1 * d ** 2 + 0.25 * K3 * d ** 4


def duffing_period() -> float:
    """x'' = -(k x + k3 x^3)/m from rest at A: T = 4 K(mm) / sqrt((k + k3 A^2)/m),
    mm = k3 A^2 / (2 (k + k3 A^2)) (scipy's ellipk takes the parameter m = k^2), checked against
    the energy integral T = 4 int_0^A dx / sqrt(2 (V(A) - V(x)) / m) by quad."""
    w2 = (K1 + K3 * A ** 2) / M
    T = 4.0 * ellipk(K3 * A ** 2 / (2.0 * (K1 + K3 * A ** 2))) / math.sqrt(w2)
    # x = A sin(s): dx / sqrt(V(A) - V(x)) has no singularity left at x = A
    Tq = 4.0 * quad(lambda s: A * math.cos(s) / math.sqrt(2.0 * (_v(A) - _v(A * math.sin(s))) / M),
                    0.0, math.pi / 2, epsabs=0, epsrel=1e-13)[0]
    assert Tq == pytest.approx(T, rel=1e-11)
    return T


AXIS3 = np.array([1.0, 2.0, 2.0]) / 3.0


def _duffing(dim: int, law=DUFFING) -> tb.Scene:
    """A particle at rest on a spring from the origin, stretched by A along x (planar) or along
    (1, 2, 2)/3 (spatial): it stays on that line, d = A at t = 0."""
    s = tb.Scene(f"duffing-{dim}d", dimension=dim, gravity=[0.0] * dim, t_end=1.0)
    s.add_ground_point("O", [0.0] * dim)
    e = np.array([1.0, 0.0]) if dim == 2 else AXIS3
    s.add_particle("m", mass=M, position=[float(x) for x in (L0 + A) * e])
    s.add_spring("k", "ground", "O", "m", "centre", stiffness=K1, free_length=L0, law=law)
    return s


def _deflection(res):
    return res.spring("k").length - L0


@pytest.mark.parametrize("dim", [2, 3])
def test_duffing_period_and_energy_on_the_mbd_path(dim):
    """At rtol 1e-10 the deflection at T/2 and T is -A and A to 1e-7 A, and K + V(d) stays V(A)
    to 1e-7 of it; the Result counts the law's work as drive work: W = V(A) - V(d) to the same
    bound, and no spring potential. (Over rtol x (0.6 .. 1.6), planar and spatial, these errors
    spread over 4e-12 .. 1.3e-8: the bound is ~10x their largest.)"""
    T = duffing_period()
    res = tb.simulate(_duffing(dim), rtol=1e-10, atol=1e-12, t_end=T, output_times=[0.0, T / 4, T / 2, T])
    d = _deflection(res)
    assert d[2] == pytest.approx(-A, abs=1e-7 * A)
    assert d[3] == pytest.approx(A, abs=1e-7 * A)
    assert abs(d[1]) < 1e-7 * A                        # the rest length at a quarter period
    E = res.energy.kinetic + _v(d)
    assert np.max(np.abs(E - _v(A))) < 1e-7 * _v(A)
    assert np.max(np.abs(res.energy.work - (_v(A) - _v(d)))) < 1e-7 * _v(A)
    assert np.all(res.energy.potential == 0.0)
    assert np.all(res.energy.dissipated == 0.0)
    f = res.spring("k").force
    assert np.allclose(f, K1 * d + K3 * d ** 3, rtol=1e-14, atol=1e-12 * K3 * A ** 3)


@pytest.mark.parametrize("dim", [2, 3])
def test_duffing_period_on_the_fe_path_converges_as_dt_squared(dim):
    """The state at the exact period T: the central-difference scheme's phase error delta is
    O((omega dt)^2), which shows in the rate there, v(T) = -A omega delta (the deflection's error
    is O(delta^2)): |v(T)| at dt / 2 is a quarter of that at dt (ratio 3.5 .. 4.5) and at
    dt = T/400 below 1e-3 of the peak rate (measured 6.0e-5); the law's work is W = V(A) - V(d)
    to O(dt^2): 1e-3 of V(A) (measured 4.3e-4 at T/200, 1.1e-4 at T/400; ratio 4.00)."""
    T = duffing_period()
    vmax = math.sqrt(2.0 * _v(A) / M)
    errs = []
    for n in (200, 400):
        res = tb.simulate(_duffing(dim), "fe", dt=T / n, t_end=T, output_times=np.linspace(0.0, T, 9))
        errs.append(abs(res.spring("k").rate[-1]))
        d = _deflection(res)
        assert np.max(np.abs(res.energy.work - (_v(A) - _v(d)))) < 1e-3 * _v(A)
    assert 3.5 < errs[0] / errs[1] < 4.5, errs
    assert errs[1] < 1e-3 * vmax


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("method,options", [("mbd", {"rtol": 1e-10, "atol": 1e-12}), ("fe", {"dt": 1e-4})])
def test_a_law_reading_the_state_is_the_law_of_its_deflection(dim, method, options):
    """The particle's distance from the anchor, read through x('m'), y('m') (and z('m')), is the
    spring's length: the law 400 (|x| - L0) + 1e6 d^3 is the Duffing law, and the run the same to
    rounding (IDA: to its tolerance, 1e-7 A, the probes entering its Jacobian; FE: 1e-9 A, the
    same step sequence with the length computed two ways)."""
    T = duffing_period()
    r = "sqrt(" + " + ".join(f"{c}('m')^2" for c in "xyz"[:dim]) + ")"
    base = tb.simulate(_duffing(dim), method, t_end=T, output_times=np.linspace(0.0, T, 5), **options)
    res = tb.simulate(_duffing(dim, law=f"stiffness*({r} - {L0!r}) + 1e6*d^3"), method, t_end=T,
                      output_times=np.linspace(0.0, T, 5), **options)
    tol = 1e-7 * A if method == "mbd" else 1e-9 * A
    assert np.max(np.abs(_deflection(res) - _deflection(base))) < tol


def test_fe_critical_step_uses_the_laws_tangent_stiffness():
    """A particle on the cubic spring at deflection A: the plan's critical step is the single
    oscillator's 2 / omega with omega^2 = (k + 3 k3 A^2) / m, df/dd at the start (1e-12: rounding
    of the eigenproblem); a stiffer start (2 A) plans a shorter step by that formula too, and a
    spatial scene (its linearization on dual numbers) the same."""
    for dim, a in ((2, A), (2, 2 * A), (3, A)):
        s = _duffing(dim)
        s.bodies[-1].position = [float(x) for x in (L0 + a) * (np.array([1.0, 0.0]) if dim == 2 else AXIS3)]
        p = explicit.plan(s, dt=1e-4)
        assert p.critical_dt == pytest.approx(2.0 / math.sqrt((K1 + 3 * K3 * a ** 2) / M), rel=1e-12)
        assert p.limiting == "spring 'k'"
        assert p.spring_k[0] == pytest.approx(K1 + 3 * K3 * a ** 2, rel=1e-14)  # the plan's table shows it
        assert p.spring_dt[0] == pytest.approx(p.critical_dt, rel=1e-12)


def test_a_stiffening_law_beyond_its_plan_names_the_spring():
    """From d = 0 at 3 m/s the cubic spring's tangent grows from 400 N/m to k + 3 k3 d^2 ~ 2e4
    N/m: a dt planned at the start (0.9 x 2 sqrt(m / k)) is unstable, and the error says which
    spring's law planned it with what stiffness, and what dt its stiffest state needs."""
    s = _duffing(2)
    s.bodies[-1].position = [L0, 0.0]
    s.bodies[-1].velocity = [3.0, 0.0]
    dt = 0.9 * 2.0 * math.sqrt(M / K1)
    with pytest.raises(tb.SolverError, match=r"went unstable.*spring 'k': 400 N/m on 2 kg\): a law that stiffens"):
        tb.simulate(s, "fe", dt=dt, t_end=1.0)


def test_a_linear_law_is_the_plain_spring():
    """law = "stiffness*d + damping*v" is the linear spring-damper: the FE run is the same bit for
    bit in the default build (the same operations in the same order; a build with FMA contraction
    may fuse them differently: then to a few roundings, tests/helpers.assert_same_arithmetic), the
    MBD run the same to IDA's tolerance (its energy rows differ: the law's work is drive work, the
    damper's dissipation is not counted)."""
    def scene(law):
        s = tb.Scene("sd", gravity=[0.0, -9.81], t_end=0.5)
        s.add_ground_point("O", [0.0, 0.0])
        s.add_body("bar", mass=1.5, inertia=0.1, position=[0.4, -0.3], angle=0.3, points={"a": [0.2, 0.05]})
        s.add_spring("k", "ground", "O", "bar", "a", stiffness=300.0, damping=4.0, free_length=0.3, law=law)
        return s
    times = np.linspace(0.0, 0.5, 11)
    plain = tb.simulate(scene(None), "fe", dt=1e-4, output_times=times)
    law = tb.simulate(scene("stiffness*d + damping*v"), "fe", dt=1e-4, output_times=times)
    assert_same_arithmetic(plain.q, law.q)  # bit for bit, or to a few roundings where FMA may fuse
    assert_same_arithmetic(plain.v, law.v)  # one path's products and not the other's (tests/helpers.py)
    assert_same_arithmetic(plain.spring("k").force, law.spring("k").force)
    # energy: the plain spring's potential and dissipation are the law's drive work, up to the
    # scheme's O(dt^2) in how each is counted (W sums dt F_n . v_n)
    Vs = 0.5 * 300.0 * (plain.spring("k").length - 0.3) ** 2
    lost = -(Vs - Vs[0]) - plain.energy.dissipated
    # ((omega dt)^2 = 2e-6 for omega^2 = k / m; measured 1.1e-6: the bound is 50x that)
    assert np.max(np.abs(law.energy.work - lost)) < 1e-4 * np.max(np.abs(lost))
    # MBD: the residual's equations of motion are the same bit for bit at any state
    from twinbody import _core

    rng = np.random.default_rng(2)
    sys = [_core.DaeSystem(compile_scene(scene(x)).model, FORMULATIONS["ggl"], 0.0, 0.0)
           for x in (None, "stiffness*d + damping*v")]
    assert sys[0].n == sys[1].n  # a dissipation row there, a work row here
    L = sys[0].layout
    rows = slice(L["iv"], L["iv"] + sys[0].nv)
    for _ in range(3):
        y, yp = rng.normal(size=sys[0].n), rng.normal(size=sys[0].n)
        r = [np.zeros(sys[0].n), np.zeros(sys[0].n)]
        for k in range(2):
            sys[k].residual(0.3, y, yp, r[k])
        assert np.array_equal(r[0][rows], r[1][rows])
    # and the runs agree to IDA's tolerance (its error test also sees the energy rows): measured
    # 4e-9 .. 7e-9 m over rtol x (0.6 .. 1.6), as far apart as two plain runs at rtol and 1.3 rtol
    # (7e-9 .. 2.9e-8 m); bound 10x the larger
    plain = tb.simulate(scene(None), rtol=1e-9, atol=1e-11, output_times=times)
    law = tb.simulate(scene("stiffness*d + damping*v"), rtol=1e-9, atol=1e-11, output_times=times)
    assert np.max(np.abs(plain.q - law.q)) < 3e-7


def _jacobian_scene(dim: int) -> tb.Scene:
    """Two pendulums joined by springs whose laws read d, v, t and the state (a joint rate, a body
    position) nonlinearly, and a plain spring-damper beside them."""
    if dim == 2:
        from test_mbd_jacobian import _forces_scene

        s = _forces_scene()
        s.springs[0].law = "stiffness*d + 3e3*d^3 + damping*v*(1 + v^2) + 2*qd('J0')*sin(t)"
        s.add_spring("s3", "a", [0.2, 0.1], "b", [0.1, 0.0], stiffness=5.0,
                     law="10*tanh(3*d)*x('b') + 0.5*v*abs(v) + max(d, 0)*vy('a')")
        return s
    import test_spatial_mbd as tsm

    s = tsm._all_elements_scene("cylindrical", np.random.default_rng(3))
    s.springs[0].law = "stiffness*d + 2e3*d^3 + damping*v*(1 + v^2) + qd('j', 1)*cos(t)"
    s.springs[1].law = "10*tanh(3*d)*z('B') + 0.5*v*abs(v) + d*vx('A')"
    return s


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("form", list(FORMULATIONS))
def test_spring_law_jacobian_matches_finite_differences(dim, form):
    """The exact tangents df/dd, df/dv (the law on dual numbers) and the probes' part, in the
    forces, the drive-power row and the damper row, against central differences (helpers)."""
    check_jacobian_near_start(compile_scene(_jacobian_scene(dim)), FORMULATIONS[form], 17 + dim)


@pytest.mark.parametrize("law, what", [
    ("stiffness*w + d", "unknown name 'w'"),
    ("d('k')", "'d' is a variable, not a function"),
    ("q('nope')*d", "no joint is named 'nope'"),
])
def test_spring_law_validation_names_the_key(law, what):
    s = _duffing(2, law=law)
    with pytest.raises(SceneError, match=r"spring\[0\]\.law") as e:
        s.validate()
    assert what in str(e.value)


def test_a_spring_needs_a_stiffness_or_a_law_and_drives_cannot_read_d():
    s = _duffing(2, law=None)
    s.springs[0].stiffness = None
    with pytest.raises(SceneError, match=r"spring\[0\]\.stiffness: .*needs a stiffness \(N/m\) or a tension law"):
        s.validate()
    s = _duffing(2)
    s.add_force("f", "m", "centre", ["d", 0.0])
    with pytest.raises(SceneError, match=r"force\[0\]\.value\[0\]: .*unknown name 'd'"):
        s.validate()


def test_a_spring_law_in_a_scene_file():
    """The TOML keys: ``law`` replaces ``stiffness`` as the required one, which the law may still
    read; the scene round-trips through to_toml with the same model."""
    import tomllib

    s = _duffing(3)
    text = s.to_toml()
    assert 'law = "stiffness*d + 1e6*d^3"' in text
    back = tb.Scene.from_dict(tomllib.loads(text))
    springs = lambda cs: [(sp.name, sp.body, np.asarray(sp.s).tolist(), sp.k, sp.c, sp.L0, sp.length_law, sp.law)  # noqa: E731
                          for sp in cs.model.springs]
    assert springs(compile_scene(back)) == springs(compile_scene(s))
    d = tomllib.loads(text)
    del d["spring"][0]["stiffness"]
    d["spring"][0]["law"] = "400*d + 1e6*d^3"
    assert compile_scene(tb.Scene.from_dict(d)).laws[0].to_arrays()["op"].tolist() == \
        compile_scene(s).laws[0].to_arrays()["op"].tolist()
    del d["spring"][0]["law"]
    with pytest.raises(SceneError, match=r"spring\[0\].*stiffness"):
        tb.Scene.from_dict(d)


def test_the_core_refuses_a_drive_law_that_reads_a_springs_slots():
    """The compiler gives d and v to spring laws only; the core checks it too (a model built by
    other means): a torque law whose slot is the spring's deflection (probe -1) is refused by name."""
    from twinbody import _core

    law = compile_law("-q('hinge')", path="torque", state=True).to_arrays()  # one state slot

    def model(slot: int):
        m = _core.Model(2, [0.0, -9.81, 0.0])
        m.add_body("b", False, 1.0, 0.1, [0.0] * 9)
        m.add_joint("hinge", _core.joint_types["revolute/2"][0], -1, 0, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [])
        m.add_probe(2, 0, 1)  # the hinge's angle (statelaw.PROBE_KINDS["joint_q"])
        m.add_law(law["seg_t0"], law["seg_begin"], law["op"], law["arg"], [slot])
        m.add_torque("tq", 0, -1, 0, [0.0, 0.0, 1.0])
        m.finalize()
        return m

    _core.DaeSystem(model(0), FORMULATIONS["ggl"], 0.0, 0.0)
    with pytest.raises(ValueError, match=r"torque 'tq': its law reads a spring's deflection or rate \(d, v\)"):
        model(-1)

