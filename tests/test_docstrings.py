"""Every module and public definition in sosvv/ (and in the project's tools/ and fuzz/
scripts) has a docstring (the maths first, where there is some)."""

import ast
from pathlib import Path

import pytest

import sosvv

ROOT = Path(sosvv.__file__).resolve().parent
# the project's own scripts beside the package: run by people and by CI
SCRIPTS = [ROOT.parent / "tools", ROOT.parent / "fuzz"]

# Public definitions allowed to go without a docstring (none may be added here).
ALLOWED_MISSING: set = set()


def missing_docstrings(root: Path) -> list[str]:
    """``file:Qualified.name`` of every public class, function and method without a
    docstring (public: no leading underscore, and inside public classes only), and
    ``file:<module>`` of every non-empty module without one. Definitions under an
    ``if``/``try``/``with`` at module or class level count too (not those inside a
    function: they are not reachable from outside)."""
    out = []
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).as_posix()

        def walk(node, prefix):
            for n in ast.iter_child_nodes(node):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    if n.name.startswith("_"):
                        continue
                    if ast.get_docstring(n) is None:
                        out.append(f"{rel}:{prefix}{n.name}")
                    if isinstance(n, ast.ClassDef):
                        walk(n, f"{prefix}{n.name}.")
                elif isinstance(n, (ast.If, ast.Try, ast.With, ast.ExceptHandler)):
                    walk(n, prefix)

        tree = ast.parse(p.read_text("utf-8"))
        if tree.body and ast.get_docstring(tree) is None:
            out.append(f"{rel}:<module>")
        walk(tree, "")
    return out


def test_every_public_definition_has_a_docstring():
    missing = [m for m in missing_docstrings(ROOT) if m not in ALLOWED_MISSING]
    assert not missing, "public definitions without a docstring:\n" + "\n".join(missing)


def test_every_solvers_module_says_what_it_does():
    """sosvv/solvers/: each module opens with a docstring (the forms, scalings and statuses
    of its back-end or reduction live there)."""
    bare = [p.name for p in sorted((ROOT / "solvers").glob("*.py"))
            if ast.get_docstring(ast.parse(p.read_text("utf-8"))) is None]
    assert not bare, f"sosvv/solvers modules without a docstring: {bare}"


@pytest.mark.parametrize("root", SCRIPTS, ids=lambda p: p.name)
def test_every_script_definition_has_a_docstring(root):
    missing = missing_docstrings(root)
    assert not missing, f"{root.name}/: public definitions without a docstring:\n" + \
        "\n".join(missing)


def test_the_walker_finds_a_missing_docstring(tmp_path):
    (tmp_path / "m.py").write_text('def f():\n    return 1\n\n\ndef _g():\n    pass\n\n\n'
                                   'class C:\n    """C."""\n\n    def m(self):\n        pass\n')
    assert missing_docstrings(tmp_path) == ["m.py:<module>", "m.py:f", "m.py:C.m"]
    (tmp_path / "m.py").write_text('"""M."""\n\ntry:\n    import x\nexcept ImportError:\n'
                                   '    def h():\n        pass\n\n\ndef k():\n    """K."""\n\n'
                                   '    def inner():\n        pass\n')
    assert missing_docstrings(tmp_path) == ["m.py:h"]  # inner is not reachable from outside
