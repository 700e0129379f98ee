"""The reproduction-table function on the cheapest subset (no certificates)."""

import math

import pytest

from sosvv.f16.reproduce import format_table, reproduce


def test_reproduce_subset():
    msgs = []
    rows = reproduce(
        [1],
        ["lqr"],
        [1, 2],
        monte_carlo_grid=2,
        monte_carlo_step=5e-3,
        full_model_monte_carlo=False,
        progress=msgs.append,
    )
    assert [r.order for r in rows] == [1, 2]
    r1, r2 = rows
    assert math.isclose(r1.dual_bound, r1.paper_bound, rel_tol=2e-5)  # 0.27416 = (30 deg)^2
    assert r1.dual_bound > r2.dual_bound > r2.mc_poly_in_box
    # no file written, yet the checker's in-memory verdict on the margin solution fills the
    # certified column (issue 17: it showed '-' unless --certificate-dir was given)
    assert r2.certificate is None and r2.category == "proved"
    assert r2.certified_bound >= r2.dual_bound > r2.mc_poly_in_box
    # each order was solved in a forked child, whose own peak is reported
    assert r2.base_rss_mb > 10 and r2.peak_rss_mb > 10
    assert msgs and "case 1 lqr" in msgs[0]
    table = format_table(rows)
    assert "paper" in table and len(table.splitlines()) == 3


@pytest.mark.slow
def test_case3_order2_is_a_proved_refutation(tmp_path):
    """Case 3 (sideslip read in rad): no trajectory stays in X; the checker proves it."""
    from sosvv.f16.reproduce import verdicts

    rows = reproduce([3], ["lqr"], [2], certificate_dir=tmp_path, monte_carlo_grid=2,
                     monte_carlo_step=5e-3, full_model_monte_carlo=False)
    (r,) = rows
    assert r.status == "dual_infeasible" and r.category == "proved"
    assert r.certified_bound < 0 and "no trajectory from X0 stays in X" in r.note
    assert r.conclusion_codes == ("no-trajectory-stays-in-X",)  # the code verdicts() tests
    from sosvv.checker import verify_file

    assert r.certified_bound == verify_file(r.certificate).proved_bound_float  # one number
    assert r.mc_poly_left_box == r.mc_trajectories  # Monte-Carlo agrees: every one leaves
    vs = verdicts(rows, orders=(1,), samples=3)
    v = vs[(3, "lqr")]
    assert v.verdict == "refuted" and v.refutation_proved and r.certificate in v.notes[-1]
    assert v.outcome == "no-trajectory-stays-in-X"


def test_recorded_certified_bounds_are_consistent_with_monte_carlo():
    """Every recorded certified bound (from the committed runs) is at least the
    Monte-Carlo maximum of the same polynomial model over trajectories that stay
    in X, and every proved 'no trajectory stays in X' has no such trajectory."""
    import json
    from pathlib import Path

    res = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
    rows = json.loads((res / "f16_reproduce_orders1-3.json").read_text())
    for name in ("f16_reproduce_lqr_order4_clarabel.json", "f16_case3_variant.json"):
        rows += json.loads((res / name).read_text())["rows"]
    proved = [r for r in rows if r["verdict"] == "proved"]
    assert len(proved) >= 25
    for r in proved:
        key = (r["case"], r["controller"], r["order"])
        if r["certified_bound"] < 0:
            assert r["mc_poly_left_box"] == r["mc_trajectories"], key
            assert "no trajectory from X0 stays in X" in r["note"], key
        elif not math.isnan(r["mc_poly_in_box"]):
            assert r["certified_bound"] >= r["mc_poly_in_box"], key


def test_a_row_keeps_its_json_keys_and_reads_back():
    """ReproRow.moment_bound / .category are written under the recorded JSON keys
    primal_bound / verdict (benchmarks/results files stay readable), and from_dict
    inverts to_dict on every recorded row."""
    import json
    from pathlib import Path

    from sosvv.f16.reproduce import ReproRow

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / \
        "f16_reproduce_orders1-3.json"
    doc = json.loads(path.read_text())
    recorded = doc["rows"] if isinstance(doc, dict) else doc
    assert recorded
    def same(a, b):  # NaN rows: compare the JSON
        return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)

    for e in recorded:
        r = ReproRow.from_dict(e)
        assert same(r.moment_bound, e["primal_bound"]) and r.category == e["verdict"]
        d = r.to_dict()
        assert "moment_bound" not in d and "category" not in d
        assert same({k: v for k, v in d.items() if k in e}, e)
        assert same(ReproRow.from_dict(d).to_dict(), d)
