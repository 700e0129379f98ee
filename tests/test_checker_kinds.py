"""The barrier_safety and lyapunov kinds (docs/certificate-kinds.md): accounting,
side conditions, level C, mutations, and files written by the builder."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest

from sosvv import format as fmt
from sosvv.checker import verify_bytes, verify_file

ROOT = Path(__file__).resolve().parent.parent
VALID = ROOT / "certificates" / "valid"
BARRIER = json.loads((VALID / "handmade-barrier.json").read_text("utf-8"))
LYAP = json.loads((VALID / "handmade-lyapunov.json").read_text("utf-8"))


def _finalize(doc):
    doc["hashes"] = {
        "problem": fmt.sha256_of(doc["problem"]),
        "certificate": fmt.sha256_of(doc["certificate"]),
    }
    return json.dumps(doc).encode("utf-8")


def _poly(terms):
    items = sorted(terms.items())
    return {
        "exponents": [list(e) for e, _ in items],
        "coefficients": [fmt.encode_number(Fraction(c)) for _, c in items],
    }


def _fig(report, level, name):
    return Fraction(report.level(level).figures[name])


def test_handmade_kinds_proved_with_exact_figures():
    b = verify_file(VALID / "handmade-barrier.json")
    assert b.category == "proved" and _fig(b, "A", "margin_proved") == Fraction(1, 4)
    lyap = verify_file(VALID / "handmade-lyapunov.json")
    assert lyap.category == "proved"
    for lv in "AB":
        assert _fig(lyap, lv, "level_proved") == Fraction(1, 2)
        assert _fig(lyap, lv, "eps_cell") == Fraction(1, 2)


def test_lyapunov_residual_is_charged_against_eps():
    d = copy.deepcopy(LYAP)
    tiny = Fraction(1, 2**20)
    d["certificate"]["lyapunov"] = _poly({(0, 2): 1, (0, 4): tiny})
    r = verify_bytes(_finalize(d), ("A", "B"))
    assert r.category == "proved", r.to_text()
    # cell j: -V' f gains 4 tiny z^4 * (1, 2); the cell bases [z] cannot absorb z^4
    assert _fig(r, "A", "eps_cell") == Fraction(1, 2) - 8 * tiny
    assert _fig(r, "A", "eps_positive") == Fraction(1, 2)  # absorbed into s0(z, z^2)
    assert _fig(r, "A", "level_proved") == Fraction(1, 2)  # constant absorbed by the faces


def test_lyapunov_linear_residual_is_not_provable():
    d = copy.deepcopy(LYAP)
    d["problem"]["cells"][0]["dynamics"][0] = _poly({(0, 1): -1, (0, 0): Fraction(1, 1024)})
    r = verify_bytes(_finalize(d), ("A",))
    assert r.category == "rejected"
    assert "degree <= 1" in r.to_text()


def _infinite_barrier():
    d = copy.deepcopy(BARRIER)
    d["problem"]["claim"]["horizon"] = "infinite"
    cell0 = d["certificate"]["obligations"][1]
    cell0["multipliers"] = [
        {"constraint": None, "basis": [[0, 0], [0, 1]], "gram": ["1/2", "0", "1"]}
    ]
    return d


def test_barrier_infinite_horizon_and_decay():
    d = _infinite_barrier()
    r = verify_bytes(_finalize(d), ("A", "B"))
    assert r.category == "proved", r.to_text()
    assert "for all t >= 0" in r.message
    d["certificate"]["decay"] = "0"
    r = verify_bytes(_finalize(d), ("A",))
    assert r.category == "rejected" and "decay must be" in r.to_text()


def test_barrier_avoid_unsafe_form():
    d = copy.deepcopy(BARRIER)
    d["problem"]["claim"]["form"] = "avoid_XU"
    d["problem"]["sets"]["XU"] = [_poly({(0, 2): 1, (0, 0): Fraction(-3, 4)})]  # |z| >= sqrt(3)/2
    obls = [o for o in d["certificate"]["obligations"] if o["kind"] != "face"]
    obls.append({"name": "unsafe", "kind": "unsafe", "cell": None, "face": None, "multipliers": [
        {"constraint": {"set": "XU", "index": 0}, "basis": [[0, 0]], "gram": ["1"]}]})  # fmt: skip
    d["certificate"]["obligations"] = obls
    r = verify_bytes(_finalize(d), ("A", "B", "C"), samples=40)
    assert r.category == "proved", r.to_text()
    assert r.level("C").details["entered_XU_share"] == 0
    d["problem"]["sets"]["XU"] = [_poly({(0, 2): 1, (0, 0): Fraction(-1, 16)})]  # |z| >= 1/4
    r = verify_bytes(_finalize(d), ("A", "C"), samples=40)
    assert r.category == "rejected" and r.level("C").status == "refuted"


def test_level_c_refutes_a_barrier_for_reversed_dynamics():
    bad = ROOT / "certificates" / "invalid" / "rejected--barrier-dynamics-reversed.json"
    r = verify_file(bad, ("C",), samples=40)
    assert r.level("C").status == "refuted"


def _numbers(obj, path=()):
    if isinstance(obj, str) and fmt.is_number(obj):
        yield path
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numbers(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, (*path, i))


@pytest.mark.parametrize("doc", [BARRIER, LYAP], ids=["barrier", "lyapunov"])
def test_certificate_number_mutations_never_proved_by_b_alone(doc):
    for path in _numbers(doc["certificate"]):
        for factor in (Fraction(3, 2), Fraction(-1)):
            d = copy.deepcopy(doc)
            node = d["certificate"]
            for k in path[:-1]:
                node = node[k]
            s = node[path[-1]]
            v = Fraction(float.fromhex(s)) if "x" in s else Fraction(s)
            node[path[-1]] = fmt.encode_number(v * factor if v else Fraction(1, 64))
            r = verify_bytes(_finalize(d), ("A", "B"))
            a, b = r.level("A"), r.level("B")
            assert not (b.status == "proved" and a.status != "proved"), (path, r.to_text())


def _builder(tmp_path, *args):
    cmd = [sys.executable, "-m", "sosvv.cli", *args, "--certificate-dir", str(tmp_path)]
    # the timeout only guards against a hang (a slow, loaded machine must not turn this
    # test into a skip): a builder that fails or writes nothing fails the test
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=1800,
                          cwd=ROOT)  # fmt: skip
    files = sorted(tmp_path.glob("*.json"))
    assert files, f"builder wrote no certificate: {proc.stdout[-200:]} {proc.stderr[-200:]}"
    return files


@pytest.mark.parametrize(
    "args",
    [
        ["barrier", "examples/vdp2.toml", "--order", "3"],
        ["barrier", "examples/prajna.toml", "--unsafe", "--horizon", "infinite", "--order", "2"],
        ["lyapunov", "examples/piecewise2.toml", "--order", "1"],
    ],
    ids=["barrier-stay", "barrier-unsafe-infinite", "lyapunov"],
)
def test_builder_files_of_the_other_kinds_verify(tmp_path, args):
    for f in _builder(tmp_path, *args):
        r = verify_file(f, ("A", "B"))
        assert r.category == "proved", r.to_text()
