"""Declarative problem files (TOML).

Example (``examples/cubic1d.toml``)::

    name = "cubic1d"
    [time]
    symbol = "t"          # optional, default "t"
    horizon = 1.0
    unit = "s"
    [[states]]
    name = "x"
    unit = "m"
    [X]
    box = { x = [-1.5, 1.5] }
    constraints = []      # optional extra polynomial inequalities g >= 0 (strings)
    [X0]
    box = { x = [-1, 1] }
    [cost]
    terminal = "x**2"
    running = "0"         # optional
    unit = "m^2"          # optional: the cost's unit, printed with every bound
    [[cells]]
    name = "all"
    dynamics = ["-x**3"]
    region = []           # inequalities g(t, x) >= 0 of the cell
    [relaxation]          # optional defaults for `sosvv bound`
    orders = [2, 3, 4]
    solver = "clarabel"
    v_degree = "uniform"  # or "lie": a larger v at the same order (a different program)

An optional ``[model]`` table is informational (where the model came from; the F-16
data files in ``sosvv/f16/data/`` record their fits there): it is not read into the
problem.

Expressions are parsed by a small whitelisting parser (never ``sympify`` or
``eval``): only numbers, the declared state and time names, ``+ - * / ** ^ ( )``
and whitespace are accepted — and, in cells' dynamics only, the functions
``sin cos exp tanh``, ``sat(u, lo, hi)`` and division by an expression
(non-polynomial dynamics, see :mod:`sosvv.nonpoly`; ``[nonpolynomial] degree = k``,
or a table ``{ state = k }``, sets the degree of their polynomial models, ``auto =
true`` makes it a cap (per cell and row the lowest degree whose eps is within 1.25 of
the best), ``polynomial_rows = "model"`` models polynomial rows of higher degree too,
``slack = s`` makes eps (1 + s) times the rigorous bound (a faster re-proof);
each ``sat`` splits its cell into up to three cells) — so a problem file cannot run code, and the degree
and expanded size of every sub-expression are bounded (:class:`ProblemLimits`,
docs/limits.md) before sympy builds it.  Identifiers are NFKC-normalised once,
before anything else sees them.
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
import unicodedata
from dataclasses import dataclass, fields, replace
from fractions import Fraction
from pathlib import Path

import sympy as sp

from . import nonpoly
from . import problemschema as schema
from .errors import ModelError, ProblemFileError
from .model import Box, Cell, Problem, Semialgebraic, State

# The allowed keys come from the schema the reference page is generated from
# (sosvv/problemschema.py, book/problem-file.md): one list, no drift.
_TOP = schema.allowed("")
_TIME = schema.allowed("time")
_STATE = schema.allowed("states")
_SET = schema.allowed("X")
_COST = schema.allowed("cost")
_CELL = schema.allowed("cells")
_RELAX = schema.allowed("relaxation")
_SPLIT = schema.allowed("split")


@dataclass(frozen=True)
class ProblemLimits:
    """Limits on a problem file, checked while it is parsed and before sympy sees
    any expression (docs/limits.md).  Raise them with ``--limit NAME=VALUE`` or
    ``SOSVV_LIMITS="NAME=VALUE,..."``."""

    max_file_bytes: int = 1 << 20          # the whole TOML file
    max_expression_chars: int = 20_000     # one expression string
    max_states: int = 16
    max_cells: int = 256
    max_degree: int = 20                   # of any expression, bounded from its text
    max_terms: int = 5_000                 # upper bound on the expanded terms of one expression
    max_nesting: int = 64                  # parentheses / unary signs / powers
    max_literal_digits: int = 100          # digits of one number literal
    max_literal_exponent: int = 300        # |e| in a literal 1.5e-7
    max_magnitude: float = 1e12            # |horizon|, box bounds, parameter bounds
    min_horizon: float = 1e-9


PROBLEM_LIMIT_NAMES = tuple(f.name for f in fields(ProblemLimits))


def parse_limit_overrides(pairs, cls):
    """``["max_degree=40", ...]`` (or one comma-separated string) -> dict for
    ``dataclasses.replace(cls(), **dict)``; unknown names are ignored so one
    list can hold builder and checker limits.  Bad values raise ValueError."""
    out = {}
    if isinstance(pairs, str):
        pairs = [pairs]
    known = {f.name: f.type for f in fields(cls)}
    for item in pairs or ():
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                raise ValueError(f"limit must be NAME=VALUE, got {part!r}")
            k, v = (x.strip() for x in part.split("=", 1))
            if k not in known:
                continue
            try:
                val = float(v) if known[k] in (float, "float") else int(float(v))
            except (ValueError, OverflowError):
                raise ValueError(f"limit {k}: expected a number, got {v!r}") from None
            if not val > 0:
                raise ValueError(f"limit {k}: must be positive, got {v!r}")
            out[k] = val
    return out


_override: dict = {}


def set_limit_overrides(pairs) -> None:
    """Raise (or lower) the default limits of every later :func:`load_problem`."""
    global _override
    _override = parse_limit_overrides(pairs, ProblemLimits)


def current_limits() -> ProblemLimits:
    """The problem-file limits in force: defaults, ``SOSVV_LIMITS`` and ``--limit``."""
    env = os.environ.get("SOSVV_LIMITS", "")
    kw = parse_limit_overrides(env, ProblemLimits) if env else {}
    kw.update(_override)
    return replace(ProblemLimits(), **kw)


class _Ctx:
    def __init__(self, path, limits=None):
        self.path = str(path)
        self.limits = limits or current_limits()

    def fail(self, field, msg):
        raise ProblemFileError(f"{self.path}: field '{field}': {msg}")


def _limit(ctx, field, name, value, what):
    ctx.fail(field, f"{what} exceeds the limit {name} = {getattr(ctx.limits, name)} "
                    f"(raise it with --limit {name}=N if the file is genuine)")


_TOKEN = re.compile(r"\s*(?:([0-9]+\.?[0-9]*(?:[eE][+-]?[0-9]+)?|\.[0-9]+(?:[eE][+-]?[0-9]+)?)"
                    r"|([^\W\d]\w*)|(\*\*|[-+*/^(),]))")
_NONPOLY = schema.allowed("nonpolynomial")
# Allowed functions (non-polynomial dynamics, sosvv/nonpoly.py): a name here may be called in
# a cell's dynamics; nothing else but the declared names is looked up.
_FUNCTIONS = nonpoly.FILE_FUNCTIONS


class _Node:
    """A parsed sub-expression: the sympy value built so far, an upper bound of
    its degree and of its number of terms once expanded, and its exact value
    when it is a constant (None otherwise)."""

    __slots__ = ("expr", "deg", "terms", "const")

    def __init__(self, expr, deg, terms, const=None):
        self.expr, self.deg, self.terms, self.const = expr, deg, terms, const


class _Parser:
    """Recursive descent over the whitelisted tokens, building the sympy
    expression bottom-up (never ``sympify``, never ``eval``) and refusing,
    before any sympy arithmetic, every sub-expression whose degree or expanded
    term count could exceed the limits."""

    def __init__(self, ctx, field, text, names, functions=False):
        self.ctx, self.field, self.text, self.names = ctx, field, text, names
        self.functions = functions
        self.lim = ctx.limits
        self.toks = []
        self.i = 0
        self.depth = 0
        self.nv = max(1, len(names))

    def fail(self, msg):
        self.ctx.fail(self.field, msg)

    def tokenize(self):
        s = self.text
        pos = 0
        while pos < len(s):
            m = _TOKEN.match(s, pos)
            if not m or m.end() == pos:
                if not s[pos:].strip():
                    break
                self.fail(f"unexpected character {s[pos]!r} in {_short(s)!r}")
            if m.group(1) is not None:
                self.toks.append(("num", m.group(1)))
            elif m.group(2) is not None:
                nm = m.group(2)
                if nm not in self.names:
                    if nm not in _FUNCTIONS:
                        call = s[m.end():].lstrip().startswith("(")
                        self.fail(f"unknown name {nm!r} in {_short(s)!r}"
                                  f"{_did_you_mean(nm, self.names, self.functions, call)} (states and time: "
                                  f"{sorted(self.names)}; functions, in dynamics only: "
                                  f"{sorted(_FUNCTIONS)})")
                    if not self.functions:
                        self.fail(f"function {nm!r} in {_short(s)!r}: functions are allowed in "
                                  "cells' dynamics only (sets, regions and costs are polynomials)")
                    self.toks.append(("fun", nm))
                else:
                    self.toks.append(("name", nm))
            else:
                op = m.group(3)
                self.toks.append(("op", "**" if op == "^" else op))
            pos = m.end()

    def peek(self):
        return self.toks[self.i][1] if self.i < len(self.toks) else None

    def take(self):
        t = self.toks[self.i]
        self.i += 1
        return t

    def parse(self):
        self.tokenize()
        if not self.toks:
            self.fail("empty expression")
        node = self.sum()
        if self.i != len(self.toks):
            self.fail(f"unexpected {self.peek()!r} in {_short(self.text)!r}")
        return node.expr

    def _enter(self):
        self.depth += 1
        if self.depth > self.lim.max_nesting:
            _limit(self.ctx, self.field, "max_nesting", self.depth, "nesting depth")

    def _check(self, deg, terms):
        if deg > self.lim.max_degree:
            _limit(self.ctx, self.field, "max_degree", deg, f"degree (up to {deg})")
        # at most as many terms as there are monomials of that degree
        cap = math.comb(self.nv + deg, deg) if deg <= 10_000 else terms
        terms = min(terms, cap)
        if terms > self.lim.max_terms:
            _limit(self.ctx, self.field, "max_terms", terms, f"number of terms (up to {terms})")
        return terms

    def sum(self):
        self._enter()
        parts = [self.product()]
        while self.peek() in ("+", "-"):
            op = self.take()[1]
            n = self.product()
            if op == "-":
                n = _Node(-n.expr, n.deg, n.terms, None if n.const is None else -n.const)
            parts.append(n)
            self._check(max(p.deg for p in parts), sum(p.terms for p in parts))
        self.depth -= 1
        if len(parts) == 1:
            return parts[0]
        deg = max(p.deg for p in parts)
        terms = self._check(deg, sum(p.terms for p in parts))
        const = None
        if all(p.const is not None for p in parts):
            const = sum(p.const for p in parts)
        return _Node(sp.Add(*[p.expr for p in parts]), deg, terms, const)

    def product(self):
        node = self.unary()
        while self.peek() in ("*", "/"):
            op = self.take()[1]
            rhs = self.unary()
            if op == "*":
                deg = node.deg + rhs.deg
                terms = self._check(deg, node.terms * rhs.terms)
                both = node.const is not None and rhs.const is not None
                const = node.const * rhs.const if both else None
                node = _Node(node.expr * rhs.expr, deg, terms, const)
            else:
                if rhs.deg > 0 and self.functions:
                    # non-polynomial dynamics: modelled with a rigorous error bound later
                    # (sosvv.nonpoly); an atom for the size limits
                    node = _Node(node.expr / rhs.expr, max(node.deg, 1), node.terms)
                    continue
                if rhs.deg > 0:
                    self.fail(f"division by a non-constant expression in {_short(self.text)!r} "
                              "(costs, sets and regions must be polynomials; in dynamics it is "
                              "modelled)")
                if rhs.const == 0:
                    self.fail(f"division by zero in {_short(self.text)!r}")
                both = node.const is not None and rhs.const is not None
                const = node.const / rhs.const if both else None
                node = _Node(node.expr / rhs.expr, node.deg, node.terms, const)
        return node

    def unary(self):
        if self.peek() in ("+", "-"):
            self._enter()
            op = self.take()[1]
            n = self.unary()
            self.depth -= 1
            if op == "-":
                return _Node(-n.expr, n.deg, n.terms, None if n.const is None else -n.const)
            return n
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek() != "**":
            return base
        self.take()
        self._enter()
        exp = self.unary()  # right-associative, as in Python: 2**-1, x**2**3
        self.depth -= 1
        k = exp.const
        if k is None:
            self.fail(f"the exponent in {_short(self.text)!r} is not a constant number")
        if abs(k) > self.lim.max_degree:
            _limit(self.ctx, self.field, "max_degree", k, f"exponent {_short(str(k))}")
        if base.deg > 0:
            if k != int(k) or k < 0:
                self.fail(f"exponent {k} of a non-constant base in {_short(self.text)!r} is not a "
                          "non-negative integer (the expressions must be polynomials)")
            k = int(k)
            deg = base.deg * k
            terms = self._check(deg, base.terms ** k if base.terms > 1 else 1)
            return _Node(base.expr ** k, deg, terms)
        if base.const == 0 and k < 0:
            self.fail(f"zero to a negative power in {_short(self.text)!r}")
        expr = base.expr ** exp.expr
        const = None
        try:
            if k == int(k) and not isinstance(base.const, float):
                const = base.const ** int(k)
            else:
                const = float(base.const) ** float(k)
                if isinstance(const, complex) or not math.isfinite(const):
                    const = None
        except (OverflowError, ZeroDivisionError, ValueError):
            const = None
        if const is None:
            self.fail(f"cannot evaluate the constant power in {_short(self.text)!r}")
        return _Node(expr, 0, 1, const)

    def atom(self):
        t = self.peek()
        if t is None:
            self.fail(f"expression {_short(self.text)!r} ends too early")
        kind, val = self.take()
        if kind == "num":
            return self.number(val)
        if kind == "name":
            return _Node(self.names[val], 1, 1)
        if kind == "fun":
            if self.peek() != "(":
                self.fail(f"function {val!r} without arguments in {_short(self.text)!r}")
            self.take()
            self._enter()
            args = [self.sum()]
            while self.peek() == ",":
                self.take()
                args.append(self.sum())
            self.depth -= 1
            if self.peek() != ")":
                self.fail(f"missing ')' after the arguments of {val!r} in {_short(self.text)!r}")
            self.take()
            try:
                expr = _FUNCTIONS[val](*[a.expr for a in args])
            except (TypeError, ValueError) as exc:
                self.fail(f"bad arguments to {val!r} in {_short(self.text)!r}: {exc}")
            return _Node(expr, 1, 1)  # a non-polynomial atom for the size limits
        if val == "(":
            n = self.sum()
            if self.peek() != ")":
                self.fail(f"missing ')' in {_short(self.text)!r}")
            self.take()
            return n
        self.fail(f"unexpected {val!r} in {_short(self.text)!r}")

    def number(self, text):
        m = re.fullmatch(r"([0-9]*)\.?([0-9]*)(?:[eE]([+-]?[0-9]+))?", text)
        digits = len(m.group(1)) + len(m.group(2))
        if digits > self.lim.max_literal_digits:
            _limit(self.ctx, self.field, "max_literal_digits", digits,
                   f"number literal of {digits} digits")
        ex = m.group(3)
        if ex is not None and len(ex.lstrip("+-").lstrip("0")) > 6 or (
                ex is not None and abs(int(ex)) > self.lim.max_literal_exponent):
            _limit(self.ctx, self.field, "max_literal_exponent", ex,
                   f"exponent {_short(ex)} of the number literal {_short(text)}")
        if ex is None and "." not in text:
            v = int(text)
            return _Node(sp.Integer(v), 0, 1, Fraction(v))
        f = float(text)
        if not math.isfinite(f):
            self.fail(f"number {_short(text)} is out of range")
        return _Node(sp.Float(text), 0, 1, f)


def _did_you_mean(name, names, functions, call=False) -> str:
    """': did you mean 'sin'?' for a name close to a declared one or to a function;
    for an unknown function call with no close name, what is supported instead."""
    import difflib

    if len(name) > 40:  # a hostile file's long token: no suggestion, no quadratic matching
        return ""
    pool = sorted(names) + (sorted(_FUNCTIONS) if functions else [])
    close = difflib.get_close_matches(name, pool, n=2, cutoff=0.6)
    if not close and not functions:
        close = difflib.get_close_matches(name, sorted(_FUNCTIONS), n=1, cutoff=0.6)
        if close:
            return (f" ({close[0]!r} is a function, allowed in cells' dynamics only: costs, "
                    "sets and regions are polynomials)")
    if close:
        return f": did you mean {' or '.join(repr(c) for c in close)}?"
    if call:
        return ": not a supported function (write it with + - * / ** and the functions listed next)"
    return ""


def _short(s, n=60):
    s = str(s)
    return s if len(s) <= n else s[: n - 3] + "..."


def _expr(ctx, field, text, names: dict, functions: bool = False):
    if isinstance(text, bool):
        ctx.fail(field, f"expected an expression string, got {text!r}")
    if isinstance(text, int):
        if abs(text) > ctx.limits.max_magnitude:
            _limit(ctx, field, "max_magnitude", text, f"number {_short(text)}")
        return sp.Rational(text)
    if isinstance(text, float):
        if not math.isfinite(text) or abs(text) > ctx.limits.max_magnitude:
            _limit(ctx, field, "max_magnitude", text, f"number {text!r}")
        return sp.Float(text)
    if not isinstance(text, str) or not text.strip():
        ctx.fail(field, f"expected an expression string, got {_short(repr(text))}")
    if len(text) > ctx.limits.max_expression_chars:
        _limit(ctx, field, "max_expression_chars", len(text),
               f"expression of {len(text)} characters")
    s = unicodedata.normalize("NFKC", text).strip()
    try:
        return _Parser(ctx, field, s, names, functions).parse()
    except RecursionError:
        _limit(ctx, field, "max_nesting", None, "nesting depth")


def _check_keys(ctx, field, table, allowed):
    if not isinstance(table, dict):
        ctx.fail(field, f"expected a table, got {type(table).__name__}")
    extra = set(table) - allowed
    if extra:
        ctx.fail(field, f"unknown key(s) {sorted(extra)}; allowed: {sorted(allowed)}")


def _number(ctx, field, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        ctx.fail(field, f"expected a number, got {_short(repr(v))}")
    if isinstance(v, float) and not math.isfinite(v):
        ctx.fail(field, f"expected a finite number, got {v!r}")
    if abs(v) > ctx.limits.max_magnitude:
        _limit(ctx, field, "max_magnitude", v, f"|{_short(v)}|")
    return float(v)


_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _ident(ctx, field, nm, seen: dict):
    """An identifier, NFKC-normalised (as Python and sympy would read it) before
    anything else sees it; two names that fold to one are an error."""
    if not isinstance(nm, str):
        ctx.fail(field, f"expected an identifier, got {_short(repr(nm))}")
    folded = unicodedata.normalize("NFKC", nm)
    if not _IDENT.match(folded):
        ctx.fail(field, f"expected an ASCII identifier (letter or _, then letters, digits, _), "
                        f"got {nm!r}")
    if folded in seen:
        how = "" if folded == nm and seen[folded] == nm else \
            f" ({nm!r} and {seen[folded]!r} are the same name after Unicode NFKC normalisation)"
        ctx.fail(field, f"name {folded!r} is used twice (or is the time symbol){how}")
    return folded


def _set(ctx, field, table, names, symbols):
    _check_keys(ctx, field, table, _SET)
    bounds = {}
    box_tab = table.get("box") or {}
    if not isinstance(box_tab, dict):
        ctx.fail(f"{field}.box", "expected a table state = [lower, upper]")
    for k, v in box_tab.items():
        k = unicodedata.normalize("NFKC", k)
        if k not in names or names[k] not in symbols:
            ctx.fail(f"{field}.box.{k}", f"unknown state {k!r}")
        if not (isinstance(v, list) and len(v) == 2):
            ctx.fail(f"{field}.box.{k}", f"expected [lower, upper], got {v!r}")
        lo, hi = _number(ctx, f"{field}.box.{k}[0]", v[0]), _number(ctx, f"{field}.box.{k}[1]", v[1])
        if not lo <= hi:
            ctx.fail(f"{field}.box.{k}", f"lower bound {lo} > upper bound {hi}")
        bounds[names[k]] = (lo, hi)
    cons = table.get("constraints", [])
    if not isinstance(cons, list):
        ctx.fail(f"{field}.constraints", "expected a list of expression strings")
    gs = [_expr(ctx, f"{field}.constraints[{i}]", g, names) for i, g in enumerate(cons)]
    box = Box(bounds) if bounds else None
    if gs:
        return Semialgebraic(gs, box=box)
    if box is None:
        ctx.fail(field, "needs a box or constraints")
    return box


def _read_regular(path, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (a FIFO, a device
    or a directory is refused without blocking on it)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise ProblemFileError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ProblemFileError(f"{path}: not a regular file (only regular files are read)")
        if st.st_size > limit:
            raise ProblemFileError(f"{path}: file of {st.st_size} bytes exceeds the limit "
                                   f"max_file_bytes = {limit} (raise it with --limit "
                                   "max_file_bytes=N if the file is genuine)")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
        if len(data) > limit:
            raise ProblemFileError(f"{path}: file exceeds the limit max_file_bytes = {limit}")
        return data
    except OSError as exc:
        raise ProblemFileError(f"{path}: cannot read: {exc.strerror}") from None
    finally:
        os.close(fd)


MAX_MARGIN = 1000.0  # a relative back-off of gamma; the default list ends at 3


def _nonneg(x) -> bool:
    return (isinstance(x, (int, float)) and not isinstance(x, bool)
            and math.isfinite(x) and 0 <= x <= MAX_MARGIN)


def _relaxation(ctx, relax: dict) -> None:
    """Type-check the [relaxation] defaults here, so a wrong type is a typed error
    naming the field rather than a TypeError deep in a solver."""
    if "orders" in relax:
        o = relax["orders"]
        if not (isinstance(o, list) and o and all(isinstance(k, int) and not isinstance(k, bool)
                                                  and 1 <= k <= ctx.limits.max_degree for k in o)):
            ctx.fail("relaxation.orders", "expected a non-empty list of integers "
                     f"1..{ctx.limits.max_degree}, got {_short(repr(o))}")
    if "solver" in relax and not isinstance(relax["solver"], str):
        ctx.fail("relaxation.solver",
                 f"expected a solver name, got {_short(repr(relax['solver']))}")
    if "v_degree" in relax and relax["v_degree"] not in ("uniform", "lie"):
        ctx.fail("relaxation.v_degree", "expected \"uniform\" (deg v <= 2d + 1 - deg f, the "
                 "default) or \"lie\" (every monomial whose Lie derivative stays within 2d), got "
                 f"{_short(repr(relax['v_degree']))}")
    if "margin" in relax:
        m = relax["margin"]
        ok = _nonneg(m) or (isinstance(m, list) and m and all(_nonneg(x) for x in m))
        if not ok:
            ctx.fail("relaxation.margin", f"expected a number in [0, {MAX_MARGIN:g}] or a "
                     f"non-empty list of them, got {_short(repr(m))}")
    if "settings" in relax:
        st = relax["settings"]
        if not isinstance(st, dict):
            ctx.fail("relaxation.settings", "expected a table of solver settings")
        for k, v in st.items():
            if isinstance(v, float) and not math.isfinite(v):
                ctx.fail(f"relaxation.settings.{k}", f"expected a finite number, got {v!r}")
            if not isinstance(v, (bool, int, float, str)):
                ctx.fail(f"relaxation.settings.{k}", f"expected a number, boolean or string, "
                         f"got {_short(repr(v))}")
            if relax.get("solver", "clarabel") == "clarabel":
                from .solvers.clarabel_backend import check_setting

                why = check_setting(k, v)
                if why:
                    ctx.fail(f"relaxation.settings.{k}", f"bad value {_short(repr(v))} for the "
                             f"clarabel setting: {why}")


def load_problem(path, limits: ProblemLimits | None = None) -> tuple[Problem, dict]:
    """Read a TOML problem file; return the Problem and the [relaxation] defaults.

    ``limits`` (default :func:`current_limits`) bounds the file before any
    expression reaches sympy; a limit hit is a :class:`ProblemFileError` naming
    the field and the limit."""
    ctx = _Ctx(path, limits)
    raw = _read_regular(path, ctx.limits.max_file_bytes)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProblemFileError(f"{path}: not valid UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{path}: not valid TOML: {exc}") from None
    _check_keys(ctx, "<top>", data, _TOP)
    for req in schema.required(""):
        if req not in data:
            ctx.fail(req, "is required")
    tm = data["time"]
    _check_keys(ctx, "time", tm, _TIME)
    if "horizon" not in tm:
        ctx.fail("time.horizon", "is required")
    horizon = _number(ctx, "time.horizon", tm["horizon"])
    if not horizon >= ctx.limits.min_horizon:
        if horizon > 0:
            ctx.fail("time.horizon", f"horizon {horizon!r} is below the limit min_horizon = "
                     f"{ctx.limits.min_horizon} (rescale time, or raise it with "
                     "--limit min_horizon=X)")
        ctx.fail("time.horizon", f"horizon must be positive, got {horizon!r}")
    seen: dict = {}
    tname = _ident(ctx, "time.symbol", tm.get("symbol", "t"), seen)
    seen[tname] = tm.get("symbol", "t")
    tsym = sp.Symbol(tname)
    if not isinstance(data["states"], list) or not data["states"]:
        ctx.fail("states", "expected a non-empty array of [[states]] tables")
    if len(data["states"]) > ctx.limits.max_states:
        _limit(ctx, "states", "max_states", len(data["states"]), f"{len(data['states'])} states")
    states = []
    names = {str(tsym): tsym}
    for i, st in enumerate(data["states"]):
        _check_keys(ctx, f"states[{i}]", st, _STATE)
        nm = _ident(ctx, f"states[{i}].name", st.get("name"), seen)
        seen[nm] = st.get("name")
        s = sp.Symbol(nm)
        names[nm] = s
        states.append(State(s, str(st.get("unit", ""))))
    symbols = [s.symbol for s in states]
    X = _set(ctx, "X", data["X"], names, symbols)
    X0 = _set(ctx, "X0", data["X0"], names, symbols)
    XT = _set(ctx, "XT", data["XT"], names, symbols) if "XT" in data else None
    params = {}
    ptab = data.get("parameters", {})
    if not isinstance(ptab, dict):
        ctx.fail("parameters", "expected a table name = [lower, upper]")
    for k, v in ptab.items():
        k = _ident(ctx, f"parameters.{k}", k, seen)
        seen[k] = k
        if not (isinstance(v, list) and len(v) == 2):
            ctx.fail(f"parameters.{k}", f"expected [lower, upper], got {v!r}")
        lo, hi = _number(ctx, f"parameters.{k}[0]", v[0]), _number(ctx, f"parameters.{k}[1]", v[1])
        if not lo < hi:
            ctx.fail(f"parameters.{k}", f"empty interval [{lo}, {hi}]")
        names[k] = sp.Symbol(k)
        params[names[k]] = (lo, hi)
    XU = None
    cost = data["cost"]
    _check_keys(ctx, "cost", cost, _COST)
    if "terminal" not in cost:
        ctx.fail("cost.terminal", "is required")
    phi = _expr(ctx, "cost.terminal", cost["terminal"], names)
    h = _expr(ctx, "cost.running", cost.get("running", "0"), names)
    if not isinstance(data["cells"], list) or not data["cells"]:
        ctx.fail("cells", "expected a non-empty array of [[cells]] tables")
    if len(data["cells"]) > ctx.limits.max_cells:
        _limit(ctx, "cells", "max_cells", len(data["cells"]), f"{len(data['cells'])} cells")
    cells = []
    for j, c in enumerate(data["cells"]):
        _check_keys(ctx, f"cells[{j}]", c, _CELL)
        dyn = c.get("dynamics")
        if not isinstance(dyn, list):
            ctx.fail(f"cells[{j}].dynamics", "expected a list of expression strings")
        if len(dyn) != len(states):
            ctx.fail(f"cells[{j}].dynamics", f"{len(dyn)} components for {len(states)} states")
        f = [_expr(ctx, f"cells[{j}].dynamics[{i}]", e, names, functions=True)
             for i, e in enumerate(dyn)]
        reg = c.get("region", [])
        if not isinstance(reg, list):
            ctx.fail(f"cells[{j}].region", "expected a list of expression strings")
        g = [_expr(ctx, f"cells[{j}].region[{i}]", e, names) for i, e in enumerate(reg)]
        cells.append(Cell(dynamics=f, region=g, name=str(c.get("name", f"cell {j}"))))
    relax_tab = data.get("relaxation", {})
    _check_keys(ctx, "relaxation", relax_tab, _RELAX)
    relax = dict(relax_tab)
    _relaxation(ctx, relax)
    if "XU" in data:
        XU = _set(ctx, "XU", data["XU"], names, symbols + list(params))
    npt = data.get("nonpolynomial", {})
    _check_keys(ctx, "nonpolynomial", npt, _NONPOLY)
    mdeg = npt.get("degree")

    def _deg_ok(d):
        return not isinstance(d, bool) and isinstance(d, int) and 0 <= d <= ctx.limits.max_degree

    if isinstance(mdeg, dict):
        for k, d in mdeg.items():
            if k not in names or k == str(tsym):
                ctx.fail(f"nonpolynomial.degree.{k}", f"unknown state {k!r}; states: "
                         f"{', '.join(n for n in names if n != str(tsym))}")
            if not _deg_ok(d):
                ctx.fail(f"nonpolynomial.degree.{k}", f"expected an integer in "
                         f"[0, {ctx.limits.max_degree}], got {d!r}")
    elif mdeg is not None and not _deg_ok(mdeg):
        ctx.fail("nonpolynomial.degree", f"expected an integer in [0, {ctx.limits.max_degree}] "
                 f"or a table state = degree, got {mdeg!r}")
    mauto = npt.get("auto", False)
    if not isinstance(mauto, bool):
        ctx.fail("nonpolynomial.auto", f"expected true or false, got {mauto!r}")
    mslack = npt.get("slack")
    if mslack is not None and (isinstance(mslack, bool) or not isinstance(mslack, (int, float))
                               or not 0 <= mslack <= 10):
        ctx.fail("nonpolynomial.slack", f"expected a number in [0, 10], got {mslack!r}")
    prow = npt.get("polynomial_rows", "exact")
    if prow not in ("exact", "model"):
        ctx.fail("nonpolynomial.polynomial_rows", f"expected \"exact\" or \"model\", got {prow!r}")
    try:
        problem = Problem(
            states=states, time=tsym, horizon=horizon, cells=cells, X=X, X0=X0, XT=XT, XU=XU,
            terminal_cost=phi, running_cost=h, name=str(data.get("name", Path(path).stem)),
            time_unit=str(tm.get("unit", "s")), parameters=params, model_degree=mdeg,
            cost_unit=_unit(ctx, "cost.unit", cost.get("unit", "")),
            model_auto=mauto, model_polynomials=prow == "model", model_slack=mslack,
        )
    except ModelError as exc:
        raise _row_field_error(path, data["cells"], exc) or ProblemFileError(f"{path}: {exc}") from None
    if "split" in data:
        relax["split"] = _split(ctx, data["split"], problem)
    return problem, relax


def _unit(ctx, field, v) -> str:
    """A unit string: printable text of at most 40 characters."""
    if not isinstance(v, str) or len(v) > 40 or not v.isprintable():
        ctx.fail(field, f"expected a short unit string such as \"m^2\", got {_short(repr(v))}")
    return v.strip()


def _row_field_error(path, cells, exc) -> ProblemFileError | None:
    """A dynamics row that cannot be modelled (``exc.cell``/``exc.row`` from the model):
    the error names the file's field and quotes the row as written."""
    name, row = getattr(exc, "cell", None), getattr(exc, "row", None)
    if name is None or row is None:
        return None
    for j, c in enumerate(cells):
        nm = str(c.get("name", f"cell {j}"))
        if name == nm or name.startswith(nm + " "):  # a sat split adds " u low" to the name
            text = c["dynamics"][row]
            piece = "" if name == nm else f" (on its piece {name!r})"
            return ProblemFileError(f"{path}: field 'cells[{j}].dynamics[{row}]': "
                                    f"{_short(str(text))!r}{piece}: {exc.reason}")
    return None


def _split(ctx, tab, problem):
    """``[split]``: ``time = K`` (K equal pieces of [0, T]) or ``time = [t1, ...]`` (break
    points in the time unit); ``states = { x1 = [0.0], x2 = 2 }`` likewise per state
    (sosvv.split.make_split).  Returns a sosvv.split.Split."""
    from .split import SplitError, make_split

    if not isinstance(tab, dict):
        ctx.fail("split", "expected a table [split] with time = ... and/or states = {...}")
    _check_keys(ctx, "split", tab, _SPLIT)
    states = tab.get("states", {})
    if not isinstance(states, dict):
        ctx.fail("split.states", "expected a table { state = K or [break points] }")
    try:
        return make_split(problem, tab.get("time"), states)
    except SplitError as exc:
        ctx.fail("split", str(exc))
