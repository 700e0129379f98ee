"""The builder rejects problems whose cells do not cover X x [0, T] up front, one
cell included, with an exact decision (sosvv/cover.py; issue 11)."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp

from sosvv.errors import CellPartitionError, ProblemFileError
from sosvv.model import Box, Cell, Problem, State, check_cover
from sosvv.problemfile import load_problem

x, y, t = sp.symbols("x y t")


def make(cells, states=(x,), X=None, check_cells=True):
    X = X or Box({s: (-1.5, 1.5) for s in states})
    return Problem(states=[State(s) for s in states], time=t, horizon=2.0, cells=cells, X=X,
                   X0=Box({s: (-0.5, 0.5) for s in states}), terminal_cost=x**2, name="p",
                   check_cells=check_cells)


def test_one_cell_whose_region_misses_X_is_rejected():
    with pytest.raises(CellPartitionError) as e:
        make([Cell([-x], [x - 2])])  # x >= 2 misses X = [-1.5, 1.5]
    msg = str(e.value)
    assert "uncovered" in msg and "x = " in msg and "normalised" in msg
    with pytest.raises(CellPartitionError, match="uncovered"):
        make([Cell([-x], [-1])])  # an empty region


def test_vdp2_with_the_typo_is_rejected_before_solving(tmp_path):
    src = (Path(__file__).resolve().parent.parent / "examples" / "vdp2.toml").read_text()
    (tmp_path / "ok.toml").write_text(src)
    load_problem(tmp_path / "ok.toml")  # the committed file loads
    bad = src.replace('name = "all"\n', 'name = "all"\nregion = ["x1 - 2"]\n')
    assert bad != src
    f = tmp_path / "vdp2-typo.toml"
    f.write_text(bad)
    with pytest.raises(ProblemFileError, match="uncovered.*x1 = -1.5"):
        load_problem(f)


def test_gaps_and_exact_touching():
    make([Cell([-x], [x - sp.Rational(1, 3)]), Cell([-x], [sp.Rational(1, 3) - x])])
    with pytest.raises(CellPartitionError) as e:  # a gap of width 1e-30 that sampling misses
        make([Cell([-x], [x - sp.Rational(1, 10**30)]), Cell([-x], [-x])])
    assert "uncovered" in str(e.value)
    make([Cell([-x], [2 * x**2 - 3]), Cell([-x], [3 - 2 * x**2])])  # touch at +-sqrt(3/2)
    make([Cell([-x], [t * (2 - t)]), Cell([-x], [-1])])  # t (T - t) covers [0, T] exactly
    with pytest.raises(CellPartitionError, match="t = 1.5 s"):
        make([Cell([-x], [t * (1 - t)])])  # [0, 1] of [0, 2]
    with pytest.raises(CellPartitionError, match="t = "):
        make([Cell([-x], [t * (sp.Rational(3, 5) - t)]), Cell([-x], [(t - 0.8) * (2 - t)])])


def test_multivariate_regions_are_decided_through_their_own_polynomial():
    # x - y >= 0 and y - x >= 0 cut by one shared polynomial: proved to cover
    make([Cell([-x, -y], [x - y]), Cell([-x, -y], [y - x])], states=(x, y))
    # a real gap 0 < x - y < 1/10: refused, naming the multivariate constraints
    with pytest.raises(CellPartitionError, match="several variables"):
        make([Cell([-x, -y], [x - y - sp.Rational(1, 10)]), Cell([-x, -y], [y - x])],
             states=(x, y))
    # beside a cell that covers by itself it is harmless (the overlap sampler aside)
    p = make([Cell([-x, -y], [x - y]), Cell([-x, -y])], states=(x, y), check_cells=False)
    check_cover(p.normalized)
    p = make([Cell([-x, -y], [x - y]), Cell([-x, -y], [y])], states=(x, y), check_cells=False)
    with pytest.raises(CellPartitionError, match="several variables"):
        check_cover(p.normalized)


def test_builder_copy_agrees_with_an_interval_oracle():
    import random
    from fractions import Fraction as F

    from sosvv.cover import uncovered_point
    from sosvv.poly import ExactPoly

    def between(lo, hi):  # (z - lo)(hi - z) >= 0 over (t, z)
        return ExactPoly(((0, 0), (0, 1), (0, 2)), (-lo * hi, lo + hi, F(-1)), 2)

    rng = random.Random(5)
    grid = [F(k, 6) for k in range(-8, 9)]
    for _ in range(200):
        ivs = [tuple(sorted(rng.sample(grid, 2))) for _ in range(rng.randint(1, 4))]
        reach, covered = F(-1), True
        for a, b in sorted(ivs):
            if a > reach:
                covered = False
                break
            reach = max(reach, b)
        covered = covered and reach >= 1
        gap = uncovered_point([[between(a, b)] for a, b in ivs], 2)
        assert (gap is None) == covered, ivs
        if gap is not None:
            z = gap.point[1]
            assert -1 <= z <= 1 and not any(a <= z <= b for a, b in ivs)
