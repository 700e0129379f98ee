"""Atomic file replacement: write a unique temporary file in the target's own
folder (``tempfile.mkstemp``), fsync it, then ``os.replace`` it onto the target
and fsync the folder.

A reader of the target sees either the old complete file or the new complete
file, never a torn one; two writers of one target never collide on a shared
temporary name (each has its own); an interruption (SIGINT, SIGTERM, a crash)
at any point leaves the old file in place and at most an orphaned
``.<name>.*.tmp`` beside it, which the ``finally`` clause removes whenever
Python gets to run it.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import tempfile
import unicodedata
from pathlib import Path

from .errors import OutputError


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def signals_held():
    """Hold SIGINT/SIGTERM/SIGHUP until the block is over (main thread, POSIX);
    a signal that arrives meanwhile is delivered when the block ends."""
    sigs = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def temp_path_for(path) -> Path:
    """A fresh, empty, uniquely named temporary file in ``path``'s folder."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def unlink_quietly(path) -> None:
    """Remove ``path`` if it is there; never raises."""
    try:
        os.unlink(path)
    except OSError:
        pass


def replace_into(tmp, path) -> Path:
    """Rename the finished temporary file ``tmp`` onto ``path`` (same folder)."""
    path = Path(path)
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


def write_bytes_atomic(path, data: bytes, *, mode: int = 0o644) -> Path:
    """Replace ``path`` by ``data`` atomically (see the module docstring)."""
    path = Path(path)
    tmp = None
    try:
        with signals_held():  # no KeyboardInterrupt between creating the file and naming it
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode & ~_umask())
        replace_into(tmp, path)
        tmp = None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return path


def write_text_atomic(path, text: str, *, mode: int = 0o644) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_bytes_atomic`)."""
    return write_bytes_atomic(path, text.encode("utf-8"), mode=mode)


def _read_umask() -> int:
    cur = os.umask(0o022)
    os.umask(cur)
    return cur


_UMASK = _read_umask()  # read once, at import: os.umask is process-wide


def _umask() -> int:
    return _UMASK


# --------------------------------------------------------------- output names
_SAFE = re.compile(r"[^A-Za-z0-9._+-]")
MAX_STEM_CHARS = 120


def safe_stem(name: str) -> str:
    """A file-name stem from a free-form problem name: NFKC-folded, every
    character outside ``A-Z a-z 0-9 . _ + -`` replaced by ``_`` (so no ``/``,
    ``\\``, NUL or control character survives), no leading dots (no ``..``,
    no hidden files), at most 120 characters; never empty."""
    s = _SAFE.sub("_", unicodedata.normalize("NFKC", str(name)))
    s = s.lstrip(".")[:MAX_STEM_CHARS]
    return s or "problem"


def output_path(folder, stem: str, suffix: str = ".json") -> Path:
    """``folder / (safe_stem(stem) + suffix)``, checked to lie inside ``folder``."""
    folder = Path(folder)
    path = folder / (safe_stem(stem) + suffix)
    if path.resolve().parent != folder.resolve():  # pragma: no cover - safe_stem prevents it
        raise OutputError(f"output name {stem!r} would leave the folder {folder}")
    return path


def check_output_dir(folder, what: str = "--certificate-dir") -> Path:
    """Create ``folder`` if needed and prove it is a writable directory (by
    creating and removing a temporary file in it), so that a bad
    ``--certificate-dir`` (or ``what``, e.g. ``--plot``) is a typed error
    before any solve, not after it."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{what} {folder}: exists and is not a directory")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".sosvv-write-test.", dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OutputError(f"{what} {folder}: cannot write there: "
                          f"{exc.strerror or exc}") from None
    return folder
