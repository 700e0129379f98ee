"""The one assembler (sosvv.relaxation.generic): the Gram-term value, planted programs, and
the value-function program against a column-by-column reference built with Poly arithmetic."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps

from sosvv.conic import SQRT2, svec_indices
from sosvv.nonpoly import vertices
from sosvv.poly import Poly, monomials, tau_window
from sosvv.problemfile import load_problem
from sosvv.relaxation.degrees import Degrees, value_basis
from sosvv.relaxation.generic import (GenericSOS, GramTerm, Identity, Mapped, Unknown, image_fix,
                                      image_identity, multipliers_for)
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.split import Split, SplitRelaxation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _poly(nv, terms):
    """Poly from {exponent tuple: coefficient}."""
    return Poly(np.array(list(terms), dtype=np.int64).reshape(-1, nv), np.array(list(terms.values())))


# ------------------------------------------------------------------ the Gram-term value
@pytest.mark.parametrize("gdeg, want", [(None, 3), (0, 3), (1, 2), (2, 2), (3, 1), (4, 1),
                                        (5, 0), (6, 0), (7, -1)])
def test_gram_basis_degree_is_d_minus_ceil_half_deg_g(gdeg, want):
    g = None if gdeg is None else _poly(2, {(0, gdeg): 1.0, (0, 0): 1.0})
    assert GramTerm.basis_degree(3, g) == want
    assert Degrees(3, 6, 0, 0).gram_degree(0 if g is None else g.degree) == want  # the same rule


def test_for_constraint_basis_and_none_when_nothing_fits():
    g = _poly(3, {(0, 1, 0): 1.0})  # degree 1 at order 2: basis degree 1
    t = GramTerm.for_constraint({"set": "X", "index": 0}, g, 2, 3, active=[1, 2])
    assert t.basis.tolist() == [[0, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert t.g is g and t.constraint == {"set": "X", "index": 0} and t.block == -1
    s0 = GramTerm.for_constraint(None, None, 2, 3)
    assert s0.g.exps.tolist() == [[0, 0, 0]] and s0.g.coefs.tolist() == [1.0]
    assert len(s0.basis) == 10  # all monomials of degree <= 2 in 3 variables
    assert GramTerm.for_constraint(None, _poly(3, {(0, 5, 0): 1.0}), 2, 3) is None


def test_facial_reduction_drops_the_constant_monomial():
    t = GramTerm.for_constraint(None, None, 2, 3, active=[1, 2], exclude_constant=True)
    assert [0, 0, 0] not in t.basis.tolist()
    assert len(t.basis) == len(monomials(3, 2, active=[1, 2])) - 1
    # a basis of degree 0 is the constant alone: nothing is left, no term
    g2 = _poly(3, {(0, 2, 0): -1.0, (0, 0, 0): 1.0})
    assert GramTerm.for_constraint(None, g2, 1, 3, active=[1, 2], exclude_constant=True) is None
    assert [m.constraint for m in multipliers_for([(None, None), ("g", g2)], 1, 3, [1, 2],
                                                  exclude_constant=True)] == [None]


def test_restricted_keeps_the_masked_monomials():
    t = GramTerm.for_constraint(None, None, 1, 2, active=[1])  # basis 1, z
    r = t.restricted([False, True])
    assert r.basis.tolist() == [[0, 1]] and r.g is t.g and r.constraint is None
    assert t.restricted([True, True]) is t
    assert t.restricted([False, False]) is None


def test_without_zero_rows_drops_the_numerically_zero_diagonal_only():
    t = GramTerm.for_constraint(None, None, 1, 3, active=[1, 2])  # basis 1, z1, z2
    Q = np.array([[1e-12, 0, 0], [0, 2.0, 0.5], [0, 0.5, -0.5]])
    red, Qr = t.without_zero_rows(Q, 1e-8)
    assert red.basis.tolist() == [[0, 1, 0], [0, 0, 1]]  # the constant goes; -0.5 is no zero row
    np.testing.assert_array_equal(Qr, Q[1:, 1:])
    eye = np.eye(3)
    same, Qs = t.without_zero_rows(eye, 1e-8)
    assert same is t and Qs is eye
    assert t.without_zero_rows(np.zeros((3, 3)), 1e-8) == (None, None)


# ------------------------------------------------------------------ planted programs
def test_planted_identity_program():
    # p(z) = u0 + u1 z;  p - 1 = s0 = [1 z] Q [1 z]'  on rows 1, z, z^2;  minimise 2 u1
    p = Unknown("p", np.array([[0, 0], [0, 1]]))
    rows = monomials(2, 2, active=[1])
    s0 = GramTerm.for_constraint(None, None, 1, 2, active=[1])
    ident = Identity("pos", "positive", rows, [image_identity(p)], Poly.constant(-1.0, 2), (s0,))
    g = GenericSOS(2, [p], [ident], {("p", 1): 2.0}, radix=4)
    want = np.array([[1, 0, -1, 0, 0], [0, 1, 0, -SQRT2, 0], [0, 0, 0, 0, -1.0]])
    np.testing.assert_array_equal(g.program.A.toarray(), want)
    np.testing.assert_array_equal(g.program.b, [1.0, 0, 0])
    np.testing.assert_array_equal(g.program.c, [0, 2.0, 0, 0, 0])
    assert g.program.cones.free == 2 and g.program.cones.psd == (2,)
    assert g.program.meta == {"kind": "generic"}
    # the identities are placed and numbered on copies; the given ones are left alone
    assert ident.row_offset == 0 and s0.block == -1 and g.identities[0].grams[0].block == 0


def test_planted_two_identities_rows_and_blocks_follow_the_given_order():
    a = Unknown("a", np.zeros((1, 2), dtype=np.int64))
    b = Unknown("b", np.array([[0, 1]]))
    rows = monomials(2, 2, active=[1])
    one = GramTerm.for_constraint(None, None, 1, 2, active=[1])
    ids = [Identity("I", "k", rows, [image_identity(b)], None, (one,)),
           Identity("J", "k", rows[:1], [image_identity(a, 3.0)], None,
                    (GramTerm.for_constraint(None, None, 0, 2),))]
    g = GenericSOS(2, [a, b], ids, {}, radix=4, meta={"kind": "test"})
    assert [o.row_offset for o in g.identities] == [0, 3]
    assert [t.block for o in g.identities for t in o.grams] == [0, 1]
    A = g.program.A.toarray()
    assert A.shape == (4, 2 + 3 + 1) and g.program.meta == {"kind": "test"}
    np.testing.assert_array_equal(A[3], [3.0, 0, 0, 0, 0, -1.0])  # 3 a = s (block 1, column 5)
    np.testing.assert_array_equal(A[1], [0, 1.0, 0, -SQRT2, 0, 0])  # z: b - sqrt2 Q01


def test_planted_mapped_polynomials_go_through_their_maps():
    # unknowns a (scalar) and u = u0 + u1 z; mapped p = a + 2 u1 z and q = u1 z (each
    # over the basis 1, z); identities p(z) - 3 = s0 on rows 1, z, z^2 and p - 2 q = 0 on 1, z
    a = Unknown("a", np.zeros((1, 2), dtype=np.int64))
    u = Unknown("u", np.array([[0, 0], [0, 1]]))
    basis = np.array([[0, 0], [0, 1]])
    P = Mapped("p", basis, sps.csr_matrix(np.array([[1.0, 0, 0], [0, 0, 2.0]])))
    Q = Mapped("q", basis, sps.csr_matrix(np.array([[0, 0, 0], [0, 0, 1.0]])))
    rows = monomials(2, 2, active=[1])
    s0 = GramTerm.for_constraint(None, None, 1, 2, active=[1])
    ids = [Identity("pos", "k", rows, [image_identity(P)], Poly.constant(-3.0, 2), (s0,)),
           Identity("eq", "k", rows[:2], [image_identity(P), image_identity(Q, -2.0)], None, ())]
    g = GenericSOS(2, [a, u], ids, {("a", 0): 1.0}, radix=4, mapped=[P, Q])
    want = np.array([[1.0, 0, 0, -1, 0, 0], [0, 0, 2, 0, -SQRT2, 0], [0, 0, 0, 0, 0, -1],
                     [1.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]])
    np.testing.assert_array_equal(g.program.A.toarray(), want)
    np.testing.assert_array_equal(g.program.b, [3.0, 0, 0, 0, 0])
    # 2 u1 z - 2 (u1 z) cancels exactly: no explicit zero is stored
    assert g.program.A.nnz == np.count_nonzero(want)
    x = np.array([0.5, 7.0, -1.5, 0, 0, 0])
    pz = g.unknown_poly(x, "p")
    assert pz.exps.tolist() == [[0, 0], [0, 1]] and pz.coefs.tolist() == [0.5, -3.0]
    np.testing.assert_array_equal(g.unknown_poly(x, "u").coefs, [7.0, -1.5])
    assert g.residual_norms(x) == pytest.approx({"pos": 2.5 + 3.0, "eq": 0.5})
    with pytest.raises(AssertionError, match="map"):
        GenericSOS(2, [a], ids, {}, radix=4, mapped=[P, Q])  # P's map wants 3 columns


@pytest.mark.parametrize("name, order", [("cubic1d", 2), ("piecewise2", 2), ("pendulum-sin", 2),
                                         ("vdp2", 3)])
def test_one_piece_split_program_is_the_unsplit_program(name, order):
    # one piece: one w polynomial (v itself, map = identity), no piece constraints, no gluing;
    # the split assembles the same identities as SOSRelaxation, through the mapped v
    prob = load_problem(EXAMPLES / f"{name}.toml")[0].normalized
    r, s = SOSRelaxation(prob, order), SplitRelaxation(prob, order, Split())
    assert s.v_basis.tolist() == r.v_basis.tolist()
    assert [o.kind for o in s.obligations] == [o.kind for o in r.obligations]
    assert [o.piece for o in s.obligations] == [0] * len(r.obligations)
    np.testing.assert_array_equal(s.program.A.toarray(), r.program.A.toarray())
    np.testing.assert_array_equal(s.program.b, r.program.b)
    np.testing.assert_array_equal(s.program.c, r.program.c)
    assert s.program.cones == r.program.cones
    x = np.random.default_rng(0).normal(size=r.program.cones.dim)
    sv, rv = s.recover(x).value_function, r.recover(x).value_function
    assert sv.exps.tolist() == rv.exps.tolist() and sv.coefs.tolist() == rv.coefs.tolist()


def test_split_time_gluing_is_v_p_minus_v_q_at_the_break():
    # two slabs cut at tau = 1/4: the glue identity's columns are those of v_p(1/4, z) minus
    # v_q(1/4, z), each through its piece's map (the slabs share no w)
    prob = load_problem(EXAMPLES / "cubic1d.toml")[0].normalized
    s = SplitRelaxation(prob, 2, Split(time=(Fraction(1, 4),)))
    glue = [o for o in s.obligations if o.kind == "time_glue"]
    assert [(o.piece, o.after) for o in glue] == [(0, 1)]
    ob = glue[0]
    A = s.program.A.toarray()[ob.row_offset: ob.row_offset + len(ob.rows), : s.nfree]
    vp, vq = (Mapped("v", s.v_basis, M) for M in s._maps)
    want = np.zeros_like(A)
    for v, sign in ((vp, 1.0), (vq, -1.0)):
        t = image_fix(v, 0, 0.25, sign)
        for e, i, c in zip(t.exps, t.index, t.coef):
            k = ob.rows.tolist().index(e.tolist())
            want[k] += c * v.map.toarray()[i]
    np.testing.assert_allclose(A, want, rtol=1e-15, atol=0)
    assert np.abs(A[:, 1:1 + len(s.terms[0].basis)]).sum() > 0  # slab 0's w
    assert np.abs(A[:, 1 + len(s.terms[0].basis):]).sum() > 0  # slab 1's w


# ------------------------------------------------------------------ the value-function program
def _reference(prob, order, rule):
    """A, b, c of the order-d SOS program, column by column with Poly arithmetic (docstring
    of sosvv.relaxation.sos): rows initial, terminal, cells x vertices; columns gamma, v, Grams."""
    deg = Degrees.for_problem(prob, order)
    nv = prob.nvars
    sv = list(range(1, nv))
    V = value_basis(prob, deg, rule)
    x_rows, tx_rows = monomials(nv, 2 * order, active=sv), monomials(nv, 2 * order)
    tset = prob.XT if prob.XT is not None else prob.X
    idents = [("initial", None, None, x_rows, [g.to_float() for g in prob.X0], sv),
              ("terminal", None, None, x_rows, [g.to_float() for g in tset], sv)]
    for j, cell in enumerate(prob.cells):
        for vx in vertices(cell.model_error):
            trivial = not V.any() and cell.running_cost.to_float().is_zero()
            gs = [tau_window(nv)] + [g.to_float() for g in prob.X + cell.region]
            idents.append(("cell", j, vx, tx_rows[:0] if trivial else tx_rows,
                           [] if trivial else gs, None))
    offs, off = [], 0
    for it in idents:
        offs.append(off)
        off += len(it[3])
    index = [{tuple(e): offs[k] + i for i, e in enumerate(it[3])} for k, it in enumerate(idents)]
    cols = []  # per column: {identity k: Poly}

    def field(j, vx):
        cell = prob.cells[j]
        f = cell.dynamics_float
        if vx is None:
            return f
        return [fi + Poly.constant(s * float(e), nv) for fi, s, e in zip(f, vx, cell.model_error)]

    cols.append({0: Poly.constant(1.0, nv)})
    for e in V:
        m = _poly(nv, {tuple(e): 1.0})
        col = {0: -m.substitute(0, 0.0), 1: m.substitute(0, 1.0)}
        for k, it in enumerate(idents[2:], start=2):
            if len(it[3]):
                col[k] = -m.lie(field(it[1], it[2]))
        cols.append(col)
    for k, (_, _, _, rows, gs, act) in enumerate(idents):
        if not len(rows):
            continue
        for g in [Poly.constant(1.0, nv)] + gs:
            bd = order - (g.degree + 1) // 2
            if bd < 0:
                continue
            B = monomials(nv, bd, active=act)
            for i, j in zip(*svec_indices(len(B))):
                w = 1.0 if i == j else SQRT2
                cols.append({k: _poly(nv, {tuple(B[i] + B[j]): -w}) * g})
    A = np.zeros((off, len(cols)))
    for c, col in enumerate(cols):
        for k, p in col.items():
            for e, v in zip(p.exps, p.coefs):
                A[index[k][tuple(e)], c] += v
    b = np.zeros(off)
    phi = prob.terminal_cost.to_float()
    for e, v in zip(phi.exps, phi.coefs):
        b[index[1][tuple(e)]] += v
    for k, it in enumerate(idents[2:], start=2):
        h = prob.cells[it[1]].running_cost.to_float()
        for e, v in zip(h.exps, h.coefs):
            if len(it[3]):
                b[index[k][tuple(e)]] += v
    c = np.zeros(len(cols))
    c[0] = 1.0
    return A, b, c


@pytest.mark.parametrize("name, order, rule", [
    ("cubic1d", 1, "uniform"),  # v constant: the cell identity 0 = 0 has no rows, no blocks
    ("cubic1d", 2, "lie"),
    ("piecewise2", 2, "uniform"),  # two cells with regions
    ("pendulum-sin", 2, "uniform"),  # a robust cell: one identity per model-error vertex
])
def test_value_function_program_equals_the_reference(name, order, rule):
    prob = load_problem(EXAMPLES / f"{name}.toml")[0].normalized
    r = SOSRelaxation(prob, order, rule)
    A, b, c = _reference(prob, order, rule)
    assert r.program.A.shape == A.shape
    np.testing.assert_allclose(r.program.A.toarray(), A, rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(r.program.A.toarray() != 0, A != 0)
    np.testing.assert_allclose(r.program.b, b, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(r.program.c, c)
    # the time multiplier of every cell identity is the one tau (1 - tau)
    tw = tau_window(prob.nvars)
    for ob in r.obligations:
        for mu in ob.multipliers:
            if mu.constraint == {"set": "time"}:
                assert ob.kind == "cell"
                assert mu.g.exps.tolist() == tw.exps.tolist() and mu.g.coefs.tolist() == tw.coefs.tolist()
    if name == "pendulum-sin":
        assert [o.vertex for o in r.obligations if o.kind == "cell"] == [(0, -1), (0, 1)]


def test_sets_take_one_normalisation_path():
    problem = load_problem(EXAMPLES / "cubic1d.toml")[0]
    again = problem.normalize_set(problem.X0.constraints(problem.symbols), "X0")
    assert [(p.exps, p.coefs) for p in again] == [(p.exps, p.coefs) for p in problem.normalized.X0]
