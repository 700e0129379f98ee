"""Certificate kinds as values: one module per kind and one table on each side of the
trust boundary (sosvv.kinds.KINDS for the builder, sosvv.checker.kinds.KINDS for the
checker), from which the CLI and regenerate dispatch."""

import json
import types
from pathlib import Path

import pytest

import sosvv.format as fmt
import sosvv.regenerate as regen
from sosvv.checker import verify_file
from sosvv.checker.kinds import KINDS as CHECKER_KINDS
from sosvv.format import sha256_of
from sosvv.kinds import KINDS, Kind, KindOptions
from sosvv.kinds import bound as bound_kind
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parent.parent


def test_both_registries_cover_every_file_kind():
    assert {k.file_kind for k in KINDS.values()} == set(fmt.PROBLEM_KINDS) == set(CHECKER_KINDS)
    for k in CHECKER_KINDS.values():  # each checker kind says how to load, derive, conclude
        assert all(callable(f) for f in (k.load_claim, k.derive, k.conclude, k.claim, k.sentence,
                                         k.checks, k.timeless, k.consequences, k.falsify))
    assert [KINDS[n].stem("p", 2) for n in ("bound", "barrier", "lyapunov")] == [
        "p-d2", "p-barrier-d2", "p-lyapunov-d2"]


def _toy_module():
    """A new kind in one module: here a bound written under its own file-name suffix
    (its hooks reuse the bound kind's), as a kind from another issue would be."""
    toy = types.ModuleType("toy_kind")
    toy.FILE_KIND, toy.SUFFIX = fmt.PROBLEM_KIND, "-toy"
    toy.solve = bound_kind.solve
    toy.found = bound_kind.found
    toy.write = bound_kind.write
    toy.problem_block = bound_kind.problem_block
    toy.describe = lambda r: f"toy gamma* {r.dual_bound:.6g}"
    return toy


def test_a_kind_added_as_a_value_is_dispatched_by_regenerate(tmp_path, monkeypatch):
    monkeypatch.setitem(KINDS, "toy", Kind("toy", _toy_module()))  # the one registry line
    entry = {"output": "valid/cubic1d-toy-d2.json", "source": "examples/cubic1d.toml",
             "order": 2, "kind": "toy"}
    manifest = tmp_path / "sources.toml"
    manifest.write_text('[[certificate]]\noutput = "valid/cubic1d-toy-d2.json"\n'
                        'source = "examples/cubic1d.toml"\norder = 2\nkind = "toy"\n')
    assert regen._entries(manifest)[0]["kind"] == "toy"  # the manifest accepts it
    problem = regen.load_source(entry["source"], ROOT)
    out = tmp_path / KINDS["toy"].stem(problem.name, 2)
    out = out.with_suffix(".json")
    r = regen._solve_entry(entry, problem, out, "test")
    rep = verify_file(out)
    assert rep.proved and rep.proved_bound_float >= r.dual_bound
    import json

    committed = json.loads(out.read_text())
    assert regen._problem_hash_from_source(entry, problem, committed) == \
        committed["hashes"]["problem"]


@pytest.mark.parametrize("line, message", [
    ('kind = "robust"', "kind must be one of"),
    ('kind = "barrier"\nunsafe = "XU"', "unsafe must be true or false"),
])
def test_a_bad_kind_or_form_in_the_manifest_is_a_typed_error(tmp_path, line, message):
    from sosvv.errors import ProblemFileError

    manifest = tmp_path / "sources.toml"
    manifest.write_text('[[certificate]]\noutput = "a.json"\nsource = "x.toml"\norder = 2\n'
                        f'{line}\n')
    with pytest.raises(ProblemFileError, match=message):
        regen._entries(manifest)


def test_the_unsafe_set_is_normalised_on_one_path():
    """XU is part of the problem model (Problem.XU, NormalizedProblem.XU); the barrier
    relaxation and the problem block (the pin's hash) read it through
    sosvv.kinds.barrier.selected_unsafe: the committed prajna file's pin is rebuilt."""
    import json

    problem, defaults = load_problem(ROOT / "examples" / "prajna.toml")
    assert "XU" not in defaults  # not a [relaxation] default: it travels with the problem
    assert problem.XU is not None and len(problem.normalized.XU) == 1
    options = KindOptions(unsafe=True, horizon="infinite")
    block = KINDS["barrier"].problem_block(problem, options)
    committed = json.loads((ROOT / "certificates" / "valid" / "prajna-barrier-d2.json").read_text())
    assert sha256_of(block) == committed["hashes"]["problem"]


def test_the_problem_model_carries_XU_and_unsafe_only_selects_the_form():
    """Problem(XU=...) normalises XU with the problem (the same exact polynomials as an
    explicit unsafe set through unsafe_polys); unsafe=True reads it, unsafe=False is the
    "stay in X" form; the form on a problem without XU is a typed error."""
    import pytest

    from sosvv.errors import ModelError
    from sosvv.kinds.barrier import barrier, selected_unsafe, unsafe_polys

    problem, _ = load_problem(ROOT / "examples" / "prajna.toml")
    own = selected_unsafe(problem, True)
    explicit = unsafe_polys(problem, problem.XU)  # the user-unit set, normalised again
    assert len(own) == len(explicit) == 1
    assert [(g.exps.tolist(), g.coefs.tolist()) for g in own] == \
        [(g.exps.tolist(), g.coefs.tolist()) for g in explicit]
    assert selected_unsafe(problem, False) is None and selected_unsafe(problem, None) is None
    bare, _ = load_problem(ROOT / "examples" / "piecewise2.toml")
    assert bare.XU is None and bare.normalized.XU is None
    with pytest.raises(ModelError, match="needs the problem's unsafe set XU"):
        barrier(bare, 2, unsafe=True)
    with pytest.raises(ModelError, match="needs the problem's unsafe set XU"):
        KINDS["barrier"].problem_block(bare, KindOptions(unsafe=True))


def test_the_checker_dispatches_every_per_kind_step_through_its_registry(monkeypatch):
    """The problem-level checks, the time domain, the further conclusions and level C's
    simulation are the kind's entry in sosvv.checker.kinds.KINDS (no branch on the kind
    elsewhere): replacing an entry's field changes what verify_file reports."""
    import dataclasses

    from sosvv.checker.outcomes import Conclusion, ConclusionCode

    path = ROOT / "certificates" / "valid" / "cubic1d-d3.json"
    plain = verify_file(path, levels=("A", "B", "C"))
    assert plain.proved and not plain.conclusions
    entry = CHECKER_KINDS[fmt.PROBLEM_KIND]
    planted = Conclusion(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X, "planted conclusion")
    seen = []

    def falsify(cert, an, n_traj, *rest):
        seen.append(n_traj)
        return {"trajectories": 0, "note": "planted simulation"}

    monkeypatch.setitem(CHECKER_KINDS, fmt.PROBLEM_KIND, dataclasses.replace(
        entry, consequences=lambda prob: [planted], falsify=falsify))
    r = verify_file(path, levels=("A", "B", "C"), samples=50)
    assert r.proved and r.conclusions == ["planted conclusion"] and seen == [5]
    assert "planted simulation" in json.dumps(r.level("C").details)
    monkeypatch.setitem(CHECKER_KINDS, fmt.PROBLEM_KIND, dataclasses.replace(
        entry, checks=lambda cert, timeless: ["planted problem-level condition"]))
    r = verify_file(path, levels=("A", "B"))
    assert not r.proved and "planted problem-level condition" in r.message
    barrier = ROOT / "certificates" / "valid" / "piecewise2-barrier-d2.json"  # B depends on tau
    assert verify_file(barrier).proved
    monkeypatch.setitem(CHECKER_KINDS, fmt.BARRIER_KIND, dataclasses.replace(
        CHECKER_KINDS[fmt.BARRIER_KIND], timeless=lambda prob: True))
    r = verify_file(barrier)
    assert not r.proved and "the certified function involves time" in r.message


def test_only_the_kinds_registry_entry_admits_optional_certificate_keys():
    """``pieces`` (a split bound) is an optional certificate key of the bound kind's
    entry only: a barrier file carrying it is malformed, naming the key."""
    from sosvv.checker import verify_bytes

    doc = json.loads((ROOT / "certificates" / "valid" / "handmade-barrier.json").read_text())
    assert verify_bytes(json.dumps(doc).encode()).proved
    doc["certificate"]["pieces"] = []
    doc["hashes"]["certificate"] = sha256_of(doc["certificate"])
    r = verify_bytes(json.dumps(doc).encode())
    assert r.category == "malformed" and "certificate.pieces: unknown key" in r.message
    assert CHECKER_KINDS[fmt.PROBLEM_KIND].certificate_optional_keys == ("pieces",)
