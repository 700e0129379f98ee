"""A bounded, seeded slice of the certificate fuzz campaign (fuzz/certfuzz.py): every
mutant the checker proves must still be true (judged by a simulation of the mutant's own
problem that shares nothing with the checker), level B must never prove what level A does
not, and no input may end in an internal error. The long campaign: `python fuzz/run.py`."""

import json

import pytest

from fuzz import certfuzz as F


@pytest.mark.slow
def test_fuzz_slice_has_no_false_accept_no_ab_disagreement_no_internal_error():
    corpus = F.small_corpus()
    assert len(corpus) >= 8
    t = F.run(corpus, 12, seed=2026)
    assert t.tried == 12 * len(corpus)
    assert t.false_accepts == [], t.false_accepts[:5]
    assert t.ab_disagreements == [], t.ab_disagreements[:5]
    assert t.internal_errors == [], t.internal_errors[:5]
    # the campaign really exercises both sides: some mutants are rejected, some accepted
    assert t.rejected + t.malformed > 0.3 * t.tried
    assert t.accepted_not_refuted + t.accepted_weakening > 0


def test_judge_refutes_a_false_claim_and_accepts_a_true_one():
    doc = json.loads((F.VALID / "cubic1d-d3.json").read_text())
    assert F.judge(doc) == "not refuted"
    false = json.loads(json.dumps(doc))
    false["problem"]["claim"]["bound"] = "1/1000"  # true worst value is 1/3
    assert F.judge(false).startswith("refuted: simulated cost")
    gap = json.loads(json.dumps(doc))
    gap["problem"]["cells"][0]["region"] = [{"exponents": [[0, 0], [0, 1]],
                                             "coefficients": ["-2", "1"]}]
    assert "uncovered" in F.judge(gap)


def test_mutants_are_deterministic_and_rehashed():
    doc = json.loads((F.VALID / "handmade-decay.json").read_text())
    a = [m.data() for m in F.mutants("x", doc, 20, 7)]
    b = [m.data() for m in F.mutants("x", doc, 20, 7)]
    assert a == b and len(set(a)) > 10
    from sosvv.format import sha256_of

    for m in F.mutants("x", doc, 20, 7):
        if m.doc is not None and isinstance(m.doc.get("hashes"), dict) and "problem" in m.doc:
            assert m.doc["hashes"]["problem"] == sha256_of(m.doc["problem"])
