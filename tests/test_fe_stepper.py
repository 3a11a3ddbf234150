"""The FE path's machinery: the critical-step estimate and the instability error, the penalty
parameters, the equilibrium start, the generic joint path, the energy bookkeeping, describe/CLI.

Sources of the expected values: the benchmark file (/work/shared/benchmarks/andrews-squeezer.md:
t0 reactions and accelerations), the MBD path's consistent start, finite differences of the
stepper's own forces, and the amplification matrix of the central-difference scheme.
"""
import io
import math
from contextlib import redirect_stdout

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.cli import main as cli_main
from twinbody.scenes.builders import chain_scene
from twinbody.solvers import explicit, penalty
from helpers import amplification_matrix, fe_allocations, flutter_radius

KP = 1e8  # N/m, one stiffness for every joint: the "dt from kp" policy


@pytest.fixture(scope="module")
def plan_kp():
    return explicit.plan("squeezer", kp=KP)


@pytest.fixture(scope="module")
def setup_dt():
    return explicit._Setup("squeezer", dt=4e-6, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                           equilibrium_start=False)


# ----------------------------------------------------------------------------- critical step
def test_plan_from_dt(setup_dt):
    """kp from dt: every joint starts at the largest kp it could have alone, then one common factor
    (0.630 here: joints that share bodies couple) brings the model's critical step to dt / 0.9."""
    p = setup_dt.plan
    assert p.policy == "dt" and p.dt == 4e-6
    assert p.critical_dt == pytest.approx(4e-6 / 0.9, rel=1e-9)
    assert 0.55 < p.scale < 0.7
    # each joint alone would be stable up to dt / (0.9 sqrt(alpha)), the same for all joints
    assert np.allclose(p.joint_dt, p.joint_dt[0], rtol=1e-12)
    assert p.joint_dt[0] == pytest.approx(p.critical_dt / math.sqrt(p.scale), rel=1e-9)
    # damping ratio 0.1 of each joint's critical damping
    assert np.allclose(p.cp / (2 * np.sqrt(p.kp * p.m_eff)), 0.1, rtol=1e-12)
    assert p.limiting == "joint 'B'"


def test_effective_masses(setup_dt):
    """m_eff = 1 / lambda_max(G M^-1 G^T). The ground joint O on K1 at (-ra, 0): 1/m1 + ra^2/I1
    along the direction normal to the arm (benchmark data m1 = 0.04325, I1 = 2.194e-6, ra = 0.00092)."""
    m_eff = setup_dt.plan.m_eff
    j = setup_dt.cs.joint_names.index("O")
    assert m_eff[j] == pytest.approx(1 / (1 / 0.04325 + 0.00092 ** 2 / 2.194e-6), rel=1e-9)


def test_linearization_against_finite_differences(setup_dt):
    """K = -dF/dq of the C++ linearization equals central differences of the stepper's own forces
    (reset() then record() gives a = M^-1 F at any state)."""
    S, p = setup_dt, setup_dt.plan
    sys = S.sys
    sys.set_penalty(p.kp, 0 * p.cp, p.offset, False)   # no dampers: a = M^-1 F(q) exactly
    m = sys.mass()
    K, _ = penalty._matrices(sys, 0.0, S.q0, S.v0, p.kp, p.cp, p.offset, dense=True)
    h = 1e-9
    Kfd = np.zeros_like(K)
    for i in range(len(S.q0)):
        a = []
        for sgn in (1, -1):
            q = S.q0.copy()
            q[i] += sgn * h
            sys.reset(0.0, q, S.v0, 4e-6)
            a.append(sys.record()["a"] * m)
        Kfd[:, i] = -(a[0] - a[1]) / (2 * h)
    assert np.max(np.abs(0.5 * (Kfd + Kfd.T) - K)) < 1e-6 * np.max(np.abs(K))


def test_critical_step_is_where_the_scheme_goes_unstable(setup_dt):
    """Spectral radius of the scheme's amplification matrix (helpers.amplification_matrix: state
    q_n, v_{n-1/2}, a_n) over its eigenvalues with negative real part (the flutter ones): below 1 at
    0.99 of the estimate, above 1 at 1.01; and the Lanczos estimate for big models agrees with the
    dense one (to the iteration's 1e-13 and the dense eigensolver's rounding)."""
    S, p = setup_dt, setup_dt.plan
    assert flutter_radius(amplification_matrix(S.sys, S.q0, S.v0, p.kp, p.cp, p.offset, 0.99 * p.critical_dt)) < 1.0
    assert flutter_radius(amplification_matrix(S.sys, S.q0, S.v0, p.kp, p.cp, p.offset, 1.01 * p.critical_dt)) > 1.001
    big = penalty.critical_step(S.sys, 0.0, S.q0, S.v0, p.kp, p.cp, p.offset, method="lanczos")
    assert big.dt == pytest.approx(p.critical_dt, rel=1e-10)


def test_run_at_0p9_critical_is_stable(plan_kp):
    """kp = 1e8 N/m everywhere: critical step 5.66e-6 s (joint E23 limits it). 0.5 s at 0.9 x it."""
    assert plan_kp.critical_dt == pytest.approx(5.66e-6, rel=1e-3)
    assert plan_kp.limiting == "joint 'E23'"
    r = tb.simulate("squeezer", method="fe", kp=KP, dt=0.9 * plan_kp.critical_dt)
    assert r.t[-1] == pytest.approx(0.5, abs=plan_kp.critical_dt)
    assert r.constraint_violation.max() < 1e-4          # measured 8.2e-6 m
    assert np.ptp(r.energy.balance) < 1e-4               # J, measured 4e-5


def test_run_at_1p5_critical_blows_up_and_is_caught(plan_kp):
    dt = 1.5 * plan_kp.critical_dt
    times = np.arange(0, 1e-3, 1e-5)
    with pytest.raises(tb.SolverError) as ei:
        tb.simulate("squeezer", method="fe", kp=KP, dt=dt, allow_unstable=True, output_times=times, t_end=0.01)
    e = ei.value
    msg = str(e)
    assert "went unstable at t = " in msg and "joint 'E23'" in msg and f"{plan_kp.critical_dt:.4g}" in msg
    assert 0 < e.time < 2e-4                               # measured 6.8e-5 s (step 8)
    part = e.partial
    assert part is not None and part.meta["status"] == "failed"
    assert len(part.t) >= 3 and part.t[-1] <= e.time       # the outputs before the blow-up are kept
    assert np.all(np.isfinite(part.q)) and part.t[0] == 0.0


def test_blow_up_is_caught_by_the_energy_check_too(plan_kp):
    """With the separation limit out of the way, the energy criterion (or the finiteness check)
    stops the run."""
    with pytest.raises(tb.SolverError, match="energy balance grew|not finite") as ei:
        tb.simulate("squeezer", method="fe", kp=KP, dt=1.5 * plan_kp.critical_dt, allow_unstable=True,
                    max_separation=1e300, t_end=0.01)
    assert ei.value.time < 5e-3


def test_dt_above_critical_is_an_error(plan_kp):
    with pytest.raises(tb.SolverError, match=f"the largest stable dt is {plan_kp.critical_dt:.4g} s"):
        tb.simulate("squeezer", method="fe", kp=KP, dt=1.01 * plan_kp.critical_dt)
    r = tb.simulate("squeezer", method="fe", kp=KP, t_end=1e-3)  # no dt: 0.9 x critical
    assert r.stats["dt"] == pytest.approx(0.9 * plan_kp.critical_dt, rel=1e-12)


def test_bad_options():
    for kw, match in ((dict(), "needs dt= "), (dict(dt=4e-6, safety=1.5), "safety"),
                      (dict(dt=-1.0), "dt must be"), (dict(dt=4e-6, damping_ratio=-0.1), "damping_ratio"),
                      (dict(kp={"O": 1e8}), "missing"), (dict(dt=4e-6, smoothing_shape="square"), "smoothing_shape")):
        with pytest.raises(tb.SolverError, match=match):
            tb.simulate("squeezer", method="fe", t_end=1e-4, **kw)


# ----------------------------------------------------------------------------- forces and starts
def test_start_accelerations_are_the_unconstrained_ones():
    """At t0 the joints are closed (to 1e-17 m): the penalty forces vanish and a = M^-1 Q, with Q
    from the core's eval_forces (the MBD path's applied forces)."""
    r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=1e-4)
    cs = tb.model.compile_scene(tb.load_scene("squeezer"))
    dae = _core.DaeSystem(cs.model)
    Q, _, _ = dae.applied_forces(0.0, r.q[0], r.v[0])
    assert np.max(np.abs(r.a[0] - Q / dae.mass())) < 1e-9 * np.max(np.abs(Q / dae.mass()))


def test_equilibrium_start_carries_the_mbd_reactions():
    """Preloaded penalty joints: at t0 the FE reactions are the benchmark's (ground on K3 at B,
    K2 on K3 at E, ground on K1 at O) and the accelerations the constrained ones (beta'' =
    14222.44 rad/s^2, K2: 3555.611 rad/s^2, all others zero: dead centre)."""
    r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=1e-4, equilibrium_start=True)
    assert r.joint("B").force[0] == pytest.approx([-45.576, 107.119], abs=5e-4)
    assert r.joint("E23").force[0] == pytest.approx([98.5669, -6.1227], abs=5e-5)
    assert r.joint("O").force[0] == pytest.approx([98.615, -5.344], abs=5e-4)
    alpha = r.a[0, 2::3]
    assert alpha[0] == pytest.approx(14222.4439199541, rel=1e-7)
    assert alpha[1] == pytest.approx(3555.611, abs=2e-3)
    assert np.max(np.abs(alpha[2:])) < 1e-6 * alpha[0]
    # the offsets are -lambda0 / kp (0.14 um at B): the penalty deflection at t0 is the preload
    off = r.meta["penalty_offset"]["B"]
    assert np.linalg.norm(off) * r.stats["kp"]["B"] == pytest.approx(np.hypot(45.576, 107.119), rel=1e-5)
    assert r.joint("B").violation[0] == pytest.approx(np.linalg.norm(off), rel=1e-9)


def test_generic_joint_path_matches_the_fast_loop():
    """Every joint through the core's eval_joints() and G blocks gives the same run as the
    specialised point-coincidence loop (rounding only)."""
    a = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.005)
    b = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.005, generic=True)
    assert np.max(np.abs(a.q - b.q)) < 1e-12
    assert np.max(np.abs(a.multipliers - b.multipliers)) < 1e-6 * np.max(np.abs(a.multipliers))
    assert np.max(np.abs(a.energy.balance - b.energy.balance)) < 1e-12


def test_smoothing_ramps_and_their_work():
    """The ramped spring does work (its free length moves): counted in work, so the balance holds
    through the ramp; the drive law is ramped too (0 at t0, full at 0.5 ms)."""
    for shape in ("linear", "cosine"):
        r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=2e-3, smoothing=5e-4, smoothing_shape=shape,
                        output_times=np.arange(0, 2e-3 + 1e-12, 4e-5))
        d = r.drive("drive")
        assert d[0] == 0.0 and d[r.at(5e-4)] == pytest.approx(0.033) and d[r.at(2.4e-4)] < 0.033 * 0.6
        sp = r.spring("spring")
        assert sp.force[0] == pytest.approx(0.0, abs=1e-9)        # no load at t0
        assert sp.free_length[r.at(1e-3)] == pytest.approx(0.07785)
        assert r.energy.work[-1] > 1.4                              # the spring's 1.44 J went in as work
        assert np.ptp(r.energy.balance) < 1e-5 * r.energy.work[-1]


def test_output_times_round_to_steps_and_progress():
    seen = []
    r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=1e-3, output_times=[0.0, 1.1e-5, 5e-4],
                    progress=seen.append)
    assert np.allclose(r.t, [0.0, 1.2e-5, 5e-4, 1e-3], rtol=0, atol=1e-15)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0)
    st = r.stats
    for key in ("steps", "dt", "cpu_time", "wall_time", "kp", "cp", "critical_dt", "limiting", "us_per_step"):
        assert key in st
    assert st["steps"] == 250 and set(st["kp"]) == set(r.names["joints"])


def _numpy_rows(vals, i0, i1, nc, t0, h, bps):
    """The FE output rows as _step_rows formed them with numpy before explicit_rows.cpp: the
    distinct rint((t - t0) / h), their times t0 + n h snapped to the nearest breakpoint, then to the
    nearest requested time of vals[:nc], within 1e-9 h and only where still the plain step time."""
    st = np.rint((vals[i0:i1] - t0) / h).astype(np.int64)
    steps = st[np.concatenate(([True], st[1:] != st[:-1]))] if len(st) else st
    times = t0 + steps * h
    for cands in (bps, vals[:nc]):
        if len(cands) == 0:
            continue
        near = np.minimum(np.maximum(np.searchsorted(cands, times), 1), len(cands) - 1)
        near = np.where(np.abs(cands[near - 1] - times) <= np.abs(cands[near] - times), near - 1, near)
        snap = (np.abs(cands[near] - times) <= 1e-9 * h) & (times == t0 + steps * h)
        times = np.where(snap, cands[near], times)
    return steps, times


def test_fe_output_rows_are_the_numpy_rows():
    """explicit_rows.cpp's one pass gives numpy's steps and times bit for bit (no contraction in that
    file): random grids with several requested times a step (ties at half steps among them),
    requested times one rounding off a step time (snapped), breakpoints on and off the grid, one
    or no candidate, chunks starting inside the grid."""
    rng = np.random.default_rng(7)
    for trial in range(300):
        h = float(rng.choice([1e-6, 4e-6, 3.75e-5, 0.1 / 3]))
        t0 = float(rng.choice([0.0, 0.25, -1e-3]))
        n = int(rng.integers(1, 400))
        kind = trial % 3
        if kind == 0:    # on step times up to an ulp or two
            k = np.sort(rng.integers(0, 3 * n, n))
            vals = t0 + k * h
            vals = vals + rng.integers(-2, 3, n) * np.spacing(np.abs(vals) + h)
        elif kind == 1:  # denser than the steps, halves among them (ties to even)
            vals = t0 + np.sort(rng.integers(0, 4 * n, n)) * (h / 4)
        else:            # anywhere
            vals = t0 + np.sort(rng.uniform(0, n * h, n))
        vals = np.maximum.accumulate(vals)
        nb = int(rng.integers(0, 4))
        bps = np.sort(np.concatenate([rng.choice(vals, min(nb, n)), t0 + rng.integers(0, 3 * n, nb) * h]))
        i0 = int(rng.integers(0, n))
        i1 = int(rng.integers(i0 + 1, n + 1))
        nc = int(rng.integers(0, n + 1)) if trial % 10 == 0 else min(n, i1 + 1)
        want = _numpy_rows(vals, i0, i1, nc, t0, h, bps)
        got = _core.fe_output_rows(vals, i0, i1, nc, t0, h, bps)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]), (trial, h, t0)
    with pytest.raises(ValueError, match="fe_output_rows"):
        _core.fe_output_rows(np.zeros(3), 2, 1, 3, 0.0, 1e-3, np.zeros(0))


def test_run_loop_rows_deflections_and_calls():
    """explicit_run.cpp's row loop: each row's deflection |e_t| per joint is the Euclidean norm of
    the joint's translational penalty rows of e (numpy on the rows the loop wrote: the same
    products and sums, so equal to rounding, 1e-15 relative; a scene with spatial joints, whose
    rotational rows must stay out); a call cut short by its wall-time budget leaves the stepper
    where the next call goes on, bit for bit; and a run's chunks (one C++ call per 0.05 s, or per
    1 % of the steps with a progress callback) do not change its result."""
    S = explicit._Setup("bricard", dt=5e-5, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    sys, nj = S.sys, len(S.cs.joint_names)
    groups = penalty.row_groups(sys)
    assert any(nr for _, nr in groups[:nj])

    def rows(n):
        return {k: np.zeros((n,) + shape) for k, shape in explicit.row_buffers(sys, nj).items()}

    def configure():
        explicit.configure(S, max_separation=None, energy_growth=0.5, max_angle=0.1, max_dissipation=0.1,
                           follow_masses=None, generic=False)

    steps = np.array([3, 1, 7, 2, 5] * 20, np.int64)
    configure()
    A = rows(len(steps))
    assert sys.run(steps, *explicit.rows_at(A, 0)) == len(steps)
    for j, ((r0, _), (nt, _)) in enumerate(zip(S.cs.joint_rows, groups)):
        ref = np.sqrt(np.sum(A["e"][:, r0:r0 + nt] ** 2, axis=1))
        assert np.allclose(A["sep"][:, j], ref, rtol=1e-15, atol=0) and np.all(ref > 0)
    configure()
    B, i = rows(len(steps)), 0
    while i < len(steps):  # budget 0: every call returns after its first row
        got = sys.run(steps[i:], *explicit.rows_at(B, i), budget=0.0)
        assert got == 1
        i += got
    for k in A:
        assert np.array_equal(A[k], B[k]), k
    opts = dict(method="fe", dt=4e-6, t_end=2e-3, output_times=np.linspace(0, 2e-3, 301))
    plain, seen = tb.simulate("squeezer", **opts), []
    chunked = tb.simulate("squeezer", progress=seen.append, **opts)
    assert len(seen) > 50 and np.array_equal(plain.q, chunked.q) and np.array_equal(plain.multipliers,
                                                                                     chunked.multipliers)
    assert np.array_equal(plain.joint("B").violation, chunked.joint("B").violation)


def test_describe_and_cli_check(plan_kp):
    text = explicit.describe("squeezer", dt=4e-6)
    assert "critical time step of the model at t0: 4.4444e-06 s" in text and "limited by joint 'B'" in text
    for name in ("O", "F", "E23", "E34", "E36", "G", "H", "A5", "A7", "B"):
        assert f"\n  {name} " in text
    out = io.StringIO()
    with redirect_stdout(out):
        rc = cli_main(["check", "squeezer", "--method", "fe", "--kp", "1e8"])
    assert rc == 0 and "limited by joint 'E23'" in out.getvalue() and "kp [N/m]" in out.getvalue()
    with redirect_stdout(io.StringIO()):
        rc = cli_main(["check", "squeezer", "--method", "fe", "--kp", "1e8", "--dt", "1e-5"])
    assert rc == 1


@pytest.mark.parametrize("name, dt", [("robot", 3.75e-5), ("bricard", 5e-5)])
def test_a_reused_stepper_runs_as_a_new_one(name, dt):
    """solve() hands its stepper back to the compiled scene (explicit._Setup.release) and the next
    run takes it: after runs with other penalties, the generic joint path, an equilibrium start and
    followed masses, a run equals, bit for bit, the same run on a new stepper (the same operations
    in the same order from the same state), and the stepper is the same object."""
    from twinbody.model import compile_scene

    scene = tb.load_scene(name)
    idle = compile_scene(scene).memo.setdefault(("fe", "idle steppers"), [])
    idle.clear()
    opts = dict(method="fe", dt=dt, t_end=200 * dt, output_times=np.linspace(0.0, 200 * dt, 21))
    fresh = tb.simulate(scene, **opts)
    (stepper,) = idle
    tb.simulate(scene, **dict(opts, dt=dt / 2, generic=True, equilibrium_start=True, follow_masses=True))
    tb.simulate(scene, **dict(opts, kp=1e7, dt=None, damping_ratio=0.3))
    again = tb.simulate(scene, **opts)
    assert idle == [stepper]
    for group in ("q", "v", "a", "multipliers"):
        assert np.array_equal(getattr(again, group), getattr(fresh, group)), group
    for f in ("kinetic", "potential", "work", "dissipated", "penalty"):
        assert np.array_equal(getattr(again.energy, f), getattr(fresh.energy, f)), f
    assert again.stats["kp_end"] == fresh.stats["kp_end"]


# ----------------------------------------------------------------------------- chains
def test_chain_scene_and_its_energy():
    """The chain builder, and a falling chain on the FE path: no drives, no physical dampers, so
    K + V + V_pen + dissipated is constant (measured spread 9e-11 J for 10 links over 0.05 s)."""
    s = chain_scene(10)
    assert len(s.bodies) == 10 and len(s.joints) == 10 and s.joints[0].body1 == "ground"
    r = tb.simulate(s, method="fe", dt=1e-5, t_end=0.05)
    assert r.energy.kinetic[-1] > 0.1                       # it falls
    assert np.ptp(r.energy.balance) < 1e-8
    assert r.constraint_violation.max() < 1e-6
    big = explicit.plan(chain_scene(150), dt=1e-5)          # 450 dofs: the modal estimate
    assert big.method.endswith("(Lanczos, safeguarded iteration)") and big.critical_dt == pytest.approx(1e-5 / 0.9, rel=1e-6)
    S = explicit._Setup(chain_scene(40), dt=1e-5, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    p = S.plan
    modal = penalty.critical_step(S.sys, 0.0, S.q0, S.v0, p.kp, p.cp, p.offset, method="lanczos")
    assert p.method.startswith("quadratic") and modal.dt == pytest.approx(p.critical_dt, rel=1e-4)


def test_inner_loop_does_not_allocate():
    """malloc/calloc/realloc counted (LD_PRELOAD shim) around advance(1000) and advance(100000)."""
    rc, out = fe_allocations(["squeezer"])
    assert rc == 0 and "advance(100000): 0" in out, out


def test_reactions_follow_the_convention_free_body():
    """Reaction = force of the joint's first body (or the ground) on its second body: Newton's law
    for K1 (joints O: ground-K1, F: K1-K2) and K5 (G: K4-K5, A5: ground-K5), which carry no other
    forces, holds with the reported reactions and accelerations to rounding."""
    r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.02)
    m1, m5 = 0.04325, 0.07050
    lhs1 = m1 * r.body("K1").acceleration
    rhs1 = r.joint("O").force - r.joint("F").force
    lhs5 = m5 * r.body("K5").acceleration
    rhs5 = r.joint("G").force + r.joint("A5").force
    scale = np.max(np.abs(rhs1))
    assert np.max(np.abs(lhs1 - rhs1)) < 1e-9 * scale and np.max(np.abs(lhs5 - rhs5)) < 1e-9 * scale


def test_no_joints_a_mass_on_a_spring():
    """No joints: the spring alone sets the critical step, 2 sqrt(m/k) for an undamped oscillator
    (m = 2 kg, k = 800 N/m: 0.1 s); the FE path is then plain leapfrog: energy to (omega dt)^2."""
    s = tb.Scene("oscillator", t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("m", mass=2.0, inertia=0.1, position=[0.3, 0.0])
    s.add_spring("k", "ground", "O", "m", [0.0, 0.0], stiffness=800.0, free_length=0.2)
    p = explicit.plan(s, dt=1e-3)
    assert p.critical_dt == pytest.approx(0.1, rel=1e-9) and p.limiting == "spring 'k'"
    r = tb.simulate(s, method="fe", dt=1e-3)
    E = r.energy.total
    assert np.ptp(E) < 2e-4 * E[0]                          # (omega dt)^2 / 8 = 5e-5 of the energy
    with pytest.raises(tb.SolverError, match="above the critical time step 0.1 s"):
        tb.simulate(s, method="fe", dt=0.15)


# ----------------------------------------------------------------------------- output rows
@pytest.mark.parametrize("name, dt, steps", [("squeezer", 4e-6, (1, 500, 511)),
                                              ("robot", 3.75e-5, (13332, 13333, 13334))])
def test_record_reuses_the_step(name, dt, steps):
    """An output row at step n reuses the step's own force evaluation (lambda, e, the energies)
    where no drive-law segment boundary falls in the kick interval (ExplicitStepper::record). The row
    must equal, bit for bit, the row recorded after a restore of the same state, which evaluates
    the forces afresh with the same operations, and the run must continue the same after a record
    as without it. The robot's torques jump at t = 0.5 s: at dt = 3.75e-5 the kick of step 13333
    (t = 0.49999875 s) holds the jump (the record evaluates the left, right and kick modes), those of
    13332 and 13334 do not."""
    S = explicit._Setup(name, dt=dt, kp=None, damping_ratio=explicit.DEFAULT_DAMPING_RATIO,
                        safety=explicit.DEFAULT_SAFETY, smoothing=None, equilibrium_start=False)
    explicit.configure(S, max_separation=1e300, energy_growth=1e300, max_angle=1e300, max_dissipation=None,
                       follow_masses=None, generic=False)
    sys = S.sys
    keys = ("q", "v", "a", "lam", "e", "work", "dissipated", "penalty_energy", "kinetic", "potential")

    def same(r1, r2):
        for k in keys:
            assert np.array_equal(np.asarray(r1[k]), np.asarray(r2[k])), k

    for n in steps:
        sys.reset(S.t0, S.q0, S.v0, S.plan.dt)
        assert sys.advance(n) == n
        row = sys.record()
        sys.restore(sys.snapshot())  # same state, no kept evaluation
        same(row, sys.record())
        assert sys.advance(7) == 7
        after = sys.record()
        sys.reset(S.t0, S.q0, S.v0, S.plan.dt)
        assert sys.advance(n + 7) == n + 7
        same(after, sys.record())
