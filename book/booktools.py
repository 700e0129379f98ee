"""Small helpers shared by the book's chapters (not part of sosvv).

* ``ROOT``: the repository root (the folder holding pyproject.toml), so that
  chapters can open ``examples/`` and ``certificates/`` wherever the book is
  executed from;
* ``sh(...)``: run a ``sosvv`` command line as a user would type it and show
  its output, failing the build if the exit code is not the expected one;
* ``table(...)``: a Markdown pipe table for ``IPython.display``.
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from IPython.display import Markdown


def _root() -> Path:
    here = Path.cwd().resolve()
    for p in (here, *here.parents):
        if (p / "pyproject.toml").exists() and (p / "sosvv").is_dir():
            return p
    raise RuntimeError(f"cannot find the sosvv repository above {here}")


ROOT = _root()


def scratch() -> Path:
    """A scratch working folder that looks like a clone: ``examples/`` and
    ``certificates/`` are links into the repository, anything written stays here."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="sosvv-book-"))
    for name in ("examples", "certificates"):
        (d / name).symlink_to(ROOT / name, target_is_directory=True)
    return d


def sh(command: str, expect=(0,), cwd: Path | None = None, show: bool = True,
       wrap: int | None = 88) -> subprocess.CompletedProcess:
    """Run ``command`` (a string starting with ``sosvv``) in ``cwd`` (default: the
    repository root), print it and its output as a terminal would show them, its
    lines wrapped at ``wrap`` columns (the width of a code line at 1280 px; None:
    as they are, for tables)."""
    argv = shlex.split(command)
    if argv and argv[0] == "sosvv" and shutil.which("sosvv") is None:
        argv = [sys.executable, "-m", "sosvv.cli", *argv[1:]]
    proc = subprocess.run(argv, cwd=cwd or ROOT, capture_output=True, text=True, timeout=600)
    if show:
        print(f"$ {command}")
        out = proc.stdout.rstrip()
        if wrap:
            out = _wrap(out, wrap)
        if out:
            print(out)
        print(f"[exit code {proc.returncode}]")
    if proc.returncode not in expect:
        raise RuntimeError(
            f"{command!r} exited {proc.returncode}, expected {expect}:\n{proc.stdout}\n{proc.stderr}"
        )
    return proc


def _cell(v) -> str:
    if getattr(v, "shape", None) == () and hasattr(v, "item"):
        v = v.item()  # numpy scalars and 0-d arrays
    if isinstance(v, float):
        return f"{v:.9g}"
    return str(v).replace("|", "\\|")


def table(rows: list[dict], columns: list[str] | None = None) -> Markdown:
    """Render ``rows`` (dicts) as a Markdown pipe table."""
    columns = columns or list(rows[0])
    head = [str(c).replace("|", "\\|") for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r.get(c, "")) for c in columns) + " |")
    return Markdown("\n".join(lines))


def _quiet_clarabel() -> None:
    """Keep Clarabel's iteration log out of the pages.

    sosvv's Clarabel back-end collects the solver log by redirecting file
    descriptor 1, but Clarabel's Python bindings print through ``sys.stdout``,
    which a Jupyter kernel replaces: in a notebook the whole log leaks into
    the cell output although ``verbose=False``. Until the back-end also
    redirects ``sys.stdout``, the book wraps its capture so that it does.
    A no-op if the back-end's capture helper is gone or already does so.
    """
    import contextlib
    import io

    try:
        from sosvv.solvers import clarabel_backend as cb
    except ImportError:
        return
    inner = getattr(cb, "_capture_fd1", None)
    if inner is None or getattr(inner, "_book_wrapped", False):
        return

    @contextlib.contextmanager
    def capture():
        py = io.StringIO()
        with inner() as buf, contextlib.redirect_stdout(py):
            yield buf
        buf.write(py.getvalue())

    capture._book_wrapped = True
    cb._capture_fd1 = capture


_quiet_clarabel()


def report_text(report, width: int = 78) -> str:
    """``report.to_text()`` with paths relative to the repository and long lines wrapped."""
    return _wrap(report.to_text().replace(str(ROOT) + "/", ""), width)


def _wrap(text: str, width: int) -> str:
    import textwrap

    out = []
    for line in text.splitlines():
        indent = " " * (len(line) - len(line.lstrip()))
        out.extend(textwrap.wrap(line, width, subsequent_indent=indent + "    ",
                                 break_on_hyphens=False, break_long_words=False) or [""])
    return "\n".join(out)


def show(report) -> None:
    """Print a checker report (or anything with ``to_text()``) as :func:`report_text` formats it."""
    print(report_text(report))


def mc_convergence(case: int) -> tuple[Markdown, dict]:
    """The F-16 Monte-Carlo of one case at several steps, as recorded by
    ``benchmarks/mc_convergence.py`` in ``benchmarks/results/mc_convergence.json``:
    a table (per loop and model, at each step: trajectories that leave X, and the
    maximum cost over those that stay in X) and the rows by (controller, model, step)."""
    import json

    doc = json.loads((ROOT / "benchmarks" / "results" / "mc_convergence.json").read_text())
    rows = {(r["controller"], r["model"], r["step"]): r for r in doc["rows"] if r["case"] == case}
    steps = sorted({h for _, _, h in rows}, reverse=True)
    book = doc["book_step"]
    out = []
    for ctl, model in dict.fromkeys((c, m) for c, m, _ in rows):
        line = {"loop": ctl, "model": model}
        for h in steps:
            r = rows[ctl, model, h]
            j = "—" if r["max_cost_in_X"] is None else f"{r['max_cost_in_X']:.4g}"
            name = f"{h * 1e3:g} ms" + (" (used)" if h == book else "")
            line[name] = f"{r['left_X']}/{r['trajectories']}; {j}"
        out.append(line)
    return table(out), rows
