"""Least-squares polynomial models of (parts of) a vector field over a box.

For rows ``f_i(x)`` evaluated by a full model, find the polynomial ``p_i`` of
total degree ``<= degree`` minimising ``sum_k (f_i(x_k) - p_i(x_k))^2`` over a
tensor grid ``x_k`` of the box (Legendre basis in the scaled variables
``z = (x - mid) / half`` in [-1, 1]^n, for conditioning), then report the
maximum and RMS error on a separate, denser check sample (grid plus uniform
random points, including the box corners). The fitted polynomial is returned
in user units as a sympy expression with float coefficients.

The error bound is *sampled*, not rigorous: it says how far the polynomial
model is from the full model on the sample, and every number computed from
the polynomial model is a number about the polynomial model.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.polynomial.legendre as npleg
import sympy as sp

from sosvv.errors import ModelError


@dataclass(frozen=True)
class RowFit:
    """One fitted row: ``polynomial`` (sympy, user units) and its sampled errors."""

    polynomial: sp.Expr
    max_error: float  # max |f - p| on the check sample
    rms_error: float
    max_abs_value: float  # max |f| on the check sample, to judge the error
    argmax_error: tuple[float, ...]


@dataclass(frozen=True)
class PolynomialFit:
    """A reduced-degree model: which full model it approximates, where, and how well."""

    source: str
    symbols: tuple[sp.Symbol, ...]
    box: np.ndarray
    degree: int
    rows: tuple[RowFit, ...]
    n_fit_points: int
    n_check_points: int

    @property
    def name(self) -> str:
        """A one-line description: degree and source of the least-squares fit."""
        return f"poly deg {self.degree} LS fit of {self.source}"


def _monomial_exponents(n: int, degree: int) -> list[tuple[int, ...]]:
    return [
        e
        for d in range(degree + 1)
        for e in itertools.product(range(d + 1), repeat=n)
        if sum(e) == d
    ]


def _design(Z: np.ndarray, exps: list[tuple[int, ...]], degree: int) -> np.ndarray:
    # Legendre values P_k(z_i) for k <= degree, per variable.
    V = [npleg.legvander(Z[i], degree) for i in range(Z.shape[0])]
    cols = []
    for e in exps:
        c = np.ones(Z.shape[1])
        for i, k in enumerate(e):
            if k:
                c = c * V[i][:, k]
        cols.append(c)
    return np.column_stack(cols)


def fit_rows(
    f: Callable[[np.ndarray], np.ndarray],
    box: np.ndarray,
    degree: int,
    symbols: Sequence[sp.Symbol],
    *,
    source: str,
    fit_points_per_axis: int | None = None,
    check_points: int = 100_000,
    seed: int = 0,
    anchor: Sequence[float] | None = None,
) -> PolynomialFit:
    """Fit every row of ``f`` (maps (n, N) states to (m, N) rows) over ``box``.

    ``fit_points_per_axis`` defaults to ``max(2 degree + 3, 9)`` (more points
    than basis functions in every direction); the check sample is a grid of
    ``fit_points_per_axis + 4`` points per axis (offset from the fit grid)
    plus ``check_points`` uniform random points.

    ``anchor``: a point (user units, inside the box) where the fit must equal
    ``f`` exactly — equality-constrained least squares. With the equilibrium
    as anchor the polynomial model keeps it (``f(anchor) = 0``); when the
    anchor is the origin and ``|f(0)| <= 1e-9`` (the trim residual), the
    constant term is set to exactly 0, so the model's equilibrium is exact,
    not ~1e-13 (a Lyapunov certificate needs it).
    """
    box = np.asarray(box, dtype=float)
    n = box.shape[0]
    if len(symbols) != n:
        raise ModelError(f"{len(symbols)} symbols for a box of dimension {n}")
    if degree < 1:
        raise ModelError(f"fit degree {degree} must be >= 1")
    if np.any(box[:, 1] <= box[:, 0]):
        raise ModelError(f"empty box {box.tolist()}")
    mid, half = (box[:, 1] + box[:, 0]) / 2, (box[:, 1] - box[:, 0]) / 2
    k = fit_points_per_axis or max(2 * degree + 3, 9)
    # Chebyshev-Lobatto nodes: include the faces, cluster at them (tames the max error).
    nodes = -np.cos(np.pi * np.arange(k) / (k - 1))
    Z = np.vstack([m.ravel() for m in np.meshgrid(*[nodes] * n, indexing="ij")])
    X = mid[:, None] + half[:, None] * Z
    F = np.asarray(f(X), dtype=float)
    exps = _monomial_exponents(n, degree)
    A = _design(Z, exps, degree)
    if anchor is None:
        coef, *_ = np.linalg.lstsq(A, F.T, rcond=None)
    else:
        pa = np.asarray(anchor, dtype=float).reshape(n, 1)
        za = (pa - mid[:, None]) / half[:, None]
        a0 = _design(za, exps, degree)  # (1, m)
        fa = np.asarray(f(pa), dtype=float).reshape(-1)  # rows at the anchor
        m = A.shape[1]
        K = np.block([[A.T @ A, a0.T], [a0, np.zeros((1, 1))]])
        rhs = np.vstack([A.T @ F.T, fa[None, :]])
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        coef = sol[:m]

    kc = k + 4
    g = np.linspace(-1, 1, kc)
    Zc = np.vstack([m.ravel() for m in np.meshgrid(*[g] * n, indexing="ij")])
    rng = np.random.default_rng(seed)
    Zc = np.hstack([Zc, rng.uniform(-1, 1, (n, check_points))])
    Fc = np.asarray(f(mid[:, None] + half[:, None] * Zc), dtype=float)
    Pc = (_design(Zc, exps, degree) @ coef).T
    err = np.abs(Fc - Pc)

    zs = [(s - float(mu)) / float(h) for s, mu, h in zip(symbols, mid, half)]
    leg = [[sp.legendre(j, z) for j in range(degree + 1)] for z in zs]
    basis = [math.prod((leg[i][e_i] for i, e_i in enumerate(e)), start=sp.Integer(1)) for e in exps]
    rows = []
    for r in range(F.shape[0]):
        expr = sp.expand(sum(sp.Float(c) * b for c, b in zip(coef[:, r], basis)))
        if anchor is not None and not np.any(np.asarray(anchor, dtype=float)):
            fa0 = float(np.asarray(f(np.zeros((n, 1))), dtype=float)[r, 0])
            # the trim point is an equilibrium up to the trim residual (~1e-13): the polynomial
            # model (an approximation with fit errors ~0.1) is given the exact equilibrium
            if abs(fa0) <= 1e-9:
                expr = expr - expr.subs({s_: 0 for s_ in symbols})
        j = int(np.argmax(err[r]))
        rows.append(
            RowFit(
                polynomial=expr,
                max_error=float(err[r, j]),
                rms_error=float(np.sqrt(np.mean(err[r] ** 2))),
                max_abs_value=float(np.max(np.abs(Fc[r]))),
                argmax_error=tuple(float(v) for v in mid + half * Zc[:, j]),
            )
        )
    return PolynomialFit(
        source=source,
        symbols=tuple(symbols),
        box=box,
        degree=degree,
        rows=tuple(rows),
        n_fit_points=Z.shape[1],
        n_check_points=Zc.shape[1],
    )


__all__ = ["PolynomialFit", "RowFit", "fit_rows"]
