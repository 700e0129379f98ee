"""Core: known answers, primal = dual, monotone orders, kernel laws, typed errors."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp
from hypothesis import given, settings, strategies as st

from sosvv.bound import bound
from sosvv.conic import smat, svec
from sosvv.errors import (
    CellPartitionError,
    DimensionError,
    ForeignSymbolError,
    ModelError,
    NotPolynomialError,
    OrderError,
    UnboundedSetError,
    UnknownOptionError,
)
from sosvv.model import Box, Cell, Problem, Semialgebraic, State
from sosvv.poly import Poly
from sosvv.relaxation.moment import MomentRelaxation
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.solvers import solve

t, x, y = sp.symbols("t x y")
TOL = 1e-6


def cubic(T=1.0):
    return Problem(states=[State(x)], time=t, horizon=T, cells=[Cell([-x**3])],
                   X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="cubic")


def linear2():
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    c = np.array([1.0, 0.5])
    T = 0.5
    f = [A[0, 0] * x + A[0, 1] * y, A[1, 0] * x + A[1, 1] * y]
    p = Problem(states=[State(x), State(y)], time=t, horizon=T, cells=[Cell(f)],
                X=Box({x: (-2, 2), y: (-2, 2)}), X0=Box({x: (-1, 1), y: (-1, 1)}),
                terminal_cost=(c[0] * x + c[1] * y) ** 2, name="linear2")
    true = np.abs(sla.expm(A.T * T) @ c).sum() ** 2
    return p, true


def piecewise():
    return Problem(states=[State(x)], time=t, horizon=1.0,
                   cells=[Cell([-x], [x], "right"), Cell([-2 * x], [-x], "left")],
                   X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="pw")


# ---------------------------------------------------------------- known answers
def test_linear_system_known_answer_and_gap_per_order():
    p, true = linear2()
    gaps = {}
    prev = math.inf
    for d in (1, 2, 3, 4):
        r = bound(p, d, margin=None)
        assert r.status.converged
        assert r.dual_bound >= true * (1 - TOL)  # an upper bound
        assert r.dual_bound <= prev * (1 + TOL)  # never increases with the order
        prev = r.dual_bound
        gaps[d] = (r.dual_bound - true) / true
    assert gaps[4] < 0.05, gaps  # approaches the true maximum
    assert gaps[4] < gaps[1]


def test_cubic_decay_known_answer():
    # x(T) = x0 / sqrt(1 + 2 x0^2 T): max x(T)^2 = 1 / (1 + 2T)
    for T in (1.0, 0.5):
        true = 1 / (1 + 2 * T)
        r = bound(cubic(T), 4, margin=None)
        assert r.dual_bound >= true * (1 - TOL)
        assert abs(r.dual_bound - true) / true < 1e-4


def test_piecewise_two_cells_by_hand():
    # x0 >= 0: x(1) = x0/e ; x0 < 0: x(1) = x0/e^2 -> max x(1)^2 = e^-2
    true = math.exp(-2)
    r = bound(piecewise(), 3, margin=None)
    assert r.dual_bound >= true * (1 - TOL)
    assert abs(r.dual_bound - true) / true < 1e-4


# --------------------------------------------------------------- primal = dual
@pytest.mark.parametrize("make,order", [(cubic, 3), (piecewise, 2), (lambda: linear2()[0], 2)])
def test_primal_moment_program_equals_dual_sos(make, order):
    prob = make().normalized
    sos = solve(SOSRelaxation(prob, order).program)
    mom = solve(MomentRelaxation(prob, order).program)
    assert sos.status.converged and mom.status.converged
    assert abs(sos.primal_objective - mom.dual_objective) <= 1e-6 * max(1, abs(sos.primal_objective))
    # and both clarabel routes agree on the SOS program
    mom_form = solve(SOSRelaxation(prob, order).program, settings={"form": "moment"})
    assert abs(mom_form.dual_objective - sos.primal_objective) <= 1e-6 * max(1, abs(sos.primal_objective))


def test_moment_and_sos_programs_have_equal_sizes():
    prob = piecewise().normalized
    a = SOSRelaxation(prob, 3).program
    b = MomentRelaxation(prob, 3).program
    assert a.shape == b.shape
    assert sorted(a.cones.psd) == sorted(b.cones.psd)


def test_margin_solution_has_positive_gram_eigenvalues():
    r = bound(cubic(), 3, margin=1e-3)
    assert r.margin is not None
    assert r.margin.gamma > r.dual_bound
    eigs = [np.linalg.eigvalsh(Q)[0] for ob in r.margin.solution.grams for _, Q in ob if Q.size]
    assert min(eigs) > 0


def test_degrees_follow_gloptipoly_convention():
    p, _ = linear2()
    rel = SOSRelaxation(p.normalized, 3)
    assert rel.degrees.value_function == 6  # 2d + 1 - deg f with deg f = 1
    rel = SOSRelaxation(cubic().normalized, 3)
    assert rel.degrees.value_function == 4  # 2*3 + 1 - 3
    rel = SOSRelaxation(cubic().normalized, 1)
    assert rel.degrees.value_function == 0  # constant v: the bound is max phi on X
    quintic = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x**5])],
                      X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2)
    with pytest.raises(OrderError):
        SOSRelaxation(quintic.normalized, 1)


# ------------------------------------------------------------------ kernel laws
polys = st.lists(
    st.tuples(st.tuples(*[st.integers(0, 3)] * 3), st.integers(-5, 5)), min_size=1, max_size=6
)


def mk(terms):
    e = np.array([a for a, _ in terms])
    c = np.array([float(b) for _, b in terms])
    return Poly(e, c)


@settings(max_examples=40, deadline=None)
@given(polys, polys, polys, polys)
def test_lie_derivative_linear_and_leibniz(a, b, f1, f2):
    p, q = mk(a), mk(b)
    field = [mk(f1), mk(f2)]
    pts = np.random.default_rng(0).uniform(-1, 1, (7, 3))
    lin = (p + q * 3.0).lie(field)
    np.testing.assert_allclose(lin(pts), p.lie(field)(pts) + 3 * q.lie(field)(pts), atol=1e-8)
    leib = (p * q).lie(field)
    np.testing.assert_allclose(leib(pts), (p.lie(field) * q + p * q.lie(field))(pts), atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(polys, polys)
def test_kernel_agrees_with_sympy(a, b):
    p, q = mk(a), mk(b)
    s = sp.symbols("a b c")
    prod = sp.expand(p.to_sympy(s) * q.to_sympy(s))
    back = Poly.from_sympy(prod, s)
    pts = np.random.default_rng(1).uniform(-1, 1, (5, 3))
    np.testing.assert_allclose((p * q)(pts), back(pts), atol=1e-8)
    np.testing.assert_allclose(p.diff(1)(pts), Poly.from_sympy(sp.diff(p.to_sympy(s), s[1]), s)(pts), atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 7), st.integers(0, 10**6))
def test_svec_smat_round_trip(n, seed):
    M = np.random.default_rng(seed).normal(size=(n, n))
    M = M + M.T
    np.testing.assert_allclose(smat(svec(M)), M)
    N = np.random.default_rng(seed + 1).normal(size=(n, n))
    N = N + N.T
    assert abs(svec(M) @ svec(N) - np.trace(M @ N)) < 1e-9


def test_normalisation_is_exact_and_reported_in_user_units():
    p = Problem(states=[State(x, "deg")], time=t, horizon=10.0, cells=[Cell([-0.1 * x])],
                X=Box({x: (-10, 30)}), X0=Box({x: (0, 1)}), terminal_cost=x, name="scaled")
    n = p.normalized
    assert n.offsets == [10] and n.scales == [20] and n.horizon == 10
    # dz/dtau = T/s * f(c + s z) = 10/20 * (-0.1)(10 + 20 z) = -0.5 - z  (0.1 taken exactly as a dyadic)
    f = n.cells[0].dynamics[0].to_float()
    np.testing.assert_allclose(f(np.array([[0.3, 0.25]])), [-0.5 - 0.25], rtol=1e-12)
    np.testing.assert_allclose(n.to_user([0.5]), [20.0])


# ------------------------------------------------------------------ bad input
def base(**kw):
    args = dict(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x])],
                X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=x**2)
    args.update(kw)
    return Problem(**args)


@pytest.mark.parametrize("kw,err,word", [
    # sin, cos, exp, tanh and division are modelled (sosvv.nonpoly); other functions are not
    (dict(cells=[Cell([sp.log(x + 2)])]), NotPolynomialError, "not a polynomial"),
    (dict(cells=[Cell([-x * y])]), ForeignSymbolError, "y"),
    (dict(terminal_cost=x * t), ForeignSymbolError, "t"),
    (dict(cells=[Cell([-x, x])]), DimensionError, "2 dynamics components"),
    (dict(X=Semialgebraic([x])), UnboundedSetError, "state x"),
    (dict(X=Semialgebraic([1 - x**2 - y**2])), ForeignSymbolError, "y"),
    (dict(X=Semialgebraic([1 - x**3])), UnboundedSetError, "state x"),
    (dict(cells=[Cell([-x], [x - 0.1]), Cell([-x], [-x])]), CellPartitionError, "uncovered"),
    (dict(cells=[Cell([-x], [x + 0.5]), Cell([-x], [-x + 0.5])]), CellPartitionError, "overlap"),
    (dict(horizon=-1.0), ModelError, "horizon"),
    (dict(X0=Box({y: (0, 1)})), ModelError, "unknown state"),
    (dict(cells=[Cell([-1 / x])]), NotPolynomialError, "divisor must stay away from zero"),
])
def test_bad_input_gets_typed_error(kw, err, word):
    with pytest.raises(err) as exc:
        base(**kw)
    assert word in str(exc.value)


def test_semialgebraic_ball_bounds_states():
    p = base(X=Semialgebraic([4 - x**2]))
    assert p.bounds[x] == (-2.0, 2.0)


def test_unknown_solver_and_setting_raise():
    prog = SOSRelaxation(cubic().normalized, 2).program
    with pytest.raises(UnknownOptionError):
        solve(prog, "nosuchsolver")
    with pytest.raises(UnknownOptionError):
        solve(prog, "clarabel", settings={"nosuchsetting": 1})
    with pytest.raises(UnknownOptionError):
        bound(cubic(), 2, primal="sideways")
