"""Shared fixtures of the test suite.

- Hypothesis runs without its per-example deadline (a wall-clock limit: it fails on a
  loaded machine); ``tests/test_no_timing.py`` checks that it stays off.
- ``f16_case(case, controller, *variant)``: the F-16 specifications, built once per
  session (each build fits the plant and samples its errors: 1-3 s apiece).
- ``fake_solvers``: the test-only solver back-ends of ``tests/fakes.py``, registered for
  one test.
"""

from __future__ import annotations

import pytest
from hypothesis import settings

settings.register_profile("sosvv", deadline=None)
settings.load_profile("sosvv")

# The check sample of the fits: only the sampled fit errors (cs.fit_error, which the
# tests only require to be positive) depend on it.
F16_CHECK_POINTS = 2000


@pytest.fixture(scope="session")
def f16_case():
    """``f16_case(case, controller, *variant)`` -> :func:`sosvv.f16.cases.build_case`'s
    specification (``check_points=F16_CHECK_POINTS``; variant tokens as in the manifest
    sources ``f16:CASE:CONTROLLER:TOKEN...``: ``anchored``, ``sideslip-deg``, ``eint=N``),
    built once per session. Callers must not modify it. Tests that need other options
    (e.g. MRAC law arguments) build their own."""
    from sosvv.f16.cases import build_case, variant_kwargs

    cache = {}

    def get(case: int, controller: str, *variant: str):
        key = (case, controller, variant)
        if key not in cache:
            cache[key] = build_case(case, controller, check_points=F16_CHECK_POINTS,
                                    **variant_kwargs(list(variant)))
        return cache[key]

    return get


@pytest.fixture
def fake_solvers(monkeypatch):
    """Register the fake back-ends (tests/fakes.py) in ``sosvv.solvers.SOLVERS`` for one
    test; returns the call log (``.calls``)."""
    import fakes
    from sosvv.solvers import base

    base._register_all()
    log = fakes.FakeLog()
    for name, backend in fakes.backends(log).items():
        monkeypatch.setitem(base.SOLVERS, name, backend)
    return log
