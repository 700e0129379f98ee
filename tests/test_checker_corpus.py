"""Golden files: valid certificates are proved (levels A and B), every file of the
invalid corpus is rejected with its intended category, exit code and reason."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

import sosvv.checker.driver
from sosvv.checker import verify_file
from sosvv.checker.cli import main as verify_main
from sosvv.checker.outcomes import BOUND_CLAIMS

CERTS = Path(__file__).resolve().parent.parent / "certificates"
INVALID = CERTS / "invalid"
EXPECTED = json.loads((INVALID / "EXPECTED.json").read_text("utf-8"))
VALID_FILES = sorted((CERTS / "valid").glob("*.json"))
SLOW_BYTES = 100_000  # the valid files above this take seconds each to check
SMALL_VALID = [p for p in VALID_FILES if p.stat().st_size < 20_000]  # fast to check
EXIT = {"malformed": 2, "rejected": 1, "stale-pin": 1}


def _make_invalid():
    spec = importlib.util.spec_from_file_location("make_invalid", CERTS / "make_invalid.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_invalid", mod)
    spec.loader.exec_module(mod)
    return mod


MAKE = _make_invalid()


def test_corpus_is_large_enough_and_listed():
    files = {p.name for p in INVALID.glob("*--*.json")}
    assert files == set(EXPECTED)
    assert len(files) >= 15
    assert {"malformed", "rejected"} == set(EXPECTED.values())
    for name, cat in EXPECTED.items():
        assert name.startswith(cat + "--")


def test_corpus_is_up_to_date_with_the_generator(tmp_path):
    MAKE.write_corpus(MAKE.DEFAULT_SOURCES, tmp_path)
    for name in EXPECTED:
        assert (tmp_path / name).read_bytes() == (INVALID / name).read_bytes(), name


@pytest.mark.parametrize("name", sorted(MAKE.HANDMADE))
def test_handmade_certificates_are_regenerated_identically(name):
    text = (CERTS / "valid" / name).read_text("utf-8")
    assert MAKE.dump(MAKE.HANDMADE[name]()) == text


def _valid_param(p: Path):
    return pytest.param(p, id=p.name,
                        marks=[pytest.mark.slow] if p.stat().st_size > SLOW_BYTES else [])


@pytest.mark.parametrize("path", [_valid_param(p) for p in VALID_FILES])
def test_valid_certificates_are_proved_at_a_and_b(path, monkeypatch):
    r = verify_file(path, ("A", "B"))
    assert r.category == "proved", r.to_text()
    for lv in r.levels:
        assert lv.status == "proved"
        assert all(o.status == "proved" for o in lv.obligations)
        if r.claim in BOUND_CLAIMS:  # a cost or peak bound: the proof is a number
            assert lv.gamma_proved_float <= r.claim_bound_float
        else:
            assert lv.figures and lv.gamma_proved is None
    # `sosvv verify FILE` exits 0; the checker is deterministic, so the CLI is handed
    # the report just computed instead of checking the same file a second time
    real = sosvv.checker.driver.verify_file  # where the checker's CLI looks it up

    def same_report(f, levels=("A", "B"), **kw):
        if Path(f) == path and tuple(levels) == ("A", "B"):
            return r
        return real(f, levels, **kw)

    monkeypatch.setattr(sosvv.checker.driver, "verify_file", same_report)
    assert verify_main([str(path)]) == 0


REASONS = {
    f"{cat}--{what}.json": expect
    for src in MAKE.DEFAULT_SOURCES
    for cat, what, expect, _ in MAKE.mutations(json.loads(src.read_text("utf-8")))
} | {f"{cat}--{what}.json": expect for cat, what, expect, _ in MAKE.forgeries()}


def test_every_kind_has_valid_and_invalid_files():
    kinds = {json.loads(p.read_text("utf-8"))["problem"]["kind"] for p in VALID_FILES}
    assert {"terminal_cost_bound", "barrier_safety", "lyapunov"} <= kinds
    assert any("barrier" in n for n in EXPECTED) and any("lyapunov" in n for n in EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_invalid_file_rejected_with_its_category(name, capsys):
    r = verify_file(INVALID / name, ("A", "B"))
    assert r.category == EXPECTED[name], r.to_text()
    assert r.exit_code == EXIT[EXPECTED[name]]
    assert REASONS[name] in r.to_text(), r.to_text()
    if r.category == "malformed":
        assert r.malformed_path is not None
    else:
        assert r.level("A").status != "proved"
    assert verify_main([str(INVALID / name)]) == EXIT[EXPECTED[name]]
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err


def test_solver_optimal_non_psd_block_is_the_measured_kind():
    doc = json.loads((INVALID / "rejected--non-psd-gram.json").read_text("utf-8"))
    assert doc["solver"]["status"] == "optimal"
    r = verify_file(INVALID / "rejected--non-psd-gram.json", ("A",))
    ob = r.level("A").obligations[0]
    assert ob.status == "refuted" and ob.failing_block == 0
    assert -1e-8 < ob.min_eigenvalue < 0


def test_directory_run_exit_codes(capsys, tmp_path):
    # every valid file exits 0 on its own (above); a directory of valid files of every
    # kind exits 0 too (the small ones: checking all again takes most of a minute)
    for p in SMALL_VALID:
        shutil.copy(p, tmp_path / p.name)
    kinds = {json.loads(p.read_text("utf-8"))["problem"]["kind"] for p in SMALL_VALID}
    assert len(SMALL_VALID) >= 10 and len(kinds) == 3
    assert verify_main([str(tmp_path)]) == 0
    assert verify_main([str(INVALID)]) == 2  # malformed files present: 2 wins over 1
    rejected = [str(INVALID / n) for n, c in EXPECTED.items() if c == "rejected"]
    assert verify_main(rejected) == 1
    capsys.readouterr()
