"""``--split auto`` with break points chosen by the sensitivity of the bound (issue 13, arXiv
2409.11196): d gamma*/d break from the SOS program's dual against a closed form and against
finite differences of re-solves, and a search that moves breaks but reports as certified only
what the independent checker proved."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import pytest
import sympy as sp

import sosvv.autosplit as autosplit
from sosvv import format as fmt
from sosvv.autosplit import auto_split, move, sensitivities
from sosvv.bound import _document, bound
from sosvv.checker import verify_bytes
from sosvv.errors import UnknownOptionError
from sosvv.model import Box, Cell, Problem
from sosvv.split import Split

x, t = sp.symbols("x t")
TRUTH = math.exp(-2.0)  # decay: x' = -x, x(0) in [0.5, 1], T = 1, max x(T)^2


def tsq() -> Problem:
    """Running cost t^2 on [0, 1] (x' = -x is along for the ride).  At order 1 the value
    function is a quadratic, so on a slab [a, b] the best -dv/dt is the chord of t^2 and the
    bound with one time break at s is s^3/2 + (1 - s)(1 + s^2)/2 = (1 - s + s^2)/2: its
    derivative is s - 1/2 (the unsplit bound is 1/2, the best break 1/2 gives 3/8)."""
    return Problem(states=[x], time=t, horizon=1.0, cells=[Cell([-x])], X=Box({x: (-1, 1)}),
                   X0=Box({x: (0.5, 1)}), terminal_cost=0, running_cost=t**2, name="tsq")


def decay(horizon=1.0) -> Problem:
    return Problem(states=[x], time=t, horizon=horizon, cells=[Cell([-x])], X=Box({x: (-1, 1)}),
                   X0=Box({x: (0.5, 1)}), terminal_cost=x**2, name="decay")


def gamma_star(prob, split):
    return bound(prob, 1, split=split, solver="clarabel", certify=False, margin=None)


@pytest.mark.parametrize("s", [Fraction(1, 4), Fraction(1, 3), Fraction(3, 4)])
def test_sensitivity_of_a_closed_form_bound(s):
    prob, split = tsq(), Split((s,), ())
    r = gamma_star(prob, split)
    f = float(s)
    assert r.dual_bound == pytest.approx((1 - f + f * f) / 2, abs=1e-8)
    (dual,) = sensitivities(prob, 1, split, r, solver="clarabel")
    assert dual.method == "dual" and dual.label == f"t at {f:g} s"
    assert dual.value == pytest.approx(f - 0.5, abs=1e-6)
    (fd,) = sensitivities(prob, 1, split, None, method="finite difference", solver="clarabel")
    assert fd.method == "finite difference" and fd.value == pytest.approx(f - 0.5, abs=1e-5)


def test_sensitivity_of_time_and_state_breaks_matches_finite_differences():
    prob = decay(horizon=2.0)  # per user unit: d/dt in the file's seconds is d/dtau / 2
    split = Split((Fraction(1, 2),), ((0, (Fraction(3, 4),)),))
    r = gamma_star(prob, split)
    dual = sensitivities(prob, 1, split, r, solver="clarabel")
    fd = sensitivities(prob, 1, split, None, method="finite difference", solver="clarabel")
    assert [s.label for s in dual] == ["t at 1 s", "x at 0.75"]
    for d, f in zip(dual, fd):
        assert d.method == "dual" and f.method == "finite difference"
        assert abs(d.value) > 1e-2  # both breaks matter here, so the comparison has teeth
        assert d.value == pytest.approx(f.value, rel=1e-2)
    assert dual[0].per_unit == pytest.approx(dual[0].value / 2) and dual[0].unit == "s"
    # the central difference of two re-solves with a small step agrees to solver accuracy
    h = Fraction(1, 1000)
    g = [gamma_star(prob, Split((Fraction(1, 2),), ((0, (Fraction(3, 4) + sg * h,)),)))
         .dual_bound for sg in (1, -1)]
    assert dual[1].value == pytest.approx((g[0] - g[1]) / float(2 * h), rel=1e-4)


def test_a_move_goes_against_the_derivative_and_lowers_the_bound():
    prob, split = tsq(), Split((Fraction(1, 4),), ())
    r = gamma_star(prob, split)
    sens = sensitivities(prob, 1, split, r, solver="clarabel")
    new, pred, parts = move(split, sens, 0.25)
    # d gamma/ds = -1/4 < 0: the break moves right by a quarter of the room to 1
    assert new.time == (Fraction(1, 4) + Fraction(3, 16),) and pred < 0
    r2 = gamma_star(prob, new)
    assert r2.dual_bound < r.dual_bound
    # with the derivatives at 1/4 (-1/4) and at 7/16 (-1/16) the secant step lands on the
    # minimum s = 1/2 (the derivative s - 1/2 is linear)
    sens2 = sensitivities(prob, 1, new, r2, solver="clarabel")
    best, _, _ = move(new, sens2, 0.25, prev=sens)
    assert best.time == (Fraction(1, 2),)
    assert gamma_star(prob, best).dual_bound == pytest.approx(0.375, abs=1e-8)
    assert move(Split((Fraction(1, 2),), ()), [s.__class__(**{**s.__dict__, "value": 0.0})
                                               for s in sens], 0.25) is None


def _proved(r) -> float:
    """The independent checker's proved bound of a step's certificate file (bytes)."""
    doc = json.loads(json.dumps(_document(r, r.margin)))
    doc["hashes"] = {"problem": fmt.sha256_of(doc["problem"]),
                     "certificate": fmt.sha256_of(doc["certificate"])}
    rep = verify_bytes(json.dumps(doc).encode())
    assert rep.category == "proved", rep.message
    return rep.proved_bound_float


def test_auto_with_sensitivity_moves_breaks_and_beats_bisection():
    prob = decay()
    lines = []
    res = auto_split(prob, 1, max_pieces=2, solver="clarabel", progress=lines.append)
    occ = auto_split(prob, 1, max_pieces=2, solver="clarabel", rule="occupation")
    assert occ.best.split.time == (Fraction(1, 2),)  # bisection alone: the midpoint
    assert res.best.split.npieces == 2 and res.best.split.time != (Fraction(1, 2),)
    assert res.best.certified < occ.best.certified  # the moved break proves a lower bound
    assert any("d gamma*/d break (dual): t at 0.5 s" in ln for ln in lines)
    assert any("then move t 0.5 s ->" in ln for ln in lines)
    assert any(t.kind == "move" for s in res.steps for t in s.tried)
    # at the piece limit the search keeps moving, and a step after a kept move starts with
    # the secant step of the two positions already solved (not a quarter-room overshoot)
    assert len(res.steps) >= 3 and res.steps[2].tried[0].kind == "move"
    assert abs(res.steps[2].tried[0].split.time[0] - res.steps[1].split.time[0]) < Fraction(1, 64)
    assert res.stop.startswith("no refinement")
    for s in res.steps:  # every certified figure is the checker's, re-proved from the file
        assert s.certified is not None and s.certified >= TRUTH
        assert _proved(s.result) == pytest.approx(s.certified, rel=1e-12)
        assert all(t.result is None for t in s.tried)  # the trials' programs are not kept


def test_auto_never_reports_a_bound_the_checker_did_not_prove(monkeypatch):
    real = autosplit.bound
    calls = []

    def rejecting(prob, order, **kw):  # the checker rejects every certificate after the first
        r = real(prob, order, **kw)
        if kw.get("certify"):
            calls.append(r)
            if len(calls) > 1:
                r.certified, r.certified_bound = "rejected", None
        return r

    monkeypatch.setattr(autosplit, "bound", rejecting)
    lines = []
    res = auto_split(decay(), 1, max_pieces=3, solver="clarabel", progress=lines.append)
    assert len(res.steps) >= 2 and res.steps[-1].result.dual_bound < res.steps[0].result.dual_bound
    assert [s.certified for s in res.steps[1:]] == [None] * (len(res.steps) - 1)
    assert res.best is res.steps[0]  # lower gamma* elsewhere, but only step 0 is proved
    assert all("certified rejected" in ln for ln in lines if "kept" in ln and "step 0" not in ln)


def test_auto_options_are_checked():
    for kw, what in [({"rule": "bogus"}, "rule"), ({"moves": -1}, "moves"),
                     ({"moves": True}, "moves")]:
        with pytest.raises(UnknownOptionError, match=what):
            auto_split(decay(), 1, solver="clarabel", **kw)
    with pytest.raises(UnknownOptionError, match="method"):
        sensitivities(decay(), 1, Split((Fraction(1, 2),), ()), None, method="adjoint")


def test_the_stop_rule_is_relative_for_small_bounds():
    """A cost a million times smaller (F-16 bounds are ~1e-5) refines the same way: the
    'no refinement helps' test compares gamma* relatively, not against an absolute 1e-6."""
    small = Problem(states=[x], time=t, horizon=1.0, cells=[Cell([-x])], X=Box({x: (-1, 1)}),
                    X0=Box({x: (0.5, 1)}), terminal_cost=x**2 / 10**6, name="decay-small")
    res = auto_split(small, 1, max_pieces=2, solver="clarabel", rule="occupation")
    assert res.best.split.time == (Fraction(1, 2),)
    assert TRUTH * 1e-6 <= res.best.certified < res.steps[0].certified
    assert res.best.certified == pytest.approx(0.1640625e-6, rel=1e-2)  # abs. margins: 1e-9
