"""The FE critical step of the scheme as it is stepped (solvers/penalty.py, module docstring):
penalty dampers on the half-step velocity, physical dampers on the predicted full step. Closed
forms for one oscillator, the amplification matrix of the stepper's rules as the independent
check, and the blow-up detector on runs of any length."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import strategies as st

import twinbody as tb
from twinbody.solvers import explicit, penalty

from helpers import amplification_matrix, flutter_radius

M, K = 2.0, 800.0                      # kg, N/m: omega = 20 rad/s
OMEGA = math.sqrt(K / M)
ZETAS = [0.0, 0.01, 0.1, 0.3, 0.5, 1.0, 2.0, 5.0, 10.0]


def _oscillator(k: float, c: float, *, m: float = M) -> tb.Scene:
    """A planar particle on a spring-damper to a ground point, along x (free length: its length)."""
    s = tb.Scene("oscillator", gravity=[0.0, 0.0], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_particle("P", mass=m, position=[1.0, 0.0], velocity=[0.1, 0.0])
    s.add_spring("sd", "ground", "O", "P", "centre", stiffness=k, damping=c, free_length=1.0)
    return s


def _pinned(m: float = M) -> tb.Scene:
    """A planar particle on a revolute joint to the ground: two penalty oscillators (x, y)."""
    s = tb.Scene("pinned", gravity=[0.0, 0.0], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_particle("P", mass=m, position=[0.0, 0.0])
    s.add_revolute("pin", "ground", "O", "P", "centre")
    return s


def physical_bound(zeta: float) -> float:
    """omega dt_crit of an oscillator whose damper sees v_{n+1/2} + dt/2 a_n: the root of
    4 mu^2 m - 4 mu c - k = 0, i.e. 2 (sqrt(1 + 4 zeta^2) - 2 zeta) (penalty.py, derived there)."""
    return 2.0 * (math.sqrt(1.0 + 4.0 * zeta * zeta) - 2.0 * zeta)


def penalty_bound(zeta: float) -> float:
    """omega dt_crit of an oscillator whose damper sees v_{n+1/2}: 2 (sqrt(1 + zeta^2) - zeta)."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


@pytest.mark.parametrize("zeta", ZETAS)
def test_single_damped_oscillator_closed_form(zeta):
    """Across damping ratios 0..10, the planner's critical step equals the closed form of the
    scheme (both solvers: 1e-12, rounding of a 2x2 / 4x4 eigenproblem), and the amplification
    matrix of the stepper's rules (helpers.amplification_matrix, built independently of the
    crossing condition) has an eigenvalue outside the unit circle just above it, none just below."""
    c = 2.0 * zeta * math.sqrt(K * M)
    s = _oscillator(K, c)
    want = physical_bound(zeta) / OMEGA
    for method in ("dense", "lanczos"):
        p = explicit.plan(s, dt=0.5 * want, critical_method=method)
        assert p.critical_dt == pytest.approx(want, rel=1e-12), method
        assert p.spring_dt[0] == pytest.approx(want, rel=1e-12)
        assert p.limiting == "spring 'sd'"
        # the damper's part of 4 mu^2 m = k + 4 mu c is 4 mu c / (4 mu^2 m) = 2 zeta omega dt_crit
        assert p.limited_by == ("damping" if 2 * zeta * physical_bound(zeta) > 0.5 else "stiffness")
    S = explicit._Setup(s, dt=0.5 * want, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    z = np.zeros(0)
    assert flutter_radius(amplification_matrix(S.sys, S.q0, S.v0, z, z, z, (1 - 1e-4) * want)) < 1.0
    assert flutter_radius(amplification_matrix(S.sys, S.q0, S.v0, z, z, z, (1 + 1e-4) * want)) > 1.0
    # a penalty damper of the same ratio: the half-step bound
    pk = explicit.plan(_pinned(), kp=K, damping_ratio=zeta)
    assert pk.critical_dt == pytest.approx(penalty_bound(zeta) / OMEGA, rel=1e-12)
    assert pk.joint_dt[0] == pytest.approx(pk.critical_dt, rel=1e-12)


def test_penalty_and_physical_damper_on_one_mass():
    """A penalty damper cp and a physical damper cd on the same coordinate: the critical step is
    the root of 4 mu^2 m - 2 mu (cp + 2 cd) - (kp + k) = 0 (the physical damper counts twice)."""
    s = _pinned()
    s.add_ground_point("A", [-1.0, 0.0])
    s.add_spring("sd", "ground", "A", "P", "centre", stiffness=300.0, damping=40.0)
    kp, zeta = 500.0, 0.4
    p = explicit.plan(s, kp=kp, damping_ratio=zeta)
    cp = 2.0 * zeta * math.sqrt(kp * M)
    c_eff = cp + 2.0 * 40.0
    want = 4.0 * M / (c_eff + math.sqrt(c_eff ** 2 + 4.0 * M * (kp + 300.0)))
    assert p.critical_dt == pytest.approx(want, rel=1e-12)


def test_the_damped_particle_is_refused_or_caught():
    """The issue's case: a 1 kg particle on a 1000 N s/m damper (no stiffness, no joints) is
    stable for dt <= m/c = 1e-3 s under the scheme (the undamped estimate said 2e-3 s; runs at
    1.1e-3 .. 1.9e-3 s came back 'ok' at x = -6e26 m). Planned from dt: refused above 1e-3 s,
    naming the damper. Run anyway (allow_unstable): caught, with the step and the damper named,
    although the runs are shorter than the 256-step energy check (the output checks see them)."""
    s = _oscillator(0.0, 1000.0, m=1.0)
    s.t_end = 0.2
    p = explicit.plan(s, dt=1e-4)
    assert p.critical_dt == pytest.approx(1e-3, rel=1e-12) and p.limited_by == "damping"
    for dt in (1.1e-3, 1.5e-3, 1.9e-3):
        with pytest.raises(tb.SolverError, match=r"above the critical time step 0\.001 s .*spring 'sd' limits it "
                                                 r"by its damping; that damper alone allows 0\.001 s"):
            tb.simulate(s, method="fe", dt=dt)
        with pytest.raises(tb.SolverError) as ei:
            tb.simulate(s, method="fe", dt=dt, kp=1.0, allow_unstable=True)
        msg = str(ei.value)
        assert "went unstable" in msg and f"dt = {dt:.4g} s" in msg
        assert "spring 'sd' limits it by its damping" in msg
        assert ei.value.time < 0.1 and np.all(np.isfinite(ei.value.partial.q))
        assert np.max(np.abs(ei.value.partial.q)) < 10.0  # caught long before x = -6e26 m
    r = tb.simulate(s, method="fe", dt=0.99e-3)  # just below: the slowest eigenvalue -0.987 decays it
    assert r.meta["status"] == "ok" and abs(r.v[-1, 0]) < 0.987 ** 200 * 0.1 * 2


def test_no_penalty_fits_when_a_damper_caps_the_step():
    """A mechanism with a stiff heavily damped spring (the issue's 8e5 N/m, 4e4 N s/m on a rod end
    of 1/4 of 0.1 kg along the spring: m/c = 6.25e-7 s): a dt above what the damper allows is
    refused, naming the damper and the largest step it allows, instead of 'could not fit'."""
    from twinbody.scenes.builders import chain_scene

    s = chain_scene(3)
    s.add_ground_point("G", [0.1, -0.05])
    s.add_spring("damper", "ground", "G", "L0", "b", stiffness=8e5, damping=4e4)
    phys = explicit.plan(s, kp=1e-6).spring_dt[0]     # the spring-damper alone
    m_s = explicit.plan(s, kp=1e-6).spring_m_eff[0]
    assert phys == pytest.approx(penalty.solo_dt(m_s, 8e5, 8e4), rel=1e-12)
    with pytest.raises(tb.SolverError, match=r"cannot be met with any penalty stiffness .*spring 'damper' limits "
                                             r"it by its damping; that damper alone allows") as ei:
        tb.simulate(s, method="fe", dt=1.5 * phys)
    assert f"{phys:.4g} s" in str(ei.value)
    ok = explicit.plan(s, dt=0.5 * phys)                # below it the penalties fit
    assert ok.critical_dt == pytest.approx(0.5 * phys / 0.9, rel=1e-9)


# ---------------------------------------------------------------------------- the property
def damped_chain(case: dict, speed: float = 1e-3) -> tb.Scene:
    """A chain of rods (planar: revolute joints; spatial: spherical), the first pinned to the ground
    at the origin, with spring-dampers between link ends and the ground or other links. ``case``:
    dim 2 or 3; links [(log10 mass kg, log10 length m, angle rad)]; springs [(link, other link or
    -1 for the ground, log10 k N/m, log10 c N s/m, "kc" | "k" | "c")]; seed (ground points,
    initial velocities). No gravity and initial velocities of about ``speed`` (m/s, rad/s x the
    shortest link): small enough (_run) that the chain stays near its initial configuration,
    where the critical step is planned, for the whole run."""
    dim, links = case["dim"], case["links"]
    rng = np.random.default_rng(case["seed"])
    s = tb.Scene("damped-chain", dimension=dim, gravity=[0.0] * dim, t_end=1.0)
    s.add_ground_point("O", [0.0] * dim)
    tip = np.zeros(dim)
    ends = []
    for i, (lm, ll, ang) in enumerate(links):
        m, L = 10.0 ** lm, 10.0 ** ll
        u = np.zeros(dim)
        u[0], u[1] = math.cos(ang), math.sin(ang)
        centre = tip + 0.5 * L * u
        v = speed * rng.normal(size=dim)
        if dim == 2:
            R = np.array([[u[0], -u[1]], [u[1], u[0]]])
            pts = {"a": [-0.5 * L, 0.0], "b": [0.5 * L, 0.0]}
            s.add_body(f"L{i}", mass=m, inertia=m * L * L / 12.0, position=centre.tolist(), angle=ang,
                       velocity=v.tolist(), points=pts)
        else:  # a box 0.3 L wide along its x axis, rotated by ang about z
            w = 0.3 * L
            J = [m * 2 * w * w / 12.0, m * (L * L + w * w) / 12.0, m * (L * L + w * w) / 12.0]
            e = [math.cos(ang / 2), 0.0, 0.0, math.sin(ang / 2)]
            pts = {"a": [-0.5 * L, 0.0, 0.0], "b": [0.5 * L, 0.0, 0.0]}
            s.add_body(f"L{i}", mass=m, inertia=J, position=centre.tolist(), orientation=e, velocity=v.tolist(),
                       angular_velocity=(speed / L * rng.normal(size=3)).tolist(), points=pts)
        s.add_joint(f"J{i}", "revolute" if dim == 2 else "spherical", "ground" if i == 0 else f"L{i - 1}",
                    f"L{i}", point1="O" if i == 0 else "b", point2="a")
        tip = centre + 0.5 * L * u
        ends.append((tip.copy(), L))
    for k, (i, j, lk, lc, kind) in enumerate(case["springs"]):
        i %= len(links)
        j = -1 if j < 0 or j % len(links) == i else j % len(links)
        stiff = 10.0 ** lk if "k" in kind else 0.0
        damp = 10.0 ** lc if "c" in kind else 0.0
        if j < 0:
            p, L = ends[i]
            off = rng.normal(size=dim)
            s.add_ground_point(f"G{k}", (p + 0.5 * L * off / np.linalg.norm(off)).tolist())
            s.add_spring(f"s{k}", "ground", f"G{k}", f"L{i}", "b", stiffness=stiff, damping=damp)
        else:
            s.add_spring(f"s{k}", f"L{i}", "b", f"L{j}", "b", stiffness=stiff, damping=damp)
    return s


LINKS = st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 0), st.floats(-0.5, 0.5)), min_size=1, max_size=4)
SPRINGS = st.lists(st.tuples(st.integers(0, 3), st.integers(-1, 3), st.floats(0, 6), st.floats(-2, 4),
                             st.sampled_from(["kc", "kc", "k", "c"])), min_size=1, max_size=3)
CASES = st.fixed_dictionaries(dict(dim=st.sampled_from([2, 3]), links=LINKS, springs=SPRINGS,
                                   log_kp=st.floats(2, 8), zeta=st.floats(0, 1), seed=st.integers(0, 2 ** 16)))
STEPS = 100_000


def run(case, dt, n_steps, **kw):
    """n_steps of dt, initial speeds that move the chain by about 1e-3 of its shortest link; the
    accuracy check off (this is about stability: soft random penalties may open the joints)."""
    speed = 1e-3 * min(10.0 ** ll for _, ll, _ in case["links"]) / (n_steps * dt)
    return tb.simulate(damped_chain(case, speed), method="fe", kp=10.0 ** case["log_kp"], damping_ratio=case["zeta"],
                       dt=dt, t_end=n_steps * dt, output_times=[0.0, 0.5 * n_steps * dt, n_steps * dt],
                       accuracy="off", **kw)
