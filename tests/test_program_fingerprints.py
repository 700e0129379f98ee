"""Refactors keep every certificate's problem and conic program: for every
certificates/sources.toml entry, the problem block's hash (what the pin is taken of)
and the first conic program its kind hands to the solver (A, b, c, cones; built, not
solved) are the ones recorded in tests/data/program_fingerprints.txt.

A change that alters a program on purpose alters its certificates too: regenerate them
(``sosvv regenerate --only NAME``) and this file
(``PYTHONPATH=$PWD python3 benchmarks/kinds_fingerprint.py > tests/data/program_fingerprints.txt``).
"""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location("kinds_fingerprint",
                                                  ROOT / "benchmarks" / "kinds_fingerprint.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_entry_builds_the_recorded_problem_and_program():
    recorded = (ROOT / "tests" / "data" / "program_fingerprints.txt").read_text().splitlines()
    now = _script().fingerprints()
    assert [r.split()[0] for r in recorded] == [n.split()[0] for n in now], \
        "the manifest's entries changed: regenerate the fingerprints file"
    unseen = [n for n in now if n.endswith("no-solve")]
    assert not unseen, "entries whose program the fingerprint did not intercept:\n" + "\n".join(unseen)
    changed = [f"{r}  ->  {n}" for r, n in zip(recorded, now) if r != n]
    assert not changed, "problem hash or program changed:\n" + "\n".join(changed)


def test_the_fingerprint_sees_a_changed_program(monkeypatch):
    """A different program (the same entry at another order) gives another digest."""
    mod = _script()
    one = mod.fingerprints("valid/cubic1d-d3.json")
    import sosvv.regenerate as regen

    real = regen._entries
    monkeypatch.setattr(regen, "_entries",
                        lambda m: [{**e, "order": 2} if e["output"] == "valid/cubic1d-d3.json"
                                   else e for e in real(m)])
    other = mod.fingerprints("valid/cubic1d-d3.json")
    assert len(one) == len(other) == 1 and one[0].split()[2] != other[0].split()[2]
