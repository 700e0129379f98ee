"""An exact proof that the cells' regions cover X (times the time interval).

Every cell obligation is proved only on ``X`` and that cell's closed region
``{g >= 0 for every region constraint g}``; the claim integrates along a whole
trajectory, so it needs every point ``(tau, z)`` of ``[0, 1] x X`` (finite
horizon) resp. ``[0, inf) x X`` (infinite horizon, Lyapunov) to lie in some
cell.  This module decides that from the file itself, in exact rationals.

Decided exactly: cells whose every region constraint depends on at most one
normalised variable (time included).  X is replaced by the box its own
inequalities imply (:func:`sosvv.checker.box.derive_box`; a variable it does
not bound on both sides ranges over the whole line); the box contains X, so
covering the box covers X (X's further, non-box inequalities are ignored,
which can only make the check stricter).

Per variable, the squarefree part L of the product of all constraints in that
variable has all their real roots; they are isolated exactly in the variable's
domain (Sturm sequences over ``fractions.Fraction``; a root that is rational
and met by the bisection is kept exactly).  The domain then splits into
elementary pieces: the domain's finite end points, every root (a point
piece) and the open intervals between consecutive ones.  Every constraint has
a constant sign on each piece, decided exactly: at a rational sample point for
open intervals and rational roots, and for an irrational root r isolated in
(lo, hi) by ``sqf(g)(lo) * sqf(g)(hi) < 0  <=>  g(r) = 0`` (sqf(g) has simple
roots, all of them roots of L, and L has only r in (lo, hi)) and otherwise
``sign g(r) = sign g(lo)``.  A cell contains a grid piece (one piece per
variable) iff each of its constraints is >= 0 on the piece of its variable; the
grid is searched depth-first for a piece no cell contains.

The point pieces are decided too, although closedness makes them redundant:
the union of the closed cells is closed, and the products of open pieces are
dense in the domain box, so covering those covers the box.

A constraint in several variables, ``c0 + a w`` with w its own non-constant
part (normalised to a leading coefficient 1), is a constraint on a derived
variable w ranging over an enclosure of w on the box (sum of |c| max |z^e|):
the grid then covers a product that contains every point (z, w(z)), so
covering it covers the box.  That is sound and decides, exactly, cells cut by
one shared polynomial (``u <= lo``, ``lo <= u <= hi``, ``u >= hi`` of a
``sat(u, lo, hi)``); where it fails it only fails to prove (undecided, never a
false "uncovered" point).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction


from .box import derive_box
from .poly import Poly

MAX_DEGREE = 100  # degree of the per-variable root polynomial L
MAX_GRID = 2_000_000  # grid pieces the depth-first search may visit
MAX_BISECTIONS = 100_000  # steps of root isolation per variable

Dense = list  # low-degree-first list of Fractions, no trailing zeros

PROVED, UNCOVERED, UNDECIDED = "proved", "uncovered", "undecided"


@dataclass
class Coverage:
    """``status``: proved / uncovered (a point no cell contains) / undecided."""

    status: str
    message: str
    point: tuple[float, ...] | None = None  # normalised (tau, z)
    user_point: tuple[float, ...] | None = None  # (t, x) in the file's units
    pieces: int = 0
    skipped_cells: tuple[int, ...] = field(default=())

    @property
    def proved(self) -> bool:
        """The cells were proved to cover the domain."""
        return self.status == PROVED


# --- dense univariate polynomials over Fraction ------------------------------


def _trim(p: Dense) -> Dense:
    while p and p[-1] == 0:
        p.pop()
    return p


def _eval(p: Dense, x: Fraction) -> Fraction:
    acc = Fraction(0)
    for c in reversed(p):
        acc = acc * x + c
    return acc


def _deriv(p: Dense) -> Dense:
    return _trim([k * p[k] for k in range(1, len(p))])


def _mul(p: Dense, q: Dense) -> Dense:
    if not p or not q:
        return []
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        if a:
            for j, b in enumerate(q):
                out[i + j] += a * b
    return _trim(out)


def _divmod(p: Dense, q: Dense) -> tuple[Dense, Dense]:
    r = list(p)
    dq = len(q) - 1
    if len(r) - 1 < dq:
        return [], _trim(r)
    quo = [Fraction(0)] * (len(r) - dq)
    lead = q[-1]
    for k in range(len(r) - 1 - dq, -1, -1):
        c = r[k + dq] / lead
        quo[k] = c
        if c:
            for i, b in enumerate(q):
                r[k + i] -= c * b
    return _trim(quo), _trim(r[:dq])


def _monic(p: Dense) -> Dense:
    return [c / p[-1] for c in p] if p else []


def _gcd(p: Dense, q: Dense) -> Dense:
    a, b = _monic(list(p)), _monic(list(q))
    while b:
        a, b = b, _monic(_divmod(a, b)[1])
    return a


def _squarefree(p: Dense) -> Dense:
    """p / gcd(p, p'): the same roots, each simple (monic)."""
    if len(p) <= 1:
        return _monic(list(p))
    g = _gcd(p, _deriv(p))
    return _monic(_divmod(p, g)[0]) if len(g) > 1 else _monic(list(p))


def _sturm(p: Dense) -> list[Dense]:
    seq = [p, _deriv(p)]
    while seq[-1]:
        r = _divmod(seq[-2], seq[-1])[1]
        if not r:
            break
        seq.append([-c for c in r])
    return [s for s in seq if s]


def _changes(seq: list[Dense], x: Fraction) -> int:
    n, prev = 0, 0
    for s in seq:
        v = _eval(s, x)
        if v:
            sg = 1 if v > 0 else -1
            if prev and sg != prev:
                n += 1
            prev = sg
    return n


def _count_open(p: Dense, seq: list[Dense], a: Fraction, b: Fraction) -> int:
    """Distinct roots of the squarefree p in the open interval (a, b): Sturm's
    count of (a, b] (zeros dropped), less b itself if b is a root."""
    return _changes(seq, a) - _changes(seq, b) - (1 if _eval(p, b) == 0 else 0)


def _root_bound(p: Dense) -> Fraction:
    """Every real root r of p has |r| <= 1 + max |c_k / c_d| (Cauchy)."""
    if len(p) <= 1:
        return Fraction(0)
    return 1 + max(abs(c / p[-1]) for c in p[:-1])


def isolate(p: Dense, a: Fraction, b: Fraction) -> list:
    """The roots of the squarefree ``p`` in the open interval (a, b), in order:
    a Fraction for a root met exactly, else an isolating interval ``(lo, hi)``
    with ``p(lo) != 0 != p(hi)`` holding exactly one root.  No interval touches
    another root or contains one of the exact roots."""
    if len(p) <= 1 or a >= b:
        return []
    seq = _sturm(p)
    out: list = []
    stack: list = [(a, b)]
    steps = 0
    while stack:  # depth-first, left part first: roots come out in order
        steps += 1
        if steps > MAX_BISECTIONS:
            raise TooBig(f"root isolation took more than {MAX_BISECTIONS} bisections")
        item = stack.pop()
        if not isinstance(item, tuple):
            out.append(item)  # an exact root, between its two halves
            continue
        lo, hi = item
        n = _count_open(p, seq, lo, hi)
        if n == 0:
            continue
        if n == 1 and _eval(p, lo) != 0 and _eval(p, hi) != 0:
            out.append((lo, hi))
            continue
        m = (lo + hi) / 2
        stack.append((m, hi))
        if _eval(p, m) == 0:
            stack.append(m)
        stack.append((lo, m))
    return out


def _refine(p: Dense, lo: Fraction, hi: Fraction, width: Fraction) -> Fraction:
    """A rational within ``width`` of the only (simple) root of p in (lo, hi)."""
    slo = _eval(p, lo) > 0
    for _ in range(200):
        if hi - lo <= width:
            break
        m = (lo + hi) / 2
        v = _eval(p, m)
        if v == 0:
            return m
        if (v > 0) == slo:
            lo = m
        else:
            hi = m
    return (lo + hi) / 2


# --- pieces of one variable's domain -----------------------------------------


@dataclass(frozen=True)
class Piece:
    """A point (``exact`` a Fraction, or ``interval`` isolating an irrational
    root of ``root_poly``) or an open interval (``sample`` strictly inside)."""

    kind: str  # "point" | "open"
    exact: Fraction | None = None
    interval: tuple[Fraction, Fraction] | None = None
    sample: Fraction | None = None
    root_poly: tuple | None = None

    def approx(self) -> float:
        """A float value of the piece, for messages (exact when known, else the sample)."""
        if self.exact is not None:
            return float(self.exact)
        if self.sample is not None:
            return float(self.sample)
        lo, hi = self.interval
        return float(_refine(list(self.root_poly), lo, hi, Fraction(1, 10**15)))


def pieces(L: Dense, lo: Fraction | None, hi: Fraction | None) -> list[Piece]:
    """The elementary pieces of the domain [lo, hi] (None: unbounded side)."""
    B = _root_bound(L) + 1
    a = lo if lo is not None else -B
    b = hi if hi is not None else B
    if lo is not None and hi is not None and lo == hi:
        return [Piece("point", exact=lo)]
    roots = isolate(L, a, b) if len(L) > 1 else []
    bounds = [a] + roots + [b]
    out = []
    if lo is not None:
        out.append(Piece("point", exact=lo))
    for k in range(len(bounds) - 1):
        u, w = bounds[k], bounds[k + 1]
        right = u[1] if isinstance(u, tuple) else u
        left = w[0] if isinstance(w, tuple) else w
        out.append(Piece("open", sample=(right + left) / 2 if right < left else right))
        if k + 1 < len(bounds) - 1:
            if isinstance(w, tuple):
                out.append(Piece("point", interval=w, root_poly=tuple(L)))
            else:
                out.append(Piece("point", exact=w))
    if hi is not None:
        out.append(Piece("point", exact=hi))
    return out


def nonnegative_on(g: Dense, g_sqf: Dense, piece: Piece) -> bool:
    """Whether g >= 0 on the piece (g's roots are among the roots of L)."""
    if len(g) <= 1:
        return not g or g[0] >= 0
    if piece.interval is None:
        x = piece.exact if piece.exact is not None else piece.sample
        return _eval(g, x) >= 0
    lo, hi = piece.interval
    if _eval(g_sqf, lo) * _eval(g_sqf, hi) < 0:
        return True  # g(r) = 0
    return _eval(g, lo) > 0


# --- the cover ---------------------------------------------------------------


def _univariate(g: Poly) -> tuple[int | None, Dense] | None:
    """(variable, dense coefficients) of a constraint in <= 1 variable, else None."""
    used = {i for e in g for i, k in enumerate(e) if k}
    if len(used) > 1:
        return None
    if not used:
        return None, [sum(g.values(), Fraction(0))] if g else []
    (i,) = used
    deg = max(e[i] for e in g)
    dense = [Fraction(0)] * (deg + 1)
    for e, c in g.items():
        dense[e[i]] += c
    return i, _trim(dense)


def _affine(g: Poly) -> tuple[tuple, Fraction, Fraction]:
    """A constraint in several variables as ``c0 + a * w``: w its own non-constant part
    scaled so that its first term (in exponent order) has coefficient 1 (the key)."""
    terms = sorted((e, c) for e, c in g.items() if c)
    c0 = Fraction(0)
    rest = []
    for e, c in terms:
        if not any(e):
            c0 += c
        else:
            rest.append((e, c))
    a = rest[0][1]
    key = tuple((e, c / a) for e, c in rest)
    return key, c0, a


def _key_range(key, doms) -> tuple[Fraction | None, Fraction | None]:
    """An enclosure of the polynomial ``key`` over the domain box (sum of |c| max|z^e|)."""
    bound = Fraction(0)
    for e, c in key:
        m = Fraction(1)
        for i, k in enumerate(e):
            if k:
                lo, hi = doms[i]
                if lo is None or hi is None:
                    return None, None
                m *= max(abs(lo), abs(hi)) ** k
        bound += abs(c) * m
    return -bound, bound


def _time_domain(timeless: bool) -> tuple[Fraction, Fraction | None]:
    """tau's domain: [0, 1], or [0, inf) when the kind's claim is for all time."""
    return (Fraction(0), None) if timeless else (Fraction(0), Fraction(1))


def _domains(prob, timeless: bool) -> list[tuple[Fraction | None, Fraction | None]]:
    box = derive_box(prob.X, prob.nvars)
    doms: list[tuple[Fraction | None, Fraction | None]] = [
        (None, None) if b is None else (b[0], b[1]) for b in box
    ]
    doms[0] = _time_domain(timeless)
    return doms


def _user_point(prob, point: tuple[float, ...]) -> tuple[float, ...] | None:
    try:
        sc = prob.scaling
        entries = [sc["time"]] + list(sc["states"])
        out = []
        for e, z in zip(entries, point):
            off, s = (_num(e["offset"]), _num(e["scale"]))
            out.append(float(off + s * Fraction(z)))
        return tuple(out)
    except (KeyError, TypeError, ValueError, OverflowError, ZeroDivisionError):
        return None


def _num(text: str) -> Fraction:
    return Fraction(float.fromhex(text)) if "x" in text else Fraction(text)


def _printable(text: str) -> str:
    """A name or unit from the file, with control characters escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def _fmt_user(prob, user) -> str:
    entries = [prob.scaling["time"]] + list(prob.scaling["states"])
    parts = []
    for e, x in zip(entries, user):
        unit = f" {_printable(e['unit'])}" if e.get("unit") else ""
        parts.append(f"{_printable(e['name'])} = {x:.6g}{unit}")
    return ", ".join(parts)


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in p) + ")"


def domain_text(timeless: bool) -> str:
    """The domain the cells must cover, in words: ``X x [0, T]`` or ``X``."""
    return "X" if timeless else "X x [0, T]"


def check_coverage(prob, timeless: bool) -> Coverage:
    """Decide exactly whether the cells' closed regions cover the box of X
    times the time interval (see the module docstring); ``timeless``: the
    kind's claim is for all time (its registry entry's ``timeless``), so tau
    ranges over [0, inf)."""
    n = prob.nvars
    doms = _domains(prob, timeless)
    where = domain_text(timeless)
    names = prob.variables
    # per cell: list of (var, dense) constraints, or None (not decided). A constraint in
    # several variables, c0 + a w with w its own non-constant part, is a constraint on a
    # derived variable w (index n + k, shared by every constraint with the same w up to a
    # factor) ranging over an enclosure of w on the box: the grid then covers a product
    # that contains every (z, w(z)), so covering it covers the box (sound; it can only
    # fail to prove, e.g. F-16-like cells u <= lo, lo <= u <= hi, u >= hi of a sat(u)).
    cells: list[list | None] = []
    skipped: list[int] = []
    derived: dict[tuple, int] = {}
    for j, c in enumerate(prob.cells):
        cons = []
        for g in c.region:
            u = _univariate(g)
            if u is None:
                key, c0, a = _affine(g)
                if key not in derived:
                    derived[key] = n + len(derived)
                    doms.append(_key_range(key, doms))
                u = (derived[key], [c0, a])
            cons.append(u)
        cells.append(cons)
    # per variable: the squarefree product of its constraints, and the pieces
    per_var: dict[int, list] = {}
    for cons in cells:
        for var, dense in cons or ():
            if var is not None and len(dense) > 1:
                per_var.setdefault(var, [])
                if all(_monic(list(dense)) != _monic(list(d)) for d in per_var[var]):
                    per_var[var].append(dense)
    var_pieces: dict[int, list[Piece]] = {}
    for var, polys in per_var.items():
        L: Dense = [Fraction(1)]
        for d in polys:
            L = _squarefree(_mul(L, _squarefree(d)))
            if len(L) - 1 > MAX_DEGREE:
                return Coverage(
                    UNDECIDED,
                    f"coverage of {where} not decided: the region constraints in "
                    f"{names[var]} have more than {MAX_DEGREE} roots in all",
                    skipped_cells=tuple(skipped),
                )
        try:
            var_pieces[var] = pieces(L, *doms[var])
        except TooBig as e:
            return Coverage(
                UNDECIDED,
                f"coverage of {where} not decided: {e}",
                skipped_cells=tuple(skipped),
            )
    order = sorted(var_pieces)
    # per cell and variable: which pieces satisfy all its constraints in that variable
    sat: list[dict[int, list[bool]] | None] = []
    for cons in cells:
        if cons is None:
            sat.append(None)
            continue
        if any(var is None and not (not d or d[0] >= 0) for var, d in cons):
            sat.append(None)  # a negative constant: the region is empty
            continue
        m: dict[int, list[bool]] = {}
        for var, d in cons:
            if var is None or len(d) <= 1:
                continue
            ds = _squarefree(d)
            ok = [nonnegative_on(d, ds, pc) for pc in var_pieces[var]]
            prev = m.get(var)
            m[var] = ok if prev is None else [a and b for a, b in zip(prev, ok)]
        sat.append(m)
    alive0 = [j for j, m in enumerate(sat) if m is not None]
    visited = 0
    choice: list[int] = []

    def search(depth: int, alive: list[int]) -> bool:
        """True iff every grid piece extending ``choice`` is covered."""
        nonlocal visited
        visited += 1
        if visited > MAX_GRID:
            raise TooBig(f"more than {MAX_GRID} grid pieces")
        if any(all(v not in sat[j] for v in order[depth:]) for j in alive):
            return True  # a live cell does not constrain the remaining variables
        if not alive:
            return False
        var = order[depth]
        for k in range(len(var_pieces[var])):
            choice.append(k)
            nxt = [j for j in alive if var not in sat[j] or sat[j][var][k]]
            if not search(depth + 1, nxt):
                return False
            choice.pop()
        return True

    total = 1
    for v in order:
        total *= len(var_pieces[v])
    try:
        covered = search(0, alive0)
    except TooBig as e:
        return Coverage(
            UNDECIDED,
            f"coverage of {where} not decided: {e}",
            skipped_cells=tuple(skipped),
        )
    why_skip = ""
    if skipped:
        which = ", ".join(f"{j} ({prob.cells[j].name!r})" for j in skipped)
        why_skip = (
            f"; cell(s) {which} have a region constraint in several variables, which the "
            "exact coverage check cannot decide, so they count as covering nothing"
        )
    if covered:
        return Coverage(
            PROVED,
            f"{where} covered by the {len(prob.cells)} cell(s): proved "
            f"(exact, {total} grid piece(s)){why_skip}",
            pieces=total,
            skipped_cells=tuple(skipped),
        )
    point = []
    for v in range(n):
        if v in var_pieces and order.index(v) < len(choice):
            point.append(var_pieces[v][choice[order.index(v)]].approx())
        else:
            lo, hi = doms[v]
            x = lo if lo is not None else (hi if hi is not None else Fraction(0))
            if lo is not None and hi is not None:
                x = lo if v == 0 else (lo + hi) / 2
            point.append(float(x))
    point_t = tuple(point)
    user = _user_point(prob, point_t)
    msg = (
        f"the cells do not cover {where} (coverage not proved): no cell's region "
        f"contains normalised ({', '.join(names)}) = {_fmt_point(point_t)}"
    )
    if user is not None:
        msg += f" (in the file's units {_fmt_user(prob, user)})"
    if derived:
        msg = (
            f"coverage of {where} not proved: the cells' constraints in several "
            "variables, decided through each one's own polynomial as a variable, leave a gap "
            f"near normalised ({', '.join(names)}) = {_fmt_point(point_t)}"
            + (f" (in the file's units {_fmt_user(prob, user)})" if user is not None else "")
        )
    return Coverage(
        UNDECIDED if (skipped or derived) else UNCOVERED,
        msg + why_skip,
        point=point_t,
        user_point=user,
        pieces=total,
        skipped_cells=tuple(skipped),
    )


class TooBig(Exception):
    """The decision would exceed one of the work limits above."""
