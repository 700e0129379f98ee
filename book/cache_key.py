#!/usr/bin/env python3
"""The key of the book's execution cache (used by book/build.sh).

    python3 book/cache_key.py            # prints the key (hex)
    python3 book/cache_key.py --list     # and, on stderr, what went into it

jupyter-cache matches a chapter by its code cells only, so on its own it would
reuse a chapter's outputs after the package, the certificates or the data the
chapter reads have changed. build.sh keeps the cache only while this key is
unchanged and empties it otherwise. The key is a SHA-256 over

* the contents of every file of the ``sosvv`` package that ``python3`` imports
  (with the caller's PYTHONPATH: the worktree's package if it is first on the
  path, the installed one otherwise);
* the contents of every file under ``certificates/``, ``examples/`` and
  ``benchmarks/`` (the data the chapters load), ``pyproject.toml``, and
  ``book/``'s helpers and configuration (``*.py``, ``*.yml``, ``_static/``),
  everything except ``book/_build/``;
* the Python version and the name and version of every installed distribution
  (numpy, clarabel, jupyter-book, ...).

The chapters' own sources (``book/*.md``) are not in it: jupyter-cache
re-executes a chapter whose code cells changed, and a change of prose alone
does not change any output. A chapter that reads a file outside the folders
above must add that folder to ``DATA`` below.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ("certificates", "examples", "benchmarks")
SKIP_DIRS = {"__pycache__", ".ipynb_checkpoints", "_build", ".pytest_cache"}
# ``certificates/lock.json.lock`` is the empty flock file ``sosvv regenerate`` creates
# beside the lock file (the reproduction chapter runs it): not data, and keying on it
# made every first build report "sources changed during the build".
SKIP_SUFFIXES = {".pyc", ".lock"}


def _files(top: Path):
    if top.is_file():
        yield top
        return
    for p in sorted(top.rglob("*")):
        if p.is_file() and not SKIP_DIRS.intersection(p.relative_to(top).parts) \
                and p.suffix not in SKIP_SUFFIXES:
            yield p


def key(listing: list[str] | None = None) -> str:
    h = hashlib.sha256(b"sosvv-book-cache 1\n")

    def add(label: str, data: bytes) -> None:
        h.update(f"{label}\0{len(data)}\0".encode())
        h.update(data)
        if listing is not None:
            listing.append(f"{hashlib.sha256(data).hexdigest()[:12]}  {label}")

    spec = importlib.util.find_spec("sosvv")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("book/cache_key.py: the sosvv package is not importable")
    pkg = Path(list(spec.submodule_search_locations)[0]).resolve()
    for f in _files(pkg):
        add(f"sosvv/{f.relative_to(pkg).as_posix()}", f.read_bytes())
    tops = [ROOT / d for d in DATA] + [ROOT / "pyproject.toml"]
    for top in tops:
        for f in _files(top):
            add(f.relative_to(ROOT).as_posix(), f.read_bytes())
    book = ROOT / "book"
    for f in _files(book):
        rel = f.relative_to(book)
        if f.suffix in (".py", ".yml", ".yaml", ".sh") or rel.parts[0] == "_static":
            add(f"book/{rel.as_posix()}", f.read_bytes())
    dists = sorted({f"{d.metadata['Name']}=={d.version}".lower()
                    for d in importlib.metadata.distributions() if d.metadata["Name"]})
    add("environment", "\n".join([sys.version, platform.machine(), *dists]).encode())
    return h.hexdigest()


if __name__ == "__main__":
    listing = [] if "--list" in sys.argv[1:] else None
    k = key(listing)
    if listing is not None:
        print("\n".join(listing), file=sys.stderr)
    print(k)
