"""Drive laws ("time laws"): functions of time t written in scene files, compiled to postfix programs.

A user writes one of

* a number: a constant, ``0.033``;
* an expression string of ``t``: ``"148*exp(-5.5*(t - 0.5)) + 8"`` (grammar below);
* ``{piecewise = [[t_start, law], ...]}``: segment k holds for t_start_k <= t < t_start_{k+1}
  (and the first one also before t_start_0); each law a number or an expression string;
* ``{ramp = {t0 = 0.0, t1 = 0.0005, from = 0.0, to = 0.033}}``: ``from`` up to t0, linear to ``to``
  at t1, then ``to`` (t0 and from default to 0);
* ``{table = {t = [...], value = [...], interpolation = "linear"}}`` ("linear" or "step"), constant
  outside the table.

Grammar (no Python eval anywhere: a tokenizer and a recursive-descent parser)::

    expr    := term (('+' | '-') term)*
    term    := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power           # so -2^2 = -4
    power   := primary (('^' | '**') unary)?        # right associative: 2^3^2 = 512
    primary := NUMBER | 't' | 'pi' | 'e' | FUNC '(' expr (',' expr)* ')' | '(' expr ')' | STATE
    STATE   := SFUNC '(' QUOTED (',' INTEGER)? ')'   # drive and force laws: statelaw.py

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
from .statelaw import ALLOWED_STATE, STATE_FUNCTIONS

__all__ = [
    "CompiledLaw", "Breakpoint", "compile_law", "compile_expression", "eval_law", "first_nonfinite",
    "OPCODES", "MAX_STACK",
]

# ---------------------------------------------------------------------------------------------
# Opcodes: mirror of TWINBODY_LAW_OPS in timefn.hpp (a test checks both tables agree).
OPCODES: dict[str, int] = {
    "PUSH": 0, "T": 1, "ADD": 2, "SUB": 3, "MUL": 4, "DIV": 5, "POW": 6, "NEG": 7,
    "MIN": 8, "MAX": 9, "ATAN2": 10, "SIN": 11, "COS": 12, "TAN": 13, "ASIN": 14, "ACOS": 15,
    "ATAN": 16, "EXP": 17, "LOG": 18, "SQRT": 19, "ABS": 20, "TANH": 21, "SINH": 22, "COSH": 23,
    "VAR": 24,  # state laws (statelaw.py): push state slot int(arg)
}
OPNAMES: dict[int, str] = {v: k for k, v in OPCODES.items()}
MAX_STACK = 32  # kLawMaxStack in timefn.hpp
MAX_NESTING = 100  # parentheses / unary signs / calls nested deeper than this are refused
# Expressions longer than this (characters; about 2,000 terms) are refused before they are read:
# every evaluation runs the whole program, and reading and checking a law before a run (the parser,
# the scene's checks, which evaluate it a few thousand times in Python) cost about 0.5 ms a term
# (measured: a 10,000-term sum takes 1 s to parse, 2.3 s to check, 1.8 s for a 35-step run; a
# 100,000-term one would take a minute before the first step). Sampled data belong in a table law.
MAX_EXPRESSION_LENGTH = 20_000

PUSH, T, ADD, SUB, MUL, DIV, POW, NEG = (OPCODES[k] for k in
                                         ("PUSH", "T", "ADD", "SUB", "MUL", "DIV", "POW", "NEG"))
MIN, MAX = OPCODES["MIN"], OPCODES["MAX"]
VAR = OPCODES["VAR"]

CONSTANTS = {"pi": math.pi, "e": math.e}
FUNCTIONS_1 = ("sin", "cos", "tan", "asin", "acos", "atan", "exp", "log", "sqrt", "abs", "tanh",
               "sinh", "cosh")
FUNCTIONS_2 = ("min", "max", "atan2")
FUNCTIONS: dict[str, tuple[int, int]] = {  # name -> (opcode, number of arguments)
    **{f: (OPCODES[f.upper()], 1) for f in FUNCTIONS_1},
    **{f: (OPCODES[f.upper()], 2) for f in FUNCTIONS_2},
}
ALLOWED = ("allowed: numbers (2, 0.5, .5, 1e-3), the variable t, the constants pi and e, "
           "operators + - * / ^ (or **) and parentheses, functions "
           + " ".join(FUNCTIONS_1) + ", and min(a,b) max(a,b) atan2(y,x); in drive and force laws "
           + ALLOWED_STATE)


# ---------------------------------------------------------------------------------------------
# IEEE-style scalar operations (NaN/inf instead of Python's exceptions), shared by the Python
# evaluator and constant folding; they follow what the C++ evaluator computes.
_INF, _NAN = math.inf, math.nan


def _div(a: float, b: float) -> float:
    if b == 0.0:
        if a == 0.0 or a != a:
            return _NAN
        return math.copysign(_INF, a) * math.copysign(1.0, b)
    return a / b


def _pow(a: float, b: float) -> float:
    try:
        return math.pow(a, b)
    except OverflowError:
        odd = b == math.floor(b) and math.fmod(b, 2.0) != 0.0
        return -_INF if (a < 0 and odd) else _INF
    except ValueError:  # negative base ** non-integer, or 0 ** negative
        if a == 0.0:
            odd = b == math.floor(b) and math.fmod(b, 2.0) != 0.0
            return math.copysign(_INF, a) if odd else _INF
        return _NAN


def _min(a: float, b: float) -> float:
    if a != a or b != b:
        return _NAN
    return b if b < a else a


def _max(a: float, b: float) -> float:
    if a != a or b != b:
        return _NAN
    return b if b > a else a


def _safe1(fn, overflow_sign: bool = False):
    def f(x: float) -> float:
        try:
            return fn(x)
        except OverflowError:  # exp, sinh, cosh of large arguments
            return math.copysign(_INF, x) if overflow_sign else _INF
        except ValueError:  # outside the domain: log(0) = -inf, otherwise NaN
            if fn is math.log and x == 0.0:
                return -_INF
            return _NAN
    return f


_UNARY = {
    OPCODES["NEG"]: lambda x: -x,
    OPCODES["SIN"]: _safe1(math.sin), OPCODES["COS"]: _safe1(math.cos),
    OPCODES["TAN"]: _safe1(math.tan), OPCODES["ASIN"]: _safe1(math.asin),
    OPCODES["ACOS"]: _safe1(math.acos), OPCODES["ATAN"]: _safe1(math.atan),
    OPCODES["EXP"]: _safe1(math.exp), OPCODES["LOG"]: _safe1(math.log),
    OPCODES["SQRT"]: _safe1(math.sqrt), OPCODES["ABS"]: math.fabs,
    OPCODES["TANH"]: _safe1(math.tanh), OPCODES["SINH"]: _safe1(math.sinh, overflow_sign=True),
    OPCODES["COSH"]: _safe1(math.cosh),
}
_BINARY = {
    ADD: lambda a, b: a + b, SUB: lambda a, b: a - b, MUL: lambda a, b: a * b,
    DIV: _div, POW: _pow, MIN: _min, MAX: _max, OPCODES["ATAN2"]: math.atan2,
}
ARITY: dict[int, int] = {PUSH: 0, T: 0, VAR: 0, **{k: 1 for k in _UNARY}, **{k: 2 for k in _BINARY}}

Program = tuple  # tuple of (opcode, arg) pairs


def run_program(program: Sequence[tuple[int, float]], t: float, x: Sequence[float] = ()) -> float:
    """Value of one postfix program at time t and state slots x (pure Python, for analysis and tests)."""
    stack: list[float] = []
    for op, arg in program:
        if op == PUSH:
            stack.append(arg)
        elif op == T:
            stack.append(t)
        elif op == VAR:
            stack.append(float(x[int(arg)]))
        elif op in _UNARY:
            stack.append(_UNARY[op](stack.pop()))
        else:
            b = stack.pop()
            stack.append(_BINARY[op](stack.pop(), b))
    return stack[0]


def stack_depth(program: Sequence[tuple[int, float]]) -> int:
    depth = peak = 0
    for op, _ in program:
        depth += (1 - ARITY[op]) if ARITY[op] else 1  # PUSH, T and VAR push one value
        peak = max(peak, depth)
    return peak


# ---------------------------------------------------------------------------------------------
# Tokenizer and parser.
class _Tok(NamedTuple):
    kind: str  # "num", "name", "op", "(", ")", ",", "end"
    text: str
    pos: int  # 0-based index into the expression
    value: float = 0.0


SHOWN = 60  # an expression longer than this is quoted in part (around the error), not whole


def _quoted(expr: str) -> str:
    """The expression for a message's first line: quoted whole, or by its length when long."""
    return repr(expr) if len(expr) <= SHOWN else f"of {len(expr)} characters"


def _error(expr: str, pos: int, what: str, path: str | None, detail: str | None = None,
           hint: str | None = None) -> ExpressionError:
    """'bad expression ...: WHAT at column N (DETAIL)', the expression (a window of SHOWN characters
    around the column when it is longer), a caret, what is allowed."""
    msg = f"bad expression {_quoted(expr)}: {what}"
    if expr.strip():
        msg += f" at column {pos + 1}"
    if detail:
        msg += f" ({detail})"
    if expr.strip():
        lo = max(0, min(pos - SHOWN // 2, len(expr) - SHOWN)) if len(expr) > SHOWN else 0
        hi = min(len(expr), lo + SHOWN)
        shown = "".join(" " if c.isspace() else c for c in expr[lo:hi])
        pre, post = ("..." if lo else ""), ("..." if hi < len(expr) else "")
        msg += f"\n    {pre}{shown}{post}\n    {' ' * (len(pre) + pos - lo)}^"
    return ExpressionError(f"{msg}\n{hint or ALLOWED}", path=path)


def _tokenize(expr: str, path: str | None) -> list[_Tok]:
    toks: list[_Tok] = []
    i, n = 0, len(expr)
    while i < n:
        c = expr[i]
        if c.isspace():
            i += 1
        elif c.isdigit() or (c == "." and i + 1 < n and expr[i + 1].isdigit()):
            j = i
            while j < n and expr[j].isdigit():
                j += 1
            if j < n and expr[j] == ".":
                j += 1
                while j < n and expr[j].isdigit():
                    j += 1
            if j < n and expr[j] in "eE":  # exponent only when digits follow
                k = j + 1
                if k < n and expr[k] in "+-":
                    k += 1
                if k < n and expr[k].isdigit():
                    while k < n and expr[k].isdigit():
                        k += 1
                    j = k
            text = expr[i:j]
            value = float(text)
            if not math.isfinite(value):
                raise _error(expr, i, f"number {text!r} is not finite", path,
                             hint="numbers must be finite (below about 1.8e308)")
            toks.append(_Tok("num", text, i, value))
            i = j
        elif c.isalpha() or c == "_":
            j = i
            while j < n and (expr[j].isalnum() or expr[j] == "_"):
                j += 1
            toks.append(_Tok("name", expr[i:j], i))
            i = j
        elif expr.startswith("**", i):
            toks.append(_Tok("op", "^", i))
            i += 2
        elif c in "+-*/^":
            toks.append(_Tok("op", c, i))
            i += 1
        elif c in "(),":
            toks.append(_Tok(c, c, i))
            i += 1
        elif c in "'\"":  # a quoted name: the argument of a state function (statelaw.py)
            j = expr.find(c, i + 1)
            if j < 0:
                raise _error(expr, i, "unclosed quote", path, f"close the name with {c}")
            toks.append(_Tok("str", expr[i + 1:j], i))
            i = j + 1
        else:
            raise _error(expr, i, f"unexpected character {c!r}", path)
    toks.append(_Tok("end", "", n))
    return toks


class _Parser:
    """Recursive descent producing postfix code; folds operations on constants as it goes."""

    def __init__(self, expr: str, path: str | None, refs: list | None = None, names: dict | None = None):
        self.expr, self.path = expr, path
        self.refs = refs  # state references of the law (statelaw.StateRef), VAR's slots; None: t only
        self.names = names or {}  # the element's own names: a StateRef (a slot) or a number (a constant)
        self.toks = _tokenize(expr, path)
        self.i = 0
        self.code: list[tuple[int, float]] = []
        self.nest = 0
        self.opens: list[_Tok] = []  # open parentheses, for "missing ')'" messages

    # helpers
    def err(self, tok: _Tok, what: str, detail: str | None = None,
            hint: str | None = None) -> ExpressionError:
        return _error(self.expr, tok.pos, what, self.path, detail, hint)

    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def describe(self, tok: _Tok) -> str:
        if tok.kind == "end":
            return "end of expression"
        if tok.kind == "num":
            return f"number {tok.text!r}"
        if tok.kind == "name":
            return f"name {tok.text!r}"
        if tok.kind == "str":
            return f"quoted name {tok.text!r}"
        return f"{tok.text!r}"

    def enter(self, tok: _Tok) -> None:
        self.nest += 1
        if self.nest > MAX_NESTING:
            raise self.err(tok, f"expression nested more than {MAX_NESTING} levels deep",
                           hint="simplify the expression (fewer nested parentheses, signs or calls)")

    def emit(self, op: int, arg: float = 0.0) -> None:
        a = ARITY[op]
        if a and len(self.code) >= a and all(o == PUSH for o, _ in self.code[-a:]):
            args = [x for _, x in self.code[-a:]]
            del self.code[-a:]
            val = _UNARY[op](*args) if a == 1 else _BINARY[op](*args)
            self.code.append((PUSH, float(val)))
        else:
            self.code.append((op, float(arg)))

    # grammar
    def parse(self) -> list[tuple[int, float]]:
        if self.tok.kind == "end":
            raise self.err(self.tok, "empty expression")
        self.expr_()
        tok = self.tok
        if tok.kind != "end":
            if tok.kind == ")":
                raise self.err(tok, "unmatched ')'")
            raise self.err(tok, *self.unexpected_after_operand(tok))
        return self.code

    def unexpected_after_operand(self, tok: _Tok) -> tuple[str, str | None]:
        what = f"unexpected {self.describe(tok)}"
        if tok.kind == "name" and tok.text not in CONSTANTS and tok.text not in FUNCTIONS \
                and tok.text != "t":
            return what, None
        if tok.kind in ("name", "num", "("):
            return what, "expected an operator: write '*' for a product"
        return what, None

    def expr_(self) -> None:
        self.term()
        while self.tok.kind == "op" and self.tok.text in "+-":
            op = ADD if self.tok.text == "+" else SUB
            self.i += 1
            self.term()
            self.emit(op)

    def term(self) -> None:
        self.unary()
        while self.tok.kind == "op" and self.tok.text in "*/":
            op = MUL if self.tok.text == "*" else DIV
            self.i += 1
            self.unary()
            self.emit(op)

    def unary(self) -> None:
        tok = self.tok
        if tok.kind == "op" and tok.text in "+-":
            self.enter(tok)
            self.i += 1
            self.unary()
            if tok.text == "-":
                self.emit(NEG)
            self.nest -= 1
        else:
            self.power()

    def power(self) -> None:
        self.primary()
        tok = self.tok
        if tok.kind == "op" and tok.text == "^":
            self.enter(tok)
            self.i += 1
            self.unary()
            self.emit(POW)
            self.nest -= 1

    def primary(self) -> None:
        tok = self.tok
        if tok.kind == "num":
            self.i += 1
            self.emit(PUSH, tok.value)
        elif tok.kind == "name":
            self.i += 1
            name = tok.text
            if name == "t":
                self.emit(T)
            elif name in self.names:
                self.own(tok)
            elif name in CONSTANTS:
                if self.tok.kind == "(":
                    raise self.err(tok, f"{name!r} is a constant, not a function")
                self.emit(PUSH, CONSTANTS[name])
            elif name in FUNCTIONS:
                self.call(tok)
            elif name in STATE_FUNCTIONS and (self.refs is not None or self.tok.kind == "("):
                self.state(tok)
            else:
                hint = None
                low = name.lower()
                if low != name and (low == "t" or low in CONSTANTS or low in FUNCTIONS):
                    hint = f"names are case sensitive: did you mean {low!r}?\n{ALLOWED}"
                raise self.err(tok, f"unknown name {name!r}", hint=hint)
        elif tok.kind == "(":
            self.enter(tok)
            self.opens.append(tok)
            self.i += 1
            self.expr_()
            self.close(tok)
            self.opens.pop()
            self.nest -= 1
        elif tok.kind == "end":
            raise self.err(tok, "unexpected end of expression", "an operand is missing")
        elif tok.kind == ")":
            if self.opens:
                raise self.err(tok, "unexpected ')'", "an operand is missing")
            raise self.err(tok, "unmatched ')'")
        else:
            raise self.err(tok, f"unexpected {self.describe(tok)}", "an operand is missing")

    def own(self, name_tok: _Tok) -> None:
        """One of the element's own names (a spring law's d, v, stiffness, damping: statelaw.spring_names)."""
        what = self.names[name_tok.text]
        if self.tok.kind == "(":
            raise self.err(name_tok, f"{name_tok.text!r} is a variable, not a function")
        if not isinstance(what, tuple):
            self.emit(PUSH, float(what))
            return
        if what not in self.refs:
            self.refs.append(what)
        self.emit(VAR, float(self.refs.index(what)))

    def state(self, name_tok: _Tok) -> None:
        """A state reference (statelaw.py): q('arm'), q('base', 1), x('body'), ..."""
        from .statelaw import MAX_SLOTS, StateRef

        name = name_tok.text
        if self.refs is None:
            raise self.err(name_tok, f"{name!r} reads the state, which this law cannot",
                           hint="only drive and force laws read the state")
        usage = f"{name}('name')" + (f" or {name}('name', k)" if STATE_FUNCTIONS[name][0] == "joint" else "")
        open_tok = self.tok
        if open_tok.kind != "(":
            raise self.err(open_tok if open_tok.kind != "end" else name_tok,
                           f"state function {name!r} without parentheses", f"write {usage}")
        self.i += 1
        arg = self.tok
        if arg.kind != "str" or not arg.text:
            raise self.err(arg, f"state function {name!r} takes a quoted name", f"write {usage}")
        self.i += 1
        index = None
        if self.tok.kind == "," and STATE_FUNCTIONS[name][0] == "joint":
            self.i += 1
            k = self.tok
            if k.kind != "num" or k.value != int(k.value):
                raise self.err(k, "the coordinate index must be an integer number", f"write {usage}")
            index = int(k.value)
            self.i += 1
        if self.tok.kind != ")":
            raise self.err(self.tok, f"unexpected {self.describe(self.tok)}", f"write {usage}")
        self.i += 1
        ref = StateRef(name, arg.text, index)
        if ref not in self.refs:
            if len(self.refs) >= MAX_SLOTS:
                raise self.err(name_tok, f"more than {MAX_SLOTS} distinct state quantities in one law",
                               hint="split the law or read fewer quantities")
            self.refs.append(ref)
        self.emit(VAR, float(self.refs.index(ref)))

    def close(self, open_tok: _Tok) -> None:
        tok = self.tok
        if tok.kind == ")":
            self.i += 1
            return
        if tok.kind == "end":
            raise self.err(open_tok, "unclosed '('", "missing ')'")
        if tok.kind == ",":
            raise self.err(tok, "unexpected ','", "only min, max and atan2 take two arguments")
        raise self.err(tok, *self.unexpected_after_operand(tok))

    def call(self, name_tok: _Tok) -> None:
        name = name_tok.text
        opcode, nargs = FUNCTIONS[name]
        usage = {"min": "min(a, b)", "max": "max(a, b)", "atan2": "atan2(y, x)"}.get(name,
                                                                                 f"{name}(x)")
        open_tok = self.tok
        if open_tok.kind != "(":
            raise self.err(open_tok if open_tok.kind != "end" else name_tok,
                           f"function {name!r} without parentheses", f"write {usage}")
        self.enter(open_tok)
        self.opens.append(open_tok)
        self.i += 1
        count = 0
        while True:
            if self.tok.kind == ")" and count == 0:
                raise self.err(self.tok, f"function {name!r} without an argument",
                               f"write {usage}")
            self.expr_()
            count += 1
            if self.tok.kind == ",":
                self.i += 1
                continue
            break
        if count != nargs:
            raise self.err(name_tok, f"function {name!r} given {count} argument"
                           f"{'s' if count > 1 else ''}",
                           f"it takes {nargs}: {usage}")
        self.close(open_tok)
        self.opens.pop()
        self.nest -= 1
        self.emit(opcode)


def compile_expression(expr: str, path: str | None = None, refs: list | None = None,
                       names: dict | None = None) -> Program:
    """Postfix program of one expression string (raises ExpressionError). ``refs``: the law's list
    of state references (statelaw.StateRef), extended by those the expression reads, whose
    indices are the VAR slots; None: the expression may read t only. ``names``: the element's own
    names (a StateRef, read through a slot, or a number)."""
    if not isinstance(expr, str):
        raise ExpressionError(f"expected an expression string, got {expr!r}", path=path)
    if len(expr) > MAX_EXPRESSION_LENGTH:
        terms = 1 + sum(1 for _ in re.finditer(r"(?<![0-9.][eE])[+-]", expr))  # not an exponent's sign
        raise ExpressionError(
            f"the expression is {len(expr):,} characters long (about {terms:,} terms), more than "
            f"twinbody.timelaw.MAX_EXPRESSION_LENGTH = {MAX_EXPRESSION_LENGTH:,}: reading and checking it "
            f"before the run would take about {5e-4 * terms:.2g} s (0.5 ms a term), and every evaluation "
            "runs all of it. Give sampled data as a table law ({table = {t = [...], value = [...]}}: one "
            "lookup per evaluation), or raise that limit to accept it", path=path)
    try:
        code = _Parser(expr, path, refs, names).parse()
    except RecursionError:
        raise ExpressionError(f"bad expression {_quoted(expr)}: nested too deeply", path=path) from None
    if len(code) == 1 and code[0][0] == PUSH and not math.isfinite(code[0][1]):
        raise ExpressionError(f"bad expression {_quoted(expr)}: it is constant and not finite "
                              f"({code[0][1]!r})", path=path)
    depth = stack_depth(code)
    if depth > MAX_STACK:
        raise ExpressionError(
            f"bad expression {_quoted(expr)}: it needs a stack of {depth} values, more than the "
            f"{MAX_STACK} the C++ evaluator holds; reorder it so that deep subexpressions come "
            f"first (e.g. '(t+1)+t' rather than 't+(t+1)') or split it", path=path)
    return tuple(code)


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

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the C++ TimeLaw (timefn.hpp): seg_t0, seg_begin, op, arg."""
        begin = np.zeros(self.nseg + 1, dtype=np.int32)
        begin[1:] = np.cumsum([len(p) for p in self.programs])
        flat = [x for p in self.programs for x in p]
        return {
            "seg_t0": np.asarray(self.seg_t0, dtype=np.float64),
            "seg_begin": begin,
            "op": np.asarray([o for o, _ in flat], dtype=np.int32),
            "arg": np.asarray([a for _, a in flat], dtype=np.float64),
        }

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
    if state and len(spec) == 1 and "input" in spec:  # an input the user sets (statelaw.py)
        from .statelaw import input_law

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
