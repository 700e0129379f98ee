"""Certified at gamma*, not at gamma*(1 + 1e-3) (issue 12 item 3), with real Clarabel solves
of small problems whose value is known in closed form.

- x' = -x^3, X0 = [-1, 1], maximise x(1)^2: the value is 1/3 (from x0 = +-1); the order-3
  relaxation is tight, so the certified bound must lie in [1/3, 1/3 (1 + 1e-6)].
- x' = -x, X0 = [-1/2, 1/2], maximise 1 - x(1)^2: the worst case is the equilibrium x = 0,
  value 1. At gamma = 1 every obligation's slack is zero, so whole Gram blocks are forced to
  zero and the solver leaves them at +-1e-12: facial reduction (dropping those monomials)
  proves the first solve itself, far below the first back-off rung gamma*(1 + 1e-7).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sympy as sp

from sosvv import bound as B
from sosvv.bound import bound, facial_reduction, write_order_certificate
from sosvv.checker import verify_file
from sosvv.model import Box, Cell, Problem, State
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parent.parent


def equilibrium_problem() -> Problem:
    x, t = sp.symbols("x t")
    half = sp.Rational(1, 2)
    return Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x])],
                   X=Box({x: (-1, 1)}), X0=Box({x: (-half, half)}), terminal_cost=1 - x**2,
                   name="equilibrium")


def test_closed_form_value_is_certified_within_1e_6():
    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")  # max x(1)^2 = 1/3
    r = bound(problem, 3, solver="clarabel")
    assert r.certified == "proved", r.notes
    assert 1 / 3 <= r.certified_bound <= (1 / 3) * (1 + 1e-6)
    assert r.certified_excess is not None and r.certified_excess <= 1e-6


def test_forced_singular_gram_blocks_are_removed_by_facial_reduction(tmp_path):
    r = bound(equilibrium_problem(), 2, solver="clarabel")
    assert r.certified == "proved", r.notes
    assert r.attempt.startswith("first-solve + facial reduction"), r.attempt
    assert 1.0 <= r.certified_bound <= 1.0 + 1e-9  # the first rung would give 1 + 1e-7
    path = write_order_certificate(r, tmp_path / "eq.json")
    doc = json.loads(path.read_text("utf-8"))
    assert doc["solver"]["attempt"] == r.attempt
    kept = sum(len(m["basis"]) for ob in doc["certificate"]["obligations"]
               for m in ob["multipliers"])
    full = sum(len(mu.basis) for ob in r.relaxation.obligations for mu in ob.multipliers)
    assert kept < full  # the file holds the reduced bases ...
    rep = verify_file(str(path), levels=("A", "B"))
    assert rep.category == "proved", rep.to_text()  # ... and the checker proves them
    assert rep.level("A").gamma_proved_float == r.certified_bound


def test_without_facial_reduction_the_ladder_certifies_it(monkeypatch):
    monkeypatch.setattr(B, "FACE_TOL", 0.0)  # no diagonal is "numerically zero"
    r = bound(equilibrium_problem(), 2, solver="clarabel")
    assert r.certified == "proved" and r.attempt.startswith("back-off"), r.attempt
    assert 1.0 + 1e-8 <= r.certified_bound <= 1.0 + 1e-6


@pytest.mark.parametrize("tol", [1e-8, 1e-3])
def test_facial_reduction_drops_only_numerically_zero_rows(tol):
    r = bound(equilibrium_problem(), 2, solver="clarabel", margin=None, certify=False)
    red = facial_reduction(r.margin, tol)
    assert red is not None and "facial reduction" in red.attempt
    for ob_full, ob_red in zip(r.margin.solution.grams, red.solution.grams):
        reduced = {mu.constraint and tuple(sorted(mu.constraint.items())): (mu, Q)
                   for mu, Q in ob_red}
        for mu, Q in ob_full:
            d = abs(Q.diagonal())
            small = d <= tol * max(1.0, d.max())
            key = mu.constraint and tuple(sorted(mu.constraint.items()))
            if small.all():
                assert key not in reduced  # a numerically zero block is dropped whole
                continue
            mu2, Q2 = reduced[key]
            kept = [tuple(e) for e in mu2.basis]
            assert kept == [tuple(e) for e, s in zip(mu.basis, small) if not s]
            assert (Q2 == Q[~small][:, ~small]).all()  # the kept entries are the solver's


def test_projection_moves_a_solution_onto_the_identities_and_keeps_gamma():
    from sosvv.bound import project
    from sosvv.relaxation.sos import SOSRelaxation

    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")
    r = bound(problem, 3, solver="clarabel", margin=None, certify=False)
    P, x = r.relaxation.program, r.result.x
    y = project(r.relaxation, x)
    before, after = abs(P.A @ x - P.b).max(), abs(P.A @ y - P.b).max()
    assert after < before and after <= 1e-14
    assert y[SOSRelaxation.GAMMA] == x[SOSRelaxation.GAMMA]  # the bound is not touched
    assert abs(y - x).max() <= 100 * before  # a correction of the residual's size


def test_auto_falls_back_to_clarabel_when_csdp_stops_short(monkeypatch):
    """solver="auto": a CSDP first solve that is not OPTIMAL (as on the F-16 MRAC rows) is
    solved again by Clarabel, and that solve is what gets certified."""
    import dataclasses
    import shutil

    import pytest

    import sosvv.bound as B
    import sosvv.solvers.base as base
    from sosvv.solvers import Status

    if shutil.which("csdp") is None:
        pytest.skip("csdp not installed")
    monkeypatch.setattr(base, "choose_solver", lambda program, settings=None: ("csdp", "forced"))
    real = B.solve
    calls = []

    def solve(program, name, **kw):
        res = real(program, name, **kw)
        calls.append(name)
        if name == "csdp":  # pretend CSDP stopped short
            res = dataclasses.replace(res, status=Status.ALMOST_OPTIMAL)
        return res

    monkeypatch.setattr(B, "solve", solve)
    from sosvv.problemfile import load_problem

    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")
    r = B.bound(problem, 3)
    assert calls[:2] == ["csdp", "clarabel"]
    assert r.result.solver == "clarabel" and r.certified == "proved"
    assert 1 / 3 <= r.certified_bound <= (1 / 3) * (1 + 1e-6)


@pytest.mark.parametrize("rung", [0.3, 1.0])
def test_the_segment_to_a_far_rung_certifies_near_gamma_star(tmp_path, rung):
    # one rung far above gamma* (value 1/3): the proved margin solution is an interior point,
    # the first solve's solution (gamma*) a hair outside the cone; points of the segment
    # between them satisfy the identities, and the checker proves one within 1e-5 of 1/3
    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")
    far = bound(problem, 3, solver="clarabel", margin=(rung,), combine=False)
    assert far.certified == "proved" and far.certified_bound >= (1 / 3) * (1 + 0.9 * rung)
    r = bound(problem, 3, solver="clarabel", margin=(rung,))
    assert r.certified == "proved", r.notes
    assert r.attempt.startswith("first solve + ") and r.attempt.endswith(f"(back-off {rung:g})")
    assert 1 / 3 <= r.certified_bound <= (1 / 3) * (1 + 1e-5)
    assert r.certified_excess <= 1e-5 and r.backoff < 1e-5
    path = write_order_certificate(r, tmp_path / "segment.json")
    doc = json.loads(path.read_text("utf-8"))
    assert doc["solver"]["attempt"] == r.attempt
    rep = verify_file(str(path), levels=("A", "B"))  # the file, on its own, is proved
    assert rep.category == "proved", rep.to_text()
    assert rep.level("A").gamma_proved_float <= r.certified_bound


def test_combination_weights_follow_the_concave_smallest_eigenvalue():
    import numpy as np

    from sosvv.bound import combination_weights
    from sosvv.relaxation.sos import SOSSolution

    def sol(*blocks):
        return SOSSolution(0.0, None, [[(None, np.array(Q, dtype=float))] for Q in blocks], (), None)

    outside = sol([[1.0, 0.0], [0.0, -1e-10]], [[2.0]])  # a hair outside the cone
    inside = sol([[1.0, 0.0], [0.0, 1e-4]], [[1.0]])
    w = combination_weights(outside, inside, grid=(1e-7, 5e-7, 2e-6, 1e-3, 0.5))
    assert w == [2e-6, 1e-3, 0.5]  # lambda(theta) = -1e-10 (1 - theta) + 1e-4 theta > 0
    # above a threshold: lambda(theta) >= 1e-8 from theta ~ 1e-4 on
    assert combination_weights(outside, inside, grid=(1e-7, 5e-7, 2e-6, 1e-3, 0.5),
                               above=1e-8) == [1e-3, 0.5]
    # a first solve already a hair inside: every weight is positive, the threshold still picks
    hair = sol([[1.0, 0.0], [0.0, 3e-12]], [[2.0]])
    assert combination_weights(hair, inside, grid=(1e-9, 1e-7, 1e-6)) == [1e-9, 1e-7, 1e-6]
    assert combination_weights(hair, inside, grid=(1e-9, 1e-7, 1e-6), above=1e-11) == [1e-7, 1e-6]
    # a negated first solve: no point below theta = 1/2 is inside
    assert combination_weights(sol([[-1.0]]), sol([[1.0]]), grid=(0.1, 0.4)) == []
    # different block shapes (a facial reduction): no segment
    assert combination_weights(sol([[1.0]]), sol([[1.0, 0], [0, 1.0]])) == []
