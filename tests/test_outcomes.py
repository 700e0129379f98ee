"""Typed outcomes: the checker's categories, claims and conclusions are codes with
texts; one certified number (Report.proved_bound) is read everywhere."""

import json
from pathlib import Path

import pytest

from sosvv.checker import (
    EXIT_CODES,
    Category,
    ClaimCode,
    ConclusionCode,
    Report,
    verify_file,
)

VALID = Path(__file__).resolve().parent.parent / "certificates" / "valid"


def test_categories_are_codes_that_compare_and_serialise_as_their_values():
    assert Category.PROVED == "proved" and json.dumps(Category.STALE_PIN) == '"stale-pin"'
    assert {c.value for c in Category} == {"proved", "rejected", "stale-pin", "unpinned",
                                           "unchecked", "skipped", "malformed"}
    assert [EXIT_CODES[c] for c in Category] == [0, 1, 1, 1, 1, 0, 2]


@pytest.mark.parametrize("name, claim", [("cubic1d-d3", ClaimCode.COST_BOUND),
                                         ("prajna-barrier-d2", ClaimCode.AVOIDS_XU),
                                         ("piecewise2-barrier-d2", ClaimCode.STAYS_IN_X),
                                         ("piecewise2-lyapunov-d1", ClaimCode.LYAPUNOV)])
def test_the_claim_is_a_code(name, claim):
    rep = verify_file(VALID / f"{name}.json")
    assert rep.proved and rep.claim == claim
    # the one certified number: only a cost bound has one
    assert (rep.proved_bound is not None) == (claim == ClaimCode.COST_BOUND)


def test_proved_bound_is_gamma_proved_and_implies_the_claim():
    rep = verify_file(VALID / "cubic1d-d3.json")
    a, b = rep.level("A"), rep.level("B")
    assert rep.proved_bound == a.gamma_proved == b.gamma_proved
    assert rep.proved_bound_float == a.gamma_proved_float
    assert rep.gamma_float <= rep.proved_bound_float <= rep.claim_bound_float
    # what `sosvv bound --verify`, regenerate, validate and `sosvv reproduce` print: one number
    from sosvv.cli import _verify_file

    assert _verify_file(VALID / "cubic1d-d3.json") == f"proved <= {rep.proved_bound_float:.6g}"


def test_json_keeps_its_keys_and_adds_codes_beside_the_text():
    rep = verify_file(VALID / "cubic1d-d3.json")
    d = rep.to_dict()
    for key in ("file", "category", "message", "claim_bound", "claim_bound_float", "gamma",
                "levels", "conclusions"):
        assert key in d
    assert d["claim"] == "cost-bound" and d["conclusion_codes"] == []
    assert d["proved_bound"] == rep.proved_bound
    again = Report.from_json(rep.to_json())
    assert again.proved_bound == rep.proved_bound and again.claim == "cost-bound"


def test_a_rejected_file_has_no_proved_bound():
    rep = verify_file(VALID.parent / "invalid" / "rejected--X0-enlarged.json")
    assert rep.level("A").gamma_proved is not None  # a number was computed, but not proved
    assert rep.category == Category.REJECTED and rep.proved_bound is None
    assert rep.proved_bound_float is None and not rep.concludes(
        ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)


def test_conclusions_round_trip_with_their_codes():
    rep = Report(file="x", category=Category.PROVED)
    from sosvv.checker import Conclusion

    c = Conclusion(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X, "no trajectory stays (proved)")
    rep.add_conclusion(c)
    assert rep.findings == [c] and rep.concludes(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)
    back = Report.from_json(rep.to_json())
    assert back.findings == [c]
    assert not Report(file="x", category=Category.REJECTED, conclusions=["t"],
                      conclusion_codes=["no-trajectory-stays-in-X"]).concludes(
        ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)  # only a proved file concludes anything
