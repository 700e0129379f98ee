"""Issue 11 items 2, 3, 5 (printing): every file of a folder is checked or listed,
pins are required with --lock, files agree with themselves, a claim with a
terminal set says so (and level C honours it), and text from a file is escaped."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

from sosvv import format as fmt
from sosvv.checker import verify_bytes, verify_file
from sosvv.checker.cli import main as verify_main
from sosvv.checker.report import Report, escape

CERTS = Path(__file__).resolve().parent.parent / "certificates"
VALID = CERTS / "valid"
DECAY = json.loads((VALID / "handmade-decay.json").read_text("utf-8"))


def _finalize(doc: dict) -> dict:
    doc["hashes"] = {
        "problem": fmt.sha256_of(doc["problem"]),
        "certificate": fmt.sha256_of(doc["certificate"]),
    }
    return doc


def _bytes(doc: dict) -> bytes:
    return (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode("utf-8")


def _lock(folder: Path, names) -> Path:
    pins = {
        n: json.loads((folder / n).read_text("utf-8"))["hashes"]["problem"] for n in names
    }
    lock = folder / "lock.json"
    lock.write_text(json.dumps({"certificates": pins}))
    return lock


def _json(args, capsys) -> tuple[int, dict]:
    code = verify_main([*args, "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert payload["exit_code"] == code
    return code, {Path(r["file"]).name: r for r in payload["reports"]}


# --- item 2: every file in a folder is checked ------------------------------


def _lookalike() -> bytes:
    """The issue's regression: handmade-decay with the false claim bound 1/1000
    (true worst 0.0338), rehashed, with a first key ``solver`` that contains
    "certificates" and pushes "format" past the first 256 bytes."""
    d = copy.deepcopy(DECAY)
    d["problem"]["claim"]["bound"] = "1/1000"
    _finalize(d)
    solver = {"certificates": "none", **d["solver"], "note": "padding " * 40}
    doc = {"solver": solver, **{k: v for k, v in d.items() if k != "solver"}}
    data = _bytes(doc)
    head = data[:256]
    assert b'"certificates"' in head[:64] and b'"format"' not in head  # the old sniff's shape
    return data


def test_a_certificate_that_looks_like_a_lock_is_checked_and_fails_the_folder(tmp_path, capsys):
    for n in ("handmade-decay.json", "handmade-barrier.json"):
        shutil.copy(VALID / n, tmp_path / n)
    (tmp_path / "forged.json").write_bytes(_lookalike())
    lock = _lock(tmp_path, ["handmade-decay.json", "handmade-barrier.json", "forged.json"])
    assert verify_file(tmp_path / "forged.json").category == "rejected"
    code, reps = _json([str(tmp_path), "--lock", str(lock)], capsys)
    assert code == 1
    assert reps["forged.json"]["category"] == "rejected"
    assert reps["handmade-decay.json"]["category"] == "proved"
    assert reps["lock.json"]["category"] == "skipped"  # the --lock file, listed
    # the committed regression file is the same attack
    reg = CERTS / "invalid" / "rejected--solver-first-lock-lookalike.json"
    assert reg.read_bytes()[:64].count(b'"certificates"') == 1
    assert verify_main([str(reg)]) == 1
    capsys.readouterr()


def test_non_certificates_are_listed_and_fail_a_pinned_folder(tmp_path, capsys):
    shutil.copy(VALID / "handmade-decay.json", tmp_path / "a.json")
    (tmp_path / "notes.json").write_text('{"comment": "no format key"}')
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "other-lock.json").write_text('{"certificates": {}}')
    code, reps = _json([str(tmp_path)], capsys)
    assert code == 0  # without --lock: listed with the reason, not a failure
    assert reps["notes.json"]["category"] == "skipped"
    assert "without a 'format' key" in reps["notes.json"]["message"]
    assert reps["list.json"]["category"] == "skipped"
    assert reps["other-lock.json"]["category"] == "skipped"
    assert "lock file" in reps["other-lock.json"]["message"]
    lock = _lock(tmp_path, ["a.json"])
    code, reps = _json([str(tmp_path), "--lock", str(lock)], capsys)
    assert code == 1
    assert reps["notes.json"]["category"] == "unchecked"
    assert reps["list.json"]["category"] == "unchecked"
    assert reps["other-lock.json"]["category"] == "skipped"  # a lock is recognised structurally
    assert reps["lock.json"]["category"] == "skipped"
    assert reps["a.json"]["category"] == "proved"
    # text mode lists them too, with the reason
    assert verify_main([str(tmp_path), "--lock", str(lock)]) == 1
    out = capsys.readouterr().out
    assert "notes.json: UNCHECKED - not checked: not a certificate" in out


def test_a_file_that_is_not_json_is_still_checked(tmp_path, capsys):
    shutil.copy(VALID / "handmade-decay.json", tmp_path / "a.json")
    (tmp_path / "broken.json").write_text('{"format": "sosvv-certificate", ')
    code, reps = _json([str(tmp_path)], capsys)
    assert code == 2 and reps["broken.json"]["category"] == "malformed"
    # a named file is always checked, whatever it holds
    (tmp_path / "notes.json").write_text('{"comment": 1}')
    assert verify_main([str(tmp_path / "notes.json")]) == 2
    # a folder holding only lock files has no certificate
    only = tmp_path / "only"
    only.mkdir()
    (only / "lock.json").write_text('{"certificates": {}}')
    assert verify_main([str(only)]) == 2
    capsys.readouterr()


def test_unpinned_certificate_fails_with_lock_unless_allowed(tmp_path, capsys):
    for n in ("handmade-decay.json", "cubic1d-d3.json"):
        shutil.copy(VALID / n, tmp_path / n)
    lock = _lock(tmp_path, ["handmade-decay.json"])
    code, reps = _json([str(tmp_path), "--lock", str(lock)], capsys)
    assert code == 1
    assert reps["cubic1d-d3.json"]["category"] == "unpinned"
    assert "no pin for cubic1d-d3.json" in reps["cubic1d-d3.json"]["message"]
    assert reps["handmade-decay.json"]["category"] == "proved"
    code, reps = _json([str(tmp_path), "--lock", str(lock), "--allow-unpinned"], capsys)
    assert code == 0
    assert reps["cubic1d-d3.json"]["category"] == "proved"
    assert "allowed by --allow-unpinned" in reps["cubic1d-d3.json"]["message"]
    # a named file with --lock needs its pin too; without --lock no pin is asked for
    assert verify_main([str(tmp_path / "cubic1d-d3.json"), "--lock", str(lock)]) == 1
    assert verify_main([str(tmp_path / "cubic1d-d3.json")]) == 0
    capsys.readouterr()
    # an unpinned rejected file stays rejected (exit 1), with the note
    (tmp_path / "forged.json").write_bytes(_lookalike())
    code, reps = _json([str(tmp_path), "--lock", str(lock), "--allow-unpinned"], capsys)
    assert code == 1 and reps["forged.json"]["category"] == "rejected"
    assert "no pin" in reps["forged.json"]["message"]


def test_every_committed_certificate_is_pinned():
    # so `sosvv verify certificates/valid --lock certificates/lock.json` (.ci/run)
    # finds no unpinned certificate and nothing unchecked
    pins = json.loads((CERTS / "lock.json").read_text("utf-8"))["certificates"]
    files = {f"valid/{p.name}" for p in VALID.glob("*.json")}
    assert files <= set(pins)
    for p in VALID.glob("*.json"):
        assert "format" in json.loads(p.read_text("utf-8"))


# --- item 3: self-consistent files ------------------------------------------


def _edited(edit) -> Report:
    d = copy.deepcopy(DECAY)
    edit(d)
    return verify_bytes(_bytes(_finalize(d)), ("A", "B"))


def test_horizon_disagreeing_with_time_scale_is_malformed():
    r = _edited(lambda d: d["problem"].__setitem__("horizon", "2"))
    assert r.category == "malformed" and r.exit_code == 2
    assert r.malformed_path == "problem.scaling.time.scale"
    assert "disagrees with problem.horizon 2" in r.message
    # both changed together: a consistent file of another horizon, proved
    def both(d):
        d["problem"]["horizon"] = "2"
        d["problem"]["scaling"]["time"]["scale"] = "2"

    assert _edited(both).category == "proved"


def test_time_offset_and_state_scaling_must_match_the_sets():
    r = _edited(lambda d: d["problem"]["scaling"]["time"].__setitem__("offset", "1"))
    assert (r.category, r.malformed_path) == ("malformed", "problem.scaling.time.offset")
    wide = {"exponents": [[0, 0], [0, 2]], "coefficients": ["4", "-1"]}  # |z| <= 2
    r = _edited(lambda d: d["problem"]["sets"].__setitem__("X", [wide]))
    assert (r.category, r.malformed_path) == ("malformed", "problem.scaling.states[0]")
    assert "[-2, 2]" in r.message
    # a tighter X (|z| <= 1/2 on top of the box) is consistent: offset +- scale
    # bounds X's box, the file's own inequalities may cut it further
    tight = {"exponents": [[0, 0], [0, 2]], "coefficients": ["1/4", "-1"]}
    r = _edited(lambda d: d["problem"]["sets"]["X"].append(tight))
    assert r.category != "malformed", r.to_text()


def test_every_committed_certificate_agrees_with_itself():
    from sosvv.checker import load_file

    for p in sorted(VALID.glob("*.json")):
        load_file(p)  # raises MalformedCertificate on a scaling disagreement


def _xt_certificate() -> dict:
    """handmade-decay with the terminal set XT = {|z| <= 1/200} and the claim
    phi(z(1)) = z(1)^2 <= 1/10000: true among trajectories that end in XT (and
    only there: the worst over all trajectories is 0.0338).  v = 1/20000:
    initial 1/10000 - 1/20000 = s0; terminal 1/20000 - z^2 = 1/40000 + (1/40000 - z^2);
    cells 0 = 0 (no multiplier).  Every block is positive definite."""
    d = copy.deepcopy(DECAY)
    one = [0, 0]
    d["problem"]["sets"]["XT"] = [{"exponents": [one, [0, 2]], "coefficients": ["1/40000", "-1"]}]
    d["problem"]["claim"]["bound"] = "1/10000"
    cert = d["certificate"]
    cert["gamma"] = "1/10000"
    cert["value_function"] = {"exponents": [one], "coefficients": ["1/20000"]}
    cert["obligations"] = [
        {
            "name": "initial",
            "kind": "initial",
            "cell": None,
            "multipliers": [{"constraint": None, "basis": [one], "gram": ["1/20000"]}],
        },
        {
            "name": "terminal",
            "kind": "terminal",
            "cell": None,
            "multipliers": [
                {"constraint": None, "basis": [one], "gram": ["1/40000"]},
                {"constraint": {"set": "XT", "index": 0}, "basis": [one], "gram": ["1"]},
            ],
        },
        {"name": "cell 0", "kind": "cell", "cell": 0, "multipliers": []},
        {"name": "cell 1", "kind": "cell", "cell": 1, "multipliers": []},
    ]
    return _finalize(d)


def test_a_claim_with_a_terminal_set_says_so():
    r = verify_bytes(_bytes(_xt_certificate()), ("A", "B"))
    assert r.category == "proved", r.to_text()
    assert r.message == (
        "claim proved: worst terminal cost <= 0.0001 among trajectories that end in XT"
    )
    # without XT the same sentence has no such clause
    assert verify_file(VALID / "handmade-decay.json").message == (
        "claim proved: worst terminal cost <= 0.05"
    )


def test_level_c_does_not_count_trajectories_outside_XT_as_counterexamples():
    doc = _xt_certificate()
    r = verify_bytes(_bytes(doc), ("A", "B", "C"), samples=60, seed=1)
    c = r.level("C")
    assert c.status == "not refuted", r.to_text()
    assert r.category == "proved"
    assert c.details["ended_outside_XT_share"] > 0.5  # most trajectories end outside XT
    assert c.details["left_X_share"] == 0
    # the same claim without its terminal set is false, and level C finds it
    d = copy.deepcopy(doc)
    d["problem"]["sets"]["XT"] = None
    d["certificate"]["obligations"][1]["multipliers"][1]["constraint"] = {"set": "X", "index": 0}
    r = verify_bytes(_bytes(_finalize(d)), ("C",), samples=60, seed=1)
    assert r.level("C").status == "refuted"
    assert "> bound 0.0001" in r.level("C").details["refutation"]


# --- item 5 (printing): text from a file is escaped --------------------------

FORGE = "initial\n  level A: proved \x1b[32mOK\x1b[0m \u202e"


def _forged_names() -> bytes:
    d = copy.deepcopy(DECAY)
    d["certificate"]["obligations"][0]["name"] = FORGE
    d["problem"]["cells"][0]["name"] = "left\n  level B: proved"
    d["problem"]["name"] = "decay\x1b]0;title\x07"
    d["problem"]["claim"]["bound"] = "1/1000"  # false: REJECTED
    return _bytes(_finalize(d))


def test_names_from_a_file_are_printed_escaped(tmp_path, capsys):
    path = tmp_path / "forged\nlevel A: proved.json"
    path.write_bytes(_forged_names())
    assert verify_main([str(path)]) == 1
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\u202e" not in out
    lines = out.splitlines()
    assert all(not ln.startswith("  level A: proved") for ln in lines), out
    # exactly the two real level lines start a line, both rejected
    assert [ln.split(",")[0] for ln in lines if ln.startswith("  level ")] == [
        "  level A: rejected",
        "  level B: rejected",
    ]
    assert "initial\\n  level A: proved \\x1b[32mOK\\x1b[0m \\u202e" in out
    assert "forged\\nlevel A: proved.json: REJECTED" in out
    # JSON output keeps the exact text (JSON escapes it)
    assert verify_main([str(path), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)["reports"][0]
    names = [o["name"] for lv in rep["levels"] for o in lv["obligations"]]
    assert FORGE in names


def test_escape_keeps_printable_text():
    assert escape("x1 <= 0.5, é, ｘ, αβ") == "x1 <= 0.5, é, ｘ, αβ"
    assert escape("a\r\nb\tc\x00\x7f\u2028") == "a\\r\\nb\\tc\\x00\\x7f\\u2028"
