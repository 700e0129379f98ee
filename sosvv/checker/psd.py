"""Positive-semidefiniteness engines for Gram blocks.

Two independent engines, so that a bug in one is caught by the other:

* **Level A** (:func:`psd_exact_or_ball`): for a symmetric matrix of exact
  rationals, for small blocks the signs of the exact characteristic polynomial
  (python-flint ``fmpz_mat``), with an exact LDL^T over the rationals (``fmpq``,
  or ``fractions.Fraction`` without flint) deciding every rejection (and every
  block without flint), and for large ones a ball-arithmetic
  LDL^T (python-flint ``arb``, 128 then 512 bits).  A matrix is
  PSD iff exact LDL^T with symmetric pivoting-free elimination meets no negative
  pivot and, at every zero pivot, a zero column.  The ball version proves
  positive *definiteness* when every pivot ball is > 0, and refutes PSD when a
  pivot ball is < 0 after positive ones (the leading minor is then negative).
* **Level B** (:func:`rump_posdef`): Rump's criterion (BIT 46, 2006) as formally
  proved in ValidSDP: with s = size, eps = 2^-53, eta = 2^-1075 and
  ``c >= (s+1) eps / (1 - 2(s+1) eps) * tr(A) + 4 eta s (2(s+1) + maxdiag(A))``,
  if the floating-point Cholesky of ``A - c I`` (unblocked, sums left to
  right, round to nearest) completes with positive diagonal then A is positive
  definite.  Lowering the diagonal by a further ``s * rho`` proves every
  symmetric matrix within ``rho`` entrywise of A positive definite.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

try:  # python-flint is optional: without it level A falls back to Fraction
    import flint as _flint
except ImportError:  # pragma: no cover - exercised by the fallback test
    _flint = None

EXACT_MAX_SIZE = 40  # exact rational LDL^T up to this size, ball arithmetic above
EXACT_RESCUE_SIZE = 120  # exact LDL^T also when balls are inconclusive, up to this size
BALL_PRECISIONS = (128, 512)


@dataclass(frozen=True)
class PsdVerdict:
    """``status`` is "psd", "not_psd" or "unknown"; ``pivot`` is the failing step."""

    status: str
    method: str
    pivot: int | None = None
    detail: str = ""


def unpack(packed: Sequence, n: int) -> list[list]:
    """Full symmetric matrix from the packed upper triangle, column by column."""
    Q = [[None] * n for _ in range(n)]
    k = 0
    for j in range(n):
        for i in range(j + 1):
            Q[i][j] = Q[j][i] = packed[k]
            k += 1
    return Q


def ldl_exact(Q: list[list[Fraction]], use_flint: bool | None = None) -> PsdVerdict:
    """Exact PSD decision by LDL^T without pivoting (zero pivots allowed)."""
    n = len(Q)
    flint_ok = _flint is not None if use_flint is None else (use_flint and _flint is not None)
    if flint_ok:
        fq = _flint.fmpq
        A = [[fq(x.numerator, x.denominator) for x in row] for row in Q]
        zero = fq(0)
        method = "exact LDL^T (flint fmpq)"
    else:
        A = [list(row) for row in Q]
        zero = Fraction(0)
        method = "exact LDL^T (Fraction)"
    # Right-looking elimination on the lower triangle: A[i][j], j <= i.
    for k in range(n):
        d = A[k][k]
        if d < zero:
            return PsdVerdict("not_psd", method, k, "negative pivot")
        if d == zero:
            for i in range(k + 1, n):
                if A[i][k] != zero:
                    return PsdVerdict("not_psd", method, k, "zero pivot with non-zero column")
            continue
        for i in range(k + 1, n):
            aik = A[i][k]
            if aik == zero:
                continue
            f = aik / d
            rowi = A[i]
            for j in range(k + 1, i + 1):
                ajk = A[j][k]
                if ajk != zero:
                    rowi[j] -= f * ajk
    return PsdVerdict("psd", method)


def charpoly_exact(Q: list[list[Fraction]]) -> PsdVerdict | None:
    """Exact PSD decision from the characteristic polynomial (python-flint, in C): a real
    symmetric A is PSD iff the coefficients c_k of det(lambda I - A) = sum c_k lambda^k
    alternate in sign, (-1)^(n-k) c_k >= 0 for every k. (If all eigenvalues are >= 0 the
    c_{n-j} = (-1)^j e_j(eigenvalues) do; conversely (-1)^n p(lambda) = sum |c_k| |lambda|^k
    > 0 for lambda < 0, so no eigenvalue is negative.) A is scaled by the lcm D of its
    denominators first (D > 0: the signs do not change). None without flint."""
    if _flint is None:
        return None
    n = len(Q)
    D = 1
    for row in Q:
        for x in row:
            d = x.denominator
            if D % d:
                D = D * d // math.gcd(D, d)
    M = _flint.fmpz_mat([[x.numerator * (D // x.denominator) for x in row] for row in Q])
    c = M.charpoly().coeffs()  # c[k] is the coefficient of lambda^k, c[n] = 1
    ok = all((c[k] >= 0) if (n - k) % 2 == 0 else (c[k] <= 0) for k in range(n + 1))
    return PsdVerdict("psd" if ok else "not_psd", "exact characteristic polynomial (flint)")


def ldl_ball(Q: list[list[Fraction]], prec: int) -> PsdVerdict:
    """Ball LDL^T in python-flint ``arb`` at ``prec`` bits (requires flint)."""
    arb, fq = _flint.arb, _flint.fmpq
    method = f"ball LDL^T (arb, {prec} bits)"
    old = _flint.ctx.prec
    _flint.ctx.prec = prec
    try:
        n = len(Q)
        A = [
            [arb(fq(Q[i][j].numerator, Q[i][j].denominator)) for j in range(i + 1)]
            for i in range(n)
        ]
        L: list = [None] * n
        d: list = [None] * n
        for i in range(n):
            Ai = A[i]
            Li = [None] * i
            W = [None] * i  # W[k] = L_ik d_k
            for j in range(i):
                s = Ai[j]
                Lj = L[j]
                for k in range(j):
                    s -= W[k] * Lj[k]
                W[j] = s
                Li[j] = s / d[j]
            s = Ai[i]
            for k in range(i):
                s -= W[k] * Li[k]
            if s > 0:
                d[i] = s
                L[i] = Li
                continue
            if s < 0:
                return PsdVerdict("not_psd", method, i, f"pivot {s.str(5, radius=False)} < 0")
            return PsdVerdict("unknown", method, i, "pivot ball contains 0")
        return PsdVerdict("psd", method)
    finally:
        _flint.ctx.prec = old


def psd_exact_or_ball(Q: list[list[Fraction]]) -> PsdVerdict:
    """Level A decision: exact for small blocks, balls (then exact rescue) for large."""
    n = len(Q)
    if n == 0:
        return PsdVerdict("psd", "empty block")
    if _flint is None or n <= EXACT_MAX_SIZE:
        # the characteristic polynomial decides in C (3-4x faster than the elimination in
        # Python on the F-16 blocks); a rejection is decided again by the exact LDL^T, which
        # names the failing pivot (the two must agree: both are exact)
        return _exact(Q)
    v = None
    for prec in BALL_PRECISIONS:
        v = ldl_ball(Q, prec)
        if v.status != "unknown":
            return v
    if n <= EXACT_RESCUE_SIZE:
        return _exact(Q)
    return v


def _exact(Q: list[list[Fraction]]) -> PsdVerdict:
    """The exact decision: the characteristic polynomial's signs in C when flint is there and
    they prove PSD; otherwise (and for every rejection, which then names its pivot) LDL^T."""
    v = charpoly_exact(Q)
    return v if v is not None and v.status == "psd" else ldl_exact(Q)


# --- Level B: Rump / ValidSDP ------------------------------------------------

EPS = Fraction(1, 2**53)
ETA = Fraction(1, 2**1075)


def _down(x: Fraction) -> float:
    """The largest binary64 <= x (-inf below the float range)."""
    try:
        f = float(x)
    except OverflowError:
        return -math.inf if x < 0 else math.nextafter(math.inf, 0)
    return f if Fraction(f) <= x else math.nextafter(f, -math.inf)


def rump_shift(A: list[list[float]]) -> Fraction | None:
    """Rump's c for A (exact rational upper bound), None if s is too large."""
    s = len(A)
    if 4 * (s + 1) * EPS >= 1:
        return None
    tr = sum((Fraction(A[i][i]) for i in range(s)), Fraction(0))
    maxdiag = max((Fraction(A[i][i]) for i in range(s)), default=Fraction(0))
    return (s + 1) * EPS / (1 - 2 * (s + 1) * EPS) * tr + 4 * ETA * s * (2 * (s + 1) + maxdiag)


def rump_posdef(A: list[list[float]], rho: Fraction = Fraction(0)) -> PsdVerdict:
    """Level B: True iff Rump's criterion proves every matrix within ``rho`` of A PD.

    ``A`` holds binary64 values; ``rho`` is an exact entrywise radius (the
    residual absorbed into this block and the rounding of its entries).
    """
    method = "Rump/ValidSDP float Cholesky"
    s = len(A)
    if s == 0:
        return PsdVerdict("psd", "empty block")
    for i in range(s):
        for j in range(s):
            if not math.isfinite(A[i][j]) or A[i][j] != A[j][i]:
                return PsdVerdict("unknown", method, i, "non-finite or asymmetric entry")
    # posdef_check_itv: diagonal lowered (rounded down) by s * rho
    B = [row[:] for row in A]
    if rho:
        for i in range(s):
            B[i][i] = _down(Fraction(A[i][i]) - s * rho)
    for i in range(s):
        if not B[i][i] >= 0:
            return PsdVerdict("unknown", method, i, "negative diagonal after the radius shift")
    c = rump_shift(B)
    if c is None:
        return PsdVerdict("unknown", method, None, "block too large for the criterion")
    for i in range(s):
        B[i][i] = _down(Fraction(B[i][i]) - c)
    # Cholesky R^T R = B column by column; cols[j][k] = R[k][j]; dot products
    # accumulated left to right as in the proved algorithm.
    cols: list[list[float]] = []
    for j in range(s):
        Rj = [0.0] * (j + 1)
        Bj = [B[i][j] for i in range(j + 1)]
        for i in range(j):
            acc = Bj[i]
            ci = cols[i]
            for k in range(i):
                acc -= ci[k] * Rj[k]
            Rj[i] = acc / ci[i]
        acc = Bj[j]
        for k in range(j):
            acc -= Rj[k] * Rj[k]
        if not (acc > 0) or not math.isfinite(acc):
            return PsdVerdict("unknown", method, j, "Cholesky of A - cI broke down")
        Rj[j] = math.sqrt(acc)
        if not math.isfinite(Rj[j]) or not all(math.isfinite(x) for x in Rj):
            return PsdVerdict("unknown", method, j, "overflow in Cholesky")
        cols.append(Rj)
    return PsdVerdict("psd", method)
