"""book/check_html.py fails on what a reader would trip over (no book build needed)."""

from __future__ import annotations

import importlib.util
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECK = ROOT / "book" / "check_html.py"

pytestmark = pytest.mark.skipif(not CHECK.exists(), reason="no book/check_html.py")

GOOD_PAGE = """<html><head>
<link rel="stylesheet" href="_static/style.css">
<script src="_static/mathjax/tex-chtml.js"></script>
</head><body>
<span class="math notranslate nohighlight">\\(x\\)</span>
<div class="cell_output docutils container">
<div class="output stream highlight-myst-ansi notranslate"><div class="highlight"><pre>0.333</pre></div></div>
</div>
<img src="_images/fig.png">
</body></html>
"""


def _load():
    pytest.importorskip("yaml")
    spec = importlib.util.spec_from_file_location("check_html", CHECK)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _book(tmp_path: Path, page: str = GOOD_PAGE, toc=("intro", "chapter"), source: str | None = None):
    book = tmp_path / "book"
    html = book / "_build" / "html"
    (html / "_static" / "mathjax").mkdir(parents=True)
    (html / "_images").mkdir()
    (html / "_static" / "style.css").write_text("body { color: black; }")
    (html / "_static" / "mathjax" / "tex-chtml.js").write_text("// local")
    (html / "_images" / "fig.png").write_bytes(b"\x89PNG")
    entries = "\n".join(f"  - file: {t}" for t in toc[1:])
    (book / "_toc.yml").write_text(f"format: jb-book\nroot: {toc[0]}\nchapters:\n{entries}\n")
    for name in toc:
        (html / f"{name}.html").write_text(page)
        (book / f"{name}.md").write_text(source or "```{code-cell} ipython3\nimport matplotlib.pyplot as plt\nplt.plot([1])\n```\n")
    (html / "index.html").write_text('<meta http-equiv="refresh" content="0; url=intro.html">')
    return html


def test_good_book_passes(tmp_path, capsys):
    mod = _load()
    assert mod.main(["check_html.py", str(_book(tmp_path))]) == 0


@pytest.mark.parametrize("bad, needle", [
    ('<script src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml.js"></script>', "remote"),
    ('<link rel="stylesheet" href="//fonts.example.org/x.css">', "remote"),
    ('<img src="_images/missing.png">', "missing file"),
    ('<div class="output traceback highlight-ipythontb"><pre>boom</pre></div>', "traceback"),
    ('<pre>Traceback (most recent call last):\n  File "x"</pre>', "Traceback"),
    ('<div class="output stderr"><pre>ValueError: bad</pre></div>', "stderr"),
    ('<p>myst_nb.core.execute.base.ExecutionError: chapter.md</p>', "ExecutionError"),
])
def test_each_failure_is_caught(tmp_path, capsys, bad, needle):
    mod = _load()
    html = _book(tmp_path, page=GOOD_PAGE.replace("</body>", bad + "</body>"))
    assert mod.main(["check_html.py", str(html)]) == 1
    assert needle in capsys.readouterr().out


def test_missing_toc_page_and_unexecuted_chapter(tmp_path, capsys):
    mod = _load()
    html = _book(tmp_path)
    (html / "chapter.html").unlink()
    assert mod.main(["check_html.py", str(html)]) == 1
    assert "missing from the build" in capsys.readouterr().out

    html = _book(tmp_path / "b", page=GOOD_PAGE.replace("cell_output", "cell_input"))
    assert mod.main(["check_html.py", str(html)]) == 1
    assert "no executed output" in capsys.readouterr().out


def test_math_without_local_mathjax(tmp_path, capsys):
    mod = _load()
    page = GOOD_PAGE.replace('<script src="_static/mathjax/tex-chtml.js"></script>', "")
    assert mod.main(["check_html.py", str(_book(tmp_path, page=page))]) == 1
    assert "no local MathJax" in capsys.readouterr().out


def test_remote_css_import(tmp_path, capsys):
    mod = _load()
    html = _book(tmp_path)
    (html / "_static" / "style.css").write_text(textwrap.dedent("""
        @import url("https://fonts.googleapis.com/css?family=Lato");
    """))
    assert mod.main(["check_html.py", str(html)]) == 1
    assert "remote stylesheet" in capsys.readouterr().out
