"""The box a set's own inequalities imply, in exact rationals.

Residuals are charged as ``sup |r|`` over a box, and that box must follow from
the set's inequalities g >= 0 themselves (a box merely *assumed* would silently
certify a different set).  Recognised shapes, each a sufficient condition:

* univariate linear ``a z + b >= 0``: a one-sided bound ``z >= -b/a`` or ``z <= -b/a``;
* univariate quadratic with negative leading coefficient, ``c2 z^2 + c1 z + c0 >= 0``
  (this covers ``1 - z^2`` and ``(z - a)(b - z)``, and ``tau (1 - tau)``):
  z lies between the real roots, enclosed by rational outer bounds;
* ``c0 - sum_i c_i z_i^(2 k_i) >= 0`` with every ``c_i > 0`` (balls, ``1 - z^4``):
  ``|z_i| <= (c0 / c_i)^(1 / (2 k_i))``, rounded outwards to a rational;
* a separable quadratic ``c0 + sum_i (b_i z_i - a_i z_i^2) >= 0`` with every ``a_i > 0``
  (a ball or axis-aligned ellipsoid off the origin, e.g. ``r^2 - (z1 - m)^2 - z2^2``):
  completing the squares, ``g = rho - sum_i a_i (z_i - m_i)^2`` with
  ``m_i = b_i / (2 a_i)`` and ``rho = c0 + sum_i b_i^2 / (4 a_i)``, so
  ``|z_i - m_i| <= sqrt(rho / a_i)``, rounded outwards (rho < 0: the set is empty).

Bounds from several inequalities are intersected.  A variable no inequality
bounds on both sides has no radius; a residual that involves it is not charged
but makes the obligation inconclusive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

from .poly import Poly

_SQRT_BITS = 64


def _root_up(x: Fraction, k: int) -> Fraction:
    """A rational r >= x^(1/k) (x >= 0), within about 2^-64 relative."""
    if x <= 0:
        return Fraction(0)
    if k == 2:
        return _sqrt_up(x)
    try:
        guess = Fraction(float(x) ** (1.0 / k))
    except OverflowError:
        guess = Fraction(2) ** (
            (x.numerator.bit_length() - x.denominator.bit_length() + 1) // k + 1
        )
    if guess <= 0:  # underflow of a tiny positive x
        guess = Fraction(1, 2**1074)
    guess *= Fraction(2**_SQRT_BITS + 1, 2**_SQRT_BITS)
    while guess**k < x:
        guess *= 2
    return guess


def _sqrt_up(x: Fraction) -> Fraction:
    if x <= 0:
        return Fraction(0)
    a, b = math.isqrt(x.numerator), math.isqrt(x.denominator)
    if a * a == x.numerator and b * b == x.denominator:
        return Fraction(a, b)  # exact square: keep 1 - z^2 >= 0 giving exactly [-1, 1]
    scale = 4**_SQRT_BITS
    n = -((-x.numerator * scale) // x.denominator)  # ceil(x 4^k)
    r = math.isqrt(n)
    if r * r < n:
        r += 1
    return Fraction(r, 2**_SQRT_BITS)


def _interval_from(g: Poly, nvars: int) -> list[tuple[int, Fraction | None, Fraction | None]]:
    """Bounds (var, lo, hi) implied by the single inequality g >= 0."""
    used = {i for e in g for i, k in enumerate(e) if k}
    zero = (0,) * nvars
    if len(used) == 1:
        (i,) = used
        coeffs = {e[i]: c for e, c in g.items()}
        deg = max(coeffs)
        if deg == 1:
            a, b = coeffs[1], coeffs.get(0, Fraction(0))
            return [(i, -b / a, None)] if a > 0 else [(i, None, -b / a)]
        if deg == 2 and coeffs[2] < 0:
            c2, c1, c0 = coeffs[2], coeffs.get(1, Fraction(0)), coeffs.get(0, Fraction(0))
            disc = c1 * c1 - 4 * c2 * c0
            mid = -c1 / (2 * c2)
            if disc < 0:
                return [(i, mid, mid)]  # empty set: any box is sound
            half = _sqrt_up(disc) / (2 * -c2)
            return [(i, mid - half, mid + half)]
    c0 = g.get(zero, Fraction(0))
    sep = _separable_quadratic(g, nvars)
    if sep is not None:
        return sep
    # c0 - sum c_i z_i^(2k_i)
    out = []
    for e, c in g.items():
        if e == zero:
            continue
        nz = [(i, k) for i, k in enumerate(e) if k]
        if len(nz) != 1 or nz[0][1] % 2 or c >= 0:
            return []
        out.append((nz[0][0], nz[0][1], -c))
    if c0 < 0 or len({i for i, _, _ in out}) != len(out):
        return []
    res = []
    for i, k, c in out:
        r = _root_up(c0 / c, k)
        res.append((i, -r, r))
    return res


def _separable_quadratic(g: Poly, nvars: int):
    """Bounds from ``c0 + sum_i (b_i z_i - a_i z_i^2) >= 0``, every a_i > 0, when some
    b_i != 0 (b = 0 is the even-power shape below); None for any other shape."""
    zero = (0,) * nvars
    quad: dict[int, Fraction] = {}
    lin: dict[int, Fraction] = {}
    for e, c in g.items():
        if e == zero:
            continue
        nz = [(i, k) for i, k in enumerate(e) if k]
        if len(nz) != 1 or nz[0][1] > 2:
            return None
        i, k = nz[0]
        (quad if k == 2 else lin)[i] = c
    if not lin or set(lin) - set(quad) or any(a >= 0 for a in quad.values()):
        return None
    a = {i: -c for i, c in quad.items()}
    m = {i: lin.get(i, Fraction(0)) / (2 * a[i]) for i in a}
    rho = g.get(zero, Fraction(0)) + sum(a[i] * m[i] * m[i] for i in a)
    if rho < 0:
        return [(i, m[i], m[i]) for i in a]  # empty set: any box is sound
    out = []
    for i in sorted(a):
        half = _sqrt_up(rho / a[i])
        out.append((i, m[i] - half, m[i] + half))
    return out


def derive_box(polys: Sequence[Poly], nvars: int) -> list[tuple[Fraction, Fraction] | None]:
    """Per variable the interval the inequalities ``g >= 0`` imply, or None."""
    lo: list[Fraction | None] = [None] * nvars
    hi: list[Fraction | None] = [None] * nvars
    for g in polys:
        for i, a, b in _interval_from(g, nvars):
            if a is not None and (lo[i] is None or a > lo[i]):
                lo[i] = a
            if b is not None and (hi[i] is None or b < hi[i]):
                hi[i] = b
    return [
        (lo[i], hi[i]) if lo[i] is not None and hi[i] is not None else None for i in range(nvars)
    ]


def radii(box: Sequence[tuple[Fraction, Fraction] | None]) -> list[Fraction | None]:
    """max(|lo|, |hi|) per variable: the box is inside prod [-R_i, R_i]."""
    return [None if b is None else max(abs(b[0]), abs(b[1])) for b in box]
