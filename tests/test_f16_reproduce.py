"""The reproduction-table function on the cheapest subset (no certificates)."""

import math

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
    assert r2.certificate is None and r2.verdict is None
    assert msgs and "case 1 lqr" in msgs[0]
    table = format_table(rows)
    assert "paper" in table and len(table.splitlines()) == 3
