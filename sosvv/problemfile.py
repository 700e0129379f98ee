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
    [[cells]]
    name = "all"
    dynamics = ["-x**3"]
    region = []           # inequalities g(t, x) >= 0 of the cell
    [relaxation]          # optional defaults for `sosvv bound`
    orders = [2, 3, 4]
    solver = "clarabel"

An optional ``[model]`` table is informational (where the model came from; the F-16
data files in ``sosvv/f16/data/`` record their fits there): it is not read into the
problem. Expressions are parsed by sympy after a whitelist check: only numbers, the
declared state and time names, the allowed functions ``sin cos exp tanh`` and
``sat(u, lo, hi)`` in dynamics (non-polynomial dynamics, see :mod:`sosvv.nonpoly`;
``[nonpolynomial] degree = k`` sets the degree of their polynomial models; each
``sat`` splits its cell into up to three cells), ``+ - * / ** ^ ( )`` and
whitespace are accepted, so a problem file cannot run code.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import sympy as sp

from . import nonpoly
from .errors import ModelError, ProblemFileError
from .model import Box, Cell, Problem, Semialgebraic, State

_TOP = {"name", "time", "states", "X", "X0", "XT", "XU", "cost", "cells", "relaxation",
        "description", "parameters", "model", "nonpolynomial"}
_TIME = {"symbol", "horizon", "unit"}
_STATE = {"name", "unit"}
_SET = {"box", "constraints"}
_COST = {"terminal", "running"}
_CELL = {"name", "dynamics", "region"}
_RELAX = {"orders", "solver", "margin", "settings"}
_NONPOLY = {"degree"}
# Allowed functions (non-polynomial dynamics, sosvv/nonpoly.py): a name here may be called in
# an expression; nothing else but the declared names is looked up.
_FUNCTIONS = nonpoly.FILE_FUNCTIONS
_TOKEN = re.compile(r"\s*(?:(\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)|([A-Za-z_]\w*)|(\*\*|[-+*/^(),]))")


class _Ctx:
    def __init__(self, path):
        self.path = str(path)

    def fail(self, field, msg):
        raise ProblemFileError(f"{self.path}: field '{field}': {msg}")


def _expr(ctx, field, text, names: dict, functions: bool = False):
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return sp.Rational(text) if isinstance(text, int) else sp.Float(text)
    if not isinstance(text, str) or not text.strip():
        ctx.fail(field, f"expected an expression string, got {text!r}")
    pos = 0
    s = text.strip()
    while pos < len(s):
        m = _TOKEN.match(s, pos)
        if not m or m.end() == pos:
            ctx.fail(field, f"unexpected character {s[pos]!r} in {text!r}")
        if m.group(3) == "," and not functions:  # commas separate function arguments only
            ctx.fail(field, f"unexpected character ',' in {text!r}")
        if m.group(2) and m.group(2) not in names:
            if m.group(2) not in _FUNCTIONS:
                ctx.fail(field, f"unknown name {m.group(2)!r} in {text!r} (states and time: "
                                f"{sorted(names)}; functions, in dynamics only: {sorted(_FUNCTIONS)})")
            if not functions:
                ctx.fail(field, f"function {m.group(2)!r} in {text!r}: functions are allowed in "
                                "cells' dynamics only (sets, regions and costs are polynomials)")
        pos = m.end()
    try:
        local = {**_FUNCTIONS, **names} if functions else names
        out = sp.sympify(s.replace("^", "**"), locals=local, rational=False)
    except (sp.SympifyError, SyntaxError, TypeError) as exc:
        ctx.fail(field, f"cannot parse {text!r}: {exc}")
    if not isinstance(out, sp.Expr) or any(isinstance(a, sp.FunctionClass) for a in sp.preorder_traversal(out)):
        ctx.fail(field, f"{text!r} is not a single expression (a function is used without arguments, "
                        "or commas outside a function call)")
    return out


def _check_keys(ctx, field, table, allowed):
    if not isinstance(table, dict):
        ctx.fail(field, f"expected a table, got {type(table).__name__}")
    extra = set(table) - allowed
    if extra:
        ctx.fail(field, f"unknown key(s) {sorted(extra)}; allowed: {sorted(allowed)}")


def _number(ctx, field, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        ctx.fail(field, f"expected a number, got {v!r}")
    return float(v)


def _set(ctx, field, table, names, symbols):
    _check_keys(ctx, field, table, _SET)
    bounds = {}
    for k, v in (table.get("box") or {}).items():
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


def load_problem(path) -> tuple[Problem, dict]:
    """Read a TOML problem file; return the Problem and the [relaxation] defaults."""
    ctx = _Ctx(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ProblemFileError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProblemFileError(f"{path}: not valid UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{path}: not valid TOML: {exc}") from None
    _check_keys(ctx, "<top>", data, _TOP)
    for req in ("time", "states", "X", "X0", "cost", "cells"):
        if req not in data:
            ctx.fail(req, "is required")
    tm = data["time"]
    _check_keys(ctx, "time", tm, _TIME)
    if "horizon" not in tm:
        ctx.fail("time.horizon", "is required")
    horizon = _number(ctx, "time.horizon", tm["horizon"])
    tsym = sp.Symbol(str(tm.get("symbol", "t")))
    if not isinstance(data["states"], list) or not data["states"]:
        ctx.fail("states", "expected a non-empty array of [[states]] tables")
    states = []
    names = {str(tsym): tsym}
    for i, st in enumerate(data["states"]):
        _check_keys(ctx, f"states[{i}]", st, _STATE)
        nm = st.get("name")
        if not isinstance(nm, str) or not re.fullmatch(r"[A-Za-z_]\w*", nm):
            ctx.fail(f"states[{i}].name", f"expected an identifier, got {nm!r}")
        if nm in names:
            ctx.fail(f"states[{i}].name", f"name {nm!r} is used twice (or is the time symbol)")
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
        if k in names:
            ctx.fail(f"parameters.{k}", "name already used by a state or time")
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
    relax = dict(data.get("relaxation", {}))
    _check_keys(ctx, "relaxation", relax, _RELAX)
    if "XU" in data:
        XU = _set(ctx, "XU", data["XU"], names, symbols + list(params))
    relax["XU"] = XU
    npt = data.get("nonpolynomial", {})
    _check_keys(ctx, "nonpolynomial", npt, _NONPOLY)
    mdeg = npt.get("degree")
    if mdeg is not None and (isinstance(mdeg, bool) or not isinstance(mdeg, int) or mdeg < 0):
        ctx.fail("nonpolynomial.degree", f"expected an integer >= 0, got {mdeg!r}")
    try:
        problem = Problem(
            states=states, time=tsym, horizon=horizon, cells=cells, X=X, X0=X0, XT=XT,
            terminal_cost=phi, running_cost=h, name=str(data.get("name", Path(path).stem)),
            time_unit=str(tm.get("unit", "s")), parameters=params, model_degree=mdeg,
        )
    except ModelError as exc:
        raise ProblemFileError(f"{path}: {exc}") from None
    return problem, relax
