"""Emptiness is the same claim at every order (sosvv.bound.EMPTY_PROBE_ORDER): a high order
first solves order 2, and when that proves that no trajectory from X0 stays in X, the order-2
certificate, lifted into the high order's program, is what the checker is asked to prove.

- x' = 1 from |x0| <= 0.1 on X = [-1, 1], T = 1.5: every trajectory reaches x0 + 1.5 > 1, so
  none stays in X (closed form); order 2 proves it, and so does the lifted order-5 file,
  checked on its own from the file.
- A problem with trajectories in X (x' = -x^3, the value 1/3) gets the same bound with the
  probe as without it: the probe only ever replaces a solve by a proof of emptiness.
- Lifting needs nesting: an order-4 solution does not lift into order 2.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sympy as sp

from sosvv import bound as B
from sosvv.bound import bound, lift_solution, write_order_certificate
from sosvv.checker import ConclusionCode, verify_file
from sosvv.model import Box, Cell, Problem, State
from sosvv.problemfile import load_problem
from sosvv.relaxation.sos import SOSRelaxation

ROOT = Path(__file__).resolve().parent.parent
t, x = sp.symbols("t x")


def drift() -> Problem:
    return Problem(states=[State(x)], time=t, horizon=1.5, cells=[Cell([sp.Integer(1)])],
                   X=Box({x: (-1, 1)}), X0=Box({x: (-0.1, 0.1)}), terminal_cost=x**2,
                   name="drift")


@pytest.fixture
def probe_small(monkeypatch):
    """Probe at every order above 2 (the default only probes above Gram 35)."""
    monkeypatch.setattr(B, "EMPTY_PROBE_GRAM", 0)


def test_order_2_proof_of_emptiness_is_lifted_and_proved_from_the_file(probe_small, tmp_path):
    r = bound(drift(), 5, solver="clarabel")
    assert r.empty and r.certified == "proved", r.notes
    assert r.solved_order == 2 and r.order == 5
    assert r.attempt == "order-2 certificate lifted to order 5"
    assert r.relaxation.degrees.order == 5
    path = write_order_certificate(r, tmp_path / "lifted.json")
    doc = json.loads(path.read_text("utf-8"))
    assert doc["solver"]["solved_order"] == "2"
    assert doc["solver"]["attempt"] == r.attempt
    # the file's Gram bases are the order-2 monomials: fewer than the order-5 program's
    kept = sum(len(m["basis"]) for ob in doc["certificate"]["obligations"]
               for m in ob["multipliers"])
    full = sum(len(mu.basis) for ob in r.relaxation.obligations for mu in ob.multipliers)
    assert 0 < kept < full
    rep = verify_file(path)
    assert rep.category == "proved", rep.to_text()
    assert rep.concludes(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)
    assert rep.proved_bound_float == r.certified_bound < -1


def test_lifted_point_satisfies_the_high_order_identities(probe_small):
    low = bound(drift(), 2, solver="clarabel")
    assert low.empty and low.certified == "proved"
    high = SOSRelaxation(low.relaxation.problem, 4)
    sol, x4 = lift_solution(high, low.margin.solution)
    # the same residual as the order-2 point: the extra rows are exactly zero on both sides
    r2 = low.relaxation.residuals(low.margin.x)
    r4 = high.residuals(x4)
    assert abs(r4).max() == pytest.approx(abs(r2).max(), rel=1e-9, abs=1e-15)
    assert sol.gamma == low.margin.solution.gamma
    terms = lambda v: {tuple(e): c for e, c in zip(v.exps.tolist(), v.coefs) if c != 0}  # noqa: E731
    assert terms(sol.value_function) == terms(low.margin.solution.value_function) != {}


def test_lifting_needs_nested_programs():
    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")
    r4 = bound(problem, 4, solver="clarabel", probe_empty=False)
    low = SOSRelaxation(r4.relaxation.problem, 2)
    assert lift_solution(low, r4.margin.solution) is None


def test_probe_leaves_a_problem_with_trajectories_alone(probe_small):
    problem, _ = load_problem(ROOT / "examples" / "cubic1d.toml")  # max x(1)^2 = 1/3
    with_probe = bound(problem, 4, solver="clarabel")
    without = bound(problem, 4, solver="clarabel", probe_empty=False)
    assert not with_probe.empty and with_probe.solved_order is None
    assert with_probe.certified == without.certified == "proved"
    assert with_probe.certified_bound == without.certified_bound
    assert with_probe.attempt == without.attempt


def test_probe_can_be_turned_off(probe_small):
    r = bound(drift(), 3, solver="clarabel", probe_empty=False)
    assert r.empty and r.certified == "proved" and r.solved_order is None
    assert "lifted" not in (r.attempt or "")
