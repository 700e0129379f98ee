"""Vectorised pieces shared by every relaxation assembler (sos, moment, generic).

- :func:`row_positions`: where each monomial sits in an identity's list of rows;
- :func:`lie_terms`: ``dm/dtau + grad m . f`` for every monomial m of a basis at once;
- :func:`gram_terms`: the coefficients of ``g * b^T Q b`` in the svec entries of Q.

Each returns flat arrays (exponent rows, column/basis index, coefficient) that
the callers place into sparse matrices; no Python loop runs over monomials.
"""

from __future__ import annotations

import numpy as np

from ..conic import SQRT2, svec_indices, svec_len
from ..poly import Poly, monomial_keys


def row_positions(rows: np.ndarray, exps: np.ndarray, radix: int, what: str) -> np.ndarray:
    """Index into ``rows`` of each exponent row of ``exps``; AssertionError if one is missing."""
    if len(exps) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(rows) == 0:
        raise AssertionError(f"{what}: contributes to an identity with no rows")
    keys = monomial_keys(rows, radix)
    order = np.argsort(keys)
    sk = keys[order]
    q = monomial_keys(exps, radix)
    pos = np.minimum(np.searchsorted(sk, q), len(sk) - 1)
    if not np.all(sk[pos] == q):
        bad = exps[np.nonzero(sk[pos] != q)[0][0]]
        raise AssertionError(f"{what}: monomial {bad.tolist()} outside the identity's rows")
    return order[pos]


def lie_terms(basis: np.ndarray, field: list[Poly], time_index: int | None = 0):
    """``dm_c/dtau + sum_i dm_c/dz_i f_i`` for every basis monomial m_c.

    Variable 0 is time; ``field[i]`` moves variable ``i + 1``. Returns
    ``(exps, c, coef)``: the Lie derivative of m_c has coefficient ``coef`` at ``exps``.
    """
    V = basis
    nv = V.shape[1]
    idx = np.arange(len(V))
    E_all, i_all, c_all = [], [], []
    if time_index is not None:
        k = V[:, time_index]
        s = k > 0
        E = V[s].copy()
        E[:, time_index] -= 1
        E_all.append(E)
        i_all.append(idx[s])
        c_all.append(k[s].astype(float))
    for var, fi in zip(range(1, nv), field):
        k = V[:, var]
        s = k > 0
        if not s.any() or fi.is_zero():
            continue
        E = V[s].copy()
        E[:, var] -= 1
        E_all.append((E[:, None, :] + fi.exps[None, :, :]).reshape(-1, nv))
        i_all.append(np.repeat(idx[s], len(fi.coefs)))
        c_all.append((k[s][:, None] * fi.coefs[None, :]).ravel())
    if not E_all:
        return np.zeros((0, nv), dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    return np.vstack(E_all), np.concatenate(i_all), np.concatenate(c_all)


def gram_terms(basis: np.ndarray, g: Poly):
    """Coefficients of ``g(x) * b(x)^T Q b(x)`` in svec(Q) (see :mod:`sosvv.conic`).

    Returns ``(exps, k, coef)``: svec entry k contributes ``coef`` at monomial ``exps``.
    """
    n, nv = basis.shape
    i, j = svec_indices(n)
    w = np.where(i == j, 1.0, SQRT2)
    E = basis[i] + basis[j]
    EE = (E[:, None, :] + g.exps[None, :, :]).reshape(-1, nv)
    coef = (w[:, None] * g.coefs[None, :]).ravel()
    k = np.repeat(np.arange(svec_len(n)), len(g.coefs))
    return EE, k, coef
