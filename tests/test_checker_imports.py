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


def _import_statements(path: Path, modname: str):
    """(module, names) of every import anywhere in ``path`` (module level or inside a
    function), relative ones resolved: names is None for ``import X`` (and for a call of
    ``__import__``, module ``<dynamic import>``), the imported names for ``from X import``."""
    tree = ast.parse(path.read_text("utf-8"))
    pkg = modname if path.name == "__init__.py" else modname.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((a.name, None) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield _from_module(node, pkg), [a.name for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            yield "<dynamic import>", None


def _imports(path: Path, modname: str) -> set[str]:
    """Every sosvv module that ``path`` imports (absolute or relative, any depth)."""
    out = set()
    for mod, names in _import_statements(path, modname):
        out.add(mod)
        for name in names or ():  # "from sosvv import format" imports sosvv.format
            if _module_file(f"{mod}.{name}") is not None:
                out.add(f"{mod}.{name}")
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


# --- no import circle inside the checker ------------------------------------------------

CHECKER = ROOT / "checker"


def _package_edges(path: Path, modname: str, modules: set[str]) -> set[str]:
    """The modules among ``modules`` (dotted names) that ``path`` imports, at module level
    or inside a function.  ``from . import x`` names the submodule x when there is one,
    else the package's ``__init__``; the implicit import of a parent package is no edge."""
    out = set()
    for mod, names in _import_statements(path, modname):
        subs = [f"{mod}.{n}" for n in names or () if f"{mod}.{n}" in modules]
        out.update(subs)
        if names is None or len(subs) < len(names):  # a name defined in ``mod`` itself
            out.add(mod)
    return (out & modules) - {modname}


def _package_graph(folder: Path = CHECKER, package: str = "sosvv.checker") -> dict[str, set[str]]:
    """module -> the modules of the same package it imports (``folder``'s *.py files)."""
    files = {(package if p.name == "__init__.py" else f"{package}.{p.stem}"): p
             for p in sorted(folder.glob("*.py"))}
    return {m: _package_edges(p, m, set(files)) for m, p in files.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (the modules round it, the first repeated at the
    end), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return path[path.index(d):] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_checker_has_no_import_circle():
    """The checker's modules form layers: no module imports one that imports it back,
    directly or round a longer circle, counting the imports inside functions too (a
    lazy import hides a circle from Python, not from a reader)."""
    graph = _package_graph()
    assert len(graph) >= 15 and "sosvv.checker.loader" in graph["sosvv.checker.kind_peak"]
    circle = _cycle(graph)
    assert circle is None, "import circle in the checker: " + " -> ".join(circle)


def test_the_circle_walker_sees_a_lazy_circle(tmp_path):
    """A function-level import that closes a circle is found (through ``from . import``
    and through the package's ``__init__``); downward ones are not."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import f\n")
    (pkg / "a.py").write_text("from . import b\n\ndef f():\n    return b.g()\n")
    (pkg / "b.py").write_text("def g():\n    from .a import f  # closes a -> b -> a\n    return f\n")
    assert _cycle(_package_graph(pkg, "pkg")) == ["pkg.a", "pkg.b", "pkg.a"]
    (pkg / "b.py").write_text("def g():\n    from . import f  # the package: pkg -> a -> b -> pkg\n")
    assert _cycle(_package_graph(pkg, "pkg")) == ["pkg", "pkg.a", "pkg.b", "pkg"]
    (pkg / "b.py").write_text("def g():\n    from . import c\n    return c\n")
    (pkg / "c.py").write_text("X = 1\n")
    assert _package_graph(pkg, "pkg")["pkg.b"] == {"pkg.c"}
    assert _cycle(_package_graph(pkg, "pkg")) is None
