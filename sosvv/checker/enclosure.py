"""Re-proof of the model-error enclosures of non-polynomial cells, by the checker itself.

A cell with the key ``nonpolynomial`` states: on the cell, the true field is
F (its ``expressions``) and ``|F_i - p_i| <= eps_i`` with p_i the cell's
polynomial ``dynamics``.  The cell obligations are then checked at the vertices
of W = prod [-eps_i, eps_i] (:mod:`sosvv.checker.obligations`), which proves the
claim for the field F **provided** the enclosure holds.  This module proves it,
with no help from the file beyond F, p and eps:

* the box: tau in [0, 1] (normalised time) and, per state, the interval that
  X's and the cell region's own inequalities imply (:func:`sosvv.checker.box.derive_box`);
  the cell lies inside it;
* the polynomial summands of F (its top-level sum) are first merged with p exactly, in
  rational arithmetic, so that large coefficients p reproduces cancel before any ball
  arithmetic (:func:`_cancel`); each enclosure is proved once per process (memoised on
  its exact inputs);
* the error e = F - p is evaluated in ball arithmetic (python-flint ``arb``,
  :data:`PRECISION` bits) with forward-mode first and second derivatives: on a
  box B, every coordinate on which de/dz_j(B) has a strict sign is first fixed
  at the face where e is largest (for the upper bound) or smallest (for the
  lower bound), giving a point m and a face B'; e on B' is enclosed by the
  natural extension, the mean-value form ``e(m) + grad e(B) . (z - m)`` and the
  second-order form ``e(m) + grad e(m) . (z - m) + (z - m)^T H(B) (z - m) / 2``;
* branch-and-bound: a box is done when its enclosure lies in [-eps, eps], or when
  some inequality of the cell's region is negative on all of it for certain (it holds
  no point of the cell: the enclosure is only claimed on the cell); a
  point (box centre, or the monotone corner) where |e| > eps for certain refutes
  the enclosure; otherwise the box is bisected along its widest side (exact
  rational midpoints).  When :data:`MAX_BOXES` boxes per row and cell (fewer for
  a large expression: :data:`MAX_WORK`) have not sufficed, the enclosure is not proved and the box where it is stuck is named.

Nothing here is shared with the builder's model fitting or error bounding.
"""

from __future__ import annotations

import heapq
import itertools
from fractions import Fraction

from .box import derive_box
from .expr import variables_of

PRECISION = 128
MAX_BOXES = 20000
MAX_WORK = 50_000_000  # node evaluations (times (k + 1)^2 for the derivatives) per row and cell


def _flint():
    from flint import arb, ctx

    return arb, ctx


class _Jet:
    """A value with its gradient and (order 2) Hessian over the box's variables (all arb).

    ``g`` is None at order 0, ``h`` (a dict (i, j) -> arb, i <= j) is None below order 2."""

    __slots__ = ("v", "g", "h")

    def __init__(self, v, g=None, h=None):
        self.v = v
        self.g = g
        self.h = h


def _q(arb, q: Fraction):
    if q.denominator == 1:
        return arb(q.numerator)
    return arb(q.numerator) / arb(q.denominator)


def _monotone(arb, fn, x):
    if x.rad() == 0:
        return fn(x)
    return fn(x.lower()).union(fn(x.upper()))


def _power(arb, x, n: int):
    """x^n for an integer n >= 0: exact products at the ends of the ball, joined, with 0
    added for an even n when the ball contains 0 (arb's ``**`` may give nan there)."""
    if n == 0:
        return arb(1)
    if x.rad() == 0:
        out = x
        for _ in range(n - 1):
            out = out * x
        return out
    a, b = _power(arb, x.lower(), n), _power(arb, x.upper(), n)
    out = a.union(b)
    if n % 2 == 0 and x.lower() <= 0 <= x.upper():
        out = out.union(arb(0))
    return out


def _const(arb, c, k, order):
    return _Jet(c, [arb(0)] * k if order else None,
                {(i, j): arb(0) for i in range(k) for j in range(i, k)} if order > 1 else None)


def _lin(a, b, sa, sb):
    """sa * a + sb * b for jets (sa, sb = +-1)."""
    v = a.v * sa + b.v * sb
    g = None if a.g is None else [x * sa + y * sb for x, y in zip(a.g, b.g)]
    h = None if a.h is None else {k: a.h[k] * sa + b.h[k] * sb for k in a.h}
    return _Jet(v, g, h)


def _mul(a, b):
    v = a.v * b.v
    g = None if a.g is None else [a.v * y + b.v * x for x, y in zip(a.g, b.g)]
    h = None
    if a.h is not None:
        h = {(i, j): a.h[(i, j)] * b.v + b.h[(i, j)] * a.v + a.g[i] * b.g[j] + a.g[j] * b.g[i]
             for (i, j) in a.h}
    return _Jet(v, g, h)


def _chain(a, f0, f1, f2):
    """f(a) from f(a.v) = f0, f'(a.v) = f1, f''(a.v) = f2 (f1, f2 only as needed)."""
    g = None if a.g is None else [f1 * x for x in a.g]
    h = None
    if a.h is not None:
        h = {(i, j): f1 * a.h[(i, j)] + f2 * a.g[i] * a.g[j] for (i, j) in a.h}
    return _Jet(f0, g, h)


def _eval(tree, env, arb, k, order):
    """Evaluate a parsed tree on env (var index -> _Jet) to the given derivative order."""
    t = tree[0]
    if t == "num":
        return _const(arb, _q(arb, tree[1]), k, order)
    if t == "var":
        return env[tree[1]]
    if t == "neg":
        a = _eval(tree[1], env, arb, k, order)
        return _lin(a, a, -1, 0)
    if t in ("add", "sub", "mul", "div"):
        a = _eval(tree[1], env, arb, k, order)
        b = _eval(tree[2], env, arb, k, order)
        if t == "add":
            return _lin(a, b, 1, 1)
        if t == "sub":
            return _lin(a, b, 1, -1)
        if t == "mul":
            return _mul(a, b)
        r = 1 / b.v
        return _mul(a, _chain(b, r, -r * r, 2 * r * r * r))
    if t == "pow":
        a = _eval(tree[1], env, arb, k, order)
        n = tree[2]
        if n == 0:
            return _const(arb, arb(1), k, order)
        x = a.v
        if n > 0:
            f0 = _power(arb, x, n)
            f1 = n * _power(arb, x, n - 1)
            f2 = n * (n - 1) * _power(arb, x, n - 2) if n >= 2 else arb(0)
        else:
            f0 = 1 / _power(arb, x, -n)
            f1 = n / _power(arb, x, 1 - n)
            f2 = n * (n - 1) / _power(arb, x, 2 - n)
        return _chain(a, f0, f1, f2)
    if t == "fn":
        a = _eval(tree[2], env, arb, k, order)
        name, x = tree[1], a.v
        if name == "sin":
            s_, c_ = x.sin(), x.cos()
            return _chain(a, s_, c_, -s_)
        if name == "cos":
            s_, c_ = x.sin(), x.cos()
            return _chain(a, c_, -s_, -c_)
        if name == "exp":
            e_ = _monotone(arb, arb.exp, x)
            return _chain(a, e_, e_, e_)
        if name == "tanh":
            th = _monotone(arb, arb.tanh, x)
            d1 = 1 - th * th
            return _chain(a, th, d1, -2 * th * d1)
        raise AssertionError(f"function {name!r}")  # the parser admits only the above
    raise AssertionError(f"node {t!r}")


def _poly_terms(poly: dict):
    """p as a list of small trees, one per term (summed iteratively: no deep recursion)."""
    out = []
    for e, c in poly.items():
        term = ("num", c)
        for var, a in enumerate(e):
            if a:
                f = ("var", var) if a == 1 else ("pow", ("var", var), a)
                term = ("mul", term, f)
        out.append(term)
    return out


def _error(tree, pterms, box, used, arb, order):
    """e = F - p on the box (dict var -> (lo, hi) Fractions; lo == hi for a point)."""
    k = len(used)
    env = {}
    for j, var in enumerate(used):
        lo, hi = box[var]
        x = _q(arb, lo) if lo == hi else _q(arb, lo).union(_q(arb, hi))
        g = [arb(1) if i == j else arb(0) for i in range(k)] if order else None
        h = {(i, l): arb(0) for i in range(k) for l in range(i, k)} if order > 1 else None
        env[var] = _Jet(x, g, h)
    e = _eval(tree, env, arb, k, order)
    for term in pterms:
        e = _lin(e, _eval(term, env, arb, k, order), 1, -1)
    return e


def _work(tree) -> int:
    """Number of nodes of a tree (iteratively)."""
    n, stack = 0, [tree]
    while stack:
        t = stack.pop()
        n += 1
        stack += [c for c in t[1:] if isinstance(c, tuple)]
    return n


def _point(box, used, choice):
    return {v: (choice[v],) * 2 for v in used}


def _fmt_box(box, used, names) -> str:
    return ", ".join(
        f"{names[v]} = {float(box[v][0]):.17g}" if box[v][0] == box[v][1]
        else f"{names[v]} in [{float(box[v][0]):.17g}, {float(box[v][1]):.17g}]"
        for v in used
    )


def prove_row(tree, poly: dict, eps: Fraction, box: dict, names, max_boxes: int = MAX_BOXES,
              region=()):
    """None if |F - p| <= eps is proved on the box (intersected with the cell's ``region``,
    polynomials g >= 0), else a sentence saying where it fails."""
    arb, ctx = _flint()
    used = sorted(variables_of(tree) | {v for e in poly for v, a in enumerate(e) if a}
                  | {v for g in region for e in g for v, a in enumerate(e) if a})
    # the same enclosure (one cell's row, re-checked per order and per back-off of a bound
    # run) is proved once per process: the answer is a function of exactly these inputs
    key = (tree, tuple(sorted(poly.items())), eps, tuple(sorted(box.items())),
           tuple(tuple(sorted(g.items())) for g in region), tuple(names), max_boxes)
    if key in _PROVED:
        return _PROVED[key]
    rest, poly2 = _cancel(tree, poly, len(names))
    old = ctx.prec
    ctx.prec = PRECISION
    try:
        out = _branch_and_bound(rest, poly2, eps, box, used, names, max_boxes, arb, region)
    finally:
        ctx.prec = old
    if len(_PROVED) < 4096:
        _PROVED[key] = out
    return out


_PROVED: dict = {}
_MAX_POLY = 20_000  # terms of an intermediate product in _poly_of


def _poly_of(tree, n: int):
    """The tree as an exact polynomial (dict exponent -> Fraction), or None when it holds a
    function, a negative power or a division by a non-constant."""
    t = tree[0]
    if t == "num":
        return {(0,) * n: tree[1]} if tree[1] else {}
    if t == "var":
        e = [0] * n
        e[tree[1]] = 1
        return {tuple(e): Fraction(1)}
    if t == "neg":
        a = _poly_of(tree[1], n)
        return None if a is None else {k: -v for k, v in a.items()}
    if t in ("add", "sub", "mul", "div"):
        a = _poly_of(tree[1], n)
        b = None if a is None else _poly_of(tree[2], n)
        if b is None:
            return None
        if t in ("add", "sub"):
            out = dict(a)
            for k, v in b.items():
                out[k] = out.get(k, Fraction(0)) + (v if t == "add" else -v)
            return {k: v for k, v in out.items() if v}
        if t == "div":
            if set(b) - {(0,) * n} or not b:
                return None
            c = b[(0,) * n]
            return {k: v / c for k, v in a.items()}
        return _pmul(a, b)
    if t == "pow" and tree[2] >= 0:
        a = _poly_of(tree[1], n)
        if a is None:
            return None
        out = {(0,) * n: Fraction(1)}
        for _ in range(tree[2]):
            out = _pmul(out, a)
            if out is None:
                return None
        return out
    return None


def _pmul(a, b):
    if len(a) * len(b) > _MAX_POLY:
        return None
    out = {}
    for ka, va in a.items():
        for kb, vb in b.items():
            k = tuple(x + y for x, y in zip(ka, kb))
            out[k] = out.get(k, Fraction(0)) + va * vb
    return {k: v for k, v in out.items() if v}


def _cancel(tree, poly: dict, n: int):
    """(rest, q) with F - p = rest - q exactly: the polynomial summands of F (top-level sum)
    are merged with p exactly (q = p - those summands), so that large coefficients of F that
    p reproduces cancel before any ball arithmetic (no dependency blow-up)."""
    terms, stack = [], [(1, tree)]
    while stack:
        sg, t = stack.pop()
        if t[0] == "add":
            stack += [(sg, t[1]), (sg, t[2])]
        elif t[0] == "sub":
            stack += [(sg, t[1]), (-sg, t[2])]
        elif t[0] == "neg":
            stack.append((-sg, t[1]))
        else:
            terms.append((sg, t))
    q = dict(poly)
    rest = None
    for sg, t in terms:
        pt = _poly_of(t, n)
        if pt is None:
            node = t if sg > 0 else ("neg", t)
            rest = node if rest is None else ("add", rest, node)
            continue
        for k, v in pt.items():
            q[k] = q.get(k, Fraction(0)) - sg * v
    q = {k: v for k, v in q.items() if v}
    return (rest if rest is not None else ("num", Fraction(0))), q


def _outside(gterms, b, used, arb) -> bool:
    """True when some region inequality g >= 0 is violated on the whole box b, for certain
    (natural ball extension): b then holds no point of the cell."""
    env = {}
    for v in used:
        lo, hi = b[v]
        env[v] = _Jet(_q(arb, lo) if lo == hi else _q(arb, lo).union(_q(arb, hi)))
    for terms in gterms:
        val = arb(0)
        for term in terms:
            val = val + _eval(term, env, arb, len(used), 0).v
        if val < 0:
            return True
    return False


def _in_region(region, pt) -> bool:
    """The point (var -> Fraction) satisfies every region inequality, exactly."""
    for g in region:
        val = Fraction(0)
        for e, c in g.items():
            term = c
            for var, a in enumerate(e):
                if a:
                    term *= pt.get(var, Fraction(0)) ** a
            val += term
        if val < 0:
            return False
    return True


def _branch_and_bound(tree, poly, eps, box, used, names, max_boxes, arb, region=()):
    ptree = _poly_terms(poly)
    gterms = [_poly_terms(g) for g in region]
    # a work budget as well as a box budget, so that a huge expression cannot stall the checker
    cost = (_work(tree) + sum(_work(x) for x in ptree)) * (len(used) + 1) ** 2
    max_boxes = max(1, min(max_boxes, MAX_WORK // max(cost, 1)))
    if not used:
        e = _error(tree, ptree, {}, [], arb, 0).v
        if (e - _q(arb, eps)) <= 0 and (e + _q(arb, eps)) >= 0:
            return None
        return f"|F - p| = {e} is not shown to be <= eps {float(eps):.17g}"
    E = _q(arb, eps)
    start = {v: box[v] for v in used}
    width0 = {v: (box[v][1] - box[v][0]) or Fraction(1) for v in used}
    heap = [(0.0, 0, start)]
    tick = itertools.count(1)
    n = 0
    while heap:
        _, _, b = heapq.heappop(heap)
        if gterms and _outside(gterms, b, used, arb):
            continue  # no point of the cell here
        n += 1
        if n > max_boxes:
            return (f"the enclosure |F - p| <= eps = {float(eps):.17g} could not be proved "
                    f"within {max_boxes} boxes; not proved on the box {_fmt_box(b, used, names)}")
        J = _error(tree, ptree, b, used, arb, 2)
        mid = {v: (b[v][0] + b[v][1]) / 2 for v in used}
        up_pt, lo_pt = dict(mid), dict(mid)
        for j, v in enumerate(used):
            g = J.g[j]
            if b[v][0] == b[v][1]:
                continue
            if g > 0:
                up_pt[v], lo_pt[v] = b[v][1], b[v][0]
            elif g < 0:
                up_pt[v], lo_pt[v] = b[v][0], b[v][1]
        worst = None
        ok = True
        for pt, sign in ((up_pt, 1), (lo_pt, -1)):
            # the sub-box where the extreme lies: monotone coordinates fixed at their face
            sub = {v: (pt[v], pt[v]) if pt[v] in b[v] and pt[v] != mid[v] else b[v] for v in used}
            P0 = _error(tree, ptree, _point(b, used, pt), used, arb, 1)
            ev = P0.v
            if not ev.is_finite():
                ok = False
                continue
            if sign * ev > E and _in_region(region, pt):  # certain, at a point of the cell
                return (f"the model error exceeds eps = {float(eps):.17g}: |F - p| > eps at "
                        f"{_fmt_box(_point(b, used, pt), used, names)} (F - p = {ev})")
            d = [_q(arb, sub[v][0]).union(_q(arb, sub[v][1])) - _q(arb, pt[v]) for v in used]
            # mean-value form about pt, and the second-order form with the Hessian on the box
            mv, tay = ev, ev
            for j in range(len(used)):
                mv = mv + J.g[j] * d[j]
                tay = tay + P0.g[j] * d[j]
            for (i, l), hil in J.h.items():
                tay = tay + (hil * d[i] * d[l] if i != l else hil * _power(arb, d[i], 2) / 2)
            encl = [x for x in (mv, tay, J.v) if x.is_finite()]
            if not encl:
                ok = False
                continue
            good = any((sign * x) <= E for x in encl)  # certain: this side of the bound holds
            if not good:
                ok = False
                excess = min(float((sign * x).upper().mid()) for x in encl) - float(eps)
                worst = excess if worst is None else max(worst, excess)
        if ok:
            continue
        # bisect the relatively widest side
        v = max(used, key=lambda u: (b[u][1] - b[u][0]) / width0[u])
        lo, hi = b[v]
        if lo == hi:
            return (f"the enclosure |F - p| <= eps = {float(eps):.17g} is not provable at the "
                    f"point {_fmt_box(b, used, names)}")
        m = (lo + hi) / 2
        pri = -(worst if worst is not None else float("inf"))
        for half in ((lo, m), (m, hi)):
            nb = dict(b)
            nb[v] = half
            heapq.heappush(heap, (pri, next(tick), nb))
    return None


def cell_box(prob, j: int) -> dict:
    """tau in [0, 1] (narrowed by the region's own inequalities in tau, if any); each state in
    the interval X's and cell j's inequalities imply (or None)."""
    n = prob.nvars
    box = derive_box(tuple(prob.X) + tuple(prob.cells[j].region), n)
    t0, t1 = Fraction(0), Fraction(1)
    if box[0] is not None:
        t0, t1 = max(t0, box[0][0]), min(t1, box[0][1])
    out = {0: (t0, t1)}
    for i in range(1, n):
        out[i] = box[i]
    return out


def enclosure_problems(cert, max_boxes: int = MAX_BOXES) -> list[str]:
    """One sentence per (cell, row) whose enclosure is not proved (empty: all proved)."""
    prob = cert.problem
    out = []
    names = prob.variables
    for j, cell in enumerate(prob.cells):
        if cell.model_eps is None:
            continue
        box = cell_box(prob, j)
        for i, (tree, eps) in enumerate(zip(cell.model_trees, cell.model_eps)):
            if tree is None:
                continue  # the row is its polynomial: F = p exactly, |F - p| = 0 <= eps
            where = f"cell {j} ({cell.name}) row {i + 1} ({names[i + 1]}')"
            need = sorted(variables_of(tree) | {v for e in cell.dynamics[i] for v, a in enumerate(e) if a}
                          | {v for g in cell.region for e in g for v, a in enumerate(e) if a})
            unb = [names[v] for v in need if box.get(v) is None]
            if unb:
                out.append(f"{where}: the enclosure needs a bounded box, but {', '.join(unb)} "
                           "is not bounded by X's and the region's inequalities")
                continue
            if any(box[v][0] > box[v][1] for v in need):
                continue  # the cell is empty: nothing to enclose
            why = prove_row(tree, cell.dynamics[i], eps, box, names, max_boxes,
                            region=cell.region)
            if why is not None:
                out.append(f"{where}: {why}")
    return out
