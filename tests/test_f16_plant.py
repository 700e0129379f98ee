"""F-16 plant: coefficient regression, trim, linearisation against the reference page."""

import math

import numpy as np
import pytest
import sympy as sp

from sosvv.errors import UnknownOptionError
from sosvv.f16.plant import (
    DEG,
    MORELLI_1998,
    F16Options,
    SympyBackend,
    aero_coefficients,
    linearise,
    short_period_rates,
    trim,
)


def test_morelli_digits():
    c = MORELLI_1998
    assert c["n"][0] == -5.159153  # not AeroBench's dropped digit -5.19153
    assert [len(c[k]) for k in "abfgmn"] == [7, 5, 6, 5, 8, 6]
    assert c["a"] == (
        -1.943367e-2,
        2.136104e-1,
        -2.903457e-1,
        -3.348641e-3,
        -2.060504e-1,
        6.988016e-1,
        -9.035381e-1,
    )
    assert c["b"] == (4.833383e-1, 8.644627, 1.131098e1, -7.422961e1, 6.075776e1)
    assert c["f"] == (-1.378278e-1, -4.211369, 4.775187, -1.026225e1, 8.399763, -4.354000e-1)
    assert c["g"] == (-3.054956e1, -4.132305e1, 3.292788e2, -6.848038e2, 4.080244e2)
    assert c["m"] == (
        -2.029370e-2,
        4.660702e-2,
        -6.012308e-1,
        -8.062977e-2,
        8.320429e-2,
        5.018538e-1,
        6.378864e-1,
        4.226356e-1,
    )
    assert c["n"] == (-5.159153, -3.554716, -3.598636e1, 2.247355e2, -4.120991e2, 2.411750e2)


def test_coefficient_formulas_at_a_point():
    a, d, b = 0.1, -0.05, 0.2
    _cx0, _cxq, cz0, _czq, cm0, cmq = aero_coefficients(a, d, b, MORELLI_1998)
    f = MORELLI_1998["f"]
    assert cz0 == pytest.approx(
        (f[0] + f[1] * a + f[2] * a**2 + f[3] * a**3 + f[4] * a**4) * (1 - b**2) + f[5] * d,
        rel=1e-14,
    )
    n = MORELLI_1998["n"]
    assert cmq == pytest.approx(sum(n[k] * a**k for k in range(6)), rel=1e-14)
    m = MORELLI_1998["m"]
    assert cm0 == pytest.approx(
        m[0]
        + m[1] * a
        + m[2] * d
        + m[3] * a * d
        + m[4] * d**2
        + m[5] * a**2 * d
        + m[6] * d**3
        + m[7] * a * d**2,
        rel=1e-14,
    )


@pytest.mark.parametrize(
    "xcg, alpha_deg, de_deg",
    [(0.35, 1.4326, -1.8107), (0.30, 1.5461, -2.8692), (0.0, 2.2417, -9.2549)],
)
def test_trim_matches_reference(xcg, alpha_deg, de_deg):
    tr = trim(F16Options(xcg=xcg))
    assert tr.residual < 1e-12
    assert tr.alpha / DEG == pytest.approx(alpha_deg, abs=1e-4)
    assert tr.elevator / DEG == pytest.approx(de_deg, abs=1e-4)


def test_trim_level_flight_gravity_option():
    tr = trim(F16Options(gravity_theta="alpha"))
    assert tr.residual < 1e-12
    assert tr.alpha != pytest.approx(trim().alpha, abs=1e-9)


def test_linearisation_matches_reference():
    lin = linearise(F16Options(xcg=0.35))
    np.testing.assert_allclose(lin.A, [[-1.14233, 0.90069], [0.88752, -1.08042]], atol=6e-6)
    np.testing.assert_allclose(lin.B, [-0.12218, -11.0421], atol=6e-5)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(lin.A).real), [-2.006, -0.217], atol=1e-3)


def test_linearisation_against_finite_differences():
    opts = F16Options()
    lin = linearise(opts)
    tr = lin.trim
    h = 1e-6

    def rates(a, q, d):
        return np.array(short_period_rates(a, q, d, 0.0, opts))

    fd_a = (rates(tr.alpha + h, 0, tr.elevator) - rates(tr.alpha - h, 0, tr.elevator)) / (2 * h)
    fd_d = (rates(tr.alpha, 0, tr.elevator + h) - rates(tr.alpha, 0, tr.elevator - h)) / (2 * h)
    np.testing.assert_allclose(lin.A[:, 0], fd_a, rtol=1e-7)
    np.testing.assert_allclose(lin.B, fd_d, rtol=1e-7)


def test_linear_elevator_option_keeps_the_linearisation():
    full, lin = linearise(F16Options()), linearise(F16Options(elevator="linear"))
    np.testing.assert_allclose(full.A, lin.A, rtol=1e-12)
    np.testing.assert_allclose(full.B, lin.B, rtol=1e-12)


@pytest.mark.parametrize(
    "order, sin_err, cos_err", [(1, 2.4e-2, 3.1e-3), (3, 3.3e-4, 2.8e-5), (5, 2.1e-6, 1.4e-7)]
)
def test_taylor_trig_errors(order, sin_err, cos_err):
    a = sp.Symbol("a")
    opts = F16Options(trig="taylor", taylor_order=order)
    from sosvv.f16.plant import _trig

    s, c = _trig(a, opts, SympyBackend)
    xs = np.linspace(-30 * DEG, 30 * DEG, 2001)
    es = np.max(np.abs(sp.lambdify(a, s)(xs) - np.sin(xs)))
    ec = np.max(np.abs(sp.lambdify(a, c)(xs) - np.cos(xs)))
    assert es == pytest.approx(sin_err, rel=0.05)
    assert ec == pytest.approx(cos_err, rel=0.05)


def test_options_are_strict():
    with pytest.raises(UnknownOptionError):
        F16Options(trig="chebyshev")
    with pytest.raises(TypeError):
        F16Options().replace(no_such_field=1)
    assert F16Options().replace(xcg=0.3).xcg == 0.3
    assert math.isclose(F16Options().elevator_limit, 25 * DEG)
