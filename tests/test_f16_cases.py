"""The three cases x two controllers: the specifications build, validate and
agree with their own simulation models."""

import math

import numpy as np
import pytest
import sympy as sp

from sosvv.errors import ModelError
from sosvv.f16.cases import CASES, CONTROLLERS, PAPER, build_case
from sosvv.f16.controllers import ALPHA_SYM, T_SYM
from sosvv.f16.plant import DEG
from sosvv.model import Problem

@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_case_builds_and_validates(case, controller, f16_case):
    cs = f16_case(case, controller)
    p = cs.problem
    assert isinstance(p, Problem)
    n = 4 if controller == "mrac" else 3
    assert len(p.symbols) == n and cs.X.shape == (n, 2) and cs.X0.shape == (n, 2)
    assert np.all(cs.X0[:, 0] >= cs.X[:, 0]) and np.all(cs.X0[:, 1] <= cs.X[:, 1])
    assert p.horizon == (30.0 if case == 3 else 10.0)
    expected_cells = {1: 1, 2: 3, 3: 3 if controller == "mrac" else 1}[case]
    assert len(p.cells) == expected_cells
    r = 5 * DEG if case == 3 else 0.0
    assert sp.simplify(p.terminal_cost - (r - ALPHA_SYM) ** 2) == 0
    norm = p.normalized
    assert norm.nstates == n
    assert norm.max_dynamics_degree == 3
    assert cs.paper is PAPER[case, controller] and set(cs.paper.bounds) == {1, 2, 3, 4, 5}
    for c in cs.cells:
        assert c.plant_fit.degree == 3 and "full model" in c.plant_fit.source
    assert set(cs.fit_error) == {"alpha", "q"} and all(v > 0 for v in cs.fit_error.values())
    assert "poly deg 3" in cs.poly_model.name and "full model" in cs.full_model.name


@pytest.mark.parametrize("case", [1, 3])
def test_order_one_paper_bound_is_the_trivial_box_bound(case, f16_case):
    # The paper's order-1 bound is max over X of (r - alpha)^2: rad^2, r = 5 deg.
    cs = f16_case(case, "lqr")
    r = cs.command
    trivial = max((r - cs.X[1, 0]) ** 2, (r - cs.X[1, 1]) ** 2)
    assert trivial == pytest.approx(cs.paper.bounds[1], rel=2e-5)


@pytest.mark.parametrize("case, controller", [(1, "mrac"), (2, "lqr"), (3, "mrac")])
def test_poly_model_is_the_problems_dynamics(case, controller, f16_case):
    cs = f16_case(case, controller)
    rng = np.random.default_rng(3)
    X = cs.X[:, :1] + (cs.X[:, 1:] - cs.X[:, :1]) * rng.random((len(cs.symbols), 8))
    for t in (0.5, 5.0, 20.0):
        if t > cs.horizon:
            continue
        got = cs.poly_model.field(t, X)
        for k in range(X.shape[1]):
            pt = {T_SYM: t, **dict(zip(cs.symbols, X[:, k]))}
            cell = next(c for c in cs.cells if all(float(g.subs(pt)) >= 0 for g in c.region))
            want = [float(f.subs(pt)) for f in cell.dynamics]
            np.testing.assert_allclose(got[:, k], want, rtol=1e-9, atol=1e-9)


def test_case2_cells_and_disturbance(f16_case):
    cs = f16_case(2, "lqr")
    hw = cs.options.disturbance_halfwidth
    assert [c.name for c in cs.cells] == ["alpha<-hw", "|alpha|<=hw", "alpha>hw"]
    # The middle cell's fit sees the disturbance: alpha' differs from the outer fit's at alpha = 0.
    mid, out = cs.cells[1].plant_fit, cs.cells[2].plant_fit
    assert mid.box[1].tolist() == [-hw, hw] and out.box[1].tolist() == [hw, cs.X[1, 1]]


def test_case3_reference_fit(f16_case):
    cs = f16_case(3, "mrac")
    assert [c.reference.interval for c in cs.cells] == [(0.0, 3.0), (3.0, 9.0), (9.0, 30.0)]
    for c in cs.cells:
        assert max(c.reference.max_error) < 3e-2  # rad (e_int_r, alpha_r, q_r), degree 1
    # The last cell's fitted alpha_r is close to r = 5 deg at t = 30.
    a_r = float(cs.cells[2].reference.polynomials[1].subs(T_SYM, 30.0))
    assert a_r == pytest.approx(5 * DEG, abs=1e-3)


def test_stiffness_of_the_weight_row_is_measured(f16_case):
    cs = f16_case(1, "mrac")
    # Normalised W row: (T / w_bound) * gamma * ... ; the self-term alone is T gamma k_w.
    assert cs.stiffness["W"] >= 10.0 * 2000 * 12
    assert cs.stiffness["W"] > 1e3 * max(cs.stiffness[k] for k in ("e_int", "alpha", "q"))


def test_bad_case_and_controller():
    with pytest.raises(ModelError):
        build_case(4, "lqr")
    with pytest.raises(ModelError):
        build_case(1, "pid")
    assert math.isinf(PAPER[3, "lqr"].monte_carlo_max)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_order_one_solve_gives_the_box_bound(case, controller, f16_case):
    from sosvv.bound import bound

    cs = f16_case(case, controller)
    r = bound(cs.problem, 1, margin=None)
    trivial = max((cs.command - cs.X[1, 0]) ** 2, (cs.command - cs.X[1, 1]) ** 2)
    assert r.dual_bound == pytest.approx(trivial, rel=1e-5)


@pytest.mark.slow
def test_case1_lqr_low_orders_decrease_and_stay_above_monte_carlo(f16_case):
    from sosvv.bound import bound

    cs = f16_case(1, "lqr")
    b2, b3 = (bound(cs.problem, d, margin=None).dual_bound for d in (2, 3))
    mc = cs.monte_carlo("poly", grid=2, step=5e-3)
    assert mc.n_left_box == 0
    assert cs.paper.bounds[1] > b2 > b3 > mc.max_cost_in_box


def test_anchored_fit_keeps_the_trim_equilibrium_exactly(f16_case):
    cs = f16_case(1, "lqr", "anchored")
    prob = cs.problem.normalized
    f0 = [p.to_float()(np.zeros((1, prob.nvars)))[0] for p in prob.cells[0].dynamics]
    assert f0 == [0.0, 0.0, 0.0]


def test_case3_variant_names_boxes_and_errors(f16_case):
    from sosvv.errors import ProblemFileError
    from sosvv.f16.cases import SIDESLIP_DEG, variant_kwargs
    from sosvv.regenerate import load_source

    kw = variant_kwargs(["sideslip-deg", "eint=20"])
    assert kw["options"].sideslip == SIDESLIP_DEG and kw["eint_bound"] == 20.0
    cs = f16_case(3, "lqr", "sideslip-deg", "eint=20")
    assert cs.problem.name == "f16-case3-lqr-sideslip-deg-eint20"
    lo, hi = cs.problem.X.bounds[cs.problem.states[0].symbol]
    assert math.isclose(hi, 20 * DEG) and math.isclose(lo, -20 * DEG)
    # the default problem keeps its name: committed certificates stay valid
    assert f16_case(3, "lqr").problem.name == "f16-case3-lqr"
    p = load_source("f16:3:lqr:sideslip-deg:eint=20", None)
    assert p.name == cs.problem.name
    for bad in ("f16:3:lqr:sideways", "f16:3:lqr:eint=wide", "f16:4:lqr"):
        with pytest.raises(ProblemFileError):
            load_source(bad, None)
    with pytest.raises(ModelError, match="eint_bound"):
        build_case(3, "lqr", eint_bound=0.0)


@pytest.mark.slow
def test_case3_in_degrees_with_a_wider_eint_box_stays_in_X(f16_case):
    """The variant that makes case 3 meaningful: the fitted LQR model tracks 5 deg
    from every grid state without leaving X (literal reading: every one leaves)."""
    cs = f16_case(3, "lqr", "sideslip-deg", "eint=20")
    mc = cs.monte_carlo("poly", grid=3, step=5e-3)
    assert mc.n_left_box == 0 and mc.max_cost < 1e-12


def test_poly_field_is_defined_just_past_the_last_time_cell(f16_case):
    """RK4's last stage can land at t = T + ulp; the field must not turn NaN there
    (it did, and every Monte-Carlo trajectory of case 3 MRAC 'diverged' at step 1e-3)."""
    cs = f16_case(3, "mrac")
    X = np.zeros((4, 3))
    X[1] = [0.0, 0.01, -0.01]
    T = cs.problem.horizon
    at_T = cs.poly_model.field(T, X)
    past = cs.poly_model.field(np.nextafter(T, 2 * T), X)
    assert np.isfinite(past).all() and np.allclose(past, at_T, rtol=1e-9, atol=1e-12)
