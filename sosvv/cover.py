"""The builder's exact check that the cells cover the normalised domain.

A builder-side copy of the checker's method (``sosvv/checker/coverage.py``;
the two share no code by design, so that a bug in one is caught by the
other): every region constraint that depends on one normalised variable is
decided exactly over ``tau in [0, 1]`` and ``z in [-1, 1]^n`` (the box X always
contains in normalised variables; X's further inequalities are ignored, which
only makes the check stricter).  Per variable the roots of all constraints are
isolated exactly (Sturm sequences over Fraction), the domain is cut into point
and open pieces, every constraint has a decided sign on every piece, and the
grid of pieces is searched for one no cell contains.  A cell with a
constraint in several variables is counted as covering nothing, as the
checker does.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

MAX_DEGREE = 100
MAX_GRID = 2_000_000
MAX_BISECTIONS = 100_000

Dense = list


class TooBig(Exception):
    """The decision would exceed one of the work limits above."""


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


def _dense(poly) -> tuple[int | None, Dense] | None:
    """(variable, dense coefficients) of an ExactPoly in <= 1 variable, else None."""
    terms = [(e, c) for e, c in zip(poly.exps, poly.coefs) if c]
    used = {i for e, _ in terms for i, k in enumerate(e) if k}
    if len(used) > 1:
        return None
    if not used:
        return None, _trim([sum((c for _, c in terms), Fraction(0))])
    (i,) = used
    out = [Fraction(0)] * (max(e[i] for e, _ in terms) + 1)
    for e, c in terms:
        out[e[i]] += Fraction(c)
    return i, _trim(out)


@dataclass
class Uncovered:
    """A grid piece no cell contains: a normalised point inside it, and why."""

    point: tuple[float, ...]
    skipped: tuple[int, ...]  # cells with a multivariate constraint (count as empty)
    derived: bool = False  # decided through multivariate constraints' own polynomials:
    # the point is near a gap of the product, not necessarily itself uncovered


def _affine_key(poly):
    """A constraint in several variables as (key, c0, a): g = c0 + a w, w = key (its own
    non-constant part with first coefficient 1, terms in exponent order)."""
    terms = sorted((tuple(e), Fraction(c)) for e, c in zip(poly.exps, poly.coefs) if c)
    c0 = sum((c for e, c in terms if not any(e)), Fraction(0))
    rest = [(e, c) for e, c in terms if any(e)]
    a = rest[0][1]
    return tuple((e, c / a) for e, c in rest), c0, a


def _key_range(key, doms):
    bound = Fraction(0)
    for e, c in key:
        m = Fraction(1)
        for i, k in enumerate(e):
            if k:
                m *= max(abs(doms[i][0]), abs(doms[i][1])) ** k
        bound += abs(c) * m
    return -bound, bound


def uncovered_point(cells_regions, nvars: int) -> Uncovered | None:
    """None if the regions (one list of ExactPoly per cell) cover
    [0, 1] x [-1, 1]^(nvars-1); else a point of a piece no region contains.
    Raises TooBig when a work limit is hit."""
    cons_of, skipped = [], []
    doms = [(Fraction(0), Fraction(1))] + [(Fraction(-1), Fraction(1))] * (nvars - 1)
    derived: dict[tuple, int] = {}  # as in the checker: a multivariate constraint
    for j, region in enumerate(cells_regions):  # constrains its own polynomial w
        cons = []
        for g in region:
            d = _dense(g)
            if d is None:
                key, c0, a = _affine_key(g)
                if key not in derived:
                    derived[key] = nvars + len(derived)
                    doms.append(_key_range(key, doms))
                d = (derived[key], [c0, a])
            cons.append(d)
        if any(v is None and d and d[0] < 0 for v, d in cons):
            cons = None  # a negative constant: an empty region
        cons_of.append(cons)
    polys: dict[int, list[Dense]] = {}
    for cons in cons_of:
        for v, d in cons or ():
            if v is not None and len(d) > 1:
                polys.setdefault(v, []).append(d)
    grid: dict[int, list[Piece]] = {}
    for v, ds in polys.items():
        L: Dense = [Fraction(1)]
        for d in ds:
            L = _squarefree(_mul(L, _squarefree(d)))
            if len(L) - 1 > MAX_DEGREE:
                raise TooBig(f"the region constraints in one variable have more than "
                             f"{MAX_DEGREE} roots in all")
        grid[v] = pieces(L, *doms[v])
    order = sorted(grid)
    sat: list[dict | None] = []
    for cons in cons_of:
        if cons is None:
            sat.append(None)
            continue
        m: dict[int, list[bool]] = {}
        for v, d in cons:
            if v is None or len(d) <= 1:
                continue
            ds = _squarefree(d)
            ok = [nonnegative_on(d, ds, pc) for pc in grid[v]]
            m[v] = ok if v not in m else [a and b for a, b in zip(m[v], ok)]
        sat.append(m)
    choice: list[int] = []
    visited = 0

    def search(depth, alive) -> bool:
        nonlocal visited
        visited += 1
        if visited > MAX_GRID:
            raise TooBig(f"more than {MAX_GRID} grid pieces")
        if any(all(v not in sat[j] for v in order[depth:]) for j in alive):
            return True
        if not alive:
            return False
        v = order[depth]
        for k in range(len(grid[v])):
            choice.append(k)
            if not search(depth + 1, [j for j in alive if v not in sat[j] or sat[j][v][k]]):
                return False
            choice.pop()
        return True

    if search(0, [j for j, m in enumerate(sat) if m is not None]):
        return None
    point = []
    for v in range(nvars):
        if v in grid and order.index(v) < len(choice):
            point.append(grid[v][choice[order.index(v)]].approx())
        else:
            point.append(0.0)
    return Uncovered(tuple(point), tuple(skipped), derived=bool(derived))
