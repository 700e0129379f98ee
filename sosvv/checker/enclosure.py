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
* the error e = F - p is evaluated in ball arithmetic (python-flint ``arb``,
  :data:`PRECISION` bits) with forward-mode derivatives: on a box B, e(B) is
  enclosed by the natural extension and by the mean-value form
  ``e(m) + sum_j de/dz_j(B) (z_j - m_j)``, where every coordinate on which
  de/dz_j(B) has a strict sign is first moved to the face where e is largest
  (for the upper bound) or smallest (for the lower bound);
* branch-and-bound: a box is done when its enclosure lies in [-eps, eps]; a
  point (box centre, or the monotone corner) where |e| > eps for certain refutes
  the enclosure; otherwise the box is bisected along its widest side (exact
  rational midpoints).  When :data:`MAX_BOXES` boxes per row and cell have not
  sufficed, the enclosure is not proved and the box where it is stuck is named.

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


def _flint():
    from flint import arb, ctx

    return arb, ctx


class _Jet:
    """A value with its gradient over the box's variables (all arb)."""

    __slots__ = ("v", "g")

    def __init__(self, v, g):
        self.v = v
        self.g = g


def _q(arb, q: Fraction):
    if q.denominator == 1:
        return arb(q.numerator)
    return arb(q.numerator) / arb(q.denominator)


def _monotone(arb, fn, x):
    if x.rad() == 0:
        return fn(x)
    return fn(x.lower()).union(fn(x.upper()))


def _eval(tree, env, arb, k, grad: bool):
    """Evaluate a parsed tree on env (var index -> _Jet)."""
    t = tree[0]
    zero = [arb(0)] * k if grad else None
    if t == "num":
        return _Jet(_q(arb, tree[1]), zero)
    if t == "var":
        return env[tree[1]]
    if t == "neg":
        a = _eval(tree[1], env, arb, k, grad)
        return _Jet(-a.v, [-x for x in a.g] if grad else None)
    if t in ("add", "sub", "mul", "div"):
        a = _eval(tree[1], env, arb, k, grad)
        b = _eval(tree[2], env, arb, k, grad)
        if t == "add":
            return _Jet(a.v + b.v, [x + y for x, y in zip(a.g, b.g)] if grad else None)
        if t == "sub":
            return _Jet(a.v - b.v, [x - y for x, y in zip(a.g, b.g)] if grad else None)
        if t == "mul":
            return _Jet(a.v * b.v, [a.v * y + b.v * x for x, y in zip(a.g, b.g)] if grad else None)
        q = a.v / b.v
        return _Jet(q, [(x - q * y) / b.v for x, y in zip(a.g, b.g)] if grad else None)
    if t == "pow":
        a = _eval(tree[1], env, arb, k, grad)
        n = tree[2]
        if n == 0:
            return _Jet(arb(1), zero)
        if n > 0:
            v = a.v**n
            d = n * a.v ** (n - 1) if grad else None
        else:
            v = 1 / a.v ** (-n)
            d = n / a.v ** (1 - n) if grad else None
        return _Jet(v, [d * x for x in a.g] if grad else None)
    if t == "fn":
        a = _eval(tree[2], env, arb, k, grad)
        name = tree[1]
        if name == "sin":
            v, d = a.v.sin(), (a.v.cos() if grad else None)
        elif name == "cos":
            v, d = a.v.cos(), (-a.v.sin() if grad else None)
        elif name == "exp":
            v = _monotone(arb, arb.exp, a.v)
            d = v
        elif name == "tanh":
            v = _monotone(arb, arb.tanh, a.v)
            d = (1 - v * v) if grad else None
        else:  # the parser admits only the functions above
            raise AssertionError(f"function {name!r}")
        return _Jet(v, [d * x for x in a.g] if grad else None)
    raise AssertionError(f"node {t!r}")


def _poly_jet(poly: dict, env, arb, k, grad: bool):
    total_v = arb(0)
    total_g = [arb(0)] * k if grad else None
    for e, c in poly.items():
        cv = _q(arb, c)
        val = cv
        factors = []
        for var, a in enumerate(e):
            if a:
                val = val * env[var].v ** a
                factors.append((var, a))
        total_v = total_v + val
        if grad:
            for var, a in factors:
                # d/dx_var of c prod x^a: c a x_var^(a-1) prod_{others}
                d = cv * a * env[var].v ** (a - 1)
                for w, b in factors:
                    if w != var:
                        d = d * env[w].v ** b
                total_g = [gv + d * gx for gv, gx in zip(total_g, env[var].g)]
    return _Jet(total_v, total_g)


def _error(tree, poly, box, used, arb, grad):
    """e = F - p on the box (dict var -> (lo, hi) Fractions; lo == hi for a point)."""
    k = len(used)
    env = {}
    for j, var in enumerate(used):
        lo, hi = box[var]
        x = _q(arb, lo) if lo == hi else _q(arb, lo).union(_q(arb, hi))
        g = [arb(1) if i == j else arb(0) for i in range(k)] if grad else None
        env[var] = _Jet(x, g)
    F = _eval(tree, env, arb, k, grad)
    P = _poly_jet(poly, env, arb, k, grad)
    return _Jet(F.v - P.v, [a - b for a, b in zip(F.g, P.g)] if grad else None)


def _point(box, used, choice):
    return {v: (choice[v],) * 2 for v in used}


def _fmt_box(box, used, names) -> str:
    return ", ".join(
        f"{names[v]} = {float(box[v][0]):.17g}" if box[v][0] == box[v][1]
        else f"{names[v]} in [{float(box[v][0]):.17g}, {float(box[v][1]):.17g}]"
        for v in used
    )


def prove_row(tree, poly: dict, eps: Fraction, box: dict, names, max_boxes: int = MAX_BOXES):
    """None if |F - p| <= eps is proved on the box, else a sentence saying where it fails."""
    arb, ctx = _flint()
    used = sorted(variables_of(tree) | {v for e in poly for v, a in enumerate(e) if a})
    old = ctx.prec
    ctx.prec = PRECISION
    try:
        return _branch_and_bound(tree, poly, eps, box, used, names, max_boxes, arb)
    finally:
        ctx.prec = old


def _branch_and_bound(tree, poly, eps, box, used, names, max_boxes, arb):
    if not used:
        e = _error(tree, poly, {}, [], arb, False).v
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
        n += 1
        if n > max_boxes:
            return (f"the enclosure |F - p| <= eps = {float(eps):.17g} could not be proved "
                    f"within {max_boxes} boxes; not proved on the box {_fmt_box(b, used, names)}")
        J = _error(tree, poly, b, used, arb, True)
        mid = {v: (b[v][0] + b[v][1]) / 2 for v in used}
        up_pt, lo_pt = dict(mid), dict(mid)
        free_up, free_lo = [], []
        for j, v in enumerate(used):
            g = J.g[j]
            if b[v][0] == b[v][1]:
                continue
            if g > 0:
                up_pt[v], lo_pt[v] = b[v][1], b[v][0]
            elif g < 0:
                up_pt[v], lo_pt[v] = b[v][0], b[v][1]
            else:
                free_up.append(j)
                free_lo.append(j)
        worst = None
        ok = True
        for pt, free, sign in ((up_pt, free_up, 1), (lo_pt, free_lo, -1)):
            ev = _error(tree, poly, _point(b, used, pt), used, arb, False).v
            if not ev.is_finite():
                ok = False
                continue
            if sign * ev > E:  # certain: the whole ball exceeds eps
                return (f"the model error exceeds eps = {float(eps):.17g}: |F - p| > eps at "
                        f"{_fmt_box(_point(b, used, pt), used, names)} (F - p = {ev})")
            mv = ev
            for j in free:
                v = used[j]
                dz = _q(arb, b[v][0]).union(_q(arb, b[v][1])) - _q(arb, pt[v])
                mv = mv + J.g[j] * dz
            encl = [x for x in (mv, J.v) if x.is_finite()]
            if not encl:
                ok = False
                continue
            good = any((sign * x) <= E for x in encl)  # certain: the bound side holds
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
    """tau in [0, 1]; each state in the interval X's and cell j's inequalities imply (or None)."""
    n = prob.nvars
    box = derive_box(tuple(prob.X) + tuple(prob.cells[j].region), n)
    out = {0: (Fraction(0), Fraction(1))}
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
            need = sorted(variables_of(tree) | {v for e in cell.dynamics[i] for v, a in enumerate(e) if a})
            unb = [names[v] for v in need if box.get(v) is None]
            if unb:
                out.append(f"{where}: the enclosure needs a bounded box, but {', '.join(unb)} "
                           "is not bounded by X's and the region's inequalities")
                continue
            if any(box[v][0] > box[v][1] for v in need):
                continue  # the cell is empty: nothing to enclose
            why = prove_row(tree, cell.dynamics[i], eps, box, names, max_boxes)
            if why is not None:
                out.append(f"{where}: {why}")
    return out
