"""Verification semantics: residual accounting, gamma_proved, mutations, levels, the
report, the CLI and the loader's robustness."""

from __future__ import annotations

import argparse
import copy
import io
import json
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sosvv import format as fmt
from sosvv.checker import (
    MalformedCertificate,
    Report,
    load_bytes,
    psd,
    verify_bytes,
    verify_file,
)
from sosvv.checker import cli as vcli

ROOT = Path(__file__).resolve().parent.parent
VALID = ROOT / "certificates" / "valid" / "handmade-decay.json"
DOC = json.loads(VALID.read_text("utf-8"))
GAMMA = Fraction(25, 512)


def _finalize(doc):
    doc["hashes"] = {
        "problem": fmt.sha256_of(doc["problem"]),
        "certificate": fmt.sha256_of(doc["certificate"]),
    }
    return doc


def _bytes(doc) -> bytes:
    return json.dumps(doc, indent=1).encode("utf-8")


def _add_term(poly, exp, coef):
    terms = dict(zip(map(tuple, poly["exponents"]), poly["coefficients"]))
    old = (
        Fraction(terms.get(exp, "0"))
        if "x" not in terms.get(exp, "0")
        else Fraction(float.fromhex(terms[exp]))
    )
    terms[exp] = fmt.encode_number(old + coef)
    items = sorted(terms.items())
    poly["exponents"] = [list(e) for e, _ in items]
    poly["coefficients"] = [c for _, c in items]


def test_unabsorbable_residual_is_charged_on_the_box_exactly():
    eps = Fraction(1, 2**20)
    d = copy.deepcopy(DOC)
    _add_term(d["certificate"]["value_function"], (1, 0), eps)  # v += eps * t
    _add_term(d["problem"]["cells"][1]["running_cost"], (0, 0), -4 * eps)  # h_1 -= 4 eps
    r = verify_bytes(_bytes(_finalize(d)), ("A", "B"))
    assert r.category == "proved", r.to_text()
    for lv in r.levels:
        charges = [Fraction(o.residual_bound) for o in lv.obligations]
        # initial 0; terminal +eps; cell 0: -eps; cell 1: -eps + 4 eps
        assert charges == [0, eps, eps, 3 * eps]
        assert Fraction(lv.gamma_proved) == GAMMA + eps + 3 * eps


def test_residual_beyond_the_bound_is_rejected_but_reported():
    d = copy.deepcopy(DOC)
    _add_term(d["certificate"]["value_function"], (1, 0), Fraction(1, 1000))
    r = verify_bytes(_bytes(_finalize(d)), ("A", "B"))
    assert r.category == "rejected"
    a = r.level("A")
    assert a.status == "rejected" and Fraction(a.gamma_proved) == GAMMA + Fraction(2, 1000)
    assert "exceeds the claimed bound" in r.to_text()


def test_absorbed_residual_keeps_gamma():
    d = copy.deepcopy(DOC)
    _add_term(d["certificate"]["value_function"], (0, 2), Fraction(1, 2**30))  # in every s0 class
    r = verify_bytes(_bytes(_finalize(d)), ("A", "B"))
    assert r.category == "proved", r.to_text()
    assert Fraction(r.level("A").gamma_proved) == GAMMA


def _numbers(obj, path=()):
    if isinstance(obj, str) and fmt.is_number(obj):
        yield path
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numbers(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, path + (i,))


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


def _set(obj, path, value):
    _get(obj, path[:-1])[path[-1]] = value


def _val(s):
    return Fraction(float.fromhex(s)) if "x" in s else Fraction(s)


@pytest.mark.parametrize("factor", [Fraction(1025, 1024), Fraction(1, 2), Fraction(-1)])
def test_certificate_number_mutations_rejected_or_proved_by_both(factor):
    paths = list(_numbers(DOC["certificate"]))
    assert len(paths) > 30
    outcomes = set()
    for p in paths:
        d = copy.deepcopy(DOC)
        v = _val(_get(d["certificate"], p))
        new = v * factor if v else Fraction(1, 1024)
        _set(d["certificate"], p, fmt.encode_number(new))
        r = verify_bytes(_bytes(_finalize(d)), ("A", "B"))
        a, b = r.level("A"), r.level("B")
        assert not (b.status == "proved" and a.status != "proved"), (p, r.to_text())
        if a.status == "proved":
            assert Fraction(a.gamma_proved) <= Fraction(DOC["problem"]["claim"]["bound"])
        outcomes.add(r.category)
    assert "rejected" in outcomes


def test_every_problem_change_is_caught_by_the_pin(tmp_path):
    pinned = tmp_path / "valid" / "c.json"
    pinned.parent.mkdir()
    lock = tmp_path / "lock.json"
    lock.write_text(json.dumps({"certificates": {"valid/c.json": DOC["hashes"]["problem"]}}))
    pinned.write_bytes(_bytes(DOC))
    assert vcli.main([str(pinned), "--lock", str(lock)]) == 0
    paths = list(_numbers(DOC["problem"]))
    for p in paths:
        d = copy.deepcopy(DOC)
        _set(d["problem"], p, fmt.encode_number(_val(_get(d["problem"], p)) + 1))
        pinned.write_bytes(_bytes(_finalize(d)))
        out = io.StringIO()
        args = argparse.Namespace(
            paths=[str(pinned)], level="A", json=True, lock=lock, samples=10, seed=0
        )
        code = vcli.run_verify(args, out=out)
        rep = json.loads(out.getvalue())["reports"][0]
        if rep["category"] == "malformed":
            # the file no longer agrees with itself (time scale = horizon, time
            # offset 0, X's box within [-1, 1]): caught before the pin, exit 2
            assert code == 2 and rep["malformed_path"].startswith("problem.scaling"), p
            continue
        assert code == 1, p
        assert rep["category"] == "stale-pin"


def test_lock_file_missing_pin_and_directory_search(tmp_path, capsys):
    (tmp_path / "valid").mkdir()
    (tmp_path / "valid" / "a.json").write_bytes(_bytes(DOC))
    lock = tmp_path / "lock.json"
    lock.write_text(
        json.dumps(
            {
                "certificates": {
                    "valid/a.json": DOC["hashes"]["problem"],
                    "valid/gone.json": DOC["hashes"]["problem"],
                }
            }
        )
    )
    assert vcli.main([str(tmp_path), "--lock", str(lock)]) == 1  # lock.json itself is skipped
    assert "pinned certificate is missing" in capsys.readouterr().out
    lock.write_text("not json")
    assert vcli.main([str(tmp_path), "--lock", str(lock)]) == 2


def test_cli_options_and_json(capsys):
    assert vcli.main([str(VALID), "--json", "--level", "a,b,c", "--samples", "40"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["exit_code"] == 0 and len(payload["reports"]) == 1
    rep = Report.from_dict(payload["reports"][0])
    assert [lv.level for lv in rep.levels] == ["A", "B", "C"]
    assert vcli.main([str(VALID), "--level", "D"]) == 2
    assert vcli.main(["--bogus"]) == 2
    assert vcli.main([]) == 2
    capsys.readouterr()


def test_add_verify_parser_mounts_under_a_main_cli():
    ap = argparse.ArgumentParser(prog="sosvv")
    sub = ap.add_subparsers(dest="command")
    vcli.add_verify_parser(sub)
    args = ap.parse_args(["verify", str(VALID), "--level", "A"])
    assert args.func(args, out=io.StringIO()) == 0


def test_report_json_round_trip():
    r = verify_file(VALID, ("A", "B", "C"), samples=30)
    assert Report.from_json(r.to_json()) == r
    m = verify_bytes(b'{"format": 1.5}')
    assert m.category == "malformed" and Report.from_json(m.to_json()) == m
    assert "PROVED" in r.to_text() and "tightness" in r.to_text()


def test_level_c_tightness_and_refutation():
    r = verify_file(VALID, ("C",), samples=60)
    c = r.level("C")
    assert c.status == "not refuted" and r.category == "rejected"  # C alone never proves
    assert abs(c.details["tightness"] - 0.6766764) < 1e-3  # e^-2/4 / (1/20)
    assert c.details["left_X_share"] == 0
    bad = verify_file(
        ROOT / "certificates" / "invalid" / "rejected--gamma-lowered.json", ("C",), samples=60
    )
    ob = bad.level("C").obligations[0]
    assert ob.status == "refuted" and ob.counterexample is not None
    assert abs(ob.counterexample[1]) <= 0.5


def test_pure_python_fallback_without_flint(monkeypatch):
    monkeypatch.setattr(psd, "_flint", None)
    r = verify_file(VALID, ("A",))
    assert r.category == "proved"
    assert "Fraction" in psd.psd_exact_or_ball([[Fraction(1)]]).method
    bad = verify_file(ROOT / "certificates" / "invalid" / "rejected--non-psd-gram.json", ("A",))
    assert bad.level("A").status == "rejected"


def test_loader_limits(monkeypatch):
    for data, why in [
        (b"\xef\xbb\xbf{}", "byte order mark"),
        (b"[]", "expected an object"),
        (b'{"a": ' + b"9" * 5000 + b"}", "a: unknown key"),  # no int-string limit error
        (b"[" * 100000 + b"]" * 100000, ""),
        (b'{"format": "sosvv-certificate", "version": true}', ""),
    ]:
        with pytest.raises(MalformedCertificate) as e:
            load_bytes(data)
        assert why in str(e.value)
    monkeypatch.setattr(fmt, "MAX_FILE_BYTES", 100)
    with pytest.raises(MalformedCertificate, match="larger than"):
        load_bytes(VALID.read_bytes())


def test_over_long_and_surrogate_strings():
    d = copy.deepcopy(DOC)
    d["problem"]["name"] = "x" * (fmt.MAX_TEXT_CHARS + 1)
    with pytest.raises(MalformedCertificate, match="problem.name"):
        load_bytes(_bytes(d))
    d["problem"]["name"] = "\ud800"
    with pytest.raises(MalformedCertificate, match="problem.name"):
        load_bytes(json.dumps(d).encode())
    d = copy.deepcopy(DOC)
    d["certificate"]["gamma"] = "1" * (fmt.MAX_NUMBER_CHARS + 1)
    with pytest.raises(MalformedCertificate, match="certificate.gamma"):
        load_bytes(_bytes(d))


SOURCES = [VALID.read_bytes()] + [
    (VALID.parent / f"handmade-{k}.json").read_bytes() for k in ("barrier", "lyapunov")
]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(SOURCES),
    st.lists(
        st.tuples(
            st.sampled_from(["flip", "delete", "insert", "dup"]),
            st.integers(0, 10**6),
            st.integers(1, 40),
            st.binary(min_size=1, max_size=8),
        ),
        min_size=1,
        max_size=3,
    )
)
def test_random_byte_mutations_never_escape(source, edits):
    data = bytearray(source)
    for kind, pos, length, blob in edits:
        pos %= max(len(data), 1)
        if kind == "flip":
            data[pos] ^= blob[0] or 1
        elif kind == "delete":
            del data[pos : pos + length]
        elif kind == "insert":
            data[pos:pos] = blob
        else:
            data[pos:pos] = data[pos : pos + length]
    try:
        load_bytes(bytes(data))
    except MalformedCertificate:
        pass
    r = verify_bytes(bytes(data), ("A", "B"))
    assert r.category in ("proved", "rejected", "malformed")
    if r.category == "proved":  # a mutation that survives must still be a proof
        assert r.level("A").status == "proved" and r.level("B").status == "proved"


def test_solver_certificate_round_trip(tmp_path):
    """Write with the builder (``sosvv bound``), read and verify: gamma_proved within
    1e-3 relative of the solver's gamma."""
    cmd = [
        sys.executable,
        "-m",
        "sosvv.cli",
        "bound",
        str(ROOT / "examples" / "cubic1d.toml"),
        "--order",
        "3",
        "--certificate-dir",
        str(tmp_path),
        "--quiet",
    ]
    # the timeout only guards against a hang (a slow, loaded machine must not turn this
    # test into a skip): a builder that fails or writes nothing fails the test
    proc = subprocess.run(
        cmd, check=False, capture_output=True, text=True, timeout=1800, cwd=ROOT
    )
    files = sorted(tmp_path.glob("*.json"))
    assert proc.returncode == 0 and files, f"builder did not write a certificate: {proc.stderr[-300:]}"
    r = verify_file(files[0], ("A", "B"))
    assert r.category == "proved", r.to_text()
    doc = json.loads(files[0].read_text("utf-8"))
    proved = r.level("A").gamma_proved_float
    assert abs(proved - r.gamma_float) <= 1e-3 * abs(r.gamma_float)  # the certificate's gamma
    # the optimum itself is backed off by the writer's margin (default 1e-3): allow both
    solver_gamma = float(doc["solver"].get("gamma_star", r.gamma_float))
    assert abs(proved - solver_gamma) <= 2e-3 * abs(solver_gamma)
    assert abs(proved - 1 / 3) <= 2e-3
