"""The problem-file schema (sosvv/problemschema.py) is the loader's own: every key it
lists is accepted, every key it does not list is refused, its required keys are
required and its optional ones are not; the reference page of the book is the one
generated from it, and the page's complete example loads with every table."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from sosvv import problemschema as schema
from sosvv.errors import ProblemFileError
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "book" / "problem-file.md"

# One line per key, so that a key can be dropped by dropping its line. Every
# fixed key of every table appears once (checked below), X and XU are sets
# with both keys, the dynamics are polynomial (the file loads in well under a
# second).
BASE = """\
name = "base"
description = "schema test"
[model]
source = "tests"
[time]
symbol = "t"
horizon = 1.0
unit = "s"
[[states]]
name = "x"
unit = "m"
[parameters]
c = [0.5, 1.0]
[X]
box = { x = [-2, 2] }
constraints = ["4 - x**2"]
[X0]
box = { x = [-1, 1] }
constraints = ["1 - x**2"]
[XT]
box = { x = [-2, 2] }
constraints = ["4 - x**2"]
[XU]
box = { x = [1.5, 2], c = [0.5, 1.0] }
constraints = ["x - 1.5"]
[cost]
terminal = "x**2"
running = "0"
unit = "m^2"
[[cells]]
name = "all"
dynamics = ["-c*x**3"]
region = []
[relaxation]
orders = [2]
solver = "clarabel"
margin = 0.01
settings = { max_iter = 100 }
v_degree = "uniform"
[nonpolynomial]
degree = 3
auto = false
polynomial_rows = "exact"
slack = 0.01
[split]
time = 2
states = { x = [0.0] }
"""


def _sections(text: str):
    """(table path, line index, key) for every ``key = ...`` line of ``text``."""
    path = ""
    for i, line in enumerate(text.splitlines()):
        s = line.strip()
        if s.startswith("["):
            path = s.strip("[]").strip()
        elif "=" in s and not s.startswith("#"):
            yield path, i, s.split("=", 1)[0].strip()


def _load(tmp_path, text, name="p.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return load_problem(p)


def _fixed_tables():
    return [t for t in schema.SCHEMA if t.keys and t.path]


def test_base_uses_every_key_of_the_schema(tmp_path):
    data = tomllib.loads(BASE)
    assert set(data) == schema.allowed("")
    for t in _fixed_tables():
        tab = data[t.path][0] if isinstance(data[t.path], list) else data[t.path]
        assert set(tab) == t.allowed, t.path
    problem, relax = _load(tmp_path, BASE)
    assert problem.XT is not None and problem.XU is not None and problem.parameters


@pytest.mark.parametrize("path", [t.path for t in _fixed_tables()])
def test_unknown_key_is_refused_in_every_table(tmp_path, path):
    lines = BASE.splitlines()
    header = [i for i, s in enumerate(lines) if s.strip("[]") == path][0]
    lines.insert(header + 1, "bogus_key = 1")
    with pytest.raises(ProblemFileError, match=r"unknown key\(s\) \['bogus_key'\]") as e:
        _load(tmp_path, "\n".join(lines) + "\n")
    assert f"field '{path}" in str(e.value)


def test_unknown_top_level_table_is_refused(tmp_path):
    with pytest.raises(ProblemFileError, match=r"unknown key\(s\) \['bogus'\]"):
        _load(tmp_path, BASE + "[bogus]\nx = 1\n")


@pytest.mark.parametrize("path,key", [(p, k) for p, _, k in _sections(BASE)
                                      if p not in ("parameters", "model")])
def test_required_keys_are_required_and_the_others_optional(tmp_path, path, key):
    lines = BASE.splitlines()
    i = [i for p, i, k in _sections(BASE) if (p, k) == (path, key)][0]
    del lines[i]
    text = "\n".join(lines) + "\n"
    if key in schema.required(path):
        with pytest.raises(ProblemFileError) as e:
            _load(tmp_path, text)
        assert key in str(e.value), str(e.value)
    else:
        _load(tmp_path, text)


@pytest.mark.parametrize("table", [k.name for k in schema.table("").keys
                                   if k.type in ("table", "array of tables")])
def test_top_level_tables_required_as_the_schema_says(tmp_path, table):
    """Drop a whole table: refused, naming it, exactly when the schema says it is required."""
    lines, out, skip = BASE.splitlines(), [], False
    for s in lines:
        if s.startswith("["):
            skip = s.strip("[]") == table
        if not skip:
            out.append(s)
    text = "\n".join(out) + "\n"
    if table == "parameters":
        # XU's box and the dynamics name c: without [parameters] it is an unknown name
        text = text.replace(", c = [0.5, 1.0]", "").replace("-c*x**3", "-x**3")
    if table in schema.required(""):
        with pytest.raises(ProblemFileError, match=f"field '{table}'"):
            _load(tmp_path, text)
    else:
        _load(tmp_path, text)


def test_set_tables_share_the_loaders_keys():
    for path in ("X", "X0", "XT", "XU"):
        assert schema.allowed(path) == schema.allowed("X")


def test_example_uses_every_table_and_loads(tmp_path):
    data = tomllib.loads(schema.EXAMPLE)
    assert set(data) == schema.allowed("")          # every table (the keys: BASE)
    for t in _fixed_tables():
        tab = data[t.path][0] if isinstance(data[t.path], list) else data[t.path]
        assert set(tab) <= t.allowed, t.path
    problem, relax = _load(tmp_path, schema.EXAMPLE, "example.toml")
    assert [str(p) for p in problem.parameters] == ["c"]
    assert problem.XT is not None and problem.XU is not None
    assert len(problem.cells) == 3              # sat(...) split the one cell
    assert problem.model_degree == 3 and relax["margin"] == [1e-3, 1e-2, 0.1]


def test_committed_page_is_the_generated_one():
    assert PAGE.read_text(encoding="utf-8") == schema.reference_markdown(), (
        "book/problem-file.md is stale: python3 -m sosvv.problemschema --write "
        "book/problem-file.md")


def test_page_lists_every_key_and_the_example():
    text = schema.reference_markdown()
    for t in schema.SCHEMA:
        for k in t.keys:
            assert f"| `{k.name}` |" in text
    assert schema.EXAMPLE.strip() in text
    from sosvv.problemfile import PROBLEM_LIMIT_NAMES
    assert all(f"`{n}`" in text for n in PROBLEM_LIMIT_NAMES)


def test_check_mode_detects_a_stale_page(tmp_path, capsys):
    page = tmp_path / "page.md"
    assert schema.main(["--write", str(page)]) == 0
    assert schema.main(["--check", str(page)]) == 0
    page.write_text(page.read_text() + "edited\n")
    assert schema.main(["--check", str(page)]) == 1
    assert "regenerate" in capsys.readouterr().err
