"""The worst-case initial state: planted answers with closed forms."""

import math

import numpy as np
import pytest

from sosvv.bound import bound
from sosvv.problemfile import load_problem
from sosvv.worst import worst_initial_state

from pathlib import Path

EX = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name,order,truth,x0", [
    ("cubic1d", 3, 1 / 3, [1.0]),            # x' = -x^3: x(1)^2 = x0^2 / (1 + 2 x0^2), |x0| = 1
    ("piecewise2", 3, math.exp(-2), [1.0]),  # right cell x' = -x from x0 = 1
])
def test_worst_initial_state_finds_the_planted_maximiser(name, order, truth, x0):
    p, _ = load_problem(EX / f"{name}.toml")
    r = bound(p, order)
    w = worst_initial_state(p, r, bound=r.certified_bound)
    assert w is not None and w.stays_in_X
    assert abs(w.cost - truth) <= 1e-7 * truth
    assert np.allclose(np.abs(w.x0), np.abs(x0), atol=1e-4)
    # the certified bound is above the simulated worst, and the gap is what is left
    assert r.certified_bound >= w.cost and w.gap == pytest.approx(r.certified_bound - w.cost)
    assert "gap" in w.to_text() and w.to_dict()["simulated_cost"] == w.cost


def test_worst_initial_state_reads_the_moment_atom():
    """piecewise2's initial measure is a Dirac at x0 = 1 (rank-one moment matrix)."""
    p, _ = load_problem(EX / "piecewise2.toml")
    r = bound(p, 3)
    w = worst_initial_state(p, r, samples=0, refine=0)
    assert w.rank_one and w.source.startswith("moment atom")
    assert w.x0[0] == pytest.approx(1.0, abs=1e-4)


def test_vdp2_worst_state_matches_the_known_worst_value():
    p, _ = load_problem(EX / "vdp2.toml")
    r = bound(p, 3)
    w = worst_initial_state(p, r, bound=r.certified_bound)
    assert w.cost == pytest.approx(0.13623, abs=1e-5)  # the peers' and Monte-Carlo's value
    assert w.x0 == pytest.approx([0.6, 0.1], abs=1e-3)  # a corner of X0
    assert 0 < w.gap < 1e-3


def test_cli_bound_worst_prints_state_cost_and_gap(capsys):
    from sosvv.cli import main

    assert main(["bound", str(EX / "cubic1d.toml"), "--order", "3", "--worst", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "worst initial state" in out and "simulated cost 0.333333" in out and "gap" in out
