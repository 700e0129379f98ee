"""A heartbeat for long solves: elapsed time (and the solver's iteration, when its log
is being captured into a file) printed to stderr every few seconds while a solve runs.

Used by the command line when stderr is a terminal or ``--progress`` is given, never
under ``--quiet``: a solve that takes minutes no longer shows nothing between the
order's start and its row (issue 17 item 5).  Tests run with stderr captured, so their
output does not change.

The iteration is read, without consuming anything, from where Clarabel's log is being
captured (``sosvv.solvers.clarabel_backend``: an in-memory ``sys.stdout``, or file
descriptor 1 redirected to a temporary file): the last line of its iteration table.  Solvers whose log goes through a pipe
(SDPA, CSDP, DSDP) show the elapsed time only; ``--log`` shows their iterations.
"""

from __future__ import annotations

import io
import os
import re
import stat
import sys
import threading
import time

_ITER = re.compile(rb"^\s*(\d+)\s+[-+]\d\.\d+e[-+]\d+\s+[-+]\d\.\d+e[-+]\d+", re.M)


def wanted(args) -> bool:
    """--progress, or stderr is a terminal; never with --quiet."""
    if getattr(args, "quiet", False):
        return False
    if getattr(args, "progress", False):
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _fd1_identity():
    try:
        st = os.fstat(1)
        return (st.st_dev, st.st_ino)
    except OSError:
        return None


def _captured_iteration(start_identity, start_stdout=None):
    """Clarabel's current iteration from its log while it is being captured, else None:
    from ``sys.stdout`` when it is now an in-memory buffer other than the one the command
    started with (Clarabel writes there when ``sys.stdout`` is replaced), or from file
    descriptor 1 when it is now a file other than the stdout the command started with."""
    out = sys.stdout
    if out is not start_stdout and isinstance(out, io.StringIO):
        try:
            hits = _ITER.findall(out.getvalue()[-4096:].encode(errors="replace"))
        except (ValueError, MemoryError):  # closed meanwhile
            hits = []
        if hits:
            return int(hits[-1])
    try:
        st = os.fstat(1)
    except OSError:
        return None
    if (st.st_dev, st.st_ino) == start_identity or not stat.S_ISREG(st.st_mode):
        return None
    try:
        tail = os.pread(1, 4096, max(0, st.st_size - 4096))
    except OSError:
        return None
    hits = _ITER.findall(tail)
    return int(hits[-1]) if hits else None


class Heartbeat:
    """``with Heartbeat("order 4", enabled):`` prints ``  .. order 4: 10 s elapsed``
    (``, clarabel iteration 17`` when known) to stderr every ``every`` seconds, the first
    after ``first`` seconds; nothing when the block ends sooner or ``enabled`` is false."""

    def __init__(self, label: str, enabled: bool = True, every: float = 10.0,
                 first: float = 5.0, stream=None):
        self.label, self.enabled = label, enabled
        self.every, self.first = every, first
        self.stream = stream if stream is not None else sys.stderr
        self._stop = threading.Event()
        self._thread = None
        self.beats = 0

    def __enter__(self):
        self._t0 = time.monotonic()
        self._fd1 = _fd1_identity()
        self._stdout = sys.stdout
        if self.enabled:
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()
        return self

    def _run(self):
        wait = self.first
        while not self._stop.wait(wait):
            wait = self.every
            if not self.beat():
                return

    def beat(self) -> bool:
        """Print one heartbeat line now; False when the stream is gone."""
        it = _captured_iteration(self._fd1, self._stdout)
        extra = f", clarabel iteration {it}" if it is not None else ""
        try:
            print(f"  .. {self.label}: {time.monotonic() - self._t0:.0f} s elapsed{extra}",
                  file=self.stream, flush=True)
        except (OSError, ValueError):  # the stream went away: stop quietly
            return False
        self.beats += 1
        return True

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        return False
