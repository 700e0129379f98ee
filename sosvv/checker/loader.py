"""Strict loader: bytes -> a validated, exact in-memory certificate.

Everything a file can get wrong is turned into :class:`MalformedCertificate`
naming the field path: invalid UTF-8 or JSON, truncation, bare JSON floats,
NaN/Infinity, duplicate or unknown keys, numbers outside the grammar, over-long
strings, wrong lengths, a Gram vector of the wrong size, repeated basis
monomials, unsorted or repeated exponent vectors, exponent vectors of the wrong
length, bad variable names, out-of-range indices, oversized inputs and stale
hashes.  Whether the certificate *proves* anything is decided later
(:mod:`sosvv.checker.verify`); the loader only guarantees a well-formed file.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from datetime import datetime
from fractions import Fraction
from typing import Any

from sosvv import format as fmt

from . import limits
from .errors import MalformedCertificate
from .poly import Exponent, Poly

_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class Multiplier:
    """One SOS multiplier s = b^T Q b attached to ``constraint`` (None = s0)."""

    constraint: tuple[str, int | None] | None
    basis: tuple[Exponent, ...]
    gram: tuple[Fraction, ...]
    gram_text: tuple[str, ...]


@dataclass(frozen=True)
class Obligation:
    """One obligation as the file states it (name, kind, cell, multipliers; face or vertex)."""
    name: str
    kind: str
    cell: int | None
    multipliers: tuple[Multiplier, ...]
    face: tuple[int, int] | None = None  # (state index i, side +-1) of a face obligation
    vertex: tuple[int, ...] | None = None  # sign vector of W of a robust cell obligation
    piece: int | None = None  # split certificates: index into Certificate.pieces


@dataclass(frozen=True)
class Piece:
    """One piece of a split certificate: a box of [0, 1] x [-1, 1]^n (per variable,
    normalised, lo < hi) and its own value function."""

    name: str
    box: tuple[tuple[Fraction, Fraction], ...]
    value_function: Poly


@dataclass(frozen=True)
class Cell:
    """One cell of the problem as loaded: region, dynamics, running cost (exact),
    and for a non-polynomial cell its model error eps and expressions."""
    name: str
    region: tuple[Poly, ...]
    dynamics: tuple[Poly, ...]
    running_cost: Poly  # {} for kinds without running cost
    # the optional "nonpolynomial" block: eps per row and the parsed expression F per row
    # (None for a row that is its polynomial); both None for a plain polynomial cell
    model_eps: tuple[Fraction, ...] | None = None
    model_trees: tuple | None = None


@dataclass(frozen=True)
class Problem:
    """The problem block.  ``kind`` selects which optional fields are used:
    ``terminal_cost``/``bound``/``XT`` (terminal_cost_bound), ``XU``/``form``/
    ``horizon_kind`` (barrier_safety); lyapunov uses X and the cells only; a kind's
    further fields are in ``extra`` (peak_bound: ``bound`` and ``extra["observable"]``)."""

    name: str
    variables: tuple[str, ...]
    horizon: Fraction
    X: tuple[Poly, ...]
    X0: tuple[Poly, ...]
    XT: tuple[Poly, ...] | None
    cells: tuple[Cell, ...]
    terminal_cost: Poly
    statement: str
    bound: Fraction | None
    scaling: dict = field(repr=False)
    kind: str = fmt.PROBLEM_KIND
    XU: tuple[Poly, ...] | None = None
    form: str | None = None
    horizon_kind: str | None = None
    # further fields a kind's ``load_claim`` returns (sosvv.checker.kinds), by name
    extra: dict = field(default_factory=dict, repr=False)

    @property
    def nvars(self) -> int:
        """Number of variables, time included."""
        return len(self.variables)


@dataclass(frozen=True)
class Certificate:
    """``value_function`` is v (terminal_cost_bound), B (barrier_safety) or V
    (lyapunov); ``gamma`` is the terminal-cost bound's gamma (None otherwise);
    ``params`` holds epsilon / decay / level of the other kinds."""

    problem: Problem
    gamma: Fraction | None
    value_function: Poly
    obligations: tuple[Obligation, ...]
    problem_hash: str
    certificate_hash: str
    solver: dict = field(repr=False)
    provenance: dict = field(repr=False)
    raw: dict = field(repr=False)
    params: dict = field(default_factory=dict)
    pieces: tuple[Piece, ...] = ()  # split certificates (docs/splitting.md); () otherwise


# --- JSON parsing with hooks that keep the evidence for the validator ------


class _Bare:
    """A JSON value that may not appear in a certificate (float, NaN, ...)."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self) -> str:
        return self.text if len(self.text) <= 40 else self.text[:37] + "..."


class _Obj(dict):
    duplicates: tuple[str, ...] = ()


def _pairs(pairs: list[tuple[str, Any]]) -> _Obj:
    out = _Obj()
    dups = []
    for k, v in pairs:
        if k in out:
            dups.append(k)
        out[k] = v
    if dups:
        out.duplicates = tuple(dups)
    return out


def parse_json_bytes(data: bytes) -> Any:
    """Decode strict UTF-8 and parse JSON; failures are MalformedCertificate."""
    if len(data) > fmt.MAX_FILE_BYTES:
        raise MalformedCertificate("", f"file larger than {fmt.MAX_FILE_BYTES} bytes")
    limits.check_size(len(data))
    try:
        text = data.decode("utf-8", errors="strict")
    except UnicodeDecodeError as e:
        raise MalformedCertificate("", f"invalid UTF-8 at byte {e.start}") from None
    if text.startswith("\ufeff"):
        raise MalformedCertificate("", "byte order mark not allowed")
    try:
        return json.loads(
            text,
            object_pairs_hook=_pairs,
            parse_float=_Bare,
            parse_constant=_Bare,
            parse_int=_json_int,
        )
    except json.JSONDecodeError as e:
        raise MalformedCertificate(
            "", f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    except (ValueError, RecursionError) as e:
        # Python refuses integers of more than 4300 digits; deep nesting.
        raise MalformedCertificate("", f"unparseable JSON: {type(e).__name__}") from None


def _json_int(text: str):
    # JSON integers are exponents and indices: a long one is out of range anyway,
    # and must not reach int() (Python's int-string limit).
    return int(text) if len(text) <= 30 else _Bare(text)


def load_file(path: str | os.PathLike, registry) -> Certificate:
    """Read, parse and validate a certificate file (regular files only, within
    the limits of :mod:`sosvv.checker.limits`); ``registry`` as in :func:`load_document`."""
    return load_bytes(limits.read_regular(path), registry)


def load_bytes(data: bytes, registry) -> Certificate:
    """Load a certificate from bytes (strict JSON, then the schema); raises MalformedCertificate."""
    return load_document(parse_json_bytes(data), registry)


# --- the validator ---------------------------------------------------------


def _describe(v: Any) -> str:
    if isinstance(v, _Bare):
        t = v.text if len(v.text) <= 40 else v.text[:37] + "..."
        return f"bare JSON number {t} (numbers are strings)"
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "a JSON integer"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "an object"
    return type(v).__name__


def _obj(v: Any, path: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(v, dict):
        raise MalformedCertificate(path or "<root>", f"expected an object, got {_describe(v)}")
    if getattr(v, "duplicates", ()):
        raise MalformedCertificate(path or "<root>", f"duplicate key {v.duplicates[0]!r}")
    for k in v:
        if k not in keys:
            raise MalformedCertificate(_join(path, k), "unknown key")
    for k in keys:
        if k not in v:
            raise MalformedCertificate(_join(path, k), "missing key")
    return v


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _list(v: Any, path: str) -> list:
    if not isinstance(v, list):
        raise MalformedCertificate(path, f"expected an array, got {_describe(v)}")
    return v


def _text(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise MalformedCertificate(path, f"expected a string, got {_describe(v)}")
    if len(v) > fmt.MAX_TEXT_CHARS:
        raise MalformedCertificate(path, f"string longer than {fmt.MAX_TEXT_CHARS} characters")
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        raise MalformedCertificate(path, "string contains a lone surrogate") from None
    return v


def _int(v: Any, path: str, lo: int = 0, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise MalformedCertificate(path, f"expected a JSON integer, got {_describe(v)}")
    if v < lo or (hi is not None and v > hi):
        raise MalformedCertificate(path, f"integer {v} out of range")
    return v


def parse_number(v: Any, path: str) -> Fraction:
    """An exact number string -> Fraction (grammar in :mod:`sosvv.format`)."""
    if not isinstance(v, str):
        raise MalformedCertificate(path, f"expected a number string, got {_describe(v)}")
    if not fmt.is_number(v):
        shown = v if len(v) <= 40 else v[:37] + "..."
        raise MalformedCertificate(path, f"{shown!r} is not an integer, p/q or float.hex() string")
    if "x" in v:
        return Fraction(float.fromhex(v))
    if "/" in v:
        p, q = v.split("/")
        return Fraction(limits.decimal_int(p), limits.decimal_int(q))
    return Fraction(limits.decimal_int(v))


def _exponent(v: Any, path: str, nvars: int) -> Exponent:
    lst = _list(v, path)
    if len(lst) != nvars:
        raise MalformedCertificate(
            path, f"exponent vector has {len(lst)} entries, expected {nvars}"
        )
    return tuple(_int(k, f"{path}[{i}]", 0, fmt.MAX_EXPONENT) for i, k in enumerate(lst))


def _poly(v: Any, path: str, nvars: int, no_time: bool = False) -> Poly:
    d = _obj(v, path, fmt.POLY_KEYS)
    exps = _list(d["exponents"], path + ".exponents")
    coefs = _list(d["coefficients"], path + ".coefficients")
    limits.check_count(path + ".exponents", "max_terms", len(exps), "terms")
    if len(exps) != len(coefs):
        raise MalformedCertificate(
            path, f"{len(exps)} exponent vectors but {len(coefs)} coefficients"
        )
    out: Poly = {}
    prev: Exponent | None = None
    for i, (e, c) in enumerate(zip(exps, coefs)):
        ep = f"{path}.exponents[{i}]"
        ex = _exponent(e, ep, nvars)
        limits.check_degree(ep, sum(ex))
        if prev is not None and not prev < ex:
            why = "repeated" if prev == ex else "not sorted ascending"
            raise MalformedCertificate(ep, f"exponent vector {why}")
        prev = ex
        if no_time and ex[0] != 0:
            raise MalformedCertificate(ep, "this polynomial must not involve time")
        val = parse_number(c, f"{path}.coefficients[{i}]")
        if val:
            out[ex] = val
    return out


def _polys(v: Any, path: str, nvars: int, no_time: bool = False) -> tuple[Poly, ...]:
    return tuple(_poly(p, f"{path}[{i}]", nvars, no_time) for i, p in enumerate(_list(v, path)))


def _scale_entry(v: Any, path: str) -> dict:
    d = _obj(v, path, fmt.SCALE_ENTRY_KEYS)
    _text(d["name"], path + ".name")
    _text(d["unit"], path + ".unit")
    parse_number(d["offset"], path + ".offset")
    if parse_number(d["scale"], path + ".scale") == 0:
        raise MalformedCertificate(path + ".scale", "scale must be non-zero")
    return d


def _problem(v: Any, registry) -> Problem:
    P = "problem"
    if not isinstance(v, dict):
        raise MalformedCertificate(P, f"expected an object, got {_describe(v)}")
    kind = v.get("kind")
    if kind not in fmt.PROBLEM_KINDS:
        raise MalformedCertificate(P + ".kind", f"unknown problem kind {kind!r}")
    d = _obj(v, P, fmt.KIND_PROBLEM_KEYS[kind])
    name = _text(d["name"], P + ".name")
    vs = _list(d["variables"], P + ".variables")
    limits.check_count(P + ".variables", "max_states", len(vs) - 1, "states")
    names = []
    for i, s in enumerate(vs):
        s = _text(s, f"{P}.variables[{i}]")
        if not _NAME_RE.match(s):
            raise MalformedCertificate(f"{P}.variables[{i}]", f"{s!r} is not a variable name")
        if s in names:
            raise MalformedCertificate(f"{P}.variables[{i}]", f"variable {s!r} repeated")
        names.append(s)
    if len(names) < 2:
        raise MalformedCertificate(P + ".variables", "need time and at least one state")
    nvars = len(names)
    nstates = nvars - 1
    sc = _obj(d["scaling"], P + ".scaling", fmt.SCALING_KEYS)
    _scale_entry(sc["time"], P + ".scaling.time")
    states = _list(sc["states"], P + ".scaling.states")
    if len(states) != nstates:
        raise MalformedCertificate(
            P + ".scaling.states", f"{len(states)} entries for {nstates} states"
        )
    for i, s in enumerate(states):
        _scale_entry(s, f"{P}.scaling.states[{i}]")
    horizon = parse_number(d["horizon"], P + ".horizon")
    if horizon <= 0:
        raise MalformedCertificate(P + ".horizon", "horizon must be positive")
    sets = _obj(d["sets"], P + ".sets", fmt.KIND_SETS_KEYS[kind])

    def optional_set(key):
        if key not in sets or sets[key] is None:
            return None
        return _polys(sets[key], f"{P}.sets.{key}", nvars, True)

    X = _polys(sets["X"], P + ".sets.X", nvars, True)
    X0 = _polys(sets["X0"], P + ".sets.X0", nvars, True) if "X0" in sets else ()
    XT = optional_set("XT")
    XU = optional_set("XU")
    cells_raw = _list(d["cells"], P + ".cells")
    if not cells_raw:
        raise MalformedCertificate(P + ".cells", "at least one cell is required")
    limits.check_count(P + ".cells", "max_cells", len(cells_raw), "cells")
    cells = []
    for j, c in enumerate(cells_raw):
        cp = f"{P}.cells[{j}]"
        cd = _obj(c, cp, _with_optional(c, fmt.KIND_CELL_KEYS[kind],
                                        fmt.CELL_OPTIONAL_KEYS if kind in fmt.NONPOLY_KINDS else ()))
        dyn = _polys(cd["dynamics"], cp + ".dynamics", nvars)
        if len(dyn) != nstates:
            raise MalformedCertificate(
                cp + ".dynamics", f"{len(dyn)} right-hand sides for {nstates} states"
            )
        cost = (
            _poly(cd["running_cost"], cp + ".running_cost", nvars) if "running_cost" in cd else {}
        )
        meps, mtrees = (
            _nonpolynomial(cd["nonpolynomial"], cp + ".nonpolynomial", names)
            if "nonpolynomial" in cd else (None, None)
        )
        cells.append(
            Cell(
                name=_text(cd["name"], cp + ".name"),
                region=_polys(cd["region"], cp + ".region", nvars),
                dynamics=dyn,
                running_cost=cost,
                model_eps=meps,
                model_trees=mtrees,
            )
        )
    claim = _obj(d["claim"], P + ".claim", fmt.KIND_CLAIM_KEYS[kind])
    fields = {"terminal_cost": {}, "bound": None, "form": None, "horizon_kind": None}
    fields.update(registry[kind].load_claim(d, claim, nvars, XU))  # the kind's own claim fields
    phi, bound, form, hkind = (fields.pop(k) for k in ("terminal_cost", "bound", "form",
                                                       "horizon_kind"))
    _check_scaling(sc, horizon, X, nvars)
    return Problem(
        name=name,
        variables=tuple(names),
        horizon=horizon,
        X=X,
        X0=X0,
        XT=XT,
        cells=tuple(cells),
        terminal_cost=phi,
        statement=_text(claim["statement"], P + ".claim.statement"),
        bound=bound,
        scaling=sc,
        kind=kind,
        XU=XU,
        form=form,
        horizon_kind=hkind,
        extra=fields,  # the kind's own further fields (peak_bound: "observable")
    )


def _with_optional(v: Any, keys: tuple[str, ...], optional: tuple[str, ...]) -> tuple[str, ...]:
    """The key set of an object with optional keys: those present are added."""
    if not isinstance(v, dict):
        return keys
    return keys + tuple(k for k in optional if k in v)


def _nonpolynomial(v: Any, path: str, names: list[str]):
    """The cell's ``nonpolynomial`` block: (eps per row, parsed expression or None per row)."""
    from .expr import ExpressionError, parse

    d = _obj(v, path, fmt.NONPOLY_KEYS)
    nstates = len(names) - 1
    exprs = _list(d["expressions"], path + ".expressions")
    eps = _list(d["eps"], path + ".eps")
    for key, lst in (("expressions", exprs), ("eps", eps)):
        if len(lst) != nstates:
            raise MalformedCertificate(f"{path}.{key}", f"{len(lst)} entries for {nstates} states")
    out_eps = []
    for i, e in enumerate(eps):
        val = parse_number(e, f"{path}.eps[{i}]")
        if val < 0:
            raise MalformedCertificate(f"{path}.eps[{i}]", "a model-error bound must be >= 0")
        out_eps.append(val)
    trees = []
    for i, t in enumerate(exprs):
        if t is None:
            trees.append(None)
            continue
        text = _text(t, f"{path}.expressions[{i}]")
        try:
            trees.append(parse(text, tuple(names)))
        except ExpressionError as exc:
            raise MalformedCertificate(f"{path}.expressions[{i}]", f"not an expression: {exc}") from None
    return tuple(out_eps), tuple(trees)


def _check_scaling(sc: dict, horizon: Fraction, X: tuple[Poly, ...], nvars: int) -> None:
    """The file must agree with itself (docs/certificate-format.md, "Rules beyond the shape"):
    normalized time tau in [0, 1] is t = offset + scale tau with offset 0 and
    scale = horizon, and every state's box that X's own inequalities imply lies
    in the normalized [-1, 1] (``offset +- scale`` is X's box in user units).
    A disagreement means the file states two different problems: malformed."""
    from .box import derive_box
    from .poly import to_float

    P = "problem.scaling.time"
    if parse_number(sc["time"]["offset"], P + ".offset") != 0:
        raise MalformedCertificate(
            P + ".offset", "time offset must be 0 (normalized time 0 is t = 0)"
        )
    scale = parse_number(sc["time"]["scale"], P + ".scale")
    if scale != horizon:
        raise MalformedCertificate(
            P + ".scale",
            f"time scale {sc['time']['scale']} disagrees with problem.horizon "
            f"{fmt.encode_number(horizon)} (normalized time [0, 1] is [0, T])",
        )
    for i, b in enumerate(derive_box(X, nvars)[1:]):
        if b is not None and (b[0] < -1 or b[1] > 1):
            raise MalformedCertificate(
                f"problem.scaling.states[{i}]",
                f"X's inequalities allow the normalized state {i + 1} in "
                f"[{to_float(b[0]):.6g}, {to_float(b[1]):.6g}], outside [-1, 1]: offset and "
                "scale are not the midpoint and half-width of X's box",
            )


def _constraint(v: Any, path: str, prob: Problem, cell: int | None, piece: int | None = None):
    if v is None:
        return None
    if not isinstance(v, dict):
        raise MalformedCertificate(path, f"expected null or an object, got {_describe(v)}")
    s = v.get("set")
    if s in (fmt.TIME_SET, fmt.INNER_LEVEL_SET):
        _obj(v, path, ("set",))
        return (s, None)
    d = _obj(v, path, ("set", "index"))
    if s not in fmt.CONSTRAINT_SETS:
        raise MalformedCertificate(path + ".set", f"unknown set {s!r}")
    k = _int(d["index"], path + ".index")
    if s == fmt.PIECE_SET:
        if piece is None:
            raise MalformedCertificate(path + ".set", "a piece constraint needs a piece obligation")
        size = prob.nvars
    elif s == "region":
        size = None if cell is None else len(prob.cells[cell].region)
        if size is None:
            raise MalformedCertificate(path + ".set", "a region constraint needs a cell obligation")
    elif s in ("XT", "XU") and getattr(prob, s) is None:
        raise MalformedCertificate(path + ".set", f"{s} is null or absent in the problem")
    else:
        size = len({"X": prob.X, "X0": prob.X0, "XT": prob.XT or (), "XU": prob.XU or ()}[s])
    if k >= size:
        raise MalformedCertificate(
            path + ".index", f"index {k} out of range for {s} ({size} polys)"
        )
    return (s, k)


def _multiplier(v: Any, path: str, prob: Problem, cell: int | None,
                piece: int | None = None) -> Multiplier:
    d = _obj(v, path, fmt.MULTIPLIER_KEYS)
    con = _constraint(d["constraint"], path + ".constraint", prob, cell, piece)
    braw = _list(d["basis"], path + ".basis")
    graw = _list(d["gram"], path + ".gram")
    limits.count_gram(path + ".basis", len(braw), len(graw))
    basis = []
    seen = set()
    for i, e in enumerate(braw):
        ex = _exponent(e, f"{path}.basis[{i}]", prob.nvars)
        limits.check_degree(f"{path}.basis[{i}]", 2 * sum(ex))
        if ex in seen:
            raise MalformedCertificate(f"{path}.basis[{i}]", "repeated basis monomial")
        seen.add(ex)
        basis.append(ex)
    n = len(basis)
    if len(graw) != n * (n + 1) // 2:
        raise MalformedCertificate(
            path + ".gram",
            f"{len(graw)} entries; a {n}x{n} packed triangle has {n * (n + 1) // 2}",
        )
    gram = tuple(parse_number(g, f"{path}.gram[{i}]") for i, g in enumerate(graw))
    return Multiplier(con, tuple(basis), gram, tuple(graw))


def _face(v: Any, path: str, prob: Problem, kind: str) -> tuple[int, int] | None:
    if kind != "face":
        if v is not None:
            raise MalformedCertificate(path, f"must be null for a {kind} obligation")
        return None
    d = _obj(v, path, fmt.FACE_KEYS)
    state = _int(d["state"], path + ".state", 0, prob.nvars - 2)
    side = d["side"]
    if isinstance(side, bool) or side not in (1, -1):
        raise MalformedCertificate(path + ".side", "side must be 1 or -1")
    return (state, side)


def _vertex(v: Any, path: str, prob: Problem) -> tuple[int, ...]:
    lst = _list(v, path)
    if len(lst) != prob.nvars - 1:
        raise MalformedCertificate(path, f"{len(lst)} entries for {prob.nvars - 1} states")
    out = []
    for i, s in enumerate(lst):
        if isinstance(s, bool) or s not in (-1, 0, 1):
            raise MalformedCertificate(f"{path}[{i}]", "a vertex entry is -1, 0 or 1")
        out.append(int(s))
    return tuple(out)


def _certificate(v: Any, prob: Problem, registry):
    C = "certificate"
    kind = prob.kind
    d = _obj(v, C, _with_optional(v, fmt.KIND_CERTIFICATE_KEYS[kind],
                                  registry[kind].certificate_optional_keys))
    fkey = fmt.KIND_FUNCTION_KEY[kind]
    vf = _poly(d[fkey], f"{C}.{fkey}", prob.nvars)
    pieces = _pieces(d["pieces"], C + ".pieces", prob.nvars) if "pieces" in d else ()
    if pieces and vf:
        raise MalformedCertificate(f"{C}.{fkey}", "a split certificate (with pieces) keeps its "
                                   "value functions in the pieces: this one must be empty")
    gamma = parse_number(d["gamma"], C + ".gamma") if "gamma" in d else None
    params = {k: parse_number(d[k], f"{C}.{k}")
              for k in ("epsilon", "decay", "level", "inner_level", "decrease") if k in d}
    kinds = fmt.KIND_OBLIGATION_KINDS[kind] + (fmt.SPLIT_OBLIGATION_KINDS if pieces else ())
    obls = []
    olist = _list(d["obligations"], C + ".obligations")
    limits.check_count(C + ".obligations", "max_obligations", len(olist), "obligations")
    for i, o in enumerate(olist):
        op = f"{C}.obligations[{i}]"
        robust = kind in fmt.NONPOLY_KINDS and isinstance(o, dict) and o.get("kind") == "cell"
        od = _obj(o, op, _with_optional(o, fmt.KIND_OBLIGATION_KEYS[kind],
                                        fmt.OBLIGATION_OPTIONAL_KEYS if robust else ())
                 + (fmt.SPLIT_OBLIGATION_KEYS if pieces else ()))
        piece = _int(od["piece"], op + ".piece", 0, len(pieces) - 1) if pieces else None
        name = _text(od["name"], op + ".name")
        okind = od["kind"]
        if okind not in kinds:
            raise MalformedCertificate(op + ".kind", f"unknown obligation kind {okind!r}")
        cell = od["cell"]
        if okind == "cell":
            cell = _int(cell, op + ".cell", 0, len(prob.cells) - 1)
        elif cell is not None:
            raise MalformedCertificate(op + ".cell", f"must be null for a {okind} obligation")
        face = _face(od["face"], op + ".face", prob, okind) if "face" in od else None
        mults = tuple(
            _multiplier(m, f"{op}.multipliers[{k}]", prob, cell, piece)
            for k, m in enumerate(_list(od["multipliers"], op + ".multipliers"))
        )
        vertex = _vertex(od["vertex"], op + ".vertex", prob) if "vertex" in od else None
        obls.append(Obligation(name, okind, cell, mults, face, vertex, piece))
    return gamma, vf, tuple(obls), params, pieces


def _pieces(v: Any, path: str, nvars: int) -> tuple[Piece, ...]:
    """The pieces of a split certificate.  Shape only (lo < hi per variable); whether
    they tile [0, 1] x [-1, 1]^n is decided by :mod:`sosvv.checker.gluing`."""
    lst = _list(v, path)
    if not lst:
        raise MalformedCertificate(path, "a split certificate needs at least one piece")
    limits.check_count(path, "max_cells", len(lst), "pieces")
    out = []
    for p, item in enumerate(lst):
        pp = f"{path}[{p}]"
        d = _obj(item, pp, fmt.PIECE_KEYS)
        box = _list(d["box"], pp + ".box")
        if len(box) != nvars:
            raise MalformedCertificate(pp + ".box", f"{len(box)} intervals for {nvars} variables")
        ivs = []
        for i, iv in enumerate(box):
            ip = f"{pp}.box[{i}]"
            iv = _list(iv, ip)
            if len(iv) != 2:
                raise MalformedCertificate(ip, "an interval is [lo, hi]")
            lo, hi = parse_number(iv[0], ip + "[0]"), parse_number(iv[1], ip + "[1]")
            if not lo < hi:
                raise MalformedCertificate(ip, "an interval needs lo < hi")
            ivs.append((lo, hi))
        out.append(Piece(_text(d["name"], pp + ".name"), tuple(ivs),
                         _poly(d["value_function"], pp + ".value_function", nvars)))
    return tuple(out)


def load_document(doc: Any, registry) -> Certificate:
    """Validate an already-parsed JSON document (see :func:`parse_json_bytes`); ``registry``
    maps ``problem.kind`` to its entry (:data:`sosvv.checker.kinds.KINDS`, passed down by
    the driver :mod:`sosvv.checker.driver`): the kind's ``load_claim`` and optional
    certificate keys."""
    with limits.document():
        return _load_document(doc, registry)


def _load_document(doc: Any, registry) -> Certificate:
    top = _obj(doc, "", fmt.TOP_KEYS)
    if top["format"] != fmt.FORMAT_NAME:
        raise MalformedCertificate("format", f"expected {fmt.FORMAT_NAME!r}")
    if isinstance(top["version"], bool) or top["version"] != fmt.FORMAT_VERSION:
        raise MalformedCertificate("version", f"unsupported version {top['version']!r}")
    prob = _problem(top["problem"], registry)
    gamma, vf, obls, params, pieces = _certificate(top["certificate"], prob, registry)
    solver = top["solver"]
    if not isinstance(solver, dict):
        raise MalformedCertificate("solver", f"expected an object, got {_describe(solver)}")
    if getattr(solver, "duplicates", ()):
        raise MalformedCertificate("solver", f"duplicate key {solver.duplicates[0]!r}")
    for k, s in solver.items():
        _text(s, f"solver.{k}")
    prov = top["provenance"]
    machine = prov.get("machine") if isinstance(prov, dict) else None
    if isinstance(prov, dict) and "machine" in prov:
        if getattr(prov, "duplicates", ()):
            raise MalformedCertificate("provenance", f"duplicate key {prov.duplicates[0]!r}")
        if not isinstance(machine, dict) or getattr(machine, "duplicates", ()):
            raise MalformedCertificate("provenance.machine", "expected an object of strings")
        for k, s in machine.items():
            _text(s, f"provenance.machine.{k}")
        prov = type(prov)({k: v for k, v in prov.items() if k != "machine"})
    prov = _obj(prov, "provenance", fmt.PROVENANCE_KEYS)
    for k in fmt.PROVENANCE_KEYS:
        if k == "order":
            _int(prov[k], "provenance.order")
        else:
            _text(prov[k], f"provenance.{k}")
    try:
        datetime.fromisoformat(prov["created"])
    except ValueError:
        raise MalformedCertificate("provenance.created", "not an ISO-8601 date-time") from None
    hashes = _obj(top["hashes"], "hashes", fmt.HASHES_KEYS)
    computed = {}
    for k in fmt.HASHES_KEYS:
        h = _text(hashes[k], f"hashes.{k}")
        if not fmt.HASH_RE.match(h):
            raise MalformedCertificate(f"hashes.{k}", "expected 'sha256:' and 64 hex digits")
        computed[k] = fmt.sha256_of(top[k])
        if computed[k] != h:
            raise MalformedCertificate(
                f"hashes.{k}", f"stale hash: the file says {h}, its {k} hashes to {computed[k]}"
            )
    return Certificate(
        problem=prob,
        gamma=gamma,
        value_function=vf,
        obligations=obls,
        problem_hash=computed["problem"],
        certificate_hash=computed["certificate"],
        solver=dict(solver),
        provenance=dict(prov),
        raw=top,
        params=params,
        pieces=pieces,
    )
