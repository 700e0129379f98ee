"""Non-polynomial dynamics: polynomial models with rigorous model-error bounds.

A dynamics row may use, besides polynomials, the functions of
:data:`FUNCTIONS` (``sin, cos, exp, tanh``), integer powers and division by an
expression (which must stay away from zero on the cell: the error bound below
is infinite otherwise and the problem is refused).  On each cell, each such row
``F_i`` (normalised: ``dz_i/dtau = F_i(tau, z)``) is replaced by

* ``p_i``: a least-squares fit of total degree ``degree`` on a Chebyshev grid
  of the cell's box (in the variables ``F_i`` involves), coefficients rounded
  to binary64, and
* ``eps_i``: a rigorous upper bound of ``sup |F_i - p_i|`` over the cell's box,
  from interval (arb ball) arithmetic and branch-and-bound over the box, never
  from sampling: each sub-box is bounded by the centred form
  ``e(m) + sum_j de/dz_j(B) [-r_j, r_j]`` (the natural interval extension when
  tighter), boxes are bisected until the worst upper bound is within
  :data:`REL_TOL` of the largest value seen, and ``eps_i`` is that upper bound
  times ``1 + SLACK`` rounded up to a binary64 number (the slack lets the
  checker's own, independent re-proof finish in few boxes).

Then every trajectory of the real system satisfies ``z' = p(z) + w`` with
``|w_i| <= eps_i`` on the cell, and the SOS relaxation imposes the Liouville
inequality at the 2^m vertices of that box of w (m = rows with eps_i > 0,
:func:`vertices`); the certificate file carries ``p``, ``eps`` and the
normalised expression ``F`` in the small grammar of
``docs/certificate-format.md`` (:func:`to_text`), and the checker re-proves
``|F - p| <= eps`` itself.
"""

from __future__ import annotations

import heapq
import itertools
import math
from fractions import Fraction

import numpy as np
import sympy as sp

from .errors import ModelError, NotPolynomialError

FUNCTIONS = {"sin": sp.sin, "cos": sp.cos, "exp": sp.exp, "tanh": sp.tanh}
"""Function names a problem file may use (the allowed-function table of problemfile.py)."""

SAT = sp.Function("sat")
"""``sat(u, lo, hi)``: u clipped to [lo, hi] (u a polynomial, lo < hi numbers); turned into
cells by :func:`split_saturations`, so it never reaches a model or a certificate."""

FILE_FUNCTIONS = {**FUNCTIONS, "sat": SAT}
"""The allowed-function table of problem files (problemfile.py)."""

DEFAULT_DEGREE = 3
AUTO_FACTOR = 1.25
"""``degree = "auto"``: the lowest degree whose eps is within this factor of the best."""
REL_TOL = 1.0 / 256
SLACK = 1.0 / 128
MAX_BOXES = 4000
MAX_GRID = 20000


def is_polynomial(expr, symbols) -> bool:
    """``expr`` is a polynomial in ``symbols``."""
    expr = sp.sympify(expr)
    try:
        if not symbols:
            return bool(expr.is_Rational)
        dom = sp.Poly(expr, *symbols).domain
        return bool(dom.is_QQ or dom.is_ZZ)  # sin(1) or pi in a coefficient: not polynomial
    except sp.PolynomialError:
        return False


def check_supported(expr, what: str) -> None:
    """Refuse anything outside the whitelist (non-integer powers, other functions...)."""
    for node in sp.preorder_traversal(sp.sympify(expr)):
        if isinstance(node, (sp.Add, sp.Mul, sp.Symbol, sp.Rational, sp.Float)):
            continue
        if node is sp.E:
            continue
        if isinstance(node, sp.Pow):
            if not (node.exp.is_Integer):
                raise NotPolynomialError(f"{what}: {node} is not a polynomial, and only integer "
                                         "powers are supported")
            continue
        if isinstance(node, tuple(FUNCTIONS.values())):
            continue
        raise NotPolynomialError(f"{what}: {node} is not a polynomial and not supported "
                                 f"(allowed: polynomials, {', '.join(FUNCTIONS)}, division, "
                                 "integer powers)")


# ------------------------------------------------------------------ text form
def _balanced(parts: list, op: str) -> str:
    """Join with op, grouped in halves so that a long sum parses to a shallow tree."""
    if len(parts) <= 8:
        return "(" + op.join(parts) + ")"
    h = len(parts) // 2
    return "(" + _balanced(parts[:h], op) + op + _balanced(parts[h:], op) + ")"


def to_text(expr) -> str:
    """The expression in the certificate grammar, fully parenthesised."""
    e = sp.sympify(expr)
    if e is sp.E:
        return "exp(1)"
    if isinstance(e, sp.Float):
        e = sp.Rational(e)
    if e.is_Integer:
        return str(int(e)) if e >= 0 else f"(-{-int(e)})"
    if e.is_Rational:
        s = f"{abs(int(e.p))}/{int(e.q)}"
        return f"({s})" if e > 0 else f"(-{s})"
    if e.is_Symbol:
        return str(e)
    if isinstance(e, sp.Add):
        return _balanced([to_text(a) for a in e.args], " + ")
    if isinstance(e, sp.Mul):
        return _balanced([to_text(a) for a in e.args], "*")
    if isinstance(e, sp.Pow):
        n = int(e.exp)
        if n >= 0:
            return f"({to_text(e.base)}^{n})"
        return f"(1/({to_text(e.base)}^{-n}))"
    for name, fn in FUNCTIONS.items():
        if isinstance(e, fn):
            return f"{name}({to_text(e.args[0])})"
    raise ModelError(f"cannot write {e} in the certificate expression grammar")


# ------------------------------------------------------------ ball arithmetic
def _arb():
    from flint import arb

    return arb


def _arb_of(q: Fraction):
    arb = _arb()
    return arb(q.numerator) / arb(q.denominator) if q.denominator != 1 else arb(q.numerator)


def _monotone(fn):
    arb = _arb()

    def f(x):
        if x.rad() == 0:
            return fn(x)
        return fn(x.lower()).union(fn(x.upper()))

    return f


def _ipow(x, n: int):
    """x^n (n >= 0) of a ball, tight: endpoints, and 0 for an even power of a ball around 0.
    (arb's own ``**`` goes through real powers and can return nan for balls around 0.)"""
    arb = _arb()
    if n == 0:
        return arb(1)
    if x.rad() == 0:
        r = arb(1)
        for _ in range(n):
            r = r * x
        return r
    lo, hi = x.lower(), x.upper()
    out = _ipow(lo, n).union(_ipow(hi, n))
    if n % 2 == 0 and lo <= 0 and hi >= 0:
        out = out.union(arb(0))
    return out


def _compile(expr, index: dict):
    """A closure env -> arb for a whitelisted sympy expression (env: list of arb)."""
    arb = _arb()
    e = expr
    if e is sp.E:
        return lambda env: arb(1).exp()
    if e.is_Number:
        q = Fraction(int(sp.Rational(e).p), int(sp.Rational(e).q))
        c = _arb_of(q)
        return lambda env: c
    if e.is_Symbol:
        k = index[e]
        return lambda env: env[k]
    args = [_compile(a, index) for a in e.args]
    if isinstance(e, sp.Add):
        def add(env):
            s = args[0](env)
            for a in args[1:]:
                s = s + a(env)
            return s
        return add
    if isinstance(e, sp.Mul):
        def mul(env):
            s = args[0](env)
            for a in args[1:]:
                s = s * a(env)
            return s
        return mul
    if isinstance(e, sp.Pow):
        n = int(e.exp)
        b = args[0]
        if n >= 0:
            return lambda env: _ipow(b(env), n)
        return lambda env: 1 / _ipow(b(env), -n)
    fns = {sp.sin: arb.sin, sp.cos: arb.cos, sp.exp: _monotone(arb.exp),
           sp.tanh: _monotone(arb.tanh)}
    for cls, fn in fns.items():
        if isinstance(e, cls):
            a0 = args[0]
            return lambda env: fn(a0(env))
    raise ModelError(f"cannot evaluate {e} in interval arithmetic")


def _upper_fraction(x) -> Fraction | None:
    """An exact rational >= every point of the arb ball x (None if not finite)."""
    if not x.is_finite():
        return None
    m, e = x.upper().mid().man_exp()
    return Fraction(int(m)) * (Fraction(2) ** int(e))


def float_up(q: Fraction) -> float:
    """The smallest float >= q."""
    f = float(q)
    if Fraction(f) < q:
        f = math.nextafter(f, math.inf)
    return f


# --------------------------------------------------------------------- fitting
def _fit(F, used, box, degree, region=()):
    """Least-squares fit on a Chebyshev grid in local coordinates; float coefficients in z.

    With ``region`` (expressions g >= 0 over ``used``), only the grid points in the region
    are fitted (the grid is made denser, up to :data:`MAX_GRID` points, until at least
    four points per coefficient lie in it): the model must be good on the cell only."""
    f = sp.lambdify(used, F, modules="numpy")
    gs = [sp.lambdify(used, g, modules="numpy") for g in region]
    k = len(used)
    exps = [a for a in itertools.product(range(degree + 1), repeat=k) if sum(a) <= degree]
    lo = np.array([float(box[s][0]) for s in used])
    hi = np.array([float(box[s][1]) for s in used])
    c, r = (lo + hi) / 2, (hi - lo) / 2
    m = max(2 * (degree + 1), 4)
    while True:
        mm = m
        while mm ** k > MAX_GRID and mm > degree + 1:
            mm -= 1
        nodes = np.cos(np.pi * (np.arange(mm) + 0.5) / mm)
        grid = np.array(list(itertools.product(nodes, repeat=k)))  # local u in [-1, 1]
        z = c + r * grid
        keep = np.ones(len(z), dtype=bool)
        for g in gs:
            keep &= np.broadcast_to(np.asarray(g(*z.T), dtype=float), (len(z),)) >= 0
        if keep.sum() >= 4 * len(exps) or mm < m or (mm + 2) ** k > MAX_GRID or not gs:
            break
        m = mm + 2
    if keep.sum() < len(exps):
        keep[:] = True  # a sliver of a cell: fit on the whole grid (eps is rigorous anyway)
    grid, z = grid[keep], z[keep]
    with np.errstate(all="ignore"):
        vals = np.broadcast_to(np.asarray(f(*z.T), dtype=float), (len(z),))
    if not np.all(np.isfinite(vals)):
        exc = ModelError("not finite on the cell's box")
        bad = z[~np.isfinite(vals)][0]
        exc.where = {s: (float(v), float(v)) for s, v in zip(used, bad)}  # for the message
        raise exc
    A = np.array([[np.prod(u ** np.array(a)) for a in exps] for u in grid])
    coef, *_ = np.linalg.lstsq(A, vals, rcond=None)
    # expand sum coef_a prod ((z - c)/r)^a exactly, then round each z-coefficient to binary64
    zs = sp.symbols(f"w0:{k}")
    poly = 0
    for a, ca in zip(exps, coef):
        term = sp.Rational(float(ca))
        for zi, ai, ci, ri in zip(zs, a, c, r):
            term *= ((zi - sp.Rational(float(ci))) / sp.Rational(float(ri))) ** ai
        poly += term
    P = sp.Poly(sp.expand(poly), *zs)
    out = {}
    big = max((abs(float(cf)) for _, cf in P.terms()), default=0.0)
    for mono, cf in P.terms():
        val = float(cf)
        if abs(val) > 1e-13 * big:  # solver noise; eps is computed for the p kept
            out[tuple(int(t) for t in mono)] = Fraction(val)
    return out


def _poly_expr(terms: dict, used):
    return sp.Add(*[sp.Rational(c.numerator, c.denominator) * sp.Mul(*[s**a for s, a in zip(used, mono)])
                    for mono, c in terms.items()])


# ----------------------------------------------------------- error bounding
def error_bound(F, p_expr, used, box, *, rel_tol=REL_TOL, max_boxes=MAX_BOXES, region=()):
    """(upper, lower): rigorous sup bound of |F - p| on the box (and the cell's ``region``,
    expressions g >= 0 over ``used``), and a value attained.

    Branch-and-bound with the centred form; a sub-box on which some region inequality is
    negative for certain (ball arithmetic) holds no point of the cell and is dropped.
    Raises ModelError if some box stays unbounded (e.g. a denominator that vanishes) when
    the budget runs out.
    """
    arb = _arb()
    e = sp.sympify(F) - p_expr
    index = {s: i for i, s in enumerate(used)}
    ev = _compile(e, index)
    regs = [_compile(sp.sympify(g), index) for g in region]
    reg_f = [sp.lambdify(used, g, modules="math") for g in region]

    def outside(b):
        env = [arb(lo).union(arb(hi)) for lo, hi in b]
        return any(g(env) < 0 for g in regs)

    def inside_point(b):
        mid = [(lo + hi) / 2 for lo, hi in b]
        return all(g(*mid) >= 0 for g in reg_f)
    d1 = [sp.diff(e, s) for s in used]
    grads = [_compile(g, index) for g in d1]
    hess = {(i, j): _compile(sp.diff(d1[i], used[j]), index)
            for i in range(len(used)) for j in range(i, len(used))}

    def bound(b):
        env = [arb(lo).union(arb(hi)) for lo, hi in b]
        mid = [arb((lo + hi) / 2) for lo, hi in b]
        d = [x - m for x, m in zip(env, mid)]
        nat = ev(env)
        em = ev(mid)
        # first-order (mean-value) form and second-order Taylor form about the midpoint
        cen = em
        for g, di in zip(grads, d):
            cen = cen + g(env) * di
        tay = em
        for g, di in zip(grads, d):
            tay = tay + g(mid) * di
        for (i, j), h in hess.items():
            hij = h(env)
            tay = tay + (hij * d[i] * d[j] if i != j else hij * _ipow(d[i], 2) / 2)
        ups = [u for u in (_upper_fraction(abs(nat)), _upper_fraction(abs(cen)),
                           _upper_fraction(abs(tay))) if u is not None]
        low = Fraction(0)
        if em.is_finite() and (not regs or inside_point(b)):
            m, ex = abs(em).lower().mid().man_exp()
            low = max(Fraction(0), Fraction(int(m)) * Fraction(2) ** int(ex))
        return (min(ups) if ups else None), low

    start = [(float(box[s][0]), float(box[s][1])) for s in used]
    widths = [max(hi - lo, 1e-300) for lo, hi in start]
    ub, best = bound(start)
    heap = [(-(ub if ub is not None else math.inf), 0, start)]
    count = itertools.count(1)
    n = 1
    if regs and outside(start):
        heap = []
    while heap:
        negu, _, b = heap[0]
        u = -negu
        if u != math.inf and u <= best * (1 + rel_tol) + 1e-300:
            break
        if n >= max_boxes:
            break
        heapq.heappop(heap)
        j = max(range(len(b)), key=lambda i: (b[i][1] - b[i][0]) / widths[i])
        lo, hi = b[j]
        midv = (lo + hi) / 2
        if not lo < midv < hi:
            heapq.heappush(heap, (negu, next(count), b))
            break
        for half in ((lo, midv), (midv, hi)):
            nb = list(b)
            nb[j] = half
            if regs and outside(nb):
                continue  # no point of the cell in this box
            ubh, lowh = bound(nb)
            best = max(best, lowh)
            n += 1
            heapq.heappush(heap, (-(float(ubh) if ubh is not None else math.inf), next(count), nb))
    if not heap:  # every box dropped: the cell is empty
        return Fraction(0), Fraction(0)
    top = -heap[0][0]
    if top == math.inf:
        bad = heap[0][2]
        exc = ModelError(f"cannot bound the expression on the box {bad} (division by zero or "
                         f"overflow there?)")
        exc.where = {s: (float(lo), float(hi)) for s, (lo, hi) in zip(used, bad)}
        raise exc
    worst = max(Fraction(-x[0]) for x in heap)
    return worst, best


def cell_box(region, nvars: int) -> dict:
    """The box of a cell in normalised (tau, z): tau in [0, 1], z in [-1, 1], narrowed by the
    region's univariate inequalities: linear ``a z_i + b >= 0`` (exact), and quadratic with a
    negative leading coefficient (between the roots, widened by 1e-9 relative, so the box
    contains the checker's own outward-rounded box of the same inequality)."""
    box = {0: (Fraction(0), Fraction(1))}
    for i in range(1, nvars):
        box[i] = (Fraction(-1), Fraction(1))
    for g in region:
        used = {i for e in g.exps for i, k in enumerate(e) if k}
        if len(used) != 1:
            continue
        (i,) = used
        if i == 0:
            continue  # tau stays [0, 1]: the checker narrows it only by two-sided inequalities
        coeffs = {}
        for e, c in zip(g.exps, g.coefs):
            coeffs[e[i]] = coeffs.get(e[i], Fraction(0)) + c
        deg = max(coeffs)
        lo, hi = box[i]
        if deg == 1:
            a, b = coeffs[1], coeffs.get(0, Fraction(0))
            if a > 0:
                lo = max(lo, -b / a)
            elif a < 0:
                hi = min(hi, -b / a)
        elif deg == 2 and coeffs[2] < 0:
            c2, c1, c0 = (float(coeffs.get(k, 0)) for k in (2, 1, 0))
            disc = c1 * c1 - 4 * c2 * c0
            if disc >= 0:
                r = sorted(((-c1 + s * math.sqrt(disc)) / (2 * c2)) for s in (-1, 1))
                lo = max(lo, Fraction(r[0] - 1e-9 * (1 + abs(r[0]))))
                hi = min(hi, Fraction(r[1] + 1e-9 * (1 + abs(r[1]))))
        if lo > hi:
            lo = hi = (lo + hi) / 2  # empty cell: any enclosure holds on it
        box[i] = (lo, hi)
    return box


def region_exprs(region, allv) -> list:
    """A cell's region inequalities (ExactPoly over allv) as sympy expressions."""
    out = []
    for g in region:
        out.append(sp.Add(*[sp.Rational(c.numerator, c.denominator)
                            * sp.Mul(*[v**a for v, a in zip(allv, e)])
                            for e, c in zip(g.exps, g.coefs)]))
    return out


def model_row(F, allv, box: dict, degree, what: str, region=(), auto: bool = False,
              slack=None):
    """(p terms over allv as {exps: Fraction}, eps Fraction (a binary64 value), text of F,
    the degree used).

    ``region``: the cell's inequalities g >= 0 (sympy, over allv); the fit uses only grid
    points in the region and the error bound drops sub-boxes outside it, so eps bounds
    |F - p| on the cell (inside its box). ``auto``: try every degree 0..``degree`` and keep
    the lowest whose eps is within :data:`AUTO_FACTOR` of the smallest (raising the degree
    further does not shrink eps enough to pay for the higher-degree dynamics). ``slack``:
    eps is the rigorous bound times 1 + slack (default :data:`SLACK`); a larger slack lets
    the checker's re-proof finish in fewer boxes, for a slightly larger eps."""
    F = sp.sympify(F)
    F = F.xreplace({f: sp.Rational(f) for f in F.atoms(sp.Float)})
    check_supported(F, what)
    # expanded: products of sums become sums of monomials times functions, so the ball
    # extensions of F - p see the cancellation between F's and p's coefficients
    F = sp.expand(F)
    if not isinstance(degree, int) or isinstance(degree, bool) or degree < 0:
        raise ModelError(f"{what}: model degree must be an integer >= 0, got {degree!r}")
    region = [sp.sympify(g) for g in region]
    rvars = set().union(*[g.free_symbols for g in region]) if region else set()
    used = [s for s in allv if s in F.free_symbols or s in rvars]
    sbox = {s: box[allv.index(s)] for s in used}
    if not used:
        raise NotPolynomialError(f"{what}: {F} is a constant but not a rational number; "
                                 "write its value as a number")
    tried = []
    for d in (range(degree + 1) if auto else [degree]):
        try:
            try:  # a fit on the whole box (smooth F: also good near the cell's edges) ...
                terms = _fit(F, used, sbox, d)
            except ModelError:
                if not region:
                    raise
                terms = _fit(F, used, sbox, d, region)  # ... or where F is finite: the cell
            p_expr = _poly_expr(terms, used)
            upper, _ = error_bound(F, p_expr, used, sbox, region=region)
        except ModelError as exc:
            err = NotPolynomialError(f"{what}: {F} is not a polynomial, and its model error "
                                     f"cannot be bounded on the cell: {exc}")
            err.where = getattr(exc, "where", None)  # normalised variable -> (lo, hi) of a bad box
            raise err from None
        tried.append((d, terms, upper))
    best = min(u for _, _, u in tried)
    d, terms, upper = next(t for t in tried if t[2] <= best * Fraction(AUTO_FACTOR))
    eps = Fraction(float_up(upper * (1 + Fraction(SLACK if slack is None else slack))))
    full = {}
    for mono, c in terms.items():
        e = [0] * len(allv)
        for s, a in zip(used, mono):
            e[allv.index(s)] = a
        full[tuple(e)] = c
    return full, eps, to_text(F), d


def vertices(eps) -> list:
    """Sign vectors of the box W = prod [-eps_i, eps_i]: +-1 where eps_i > 0, 0 elsewhere.
    ``[None]`` when every eps_i is 0 (a plain polynomial cell)."""
    if eps is None or not any(e > 0 for e in eps):
        return [None]
    choices = [(-1, 1) if e > 0 else (0,) for e in eps]
    return [tuple(v) for v in itertools.product(*choices)]


def vertex_label(v) -> str:
    """A vertex of the model-error box W as signs: ``+-0``."""
    return "".join("+" if s > 0 else "-" if s < 0 else "0" for s in v)


# ------------------------------------------------------------------ saturation
def _sat_atoms(expr):
    return [a for a in sp.sympify(expr).atoms(sp.Function) if a.func == SAT]


def split_saturations(cells, symbols, time, bounds, name: str):
    """Replace every cell whose dynamics use ``sat(u, lo, hi)`` by up to three cells:
    ``u <= lo`` (sat = lo), ``lo <= u <= hi`` (sat = u) and ``u >= hi`` (sat = hi), with the
    region inequalities ``lo - u >= 0``, ``u - lo >= 0, hi - u >= 0``, ``u - hi >= 0``.
    A piece that ball arithmetic shows to be empty on X's bounding box is dropped (sound:
    no point of X lies in it). Nested saturations are split innermost first."""
    from .model import Cell  # a late import: model imports this module

    allowed = set(symbols) | {time}
    out = []
    work = list(cells)
    count = 0
    while work:
        c = work.pop(0)
        sats = [a for f in c.dynamics for a in _sat_atoms(f)]
        sats = [a for a in sats if not any(_sat_atoms(x) for x in a.args)]
        if not sats:
            out.append(c)
            continue
        count += 1
        if count > 64:
            raise ModelError(f"{name}: more than 64 saturations to split into cells")
        s = sats[0]
        if len(s.args) != 3:
            raise ModelError(f"{name}: sat takes 3 arguments (u, lo, hi), got {s}")
        u, lo, hi = s.args
        if not (lo.is_number and hi.is_number and lo.is_real and hi.is_real and lo < hi):
            raise ModelError(f"{name}: in {s}, lo and hi must be numbers with lo < hi")
        if not (u.free_symbols <= allowed and is_polynomial(u, list(allowed))):
            raise ModelError(f"{name}: in {s}, the saturated expression must be a polynomial "
                             "in the states and time (its pieces become cell regions)")
        lo, hi = sp.Rational(lo), sp.Rational(hi)
        rng = _range(u, symbols, time, bounds)
        pieces = [("low", lo, [lo - u], rng is None or rng[0] <= lo),
                  ("linear", u, [u - lo, hi - u], rng is None or (rng[0] <= hi and rng[1] >= lo)),
                  ("high", hi, [u - hi], rng is None or rng[1] >= hi)]
        for label, val, reg, keep in pieces:
            if not keep:
                continue
            dyn = [sp.sympify(f).xreplace({s: val}) for f in c.dynamics]
            work.append(Cell(dynamics=dyn, region=list(c.region) + reg,
                             name=f"{c.name or 'cell'} {s.args[0]} {label}"))
    return out


def _range(u, symbols, time, bounds):
    """An enclosure (lo, hi) of u over X's bounding box (t unbounded: None), as Fractions."""
    if time in sp.sympify(u).free_symbols:
        return None
    used = [s for s in symbols if s in u.free_symbols]
    arb = _arb()
    f = _compile(sp.sympify(u).xreplace({x: sp.Rational(x) for x in u.atoms(sp.Float)}),
                 {s: i for i, s in enumerate(used)})
    env = [arb(float(bounds[s][0])).union(arb(float(bounds[s][1]))) for s in used]
    val = f(env)
    if not val.is_finite():
        return None
    lo = -_upper_fraction(-val)
    hi = _upper_fraction(val)
    return lo, hi