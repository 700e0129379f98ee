"""Proved refutation: when no trajectory from X0 stays in X, the SOS program is
unbounded, and a certified bound below the cost's minimum on X proves it.
Also the cell-by-cell simulation of piecewise fields used by the verdict."""

import json
import math

import numpy as np
import sympy as sp

from sosvv.bound import bound, write_order_certificate
from sosvv.certificate import problem_block
from sosvv.checker import ConclusionCode, verify_bytes, verify_file
from sosvv.format import sha256_of
from sosvv.model import Box, Cell, Problem, Semialgebraic, State
from sosvv.solvers import Status
from sosvv.verdict import Outcome, simulate, validate

t, x = sp.symbols("t x")


def drift(rate, horizon=1.5):
    # x' = rate from |x0| <= 0.1: with rate 1 every trajectory reaches x0 + 1.5 > 1 (leaves X)
    return Problem(states=[State(x)], time=t, horizon=horizon, cells=[Cell([sp.Float(rate)])],
                   X=Box({x: (-1, 1)}), X0=Box({x: (-0.1, 0.1)}), terminal_cost=x**2,
                   name=f"drift{rate}")


def test_unbounded_sos_program_gives_a_proved_empty_set(tmp_path):
    r = bound(drift(1.0), 2)
    assert r.status is Status.DUAL_INFEASIBLE and r.empty
    assert r.certified == "proved" and r.certified_bound < -1  # below min x^2 >= -1 (box floor)
    assert r.conclusions and "no trajectory from X0 stays in X" in r.conclusions[0].text
    assert r.conclusions[0].code == ConclusionCode.NO_TRAJECTORY_STAYS_IN_X
    path = write_order_certificate(r, tmp_path / "empty.json")
    rep = verify_file(path)
    assert rep.category == "proved" and rep.concludes(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)
    assert rep.to_dict()["conclusion_codes"] == ["no-trajectory-stays-in-X"]
    assert rep.proved_bound_float == r.certified_bound
    assert "=> no trajectory" in rep.to_text()
    # the same certificate on a system whose trajectories stay (x' = 0): rejected
    doc = json.loads(path.read_text())
    stay = drift(0.0).normalized
    claim = doc["problem"]["claim"]
    doc["problem"] = problem_block(stay, r.certified_bound)
    doc["problem"]["claim"] = claim
    doc["hashes"]["problem"] = sha256_of(doc["problem"])
    rep2 = verify_bytes(json.dumps(doc).encode())
    assert rep2.category != "proved" and not rep2.conclusions and not rep2.conclusion_codes
    assert rep2.proved_bound is None


def test_ordinary_bound_draws_no_conclusion():
    r = bound(drift(-0.05), 2)  # stays in X; the bound is about 0.1^2 .. (0.1 + 0.075)^2
    assert r.status is Status.OPTIMAL and not r.empty
    assert r.certified == "proved" and r.conclusions == []
    assert r.certified_bound >= (0.1 + 0.05 * 1.5) ** 2 - 1e-9  # the worst: x0 = -0.1


def test_validate_reports_a_proved_refutation(tmp_path):
    v = validate(drift(1.0), orders=(2,), samples=5, certificate_dir=tmp_path)
    assert v.verdict == "refuted" and v.refutation_proved
    assert v.outcome == Outcome.NO_TRAJECTORY_STAYS_IN_X  # a proof outranks the simulated exits
    assert "no trajectory from X0 stays in X (proved)" in v.to_text()
    assert v.barrier_orders_tried == []  # a simulated exit: no barrier can exist
    assert v.left_X == v.simulated == 5
    assert "refutation proved" in v.to_text()


def _switching(rate_left, rate_right, horizon=1.0):
    # x' = rate_left for x <= 0, rate_right for x >= 0
    return Problem(states=[State(x)], time=t, horizon=horizon,
                   cells=[Cell([sp.Float(rate_left)], Semialgebraic([-x])),
                          Cell([sp.Float(rate_right)], Semialgebraic([x]))],
                   X=Box({x: (-2, 2)}), X0=Box({x: (-0.6, -0.4)}), terminal_cost=x**2,
                   name="switch")


def test_simulation_crosses_a_discontinuity_exactly():
    # from x0 < 0 at speed 1, the boundary at t = -x0, then speed 2: x(1) = 2 (1 + x0)
    prob = _switching(1.0, 2.0).normalized
    pts, finals, left, _, undecided = simulate(prob, n=8, return_undecided=True)
    assert not left.any() and not undecided.any()
    x0 = prob.to_user(pts)[:, 0]
    xT = prob.to_user(finals)[:, 0]
    assert np.allclose(xT, 2 * (1 + x0), atol=1e-6)


def test_sliding_mode_is_undecided_not_counted():
    # both fields push towards x = 0: the trajectory slides there (chatters in a simulator)
    prob = _switching(1.0, -1.0).normalized
    pts, finals, left, _, undecided = simulate(prob, n=3, return_undecided=True, max_switches=20)
    assert not left.any()
    assert undecided.all()
    assert math.isfinite(float(np.abs(finals).max()))


def test_stays_in_X_and_no_trajectory_stays_is_inconsistent_not_a_refutation(tmp_path):
    # a barrier proves 'stays in X'; the (here: given) proof of 'no trajectory stays in X'
    # contradicts it (issue 11: an uncovered cell made such a proof possible)
    forged = str(tmp_path / "forged-leaves-X.json")
    v = validate(drift(-0.05), orders=(2,), samples=5, certificate_dir=tmp_path,
                 bound_orders=(), proved_leaves_X=forged)
    assert v.barrier_order == 2 and v.barrier_certificate
    assert v.verdict == "inconsistent" and not v.refutation_proved
    assert v.outcome == Outcome.INCONSISTENT and v.to_dict()["outcome"] == "inconsistent"
    assert v.refutation_certificate == forged
    text = v.to_text()
    assert "INCONSISTENT" in text and forged in text and v.barrier_certificate in text
    assert "refutation proved" not in text and "REFUTED" not in text
    assert v.counterexample is None
