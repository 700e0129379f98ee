"""Every public definition in sosvv/ has a docstring (the maths first, where there is some)."""

import ast
from pathlib import Path

import sosvv

ROOT = Path(sosvv.__file__).resolve().parent

# Public definitions allowed to go without a docstring (none may be added here).
ALLOWED_MISSING: set = set()


def missing_docstrings(root: Path) -> list[str]:
    """``file:Qualified.name`` of every public class, function and method without a
    docstring (public: no leading underscore, and inside public classes only)."""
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

        walk(ast.parse(p.read_text("utf-8")), "")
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


def test_the_walker_finds_a_missing_docstring(tmp_path):
    (tmp_path / "m.py").write_text('def f():\n    return 1\n\n\ndef _g():\n    pass\n\n\n'
                                   'class C:\n    """C."""\n\n    def m(self):\n        pass\n')
    assert missing_docstrings(tmp_path) == ["m.py:f", "m.py:C.m"]
