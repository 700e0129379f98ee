"""Least-squares polynomial models: planted polynomials, error reporting."""

import numpy as np
import pytest
import sympy as sp

from sosvv.errors import ModelError
from sosvv.f16.fit import fit_rows

x, y, z = sp.symbols("x y z")


def test_planted_cubic_is_recovered():
    box = np.array([[-2.0, 1.0], [0.5, 3.0], [-1.0, 1.0]])
    planted = [1 + 2 * x - 3 * x * y * z + 0.5 * y**3, x**2 - z]
    f = sp.lambdify((x, y, z), planted, "numpy")
    fit = fit_rows(
        lambda X: np.array([np.broadcast_to(v, X.shape[1]) for v in f(*X)]),
        box,
        3,
        (x, y, z),
        source="planted",
        check_points=2000,
    )
    for row, p in zip(fit.rows, planted):
        assert row.max_error < 1e-10
        diff = sp.Poly(sp.expand(row.polynomial - p), x, y, z)
        assert max(abs(float(c)) for c in diff.coeffs()) < 1e-9
    assert fit.name == "poly deg 3 LS fit of planted"


def test_error_is_reported_and_shrinks_with_degree():
    box = np.array([[-1.0, 1.0], [-1.0, 1.0]])

    def f(X):
        return np.array([np.sin(3 * X[0]) * np.exp(X[1])])

    errs = [
        fit_rows(f, box, d, (x, y), source="sin", check_points=2000).rows[0].max_error
        for d in (1, 3, 5)
    ]
    assert errs[0] > errs[1] > errs[2] > 0
    # The reported maximum is attained at the reported point.
    fit = fit_rows(f, box, 3, (x, y), source="sin", check_points=2000)
    r = fit.rows[0]
    p = sp.lambdify((x, y), r.polynomial)
    pt = r.argmax_error
    assert abs(p(*pt) - f(np.array(pt)[:, None])[0, 0]) == pytest.approx(r.max_error, rel=1e-9)


def test_bad_arguments():
    box = np.array([[-1.0, 1.0]])
    with pytest.raises(ModelError):
        fit_rows(lambda X: X, box, 0, (x,), source="s")
    with pytest.raises(ModelError):
        fit_rows(lambda X: X, box, 2, (x, y), source="s")
    with pytest.raises(ModelError):
        fit_rows(lambda X: X, np.array([[1.0, 1.0]]), 2, (x,), source="s")
