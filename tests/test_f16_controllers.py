"""LQR baseline, Lyapunov P, MRAC law and the closed-loop fields."""

import numpy as np
import pytest
import sympy as sp

from sosvv.errors import ModelError
from sosvv.f16.controllers import (
    ALPHA_SYM,
    E_SYM,
    LYAPUNOV_WEIGHT,
    Q_SYM,
    T_SYM,
    W_SYM,
    Scenario,
    baseline,
    closed_loop,
    mrac_law,
    reference_state,
)
from sosvv.f16.plant import DEG, F16Options


def test_reference_matrix_is_hurwitz_with_reference_poles():
    b = baseline()
    np.testing.assert_array_equal(b.K1, [-10.0, -10.8756, -6.0565])
    ev = np.sort(b.eigenvalues.real)
    np.testing.assert_allclose(ev, [-67.67, -2.03, -0.735], atol=5e-3)
    assert np.all(np.abs(b.eigenvalues.imag) < 1e-12)


def test_non_hurwitz_gain_is_rejected():
    with pytest.raises(ModelError):
        baseline(K1=[0.0, 0.0, 0.0])  # integrator pole at 0


def test_lyapunov_solution_matches_reference():
    b = baseline()
    law = mrac_law(b)
    np.testing.assert_allclose(
        law.P,
        [[116.372, 87.402, -0.967], [87.402, 104.624, -1.016], [-0.967, -1.016, 0.733]],
        atol=6e-4,
    )
    np.testing.assert_allclose(law.PB, [-0.0050, -1.5618, -7.9737], atol=6e-5)
    res = b.A_r.T @ law.P + law.P @ b.A_r + LYAPUNOV_WEIGHT
    assert np.max(np.abs(res)) < 1e-9
    assert np.all(np.linalg.eigvalsh(law.P) > 0)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_recovery_sign(sign):
    law = mrac_law(baseline(), recovery_sign=sign)
    # At alpha = s = 0 the law is the leakage gamma * sign * k_w * W.
    assert law.rate(0.0, 0.0, 1.0) == pytest.approx(sign * 2000 * 12)
    with pytest.raises(ModelError):
        mrac_law(baseline(), recovery_sign=0.5)


def test_mrac_units():
    b = baseline()
    deg, rad = mrac_law(b, F16Options(mrac_units="deg")), mrac_law(b, F16Options(mrac_units="rad"))
    c = 180 / np.pi
    a, s, W = 0.01, 0.2, 3.0
    assert deg.rate(a, s, W) == pytest.approx(
        2000 * (c**2 * a * s - 12 * W - 1e-3 * c**2 * s**2 * W)
    )
    assert rad.rate(a, s, W) == pytest.approx(2000 * (a * s - 12 * W - 1e-3 * s**2 * W))


@pytest.mark.parametrize("controller", ["lqr", "mrac"])
@pytest.mark.parametrize(
    "sc",
    [Scenario(), Scenario(command=5 * DEG, effectiveness=0.4, disturbance=True, sideslip=True)],
)
def test_sympy_and_numpy_fields_agree(controller, sc):
    cl = closed_loop(controller, sc)
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.2, 0.2, (len(cl.symbols), 50))
    num = cl.numpy_field(saturate=False)(0.0, X)
    x_r = reference_state(cl.base, sc.command)(0.0)
    exprs = cl.sympy_field(disturbance_on=sc.disturbance, x_ref=list(x_r), saturate=False)
    f = sp.lambdify((T_SYM,) + cl.symbols, exprs, "numpy")
    sym = np.array([np.broadcast_to(v, X.shape[1]) for v in f(0.0, *X)])
    inside = np.abs(X[1]) <= cl.options.disturbance_halfwidth
    cols = inside if sc.disturbance else np.ones(X.shape[1], bool)
    np.testing.assert_allclose(sym[:, cols], num[:, cols], rtol=1e-10, atol=1e-10)
    assert set().union(*(e.free_symbols for e in exprs)) <= {E_SYM, ALPHA_SYM, Q_SYM, W_SYM}


def test_origin_is_equilibrium_of_case1():
    for controller in ("lqr", "mrac"):
        cl = closed_loop(controller)
        f = cl.numpy_field()(0.0, np.zeros((len(cl.symbols), 1)))
        assert np.max(np.abs(f)) < 1e-12


def test_reference_state_solves_the_reference_model():
    b = baseline()
    x_r = reference_state(b, 5 * DEG)
    h = 1e-6
    for t in (0.5, 3.0, 20.0):
        dx = (x_r(t + h) - x_r(t - h)) / (2 * h)
        np.testing.assert_allclose(dx, b.A_r @ x_r(t) + b.B_r * 5 * DEG, atol=1e-7)
    np.testing.assert_allclose(x_r(0.0), 0.0)
    assert x_r(200.0)[1] == pytest.approx(5 * DEG, rel=1e-9)  # alpha_r -> r


def test_unknown_controller_and_stray_law_arguments():
    with pytest.raises(ModelError):
        closed_loop("pid")
    with pytest.raises(ModelError):
        closed_loop("lqr", gamma=1.0)
