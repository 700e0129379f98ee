"""The book fits its page, and what it names exists (no build needed).

* every line of every code block of the chapters (executed ``{code-cell}``s and
  plain fenced blocks) is at most 88 columns: at 1280 px the text column shows 88
  columns of code (book/_static/book.css), a longer line is cut behind a scroll bar;
* every file of ``docs/`` is a page of the book (an include under book/reference/,
  listed in the toc), so a document the book names can be opened from it;
* every repository path that a bundled example's comments point to exists.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BOOK = ROOT / "book"
MAX_COLUMNS = 88


def code_lines(text: str):
    """(line number, line) of every line inside a fenced code block (``` or ~~~,
    any info string such as {code-cell}, nested longer fences honoured)."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        s = line.lstrip()
        m = re.match(r"(`{3,}|~{3,})", s)
        if fence is None:
            if m:
                fence = m.group(1)
            continue
        if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence) \
                and not s[len(m.group(1)):].strip():
            fence = None
            continue
        yield n, line


def too_long(text: str) -> list[tuple[int, int]]:
    return [(n, len(line)) for n, line in code_lines(text) if len(line) > MAX_COLUMNS]


def test_scanner_finds_long_code_lines_only_inside_code():
    long = "x = " + "1 + " * 30 + "1"
    text = "\n".join([
        "prose " * 30,                          # long prose: fine
        "```{code-cell} ipython3", ":tags: [remove-cell]", long, "```",
        "````markdown", "```python", long, "```", "````",   # nested fence
        "~~~", "short", "~~~",
        "```bash", "ok", "```",
    ])
    assert too_long(text) == [(4, len(long)), (8, len(long))]
    assert too_long("```\n" + "y" * MAX_COLUMNS + "\n```\n") == []


@pytest.mark.parametrize("page", sorted(p.name for p in BOOK.glob("*.md")))
def test_code_lines_fit_88_columns(page):
    bad = too_long((BOOK / page).read_text(encoding="utf-8"))
    assert not bad, (f"book/{page}: code lines longer than {MAX_COLUMNS} columns "
                     f"(line: length): {bad}")


def _toc_files() -> set[str]:
    spec = importlib.util.spec_from_file_location("check_html", BOOK / "check_html.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return set(mod.toc_files(BOOK))


def test_every_doc_is_a_page_of_the_book():
    toc = _toc_files()
    assert "problem-file" in toc
    index = (BOOK / "reference" / "index.md").read_text()
    for doc in sorted((ROOT / "docs").glob("*.md")):
        page = BOOK / "reference" / doc.name
        assert page.is_file(), f"docs/{doc.name} is not in the book: add book/reference/{doc.name}"
        assert f"../../docs/{doc.name}" in page.read_text(), page
        assert f"reference/{doc.stem}" in toc, f"book/reference/{doc.name} is not in _toc.yml"
        assert f"{{doc}}`{doc.stem}`" in index, f"book/reference/index.md omits {doc.stem}"


def test_book_names_docs_only_as_links():
    """A chapter that names a docs/ file links it (to its page in the book)."""
    for page in BOOK.glob("*.md"):
        for n, line in enumerate(page.read_text().splitlines(), 1):
            for m in re.finditer(r"docs/[\w-]+\.md", line):
                before = line[: m.start()]
                assert before.endswith("{doc}`"), f"book/{page.name}:{n}: {line.strip()}"


def dangling(comment: str) -> list[str]:
    """File names in ``comment`` that name no file: a path must exist from the
    repository root, a bare name (``limits.md``) somewhere in the repository."""
    out = []
    for m in re.finditer(r"(?<![\w/.-])((?:[\w.-]+/)*[\w-]+\.(?:md|py|toml|json))\b", comment):
        name = m.group(1)
        if "/" in name:
            ok = (ROOT / name).exists()
        else:
            ok = any("_build" not in p.parts for p in ROOT.rglob(name))
        if not ok:
            out.append(name)
    return out


def test_dangling_finds_missing_files():
    assert dangling("# see solvers.md and docs/nope.md") == ["solvers.md", "docs/nope.md"]
    assert dangling("# see docs/limits.md, limits.md and benchmarks/README.md") == []


def test_example_comments_point_to_existing_files():
    for ex in sorted((ROOT / "examples").rglob("*.toml")):
        for n, line in enumerate(ex.read_text().splitlines(), 1):
            if "#" in line:
                bad = dangling(line[line.index("#"):])
                assert not bad, f"{ex.relative_to(ROOT)}:{n} points to missing {bad}"
