"""The F-16 loops on the full Morelli plant as problem files, and the robust machinery they use
(cells with non-box regions from sat, polynomial rows modelled, degree per row, --nominal)."""

import copy
import json
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from sosvv import format as fmt
from sosvv import nonpoly
from sosvv.bound import _document, bound
from sosvv.checker import verify_bytes
from sosvv.f16 import plantfile
from sosvv.f16.cases import scenario
from sosvv.f16.controllers import ALPHA_SYM, E_SYM, Q_SYM, W_SYM, closed_loop
from sosvv.model import Box, Cell, Problem
from sosvv.nonpoly import SAT
from sosvv.problemfile import load_problem

x, y, t = sp.symbols("x y t")


def _doc_bytes(doc):
    doc["hashes"] = {"problem": fmt.sha256_of(doc["problem"]),
                     "certificate": fmt.sha256_of(doc["certificate"])}
    return json.dumps(doc).encode()


@pytest.mark.parametrize("name", sorted(plantfile.PLANT_VARIANTS))
def test_committed_plant_files_are_the_generators_output(name):
    case, controller, pieces = plantfile.PLANT_VARIANTS[name]
    text = plantfile.plant_problem_text(case, controller, pieces=pieces, name=name)
    assert plantfile.plant_path(name).read_text() == text


def _cells_of(path):
    import tomllib

    data = tomllib.loads(path.read_text())
    loc = {"sat": SAT, "sin": sp.sin, "cos": sp.cos, "e_int": E_SYM, "alpha": ALPHA_SYM,
           "q": Q_SYM, "W": W_SYM}
    return data, [([sp.sympify(g, locals=loc) for g in c["region"]],
                   [sp.sympify(f, locals=loc) for f in c["dynamics"]]) for c in data["cells"]]


@pytest.mark.parametrize("name", sorted(plantfile.PLANT_VARIANTS))
def test_plant_rows_are_the_plants_own_evaluation(name):
    """At random points of each cell, the file's rows (sat as a clip) equal the plant's
    Python field (np.clip at the elevator limit, the disturbance where |alpha| <= hw)."""
    case, controller, _ = plantfile.PLANT_VARIANTS[name]
    data, cells = _cells_of(plantfile.plant_path(name))
    field = closed_loop(controller, scenario(case)).numpy_field()
    names = [s["name"] for s in data["states"]]
    assert names == ["e_int", "alpha", "q"] + (["W"] if controller == "mrac" else [])
    syms = (E_SYM, ALPHA_SYM, Q_SYM, W_SYM)[:len(names)]
    box = np.array([data["X"]["box"][s] for s in names], dtype=float)
    rng = np.random.default_rng(15)
    clip = {"sat": lambda u, lo, hi: np.clip(u, lo, hi)}
    worst = 0.0
    for region, rows in cells:
        assert len(rows) == len(names)
        fn = sp.lambdify(syms, rows, modules=[clip, "numpy"])
        lo = float(sp.solve(region[0], ALPHA_SYM)[0])
        hi = float(sp.solve(region[1], ALPHA_SYM)[0])
        P = rng.uniform(box[:, 0], box[:, 1], size=(200, len(names))).T
        P[1] = rng.uniform(lo, hi, size=200)
        mine = np.array([np.broadcast_to(v, (200,)) for v in fn(*P)], dtype=float)
        ref = field(0.0, P)
        worst = max(worst, float(np.max(np.abs(mine - ref) / np.maximum(1, np.abs(ref)))))
    assert worst < 1e-12
    # and a changed constant would show: the plant at another thrust differs by far more
    other = closed_loop(controller, scenario(case),
                        plantfile.DEFAULT_OPTIONS.replace(thrust=8001.0)).numpy_field()
    P = rng.uniform(box[:, 0], box[:, 1], size=(50, len(names))).T
    assert np.max(np.abs(other(0.0, P) - field(0.0, P))) > 1e-6


@pytest.mark.parametrize("name", sorted(plantfile.PLANT_VARIANTS))
def test_plant_files_load_with_sat_cells_and_modelled_rows(name, monkeypatch):
    """The loader accepts the file: sat splits each alpha cell into three, the checker-side
    cover proof passes, and every alpha'/q' row goes to the model (a stub here: the real
    models take minutes; the benchmark computes them)."""
    seen = []

    def stub(F, allv, box, degree, what, region=(), auto=False, slack=None):
        seen.append((what, degree, len(region)))
        return {tuple([0] * len(allv)): Fraction(0)}, Fraction(1), nonpoly.to_text(F), degree

    monkeypatch.setattr(nonpoly, "model_row", stub)
    prob, relax = load_problem(plantfile.plant_path(name))
    case, _, pieces = plantfile.PLANT_VARIANTS[name]
    n_alpha = pieces + (2 if case == 2 else 0)
    assert len(prob.cells) == 3 * n_alpha
    assert relax["orders"] == [1, 2, 3]
    assert len(seen) == 2 * 3 * n_alpha  # the alpha' and q' rows; e_int' = alpha is exact
    assert {d for _, d, _ in seen} == {3}
    assert all(r >= 3 for _, _, r in seen)  # alpha interval + the sat piece's inequalities


# ------------------------------------------------- a small stand-in, proved end to end
def _sat_pendulum():
    """theta' = omega, omega' = -sin(theta) + sat(-2 theta - omega, -1/2, 1/2): the F-16's
    structure in two states (a trig row and a saturated feedback whose pieces are cells
    with non-box regions)."""
    return Problem(states=[x, y], time=t, horizon=1.0,
                   cells=[Cell([y, -sp.sin(x) + SAT(-2 * x - y, -sp.Rational(1, 2),
                                                      sp.Rational(1, 2))])],
                   X=Box({x: (-1.5, 1.5), y: (-1.5, 1.5)}),
                   X0=Box({x: (-0.5, 0.5), y: (-0.5, 0.5)}),
                   terminal_cost=x**2 + y**2, name="sat-pendulum", model_degree=3)


@pytest.fixture(scope="module")
def sat_doc():
    r = bound(_sat_pendulum(), 2)
    assert r.certified == "proved", r.notes
    return r, _document(r, r.margin)


def test_stand_in_robust_certificate_is_proved_and_bounds_the_simulation(sat_doc):
    from scipy.integrate import solve_ivp

    r, doc = sat_doc
    cells = doc["problem"]["cells"]
    assert len(cells) == 3 and all("nonpolynomial" in c for c in cells)
    assert sum(len(c["region"]) for c in cells) == 4  # 1 + 2 + 1 sat inequalities
    rep = verify_bytes(_doc_bytes(copy.deepcopy(doc)))
    assert rep.category == "proved", rep.message
    worst = 0.0
    for a in np.linspace(-0.5, 0.5, 7):
        for b in np.linspace(-0.5, 0.5, 7):
            s = solve_ivp(lambda _, w: [w[1], -np.sin(w[0]) + np.clip(-2 * w[0] - w[1], -.5, .5)],
                          [0, 1], [a, b], rtol=1e-10, atol=1e-12)
            if np.all(np.abs(s.y) <= 1.5):
                worst = max(worst, s.y[0, -1] ** 2 + s.y[1, -1] ** 2)
    assert 0 < worst <= r.certified_bound


def test_stand_in_tampered_eps_is_rejected(sat_doc):
    _, doc = sat_doc
    for j in range(3):
        bad = copy.deepcopy(doc)
        eps = bad["problem"]["cells"][j]["nonpolynomial"]["eps"]
        i = next(k for k, e in enumerate(eps) if Fraction(float.fromhex(e) if "x" in e else e) > 0)
        eps[i] = float.hex(float(Fraction(float.fromhex(eps[i]) if "x" in eps[i] else eps[i]))
                           / 4)
        rep = verify_bytes(_doc_bytes(bad))
        assert rep.category == "rejected", rep.message
        assert f"cell {j}" in rep.message and "eps" in rep.message


def test_region_pruning_is_only_outside_the_cell():
    """The builder's eps and the checker's re-proof are over the cell, not its box: on the
    slab |x + y| <= 1/4 of [-1, 1]^2, F = (x + y)^4 is modelled by 0 with eps ~ 1/256; the
    same claim on the whole box (no region) is refuted, and a smaller eps on the slab too."""
    from sosvv.checker.enclosure import prove_row
    from sosvv.checker.expr import parse

    box = {0: (Fraction(0), Fraction(1)), 1: (Fraction(-1), Fraction(1)),
           2: (Fraction(-1), Fraction(1))}
    z1, z2 = sp.symbols("z1 z2")
    region = [sp.Rational(1, 4) - z1 - z2, z1 + z2 + sp.Rational(1, 4)]
    upper, _ = nonpoly.error_bound((z1 + z2) ** 4, sp.Integer(0), [z1, z2],
                                   {z1: box[1], z2: box[2]}, region=region)
    # sound (>= the true 1/256 at x + y = +-1/4) and, although the slab is slanted, close;
    # on the whole box the sup is 16
    assert Fraction(1, 256) <= upper <= Fraction(1, 256) * Fraction(5, 4)
    names = ("t", "z1", "z2")
    tree = parse("((z1 + z2)^4)", names)
    reg = [{(0, 0, 0): Fraction(1, 4), (0, 1, 0): Fraction(-1), (0, 0, 1): Fraction(-1)},
           {(0, 0, 0): Fraction(1, 4), (0, 1, 0): Fraction(1), (0, 0, 1): Fraction(1)}]
    eps = Fraction(nonpoly.float_up(upper * (1 + Fraction(nonpoly.SLACK))))
    assert prove_row(tree, {}, eps, box, names, region=reg) is None
    assert "exceeds eps" in prove_row(tree, {}, eps, box, names)
    assert "exceeds eps" in prove_row(tree, {}, Fraction(1, 300), box, names, region=reg)


def test_polynomial_rows_of_high_degree_are_modelled_and_proved():
    """x' = -x - x^5 with polynomial_rows = "model" at degree 3: a cubic model with eps > 0,
    the checker re-proves it; kept exact (degree 5) by default."""
    kw = dict(states=[x], time=t, horizon=1.0, cells=[Cell([-x - x**5])],
              X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=x**2,
              model_degree=3)
    exact = Problem(**kw)
    assert exact.normalized.cells[0].model_error is None
    prob = Problem(**kw, model_polynomials=True)
    cell = prob.normalized.cells[0]
    assert 0 < float(cell.model_error[0]) < 0.5
    assert max(sum(e) for e in cell.dynamics[0].exps) <= 3
    r = bound(prob, 2)
    assert r.certified == "proved", r.notes
    rep = verify_bytes(_doc_bytes(_document(r, r.margin)))
    assert rep.category == "proved"


def test_degree_per_row_and_auto(tmp_path):
    """degree = { state = k } per row; auto = true picks the lowest degree within 1.25 of the
    best: for -sin(x) that is 3 (degrees 0-2 are far worse, 4 no better than 3)."""
    F = -sp.sin(sp.Symbol("z1"))
    allv = [sp.Symbol("t"), sp.Symbol("z1")]
    box = {0: (Fraction(0), Fraction(1)), 1: (Fraction(-1), Fraction(1))}
    _, e3, _, d3 = nonpoly.model_row(F, allv, box, 3, "row")
    _, ea, _, da = nonpoly.model_row(F, allv, box, 4, "row", auto=True)
    assert d3 == 3 and da == 3 and ea == e3
    text = """name = "two"
[time]
horizon = 1.0
[[states]]
name = "a"
[[states]]
name = "b"
[X]
box = { a = [-1, 1], b = [-1, 1] }
[X0]
box = { a = [-0.5, 0.5], b = [-0.5, 0.5] }
[cost]
terminal = "a^2"
[[cells]]
dynamics = ["-sin(a)", "-sin(b)"]
[nonpolynomial]
degree = { a = 1, b = 3 }
"""
    f = tmp_path / "two.toml"
    f.write_text(text)
    prob, _ = load_problem(f)
    dyn = prob.normalized.cells[0].dynamics
    assert [max(sum(e) for e in p.exps) for p in dyn] == [1, 3]
    # slack: eps = (1 + slack) x the rigorous bound, so slack = 1 doubles it (to rounding)
    f.write_text(text.replace("degree = { a = 1, b = 3 }", "degree = 3\nslack = 1.0"))
    wide, _ = load_problem(f)
    f.write_text(text.replace("degree = { a = 1, b = 3 }", "degree = 3"))
    tight, _ = load_problem(f)
    ratio = float(wide.normalized.cells[0].model_error[0] / tight.normalized.cells[0].model_error[0])
    assert 1.9 < ratio < 2.1
    from sosvv.errors import ProblemFileError

    for bad, msg in (('degree = { c = 1 }', "unknown state"), ('degree = { a = -1 }', "integer"),
                     ('auto = 1', "true or false"), ('polynomial_rows = "all"', "exact"),
                     ('slack = -1', "number in")):
        f.write_text(text.replace("degree = { a = 1, b = 3 }", bad))
        with pytest.raises(ProblemFileError, match=msg):
            load_problem(f)


def test_nominal_drops_eps_and_bounds_below_the_robust_bound():
    """Problem.nominal(): the same polynomial models without eps (about the model only);
    its bound is <= the robust one (w = 0 is the mean of W's vertices)."""
    prob = Problem(states=[x], time=t, horizon=1.0, cells=[Cell([-sp.sin(x)])],
                   X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2,
                   name="sin1d", model_degree=1)
    nom = prob.nominal()
    assert nom.name == "sin1d-model" and prob.max_model_error > 0 and nom.max_model_error == 0
    assert nom.normalized.cells[0].dynamics == prob.normalized.cells[0].dynamics
    r0, r1 = bound(nom, 3), bound(prob, 3)
    assert r0.dual_bound <= r1.dual_bound + 1e-7
    assert r1.dual_bound - r0.dual_bound > 1e-3  # eps ~ 0.1 at degree 1: the growth shows


def test_cli_nominal_prints_both_bounds_and_eps(tmp_path):
    """sosvv bound --nominal: per order the robust bound with eps beside it, and the
    polynomial model's bound (eps = 0, its own certificate, "for the polynomial model only")."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root), OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "sosvv.cli", "bound", str(root / "examples" / "sin1d.toml"),
           "--order", "3", "--nominal", "--quiet", "--certificate-dir", str(tmp_path),
           "--verify"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=root, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "polynomial model (eps = 0): bound " in r.stdout
    assert "for the polynomial model only" in r.stdout and "eps <= 0.00245" in r.stdout
    assert (tmp_path / "sin1d-model-d3.json").is_file()
    j = subprocess.run(cmd + ["--json"], capture_output=True, text=True, cwd=root, env=env)
    row = json.loads(j.stdout)["orders"][0]
    assert row["eps_max"] == pytest.approx(0.00245, rel=1e-2)
    nom = row["nominal"]
    assert nom["checker"] == "proved" and nom["verdict"].startswith("proved <=")
    assert nom["dual_bound"] < row["dual_bound"]  # eps > 0 costs something
    assert "polynomial model only" in nom["about"]


def test_checker_cancels_polynomial_summands_before_ball_arithmetic():
    """F = 10^6 (z1 + z2)^3 + z1^4 with p = 10^6 (z1 + z2)^3: the checker merges F's
    polynomial summands with p exactly, so |F - p| = z1^4 <= 1 is proved at once (ball
    arithmetic on F and p apart would see 10^6-wide enclosures), and 0.99 is refuted."""
    from sosvv.checker.enclosure import _cancel, prove_row
    from sosvv.checker.expr import parse

    names = ("t", "z1", "z2")
    box = {0: (Fraction(0), Fraction(1)), 1: (Fraction(-1), Fraction(1)),
           2: (Fraction(-1), Fraction(1))}
    tree = parse("(1000000*((z1 + z2)^3) + (z1^4) + sin(z2)*0)", names)
    p = {}
    for a in range(4):  # 10^6 (z1 + z2)^3 expanded
        p[(0, a, 3 - a)] = Fraction(10**6 * (1, 3, 3, 1)[a])
    rest, q = _cancel(tree, p, 3)
    assert q == {(0, 4, 0): Fraction(-1)}  # only -z1^4 is left of the polynomial part
    assert prove_row(tree, p, Fraction(1), box, names) is None
    assert "exceeds eps" in prove_row(tree, p, Fraction(99, 100), box, names)
