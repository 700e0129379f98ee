"""Exact sparse polynomials for the checker: ``dict[exponent tuple, Fraction]``.

The checker's own arithmetic, deliberately independent of ``sosvv.poly`` (the
builder's numpy kernel): a bug in one cannot hide a bug in the other.  A
polynomial is a plain dict mapping exponent tuples (one int per variable of the
file, the first being normalized time tau) to non-zero ``Fraction`` coefficients.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from fractions import Fraction

Exponent = tuple[int, ...]
Poly = dict[Exponent, Fraction]


def add_into(acc: Poly, p: Poly, scale: Fraction | int = 1) -> None:
    """``acc += scale * p`` in place, dropping coefficients that become zero."""
    for e, c in p.items():
        v = acc.get(e, 0) + scale * c
        if v:
            acc[e] = v
        else:
            acc.pop(e, None)


def add(p: Poly, q: Poly) -> Poly:
    """p + q."""
    out = dict(p)
    add_into(out, q)
    return out


def sub(p: Poly, q: Poly) -> Poly:
    """p - q."""
    out = dict(p)
    add_into(out, q, -1)
    return out


def scale(p: Poly, c: Fraction | int) -> Poly:
    """c p."""
    return {e: c * v for e, v in p.items()} if c else {}


def mul(p: Poly, q: Poly) -> Poly:
    """Product; the inner loop runs over the shorter operand."""
    if len(p) < len(q):
        p, q = q, p
    out: Poly = {}
    for eq, cq in q.items():
        for ep, cp in p.items():
            e = tuple(a + b for a, b in zip(ep, eq))
            out[e] = out.get(e, 0) + cp * cq
    return {e: c for e, c in out.items() if c}


def derivative(p: Poly, var: int) -> Poly:
    """d p / d x_var."""
    out: Poly = {}
    for e, c in p.items():
        k = e[var]
        if k:
            f = e[:var] + (k - 1,) + e[var + 1 :]
            out[f] = out.get(f, 0) + k * c
    return {e: c for e, c in out.items() if c}


def substitute_value(p: Poly, var: int, value: Fraction | int) -> Poly:
    """p with x_var := value (the exponent of x_var becomes 0)."""
    out: Poly = {}
    for e, c in p.items():
        f = e[:var] + (0,) + e[var + 1 :]
        out[f] = out.get(f, 0) + c * Fraction(value) ** e[var]
    return {e: c for e, c in out.items() if c}


def lie_derivative(v: Poly, dynamics: Sequence[Poly], time_var: int = 0) -> Poly:
    """dv/dtau + sum_i (dv/dz_i) f_i, with z_i the variable ``time_var + 1 + i``."""
    out = derivative(v, time_var)
    for i, f in enumerate(dynamics):
        add_into(out, mul(derivative(v, time_var + 1 + i), f))
    return out


def gram_form(basis: Sequence[Exponent], packed: Sequence[Fraction]) -> Poly:
    """b^T Q b for the packed upper triangle ``Q00, Q01, Q11, Q02, ...``.

    Off-diagonal entries count twice (Q is symmetric).  Products are grouped by
    monomial before any Fraction arithmetic happens, which keeps a 252 x 252
    block well under a second.
    """
    groups: dict[Exponent, list] = {}
    k = 0
    for j, bj in enumerate(basis):
        for i in range(j + 1):
            q = packed[k]
            k += 1
            if not q:
                continue
            e = tuple(a + b for a, b in zip(basis[i], bj))
            g = groups.get(e)
            if g is None:
                groups[e] = g = [[], []]
            g[0 if i == j else 1].append(q)
    out: Poly = {}
    for e, (diag, off) in groups.items():
        c = sum(diag, Fraction(0)) + 2 * sum(off, Fraction(0))
        if c:
            out[e] = c
    return out


def product_classes(basis: Sequence[Exponent]) -> dict[Exponent, list[tuple[int, int]]]:
    """Monomial alpha -> the ordered pairs (i, j) with b_i + b_j = alpha."""
    classes: dict[Exponent, list[tuple[int, int]]] = {}
    for i, bi in enumerate(basis):
        for j, bj in enumerate(basis):
            e = tuple(a + b for a, b in zip(bi, bj))
            classes.setdefault(e, []).append((i, j))
    return classes


def box_norm(p: Poly, radius: Sequence[Fraction | None]) -> Fraction | None:
    """sup over the box prod [-R_i, R_i] of |p|, bounded by sum |c| prod R_i^e_i.

    Returns None when p involves a variable whose radius is unknown.
    """
    total = Fraction(0)
    for e, c in p.items():
        term = abs(c)
        for r, k in zip(radius, e):
            if k:
                if r is None:
                    return None
                term *= r**k
        total += term
    return total


def evaluate_float(p: Poly, point: Sequence[float]) -> float:
    """p(point) in binary64 (used only by the falsification level)."""
    s = 0.0
    for e, c in p.items():
        term = to_float(c)
        for x, k in zip(point, e):
            if k:
                term *= x**k
        s += term
    return s


def evaluate_exact(p: Poly, point: Sequence[Fraction]) -> Fraction:
    """p(point), exactly."""
    s = Fraction(0)
    for e, c in p.items():
        term = c
        for x, k in zip(point, e):
            if k:
                term *= x**k
        s += term
    return s


def variables_used(p: Poly) -> set[int]:
    """The indices of the variables that occur in p."""
    return {i for e in p for i, k in enumerate(e) if k}


def constant(c: Fraction | int, nvars: int) -> Poly:
    """The constant polynomial c in ``nvars`` variables."""
    return {(0,) * nvars: Fraction(c)} if c else {}


def from_terms(terms: Iterable[tuple[Exponent, Fraction]]) -> Poly:
    """A polynomial from (exponent, coefficient) pairs, repeated exponents summed."""
    out: Poly = {}
    for e, c in terms:
        out[e] = out.get(e, 0) + c
    return {e: c for e, c in out.items() if c}


def to_float(x: Fraction | int) -> float:
    """Nearest binary64, or +-inf when |x| exceeds the float range."""
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def report_float(x: Fraction | int | None) -> float | None:
    """A finite float for reports (JSON has no infinities), else None."""
    if x is None:
        return None
    f = to_float(x)
    return f if math.isfinite(f) else None
