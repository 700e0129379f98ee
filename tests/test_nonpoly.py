"""Non-polynomial dynamics: rigorous model errors, robust certificates, the checker's re-proof.

The planted system is x' = -sin(x) on X = [-1.5, 1.5], X0 = [-1, 1], T = 1, cost x(T)^2,
whose flow is x(T) = 2 atan(tan(x0 / 2) e^-T): the worst cost is at |x0| = 1.
"""

import copy
import json
import math
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy as sp

from sosvv import format as fmt
from sosvv import nonpoly
from sosvv.bound import _document, bound
from sosvv.checker import verify_bytes
from sosvv.checker.enclosure import prove_row
from sosvv.checker.expr import ExpressionError, parse
from sosvv.errors import ModelError, NotPolynomialError, ProblemFileError
from sosvv.model import Box, Cell, Problem
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parents[1]
TRUTH = (2 * math.atan(math.tan(0.5) / math.e)) ** 2  # 0.157341...
x, t = sp.symbols("x t")
z1, tau = sp.Symbol("z1"), sp.Symbol("t")


def sin_problem(degree=3, cuts=()):
    """x' = -sin(x); cells split X at the given cut points (user units)."""
    edges = [-1.5, *cuts, 1.5]
    cells = []
    for a, b in zip(edges[:-1], edges[1:]):
        region = [] if len(edges) == 2 else [x - a, b - x]
        cells.append(Cell(dynamics=[-sp.sin(x)], region=region, name=f"[{a}, {b}]"))
    return Problem(states=[x], time=t, horizon=1.0, cells=cells, X=Box({x: (-1.5, 1.5)}),
                   X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="sin1d", model_degree=degree)


def certified(problem, order):
    r = bound(problem, order)
    assert r.certified == "proved", (r.certified, r.notes)
    return r


def doc_bytes(doc):
    doc["hashes"] = {"problem": fmt.sha256_of(doc["problem"]),
                     "certificate": fmt.sha256_of(doc["certificate"])}
    return json.dumps(doc).encode()


@pytest.fixture(scope="module")
def sin_doc():
    r = certified(sin_problem(3), 3)
    return _document(r, r.margin)


# ------------------------------------------------------------ problem files
def test_problem_file_accepts_whitelisted_functions_and_nothing_else(tmp_path):
    prob, _ = load_problem(ROOT / "examples" / "sin1d.toml")
    cell = prob.normalized.cells[0]
    assert cell.expressions == ["((-2/3)*sin(((3/2)*z1)))"]
    assert 0 < cell.model_error[0] < 1e-2
    text = (ROOT / "examples" / "sin1d.toml").read_text()
    for bad, what in (("log(x)", "unknown name 'log'"), ("__import__(x)", "unknown name"),
                      ("x.real", "unexpected character")):
        p = tmp_path / "bad.toml"
        p.write_text(text.replace('"-sin(x)"', f'"{bad}"'))
        with pytest.raises(ProblemFileError, match=what):
            load_problem(p)
    p = tmp_path / "deg.toml"
    p.write_text(text.replace("degree = 3", "degree = -1"))
    with pytest.raises(ProblemFileError, match="nonpolynomial.degree"):
        load_problem(p)


def test_unsupported_constructs_and_vanishing_denominators_are_refused():
    X = Box({x: (-1.5, 1.5)})
    with pytest.raises(NotPolynomialError, match="integer powers"):
        Problem(states=[x], time=t, horizon=1, cells=[Cell([sp.sqrt(x + 2)])], X=X, X0=X,
                terminal_cost=x**2)
    with pytest.raises(NotPolynomialError, match="cannot be bounded"):  # 1/x: none near x = 0
        Problem(states=[x], time=t, horizon=1, cells=[Cell([1 / x])], X=X, X0=X,
                terminal_cost=x**2)


# --------------------------------------------------- builder's model errors
CASES = [
    (-sp.Rational(2, 3) * sp.sin(sp.Rational(3, 2) * z1), [tau, z1], {0: (0, 1), 1: (-1, 1)}, 3),
    (sp.exp(z1) * sp.tanh(z1), [tau, z1], {0: (0, 1), 1: (-1, 1)}, 4),
    (1 / (2 - z1), [tau, z1], {0: (0, 1), 1: (-1, 1)}, 2),
    (sp.cos(z1) * sp.Symbol("z2") + sp.sin(tau), [tau, z1, sp.Symbol("z2")],
     {0: (0, 1), 1: (Fraction(-1, 2), 1), 2: (-1, 1)}, 3),
]


def _fbox(box):
    return {k: (Fraction(a), Fraction(b)) for k, (a, b) in box.items()}


def _sampled_max(F, terms, allv, box):
    """A tensor grid (corners included) in 50-digit arithmetic: a lower bound of sup |F - p|."""
    import itertools

    mpmath.mp.dps = 50
    used = [i for i, s in enumerate(allv) if s in F.free_symbols]
    k = {1: 201, 2: 41, 3: 15}[len(used)]
    f = sp.lambdify(allv, F, modules="mpmath")
    axes = [[mpmath.mpf(box[i][0].numerator) / box[i][0].denominator
             + (mpmath.mpf(box[i][1].numerator) / box[i][1].denominator
                - mpmath.mpf(box[i][0].numerator) / box[i][0].denominator) * j / (k - 1)
             for j in range(k)] for i in used]
    best = 0
    for vals in itertools.product(*axes):
        pt = [mpmath.mpf(0)] * len(allv)
        for i, v in zip(used, vals):
            pt[i] = v
        p = sum(mpmath.mpf(c.numerator) / c.denominator * mpmath.fprod(pt[i] ** a for i, a in enumerate(e))
                for e, c in terms.items())
        best = max(best, abs(f(*pt) - p))
    return best


@pytest.mark.parametrize("F, allv, box, degree", CASES)
def test_builder_eps_bounds_the_error_and_is_tight(F, allv, box, degree):
    terms, eps, text, _ = nonpoly.model_row(F, allv, _fbox(box), degree, "case")
    assert eps == Fraction(float(eps))  # a binary64 value
    seen = _sampled_max(F, terms, allv, _fbox(box))
    assert seen <= mpmath.mpf(eps.numerator) / eps.denominator  # rigorous: nothing sampled exceeds it
    assert eps <= 1.10 * float(seen) + 1e-12  # and not loose


@pytest.mark.parametrize("F, allv, box, degree", CASES)
def test_checker_reproof_agrees_with_the_builder(F, allv, box, degree):
    terms, eps, text, _ = nonpoly.model_row(F, allv, _fbox(box), degree, "case")
    names = tuple(str(s) for s in allv)
    tree = parse(text, names)
    assert prove_row(tree, terms, eps, _fbox(box), names) is None
    # the builder's eps is at most (1 + 1/128)(1 + 1/256) times a value attained: 2% less is false
    why = prove_row(tree, terms, eps * Fraction(98, 100), _fbox(box), names)
    assert why is not None and "exceeds eps" in why


def test_checker_refutes_one_ulp_at_a_corner_and_proves_the_exact_value():
    # e = sin(z1) - 0 on [-1, 1]: sup |e| = sin(1), attained at the corners
    names = ("t", "z1")
    tree = parse("sin(z1)", names)
    box = {0: (Fraction(0), Fraction(1)), 1: (Fraction(-1), Fraction(1))}
    mpmath.mp.dps = 50
    s1 = mpmath.sin(1)
    below = float(s1)
    below = below if Fraction(below) < Fraction(str(s1)) else math.nextafter(below, 0)
    above = math.nextafter(below, 1)
    assert prove_row(tree, {}, Fraction(above), box, names) is None
    why = prove_row(tree, {}, Fraction(below), box, names)
    assert "exceeds eps" in why and "z1 = " in why


def test_unprovable_enclosures_are_rejected_naming_the_box():
    names = ("t", "z1")
    box = {0: (Fraction(0), Fraction(1)), 1: (Fraction(-1), Fraction(1))}
    # 1/z1 is unbounded near 0: no eps is provable, and the stuck box is near z1 = 0
    why = prove_row(parse("1/z1", names), {}, Fraction(10**100), box, names, max_boxes=200)
    assert "could not be proved within 200 boxes" in why and "z1 in [" in why
    lo, hi = (float(s) for s in why.split("z1 in [")[1].split("]")[0].split(","))
    assert lo <= 0 <= hi


def test_hostile_expressions_are_malformed_not_crashes(sin_doc):
    for text in ("+".join(["z1"] * 600), "(" * 600 + "z1" + ")" * 600, "sin(" * 300 + "z1" + ")" * 300):
        doc = copy.deepcopy(sin_doc)
        doc["problem"]["cells"][0]["nonpolynomial"]["expressions"] = [text]
        rep = verify_bytes(doc_bytes(doc))
        assert rep.category == "malformed" and "deeper" in rep.message


def test_expression_grammar_is_strict():
    names = ("t", "z1")
    assert parse("-z1^2", names) == ("neg", ("pow", ("var", 1), 2))
    assert parse("1/(2 - z1)^(-3)", names)[0] == "div"
    for bad in ("z1 ** 2", "z1^z1", "z1^2^3", "log(z1)", "z2", "sin z1", "1e5", "z1 +", "(z1",
                "__import__('os')", "z1^100"):
        with pytest.raises(ExpressionError):
            parse(bad, names)


# ------------------------------------------------------------- the bounds
def test_robust_bound_is_above_the_truth_and_approaches_it():
    # deg v = 2d + 1 - deg p: a model of degree 5 needs order 5 to keep v of degree 6
    results = {}
    for degree, order, cuts in ((3, 2, ()), (3, 4, ()), (5, 5, ()), (3, 4, (0.0,))):
        r = certified(sin_problem(degree, cuts), order)
        results[(degree, order, cuts)] = r.certified_bound
        assert r.certified_bound >= TRUTH, (degree, order, cuts, r.certified_bound)
    gap = {k: v - TRUTH for k, v in results.items()}
    assert gap[(3, 4, ())] < gap[(3, 2, ())]
    assert gap[(5, 5, ())] < gap[(3, 4, ())] / 5 and gap[(5, 5, ())] < 1e-3  # finer model
    assert gap[(3, 4, (0.0,))] < gap[(3, 4, ())] / 2  # more cells


def test_model_error_shrinks_with_degree_and_cells():
    e = {d: sin_problem(d).normalized.cells[0].model_error[0] for d in (1, 3, 5)}
    assert e[5] < e[3] / 10 < e[1] / 100
    split = sin_problem(3, (0.0,)).normalized.cells
    assert max(c.model_error[0] for c in split) < e[3] / 2


def test_box_regions_narrow_the_model_and_the_checker_agrees():
    cells = [Cell([-sp.sin(x)], region=Box({x: (-1.5, 0)}), name="L"),
             Cell([-sp.sin(x)], region=Box({x: (0, 1.5)}), name="R")]
    prob = Problem(states=[x], time=t, horizon=1, cells=cells, X=Box({x: (-1.5, 1.5)}),
                   X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="boxcells", model_degree=3)
    linear = sin_problem(3, (0.0,)).normalized.cells
    for c, d in zip(prob.normalized.cells, linear):  # (x - a)(b - x) >= 0 narrows like x - a, b - x
        assert abs(c.model_error[0] - d.model_error[0]) < 1e-6 * d.model_error[0]
    assert certified(prob, 2).certified_bound >= TRUTH


# ------------------------------------------------- the file and the checker
def test_robust_certificate_is_proved_for_the_nonpolynomial_system(sin_doc):
    cell = sin_doc["problem"]["cells"][0]
    assert cell["nonpolynomial"]["expressions"] == ["((-2/3)*sin(((3/2)*z1)))"]
    cells = [o for o in sin_doc["certificate"]["obligations"] if o["kind"] == "cell"]
    assert sorted(o["vertex"] for o in cells) == [[-1], [1]]
    rep = verify_bytes(doc_bytes(copy.deepcopy(sin_doc)))
    assert rep.category == "proved"
    assert "for the non-polynomial system itself" in rep.message


def _true_sup(doc):
    """sup |F - p| on [-1, 1] to 40 digits (critical points of e refined by findroot)."""
    mpmath.mp.dps = 40
    dyn = doc["problem"]["cells"][0]["dynamics"][0]
    coef = {e[1]: Fraction(float.fromhex(c)) if "x" in c else Fraction(c)
            for e, c in zip(dyn["exponents"], dyn["coefficients"])}

    def e(z):
        return (-mpmath.mpf(2) / 3 * mpmath.sin(mpmath.mpf(3) / 2 * z)
                - sum(mpmath.mpf(c.numerator) / c.denominator * z**k for k, c in coef.items()))

    cands = [mpmath.mpf(-1), mpmath.mpf(1)]
    grid = np.linspace(-1, 1, 2001)
    vals = [float(e(mpmath.mpf(g))) for g in grid]
    for i in range(1, len(grid) - 1):
        if abs(vals[i]) >= abs(vals[i - 1]) and abs(vals[i]) >= abs(vals[i + 1]):
            cands.append(mpmath.findroot(lambda z: mpmath.diff(e, z), mpmath.mpf(grid[i])))
    return max(abs(e(c)) for c in cands if -1 <= c <= 1)


def test_eps_one_ulp_too_small_is_rejected_with_the_point(sin_doc):
    doc = copy.deepcopy(sin_doc)
    sup = Fraction(mpmath.nstr(_true_sup(doc), 40))
    below = float(sup)
    if Fraction(below) >= sup:
        below = math.nextafter(below, 0)
    assert Fraction(math.nextafter(below, 1)) >= sup - Fraction(1, 10**35)  # one ulp below
    doc["problem"]["cells"][0]["nonpolynomial"]["eps"] = [float.hex(below)]
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "rejected"
    assert "model error exceeds eps" in rep.message and "z1 = " in rep.message


def test_wrong_claimed_enclosure_of_a_sin_row_is_rejected(sin_doc):
    for expr in ("((-2/3)*sin(((5/3)*z1)))", "((-2/3)*sin(((3/2)*z1))) + 0.01",
                 "(-2/3)*cos(3/2*z1)"):
        doc = copy.deepcopy(sin_doc)
        doc["problem"]["cells"][0]["nonpolynomial"]["expressions"] = [expr]
        rep = verify_bytes(doc_bytes(doc))
        assert rep.category == "rejected", expr
        assert "cell 0" in rep.message and "exceeds eps" in rep.message, rep.message


def test_vertex_obligations_are_required_and_validated(sin_doc):
    doc = copy.deepcopy(sin_doc)
    obls = doc["certificate"]["obligations"]
    doc["certificate"]["obligations"] = [o for o in obls if o.get("vertex") != [1]]
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "rejected" and "missing obligation" in rep.message
    doc = copy.deepcopy(sin_doc)
    for o in doc["certificate"]["obligations"]:
        o.pop("vertex", None)  # the plain cell identity: robust ones are missing, plain extra
    assert verify_bytes(doc_bytes(doc)).category == "rejected"
    doc = copy.deepcopy(sin_doc)
    next(o for o in doc["certificate"]["obligations"] if "vertex" in o)["vertex"] = [2]
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "malformed" and "vertex" in rep.malformed_path
    doc = copy.deepcopy(sin_doc)
    doc["problem"]["cells"][0]["nonpolynomial"]["expressions"] = ["sin(z1) + __x"]
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "malformed" and rep.malformed_path.endswith("expressions[0]")
    doc = copy.deepcopy(sin_doc)
    doc["problem"]["cells"][0]["nonpolynomial"]["eps"] = ["-1"]
    assert verify_bytes(doc_bytes(doc)).category == "malformed"


def test_dropping_the_model_block_does_not_turn_a_robust_file_into_a_plain_one(sin_doc):
    # without "nonpolynomial" the vertex obligations are not allowed: nothing slips through
    doc = copy.deepcopy(sin_doc)
    del doc["problem"]["cells"][0]["nonpolynomial"]
    assert verify_bytes(doc_bytes(doc)).category in ("malformed", "rejected")


def test_polynomial_problems_write_plain_files():
    X = Box({x: (-1.5, 1.5)})
    prob = Problem(states=[x], time=t, horizon=1, cells=[Cell([-x**3])], X=X,
                   X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="cubic")
    r = certified(prob, 2)
    doc = _document(r, r.margin)
    assert "nonpolynomial" not in doc["problem"]["cells"][0]
    assert all("vertex" not in o for o in doc["certificate"]["obligations"])
    assert "non-polynomial" not in doc["problem"]["claim"]["statement"]


def test_robust_barrier_is_proved_and_its_enclosure_rechecked():
    from sosvv.certificate import build_barrier_certificate
    from sosvv.safety import barrier

    prob = sin_problem(3)
    cs = barrier(prob, 2)
    doc = build_barrier_certificate(prob.normalized, cs)
    assert sorted(o["vertex"] for o in doc["certificate"]["obligations"] if o["kind"] == "cell") \
        == [[-1], [1]]
    rep = verify_bytes(doc_bytes(copy.deepcopy(doc)))
    assert rep.category == "proved" and "for the non-polynomial system itself" in rep.message
    doc["problem"]["cells"][0]["nonpolynomial"]["expressions"] = ["((-2/3)*sin(((3/2)*z1))) - 0.01"]
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "rejected" and "exceeds eps" in rep.message


def test_robust_lyapunov_proves_an_ultimate_bound_of_the_expected_size():
    # x' = -sin(x), z = x / 1.5: V = a z^2 decreases along p + w (|w| <= eps, p ~ -z near
    # 0) wherever |z| > ~eps, so the inner level is ~ a eps^2 (a = the level, V = a on the
    # faces); convergence to 0 is not what is proved
    from sosvv.certificate import build_lyapunov_certificate
    from sosvv.safety import lyapunov

    prob = sin_problem(3)
    cs = lyapunov(prob, 2)
    inner = cs.info["inner"]
    eps = prob.max_model_error
    assert cs.level > 1 and 0 < inner["decrease"]
    assert cs.level * eps**2 < inner["inner_level"] < 10 * cs.level * eps**2
    doc = build_lyapunov_certificate(prob.normalized, cs)
    assert sorted(o["vertex"] for o in doc["certificate"]["obligations"]
                  if o["kind"] == "cell") == [[-1], [1]]
    assert "ultimate bound" in doc["problem"]["claim"]["statement"]
    rep = verify_bytes(doc_bytes(copy.deepcopy(doc)))
    assert rep.category == "proved" and rep.claim == "ultimate-bound", rep.message
    assert "convergence to 0 is not claimed" in rep.message
    assert "for the non-polynomial system itself" in rep.message
    # an inner level below what the Gram matrices prove: the residual exceeds delta
    bad = copy.deepcopy(doc)
    bad["certificate"]["inner_level"] = fmt.encode_number(inner["inner_level"] / 4)
    assert verify_bytes(doc_bytes(bad)).category == "rejected"
    # the robust form's parameters are required with a model block, refused without one
    bad = copy.deepcopy(doc)
    del bad["certificate"]["decrease"]
    assert verify_bytes(doc_bytes(bad)).category == "rejected"
    # an inner level at or above the level proves nothing about invariance
    bad = copy.deepcopy(doc)
    bad["certificate"]["inner_level"] = fmt.encode_number(cs.level * 1.01)
    rep = verify_bytes(doc_bytes(bad))
    assert rep.category == "rejected"
    # the enclosure is re-proved: a wrong expression is caught
    bad = copy.deepcopy(doc)
    bad["problem"]["cells"][0]["nonpolynomial"]["expressions"] = ["((-2/3)*sin(((3/2)*z1))) - 0.01"]
    rep = verify_bytes(doc_bytes(bad))
    assert rep.category == "rejected" and "exceeds eps" in rep.message


def _graft_model_block(doc, sin_doc):
    """``doc`` (a file about the polynomial model of sin_problem) with sin_doc's model block
    (eps and the expression -sin) grafted onto its cell: a file that speaks of the
    non-polynomial system while its obligations are the nominal ones."""
    doc = copy.deepcopy(doc)
    doc["problem"]["cells"][0]["nonpolynomial"] = copy.deepcopy(
        sin_doc["problem"]["cells"][0]["nonpolynomial"])
    return doc_bytes(doc)


def test_robust_peak_is_proved_for_the_system_and_bounds_the_truth(sin_doc):
    from sosvv.kinds.peak import build_peak_certificate, peak

    prob = sin_problem(3)
    r = peak(prob, 2, "x**2")
    assert r.found
    # x' = -sin(x) from [-1, 1]: |x| decreases, the peak of x^2 is 1 (at t = 0)
    assert 1.0 <= r.proved_bound <= 1.05
    doc = build_peak_certificate(prob.normalized, r, r.x, r.claim)
    assert sorted(o["vertex"] for o in doc["certificate"]["obligations"]
                  if o["kind"] == "cell") == [[-1], [1]]
    assert "nonpolynomial" in doc["problem"]["cells"][0]
    assert "non-polynomial system" in doc["problem"]["claim"]["statement"]
    rep = verify_bytes(doc_bytes(copy.deepcopy(doc)))
    assert rep.category == "proved" and "for the non-polynomial system itself" in rep.message
    # the nominal solve (eps = 0) is about the polynomial model: no model block, no vertices
    nom = peak(prob.nominal(), 2, "x**2")
    ndoc = build_peak_certificate(prob.nominal().normalized, nom, nom.x, nom.claim)
    assert "nonpolynomial" not in ndoc["problem"]["cells"][0]
    assert nom.gamma_star <= r.gamma_star + 1e-9


def test_a_nominal_peak_or_lyapunov_file_with_a_grafted_model_block_is_not_proved(sin_doc):
    # the checker derives the robust (vertex) obligations from the model block itself: a
    # peak file whose obligations are the polynomial model's cannot claim the real system
    from sosvv.kinds.peak import build_peak_certificate, peak

    nom = sin_problem(3).nominal()
    r = peak(nom, 2, "x**2")
    doc = build_peak_certificate(nom.normalized, r, r.x, r.claim)
    assert verify_bytes(doc_bytes(copy.deepcopy(doc))).category == "proved"
    rep = verify_bytes(_graft_model_block(doc, sin_doc))
    assert rep.category == "rejected" and "missing obligation" in rep.message

    from sosvv.certificate import build_lyapunov_certificate
    from sosvv.safety import lyapunov

    X = Box({x: (-1.5, 1.5)})
    lin = Problem(states=[x], time=t, horizon=1, cells=[Cell([-x])], X=X,
                  X0=Box({x: (-1, 1)}), terminal_cost=x**2, name="sin1d")
    cs = lyapunov(lin, 1)
    ldoc = build_lyapunov_certificate(lin.normalized, cs)
    assert verify_bytes(doc_bytes(copy.deepcopy(ldoc))).category == "proved"
    # a Lyapunov file of the polynomial model with the block grafted: its cell obligations
    # are the nominal ones and it has no inner level (the robust form's ultimate bound)
    rep = verify_bytes(_graft_model_block(ldoc, sin_doc))
    assert rep.category == "rejected" and "inner_level" in rep.message


def test_the_simulation_integrates_the_expression_not_the_model():
    # x' = -sin(x) from x0 = 1: tan(x/2) = tan(1/2) e^-t, so x(1) = 2 atan(tan(1/2) / e)
    import math

    from sosvv.simulate import _trajectory, simulation_cells

    prob = sin_problem(3).normalized
    X = [g.to_float() for g in prob.X]
    z0 = np.array([1 / 1.5])  # x0 = 1 in the normalised state z = x / 1.5
    true = 2 * math.atan(math.tan(0.5) / math.e) / 1.5
    zs, left, _, ok = _trajectory(z0, simulation_cells(prob), X, 1e-11, "LSODA", 10)
    zm, _, _, _ = _trajectory(z0, simulation_cells(prob, system=False), X, 1e-11, "LSODA", 10)
    assert ok and not left and abs(zs[0] - true) < 1e-8
    assert abs(zm[0] - true) > 1e-5  # the cubic model's trajectory is another one
    nominal = sin_problem(3).nominal().normalized  # no expressions: the model itself
    zn, _, _, _ = _trajectory(z0, simulation_cells(nominal), X, 1e-11, "LSODA", 10)
    assert zn[0] == zm[0]


def test_validate_on_nonpolynomial_dynamics_is_about_the_system():
    import math

    from sosvv.verdict import Outcome, validate

    v = validate(sin_problem(3), orders=(2, 3), samples=50)
    true = (2 * math.atan(math.tan(0.5) / math.e)) ** 2  # the worst case, from x0 = +-1
    assert v.outcome is Outcome.VALIDATED and v.barrier_order is not None
    assert true <= v.certified_bound <= 1.2 * true  # robust: holds for the system
    assert v.worst_simulated_cost <= true  # samples of X0, simulated as the system
    assert any("the verdict is about the system" in n for n in v.notes)
    assert "  about: the non-polynomial system itself" in v.to_text()
    poly = validate(sin_problem(3).nominal(), orders=(2,), samples=20)
    assert poly.about == "the polynomial dynamics as given"  # its polynomial model only


def test_saturation_becomes_cells_and_the_bound_covers_the_simulation(tmp_path):
    from scipy.integrate import solve_ivp

    from sosvv.nonpoly import SAT

    y = sp.Symbol("y")
    prob = Problem(states=[x, y], time=t, horizon=1, cells=[Cell([y, -SAT(2 * x + y, -1, 1)])],
                   X=Box({x: (-1, 1), y: (-1, 1)}), X0=Box({x: (-0.5, 0.5), y: (-0.5, 0.5)}),
                   terminal_cost=x**2 + y**2, name="sat")
    assert [c.dynamics[1] for c in prob.cells] == [1, -2 * x - y, -1]
    assert all(c.model_error is None for c in prob.normalized.cells)  # exact pieces: no eps
    r = certified(prob, 2)
    worst = 0.0
    for a in np.linspace(-0.5, 0.5, 9):
        for b in np.linspace(-0.5, 0.5, 9):
            s = solve_ivp(lambda _, w: [w[1], -np.clip(2 * w[0] + w[1], -1, 1)], [0, 1], [a, b],
                          rtol=1e-10, atol=1e-12, max_step=0.01)
            if np.all(np.abs(s.y) <= 1):
                worst = max(worst, s.y[0, -1] ** 2 + s.y[1, -1] ** 2)
    assert worst <= r.certified_bound
    # a piece empty on X is dropped; a non-number limit or a non-polynomial argument is refused
    narrow = Problem(states=[x], time=t, horizon=1, cells=[Cell([-SAT(x, -5, 1)])],
                     X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2)
    assert len(narrow.cells) == 2
    for bad in (SAT(x, y, 1), SAT(sp.sin(x), -1, 1), SAT(x, 1, -1)):
        with pytest.raises(ModelError, match="sat|lo and hi|polynomial"):
            Problem(states=[x], time=t, horizon=1, cells=[Cell([-bad])], X=Box({x: (-1.5, 1.5)}),
                    X0=Box({x: (-1, 1)}), terminal_cost=x**2)
    f = tmp_path / "sat.toml"
    f.write_text((ROOT / "examples" / "sin1d.toml").read_text().replace('"-sin(x)"', '"-sat(2*x, -1, 1)"'))
    p, _ = load_problem(f)
    assert len(p.cells) == 3


def test_cli_bound_verify_end_to_end(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "sosvv.cli", "bound", str(ROOT / "examples" / "sin1d.toml"),
                        "--order", "2", "--certificate-dir", str(tmp_path), "--verify"],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "rigorous model error eps: x' " in r.stdout
    assert "[proved <=" in r.stdout
    assert "holds for the non-polynomial system itself" in r.stdout
    v = subprocess.run([sys.executable, "-m", "sosvv.cli", "verify", str(tmp_path / "sin1d-d2.json")],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert v.returncode == 0 and "for the non-polynomial system itself" in v.stdout
    j = subprocess.run([sys.executable, "-m", "sosvv.cli", "bound", str(ROOT / "examples" / "sin1d.toml"),
                        "--order", "1", "--json", "--quiet"],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    model = json.loads(j.stdout)["model_error"]
    assert model[0]["cell"] == "all" and 0 < model[0]["eps"][0] < 1e-2


def test_cli_peak_on_a_nonpolynomial_file_is_about_the_system(tmp_path):
    # x' = -sin(x) from |x0| <= 1: |x| never grows, the peak of x^2 is 1 (at t = 0)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "sosvv.cli", "peak", str(ROOT / "examples" / "sin1d.toml"),
                        "--of", "x^2", "--order", "2", "--out", str(tmp_path), "--verify", "--json",
                        "--quiet"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    assert out["about"].startswith("the non-polynomial system itself")
    assert 1.0 <= out["proved_bound"] <= 1.01
    v = subprocess.run([sys.executable, "-m", "sosvv.cli", "verify", out["orders"][0]["certificate"]],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert v.returncode == 0 and "for the non-polynomial system itself" in v.stdout


def test_cli_lyapunov_on_a_nonpolynomial_file_says_ultimate_bound(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "sosvv.cli", "lyapunov",
                        str(ROOT / "examples" / "sin1d.toml"), "--order", "2",
                        "--certificate-dir", str(tmp_path), "--verify"],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "[proved]" in r.stdout and "convergence to 0 is not claimed" in r.stdout
    v = subprocess.run([sys.executable, "-m", "sosvv.cli", "verify", "--json",
                        str(tmp_path / "sin1d-lyapunov-d2.json")],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert v.returncode == 0 and '"ultimate-bound"' in v.stdout


def test_robust_lyapunov_ultimate_bound_holds_where_the_origin_is_unstable(tmp_path):
    # x' = -x + sin(8x)/2: 0 is unstable (slope 3) and the equilibria x = sin(8x)/2 lie in
    # |x| <= 1/2; the claim is not stability of 0 but the ultimate bound {V <= c_in},
    # which must contain every equilibrium and attract every simulated trajectory
    from scipy.integrate import solve_ivp

    from sosvv.certificate import build_lyapunov_certificate
    from sosvv.safety import lyapunov

    prob = Problem(states=[x], time=t, horizon=1.0, cells=[Cell([-x + sp.sin(8 * x) / 2])],
                   X=Box({x: (-3, 3)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2,
                   name="unstable0", model_degree=1)
    cs = lyapunov(prob, 2)
    inner = cs.info["inner"]
    doc = build_lyapunov_certificate(prob.normalized, cs)
    rep = verify_bytes(doc_bytes(doc))
    assert rep.category == "proved" and rep.claim == "ultimate-bound", rep.message
    V = cs.polynomial  # in z = x / 3

    def Vx(xs):
        return V(np.column_stack([np.zeros(len(xs)), np.asarray(xs) / 3.0]))

    eq = [r for r in np.linspace(-0.6, 0.6, 12001) if abs(-r + math.sin(8 * r) / 2) < 2e-4]
    assert eq and max(Vx(eq)) <= inner["inner_level"]  # every equilibrium is inside
    for x0 in np.linspace(-2.9, 2.9, 13):  # from {V < c}, into {V <= c_in} and staying
        assert Vx([x0])[0] < cs.level
        sol = solve_ivp(lambda s, y: [-y[0] + math.sin(8 * y[0]) / 2], (0, 20), [x0],
                        rtol=1e-10, atol=1e-12, dense_output=True)
        tail = sol.sol(np.linspace(10, 20, 201))[0]
        assert max(Vx(tail)) <= inner["inner_level"] * (1 + 1e-9)
