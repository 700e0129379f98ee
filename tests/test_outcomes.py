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
                                           "unchecked", "skipped", "malformed", "internal-error"}
    assert [EXIT_CODES[c] for c in Category] == [0, 1, 1, 1, 1, 0, 2, 3]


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
    from sosvv.sweep import check_file

    assert check_file(VALID / "cubic1d-d3.json") == f"proved <= {rep.proved_bound_float:.6g}"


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


def _boom(*a, **k):
    raise RuntimeError("planted checker bug")


def test_an_internal_error_exits_3_from_sosvv_and_from_sosvv_verify(monkeypatch, capsys):
    """One exit-code policy: a bug is 3 whichever entry point met it, never 2 (bad input)."""
    import sosvv.checker.cli as ccli
    import sosvv.checker.driver as driver
    import sosvv.cli as cli
    from sosvv.checker import ExitCode

    f = str(VALID / "cubic1d-d3.json")
    monkeypatch.setattr(driver, "verify_file", _boom)  # a bug while checking one file
    assert cli.main(["verify", f]) == ExitCode.INTERNAL == 3
    out = capsys.readouterr().out
    assert "INTERNAL-ERROR" in out and "planted checker bug" in out
    assert cli.main(["verify", "--json", f]) == 3
    assert json.loads(capsys.readouterr().out)["reports"][0]["category"] == "internal-error"
    monkeypatch.setattr(ccli, "run_verify", _boom)  # a bug outside the per-file loop
    assert ccli.main([f]) == 3  # the stand-alone checker entry point
    monkeypatch.setattr(cli, "cmd_regenerate", _boom)
    assert cli.main(["regenerate", "--check"]) == 3
    assert "internal error" in capsys.readouterr().err


@pytest.mark.parametrize("name, source", [("cubic1d-d3", "cubic1d"), ("piecewise2-d3", "piecewise2"),
                                          ("vdp2-d4", "vdp2")])
def test_the_float_and_exact_cost_floors_agree(name, source):
    """bound._cost_floor (float: picks gamma when the SOS program is unbounded) and the
    checker's exact cost_floor (decides 'no trajectory stays in X') are one formula,
    c0 - sum |c - c0| of phi on X's box [-1, 1]^n, when there is no running cost."""
    from sosvv.bound import _cost_floor
    from sosvv.checker import load_file
    from sosvv.checker.kind_bound import cost_floor
    from sosvv.problemfile import load_problem

    problem, _ = load_problem(VALID.parent.parent / "examples" / f"{source}.toml")
    exact = cost_floor(load_file(VALID / f"{name}.json").problem)
    if any(any(c.running_cost.coefs) for c in problem.normalized.cells):
        assert exact is None  # with a running cost the checker draws no conclusion
        return
    assert exact is not None
    assert _cost_floor(problem.normalized) == pytest.approx(float(exact), rel=1e-12, abs=1e-15)


def test_the_cost_floors_agree_on_a_planted_cost():
    """phi = 2 - x + 3 x y - y^2 on the box: floor 2 - (1 + 3 + 1) = -3 on both sides."""
    import sympy as sp

    from sosvv.bound import _cost_floor
    from sosvv.checker import load_bytes
    from sosvv.checker.kind_bound import cost_floor
    from sosvv.model import Box, Cell, Problem

    t, x, y = sp.symbols("t x y")
    p = Problem(states=[x, y], time=t, horizon=1, cells=[Cell([-x, -y])],
                X=Box({x: (-1, 1), y: (-1, 1)}), X0=Box({x: (-0.1, 0.1), y: (-0.1, 0.1)}),
                terminal_cost=2 - x + 3 * x * y - y**2, name="planted")
    from sosvv.bound import bound, write_order_certificate

    r = bound(p, 2)
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        path = write_order_certificate(r, Path(td) / "planted.json")
        exact = cost_floor(load_bytes(path.read_bytes()).problem)
    assert exact == -3 and _cost_floor(p.normalized) == -3.0
