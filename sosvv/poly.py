"""Sparse multivariate polynomials as exponent and coefficient arrays.

A polynomial in ``n`` variables is ``p(x) = sum_k c_k x^{E[k]}`` with
``E`` an ``(K, n)`` integer array and ``c`` a length-``K`` float array. The
canonical form has unique exponent rows sorted lexicographically (ascending)
and no zero coefficients. Every operation is vectorised over terms: products
use an outer sum of exponents, merging uses an integer key per monomial
(mixed radix), so no Python loop runs over monomials.

sympy appears only in :func:`Poly.from_sympy` / :meth:`Poly.to_sympy`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from itertools import combinations_with_replacement

import numpy as np

from .errors import NotPolynomialError, ForeignSymbolError


def _keys(exps: np.ndarray, radix: int) -> np.ndarray:
    """Mixed-radix integer key of each exponent row (lexicographic order kept)."""
    n = exps.shape[1]
    if n == 0:
        return np.zeros(exps.shape[0], dtype=np.int64)
    if radix ** n >= 2**62:
        raise OverflowError(f"monomial keys overflow: radix {radix}, {n} variables")
    weights = radix ** np.arange(n - 1, -1, -1, dtype=np.int64)
    return exps.astype(np.int64) @ weights


def monomial_keys(exps: np.ndarray, radix: int) -> np.ndarray:
    """Public form of the monomial key used to index rows of coefficient matching."""
    return _keys(np.asarray(exps, dtype=np.int64).reshape(len(exps), -1), radix)


def merge_terms(exps: np.ndarray, coefs: np.ndarray, drop_zeros: bool = True):
    """Sum coefficients of equal exponent rows; return canonical (exps, coefs)."""
    exps = np.asarray(exps, dtype=np.int64)
    coefs = np.asarray(coefs, dtype=float)
    if exps.shape[0] == 0:
        return exps.reshape(0, exps.shape[1] if exps.ndim == 2 else 0), coefs.reshape(0)
    radix = int(exps.max()) + 1 if exps.size else 1
    keys = _keys(exps, max(radix, 2))
    uniq, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    summed = np.zeros(len(uniq))
    np.add.at(summed, inv, coefs)
    out_e = exps[first]
    if drop_zeros:
        keep = summed != 0.0
        return out_e[keep], summed[keep]
    return out_e, summed


@dataclass(frozen=True, eq=False)
class Poly:
    """Sparse polynomial ``sum_k coefs[k] * x**exps[k]`` in ``nvars`` variables."""

    exps: np.ndarray
    coefs: np.ndarray

    def __post_init__(self):
        e = np.asarray(self.exps, dtype=np.int64)
        c = np.asarray(self.coefs, dtype=float)
        if e.ndim != 2 or c.ndim != 1 or e.shape[0] != c.shape[0]:
            raise ValueError(f"Poly: exps {e.shape} and coefs {c.shape} do not match")
        if (e < 0).any():
            raise ValueError("Poly: negative exponent")
        e, c = merge_terms(e, c)
        object.__setattr__(self, "exps", e)
        object.__setattr__(self, "coefs", c)

    # construction -------------------------------------------------------
    @property
    def nvars(self) -> int:
        """Number of variables."""
        return self.exps.shape[1]

    @classmethod
    def zero(cls, nvars: int) -> "Poly":
        """The zero polynomial."""
        return cls(np.zeros((0, nvars), dtype=np.int64), np.zeros(0))

    @classmethod
    def constant(cls, value: float, nvars: int) -> "Poly":
        """The constant polynomial ``value``."""
        return cls(np.zeros((1, nvars), dtype=np.int64), np.array([float(value)]))

    @classmethod
    def variable(cls, i: int, nvars: int) -> "Poly":
        """The polynomial x_i."""
        e = np.zeros((1, nvars), dtype=np.int64)
        e[0, i] = 1
        return cls(e, np.array([1.0]))

    @classmethod
    def from_sympy(cls, expr, symbols, *, what: str = "expression") -> "Poly":
        """Convert a sympy expression that must be polynomial in ``symbols``."""
        return exact_from_sympy(expr, symbols, what=what).to_float()

    def to_sympy(self, symbols):
        """The polynomial as a sympy expression in ``symbols``."""
        import sympy as sp

        return sp.Add(*[
            sp.Float(c) * sp.Mul(*[s**int(k) for s, k in zip(symbols, e)])
            for e, c in zip(self.exps, self.coefs)
        ])

    # queries -----------------------------------------------------------
    @property
    def degree(self) -> int:
        """Total degree (-1 for the zero polynomial)."""
        return int(self.exps.sum(axis=1).max()) if len(self.coefs) else -1

    def degree_in(self, i: int) -> int:
        """Degree in x_i (-1 for the zero polynomial)."""
        return int(self.exps[:, i].max()) if len(self.coefs) else -1

    def is_zero(self) -> bool:
        """No terms."""
        return len(self.coefs) == 0

    def __call__(self, points) -> np.ndarray:
        """Evaluate at points of shape (..., nvars)."""
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, self.nvars)
        if len(self.coefs) == 0:
            return np.zeros(flat.shape[0]).reshape(pts.shape[:-1])
        vals = np.prod(flat[:, None, :] ** self.exps[None, :, :], axis=2) @ self.coefs
        return vals.reshape(pts.shape[:-1])

    # arithmetic --------------------------------------------------------
    def __add__(self, other):
        if not isinstance(other, Poly):
            other = Poly.constant(other, self.nvars)
        return Poly(np.vstack([self.exps, other.exps]), np.concatenate([self.coefs, other.coefs]))

    __radd__ = __add__

    def __neg__(self):
        return Poly(self.exps, -self.coefs)

    def __sub__(self, other):
        if not isinstance(other, Poly):
            other = Poly.constant(other, self.nvars)
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        if not isinstance(other, Poly):
            return Poly(self.exps, self.coefs * float(other))
        if self.is_zero() or other.is_zero():
            return Poly.zero(self.nvars)
        e = (self.exps[:, None, :] + other.exps[None, :, :]).reshape(-1, self.nvars)
        c = np.outer(self.coefs, other.coefs).ravel()
        return Poly(e, c)

    __rmul__ = __mul__

    def __pow__(self, k: int):
        out = Poly.constant(1.0, self.nvars)
        base = self
        while k:
            if k & 1:
                out = out * base
            base = base * base
            k >>= 1
        return out

    def diff(self, i: int) -> "Poly":
        """Partial derivative with respect to variable ``i``."""
        k = self.exps[:, i]
        keep = k > 0
        e = self.exps[keep].copy()
        e[:, i] -= 1
        return Poly(e, self.coefs[keep] * k[keep])

    def lie(self, field: list["Poly"], time_index: int | None = 0) -> "Poly":
        """Lie derivative ``dv/dt + grad_x v . f`` (time is variable ``time_index``).

        ``field[i]`` is the velocity of the i-th non-time variable, in order.
        """
        out = self.diff(time_index) if time_index is not None else Poly.zero(self.nvars)
        state_idx = [i for i in range(self.nvars) if i != time_index]
        if len(field) != len(state_idx):
            raise ValueError(f"lie: {len(field)} field components for {len(state_idx)} states")
        for i, fi in zip(state_idx, field):
            out = out + self.diff(i) * fi
        return out

    def substitute(self, i: int, value: float) -> "Poly":
        """Fix variable ``i`` to a number (the variable stays, with exponent 0)."""
        c = self.coefs * float(value) ** self.exps[:, i]
        e = self.exps.copy()
        e[:, i] = 0
        return Poly(e, c)

    def compose(self, polys: list["Poly"]) -> "Poly":
        """``p(q_1(y), ..., q_n(y))`` for polynomials ``q_i`` in a common variable set."""
        if len(polys) != self.nvars:
            raise ValueError("compose: one polynomial per variable is needed")
        m = polys[0].nvars
        out = Poly.zero(m)
        cache: dict[tuple[int, int], Poly] = {}

        def power(i, k):
            if (i, k) not in cache:
                cache[(i, k)] = polys[i] ** k
            return cache[(i, k)]

        for e, c in zip(self.exps, self.coefs):
            term = Poly.constant(c, m)
            for i, k in enumerate(e):
                if k:
                    term = term * power(i, int(k))
            out = out + term
        return out

    def max_abs_on_box(self) -> float:
        """Sum of |coefficients|: an upper bound of |p| on [-1, 1]^n."""
        return float(np.abs(self.coefs).sum())

    def __repr__(self):
        return f"Poly({len(self.coefs)} terms, {self.nvars} vars, degree {self.degree})"


@dataclass(frozen=True, eq=False)
class ExactPoly:
    """Polynomial with exact rational coefficients (for certificate files)."""

    exps: tuple[tuple[int, ...], ...]
    coefs: tuple[Fraction, ...]
    nvars: int

    def to_float(self) -> Poly:
        """The float polynomial (coefficients rounded to nearest)."""
        e = np.array(self.exps, dtype=np.int64).reshape(len(self.exps), self.nvars)
        return Poly(e, np.array([float(c) for c in self.coefs]))


def exact_from_sympy(expr, symbols, *, what: str = "expression") -> ExactPoly:
    """Exact conversion: float literals become the dyadic rationals they are."""
    import sympy as sp

    expr = sp.sympify(expr)
    allowed = set(symbols)
    free = expr.free_symbols - allowed
    if free:
        names = ", ".join(sorted(str(s) for s in free))
        raise ForeignSymbolError(f"{what}: symbol(s) {names} are neither states nor time")
    expr = expr.xreplace({f: sp.Rational(f) for f in expr.atoms(sp.Float)})
    try:
        p = sp.Poly(expr, *symbols) if symbols else None
    except sp.PolynomialError as exc:
        raise NotPolynomialError(f"{what} is not a polynomial: {expr} ({exc})") from None
    if p is None:
        return ExactPoly(((),), (Fraction(str(expr)),), 0)
    if not p.domain.is_QQ and not p.domain.is_ZZ:
        raise NotPolynomialError(f"{what} is not a polynomial with real coefficients: {expr}")
    terms = sorted(
        (tuple(int(k) for k in m), Fraction(int(c.p), int(c.q))) for m, c in p.terms() if c != 0
    )
    return ExactPoly(tuple(t[0] for t in terms), tuple(t[1] for t in terms), len(symbols))


def monomials(nvars: int, degree: int, active: list[int] | None = None) -> np.ndarray:
    """All exponent rows of total degree <= ``degree`` in the ``active`` variables.

    Sorted in graded lexicographic order (constant first). Other variables get 0.
    """
    active = list(range(nvars)) if active is None else list(active)
    rows = []
    for d in range(degree + 1):
        for combo in combinations_with_replacement(active, d):
            e = [0] * nvars
            for i in combo:
                e[i] += 1
            rows.append(e)
    if degree < 0:
        return np.zeros((0, nvars), dtype=np.int64)
    return np.array(rows, dtype=np.int64).reshape(-1, nvars)


def tau_window(nvars: int) -> Poly:
    """``tau (1 - tau) = tau - tau^2`` in the variables (tau, z): >= 0 exactly on
    tau in [0, 1], the time constraint of every relaxation (built here once)."""
    zero = [0] * (nvars - 1)
    return Poly(np.array([[1] + zero, [2] + zero]), np.array([1.0, -1.0]))
