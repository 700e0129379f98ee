"""The checker's exact kernels: polynomials, box derivation, PSD engines (A and B)."""

from __future__ import annotations

import itertools
import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sosvv.checker import poly as P
from sosvv.checker import psd
from sosvv.checker.box import derive_box, radii

NV = 3
exps = st.tuples(*[st.integers(0, 3)] * NV)
coefs = st.fractions(min_value=-5, max_value=5, max_denominator=7)
polys = st.dictionaries(exps, coefs, max_size=5).map(lambda d: {e: c for e, c in d.items() if c})
points = st.tuples(*[st.fractions(min_value=-2, max_value=2, max_denominator=5)] * NV)


@settings(max_examples=60, deadline=None)
@given(polys, polys, points)
def test_mul_and_add_are_evaluation_homomorphisms(p, q, x):
    assert P.evaluate_exact(P.mul(p, q), x) == P.evaluate_exact(p, x) * P.evaluate_exact(q, x)
    assert P.evaluate_exact(P.add(p, q), x) == P.evaluate_exact(p, x) + P.evaluate_exact(q, x)
    assert P.evaluate_exact(P.sub(p, q), x) == P.evaluate_exact(p, x) - P.evaluate_exact(q, x)


@settings(max_examples=60, deadline=None)
@given(polys, polys, st.integers(0, NV - 1))
def test_derivative_obeys_leibniz(p, q, i):
    lhs = P.derivative(P.mul(p, q), i)
    rhs = P.add(P.mul(P.derivative(p, i), q), P.mul(p, P.derivative(q, i)))
    assert lhs == rhs


@settings(max_examples=40, deadline=None)
@given(polys, polys, polys, polys, coefs)
def test_lie_derivative_is_linear_and_leibniz(v, w, f1, f2, a):
    f = [f1, f2]
    L = lambda u: P.lie_derivative(u, f)
    assert L(P.add(v, P.scale(w, a))) == P.add(L(v), P.scale(L(w), a))
    assert L(P.mul(v, w)) == P.add(P.mul(L(v), w), P.mul(v, L(w)))


def test_lie_derivative_known_answer():
    # v = t z^2, f = -z  ->  z^2 + 2 t z (-z) = z^2 - 2 t z^2
    v = {(1, 2): Fraction(1)}
    assert P.lie_derivative(v, [{(0, 1): Fraction(-1)}]) == {
        (0, 2): Fraction(1),
        (1, 2): Fraction(-2),
    }


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10**6))
def test_gram_form_matches_the_matrix_product(n, seed):
    rng = random.Random(seed)
    basis = list({tuple(rng.randint(0, 2) for _ in range(NV)) for _ in range(n)})
    m = len(basis)
    packed = [Fraction(rng.randint(-9, 9), rng.randint(1, 4)) for _ in range(m * (m + 1) // 2)]
    Q = psd.unpack(packed, m)
    x = [Fraction(rng.randint(-3, 3), rng.randint(1, 3)) for _ in range(NV)]
    b = [P.evaluate_exact({e: Fraction(1)}, x) for e in basis]
    direct = sum(b[i] * Q[i][j] * b[j] for i in range(m) for j in range(m))
    assert P.evaluate_exact(P.gram_form(basis, packed), x) == direct


def test_unpack_is_column_by_column_upper_triangle():
    Q = psd.unpack(["a", "b", "c", "d", "e", "f"], 3)
    assert Q == [["a", "b", "d"], ["b", "c", "e"], ["d", "e", "f"]]


def test_box_norm_and_derivation():
    one = (0, 0)
    X = [{one: Fraction(1), (0, 2): Fraction(-1)}]  # 1 - z^2
    assert derive_box(X, 2) == [None, (Fraction(-1), Fraction(1))]
    t = [{(1, 0): Fraction(1), (2, 0): Fraction(-1)}]  # t - t^2
    b = derive_box(t + X, 2)
    assert b[0][0] <= 0 and b[0][1] >= 1 and b[0][1] - 1 < Fraction(1, 2**60)
    # (z - 1/4)(3/4 - z) >= 0 and z <= 1/2: [1/4, 1/2]
    g = {one: Fraction(-3, 16), (0, 1): Fraction(1), (0, 2): Fraction(-1)}
    lin = {one: Fraction(1, 2), (0, 1): Fraction(-1)}
    lo, hi = derive_box([g, lin], 2)[1]
    assert (
        lo <= Fraction(1, 4) and lo > Fraction(1, 4) - Fraction(1, 2**60) and hi == Fraction(1, 2)
    )
    # ball 2 - t^2 ... no: 2 - z1^2 - 3 z2^2 over (t, z1, z2)
    ball = {(0, 0, 0): Fraction(2), (0, 2, 0): Fraction(-1), (0, 0, 2): Fraction(-3)}
    b3 = derive_box([ball], 3)
    assert b3[0] is None and b3[1][1] ** 2 >= 2 and b3[2][1] ** 2 >= Fraction(2, 3)
    # an inequality that bounds nothing, and a one-sided bound
    assert derive_box([{(0, 1): Fraction(1)}, {(0, 2): Fraction(1)}], 2) == [None, None]
    r = {(0, 3): Fraction(-2), (0, 0): Fraction(1, 2)}
    assert P.box_norm(r, radii(derive_box(X, 2))) == Fraction(5, 2)
    assert P.box_norm(r, [None, None]) is None
    assert P.box_norm({(0, 0): Fraction(-3)}, [None, None]) == 3


def _principal_minors_psd(Q) -> bool:
    """Independent exact oracle: PSD iff every principal minor is >= 0."""
    n = len(Q)
    for k in range(1, n + 1):
        for idx in itertools.combinations(range(n), k):
            if _det([[Q[i][j] for j in idx] for i in idx]) < 0:
                return False
    return True


def _det(M) -> Fraction:
    M = [list(map(Fraction, r)) for r in M]
    n, det = len(M), Fraction(1)
    for c in range(n):
        p = next((r for r in range(c, n) if M[r][c] != 0), None)
        if p is None:
            return Fraction(0)
        if p != c:
            M[c], M[p] = M[p], M[c]
            det = -det
        det *= M[c][c]
        for r in range(c + 1, n):
            f = M[r][c] / M[c][c]
            for k in range(c, n):
                M[r][k] -= f * M[c][k]
    return det


def _sym_from_factor(F) -> list[list[Fraction]]:
    n = len(F)
    return [[sum(F[i][k] * F[j][k] for k in range(len(F[0]))) for j in range(n)] for i in range(n)]


sym_matrices = st.integers(1, 4).flatmap(
    lambda n: st.tuples(
        st.just(n),
        st.lists(st.integers(-3, 3), min_size=n * n, max_size=n * n),
        st.integers(0, 3),
        st.integers(-2, 2),
    )
)


def _build(spec) -> list[list[Fraction]]:
    n, entries, rank, shift = spec
    F = [[Fraction(entries[i * n + j]) for j in range(min(rank, n))] for i in range(n)]
    Q = _sym_from_factor(F) if rank else [[Fraction(0)] * n for _ in range(n)]
    for i in range(n):
        Q[i][i] += Fraction(shift, 4)
    return Q


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sym_matrices)
def test_exact_psd_agrees_with_principal_minor_oracle(spec):
    Q = _build(spec)
    expected = _principal_minors_psd(Q)
    assert (psd.ldl_exact(Q).status == "psd") == expected
    assert (psd.ldl_exact(Q, use_flint=False).status == "psd") == expected


@settings(max_examples=150, deadline=None)
@given(sym_matrices, st.integers(0, 6))
def test_level_b_never_proves_what_level_a_rejects(spec, rho_exp):
    Q = _build(spec)
    rho = Fraction(0) if rho_exp == 0 else Fraction(1, 10**rho_exp)
    b = psd.rump_posdef([[float(x) for x in row] for row in Q], rho)
    if b.status == "psd":
        assert psd.psd_exact_or_ball(Q).status == "psd"
        # and every matrix within rho entrywise: check the two extreme diagonal shifts
        n = len(Q)
        lowered = [[Q[i][j] - (rho if i == j else 0) * n for j in range(n)] for i in range(n)]
        assert psd.ldl_exact(lowered).status == "psd"


def test_level_b_near_the_boundary_is_never_wrong():
    rng = np.random.default_rng(3)
    for n in (5, 20, 45):
        M = rng.standard_normal((n, n))
        S = M @ M.T
        lam_min = np.linalg.eigvalsh(S)[0]
        for delta in (-1e-9, -1e-13, 1e-13, 1e-9, 1e-6):
            A = S - (lam_min + delta) * np.eye(n)
            Af = A.tolist()
            Qx = [[Fraction(x) for x in row] for row in Af]
            a = psd.psd_exact_or_ball(Qx)
            b = psd.rump_posdef(Af)
            if b.status == "psd":
                assert a.status == "psd", (n, delta)


def test_ball_engine_agrees_with_exact_on_larger_blocks():
    pytest.importorskip("flint")
    rng = np.random.default_rng(7)
    n = 50
    M = rng.integers(-3, 4, size=(n, n))
    S = (M @ M.T).astype(object)
    for shift, want in ((1, "psd"), (-1, "not_psd")):
        lam = np.linalg.eigvalsh((M @ M.T).astype(float))[0]
        Q = [
            [
                Fraction(int(S[i][j])) + (Fraction(shift, 100) - Fraction(lam) if i == j else 0)
                for j in range(n)
            ]
            for i in range(n)
        ]
        assert psd.ldl_ball(Q, 128).status == want
        assert psd.ldl_exact(Q).status == want
        assert psd.psd_exact_or_ball(Q).status == want


def test_empty_block_is_psd():
    assert psd.psd_exact_or_ball([]).status == "psd"
    assert psd.rump_posdef([]).status == "psd"


def test_singular_psd_exact_but_not_rump():
    Q = [[Fraction(1), Fraction(1)], [Fraction(1), Fraction(1)]]
    assert psd.psd_exact_or_ball(Q).status == "psd"
    assert psd.rump_posdef([[1.0, 1.0], [1.0, 1.0]]).status == "unknown"


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sym_matrices, st.integers(1, 7))
def test_characteristic_polynomial_agrees_with_the_oracle_and_ldl(spec, den):
    """The fast exact engine (signs of det(lambda I - Q)) decides exactly as the principal
    minor oracle and LDL^T, on PSD, singular PSD and indefinite matrices with rational entries
    (a congruence by diag(1/(den + i)) keeps the inertia and gives every row and column its
    own denominator, so the lcm scaling is exercised)."""
    pytest.importorskip("flint")
    Q = _build(spec)
    d = [Fraction(1, den + i) for i in range(len(Q))]
    Q = [[d[i] * Q[i][j] * d[j] for j in range(len(Q))] for i in range(len(Q))]
    expected = _principal_minors_psd(Q)
    assert (psd.charpoly_exact(Q).status == "psd") == expected
    assert (psd.ldl_exact(Q).status == "psd") == expected
    assert (psd.psd_exact_or_ball(Q).status == "psd") == expected


def test_characteristic_polynomial_on_a_scaled_boundary():
    """A singular PSD block with non-dyadic entries, and the same block lowered by 1e-30 on
    one diagonal entry (indefinite): the signs of the characteristic polynomial see both."""
    pytest.importorskip("flint")
    v = [Fraction(1, 3), Fraction(-2, 7), Fraction(5, 11), Fraction(1)]
    Q = [[a * b for b in v] for a in v]  # rank one
    assert psd.charpoly_exact(Q).status == "psd"
    Q[2][2] -= Fraction(1, 10**30)
    assert psd.charpoly_exact(Q).status == "not_psd"
    v = psd.psd_exact_or_ball(Q)
    assert v.status == "not_psd" and v.pivot is not None  # the rejection names its pivot
