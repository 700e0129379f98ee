"""Certificate kinds as values: one module per kind and one table on each side of the
trust boundary (sosvv.kinds.KINDS for the builder, sosvv.checker.kinds.KINDS for the
checker), from which the CLI and regenerate dispatch."""

import types
from pathlib import Path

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
        assert all(callable(f) for f in (k.load_claim, k.derive, k.conclude, k.claim, k.sentence))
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
    problem, XU = regen.load_source(entry["source"], ROOT)
    out = tmp_path / KINDS["toy"].stem(problem.name, 2)
    out = out.with_suffix(".json")
    r = regen._solve_entry(entry, problem, XU, out, "test")
    rep = verify_file(out)
    assert rep.proved and rep.proved_bound_float >= r.dual_bound
    import json

    committed = json.loads(out.read_text())
    assert regen._problem_hash_from_source(entry, problem, XU, committed) == \
        committed["hashes"]["problem"]


def test_an_unknown_kind_in_the_manifest_is_a_typed_error(tmp_path):
    import pytest

    from sosvv.errors import ProblemFileError

    manifest = tmp_path / "sources.toml"
    manifest.write_text('[[certificate]]\noutput = "a.json"\nsource = "x.toml"\norder = 2\n'
                        'kind = "robust"\n')
    with pytest.raises(ProblemFileError, match="kind must be one of"):
        regen._entries(manifest)


def test_the_unsafe_set_is_normalised_on_one_path():
    """The barrier relaxation and the problem block (the pin's hash) read XU through
    sosvv.kinds.barrier.unsafe_polys: the committed prajna file's pin is rebuilt."""
    import json

    problem, defaults = load_problem(ROOT / "examples" / "prajna.toml")
    options = KindOptions(unsafe=defaults["XU"], horizon="infinite")
    block = KINDS["barrier"].problem_block(problem, options)
    committed = json.loads((ROOT / "certificates" / "valid" / "prajna-barrier-d2.json").read_text())
    assert sha256_of(block) == committed["hashes"]["problem"]
