"""Spatio-temporal splitting (issue 13): planted closed-form bounds, split certificates the
checker proves, and files it must reject (a broken face identity, a broken time gluing, a
missing or repeated piece, a dropped obligation), plus the typed input errors."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest
import sympy as sp

from sosvv import format as fmt
from sosvv.autosplit import auto_split
from sosvv.bound import _document, bound
from sosvv.checker import MalformedCertificate, load_bytes, verify_bytes
from sosvv.errors import ProblemFileError
from sosvv.model import Box, Cell, Problem
from sosvv.problemfile import load_problem
from sosvv.split import Split, SplitError, make_split, parse_split_text

ROOT = Path(__file__).resolve().parent.parent
TRUTH = math.exp(-2.0)  # x' = -x, x(0) in [0.5, 1], T = 1: max x(T)^2 = e^-2

x, t = sp.symbols("x t")


def decay(**kw) -> Problem:
    return Problem(states=[x], time=t, horizon=1.0, cells=[Cell([-x])], X=Box({x: (-1, 1)}),
                   X0=Box({x: (0.5, 1)}), terminal_cost=x**2, name="decay", **kw)


def solve(prob, split, order=1):
    r = bound(prob, order, split=split, solver="clarabel")
    assert r.certified == "proved", r.notes
    return r


@pytest.fixture(scope="module")
def prob():
    return decay()


@pytest.fixture(scope="module")
def grid_doc(prob):
    """A certificate split in time (3 pieces) and in x (at 0.75): 6 pieces."""
    r = solve(prob, make_split(prob, time=3, states={"x": [0.75]}))
    return json.loads(json.dumps(_document(r, r.margin)))


def _bytes(doc) -> bytes:
    doc = copy.deepcopy(doc)
    doc["hashes"] = {"problem": fmt.sha256_of(doc["problem"]),
                     "certificate": fmt.sha256_of(doc["certificate"])}
    return json.dumps(doc).encode()


def _shift_constant(poly, delta: Fraction) -> None:
    terms = {tuple(e): c for e, c in zip(poly["exponents"], poly["coefficients"])}
    zero = (0,) * len(poly["exponents"][0])
    old = terms.get(zero, "0")
    val = Fraction(float.fromhex(old)) if "x" in old else Fraction(old)
    terms[zero] = fmt.encode_number(val + delta)
    items = sorted(terms.items())
    poly["exponents"] = [list(e) for e, _ in items]
    poly["coefficients"] = [c for _, c in items]


# ------------------------------------------------------------- planted bounds
def test_split_bound_is_above_the_truth_and_below_the_unsplit_bound(prob):
    unsplit = solve(prob, None).certified_bound
    previous = unsplit
    for k in (2, 4):  # nested refinements: the bound can only go down (to solver accuracy)
        b = solve(prob, make_split(prob, time=k)).certified_bound
        assert TRUTH <= b <= previous * (1 + 1e-5)
        previous = b
    assert previous < unsplit - 0.02  # order 1 unsplit 0.203; 4 time pieces 0.149
    both = solve(prob, make_split(prob, time=4, states={"x": 2})).certified_bound
    assert TRUTH <= both <= previous * (1 + 1e-5)


def test_split_at_order_two_is_near_the_truth(prob):
    b = solve(prob, make_split(prob, time=2), order=2).certified_bound
    assert TRUTH <= b <= TRUTH * (1 + 1e-3)


def test_time_cells_and_a_split_at_their_switching_time():
    """x' = -x until t = 0.5, then x' = 0 (two time cells, as the F-16 disturbance cell):
    max x(1)^2 = e^-1.  Split at t = 0.25 and 0.5: the hold cell's time box [0.5, 1] misses
    the first slab, so that (piece, cell) identity is vacuous, is not built, and the checker
    derives that itself (cells that only touch a slab, at t = 0.5, keep their identity)."""
    p = Problem(states=[x], time=t, horizon=1.0, X=Box({x: (-1, 1)}), X0=Box({x: (0.5, 1)}),
                terminal_cost=x**2, name="switch",
                cells=[Cell([-x], region=[sp.Rational(1, 2) - t], name="decay"),
                       Cell([0], region=[t - sp.Rational(1, 2)], name="hold")])
    truth = math.exp(-1.0)
    unsplit = solve(p, None).certified_bound
    r = solve(p, make_split(p, time=[0.25, 0.5]))
    assert truth <= r.certified_bound <= unsplit * (1 + 1e-5)
    cells = [(o.cell, o.piece) for o in r.relaxation.obligations if o.kind == "cell"]
    assert sorted(cells) == [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2)]
    assert verify_bytes(_bytes(_document(r, r.margin))).category == "proved"


def test_file_values_are_exact_and_faces_agree(grid_doc):
    cert = load_bytes(_bytes(grid_doc))
    assert len(cert.pieces) == 6 and cert.value_function == {}
    from sosvv.checker import poly as P

    lo, hi = cert.pieces[0], cert.pieces[1]  # same slab, below and above x = 3/4
    assert lo.box[1] == (-1, Fraction(3, 4)) and hi.box[1] == (Fraction(3, 4), 1)
    c = Fraction(3, 4)
    assert P.substitute_value(lo.value_function, 1, c) == P.substitute_value(hi.value_function, 1, c)
    assert lo.value_function != hi.value_function


# ----------------------------------------------------------------- the checker
def test_checker_proves_a_split_certificate(grid_doc):
    rep = verify_bytes(_bytes(grid_doc), levels=("A", "B", "C"))
    assert rep.category == "proved", rep.message
    names = {o.name for o in rep.level("A").obligations}
    assert "time_glue piece 0" in names and "cell 0 piece 5" in names
    assert TRUTH <= rep.level("A").gamma_proved_float


def test_broken_face_identity_is_rejected(grid_doc):
    doc = copy.deepcopy(grid_doc)
    _shift_constant(doc["certificate"]["pieces"][1]["value_function"], Fraction(1, 10**6))
    rep = verify_bytes(_bytes(doc))
    assert rep.category == "rejected"
    assert "piece 0 and piece 1 disagree on their shared face z1 = 0.75 (x = 0.75)" in rep.message


def test_broken_time_gluing_is_rejected(prob):
    r = solve(prob, make_split(prob, time=2))
    doc = _document(r, r.margin)
    assert verify_bytes(_bytes(doc)).category == "proved"
    # raise the later piece's value function: v_0(1/2, z) >= v_1(1/2, z) fails by 1
    _shift_constant(doc["certificate"]["pieces"][1]["value_function"], Fraction(1))
    rep = verify_bytes(_bytes(doc))
    assert rep.category == "rejected"
    glue = [o for o in rep.level("A").obligations if o.kind == "time_glue"]
    assert glue and glue[0].status == "refuted"


def test_missing_piece_is_rejected(grid_doc):
    doc = copy.deepcopy(grid_doc)
    c = doc["certificate"]
    del c["pieces"][3]
    c["obligations"] = [o for o in c["obligations"] if o["piece"] != 3]
    for o in c["obligations"]:
        o["piece"] -= o["piece"] > 3
    rep = verify_bytes(_bytes(doc))
    assert rep.category == "rejected"
    assert "no piece covers t in [0.333333, 0.666667], x in [0.75, 1]" in rep.message


def test_repeated_piece_is_rejected(grid_doc):
    doc = copy.deepcopy(grid_doc)
    doc["certificate"]["pieces"][3] = copy.deepcopy(doc["certificate"]["pieces"][2])
    rep = verify_bytes(_bytes(doc))
    assert rep.category == "rejected"
    assert "piece 2 and piece 2 are the same box" in rep.message or "same box" in rep.message


def test_dropped_gluing_obligation_is_rejected(grid_doc):
    doc = copy.deepcopy(grid_doc)
    c = doc["certificate"]
    c["obligations"] = [o for o in c["obligations"]
                        if not (o["kind"] == "time_glue" and o["piece"] == 2)]
    rep = verify_bytes(_bytes(doc))
    assert rep.category == "rejected"
    assert "missing obligation: time_glue piece 2" in rep.message


def test_loader_rejects_malformed_split_files(grid_doc):
    doc = copy.deepcopy(grid_doc)
    doc["certificate"]["value_function"] = doc["certificate"]["pieces"][0]["value_function"]
    with pytest.raises(MalformedCertificate, match="must be empty"):
        load_bytes(_bytes(doc))
    doc = copy.deepcopy(grid_doc)
    doc["certificate"]["obligations"][0]["piece"] = 6
    with pytest.raises(MalformedCertificate, match="out of range"):
        load_bytes(_bytes(doc))
    doc = copy.deepcopy(grid_doc)
    doc["certificate"]["pieces"][0]["box"][0] = ["1/3", "0"]
    with pytest.raises(MalformedCertificate, match="lo < hi"):
        load_bytes(_bytes(doc))
    doc = copy.deepcopy(grid_doc)
    del doc["certificate"]["obligations"][0]["piece"]
    with pytest.raises(MalformedCertificate, match="piece"):
        load_bytes(_bytes(doc))


def test_split_file_matches_the_schema(grid_doc):
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(grid_doc, fmt.schema())


# ------------------------------------------------------------------ automatic
def test_auto_split_lowers_the_certified_bound(prob):
    lines = []
    res = auto_split(prob, 1, max_pieces=4, solver="clarabel", progress=lines.append)
    bounds = [s.certified for s in res.steps]
    assert all(b is not None for b in bounds) and len(bounds) >= 2
    assert all(TRUTH <= b for b in bounds)
    assert all(b2 <= b1 * (1 + 1e-5) for b1, b2 in zip(bounds, bounds[1:]))
    assert res.best.certified < bounds[0]
    assert any("try bisect" in ln for ln in lines) and "stopped" in lines[-1]
    hit = auto_split(prob, 1, target=1.0, solver="clarabel")  # the unsplit bound meets it
    assert len(hit.steps) == 1 and hit.stop.startswith("target reached")


# ----------------------------------------------------------------- input errors
def test_split_specifications_are_checked(prob):
    assert make_split(prob, time=[0.25, 0.5]).time == (Fraction(1, 4), Fraction(1, 2))
    assert make_split(prob, states={"x": 2}).states == ((0, (Fraction(0),)),)
    assert parse_split_text("auto", prob) == "auto"
    s = parse_split_text("time=2,x=0.5", prob)
    assert s == Split((Fraction(1, 2),), ((0, (Fraction(1, 2),)),)) and s.npieces == 4
    for bad, what in [({"time": 0}, ">= 1"), ({"time": [0.5, 0.25]}, "increase strictly"),
                      ({"time": [1.0]}, "outside the open range"),
                      ({"states": {"y": [0.0]}}, "not a state"),
                      ({"states": {"x": [1.0]}}, "outside"), ({"time": "3"}, "expected"),
                      ({"time": 300}, "more than")]:
        with pytest.raises(SplitError, match=what):
            make_split(prob, **bad)
    for bad in ["", "time", "time=x", "time=2,time=3", "x=1:"]:
        with pytest.raises(SplitError):
            parse_split_text(bad, prob)


TOML = """
name = "decay"
[time]
horizon = 1.0
[[states]]
name = "x"
[X]
box = {{ x = [-1, 1] }}
[X0]
box = {{ x = [0.5, 1] }}
[cost]
terminal = "x^2"
[[cells]]
dynamics = ["-x"]
[relaxation]
orders = [1]
solver = "clarabel"
{split}
"""


def test_problem_file_split_table(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(TOML.format(split="[split]\ntime = [0.5]\nstates = { x = [0.75] }"))
    _, defaults = load_problem(f)
    assert defaults["split"].npieces == 4
    for bad, what in [("[split]\ntime = [1.5]", "split"), ("[split]\nspace = 2", "unknown key"),
                      ("[split]\nstates = [1]", "split.states"), ('split = "auto"', "split")]:
        f.write_text(TOML.format(split=bad))
        with pytest.raises(ProblemFileError, match=what):
            load_problem(f)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sosvv.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                                    "OPENBLAS_NUM_THREADS": "1"})


def test_cli_split(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(TOML.format(split=""))
    for bad in ("time=0", "time=2,y=0.0", "time=abc"):
        p = _cli("bound", str(f), "--split", bad, "--quiet")
        assert p.returncode == 2 and "split" in p.stderr and "Traceback" not in p.stderr
    p = _cli("bound", str(f), "--target", "0.1", "--quiet")
    assert p.returncode == 2 and "--split auto" in p.stderr
    p = _cli("bound", str(f), "--split", "time=2", "--certificate-dir", str(tmp_path / "c"),
             "--verify", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "split: 2 pieces (t at 0.5 s)" in p.stdout and "[proved <= 0.16406" in p.stdout
    assert (tmp_path / "c" / "decay-d1-split2.json").exists()
    p = _cli("bound", str(f), "--split", "auto", "--max-pieces", "2", "--target", "0.17")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "target 0.17" in p.stdout and "stopped: target reached" in p.stdout
    assert "try bisect time [0, 1] s" in p.stderr


def test_cli_split_rule(tmp_path):
    # --split-rule picks auto_split's rule; it belongs to --split auto (usage error alone)
    f = tmp_path / "d.toml"
    f.write_text(TOML.format(split=""))
    p = _cli("bound", str(f), "--split-rule", "occupation", "--quiet")
    assert p.returncode == 2 and "--split-rule belong to --split auto" in p.stderr
    p = _cli("bound", str(f), "--split", "auto", "--split-rule", "bisect", "--quiet")
    assert p.returncode == 2 and "invalid choice: 'bisect'" in p.stderr
    p = _cli("bound", str(f), "--split", "auto", "--max-pieces", "2", "--split-rule",
             "occupation", "--json", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    doc = json.loads(p.stdout)
    assert doc["rule"] == "occupation"
    steps = doc["auto_split"][0]["steps"]
    assert steps and all("move " not in t["what"] for st in steps for t in st["tried"])
    p = _cli("bound", str(f), "--split", "auto", "--max-pieces", "2", "--json", "--quiet")
    doc = json.loads(p.stdout)  # the default rule moves the break point after bisecting
    assert doc["rule"] == "sensitivity"
    assert any("move " in t["what"] for st in doc["auto_split"][0]["steps"] for t in st["tried"])
