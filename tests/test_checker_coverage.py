"""The checker's exact coverage proof (sosvv/checker/coverage.py): planted
layouts that cover or leave a gap, algebraic boundaries, time pieces, domain
end points, an independent interval oracle, and Sturm counts against sympy."""

from __future__ import annotations

import random
from fractions import Fraction as F
from types import SimpleNamespace

import pytest

from sosvv.checker import coverage as C
from sosvv.checker.kinds import KINDS

T, Z1, Z2 = 0, 1, 2


def poly1(var: int, coeffs, nvars: int = 2) -> dict:
    """sum_k coeffs[k] * x_var^k as a checker polynomial."""
    out = {}
    for k, c in enumerate(coeffs):
        if c:
            e = [0] * nvars
            e[var] = k
            out[tuple(e)] = F(c)
    return out


def box(nvars: int) -> tuple:
    return tuple(poly1(i, [1, 0, -1], nvars) for i in range(1, nvars))


def problem(regions, nvars=2, X=None, kind="terminal_cost_bound", horizon_kind=None):
    cells = tuple(SimpleNamespace(name=f"c{j}", region=tuple(r)) for j, r in enumerate(regions))
    scale = {"name": "x", "unit": "", "offset": "1", "scale": "2"}
    return SimpleNamespace(
        nvars=nvars,
        variables=("t",) + tuple(f"z{i}" for i in range(1, nvars)),
        X=box(nvars) if X is None else X,
        cells=cells,
        kind=kind,
        horizon_kind=horizon_kind,
        scaling={"time": {"name": "t", "unit": "s", "offset": "0", "scale": "10"},
                 "states": [scale] * (nvars - 1)},
    )  # fmt: skip


def lin(var, a, b, nvars=2):
    """a * x_var + b."""
    return poly1(var, [b, a], nvars)


def between(var, lo, hi, nvars=2):
    """(x - lo)(hi - x) >= 0, i.e. lo <= x <= hi."""
    lo, hi = F(lo), F(hi)
    return poly1(var, [-lo * hi, lo + hi, -1], nvars)


def check(regions, **kw):
    prob = problem(regions, **kw)  # tau's domain is the kind's (its registry entry's timeless)
    return C.check_coverage(prob, KINDS[prob.kind].timeless(prob))


# --- planted layouts -------------------------------------------------------------


def test_no_region_covers_and_an_empty_region_alone_does_not():
    assert check([[]]).proved
    r = check([[{(0, 0): F(-1)}]])  # region [-1]
    assert r.status == C.UNCOVERED and "do not cover" in r.message
    assert check([[{(0, 0): F(-1)}], []]).proved  # an empty cell is harmless beside a full one
    assert check([[{}]]).proved  # 0 >= 0 everywhere


def test_region_outside_X_is_uncovered_with_the_point_in_both_units():
    r = check([[lin(Z1, F(3, 2), -2)]])  # (3/2) z - 2 >= 0: z >= 4/3, outside X
    assert r.status == C.UNCOVERED
    assert r.point[0] == 0 and -1 <= r.point[1] < F(4, 3)
    assert r.user_point == (0.0, 1 + 2 * r.point[1])  # offset 1, scale 2
    assert "in the file's units t = 0 s, x = " in r.message


def test_touching_intervals_cover_and_an_open_gap_is_found():
    assert check([[lin(Z1, -1, F(1, 3))], [lin(Z1, 1, F(-1, 3))]]).proved  # z <= 1/3, z >= 1/3
    # z <= -h and z >= h' with h' > h: the open gap (-h, h')
    h, h2 = F(1, 10), F(1, 7)
    r = check([[lin(Z1, -1, -h)], [lin(Z1, 1, -h2)]])
    assert r.status == C.UNCOVERED and -h < r.point[1] < h2
    # a gap of width 1e-30 is still found
    eps = F(1, 10**30)
    r = check([[lin(Z1, -1, 0)], [lin(Z1, 1, -eps)]])
    assert r.status == C.UNCOVERED and 0 <= r.point[1] <= float(eps)


def test_irrational_boundaries_decided_exactly():
    inner, outer = poly1(Z1, [1, 0, -2]), poly1(Z1, [-1, 0, 2])  # 1 - 2z^2, 2z^2 - 1
    assert check([[inner], [outer]]).proved  # touch at +-1/sqrt(2)
    # shifted by 1e-40: an open sliver next to each of +-1/sqrt(2) is left uncovered
    r = check([[inner], [poly1(Z1, [F(-1) - F(1, 10**40), 0, 2])]])
    assert r.status == C.UNCOVERED and abs(abs(r.point[1]) - 2**-0.5) < 1e-12
    # the two-point set {-(2z^2 - 1)^2 >= 0} = {+-1/sqrt(2)} does not close the slivers
    sq = poly1(Z1, [-1, 0, 4, 0, -4])
    assert not check([[inner], [poly1(Z1, [F(-1) - F(1, 10**40), 0, 2])], [sq]]).proved
    # a cell that is exactly the two points plus one side covers with the other side
    left = [outer, lin(Z1, -1, 0)]  # z <= -1/sqrt(2)
    right = [outer, lin(Z1, 1, 0)]  # z >= 1/sqrt(2)
    assert check([left, right, [inner]]).proved
    r = check([left, right, [sq]])  # the middle (-1/sqrt 2, 1/sqrt 2) open interval is missing
    assert r.status == C.UNCOVERED and abs(r.point[1]) < 2**-0.5


def test_point_piece_at_an_algebraic_root_needs_the_exact_sign():
    # cells z >= r and z <= r with r = 1/sqrt(2) written as 2z^2 - 1 and the sign of z
    ge = [poly1(Z1, [-1, 0, 2]), lin(Z1, 1, 0)]  # z >= 1/sqrt(2)
    le = [poly1(Z1, [1, 0, -2])]  # |z| <= 1/sqrt(2)
    neg = [lin(Z1, -1, 0)]  # z <= 0
    assert check([ge, le, neg]).proved
    # without the root itself: z^2 >= 1/2 + tiny on the right leaves (1/sqrt2, ...) open
    ge_strict = [poly1(Z1, [F(-1, 2) - F(1, 10**50), 0, 1]), lin(Z1, 1, 0)]
    assert not check([ge_strict, le, neg]).proved


def test_time_pieces():
    t03, t04 = between(T, 0, F(3, 10)), between(T, F(4, 10), 1)
    r = check([[t03], [t04]])
    assert r.status == C.UNCOVERED and 0.3 < r.point[0] < 0.4
    assert r.user_point[0] == pytest.approx(10 * r.point[0])  # time scale 10
    assert check([[t03], [between(T, F(3, 10), 1)]]).proved
    # roots exactly at the time domain's ends, and beyond them
    assert check([[between(T, 0, 1)]]).proved
    assert check([[between(T, -5, 7)]]).proved
    r = check([[between(T, F(1, 10**20), 1)]])
    assert r.status == C.UNCOVERED and r.point[0] == 0  # the end point t = 0 itself
    # a timeless kind: time is not restricted to [0, 1]
    r = check([[between(T, 0, 1)]], kind="lyapunov")
    assert r.status == C.UNCOVERED and r.point[0] > 1


def test_root_exactly_at_the_domain_boundary():
    assert check([[lin(Z1, 1, 1)]]).proved  # z >= -1
    assert check([[lin(Z1, -1, -1)], [lin(Z1, 1, 1)]]).proved
    r = check([[lin(Z1, 1, F(1, 2))], [between(Z1, F(-9, 10), F(-1, 2))]])
    assert r.status == C.UNCOVERED and r.point[1] == -1  # the end point z = -1
    assert check([[lin(Z1, 1, F(1, 2))], [between(Z1, -1, F(-1, 2))]]).proved
    r = check([[lin(Z1, -1, F(1) - F(1, 10**25))]])  # z <= 1 - 1e-25 misses z = 1
    assert r.status == C.UNCOVERED and r.point[1] == 1


def test_two_variables():
    a = [lin(Z1, 1, 0, 3)]
    b = [lin(Z1, -1, 0, 3), lin(Z2, 1, 0, 3)]
    c = [lin(Z1, -1, 0, 3), lin(Z2, -1, 0, 3)]
    assert check([a, b, c], nvars=3).proved
    r = check([a, b], nvars=3)
    assert r.status == C.UNCOVERED and r.point[1] < 0 and r.point[2] < 0
    # and with a time cut on top
    tl, tr = [between(T, 0, F(1, 2), 3)], [between(T, F(1, 2), 1, 3)]
    assert check([a + tl, b + tl, c + tl, tr], nvars=3).proved
    r = check([a + tl, b + tl, c + tl, tr + [lin(Z2, 1, F(-1, 2), 3)]], nvars=3)
    assert r.status == C.UNCOVERED and r.point[0] > 0.5 and r.point[2] < 0.5


def test_multivariate_constraints_are_decided_through_their_own_polynomial():
    mixed = [{(0, 1, 0): F(1), (0, 0, 1): F(-1)}]  # z1 - z2 >= 0
    r = check([mixed], nvars=3)
    assert r.status == C.UNDECIDED and "several variables" in r.message
    assert check([mixed, []], nvars=3).proved
    # cells cut by one shared polynomial u = z1 - z2 (a sat(u, lo, hi) split): proved
    other = [{(0, 1, 0): F(-2), (0, 0, 1): F(2)}]  # 2 (z2 - z1) >= 0: the same u, scaled
    assert check([mixed, other], nvars=3).proved
    low = [{(0, 0, 0): F(-1, 2), (0, 1, 0): F(-1), (0, 0, 1): F(-1)}]  # z1 + z2 <= -1/2
    mid = [{(0, 0, 0): F(1, 2), (0, 1, 0): F(1), (0, 0, 1): F(1)},      # -1/2 <= z1 + z2
           {(0, 0, 0): F(1, 2), (0, 1, 0): F(-1), (0, 0, 1): F(-1)}]    # z1 + z2 <= 1/2
    high = [{(0, 0, 0): F(-1, 2), (0, 1, 0): F(1), (0, 0, 1): F(1)}]  # z1 + z2 >= 1/2
    assert check([low, mid, high], nvars=3).proved
    # a real gap 0 < z1 - z2 < 1/10 is never proved covered (undecided, not a false point)
    gap = [{(0, 0, 0): F(-1, 10), (0, 1, 0): F(1), (0, 0, 1): F(-1)}]
    r = check([gap, other], nvars=3)
    assert not r.proved and r.status == C.UNDECIDED


def test_X_bounds_come_from_X_itself():
    half_line = (lin(Z1, 1, 1),)  # z >= -1, unbounded above
    assert not check([[lin(Z1, -1, 5)]], X=half_line).proved  # z <= 5 misses z > 5
    r = check([[lin(Z1, -1, 5)]], X=half_line)
    assert r.point[1] > 5
    assert check([[lin(Z1, -1, 5)], [lin(Z1, 1, -5)]], X=half_line).proved
    # an X narrower than [-1, 1] only needs to be covered where it is
    narrow = (between(Z1, F(-1, 2), F(1, 2)),)
    assert check([[between(Z1, F(-1, 2), F(1, 2))]], X=narrow).proved
    # X's non-box inequalities are ignored (the box is covered): stricter, never unsound
    disc = (poly1(Z1, [1, 0, -1], 3), poly1(Z2, [1, 0, -1], 3),
            {(0, 0, 0): F(1), (0, 2, 0): F(-1), (0, 0, 2): F(-1)})  # fmt: skip
    assert not check([[lin(Z1, -1, F(9, 10), 3)]], nvars=3, X=disc).proved


# --- an independent oracle: unions of closed intervals -----------------------------


def _covers(intervals, lo, hi) -> bool:
    """Whether the union of closed intervals covers [lo, hi] (simple sweep)."""
    reach = lo
    started = False
    for a, b in sorted(intervals):
        if a > reach or (not started and a > lo):
            return False
        started = True
        reach = max(reach, b)
        if reach >= hi:
            return True
    return False


def test_random_interval_layouts_agree_with_the_oracle():
    rng = random.Random(11)
    grid = [F(k, 8) for k in range(-10, 11)]
    for trial in range(300):
        cells, ivs = [], []
        for _ in range(rng.randint(1, 4)):
            a, b = sorted(rng.sample(grid, 2))
            if rng.random() < 0.2:
                b = a  # a single point
            form = rng.random()
            if form < 0.4:
                cells.append([between(Z1, a, b)])
            elif form < 0.7:  # as two linear constraints
                cells.append([lin(Z1, 1, -a), lin(Z1, -1, b)])
            else:  # squared form: -(z - a)(z - b) scaled, plus a redundant constant
                cells.append([poly1(Z1, [-3 * a * b, 3 * (a + b), -3]), {(0, 0): F(1)}])
            ivs.append((a, b))
        want = _covers(ivs, F(-1), F(1))
        got = check(cells)
        assert got.proved == want, (ivs, got.message)
        if not want:
            z = got.point[1]
            assert -1 <= z <= 1 and not any(a <= z <= b for a, b in ivs), (ivs, z)


# --- the root machinery ------------------------------------------------------------


def test_isolation_matches_sympy_with_roots_at_end_points():
    sp = pytest.importorskip("sympy")
    x = sp.Symbol("x")
    rng = random.Random(3)
    for trial in range(60):
        roots = [F(rng.randint(-8, 8), rng.choice([1, 2, 4])) for _ in range(rng.randint(0, 3))]
        expr = sp.Integer(1)
        for r in roots:
            expr *= x - sp.Rational(r.numerator, r.denominator)
        for _ in range(rng.randint(0, 2)):
            expr *= x**2 - rng.randint(1, 9)
        expr = sp.expand(expr * rng.choice([1, -3]))
        dense = [F(int(c.p), int(c.q)) for c in reversed(sp.Poly(expr, x).all_coeffs())]
        p = C._squarefree(dense)
        a, b = rng.choice([F(-2), F(-1), F(0)]), rng.choice([F(1), F(2), F(3, 2)])
        want = sorted({float(r) for r in sp.real_roots(sp.Poly(expr, x)) if a < r < b})
        got = C.isolate(p, a, b)
        assert len(got) == len(want), (expr, a, b, got)
        for g, w in zip(got, want):
            if isinstance(g, tuple):
                assert g[0] < w < g[1] and C._eval(p, g[0]) and C._eval(p, g[1])
            else:
                assert float(g) == w
        # the pieces alternate point/open and their representatives are ordered
        pcs = C.pieces(p, a, b)
        xs = [pc.approx() for pc in pcs]
        assert xs == sorted(xs) and len(pcs) == 2 * len(want) + 3


def test_sign_at_an_irrational_root_is_exact():
    # L = (2z^2 - 1)(z - 1/2)(z^2 - 1/2 - 1e-40) has roots -0.7071.., 1/2, 0.7071..
    # and the +-sqrt(1/2 + 1e-40) next to them
    tiny = F(1, 10**40)
    g1 = [F(-1), F(0), F(2)]  # 2z^2 - 1
    g2 = [F(-1, 2), F(1)]  # z - 1/2
    g3 = [F(-1, 2) - tiny, F(0), F(1)]  # z^2 - 1/2 - tiny
    L = C._squarefree(C._mul(C._mul(g1, g2), g3))
    pcs = C.pieces(L, F(-1), F(1))
    algebraic = [pc for pc in pcs if pc.interval is not None]
    assert len(algebraic) == 4
    r = 2**-0.5
    cases = {  # g: expected g(root) >= 0 at roots -sqrt(1/2+tiny), -r, r, sqrt(1/2+tiny)
        "2z^2 - 1": (g1, [True, True, True, True]),
        "1 - 2z^2": ([-c for c in g1], [False, True, True, False]),
        "z^2 - 1/2 - tiny": (g3, [True, False, False, True]),
        "-(2z^2 - 1)^2": ([-c for c in C._mul(g1, g1)], [False, True, True, False]),
        "z - 1/2": (g2, [False, False, True, True]),
        "3": ([F(3)], [True] * 4),
    }
    for name, (g, want) in cases.items():
        got = [C.nonnegative_on(g, C._squarefree(g), pc) for pc in algebraic]
        assert got == want, name
    assert [round(pc.approx(), 9) for pc in algebraic] == [-round(r, 9), -round(r, 9),
                                                            round(r, 9), round(r, 9)]


def test_work_limits_give_undecided_not_a_hang(monkeypatch):
    monkeypatch.setattr(C, "MAX_BISECTIONS", 5)
    many = [[between(Z1, F(k, 10), F(k + 1, 10))] for k in range(-10, 10)]
    r = check(many)
    assert r.status == C.UNDECIDED and "bisections" in r.message
    monkeypatch.setattr(C, "MAX_BISECTIONS", 100_000)
    assert check(many).proved
    monkeypatch.setattr(C, "MAX_GRID", 3)
    r = check(many)
    assert r.status == C.UNDECIDED and "grid pieces" in r.message
