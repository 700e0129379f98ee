"""The trust boundary: sosvv.checker imports nothing from sosvv but sosvv.format."""

from __future__ import annotations

import ast
from pathlib import Path

import sosvv

ROOT = Path(sosvv.__file__).resolve().parent
ALLOWED = {"sosvv.format"}


def _module_file(name: str) -> Path | None:
    parts = name.split(".")[1:]
    if not parts:
        return ROOT / "__init__.py"
    rel = Path(*parts)
    for cand in (ROOT / rel.with_suffix(".py"), ROOT / rel / "__init__.py"):
        if cand.exists():
            return cand
    return None


def _from_module(node: ast.ImportFrom, pkg: str) -> str:
    """The absolute module of ``from X import ...`` inside package ``pkg``."""
    if not node.level:
        return node.module or ""
    base = pkg.split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(path: Path, modname: str) -> set[str]:
    """Every sosvv module that ``path`` imports (absolute or relative, any depth)."""
    tree = ast.parse(path.read_text("utf-8"))
    pkg = modname if path.name == "__init__.py" else modname.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = _from_module(node, pkg)
            out.add(mod)
            for a in node.names:  # "from sosvv import format" imports sosvv.format
                if _module_file(f"{mod}.{a.name}") is not None:
                    out.add(f"{mod}.{a.name}")
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            out.add("<dynamic import>")
    return {m for m in out if m == "sosvv" or m.startswith(("sosvv.", "<"))}


def _closure(start: list[str]) -> dict[str, set[str]]:
    seen: dict[str, set[str]] = {}
    todo = list(start)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        f = _module_file(m)
        if f is None:
            seen[m] = set()
            continue
        deps = _imports(f, m)
        seen[m] = deps
        todo.extend(d for d in deps if not d.startswith("<"))
    return seen


def _allowed(m: str) -> bool:
    # "sosvv" itself is reached because importing sosvv.format runs sosvv/__init__.py;
    # the closure walks into it, so anything it imports is checked too.
    return m in ALLOWED or m == "sosvv" or m == "sosvv.checker" or m.startswith("sosvv.checker.")


def test_checker_imports_only_format():
    checker_modules = [
        "sosvv.checker" + ("" if p.name == "__init__.py" else "." + p.stem)
        for p in (ROOT / "checker").glob("*.py")
    ]
    assert len(checker_modules) >= 8
    graph = _closure(checker_modules + ["sosvv"])
    offenders = {m: sorted(d for d in deps if not _allowed(d)) for m, deps in graph.items()}
    offenders = {m: d for m, d in offenders.items() if d}
    assert not offenders, f"checker crosses the trust boundary: {offenders}"
    assert "sosvv.format" in graph and "sosvv.checker.loader" in graph


def test_format_is_a_leaf():
    deps = _imports(ROOT / "format" / "__init__.py", "sosvv.format")
    assert deps == set(), deps


def test_walker_catches_a_forbidden_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from sosvv import poly\nfrom ..model import X\nimport sosvv.certificate\n")
    deps = _imports(f, "sosvv.checker.m")
    assert {"sosvv.poly", "sosvv.model", "sosvv.certificate"} <= deps


def _checker_names_used(path: Path, modname: str) -> list[tuple[str, str | None]]:
    """(module, name) of every import of the checker in a builder module: ``name`` is
    None for ``import sosvv.checker...``; relative imports are resolved."""
    tree = ast.parse(path.read_text("utf-8"))
    pkg = modname if path.name == "__init__.py" else modname.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name.startswith("sosvv.checker")]
        elif isinstance(node, ast.ImportFrom):
            mod = _from_module(node, pkg)
            if mod == "sosvv" and any(a.name == "checker" for a in node.names):
                out.append(("sosvv.checker", None))
            elif mod == "sosvv.checker" or mod.startswith("sosvv.checker."):
                out += [(mod, a.name) for a in node.names]
    return out


def _offending(used, public) -> list[str]:
    """The imports among ``used`` that name a checker submodule or a non-public name."""
    return [m + ("" if n is None else f".{n}") for m, n in used
            if m != "sosvv.checker" or (n is not None and n not in public)]


def _builder_offenders() -> dict[str, list[str]]:
    import sosvv.checker as checker

    public = set(checker.__all__)
    offenders: dict[str, list[str]] = {}
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT)
        if rel.parts[0] in ("checker", "format"):
            continue
        modname = ".".join(("sosvv",) + rel.with_suffix("").parts).removesuffix(".__init__")
        bad = _offending(_checker_names_used(p, modname), public)
        if bad:
            offenders[modname] = bad
    return offenders


def test_builder_imports_only_the_checkers_public_names():
    """The builder reads the checker through ``sosvv.checker.__all__`` only: codes,
    reports and verify functions, never a submodule such as ``sosvv.checker.verify``."""
    offenders = _builder_offenders()
    assert not offenders, f"builder modules reach into the checker's internals: {offenders}"


def test_builder_walker_catches_a_private_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from .checker.verify import NO_TRAJECTORY_STAYS\nfrom .checker import verify_file\n"
                 "from sosvv.checker import _malformed\nimport sosvv.checker.report\n")
    used = _checker_names_used(f, "sosvv.m")
    assert ("sosvv.checker.verify", "NO_TRAJECTORY_STAYS") in used
    assert ("sosvv.checker", "verify_file") in used and ("sosvv.checker", "_malformed") in used
    assert ("sosvv.checker.report", None) in used
    assert _offending(used, {"verify_file"}) == [
        "sosvv.checker.verify.NO_TRAJECTORY_STAYS", "sosvv.checker._malformed", "sosvv.checker.report"]
