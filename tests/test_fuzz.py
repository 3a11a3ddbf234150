"""Fuzzing (hypothesis): generated and mutated time-law expressions, scene files and TOML text.
Loading and a short simulation either succeed with finite numbers or raise the package's own
error (TwinbodyError): never another exception (a C++ exception leaking, a TypeError from a field
of the wrong type), a hang, or a NaN result returned as success.

The CI run is bounded (FUZZ_EXAMPLES examples per property, default 40); benchmarks/fuzz.py runs
the same properties long (TWINBODY_FUZZ_EXAMPLES=...) and reports what ran and what it found.
Regressions found by fuzzing are pinned as explicit examples (@example) and in test_fuzz_regressions.
"""
from __future__ import annotations

import copy
import math
import os
import tomllib
from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

import twinbody as tb
from twinbody.scenes.toml import _dump_toml
from twinbody.solvers import explicit
from twinbody.expression import FUNCTIONS_1, FUNCTIONS_2
from twinbody.timelaw import compile_law, eval_law

from test_fe_critical import CASES, STEPS as CRITICAL_STEPS, damped_chain, run as fe_chain_run

N = int(os.environ.get("TWINBODY_FUZZ_EXAMPLES", "40"))
SIM_N = max(10, N // 2)
FUZZ = settings(max_examples=N, deadline=None, derandomize="TWINBODY_FUZZ_SEED" not in os.environ,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])
# no shrinking of the simulation properties: a failing case can take the time limit per attempt
SIM = settings(FUZZ, max_examples=SIM_N, phases=[Phase.explicit, Phase.reuse, Phase.generate])
RUN_LIMIT = 20  # s: a short run still going after this is a hang
BASE = "squeezer-testset"
TEXT = (resources.files("twinbody.scenes") / f"{BASE}.toml").read_text()
DATA = tomllib.loads(TEXT)
TIMES = [0.0, 1e-3, 0.01, 0.5, 1.0, 2.0, -1.0, 1e300]


# ---------------------------------------------------------------------------- expressions
NUMBERS = st.one_of(st.integers(0, 10 ** 6).map(str), st.floats(0, 1e6, allow_nan=False).map(repr),
                    st.sampled_from(["1e308", "1e309", "1e-320", "0", "0.0", ".5", "5.", "1e400", "9" * 400,
                                     "0x10", "1_000", "1e", "inf", "nan"]))
NAMES = st.sampled_from(["t", "pi", "e", "t", "t", "T", "x", "tt", "Pi", "sinh", "foo"])


def _expr(depth: int):
    leaf = st.one_of(NUMBERS, NAMES)
    if depth <= 0:
        return leaf
    sub = st.deferred(lambda: _expr(depth - 1))
    return st.one_of(
        leaf,
        st.tuples(sub, st.sampled_from(["+", "-", "*", "/", "^", "**", "//", "%"]), sub).map(" ".join),
        st.tuples(st.sampled_from(FUNCTIONS_1 + ("log", "sqrt", "foo")), sub).map(lambda a: f"{a[0]}({a[1]})"),
        st.tuples(st.sampled_from(FUNCTIONS_2), sub, sub).map(lambda a: f"{a[0]}({a[1]}, {a[2]})"),
        sub.map(lambda s: f"({s})"), sub.map(lambda s: f"-{s}"), sub.map(lambda s: f"1/({s} - t)"),
    )


EXPRESSIONS = st.one_of(_expr(4),
                        st.integers(1, 400).map(lambda n: "(" * n + "t" + ")" * n),        # deep nesting
                        st.integers(1, 400).map(lambda n: "-" * n + "t"),
                        st.integers(1, 200).map(lambda n: "sin(" * n + "t" + ")" * n),
                        st.integers(1, 80).map(lambda n: "+".join(["t*t"] * n)),          # long programs
                        st.integers(1, 80).map(lambda n: "t" + "*(t+1" * n + ")" * n),     # deep stacks
                        st.text(alphabet="t0123456789.+-*/^()e, sinpqrcoaxm", max_size=40))  # noise


def _same(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)


@FUZZ
@given(EXPRESSIONS)
@example("1/(t - 1)")                # division by zero at t = 1
@example("(" * 101 + "t" + ")" * 101)  # deeper than MAX_NESTING
@example("9" * 400)                  # a number beyond double
def test_expression_compiles_or_raises_expression_error(expr):
    """Any text: compiles, or ExpressionError (a SceneError). Compiled, the Python and the C++
    evaluators agree at every t (NaN and inf included: division by zero at some t is a value)."""
    try:
        law = compile_law(expr, path="torque[0].value")
    except tb.SceneError:
        return
    ts = np.array(TIMES)
    cpp = eval_law(law, ts)
    for t, c in zip(TIMES, cpp):
        py = law.eval_py(t)
        assert isinstance(py, float)
        assert _same(py, float(c)), (expr, t, py, c)


LAW_SPECS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 30, 10 ** 30), st.booleans(),
    EXPRESSIONS, st.none(), st.lists(st.floats(), max_size=3),
    st.fixed_dictionaries({"piecewise": st.lists(st.tuples(st.floats(-1, 2), st.one_of(st.floats(), EXPRESSIONS))
                                                .map(list), max_size=4)}),
    st.fixed_dictionaries({"ramp": st.dictionaries(st.sampled_from(["t0", "t1", "from", "to", "x"]),
                                                   st.one_of(st.floats(), st.text(max_size=3)), max_size=5)}),
    st.fixed_dictionaries({"table": st.fixed_dictionaries(
        {"t": st.lists(st.floats(-1, 2), max_size=5), "value": st.lists(st.floats(), max_size=5)},
        optional={"interpolation": st.sampled_from(["linear", "step", "cubic"])})}),
    st.dictionaries(st.text(max_size=8), st.integers(), max_size=2),
)


@FUZZ
@given(LAW_SPECS)
def test_law_spec_compiles_or_raises_scene_error(spec):
    spec = None if spec is None else spec
    try:
        law = compile_law(spec, path="torque[0].value")
    except tb.SceneError:
        return
    vals = eval_law(law, np.array(TIMES))
    assert vals.shape == (len(TIMES),)


# ---------------------------------------------------------------------------- short simulations
def _check_run(scene, method: str, time_limit):
    """A short run: a Result whose numbers are all finite, or a TwinbodyError."""
    opts = dict(t_end=2e-3, output_times=[0.0, 1e-3, 2e-3])
    if method == "fe":
        opts["dt"] = 1e-5
    else:  # a violent but legitimate scene (a 5e4 N m torque on the crank) takes millions of steps:
        opts["max_num_steps"] = 20000  # the step budget turns it into a SolverError (fuzz finding 1)
    try:
        with time_limit(RUN_LIMIT):
            res = tb.simulate(scene, method=method, **opts)
    except tb.TwinbodyError:
        return None
    except TimeoutError:
        raise AssertionError(f"{method} run still going after {RUN_LIMIT} s (a hang): torque law "
                             f"{scene.torques[0].value if scene.torques else None!r}\n{scene.to_toml()}") from None
    for name in ("t", "q", "v", "a", "multipliers", "reaction_force", "joint_violation", "spring_values",
                 "drive_values"):
        arr = np.asarray(getattr(res, name))
        assert np.all(np.isfinite(arr)), f"{method}: {name} not finite in a Result returned as success"
    assert np.all(np.isfinite(res.energy.total))
    return res


@SIM
@given(st.one_of(EXPRESSIONS, st.sampled_from(["0.033/(t - 0.001)", "sqrt(0.001 - t)", "log(t)", "1e308*t*t",
                                                "0.033*sin(1e6*t)", "tan(pi/2 + 0*t)", "0/0 + t"])),
       st.sampled_from(["mbd", "fe"]))
@example("sqrt(0.001 - t)", "fe")   # NaN from t = 1 ms on: the FE stepper must refuse it
@example("0.033/(t - 0.001)", "mbd")
@example("---(54355)", "mbd")       # fuzz finding 1: minutes of IDA steps; max_num_steps bounds them
def test_drive_law_in_a_short_run(time_limit, expr, method):
    scene = tb.load_scene(BASE)
    scene.torques[0].value = expr
    try:
        scene.validate()
    except tb.SceneError:
        return
    _check_run(scene, method, time_limit)


# ---------------------------------------------------------------------------- state laws
# what a law may read on the squeezer (its joint O, bodies K1..K7), and what it may not
STATE_LEAVES = st.sampled_from(["q('O')", "qd('O')", "q('E23')", "x('K1')", "vy('K3')", "angle('K2')",
                                "omega('K7')", "q('nope')", "x('K9')", "q('O', 1)", "z('K1')", "q('O'",
                                "q(O)", "q(\"O\")", "q", "x('')", "vx('K1', 0)", "q('O', -1)"])


def _state_expr(depth: int):
    leaf = st.one_of(NUMBERS, NAMES, STATE_LEAVES)
    if depth <= 0:
        return leaf
    sub = st.deferred(lambda: _state_expr(depth - 1))
    return st.one_of(leaf, st.tuples(sub, st.sampled_from(["+", "-", "*", "/", "^"]), sub).map(" ".join),
                     st.tuples(st.sampled_from(FUNCTIONS_1), sub).map(lambda a: f"{a[0]}({a[1]})"),
                     st.tuples(st.sampled_from(FUNCTIONS_2), sub, sub).map(lambda a: f"{a[0]}({a[1]}, {a[2]})"),
                     sub.map(lambda s: f"1/({s})"))


STATE_EXPRESSIONS = st.one_of(_state_expr(3), st.text(alphabet="qdxv()'\",O0123456789.+-*/^ tK", max_size=40))


@SIM
@given(STATE_EXPRESSIONS, st.sampled_from(["mbd", "fe"]))
@example("1/q('O')", "mbd")            # inf where the crank passes 0: the solver stops, no crash
@example("1e300*qd('O')^3", "fe")      # overflow in the force loop
@example("sqrt(-1 - x('K1')^2)", "fe")  # NaN from the first step
def test_state_law_validates_and_runs_or_raises(time_limit, expr, method):
    """A state law (state_laws.cpp): it validates or raises a SceneError naming the field; run,
    a finite Result or a TwinbodyError, never a crash or a hang (NaN and inf from the state included)."""
    scene = tb.load_scene(BASE)
    scene.torques[0].value = expr
    try:
        scene.validate()
    except tb.SceneError as e:
        assert "torque[0].value" in str(e)
        return
    _check_run(scene, method, time_limit)


# ---------------------------------------------------------------------------- mutated scenes
def _paths(x, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(x, dict):
        for k, v in x.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            out += _paths(v, prefix + (i,))
    return out


PATHS = _paths(DATA)
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e300, -1e300, 1e-300, 5e-324]),
    st.integers(-10 ** 20, 10 ** 20), st.booleans(), st.text(max_size=6),
    st.sampled_from(["K1", "K2", "ground", "O", "centre", "t", "revolute", "distance", "spherical", ""]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.floats(-1, 1), min_size=2, max_size=2), st.lists(st.text(max_size=2), max_size=3),
    st.dictionaries(st.text(max_size=4), st.floats(), max_size=2), st.just([]), st.just({}),
    st.lists(st.lists(st.floats(-1, 1), min_size=3, max_size=3), min_size=3, max_size=3),
)


def _mutate(d, path, op, value):
    x = d
    for k in path[:-1]:
        x = x[k]
    key = path[-1]
    if op == "set":
        x[key] = value
    elif op == "delete":
        del x[key]
    elif op == "duplicate" and isinstance(x, list):
        x.append(copy.deepcopy(x[key]))
    elif op == "add":
        if isinstance(x, dict):
            x[str(value)[:8] or "k"] = value
        else:
            x.append(value)


MUTATIONS = st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "set", "set", "delete",
                                                                        "duplicate", "add"]), VALUES),
                     min_size=1, max_size=3)


def _apply(mutations):
    d = copy.deepcopy(DATA)
    for path, op, value in mutations:
        try:
            _mutate(d, path, op, value)
        except (KeyError, IndexError, TypeError, AttributeError):
            pass  # an earlier mutation removed or replaced the parent
    return d


@FUZZ
@given(MUTATIONS)
@example([(("body", 0, "points", "O"), "set", [[0.0, 1.0]])])     # unhashable / nested where a vector goes
@example([(("joint", 0, "body1"), "set", ["K1"])])               # a list where a name goes
@example([(("body", 1, "name"), "set", {"a": 1.0})])
def test_mutated_scene_loads_or_raises_scene_error(mutations):
    d = _apply(mutations)
    try:
        tb.Scene.from_dict(d, file="fuzz.toml")
    except tb.SceneError as e:
        assert e.problems and all(isinstance(p, str) for p in e.problems)


@SIM
@given(MUTATIONS, st.sampled_from(["mbd", "fe"]))
def test_mutated_scene_in_a_short_run(time_limit, mutations, method):
    d = _apply(mutations)
    try:
        scene = tb.Scene.from_dict(d, file="fuzz.toml")
    except tb.SceneError:
        return
    _check_run(scene, method, time_limit)


# ---------------------------------------------------------------------------- malformed TOML
EDITS = st.lists(st.tuples(st.integers(0, len(TEXT) - 1), st.integers(0, 8),
                           st.text(alphabet='[]{}="\',.#\n 0123456789abcnetrue-+', max_size=6)),
                 min_size=1, max_size=4)


@FUZZ
@given(EDITS)
def test_edited_toml_loads_or_raises_scene_error(tmp_path_factory, edits):
    text = TEXT
    for pos, cut, ins in edits:
        pos = min(pos, len(text))
        text = text[:pos] + ins + text[pos + cut:]
    f = tmp_path_factory.mktemp("toml") / "edited.toml"
    f.write_text(text)
    try:
        tb.load_scene(f)
    except tb.SceneError as e:
        assert str(f) in str(e)


@FUZZ
@given(st.text(max_size=200))
def test_any_text_loads_or_raises_scene_error(tmp_path_factory, text):
    f = tmp_path_factory.mktemp("toml") / "any.toml"
    f.write_bytes(text.encode("utf-8", "surrogatepass"))  # lone surrogates too: invalid UTF-8 on disk
    try:
        tb.load_scene(f)
    except tb.SceneError:
        pass


def test_round_trip_of_a_mutated_valid_scene():
    """A scene that validates writes TOML that loads to the same scene (what fuzzing relies on)."""
    s = tb.load_scene(BASE)
    back = tb.Scene.from_dict(tomllib.loads(_dump_toml(s.to_dict())))
    assert back.to_toml() == s.to_toml()


# ---------------------------------------------------------------------------- imported models
URDF = """<?xml version="1.0"?>
<robot name="fuzz">
  <link name="world"/>
  <link name="base"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.2 0 0" rpy="0.1 0.2 0.3"/><mass value="1"/>
    <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="package://fuzz/arm.stl"/></geometry></visual></link>
  <link name="tip"><inertial><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <link name="slider"><inertial><mass value="0.5"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="shoulder" type="revolute"><origin xyz="0 0 0.2" rpy="0 0 0"/><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/><dynamics damping="0.1"/></joint>
  <joint name="tool" type="fixed"><origin xyz="0.4 0 0"/><parent link="arm"/><child link="tip"/></joint>
  <joint name="rail" type="prismatic"><origin xyz="0.1 0 0" rpy="0 1.57 0"/><parent link="arm"/><child link="slider"/>
    <axis xyz="1 0 0"/></joint>
</robot>
"""
URDF_EDITS = st.lists(st.tuples(st.integers(0, len(URDF) - 1), st.integers(0, 6),
                                st.text(alphabet='<>/="\' 0123456789.-eaxyzrplinkjotfd&;!', max_size=6)),
                      min_size=1, max_size=4)
ATTRIBUTES = sorted(set(__import__("re").findall(r'(\w+)="', URDF)))
ATTRIBUTE_VALUES = st.one_of(st.sampled_from(["", "nan", "inf", "-1", "0", "1e308", "1 2", "0 0 0", "1 1 1 1",
                                              "world", "base", "arm", "tip", "planar", "floating", "continuous",
                                              "fixed", "revolute", "prismatic", "ground"]),
                             st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=5))


def _edited(text: str, edits) -> str:
    for pos, cut, ins in edits:
        pos = min(pos, len(text))
        text = text[:pos] + ins + text[pos + cut:]
    return text


def _load_model(tmp_path_factory, text: str, suffix: str, time_limit, run: bool):
    """An edited model file: loads (then a short run: finite numbers or a TwinbodyError) or raises a
    SceneError. Never another exception."""
    import warnings

    f = tmp_path_factory.mktemp("model") / f"edited{suffix}"
    f.write_text(text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", tb.ModelImportWarning)
            scene = tb.load_scene(f)
    except tb.SceneError as e:
        assert str(f) in str(e) or "MuJoCo" in str(e)
        return
    if run:
        _check_run(scene, "mbd", time_limit)


@FUZZ
@given(URDF_EDITS)
def test_edited_urdf_loads_or_raises_scene_error(tmp_path_factory, time_limit, edits):
    _load_model(tmp_path_factory, _edited(URDF, edits), ".urdf", time_limit, run=False)


@SIM
@given(st.lists(st.tuples(st.sampled_from(ATTRIBUTES), st.integers(0, 5), ATTRIBUTE_VALUES), min_size=1, max_size=3),
       st.sampled_from(["fixed", "free"]))
@example([("value", 1, "0")], "fixed")           # a massless link that carries others
@example([("type", 2, "planar")], "fixed")
@example([("link", 3, "arm")], "free")           # a link its own parent
def test_urdf_with_odd_attributes_in_a_short_run(tmp_path_factory, time_limit, changes, base):
    """Attribute values replaced by odd ones (non-numbers, non-finite, wrong lengths, names of other
    links, other joint types), base fixed or free."""
    import re

    text = URDF
    for attr, k, value in changes:
        hits = list(re.finditer(rf'{attr}="[^"]*"', text))
        m = hits[k % len(hits)]
        text = text[:m.start()] + f'{attr}="{value.replace(chr(34), "")}"' + text[m.end():]
    f = tmp_path_factory.mktemp("model") / "odd.urdf"
    f.write_text(text)
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", tb.ModelImportWarning)
            scene = tb.importers.load_urdf(f, base=base)
    except tb.SceneError:
        return
    _check_run(scene, "mbd", time_limit)


MJCF = """<mujoco model="fuzz">
  <option><flag contact="disable"/></option>
  <worldbody>
    <body name="a" pos="0 0 1"><joint name="h" type="hinge" axis="0 1 0" ref="5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="b" pos="0.3 0 0"><joint name="s" type="slide" axis="1 0 0"/><geom type="sphere" size="0.05"/>
        <body name="c" pos="0.1 0 0"><joint name="ball" type="ball"/><geom type="box" size="0.05 0.02 0.01"/></body>
      </body>
    </body>
    <body name="free" pos="1 0 0"><freejoint/><geom type="sphere" size="0.1"/></body>
  </worldbody>
  <equality><connect body1="c" body2="free" anchor="0.1 0 0"/></equality>
  <actuator><motor name="m" joint="h" gear="3"/></actuator>
</mujoco>
"""
MJCF_EDITS = st.lists(st.tuples(st.integers(0, len(MJCF) - 1), st.integers(0, 6),
                                st.text(alphabet='<>/="\' 0123456789.-abcdefghijklmnopqrstuvwxyz', max_size=6)),
                      min_size=1, max_size=3)


@FUZZ
@given(MJCF_EDITS)
def test_edited_mjcf_loads_or_raises_scene_error(tmp_path_factory, time_limit, edits):
    _load_model(tmp_path_factory, _edited(MJCF, edits), ".xml", time_limit, run=True)


# ---------------------------------------------------------------------------- the FE critical step
@SIM
@given(CASES)
def test_fe_critical_step_holds_on_random_damped_chains(case):
    """Random planar and spatial chains with spring-dampers of stiffness 1..1e6 N/m and damping
    0.01..1e4 N s/m (or none), penalties 1e2..1e8 N/m with damping ratios 0..1 (test_fe_critical.
    damped_chain): at 0.95 x the reported critical step a run of 1e5 steps is stable (status ok,
    finite, the energy checks quiet at every output and every 256 steps); at 1.2 x it is refused up
    front, and run anyway (allow_unstable) it is caught, or stays bounded because the step is below
    the critical step of the same model without penalty damping (eq. 6 damps along the deflection
    only, and not at all below the direction floor: a joint closed to rounding, as here, swings
    undamped, stable up to its undamped limit). About 0.2 s per example (the 1e5 steps)."""
    scene = damped_chain(case)
    kp = 10.0 ** case["log_kp"]
    crit = explicit.plan(scene, kp=kp, damping_ratio=case["zeta"]).critical_dt
    assert 0 < crit < math.inf
    res = fe_chain_run(case, 0.95 * crit, CRITICAL_STEPS)
    assert res.meta["status"] == "ok" and res.stats["steps"] == CRITICAL_STEPS
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.energy.total))
    with pytest.raises(tb.SolverError, match="above the critical time step"):
        fe_chain_run(case, 1.2 * crit, 10)
    try:
        res = fe_chain_run(case, 1.2 * crit, CRITICAL_STEPS, allow_unstable=True)
    except tb.SolverError as e:
        assert "went unstable" in str(e) or "stopped" in str(e)
        return
    assert np.all(np.isfinite(res.q))
    assert 1.2 * crit < explicit.plan(scene, kp=kp, damping_ratio=0.0).critical_dt
