"""Vectorised Monte-Carlo: agreement with solve_ivp, divergence bookkeeping."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sosvv.f16.cases import build_case
from sosvv.f16.montecarlo import (
    SimModel,
    compare_with_paper_method,
    grid_samples,
    integrate,
    monte_carlo,
    random_samples,
)


def _ivp(model, x0, T, method):
    sol = solve_ivp(
        lambda t, x: model.field(t, x[:, None])[:, 0],
        (0.0, T),
        x0,
        method=method,
        rtol=1e-10,
        atol=1e-12,
    )
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.slow
def test_lqr_full_model_matches_solve_ivp(f16_case):
    cs = f16_case(1, "lqr")
    X0 = random_samples(cs.X0, 1, seed=1)
    XT, diverged, left, _ = integrate(cs.full_model, X0, step=1e-3)
    assert not diverged.any() and not left.any()
    for j in range(X0.shape[1]):
        np.testing.assert_allclose(
            XT[:, j], _ivp(cs.full_model, X0[:, j], 10.0, "DOP853"), atol=1e-9
        )


@pytest.mark.slow
@pytest.mark.parametrize("which", ["full_model", "poly_model"])
def test_mrac_stiff_weight_matches_radau(which, f16_case):
    # The W row (rate up to ~3e4 1/s) is split off and solved exactly with x frozen
    # (Strang). With b h >> 1 the splitting shows the known order reduction to
    # first order: halving the step halves the error.
    cs = f16_case(1, "mrac")
    model = getattr(cs, which)
    x0 = np.array([0.0, 8.0, -6.0, 0.0]) * np.array([1, np.pi / 180, np.pi / 180, 1])
    ref = _ivp(model, x0, 0.5, "Radau")
    errs = []
    for h in (1e-3, 5e-4):
        XT, *_ = integrate(model, x0[:, None], step=h, horizon=0.5)
        errs.append(np.abs(XT[:, 0] - ref))
    assert np.all(errs[0][:3] < 5e-5) and errs[0][3] < 5e-3  # rad, rad/s; |W| ~ 10
    assert errs[1][:3].max() < 0.7 * errs[0][:3].max()


def _toy(rate):
    return SimModel(
        name=f"x' = {rate} x",
        field=lambda t, X: rate * X,
        horizon=10.0,
        box=np.array([[-1.0, 1.0]]),
        cost=lambda X: X[0] ** 2,
    )


def test_divergence_and_leaving_the_box():
    X0 = np.array([[0.5, 1e-3, 0.0]])  # e^10 = 22026: diverges, leaves X, stays
    r = monte_carlo(_toy(1.0), X0, step=1e-2)
    assert r.n_diverged == 1 and r.n_left_box == 2 and np.isinf(r.max_cost)
    assert r.max_cost_finite == pytest.approx((1e-3 * np.exp(10.0)) ** 2, rel=1e-6)
    assert r.max_cost_in_box == 0.0  # only x0 = 0 stays in X
    r = monte_carlo(_toy(-1.0), X0, step=1e-2)
    assert r.n_diverged == 0 and r.n_left_box == 0
    assert r.max_cost == pytest.approx(0.25 * np.exp(-20), rel=1e-8)


def test_samples():
    box = np.array([[0.0, 0.0], [-1.0, 1.0], [2.0, 4.0]])
    g = grid_samples(box, [1, 3, 2])
    assert g.shape == (3, 6) and set(g[1]) == {-1.0, 0.0, 1.0} and set(g[2]) == {2.0, 4.0}
    r = random_samples(box, 100, seed=5)
    assert np.all((r >= box[:, :1]) & (r <= box[:, 1:]))
    np.testing.assert_array_equal(r, random_samples(box, 100, seed=5))


def test_speed_comparison_bookkeeping():
    # what is measured and how it is extrapolated; the speed-up itself is a figure of
    # benchmarks/budgets.py, not an assertion
    model = _toy(-1.0)
    X0 = np.linspace(-0.5, 0.5, 50)[None, :]
    c = compare_with_paper_method(model, X0, step=1e-2, baseline_seconds_of_flight=0.05)
    assert c.n_trajectories == 50 and c.measured_trajectories == 2 and c.measured_steps == 500
    assert c.baseline_step == 1e-4 and c.vectorised_step == 1e-2 and c.baseline_method == "euler"
    assert c.vectorised.n_trajectories == 50 and c.vectorised.n_diverged == 0
    assert c.vectorised.max_cost == pytest.approx(0.25 * np.exp(-20), rel=1e-8)
    assert c.vectorised_seconds == c.vectorised.cpu_seconds
    assert np.isfinite(c.baseline_seconds) and c.baseline_seconds >= 0
    if c.vectorised_seconds > 0:
        assert c.speedup == pytest.approx(c.baseline_seconds / c.vectorised_seconds)


def test_case_monte_carlo_helper(f16_case):
    cs = f16_case(1, "lqr")
    r = cs.monte_carlo("poly", grid=2, step=5e-3)
    assert r.n_trajectories == 4 and r.model == cs.poly_model.name
    assert r.max_cost == r.max_cost_in_box and 0 < r.max_cost < 1e-3
    with pytest.raises(ValueError):
        cs.monte_carlo("exact")


@pytest.mark.parametrize("sign, blows_up", [(-1.0, False), (1.0, True)])
def test_recovery_sign_in_closed_loop(sign, blows_up):
    # As printed (+k_w) the recovery term is positive feedback at 24000 1/s on W.
    cs = build_case(1, "mrac", recovery_sign=sign, check_points=500)
    x0 = np.array([[0.0], [0.0], [0.0], [1e-3]])
    XT, diverged, left, _ = integrate(cs.full_model, x0, step=1e-4, horizon=0.01)
    assert bool(diverged[0] or left[0]) is blows_up
    if not blows_up:
        assert abs(XT[3, 0]) < 1e-20  # decays at 24000 1/s (to the trim residual level)
