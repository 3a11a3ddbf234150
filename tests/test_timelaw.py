"""Time laws: the Python compiler (twinbody.timelaw) and the C++ evaluator (timefn.hpp)."""
from __future__ import annotations

import math
import random
import re

import numpy as np
import pytest

from twinbody import _core
from twinbody import expression as ex, timelaw as tl
from twinbody.errors import ExpressionError, SceneError
from twinbody.timelaw import compile_law, eval_law

ROBOT = {"piecewise": [[0.0, "36*t + 986"], [0.5, "673*t - 508"],
                       [1.5, "148*exp(-5.5*(t - 0.5)) + 8"]]}
SQUEEZER = {"piecewise": [[0, 0.033], [0.1, 0]]}


def both(spec, t):
    """C++ values, and the Python evaluator's, at the times t."""
    law = compile_law(spec)
    t = np.asarray(t, dtype=float)
    return eval_law(law, t), np.array([law.eval_py(x) for x in t.ravel()]).reshape(t.shape)


# ---------------------------------------------------------------------------------------------
# opcode table, arrays, C++ object


def test_opcode_table_agrees_with_cpp():
    assert ex.OPCODES == _core.law_opcodes()
    assert ex.MAX_STACK == _core.LAW_MAX_STACK
    for name, num in ex.OPCODES.items():
        assert ex.ARITY[num] == _core.law_op_arity(num), name
    assert _core.law_op_arity(max(ex.OPCODES.values()) + 1) == -1


def test_to_arrays_encoding():
    a = compile_law(ROBOT).to_arrays()
    assert set(a) == {"seg_t0", "seg_begin", "op", "arg"}
    assert a["seg_t0"].dtype == np.float64 and a["arg"].dtype == np.float64
    assert a["seg_begin"].dtype == np.int32 and a["op"].dtype == np.int32
    assert a["seg_t0"][0] == -np.inf and list(a["seg_t0"][1:]) == [0.5, 1.5]
    assert a["seg_begin"][0] == 0 and a["seg_begin"][-1] == len(a["op"]) == len(a["arg"])
    assert len(a["seg_begin"]) == 4
    # "36*t + 986": PUSH 36, T, MUL, PUSH 986, ADD
    o = ex.OPCODES
    assert list(a["op"][:5]) == [o["PUSH"], o["T"], o["MUL"], o["PUSH"], o["ADD"]]
    assert list(a["arg"][:5]) == [36, 0, 0, 986, 0]


def test_cpp_time_law_object():
    law = compile_law(ROBOT)
    core = law.to_core()
    assert core.nseg == 3
    t = np.linspace(0, 2, 11)
    np.testing.assert_array_equal(core(t), eval_law(law, t))
    assert [core.segment(x) for x in (-1.0, 0.0, 0.5, 1.0, 1.5, 5.0)] == [0, 0, 1, 1, 2, 2]


@pytest.mark.parametrize("args, msg", [
    (([], [0], [], []), "seg_t0 is empty"),
    (([0.0], [0], [0], [1.0]), "seg_begin has 1 entries, expected nseg+1 = 2"),
    (([0.0], [0, 1], [0], []), "arg has 0 entries but op has 1"),
    (([0.0], [0, 2], [0], [1.0]), "must equal op.size()"),
    (([0.0, 0.0], [0, 1, 2], [0, 0], [1.0, 2.0]), "not strictly increasing"),
    (([0.0, np.nan], [0, 1, 2], [0, 0], [1.0, 2.0]), "not finite"),
    (([0.0], [0, 1], [99], [0.0]), "unknown opcode 99"),
    (([0.0], [0, 1], [2], [0.0]), "underflow"),
    (([0.0], [0, 2], [0, 0], [1.0, 2.0]), "leaves 2 values"),
    (([0.0], [0] + [33], [0] * 33, [1.0] * 33), "overflow"),
    (([0.0, 1.0], [0, 1, 1], [0], [1.0]), "empty program"),
])
def test_make_time_law_validates(args, msg):
    with pytest.raises(ValueError, match=re.escape(msg)):
        _core.TimeLaw(*args)
    with pytest.raises(ValueError, match=re.escape(msg)):
        _core.eval_law(*args, np.zeros(1))


def test_eval_law_shapes():
    law = compile_law("2*t")
    assert isinstance(eval_law(law, 1.5), float) and eval_law(law, 1.5) == 3.0
    t = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(eval_law(law, t), 2 * t)
    assert eval_law("t", []).shape == (0,)
    assert eval_law(0.25, [1.0, 2.0]).tolist() == [0.25, 0.25]  # a spec compiles on the fly


# ---------------------------------------------------------------------------------------------
# the forms, against independently computed numpy values


def test_robot_laws():
    t = np.concatenate([np.linspace(0.0, 2.0, 2001), [0.5, 1.5, np.nextafter(0.5, 0),
                                                      np.nextafter(1.5, 0), -1.0, 3.0]])
    expected = np.where(t < 0.5, 36 * t + 986,
                        np.where(t < 1.5, 673 * t - 508, 148 * np.exp(-5.5 * (t - 0.5)) + 8))
    cpp, py = both(ROBOT, t)
    np.testing.assert_allclose(cpp, expected, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(py, cpp, rtol=1e-15, atol=0)
    assert eval_law(ROBOT, 0.5) == 673 * 0.5 - 508  # a segment holds from its start on
    assert compile_law(ROBOT).breakpoints == [(0.5, True), (1.5, True)]


def test_squeezer_law():
    law = compile_law(SQUEEZER)
    t = np.array([-1.0, 0.0, 0.05, np.nextafter(0.1, 0), 0.1, 0.2, 10.0])
    np.testing.assert_array_equal(eval_law(law, t), np.where(t < 0.1, 0.033, 0.0))
    assert law.breakpoints == [(0.1, True)]


def test_constant_and_expression():
    assert compile_law(0.033).is_constant and eval_law(0.033, 7.0) == 0.033
    assert compile_law(0.033).breakpoints == []
    assert compile_law(np.float64(2.5)).eval_py(0) == 2.5
    t = np.linspace(-3, 3, 301)
    spec = "sin(2*pi*t) + cos(t)^2 - tan(t/4) + atan(t) + exp(-t^2) + sqrt(abs(t)) + tanh(t)" \
           " + sinh(t/3) + cosh(t/3) + log(1 + t^2) + asin(t/4) + acos(t/5) + atan2(t, 2)" \
           " + min(t, 0.5) + max(t, -0.5) + e - pi"
    expected = (np.sin(2 * np.pi * t) + np.cos(t) ** 2 - np.tan(t / 4) + np.arctan(t)
                + np.exp(-t ** 2) + np.sqrt(np.abs(t)) + np.tanh(t) + np.sinh(t / 3)
                + np.cosh(t / 3) + np.log(1 + t ** 2) + np.arcsin(t / 4) + np.arccos(t / 5)
                + np.arctan2(t, 2) + np.minimum(t, 0.5) + np.maximum(t, -0.5) + np.e - np.pi)
    cpp, py = both(spec, t)
    np.testing.assert_allclose(cpp, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(py, cpp, rtol=1e-14, atol=1e-14)


def test_ramp():
    spec = {"ramp": {"t0": 0.1, "t1": 0.6, "from": 2.0, "to": -3.0}}
    t = np.concatenate([np.linspace(-1, 2, 301), [0.1, 0.6]])
    cpp, py = both(spec, t)
    np.testing.assert_allclose(cpp, np.interp(t, [0.1, 0.6], [2.0, -3.0]), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(py, cpp)
    assert eval_law(spec, 0.1) == 2.0 and eval_law(spec, 0.6) == -3.0  # exact ends
    assert compile_law(spec).breakpoints == [(0.1, False), (0.6, False)]
    short = {"ramp": {"t1": 0.0005, "to": 0.033}}  # t0 and from default to 0
    assert eval_law(short, 0.00025) == pytest.approx(0.0165, rel=1e-14)
    assert eval_law(short, -1) == 0.0 and eval_law(short, 1) == 0.033


def test_table_linear_and_step():
    tt, vv = [0.0, 0.5, 1.0, 2.0], [1.0, 3.0, 3.0, -1.0]
    t = np.concatenate([np.linspace(-1, 3, 401), tt])
    lin = {"table": {"t": tt, "value": vv}}
    cpp, py = both(lin, t)
    np.testing.assert_allclose(cpp, np.interp(t, tt, vv), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(py, cpp)
    np.testing.assert_array_equal(eval_law(lin, tt), vv)  # exact at the knots
    assert compile_law(lin).breakpoints == [(0.0, False), (0.5, False), (1.0, False),
                                            (2.0, False)]
    step = {"table": {"t": tt, "value": vv, "interpolation": "step"}}
    idx = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, None)
    cpp, py = both(step, t)
    np.testing.assert_array_equal(cpp, np.asarray(vv)[idx])
    np.testing.assert_array_equal(py, cpp)
    assert compile_law(step).breakpoints == [(0.5, True), (1.0, False), (2.0, True)]
    arr = {"table": {"t": np.array(tt), "value": np.array(vv)}}
    np.testing.assert_array_equal(eval_law(arr, t), eval_law(lin, t))


def test_breakpoint_jump_tolerance():
    assert compile_law({"piecewise": [[0, "t"], [1, 1]]}).breakpoints == [(1.0, False)]
    assert compile_law({"piecewise": [[0, "1e6*t"], [1, 1e6 * (1 + 1e-14)]]}).breakpoints \
        == [(1.0, False)]
    assert compile_law({"piecewise": [[0, "t"], [1, "1+1e-9"]]}).breakpoints == [(1.0, True)]
    assert compile_law({"piecewise": [[0, "1/(t-1)"], [1, 0]]}).breakpoints == [(1.0, True)]
    # the first start is not a boundary: the first segment also holds before it
    assert compile_law({"piecewise": [[2.0, 5]]}).breakpoints == []
    assert eval_law({"piecewise": [[2.0, 5]]}, 0.0) == 5.0


# ---------------------------------------------------------------------------------------------
# grammar


@pytest.mark.parametrize("expr, value", [
    ("2^3^2", 512.0), ("2**3**2", 512.0), ("-2^2", -4.0), ("(-2)^2", 4.0), ("2-3-4", -5.0),
    ("8/4/2", 1.0), ("2+3*4", 14.0), ("(2+3)*4", 20.0), ("2*3^2", 18.0), ("2^-1", 0.5),
    ("-2*-3", 6.0), ("--3", 3.0), ("+3", 3.0), ("-+-3", 3.0), ("2^-2^2", 2.0 ** -4),
    ("1-2+3", 2.0), ("12/2*3", 18.0), ("-t^2", -9.0), ("2*t^2", 18.0), ("t*t/t", 3.0),
    (".5", 0.5), ("5.", 5.0), ("1e-3", 1e-3), ("2.5E+2", 250.0), ("1e3*t", 3000.0),
    ("pi", math.pi), ("e", math.e), ("2*e", 2 * math.e), ("e^1", math.e),
    ("atan2(1, t)", math.atan2(1, 3)), ("min(t, 2)", 2.0), ("max(t, 2)", 3.0),
    ("min(max(t, 0), 1)", 1.0), ("  t \t+ 1 ", 4.0), ("sqrt(t*t)", 3.0), ("abs(-t)", 3.0),
    ("exp(log(t))", math.exp(math.log(3.0))), ("(((t)))", 3.0), ("3462", 3462.0),
])
def test_values_and_precedence(expr, value):
    law = compile_law(expr)
    assert law.eval_py(3.0) == value
    assert eval_law(law, 3.0) == value


def test_constant_folding():
    prog = compile_law("2*pi*t + -5.5").programs[0]
    ops = [ex.OPNAMES[o] for o, _ in prog]
    assert ops == ["PUSH", "T", "MUL", "PUSH", "ADD"]
    assert prog[0][1] == 2 * math.pi and prog[3][1] == -5.5


def err(spec, path=None) -> str:
    with pytest.raises(ExpressionError) as info:
        compile_law(spec, path)
    assert isinstance(info.value, SceneError)
    assert path is None or info.value.key_path.startswith(path)
    return str(info.value)


def caret_column(msg: str) -> int:
    lines = msg.splitlines()
    carets = [ln for ln in lines if ln.strip() == "^"]
    assert len(carets) == 1, msg
    expr_line = lines[lines.index(carets[0]) - 1]
    assert expr_line.startswith("    ")
    return carets[0].index("^") - 4 + 1


@pytest.mark.parametrize("expr, what, column", [
    ("673*t - 5o8", "unexpected name 'o8'", 10),
    ("2t", "unexpected name 't'", 2),
    ("sin(x)", "unknown name 'x'", 5),
    ("Sin(t)", "unknown name 'Sin'", 1),
    ("T + 1", "unknown name 'T'", 1),
    ("(t+1", "unclosed '('", 1),
    ("sin((t+1)", "unclosed '('", 4),
    ("t+1)", "unmatched ')'", 4),
    ("()", "unexpected ')'", 2),
    ("t+", "unexpected end of expression", 3),
    ("t**", "unexpected end of expression", 4),
    ("*t", "unexpected '*'", 1),
    ("t + * 2", "unexpected '*'", 5),
    ("3 $ 4", "unexpected character '$'", 3),
    ("t = 1", "unexpected character '='", 3),
    ("sin t", "function 'sin' without parentheses", 5),
    ("sin", "function 'sin' without parentheses", 1),
    ("sin()", "function 'sin' without an argument", 5),
    ("min(1)", "function 'min' given 1 argument", 1),
    ("sin(1, 2)", "function 'sin' given 2 arguments", 1),
    ("min(1,)", "unexpected ')'", 7),
    ("(1, 2)", "unexpected ','", 3),
    ("pi(2)", "'pi' is a constant, not a function", 1),
    ("1e999*t", "number '1e999' is not finite", 1),
    ("t 2", "unexpected number '2'", 3),
    ("t (2)", "unexpected '('", 3),
])
def test_expression_errors(expr, what, column):
    msg = err(expr, "torque[0].value")
    assert msg.startswith(f"torque[0].value: bad expression {expr!r}: {what}")
    assert f"at column {column}" in msg
    assert caret_column(msg) == column
    if "not finite" not in what:
        assert "allowed:" in msg and "atan2(y,x)" in msg and "sinh" in msg


def test_case_hint():
    assert "names are case sensitive: did you mean 'sin'?" in err("2*Sin(t)")
    assert "did you mean 't'?" in err("T + 1")
    assert "did you mean" not in err("foo(t)")


@pytest.mark.parametrize("expr", ["", "   ", "\t"])
def test_empty_expression(expr):
    msg = err(expr, "f.value")
    assert "empty expression" in msg and "allowed:" in msg


@pytest.mark.parametrize("expr", ["1/0", "log(0)", "sqrt(-1)", "0/0"])
def test_constant_non_finite_expression(expr):
    assert "constant and not finite" in err(expr)


def test_runtime_non_finite_values_do_not_throw():
    t = np.array([-1.0, 0.0, 1.0])
    v = eval_law("log(t)", t)
    assert np.isnan(v[0]) and v[1] == -np.inf and v[2] == 0.0
    v = eval_law("1/t", t)
    assert v[0] == -1.0 and v[1] == np.inf and v[2] == 1.0
    v = eval_law("sqrt(t) + min(t, 0)", t)
    assert np.isnan(v[0]) and v[1] == 0.0
    py = [compile_law("log(t)").eval_py(x) for x in t]
    assert math.isnan(py[0]) and py[1] == -math.inf and py[2] == 0.0
    law = compile_law("exp(t) + (-t)^0.5 + min(t, log(t))")
    for x in (-2.0, 0.0, 800.0):
        a, b = eval_law(law, x), law.eval_py(x)
        assert (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.parametrize("law,t0,t1,expected", [
    ("1/t", 0.0, 0.2, (0.0, math.inf)),                        # at the start
    ("log(t - 1)", 0.0, 0.2, (0.0, math.nan)),                 # NaN all along
    ("0.033 + 0*sqrt(0.01 - t)", 0.0, 0.03, (0.01002, math.nan)),  # the first grid point past 0.01 s
    ({"piecewise": [[0.0, "1/(t - 0.5)"], [0.5, 0.0]]}, 0.0, 1.0, (0.5, math.inf)),  # a left limit: 1/+0
    ("log(t - 1)", 1.5, 2.0, None),                            # finite over [1.5, 2]
    ({"piecewise": [[0.0, 0.0], [0.5, "1/(t - 0.6)"]]}, 0.0, 0.4, None),  # the bad segment after the run
    ("0.033*sin(2*pi*t)", 0.0, 100.0, None),
])
def test_first_nonfinite_over_an_interval(law, t0, t1, expected):
    """Checked at t0, t1, both sides of every breakpoint and on tl.LAW_GRID intervals: the
    earliest time there where the law is not finite, with its value (the grid point past 0.01 s
    is 0.03 x 334/1000), or None."""
    got = tl.first_nonfinite(law, t0, t1)
    if expected is None:
        assert got is None
    else:
        assert got[0] == pytest.approx(expected[0], abs=1e-12)
        assert (math.isnan(got[1]) and math.isnan(expected[1])) or got[1] == expected[1]


def test_stack_depth_limit():
    def right_nested(n):  # t+(t+(t+...)): needs n values on the stack at once
        return "+".join(["(t"] * (n - 1)) + "+t" + ")" * (n - 1)

    ok = right_nested(ex.MAX_STACK)
    law = compile_law(ok)
    assert law.max_stack == ex.MAX_STACK
    assert eval_law(law, 2.0) == 2.0 * ex.MAX_STACK
    msg = err(right_nested(ex.MAX_STACK + 1), "x")
    assert f"stack of {ex.MAX_STACK + 1} values" in msg and f"the {ex.MAX_STACK} the C++" in msg
    # the same sum written left to right needs two slots only
    assert compile_law("+".join(["t"] * 200)).max_stack == 2


def test_nesting_limit():
    msg = err("(" * 150 + "t" + ")" * 150)
    assert "nested more than 100 levels" in msg
    assert "nested more than" in err("-" * 500 + "t")
    assert "nested more than" in err("sin(" * 150 + "t" + ")" * 150)
    assert compile_law("(" * 90 + "t" + ")" * 90).eval_py(1.5) == 1.5


# ---------------------------------------------------------------------------------------------
# spec validation


@pytest.mark.parametrize("spec, path, what", [
    ({"piecewise": [[0.0, 1], [0.5, 2], [0.5, 3]]}, "d.piecewise[2]",
     "t_start 0.5 of entry 2 is not greater than 0.5 of entry 1"),
    ({"piecewise": [[1.0, 1], [0.5, 2]]}, "d.piecewise[1]", "strictly increasing"),
    ({"piecewise": [[0.0, 1], [0.5]]}, "d.piecewise[1]", "must be [t_start, law]"),
    ({"piecewise": []}, "d.piecewise", "non-empty list"),
    ({"piecewise": 3}, "d.piecewise", "non-empty list"),
    ({"piecewise": [[math.nan, 1]]}, "d.piecewise[0][0]", "t_start must be finite"),
    ({"piecewise": [[0, math.inf]]}, "d.piecewise[0][1]", "must be finite"),
    ({"piecewise": [[0, "2*t"], [1, "2*"]]}, "d.piecewise[1][1]", "bad expression '2*'"),
    ({"piecewise": [[0, {"ramp": {"t1": 1, "to": 1}}]]}, "d.piecewise[0][1]",
     "expected a number or an expression string"),
    ({"piecewise": [["0", 1]]}, "d.piecewise[0][0]", "t_start must be a number"),
    ({"ramp": {"t0": 1.0, "t1": 1.0, "to": 1}}, "d.ramp.t1", "t1 > t0"),
    ({"ramp": {"t1": 1.0}}, "d.ramp", "missing key 'to'"),
    ({"ramp": {"t1": 1.0, "to": 1, "until": 3}}, "d.ramp", "unknown key 'until'"),
    ({"ramp": {"t1": math.nan, "to": 1}}, "d.ramp.t1", "must be finite"),
    ({"ramp": {"t1": 1, "to": -math.inf}}, "d.ramp.to", "must be finite"),
    ({"ramp": {"t1": 1, "to": "1"}}, "d.ramp.to", "must be a number"),
    ({"ramp": [0, 1]}, "d.ramp", "ramp must be a table"),
    ({"table": {"t": [0, 1], "value": [1]}}, "d.table", "t has 2 entries but value has 1"),
    ({"table": {"t": [0], "value": [1]}}, "d.table", "at least 2 points"),
    ({"table": {"t": [0, 2, 1], "value": [1, 2, 3]}}, "d.table.t[2]", "strictly increasing"),
    ({"table": {"t": [0, 0], "value": [1, 2]}}, "d.table.t[1]", "strictly increasing"),
    ({"table": {"t": [0, 1], "value": [1, math.nan]}}, "d.table.value[1]", "must be finite"),
    ({"table": {"t": [0, math.inf], "value": [1, 2]}}, "d.table.t[1]", "must be finite"),
    ({"table": {"t": [0, 1], "value": [1, 2], "interpolation": "cubic"}},
     "d.table.interpolation", "'linear' or 'step'"),
    ({"table": {"t": [0, 1]}}, "d.table", "missing key 'value'"),
    ({"table": {"t": 0, "value": 1}}, "d.table.t", "must be a list of numbers"),
    ({"spline": {}}, "d", "exactly one of the keys piecewise, ramp, table"),
    ({"ramp": {"t1": 1, "to": 1}, "table": {}}, "d", "exactly one of the keys"),
    (math.nan, "d", "must be finite"),
    (math.inf, "d", "must be finite"),
    (True, "d", "a law must be"),
    (None, "d", "a law must be"),
    ([1, 2], "d", "a law must be"),
])
def test_spec_errors(spec, path, what):
    msg = err(spec, "d")
    assert msg.startswith(f"{path}: "), msg
    assert what in msg, msg


def test_error_without_path():
    msg = err({"piecewise": [[0, 1], [0, 2]]})
    assert msg.startswith("piecewise[1]: ")


def test_compiled_law_fields():
    law = compile_law(ROBOT, "torque[0].value")
    assert law.spec is ROBOT and law.path == "torque[0].value" and law.startup_ramp is None
    assert law.nseg == 3 and compile_law(law) is law
    assert "673*t - 508" in repr(law)


# ---------------------------------------------------------------------------------------------
# startup ramp


def test_startup_ramp():
    base = compile_law(SQUEEZER, "squeezer.value")
    law = base.with_startup_ramp(0.0005)
    assert law.startup_ramp == 0.0005 and law.spec is SQUEEZER and base.startup_ramp is None
    t = np.concatenate([np.linspace(-0.001, 0.2, 2011), [0.0, 0.0005, 0.1]])
    expected = np.where(t < 0.1, 0.033, 0.0) * np.clip(t / 0.0005, 0, 1)
    cpp, py = both(law, t)
    np.testing.assert_allclose(cpp, expected, rtol=1e-15, atol=1e-18)
    np.testing.assert_array_equal(py, cpp)
    assert law.breakpoints == [(0.0, False), (0.0005, False), (0.1, True)]
    assert eval_law(law, 0.0005) == 0.033

    robot = compile_law(ROBOT).with_startup_ramp(0.75)  # the ramp end inside a segment
    t = np.linspace(-1, 2, 3001)
    expected = eval_law(ROBOT, t) * np.clip(t / 0.75, 0, 1)
    np.testing.assert_allclose(eval_law(robot, t), expected, rtol=1e-14, atol=1e-12)
    assert robot.breakpoints == [(0.0, False), (0.5, True), (0.75, False), (1.5, True)]

    const = compile_law(2.0).with_startup_ramp(1.0)
    assert const.breakpoints == [(0.0, False), (1.0, False)]
    assert eval_law(const, [-1.0, 0.25, 3.0]).tolist() == [0.0, 0.5, 2.0]
    step = compile_law({"piecewise": [[0, 0], [0.5, 1]]}).with_startup_ramp(0.5)
    assert step.breakpoints == [(0.0, False), (0.5, True)]


@pytest.mark.parametrize("t_ramp", [0.0, -1.0, math.nan, math.inf, "1"])
def test_startup_ramp_errors(t_ramp):
    with pytest.raises(ExpressionError, match="squeezer.value.startup_ramp"):
        compile_law(SQUEEZER, "squeezer.value").with_startup_ramp(t_ramp)


# ---------------------------------------------------------------------------------------------
# random expressions: C++ against the Python evaluator, and against an expression tree


UN = ["sin", "cos", "tan", "asin", "acos", "atan", "exp", "log", "sqrt", "abs", "tanh", "sinh",
      "cosh", "neg"]
BIN = ["+", "-", "*", "/", "^", "min", "max", "atan2"]


def random_tree(rng: random.Random, depth: int):
    if depth == 0 or rng.random() < 0.25:
        r = rng.random()
        if r < 0.4:
            return ("t",)
        if r < 0.5:
            return ("const", rng.choice(["pi", "e"]))
        return ("num", rng.choice([0.5, 2.0, 3.0, 1e-3, 0.25, 1.5e2, 7.0, 0.1]))
    if rng.random() < 0.4:
        return ("un", rng.choice(UN), random_tree(rng, depth - 1))
    return ("bin", rng.choice(BIN), random_tree(rng, depth - 1), random_tree(rng, depth - 1))


def render(node, rng: random.Random) -> str:
    kind = node[0]
    if kind == "t":
        return "t"
    if kind in ("const", "num"):
        return repr(node[1]) if kind == "num" else node[1]
    sp = rng.choice(["", " "])
    if kind == "un":
        inner = render(node[2], rng)
        return f"-({inner})" if node[1] == "neg" else f"{node[1]}({inner})"
    a, b = render(node[2], rng), render(node[3], rng)
    op = node[1]
    if op in ("min", "max", "atan2"):
        return f"{op}({a},{sp}{b})"
    if op == "^":
        op = rng.choice(["^", "**"])
    return f"({a}){sp}{op}{sp}({b})"


NP_UN = {"sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
         "atan": np.arctan, "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "abs": np.abs,
         "tanh": np.tanh, "sinh": np.sinh, "cosh": np.cosh, "neg": np.negative}


def np_eval(node, t: np.ndarray) -> np.ndarray:
    kind = node[0]
    if kind == "t":
        return t
    if kind == "const":
        return np.full_like(t, {"pi": np.pi, "e": np.e}[node[1]])
    if kind == "num":
        return np.full_like(t, node[1])
    if kind == "un":
        return NP_UN[node[1]](np_eval(node[2], t))
    a, b = np_eval(node[2], t), np_eval(node[3], t)
    op = node[1]
    if op in ("min", "max"):
        return (np.minimum if op == "min" else np.maximum)(a, b)
    return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power,
            "atan2": np.arctan2}[op](a, b)


def test_random_expressions_cpp_vs_python_vs_tree():
    rng = random.Random(20240611)
    t = np.array([-2.0, -0.7, 0.0, 0.3, 1.0, 2.5, 9.0])
    checked_tree = 0
    for _ in range(600):
        tree = random_tree(rng, rng.randint(1, 5))
        expr = render(tree, rng)
        try:
            law = compile_law(expr)
        except ExpressionError as exc:
            assert "constant and not finite" in str(exc) or "stack of" in str(exc), expr
            continue
        cpp = eval_law(law, t)
        py = np.array([law.eval_py(x) for x in t])
        np.testing.assert_allclose(cpp, py, rtol=1e-13, atol=1e-300, equal_nan=True,
                                   err_msg=expr)
        with np.errstate(all="ignore"):
            ref = np_eval(tree, t)
        # compare where the reference is finite and well conditioned
        good = np.isfinite(ref) & (np.abs(ref) < 1e6)
        if good.any():
            np.testing.assert_allclose(cpp[good], ref[good], rtol=1e-7, atol=1e-9, err_msg=expr)
            checked_tree += 1
        assert np.array_equal(np.isnan(cpp), np.isnan(py)), expr
    assert checked_tree > 300


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_runs_refuse_a_law_that_is_not_finite_over_the_run(method):
    """Issue 18: '1/t' and 'log(t - 1)' passed check, and the runs then failed with 'kinematics of
    body ... (nan)' (MBD) or 'went unstable ... try a smaller safety factor' (FE). Now both paths
    refuse before running, naming the law's key path, its value and the time; the law is fine
    when the run ends before it goes bad (sqrt(0.01 - t) over 0.005 s)."""
    import twinbody as tb

    opts = dict(dt=1e-5) if method == "fe" else {}
    s = tb.load_scene("squeezer-testset")
    s.torques[0].value = "log(t - 1)"
    with pytest.raises(SceneError, match=r"torque\[0\]\.value: 'log\(t - 1\)' is nan at t = 0 s, inside the run's "
                                         r"interval \[0, 0\.03\] s"):
        tb.simulate(s, method=method, **opts)
    s.torques[0].value = "0.033 + 0*sqrt(0.01 - t)"
    with pytest.raises(SceneError, match=r"is nan at t = 0.01002 s, inside the run's interval \[0, 0.02\] s"):
        tb.simulate(s, method=method, t_end=0.02, **opts)
    res = tb.simulate(s, method=method, t_end=0.005, output_times=[0.0, 0.005], **opts)
    assert np.all(np.isfinite(res.q))


def test_check_and_run_refuse_a_law_with_exit_code_2(tmp_path, capsys):
    import twinbody as tb
    from twinbody import cli

    s = tb.load_scene("squeezer-testset")
    s.torques[0].value = "1/t"
    path = tmp_path / "inf.toml"
    path.write_text(s.to_toml())
    for cmd in (["check", str(path)], ["run", str(path), "-q"], ["run", str(path), "-q", "--method", "fe",
                                                                  "--dt", "1e-5"]):
        assert cli.main(cmd) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: 1 problem(s) in scene") and "torque[0].value: '1/t' is inf at t = 0 s" in err
