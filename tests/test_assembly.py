"""Assembly of the initial state (solvers/assembly.py): what it moved is reported, judged against
the scene's size, and the bodies declared exact stay where they are, on both paths."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core, cli
from twinbody.model import compile_scene
from twinbody.solvers import assembly
from twinbody.solvers import constraints


def double_pendulum(y2: float = 0.0) -> tb.Scene:
    """Two 1 m bars (1 kg): bar pinned at the origin, bar2 pinned at bar's tip (1, 0). Written
    right, bar2's centre is at (1.5, 0); ``y2`` moves it up off its joint (issue 18's example: 1 m)."""
    s = tb.Scene("dp", gravity=[0.0, -9.81], t_end=0.2)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1.0 / 12, position=[0.5, 0.0], points={"a": [-0.5, 0.0], "b": [0.5, 0.0]})
    s.add_body("bar2", mass=1.0, inertia=1.0 / 12, position=[1.5, y2], points={"a": [-0.5, 0.0]})
    s.add_revolute("j1", "ground", "O", "bar", "a")
    s.add_revolute("j2", "bar", "b", "bar2", "a")
    return s


def tip(res, body: str, s) -> np.ndarray:
    """World position of body-frame point s of a planar body at the outputs."""
    b = res.body(body)
    c, sn = np.cos(b.angle), np.sin(b.angle)
    return b.position + np.column_stack([c * s[0] - sn * s[1], sn * s[0] + c * s[1]])


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_a_misplaced_body_is_refused_naming_the_joint_and_the_bodies(method):
    """Issue 18: bar2 1 m off its joint. Before, both paths ran (MBD turned the correctly placed
    bar by 0.5 rad) and said nothing; now an AssemblyError names the open joint, the bodies moved
    and the share of the scene's size (0.5 here, against RAISE_SHARE = 0.01)."""
    opts = dict(dt=1e-4) if method == "fe" else {}
    with pytest.raises(tb.AssemblyError) as e:
        tb.simulate(double_pendulum(1.0), method=method, **opts)
    msg = str(e.value)
    assert "leave joints 'j2' (|C| 1) open" in msg and "body 'bar2' by" in msg and "body 'bar' by" in msg
    assert "exact = true" in msg and "assembly='accept'" in msg
    rep = e.value.report
    assert rep.share > assembly.RAISE_SHARE and set(rep.moved) == {"bar", "bar2"}


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_accepted_assembly_is_reported_in_the_result_and_on_the_terminal(method):
    """assembly='accept': the run starts from the assembled state, an AssemblyWarning says what
    moved, and Result.meta["assembly"] holds each body's move, which the Result itself confirms:
    the translation is |r(t0) - r_written|, the rotation |angle(t0) - 0|, and the joints close."""
    opts = dict(dt=1e-4) if method == "fe" else {}
    with pytest.warns(tb.AssemblyWarning, match=r"moved body 'bar2' by .* to close joints 'j2'"):
        res = tb.simulate(double_pendulum(1.0), method=method, assembly="accept", output_times=[0.0, 0.2], **opts)
    meta = res.meta["assembly"]
    assert meta["open_joints"] == {"j2": 1.0} and meta["exact"] == [] and meta["share"] > assembly.RAISE_SHARE
    for name, written in (("bar", [0.5, 0.0]), ("bar2", [1.5, 1.0])):
        m = meta["moved"][name]
        b = res.body(name)
        assert m["translation"] == pytest.approx(np.linalg.norm(b.position[0] - written), rel=1e-12)
        assert m["rotation"] == pytest.approx(abs(b.angle[0]), rel=1e-12)
        assert m["displacement"] >= m["translation"]
    assert np.linalg.norm(tip(res, "bar", [0.5, 0.0])[0] - tip(res, "bar2", [-0.5, 0.0])[0]) < 1e-9


def test_exact_bodies_are_kept_and_the_others_moved():
    """bar declared exact: it keeps its written pose (angle exactly 0, centre (0.5, 0)) and only
    bar2 moves, so that its point a lands on bar's tip (1, 0); both exact: the open joint cannot
    close, and the AssemblyError says which bodies were held."""
    s = double_pendulum(1.0)
    s.body("bar").exact = True
    with pytest.warns(tb.AssemblyWarning):
        res = tb.simulate(s, assembly="accept", output_times=[0.0, 0.01])
    assert res.body("bar").angle[0] == 0.0 and list(res.body("bar").position[0]) == [0.5, 0.0]
    assert np.abs(tip(res, "bar2", [-0.5, 0.0])[0] - [1.0, 0.0]).max() < 1e-12
    assert list(res.meta["assembly"]["moved"]) == ["bar2"] and res.meta["assembly"]["exact"] == ["bar"]
    # the scene file keeps the flag; a scene without it writes no such key (its hash is unchanged)
    assert "exact = true" in s.to_toml() and "exact" not in double_pendulum().to_toml()
    assert tb.Scene.from_dict(s.to_dict()).body("bar").exact is True
    s.body("bar2").exact = True
    with pytest.raises(tb.AssemblyError, match="Bodies held exact: 'bar', 'bar2'"):
        tb.simulate(s)


def test_thresholds_between_silence_a_warning_and_an_error():
    """The judgement follows the documented shares of the scene's size: a start written to 6
    significant digits moves nothing worth saying (no warning at all), a 1 cm misplacement warns
    (share between WARN_SHARE and RAISE_SHARE), 10 cm raise."""
    shares = {}
    for y2 in (1e-6, 1e-2, 1e-1):
        cs = compile_scene(double_pendulum(y2))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, _, rep = assembly.assemble(_core.DaeSystem(cs.model), cs, 0.0, mode="accept")
        shares[y2] = rep.share
    assert shares[1e-6] < assembly.WARN_SHARE < shares[1e-2] < assembly.RAISE_SHARE < shares[1e-1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tb.simulate(double_pendulum(1e-6), t_end=0.01)
    with pytest.warns(tb.AssemblyWarning):
        tb.simulate(double_pendulum(1e-2), t_end=0.01)
    with pytest.raises(tb.AssemblyError):
        tb.simulate(double_pendulum(1e-1), t_end=0.01)


def test_inconsistent_velocities_are_projected_with_a_warning():
    """A bar pinned at its end, given the centre velocity (1, 0) along the rod: the joint allows
    no such motion. The mass-weighted projection removes exactly that component (the least change
    is dvx = -1, nothing else: the joint's rows are vx = 0 and vy - 0.5 omega = 0), so every point's
    velocity changes by 1 m/s, the whole given speed."""
    s = tb.Scene("spin", gravity=[0.0, -9.81], t_end=0.1)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1.0 / 12, position=[0.5, 0.0], velocity=[1.0, 0.0], points={"a": [-0.5, 0.0]})
    s.add_revolute("pin", "ground", "O", "bar", "a")
    with pytest.warns(tb.AssemblyWarning, match="velocities .* projected .* changed by up to 1 m/s"):
        res = tb.simulate(s, output_times=[0.0, 0.1])
    assert np.abs(res.body("bar").velocity[0]).max() < 1e-15 and res.body("bar").angular_velocity[0] == 0.0
    assert res.meta["assembly"]["moved"]["bar"]["velocity"] == pytest.approx(1.0, rel=1e-12)


def test_built_in_scenes_close_as_written():
    """Every built-in scene closes its joints as written: assembly moves nothing, says nothing."""
    for name in [n for n in tb.builtin_scenes() if n != "chain-N"] + ["chain-20"]:
        cs = compile_scene(tb.load_scene(name))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            _, _, rep = assembly.assemble(_core.DaeSystem(cs.model), cs, 0.0)
        assert rep.moved == {} and rep.open_joints == {}, name


def test_cli_check_and_run_refuse_a_misplaced_body_with_exit_2(tmp_path, capsys):
    path = tmp_path / "dp.toml"
    path.write_text(double_pendulum(1.0).to_toml())
    assert cli.main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: the initial positions of scene 'dp' leave joints 'j2'") and "Traceback" not in err
    assert cli.main(["run", str(path), "-q"]) == 2
    capsys.readouterr()
    assert cli.main(["check", str(path), "--assembly", "accept"]) == 0
    out = capsys.readouterr()
    assert "assembly           moved 2 bodies to close joints 'j2'" in out.out
    assert out.err.startswith("warning: assembling the initial state of scene 'dp' moved body")


def test_assembled_scene_is_the_start_the_solvers_use():
    """assembled_scene writes the assembled poses and velocities into a copy (rod1's default length
    and the spring's given one kept): run as written, it needs no assembly, and it gives the run of
    the original with assembly='accept' (the same start up to the assembly's tolerance, 1e-12 of
    the size, over 0.2 s at rtol 1e-8: agreement to 1e-8 m asserted)."""
    from test_particles import _mixed_planar

    s = _mixed_planar()
    fixed = assembly.assembled_scene(s)
    assert fixed.joints[1].length == pytest.approx(np.hypot(1.0 - 1.0, -0.8 - 0.0), rel=1e-12)  # rod1 as written
    assert s.joints[1].length is None and fixed.body("P1").position != s.body("P1").position
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = tb.simulate(fixed, rtol=1e-8, output_times=[0.0, 0.1, 0.2], t_end=0.2)
    assert a.meta["assembly"]["moved"] == {}
    with pytest.warns(tb.AssemblyWarning):
        b = tb.simulate(s, rtol=1e-8, output_times=[0.0, 0.1, 0.2], t_end=0.2, assembly="accept")
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-8)


def _state_on_the_joints(cs, formulation="index1", removed=()):
    """A system of compiled scene cs, its assembled q and a random velocity on the joints (G v = 0)."""
    from twinbody.solvers import ida

    sys = _core.DaeSystem(cs.model, ida.FORMULATIONS[formulation], 0.0, 0.0, list(removed))
    q, _, _ = assembly.project(sys, cs, 0.0, cs.q0, cs.v0)
    G = constraints.jacobian(sys, q, dense=True)
    v = np.random.default_rng(1).standard_normal(sys.nv)
    return sys, q, v - np.linalg.pinv(G) @ (G @ v), G


@pytest.mark.parametrize("scene", ["robot", "squeezer", "four-bar-chain"])
def test_dense_and_sparse_saddle_point_solves_agree(scene):
    """DaeSystem.accelerations (saddle.cpp): the dense LU (systems up to kDenseSaddleMax = 400
    unknowns: every start and restart of small scenes) and the sparse LU solve K [a; lambda] =
    [Q; gamma], K = [M G^T; G 0] (M, G, Q, gamma from the core's own kernels, assembled here in numpy),
    alike. Both are LUs with pivoting, backward stable: the residual is within c n eps ||K|| ||x||
    (normwise, inf-norms; c = 10 covers the growth of the pivots), and the accelerations agree with
    numpy's LAPACK solve of the same K to eps x cond(K) (c n of it). The four-bar chain's K is
    singular (its 243 rows are not independent; its runs remove the redundant rows first): a is
    still unique there, lambda is not, and the sparse LU finds it singular and solves it by least
    squares (the residual bound holds all the same)."""
    cs = compile_scene(tb.load_scene(scene))
    sys, q, v, Gd = _state_on_the_joints(cs)
    t = 0.37
    Q, _, _ = sys.applied_forces(t, q, v)
    gamma = sys.gamma(q, v, t)
    K = np.block([[sys.mass_matrix(), Gd.T], [Gd, np.zeros((sys.nc, sys.nc))]])
    rhs = np.concatenate([Q, gamma])
    n, eps = K.shape[0], np.finfo(float).eps
    out = {}
    for sparse in (True, False):
        a, lam = sys.accelerations(t, q, v, sparse=sparse)
        x = np.concatenate([a, lam])
        r = K @ x - rhs
        assert np.abs(r).max() <= 10 * n * eps * np.abs(K).sum(axis=1).max() * np.abs(x).max(), sparse
        out[sparse] = a
    bound = 10 * n * eps * np.linalg.cond(K)
    if scene != "four-bar-chain":
        assert np.abs(out[False] - out[True]).max() <= bound * np.abs(out[True]).max()
        ref = np.linalg.solve(K, rhs)[:sys.nv]
        assert np.abs(out[False] - ref).max() <= bound * np.abs(ref).max()
    # by size: the robot and the squeezer dense, the four-bar chain (243 + 242 unknowns) sparse, bit for bit
    auto = sys.accelerations(t, q, v)[0]
    assert np.array_equal(auto, out[sys.nv + sys.nc > 400])


def test_removed_rows_get_zero_multipliers_and_the_rest_carry_the_load():
    """Bricard's loop: one redundant row (joint j6 row 4) taken out of the DAE. DaeSystem.accelerations
    then solves over the 29 kept rows: the removed row's multiplier is exactly 0, the kept system
    [M G_k^T; G_k 0] [a; lambda_k] = [Q; gamma_k] holds to the LU's backward error, and the removed
    row's constraint G_r a = gamma_r holds as well (it depends on the others: the motion is
    unique), to the same size. A dense solve with the row in place is exactly singular in exact
    arithmetic; its least-squares answer (numpy's lstsq) has the same a, to eps x cond(K_k)."""
    cs = compile_scene(tb.load_scene("bricard"))
    full = _core.DaeSystem(cs.model, 1, 0.0, 0.0)
    from twinbody.solvers import ida

    q, v, *_ = ida.consistent_start(cs, "index1", (0.0, 0.0), 0.0, "accept", "remove")
    removed = ida.consistent_start(cs, "index1", (0.0, 0.0), 0.0, "accept", "remove")[5]
    assert len(removed) == 1
    sys, q, v, G = _state_on_the_joints(cs, removed=removed)
    t = 0.21
    a, lam = sys.accelerations(t, q, v)
    assert lam[removed[0]] == 0.0
    keep = np.ones(sys.nc, bool)
    keep[removed] = False
    Q, _, _ = sys.applied_forces(t, q, v)
    gamma = sys.gamma(q, v, t)
    Kk = np.block([[sys.mass_matrix(), G[keep].T], [G[keep], np.zeros((keep.sum(), keep.sum()))]])
    x = np.concatenate([a, lam[keep]])
    n, eps = Kk.shape[0], np.finfo(float).eps
    scale = np.abs(Kk).sum(axis=1).max() * np.abs(x).max()
    assert np.abs(Kk @ x - np.concatenate([Q, gamma[keep]])).max() <= 10 * n * eps * scale
    assert abs(G[removed[0]] @ a - gamma[removed[0]]) <= 10 * n * eps * np.linalg.cond(Kk) * np.abs(G).sum(axis=1).max() * np.abs(a).max()
    K = np.block([[sys.mass_matrix(), G.T], [G, np.zeros((sys.nc, sys.nc))]])
    ref = np.linalg.lstsq(K, np.concatenate([Q, gamma]), rcond=None)[0][:sys.nv]
    assert np.abs(a - ref).max() <= 10 * n * eps * np.linalg.cond(Kk) * np.abs(ref).max()
    del full


def test_an_exactly_singular_saddle_point_system_is_solved_by_least_squares():
    """A bar hung by two identical revolute joints: G has two equal row pairs and K is singular.
    Its accelerations are unique, its multipliers are not: only each pair's sum is (the single
    joint's reaction). Analytic: the bar swinging from rest at angle theta about its end,
    theta'' = -m g (l/2) cos(theta) / I_O. The dense LU meets an exactly zero pivot and falls back
    to the regularized normal equations (saddle.cpp; eps = 1e-12 of the largest diagonal entry of
    G M^-1 G^T), whose answer splits the reaction equally by symmetry: lambda_1 = lambda_2 =
    lambda / 2, up to the round-off of its right-hand side in the null space of G M^-1 G^T amplified
    by 1 / eps: relative c x 2.2e-16 / 1e-12 (c = 10; the sums and a do not see that component, G^T
    maps it to zero). The sparse LU's elimination
    order meets a round-off pivot instead and returns one admissible split: a and the sums hold to
    its backward error (1e-11 relative covers c n eps cond of the regular part)."""
    def pendulum(joints):
        s = tb.Scene("p2", gravity=[0.0, -9.81], t_end=0.1)
        s.add_ground_point("O", [0.0, 0.0])
        th = 0.3
        s.add_body("bar", mass=2.0, inertia=2.0 / 12, position=[0.5 * np.cos(th), 0.5 * np.sin(th)], angle=th,
                   points={"a": [-0.5, 0.0]})
        for k in range(joints):
            s.add_revolute(f"j{k}", "ground", "O", "bar", "a")
        return s

    one, two = (compile_scene(pendulum(k)) for k in (1, 2))
    s1, s2 = _core.DaeSystem(one.model, 1, 0.0, 0.0), _core.DaeSystem(two.model, 1, 0.0, 0.0)
    a1, l1 = s1.accelerations(0.0, one.q0, one.v0)
    I_O = 2.0 / 12 + 2.0 * 0.25
    assert abs(a1[2] - (-2.0 * 9.81 * 0.5 * np.cos(0.3) / I_O)) <= 1e-13 * abs(a1[2])
    tol = dict(rtol=1e-11, atol=1e-11 * np.abs(l1).max())
    for sparse in (False, True):
        a2, l2 = s2.accelerations(0.0, two.q0, two.v0, sparse=sparse)
        np.testing.assert_allclose(a2, a1, rtol=1e-11, atol=1e-11 * np.abs(a1).max())
        np.testing.assert_allclose(l2[:2] + l2[2:], l1, **tol)
        if not sparse:  # the least-squares split
            split = dict(rtol=0, atol=10 * np.finfo(float).eps / 1e-12 * np.abs(l1).max())
            np.testing.assert_allclose(l2[:2], l1 / 2, **split)
            np.testing.assert_allclose(l2[2:], l1 / 2, **split)
