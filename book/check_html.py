#!/usr/bin/env python3
"""Post-build check of the book's HTML: what the Sphinx build itself lets through.

    python3 book/check_html.py book/_build/html

Fails (exit 1) on

* a remote ``<script src>``, ``<link href>``, ``<img src>``, ``<iframe src>``
  (http:, https:, protocol-relative //) or a remote ``url(...)`` / ``@import``
  in a stylesheet: the book must open offline, from file://;
* a local script, stylesheet or image that the page references but that does
  not exist in the build;
* error outputs in a page: a traceback output block, an ``ExecutionError``,
  ``Traceback (most recent call last)``, or a stderr output that reports an
  error; execution reports left in ``reports/``;
* a page of ``_toc.yml`` missing from the build; a chapter with code cells but
  no executed output (MyST markdown without the jupytext/kernelspec front
  matter is silently not executed); a chapter that plots but shows no image;
  a page with math but no local MathJax.

Stdlib only (plus PyYAML, which Jupyter Book depends on, for the toc).
"""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

REMOTE = re.compile(r"^(?:[a-z][a-z0-9+.-]*:)?//", re.I)
ERROR_WORDS = re.compile(r"Traceback|Error\b|Exception\b|ExecutionError", re.I)
CSS_REMOTE = re.compile(r"""(?:url\(\s*['"]?|@import\s+['"])((?:https?:)?//[^'")\s]+)""", re.I)


class Page(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.refs: list[tuple[str, str, str]] = []  # (tag, attr, url)
        self.classes_stack: list[tuple[str, list[str]]] = []
        self.stderr_blocks: list[str] = []
        self.traceback_blocks = 0
        self.outputs = 0
        self.images = 0
        self.math = 0
        self.mathjax_local = False
        self._capture: list | None = None
        self._capture_depth = 0
        self._depth = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        cls = (a.get("class") or "").split()
        if tag not in ("br", "img", "link", "meta", "input", "hr", "source"):
            self._depth += 1
        for attr in ("src", "href"):
            if attr in a and a[attr] is not None:
                if (tag, attr) in (("script", "src"), ("link", "href"), ("img", "src"),
                                   ("iframe", "src"), ("source", "src")):
                    self.refs.append((tag, attr, a[attr]))
        if tag == "script" and a.get("src") and "mathjax" in a["src"].lower():
            if not REMOTE.match(a["src"]):
                self.mathjax_local = True
        if tag == "img":
            self.images += 1
        if "math" in cls or "math-wrapper" in cls:
            self.math += 1
        if "cell_output" in cls:
            self.outputs += 1
        if "traceback" in cls:
            self.traceback_blocks += 1
        if "stderr" in cls and self._capture is None:
            self._capture = []
            self._capture_depth = self._depth

    def handle_endtag(self, tag):
        if self._capture is not None and self._depth == self._capture_depth:
            self.stderr_blocks.append("".join(self._capture))
            self._capture = None
        self._depth -= 1

    def handle_data(self, data):
        if self._capture is not None:
            self._capture.append(data)


def toc_files(book: Path) -> list[str]:
    import yaml

    toc = yaml.safe_load((book / "_toc.yml").read_text())
    out = [toc["root"]]

    def walk(node):
        if isinstance(node, dict):
            if "file" in node:
                out.append(node["file"])
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk({k: v for k, v in toc.items() if k != "root"})
    return [re.sub(r"\.(md|ipynb)$", "", f) for f in out]


def check_css(html: Path, fails: list[str]) -> None:
    for css in html.rglob("*.css"):
        text = css.read_text(errors="replace")
        for m in CSS_REMOTE.finditer(text):
            fails.append(f"{css.relative_to(html)}: remote stylesheet reference {m.group(1)}")


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__)
        return 2
    html = Path(argv[1]).resolve()
    book = html.parent.parent  # book/_build/html -> book
    fails: list[str] = []
    notes: list[str] = []
    if not (html / "index.html").exists():
        print(f"check_html: no {html}/index.html: the book was not built")
        return 1

    pages = sorted(p for p in html.rglob("*.html") if "_static" not in p.parts)
    parsed: dict[str, Page] = {}
    for page in pages:
        text = page.read_text(errors="replace")
        rel = page.relative_to(html).as_posix()
        pg = Page()
        pg.feed(text)
        parsed[rel] = pg
        for tag, attr, url in pg.refs:
            if url.startswith(("data:", "#", "mailto:")) or not url:
                continue
            if REMOTE.match(url):
                fails.append(f"{rel}: remote <{tag} {attr}={url!r}>")
                continue
            target = (page.parent / unquote(urlsplit(url).path)).resolve()
            if tag in ("script", "img", "iframe", "source") or (tag == "link" and url.endswith(".css")):
                if not target.exists():
                    fails.append(f"{rel}: <{tag} {attr}={url!r}> points at a missing file")
        if pg.traceback_blocks:
            fails.append(f"{rel}: {pg.traceback_blocks} traceback output block(s)")
        for marker in ("ExecutionError", "Traceback (most recent call last)", "CellExecutionError"):
            if marker in text:
                fails.append(f"{rel}: contains {marker!r}")
        for block in pg.stderr_blocks:
            if ERROR_WORDS.search(block):
                fails.append(f"{rel}: stderr output reporting an error: {block.strip()[:200]!r}")
            else:
                notes.append(f"{rel}: stderr output (not an error): {block.strip()[:120]!r}")
        if pg.math and not pg.mathjax_local:
            fails.append(f"{rel}: {pg.math} math element(s) but no local MathJax script")

    reports = html / "reports"
    if reports.is_dir() and any(reports.iterdir()):
        for r in sorted(reports.iterdir()):
            fails.append(f"execution report left by a failing notebook: {r.relative_to(html)}")

    for f in toc_files(book):
        rel = f"{f}.html"
        if rel not in parsed:
            fails.append(f"toc page {f!r} missing from the build ({rel})")
            continue
        src = next((book / f"{f}{ext}" for ext in (".md", ".ipynb") if (book / f"{f}{ext}").exists()), None)
        if src is None:
            continue
        source = src.read_text(errors="replace")
        pg = parsed[rel]
        if "{code-cell}" in source or src.suffix == ".ipynb":
            if pg.outputs == 0:
                fails.append(f"{rel}: chapter has code cells but no executed output "
                             "(missing jupytext/kernelspec front matter?)")
        if "plt." in source and pg.images == 0:
            fails.append(f"{rel}: chapter plots (plt.) but the page shows no image")

    check_css(html, fails)

    for n in notes:
        print("note:", n)
    if fails:
        print(f"check_html: {len(fails)} problem(s) in {html}")
        for f in fails:
            print("  FAIL", f)
        return 1
    print(f"check_html: {len(pages)} pages, {len(toc_files(book))} toc pages, "
          f"{sum(p.images for p in parsed.values())} images: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
