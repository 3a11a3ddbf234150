"""The expression grammar of drive laws: a tokenizer and a recursive-descent parser (no Python
eval anywhere) that turn an expression string into a postfix program, the opcodes that the C++
evaluator (``cpp/include/twinbody/timefn.hpp``) shares, and the programs' Python interpreter.

Grammar::

    expr    := term (('+' | '-') term)*
    term    := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power           # so -2^2 = -4
    power   := primary (('^' | '**') unary)?        # right associative: 2^3^2 = 512
    primary := NUMBER | 't' | 'pi' | 'e' | FUNC '(' expr (',' expr)* ')' | '(' expr ')' | STATE
    STATE   := SFUNC '(' QUOTED (',' INTEGER)? ')'   # drive and force laws: statelaw.py
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .errors import ExpressionError
from .statelaw import ALLOWED_STATE, MAX_SLOTS, STATE_FUNCTIONS, StateRef

__all__ = ["compile_expression", "run_program", "stack_depth", "OPCODES", "MAX_STACK"]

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
