"""Drive laws ("time laws"): functions of time t written in scene files, compiled to postfix programs.

A user writes one of

* a number: a constant, ``0.033``;
* an expression string of ``t``: ``"148*exp(-5.5*(t - 0.5)) + 8"`` (its grammar: twinbody.expression,
  the tokenizer, the parser, postfix programs and their Python interpreter);
* ``{piecewise = [[t_start, law], ...]}``: segment k holds for t_start_k <= t < t_start_{k+1}
  (and the first one also before t_start_0); each law a number or an expression string;
* ``{ramp = {t0 = 0.0, t1 = 0.0005, from = 0.0, to = 0.033}}``: ``from`` up to t0, linear to ``to``
  at t1, then ``to`` (t0 and from default to 0);
* ``{table = {t = [...], value = [...], interpolation = "linear"}}`` ("linear" or "step"), constant
  outside the table.

Every form compiles to one flat representation (:class:`CompiledLaw`): segments with start times,
each with a postfix program, the encoding that ``cpp/include/twinbody/timefn.hpp`` evaluates.
Constant subexpressions are folded at compile time.
"""
from __future__ import annotations

import bisect
import math
import numbers
import re
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple, Sequence

import numpy as np

from .errors import ExpressionError
from .expression import (ADD, ARITY, DIV, MAX_STACK, MUL, NEG, OPCODES, POW, PUSH, SUB, T, VAR, _BINARY, _UNARY,
                         Program, compile_expression, run_program, stack_depth)
from .statelaw import INPUT

__all__ = ["CompiledLaw", "Breakpoint", "compile_law", "eval_law", "first_nonfinite", "derivative"]

# Expressions longer than this (characters; about 2,000 terms) are refused before they are read:
# every evaluation runs the whole program, and reading and checking a law before a run (the parser,
# the scene's checks, which evaluate it a few thousand times in Python) cost about 0.5 ms a term
# (measured: a 10,000-term sum takes 1 s to parse, 2.3 s to check, 1.8 s for a 35-step run; a
# 100,000-term one would take a minute before the first step). Sampled data belong in a table law.
MAX_EXPRESSION_LENGTH = 20_000


# ---------------------------------------------------------------------------------------------
# Laws.
class Breakpoint(NamedTuple):
    t: float
    is_jump: bool


def _const(v: float) -> Program:
    return ((PUSH, float(v)),)


def _lerp(t0: float, t1: float, v0: float, v1: float) -> Program:
    """v0*(1-s) + v1*s with s = (t-t0)/(t1-t0): exactly v0 at t0 and v1 at t1."""
    s = ((T, 0.0), (PUSH, t0), (SUB, 0.0), (PUSH, t1 - t0), (DIV, 0.0))
    if v0 == v1:
        return _const(v0)
    return ((PUSH, v0), (PUSH, 1.0), *s, (SUB, 0.0), (MUL, 0.0), (PUSH, v1), *s, (MUL, 0.0),
            (ADD, 0.0))


@dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A compiled time law: segment k holds for seg_t0[k] <= t < seg_t0[k+1] (seg_t0[0] = -inf)
    and evaluates the postfix program programs[k] (tuples of (opcode, arg)).

    ``spec`` is the law as written; ``path`` its key path; ``startup_ramp`` the t_ramp of
    :meth:`with_startup_ramp` (or None); ``refs`` the state quantities it reads (statelaw.StateRef),
    slot k of the opcode VAR being refs[k] (empty: a function of t alone).
    """

    spec: Any
    seg_t0: tuple[float, ...]
    programs: tuple[Program, ...]
    path: str | None = None
    startup_ramp: float | None = None
    refs: tuple = ()

    def __post_init__(self):
        assert len(self.seg_t0) == len(self.programs) and self.seg_t0
        assert all(b > a for a, b in zip(self.seg_t0, self.seg_t0[1:]))

    @property
    def nseg(self) -> int:
        return len(self.seg_t0)

    @property
    def max_stack(self) -> int:
        return max(stack_depth(p) for p in self.programs)

    @property
    def is_constant(self) -> bool:
        return self.nseg == 1 and len(self.programs[0]) == 1 and self.programs[0][0][0] == PUSH

    def segment(self, t: float) -> int:
        return max(bisect.bisect_right(self.seg_t0, t) - 1, 0)

    def eval_py(self, t: float, x: Sequence[float] = ()) -> float:
        """Value at a scalar t (and state slots x, one per refs), in pure Python (analysis and
        tests; solvers use the C++ one)."""
        t = float(t)
        return run_program(self.programs[self.segment(t)], t, x)

    @cached_property
    def breakpoints(self) -> list[Breakpoint]:
        """Sorted (time, is_jump) of every segment boundary; is_jump when the left and right
        limits differ by more than 1e-12*(1 + |value|)."""
        out = []
        for k in range(1, self.nseg):
            tb = self.seg_t0[k]
            if self.refs:  # the limits depend on the state: a jump unless the program is the same
                out.append(Breakpoint(tb, self.programs[k - 1] != self.programs[k]))
                continue
            left = run_program(self.programs[k - 1], tb)
            right = run_program(self.programs[k], tb)
            if math.isfinite(left) and math.isfinite(right):
                jump = abs(left - right) > 1e-12 * (1.0 + max(abs(left), abs(right)))
            else:
                jump = not (left == right)
            out.append(Breakpoint(tb, jump))
        return out

    def to_lists(self) -> tuple[list, list, list, list]:
        """The arrays of the C++ TimeLaw (timefn.hpp) as lists: seg_t0, seg_begin, op, arg (what
        the core's Model.add_law takes at the least cost)."""
        begin = [0]
        for p in self.programs:
            begin.append(begin[-1] + len(p))
        flat = [x for p in self.programs for x in p]
        return [float(t) for t in self.seg_t0], begin, [o for o, _ in flat], [float(a) for _, a in flat]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the C++ TimeLaw (timefn.hpp): seg_t0, seg_begin, op, arg."""
        seg_t0, begin, op, arg = self.to_lists()
        return {"seg_t0": np.asarray(seg_t0, dtype=np.float64), "seg_begin": np.asarray(begin, dtype=np.int32),
                "op": np.asarray(op, dtype=np.int32), "arg": np.asarray(arg, dtype=np.float64)}

    def to_core(self):
        """The C++ object (_core.TimeLaw) of this law."""
        from . import _core
        a = self.to_arrays()
        return _core.TimeLaw(a["seg_t0"], a["seg_begin"], a["op"], a["arg"])

    def with_startup_ramp(self, t_ramp: float, shape: str = "linear") -> "CompiledLaw":
        """This law times clamp(t / t_ramp, 0, 1); 0 and t_ramp become segment boundaries.

        ``shape="cosine"``: times (1 - cos(pi t / t_ramp)) / 2 instead, the same ramp with zero
        slope at both ends (its residual vibration falls off as 1/(f t_ramp)^2, not 1/(f t_ramp))."""
        t_ramp = _number(t_ramp, self._sub("startup_ramp"))
        if not t_ramp > 0.0:
            raise ExpressionError(f"startup ramp time must be > 0, got {t_ramp!r}",
                                  path=self._sub("startup_ramp"))
        if shape not in ("linear", "cosine"):
            raise ExpressionError(f"startup ramp shape must be 'linear' or 'cosine', got {shape!r}",
                                  path=self._sub("startup_ramp"))
        ramp = (((T, 0.0), (PUSH, t_ramp), (DIV, 0.0)) if shape == "linear" else
                compile_expression(f"(1 - cos({math.pi / t_ramp!r}*t))*0.5"))
        starts = list(self.seg_t0)
        progs = list(self.programs)
        for cut in (0.0, t_ramp):  # split the segment that holds the cut
            k = self.__class__._holder(starts, cut)
            if starts[k] != cut:
                starts.insert(k + 1, cut)
                progs.insert(k + 1, progs[k])
        new = []
        for a, p in zip(starts, progs):
            if a >= t_ramp:
                new.append(p)
            elif a >= 0.0:
                new.append(_fold_mul(p, ramp))
            else:
                new.append(_fold_mul(p, _const(0.0)))
        return CompiledLaw(self.spec, tuple(starts), tuple(new), self.path, t_ramp, self.refs)

    def shifted(self, by: float = 0.0, slots: dict[int, float] | None = None) -> "CompiledLaw":
        """This law plus ``by``, reading slot k as x_k + slots[k] (model.py: an imported joint's
        coordinate in its file's terms, its offset from twinbody's zero)."""
        def shift(p: Program) -> Program:
            out = []
            for op, arg in p:
                out.append((op, arg))
                if op == VAR and slots and slots.get(int(arg)):
                    out += [(PUSH, float(slots[int(arg)])), (ADD, 0.0)]
            return tuple(out + ([(PUSH, float(by)), (ADD, 0.0)] if by else []))

        return CompiledLaw(self.spec, self.seg_t0, tuple(shift(p) for p in self.programs), self.path,
                           self.startup_ramp, self.refs)

    @staticmethod
    def _holder(starts: list[float], t: float) -> int:
        return max(bisect.bisect_right(starts, t) - 1, 0)

    def _sub(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def __repr__(self) -> str:
        ramp = f", startup_ramp={self.startup_ramp!r}" if self.startup_ramp is not None else ""
        where = f", path={self.path!r}" if self.path else ""
        refs = f", refs={[r.text() for r in self.refs]}" if self.refs else ""
        return f"CompiledLaw({self.spec!r}{where}{ramp}{refs}, nseg={self.nseg})"


def _fold_mul(p: Program, q: Program) -> Program:
    if len(p) == 1 and p[0][0] == PUSH and len(q) == 1 and q[0][0] == PUSH:
        return _const(p[0][1] * q[0][1])
    return (*p, *q, (MUL, 0.0))  # q needs at most 2 slots: no deeper than max(p, 3)


def _join(path: str | None, key: str) -> str:
    if key.startswith("["):
        return f"{path}{key}" if path else key
    return f"{path}.{key}" if path else key


def _number(x: Any, path: str | None, what: str = "value") -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise ExpressionError(f"{what} must be a number, got {x!r}", path=path)
    v = float(x)
    if not math.isfinite(v):
        raise ExpressionError(f"{what} must be finite, got {x!r}", path=path)
    return v


def _simple(law: Any, path: str | None, refs: list | None = None, names: dict | None = None) -> Program:
    """Program of a number or an expression string (refs, names: as for compile_expression)."""
    if isinstance(law, str):
        if len(law) > MAX_EXPRESSION_LENGTH:
            terms = 1 + sum(1 for _ in re.finditer(r"(?<![0-9.][eE])[+-]", law))  # not an exponent's sign
            raise ExpressionError(
                f"the expression is {len(law):,} characters long (about {terms:,} terms), more than "
                f"twinbody.timelaw.MAX_EXPRESSION_LENGTH = {MAX_EXPRESSION_LENGTH:,}: reading and checking it "
                f"before the run would take about {5e-4 * terms:.2g} s (0.5 ms a term), and every evaluation "
                "runs all of it. Give sampled data as a table law ({table = {t = [...], value = [...]}}: one "
                "lookup per evaluation), or raise that limit to accept it", path=path)
        return compile_expression(law, path, refs, names)
    if isinstance(law, bool) or not isinstance(law, numbers.Real):
        raise ExpressionError(f"expected a number or an expression string of t, got {law!r}",
                              path=path)
    return _const(_number(law, path))


def _keys(d: dict, path: str | None, required: Sequence[str], optional: Sequence[str]) -> None:
    allowed = (*required, *optional)
    for k in d:
        if k not in allowed:
            raise ExpressionError(f"unknown key {k!r}; allowed: {', '.join(allowed)}", path=path)
    for k in required:
        if k not in d:
            raise ExpressionError(f"missing key {k!r} (keys: {', '.join(allowed)})", path=path)


FORMS = "a number, an expression string of t, {piecewise = [...]}, {ramp = {...}} or {table = {...}}"


def compile_law(spec: Any, path: str | None = None, state: bool = False, names: dict | None = None) -> CompiledLaw:
    """Compile a law as written (see the module docstring) into a :class:`CompiledLaw`.

    ``path`` is the key path of the law in its scene (e.g. ``torque[0].value``) used in errors.
    ``state``: the law may read the state (statelaw.py; drive, force and spring laws); ``names``
    (with ``state``): its element's own names (statelaw.spring_names).
    A CompiledLaw passes through unchanged.
    """
    if isinstance(spec, CompiledLaw):
        return spec
    refs: list | None = [] if state else None
    ninf = -math.inf
    if isinstance(spec, (str, numbers.Real)) and not isinstance(spec, bool):
        return CompiledLaw(spec, (ninf,), (_simple(spec, path, refs, names),), path, refs=tuple(refs or ()))
    if not isinstance(spec, dict):
        raise ExpressionError(f"a law must be {FORMS}; got {spec!r}", path=path)
    if state and len(spec) == 1 and "input" in spec:  # an input the user sets (input_law)
        return input_law(spec, path)
    if len(spec) != 1 or next(iter(spec)) not in ("piecewise", "ramp", "table"):
        raise ExpressionError(f"a law table must have exactly one of the keys piecewise, ramp, "
                              f"table{', input' if state else ''}; got keys {list(spec)!r}", path=path)
    (form, body), = spec.items()
    sub = _join(path, form)
    if form == "piecewise":
        return CompiledLaw(spec, *_piecewise(body, sub, refs, names), path, refs=tuple(refs or ()))
    if form == "ramp":
        return CompiledLaw(spec, *_ramp(body, sub), path)
    return CompiledLaw(spec, *_table(body, sub), path)


def _piecewise(body: Any, path: str, refs: list | None = None, names: dict | None = None):
    if not isinstance(body, (list, tuple)) or not body:
        raise ExpressionError(f"piecewise must be a non-empty list of [t_start, law] entries, "
                              f"got {body!r}", path=path)
    starts, progs = [], []
    for i, entry in enumerate(body):
        ep = _join(path, f"[{i}]")
        if not isinstance(entry, (list, tuple)) or len(entry) != 2:
            raise ExpressionError(f"each piecewise entry must be [t_start, law], got {entry!r}",
                                  path=ep)
        t0 = _number(entry[0], _join(ep, "[0]"), "t_start")
        if starts and not t0 > starts[-1]:
            raise ExpressionError(
                f"t_start {entry[0]!r} of entry {i} is not greater than {starts[-1]!r} of entry "
                f"{i - 1}: start times must be strictly increasing", path=ep)
        starts.append(t0)
        progs.append(_simple(entry[1], _join(ep, "[1]"), refs, names))
    starts[0] = -math.inf  # the first segment also holds before its start
    return tuple(starts), tuple(progs)


def _ramp(body: Any, path: str):
    if not isinstance(body, dict):
        raise ExpressionError(f"ramp must be a table {{t0, t1, from, to}}, got {body!r}", path=path)
    _keys(body, path, ("t1", "to"), ("t0", "from"))
    t0 = _number(body.get("t0", 0.0), _join(path, "t0"))
    t1 = _number(body["t1"], _join(path, "t1"))
    v0 = _number(body.get("from", 0.0), _join(path, "from"))
    v1 = _number(body["to"], _join(path, "to"))
    if not t1 > t0:
        raise ExpressionError(f"ramp needs t1 > t0, got t0 = {t0!r}, t1 = {t1!r}",
                              path=_join(path, "t1"))
    return (-math.inf, t0, t1), (_const(v0), _lerp(t0, t1, v0, v1), _const(v1))


def _table(body: Any, path: str):
    if not isinstance(body, dict):
        raise ExpressionError(f"table must be {{t = [...], value = [...]}}, got {body!r}", path=path)
    _keys(body, path, ("t", "value"), ("interpolation",))
    interp = body.get("interpolation", "linear")
    if interp not in ("linear", "step"):
        raise ExpressionError(f"interpolation must be 'linear' or 'step', got {interp!r}",
                              path=_join(path, "interpolation"))
    cols = {}
    for key in ("t", "value"):
        col = body[key]
        if isinstance(col, np.ndarray):
            col = col.tolist()
        if not isinstance(col, (list, tuple)):
            raise ExpressionError(f"{key} must be a list of numbers, got {col!r}",
                                  path=_join(path, key))
        cols[key] = [_number(x, _join(path, f"{key}[{i}]")) for i, x in enumerate(col)]
    ts, vs = cols["t"], cols["value"]
    if len(ts) != len(vs):
        raise ExpressionError(f"t has {len(ts)} entries but value has {len(vs)}", path=path)
    if len(ts) < 2:
        raise ExpressionError(f"a table needs at least 2 points, got {len(ts)}", path=path)
    for i in range(1, len(ts)):
        if not ts[i] > ts[i - 1]:
            raise ExpressionError(f"t[{i}] = {ts[i]!r} is not greater than t[{i - 1}] = "
                                  f"{ts[i - 1]!r}: times must be strictly increasing",
                                  path=_join(path, f"t[{i}]"))
    if interp == "step":
        return (-math.inf, *ts[1:]), tuple(_const(v) for v in vs)
    starts = (-math.inf, *ts)
    progs = (_const(vs[0]), *(_lerp(ts[i], ts[i + 1], vs[i], vs[i + 1])
                              for i in range(len(ts) - 1)), _const(vs[-1]))
    return starts, progs


LAW_GRID = 1000  # intervals of the uniform grid on which first_nonfinite looks over a run


def first_nonfinite(law: CompiledLaw | Any, t0: float, t1: float, n: int = LAW_GRID) -> tuple[float, float] | None:
    """The earliest (t, value) in [t0, t1] where the law is NaN or infinite, or None. The law is
    evaluated (by the C++ evaluator, as the solvers do) at t0, t1, every segment boundary inside and
    on a uniform grid of n intervals, and each boundary's left limit (the segment before, at its
    end) too. A check, not a proof: a law finite at all those times may still blow up between
    them (1/(t - 0.123456789))."""
    law = compile_law(law, state=True)
    if law.refs:  # its value depends on the state: the solvers check it as they go
        return None
    cuts = [b for b in law.seg_t0[1:] if t0 <= b <= t1]
    ts = np.unique(np.concatenate([[t0, t1], np.linspace(t0, t1, n + 1), cuts]))
    vals = np.asarray(eval_law(law, ts), float)
    bad = [(float(ts[i]), float(vals[i])) for i in np.flatnonzero(~np.isfinite(vals))[:1]]
    for b in cuts:
        left = run_program(law.programs[law.segment(b) - 1], b)
        if b > t0 and not math.isfinite(left):
            bad.append((float(b), left))
            break
    return min(bad, key=lambda tv: tv[0]) if bad else None


def eval_law(compiled: CompiledLaw | Any, t):
    """Values of a law at times t by the C++ evaluator: an array of t's shape (a float for a
    scalar t). ``compiled`` may also be an uncompiled spec."""
    from . import _core
    law = compile_law(compiled)
    if law.refs:
        raise ExpressionError(f"{law.spec!r} reads the state ({', '.join(r.text() for r in law.refs)}): it has no "
                              "value as a function of t alone", path=law.path)
    a = law.to_arrays()
    out = _core.eval_law(a["seg_t0"], a["seg_begin"], a["op"], a["arg"],
                         np.asarray(t, dtype=np.float64))
    return float(out) if np.ndim(t) == 0 else out


# ---------------------------------------------------------------------------------------------
# Derivatives (motion drives prescribe a coordinate by a law L and need L' and L'' exactly): each
# segment's postfix program is read back into its expression tree, differentiated by the chain
# rule, simplified (constants folded, 0 and 1 terms dropped) and written out as a postfix program
# again. min, max and abs have no derivative at their switch, so a law that uses them is refused
# (write the switch as a piecewise law: its boundary is then a breakpoint).
NOT_DIFFERENTIABLE = {OPCODES["MIN"]: "min", OPCODES["MAX"]: "max", OPCODES["ABS"]: "abs"}
_OP = OPCODES


def _tree(program: Program):
    """The expression tree of a postfix program: (PUSH, value), (T,) or (op, child, ...)."""
    stack: list = []
    for op, arg in program:
        if op == PUSH:
            stack.append((PUSH, arg))
        elif op == T:
            stack.append((T,))
        else:
            n = ARITY[op]
            kids = stack[-n:]
            del stack[-n:]
            stack.append((op, *kids))
    return stack[0]


def _num(x) -> float | None:
    return x[1] if x[0] == PUSH else None


def _mk(op: int, *kids):
    """A node with constants folded and the neutral terms (x + 0, x * 1, x * 0, ...) dropped."""
    vals = [_num(k) for k in kids]
    if all(v is not None for v in vals):
        return (PUSH, float(_UNARY[op](*vals) if len(kids) == 1 else _BINARY[op](*vals)))
    if op in (ADD, SUB):
        a, b = kids
        if vals[1] == 0.0:
            return a
        if vals[0] == 0.0:
            return b if op == ADD else _mk(NEG, b)
    elif op == MUL:
        a, b = kids
        if vals[0] == 0.0 or vals[1] == 0.0:
            return (PUSH, 0.0)
        if vals[0] == 1.0:
            return b
        if vals[1] == 1.0:
            return a
    elif op == DIV and vals[1] == 1.0:
        return kids[0]
    elif op == NEG and kids[0][0] == NEG:
        return kids[0][1]
    return (op, *kids)


def _d(x):
    """d x / d t of an expression tree."""
    op = x[0]
    if op == PUSH:
        return (PUSH, 0.0)
    if op == T:
        return (PUSH, 1.0)
    if op in NOT_DIFFERENTIABLE:
        raise ValueError(NOT_DIFFERENTIABLE[op])
    a = x[1]
    da = _d(a)
    if op in (ADD, SUB):
        return _mk(op, da, _d(x[2]))
    if op == NEG:
        return _mk(NEG, da)
    if op == MUL:
        b = x[2]
        return _mk(ADD, _mk(MUL, da, b), _mk(MUL, a, _d(b)))
    if op == DIV:  # a'/b - a b'/b^2
        b = x[2]
        return _mk(SUB, _mk(DIV, da, b), _mk(DIV, _mk(MUL, a, _d(b)), _mk(MUL, b, b)))
    if op == POW:
        b = x[2]
        db = _d(b)
        if _num(db) == 0.0:  # b constant: b a^(b-1) a'
            return _mk(MUL, _mk(MUL, b, _mk(POW, a, _mk(SUB, b, (PUSH, 1.0)))), da)
        # a^b (b' log a + b a'/a)
        return _mk(MUL, x, _mk(ADD, _mk(MUL, db, _mk(_OP["LOG"], a)), _mk(DIV, _mk(MUL, b, da), a)))
    if op == _OP["ATAN2"]:  # (x y' - y x') / (x^2 + y^2), y = a, x = b
        b = x[2]
        return _mk(DIV, _mk(SUB, _mk(MUL, b, da), _mk(MUL, a, _d(b))), _mk(ADD, _mk(MUL, b, b), _mk(MUL, a, a)))
    inner = {
        _OP["SIN"]: lambda: _mk(_OP["COS"], a),
        _OP["COS"]: lambda: _mk(NEG, _mk(_OP["SIN"], a)),
        _OP["TAN"]: lambda: _mk(DIV, (PUSH, 1.0), _mk(MUL, _mk(_OP["COS"], a), _mk(_OP["COS"], a))),
        _OP["ASIN"]: lambda: _mk(DIV, (PUSH, 1.0), _mk(_OP["SQRT"], _mk(SUB, (PUSH, 1.0), _mk(MUL, a, a)))),
        _OP["ACOS"]: lambda: _mk(DIV, (PUSH, -1.0), _mk(_OP["SQRT"], _mk(SUB, (PUSH, 1.0), _mk(MUL, a, a)))),
        _OP["ATAN"]: lambda: _mk(DIV, (PUSH, 1.0), _mk(ADD, (PUSH, 1.0), _mk(MUL, a, a))),
        _OP["EXP"]: lambda: x,
        _OP["LOG"]: lambda: _mk(DIV, (PUSH, 1.0), a),
        _OP["SQRT"]: lambda: _mk(DIV, (PUSH, 0.5), x),
        _OP["TANH"]: lambda: _mk(SUB, (PUSH, 1.0), _mk(MUL, x, x)),
        _OP["SINH"]: lambda: _mk(_OP["COSH"], a),
        _OP["COSH"]: lambda: _mk(_OP["SINH"], a),
    }[op]()
    return _mk(MUL, inner, da)


def _postfix(x) -> Program:
    out: list[tuple[int, float]] = []

    def emit(n):
        if n[0] == PUSH:
            out.append((PUSH, float(n[1])))
        elif n[0] == T:
            out.append((T, 0.0))
        else:
            for k in n[1:]:
                emit(k)
            out.append((n[0], 0.0))
    emit(x)
    return tuple(out)


def derivative(law: CompiledLaw | Any, path: str | None = None) -> CompiledLaw:
    """The law's time derivative, segment by segment (the same segment boundaries): exact, by the
    chain rule on each segment's expression tree. Raises ExpressionError for min, max or abs (no
    derivative at their switch) and for a derivative that needs more than MAX_STACK values."""
    law = compile_law(law, path)
    where = path or law.path
    progs = []
    for k, p in enumerate(law.programs):
        try:
            d = _postfix(_d(_tree(p)))
        except ValueError as e:
            raise ExpressionError(f"{_short_spec(law.spec)} uses {e}(), which has no derivative where it switches: "
                                  "a law whose rate is needed must be smooth inside each segment; write the "
                                  "switch as a piecewise law instead", path=where) from None
        if stack_depth(d) > MAX_STACK:
            raise ExpressionError(f"the derivative of {_short_spec(law.spec)} needs a stack of {stack_depth(d)} values, "
                                  f"more than the {MAX_STACK} the C++ evaluator holds: split the law into simpler "
                                  "segments", path=where)
        progs.append(d)
    return CompiledLaw(("d/dt", law.spec), law.seg_t0, tuple(progs), where)


def _short_spec(spec: Any, limit: int = 60) -> str:
    text = repr(spec)
    return text if len(text) <= limit else text[:limit - 5] + " ...'"


def input_law(spec: dict, path: str | None):
    """``{input = VALUE}``: the drive is an input of a Simulation (Simulation.set_input(name, value)),
    VALUE its value until the first set; one VAR slot that reads it."""
    _number(spec["input"], f"{path}.input" if path else "input", "the input's initial value")
    return CompiledLaw(spec, (-math.inf,), (((VAR, 0.0),),), path, refs=(INPUT,))
