"""Issue 17 item 4: barriers with uncertain parameters (no faces for constant states),
the absolute back-off floor (a cost near zero is provable), X0's box inferred from
its inequalities, X0 outside X detected, and every bundled example's verdict."""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from sosvv.checker import verify_bytes, verify_file
from sosvv.checker.box import derive_box
from sosvv.checker import load_bytes
from sosvv.checker.driver import claim_sentence
from sosvv.checker.kind_bound import FROM_X0_CAP_X
from sosvv.errors import X0OutsideXError
from sosvv.format import sha256_of
from sosvv.model import Box, Cell, Problem, Semialgebraic
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
CERTS = ROOT / "certificates"


def _rehash(doc: dict) -> bytes:
    doc["hashes"] = {"problem": sha256_of(doc["problem"]),
                     "certificate": sha256_of(doc["certificate"])}
    return json.dumps(doc).encode()


def _faces(doc):
    return sorted((o["face"]["state"], o["face"]["side"]) for o in doc["certificate"]["obligations"]
                  if o["kind"] == "face")


# ------------------------------------------------------------ parameter faces (checker)
def test_handmade_parameter_barrier_without_parameter_faces_is_proved():
    path = CERTS / "valid" / "handmade-barrier-param.json"
    doc = json.loads(path.read_text("utf-8"))
    assert _faces(doc) == [(0, -1), (0, 1)]  # none for c (state 1)
    r = verify_file(path, ("A", "B"))
    assert r.category == "proved", r.to_text()


def test_nonzero_dynamics_row_makes_the_parameter_faces_required():
    doc = json.loads((CERTS / "valid" / "handmade-barrier-param.json").read_text("utf-8"))
    doc["problem"]["cells"][0]["dynamics"][1] = {"exponents": [[0, 0, 1]],
                                                 "coefficients": ["-1/64"]}
    r = verify_bytes(_rehash(doc), ("A", "B"))
    assert r.category == "rejected"
    assert "missing obligation: face 2+" in r.to_text()
    assert "missing obligation: face 2-" in r.to_text()


def test_parameter_wider_in_X0_than_in_X_is_rejected():
    doc = json.loads((CERTS / "valid" / "handmade-barrier-param.json").read_text("utf-8"))
    doc["problem"]["sets"]["X0"][1] = {"exponents": [[0, 0, 0], [0, 0, 2]],
                                       "coefficients": ["4", "-1"]}  # c in [-2, 2]
    r = verify_bytes(_rehash(doc), ("A", "B"))
    assert r.category == "rejected"
    assert "X0 is not shown to lie inside X" in r.to_text()
    assert "missing obligation: face 2+" in r.to_text()  # no longer a constant state


def test_parameter_faces_when_present_are_checked():
    """Faces of a constant state are optional, not ignored: a file that carries them has
    them checked. Here B - eps = z^2 - 3/4 on the faces c = +-1 is false at z = 0
    (which is why a barrier need not, and usually cannot, satisfy them)."""
    doc = json.loads((CERTS / "valid" / "handmade-barrier-param.json").read_text("utf-8"))
    one = [[0, 0, 0]]
    for side in (-1, 1):
        doc["certificate"]["obligations"].append({
            "name": f"face 2{'+' if side > 0 else '-'}", "kind": "face", "cell": None,
            "face": {"state": 1, "side": side},
            "multipliers": [{"constraint": None, "basis": one, "gram": ["1/4"]}]})
    r = verify_bytes(_rehash(doc), ("A", "B"))
    assert r.category == "rejected"
    faces = [o for o in r.level("A").obligations if o.name.startswith("face 2")]
    assert len(faces) == 2 and all(o.status != "proved" for o in faces)


# ------------------------------------------------------------ parameter faces (builder)
@pytest.mark.slow
def test_builder_proves_the_uncertain_pendulum_barrier_without_parameter_faces(tmp_path):
    from sosvv.certificate import build_barrier_certificate, write_certificate
    from sosvv.safety import barrier

    problem, _ = load_problem(EXAMPLES / "pendulum-uncertain.toml")
    assert problem.normalized.state_names == ["theta", "omega", "c"]
    b = barrier(problem, 2)
    assert b.found
    path = tmp_path / "b.json"
    write_certificate(build_barrier_certificate(problem.normalized, b), path)
    doc = json.loads(path.read_text("utf-8"))
    assert _faces(doc) == [(0, -1), (0, 1), (1, -1), (1, 1)]  # theta, omega; not c
    assert verify_file(path, ("A", "B")).category == "proved"
    # the same file with c's dynamics row made nonzero: c's faces are then required
    doc["problem"]["cells"][0]["dynamics"][2] = {"exponents": [[0, 0, 0, 1]],
                                                 "coefficients": ["-1/1024"]}
    r = verify_bytes(_rehash(doc), ("A", "B"))
    assert r.category == "rejected" and "missing obligation: face 3+" in r.to_text()


@pytest.mark.slow
def test_f16_case1_with_the_papers_effectiveness_interval_has_a_proved_barrier(tmp_path):
    """Lambda in [0.4, 1] (the paper's uncertain effectiveness) is a parameter: with
    faces on its interval no barrier can exist; without them order 2 is proved."""
    from sosvv.certificate import build_barrier_certificate, write_certificate
    from sosvv.f16.interval import effectiveness_interval_case
    from sosvv.safety import barrier, constant_states

    problem, _ = effectiveness_interval_case()
    assert constant_states(problem.normalized) == {problem.normalized.state_names.index("Lambda")}
    b = barrier(problem, 2)
    assert b.found
    path = tmp_path / "lambda-barrier.json"
    write_certificate(build_barrier_certificate(problem.normalized, b), path)
    assert verify_file(path, ("A", "B")).category == "proved"


# ------------------------------------------------------------ absolute back-off floor
def test_zero_cost_bound_is_proved_thanks_to_the_absolute_floor(monkeypatch):
    from sosvv import bound as B
    from sosvv.bound import bound

    problem, _ = load_problem(EXAMPLES / "prajna.toml")
    r = bound(problem, 1)
    assert r.certified == "proved", r.notes
    assert 0 < r.certified_bound < 1e-6  # the cost is 0: a bound near zero, not a loose one
    assert any("absolute back-offs" in n for n in r.notes)
    # without the absolute 1e-9 of every rung and without facial reduction (which proves
    # the first solve here, at ~6e-13), only the floors create slack
    # (and without the interior re-solve, which also makes slack: below)
    monkeypatch.setattr(B, "FACE_TOL", 0.0)
    r = bound(problem, 1, margin_abs=0.0, combine=False, shrink=False)
    assert r.certified == "proved" and 0 < r.certified_bound < 1e-6, r.notes
    assert r.floor is not None and r.backoff is None  # the kept solution is a floor's
    assert r.attempt == f"floor {r.floor:g}"
    without = bound(problem, 1, floors=(), margin_abs=0.0, shrink=False)
    assert without.certified != "proved"  # the relative back-offs alone create no slack
    # the interior re-solve (every Gram block >= delta I, delta = 1e-4 x 1e-6 S here) does
    inner = bound(problem, 1, floors=(), margin_abs=0.0)
    assert inner.certified == "proved" and 0 < inner.certified_bound < 1e-6, inner.notes
    assert "interior point (Gram blocks >= " in inner.attempt
    # with the segment from the first solve to the floor's interior point (the default),
    # a point far below the floor is proved
    seg = bound(problem, 1, margin_abs=0.0, shrink=False)
    assert seg.certified == "proved" and 0 < seg.certified_bound < r.certified_bound * 1e-3
    assert seg.attempt.startswith("first solve + ") and seg.attempt.endswith(f"(floor {r.floor:g})")


def test_floors_are_not_used_when_gamma_star_is_not_tiny():
    from sosvv.bound import bound

    problem, _ = load_problem(EXAMPLES / "cubic1d.toml")
    r = bound(problem, 2)
    assert r.certified == "proved"
    assert not any("absolute back-offs" in n for n in r.notes)
    assert r.floor is None and not r.attempt.startswith("floor")  # no floor was kept


# ------------------------------------------------------------ X0's box from its inequalities
def test_disc_X0_box_is_inferred_exactly():
    problem, _ = load_problem(EXAMPLES / "prajna.toml")
    prob = problem.normalized
    X0 = [dict(zip(g.exps, g.coefs)) for g in prob.X0]
    box = derive_box(X0, prob.nvars)
    assert box[1] == (F(1, 3), F(2, 3)) and box[2] == (F(-1, 6), F(1, 6))


def test_off_centre_ellipse_box_contains_every_point_of_the_set():
    rng = np.random.default_rng(1)
    for _ in range(40):
        a1, a2 = (F(int(k), 7) for k in rng.integers(1, 30, 2))
        m1, m2 = (F(int(k), 11) for k in rng.integers(-15, 15, 2))
        rho = F(int(rng.integers(1, 40)), 13)
        # g = rho - a1 (z1 - m1)^2 - a2 (z2 - m2)^2, expanded
        g = {(0, 0, 0): rho - a1 * m1 * m1 - a2 * m2 * m2, (0, 1, 0): 2 * a1 * m1,
             (0, 2, 0): -a1, (0, 0, 1): 2 * a2 * m2, (0, 0, 2): -a2}
        g = {e: c for e, c in g.items() if c}
        box = derive_box([g], 3)
        pts = rng.uniform(-6, 6, (4000, 2))
        vals = [float(rho - a1 * (F(x) - m1) ** 2 - a2 * (F(y) - m2) ** 2) for x, y in pts[:400]]
        inside = pts[:400][np.array(vals) >= 0]
        for (lo, hi), col in ((box[1], 0), (box[2], 1)):
            assert np.all(inside[:, col] >= float(lo)) and np.all(inside[:, col] <= float(hi))
        # tight: the box is the ellipse's own bounding box (to rounding)
        assert abs(float(box[1][1] - box[1][0]) - 2 * float((rho / a1)) ** 0.5) < 1e-9


def test_empty_ellipse_gives_a_degenerate_box_and_linear_only_gives_none():
    g = {(0, 0, 0): F(-5), (0, 1, 0): F(1), (0, 2, 0): F(-1), (0, 0, 2): F(-1)}  # rho < 0
    box = derive_box([g], 3)
    assert box[1][0] == box[1][1]
    g2 = {(0, 0, 0): F(1), (0, 1, 0): F(1), (0, 0, 2): F(-1)}  # linear in z1: unbounded
    assert derive_box([g2], 3)[1] is None


# ------------------------------------------------------------ X0 outside X
def _vdp(X0, X=None):
    x1, x2, t = sp.symbols("x1 x2 t")
    return Problem(states=[x1, x2], time=t, horizon=1,
                   cells=[Cell([x2, -x1 + x2 - x1**2 * x2])],
                   X=X or Box({x1: (-1.5, 1.5), x2: (-1.5, 1.5)}), X0=X0, terminal_cost=x1**2)


def test_X0_wider_than_X_is_a_typed_error_with_the_coordinate_and_a_point():
    x1, x2 = sp.symbols("x1 x2")
    with pytest.raises(X0OutsideXError) as e:
        _vdp(Box({x1: (-2, 2), x2: (-0.1, 0.1)}))
    msg = str(e.value)
    assert "x1 = -2 is outside X's range [-1.5, 1.5]" in msg
    assert "(x1 = -2, x2 = 0)" in msg


def test_X0_outside_a_semialgebraic_X_is_detected_and_X0_equal_to_X_is_not():
    x1, x2 = sp.symbols("x1 x2")
    disc = Semialgebraic([2 - x1**2 - x2**2], box=Box({x1: (-1.5, 1.5), x2: (-1.5, 1.5)}))
    with pytest.raises(X0OutsideXError, match="violates one of X's constraints"):
        _vdp(Box({x1: (-1.2, 1.2), x2: (-1.2, 1.2)}), X=disc)
    _vdp(Box({x1: (-1.5, 1.5), x2: (-1.5, 1.5)}))  # touching the boundary is inside
    _vdp(Box({x1: (-1, 1), x2: (-1, 1)}), X=disc)  # corners at radius sqrt 2: inside


def test_X0_outside_X_from_the_cli_is_a_usage_error(tmp_path, capsys):
    from sosvv.cli import main

    text = (EXAMPLES / "vdp2.toml").read_text("utf-8").replace(
        "box = { x1 = [0.4, 0.6]", "box = { x1 = [-2, 2]")
    f = tmp_path / "bad.toml"
    f.write_text(text, "utf-8")
    assert main(["bound", str(f), "--order", "1"]) == 2
    err = capsys.readouterr().err
    assert "X0 is not inside X" in err and "x1 = -2" in err and "Traceback" not in err


def test_terminal_claim_sentence_names_X0_cap_X_when_X0_is_not_inside_X():
    cert = load_bytes((CERTS / "valid" / "handmade-decay.json").read_bytes())
    assert FROM_X0_CAP_X not in claim_sentence(cert)
    wide = {(0, 0): F(4), (0, 2): F(-1)}  # z in [-2, 2], X is [-1, 1]
    cert2 = dataclasses.replace(cert, problem=dataclasses.replace(cert.problem, X0=(wide,)))
    assert claim_sentence(cert2).endswith(FROM_X0_CAP_X)


# ------------------------------------------------------------ bundled examples
VERDICTS = {
    "cubic1d": "validated",
    "piecewise2": "validated",
    "prajna": "validated",
    "vdp2": "validated",
    "pendulum-uncertain": "validated",
}


# non-polynomial examples: `validate` refuses them (its simulation would be of the polynomial
# model, not of the system); `sosvv bound` proves robust bounds for them (tests/test_nonpoly.py)
NONPOLYNOMIAL = {"sin1d", "pendulum-sin"}


def test_every_bundled_example_has_an_expected_verdict():
    assert {p.stem for p in EXAMPLES.glob("*.toml")} == set(VERDICTS) | NONPOLYNOMIAL


def test_validate_on_a_non_polynomial_example_is_about_the_system(capsys):
    # x' = -sin(x): simulated as sin itself, barrier and bound robust to the model error
    # (examples/pendulum-sin.toml: the same, 47 CPU s, in the README)
    from sosvv.cli import main

    assert main(["validate", str(EXAMPLES / "sin1d.toml"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "sin1d: VALIDATED" in out
    assert "  about: the non-polynomial system itself (robust to the model error)" in out


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(VERDICTS))
def test_bundled_example_verdict(name, tmp_path):
    from sosvv.verdict import validate

    problem, _ = load_problem(EXAMPLES / f"{name}.toml")
    v = validate(problem, [1, 2, 3], samples=50, certificate_dir=tmp_path)  # `sosvv validate`
    assert v.verdict == VERDICTS[name], v.to_text()
    assert v.barrier_order is not None and v.certified_bound is not None
    for c in v.certificates:  # every figure reported comes from a file the checker re-proves
        if c["category"] == "proved":
            assert verify_file(c["file"], ("A", "B")).category == "proved"
