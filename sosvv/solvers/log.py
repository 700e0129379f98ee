"""Solver log capture: what a solver prints goes into ``SolverResult.log``, and, for
``--log`` (``verbose=True``), also to the caller's ``sys.stdout`` as it is printed.

Three ways a solver prints, one helper each:

- :func:`run_binary`: a solver binary in a child process (CSDP, DSDP): its stdout and
  stderr are read line by line from a pipe, streamed when ``echo``, and returned with the
  child's own CPU seconds and peak memory (``os.wait4``);
- :func:`tee_fd1`: a C/C++ library inside this process that writes to file descriptor 1
  (SDPA through sdpap, and the solvers cvxpy calls): a pipe replaces descriptor 1, a reader
  thread drains it (flushing C stdio twice a second, so that iterations appear while the
  solver runs) and echoes it live;
- :func:`capture_fd1`: a solver that prints through Python's ``sys.stdout`` when that is
  replaced (Jupyter, pytest) and to descriptor 1 otherwise (Clarabel): both are collected
  into a temporary file and a buffer, and returned after the solve (the adapter echoes
  the whole log when ``verbose``).

Each yields (or returns) the log text; none of them interprets it.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import select
import subprocess
import sys
import tempfile
import threading


class _Fd1Writer(io.TextIOBase):
    """``sys.stdout`` stand-in that writes straight to file descriptor 1."""

    def write(self, s: str) -> int:
        os.write(1, s.encode())
        return len(s)

    def writable(self) -> bool:
        return True


@contextlib.contextmanager
def tee_fd1(echo: bool):
    """Capture file descriptor 1 (where a C/C++ solver prints) and Python's
    ``sys.stdout`` into one buffer, echoing it live to the caller's
    ``sys.stdout`` when ``echo`` (so it also reaches a notebook or pytest's
    capture). A reader thread drains a pipe and calls ``fflush(NULL)`` twice a
    second so that the iterations appear while the solver runs (C stdio fully
    buffers a pipe). Yields a :class:`io.StringIO` that holds the log after the block."""
    sys.stdout.flush()
    caller_stdout = sys.stdout
    try:
        libc = ctypes.CDLL(None)
        cflush = lambda: libc.fflush(None)
    except OSError:  # pragma: no cover - non-glibc platforms
        cflush = lambda: None
    saved = os.dup(1)
    r, w = os.pipe()
    os.dup2(w, 1)
    os.close(w)
    buf = io.BytesIO()
    done = threading.Event()

    def reader():
        while True:
            ready, _, _ = select.select([r], [], [], 0.5)
            if ready:
                chunk = os.read(r, 65536)
                if not chunk:
                    break
                buf.write(chunk)
                if echo:
                    caller_stdout.write(chunk.decode(errors="replace"))
                    caller_stdout.flush()
            elif done.is_set():
                break
            else:
                cflush()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(_Fd1Writer()):
            yield out
    finally:
        cflush()
        os.dup2(saved, 1)  # closes the pipe's last write end: the reader sees EOF
        done.set()
        th.join(timeout=10)
        os.close(r)
        os.close(saved)
        out.write(buf.getvalue().decode(errors="replace"))


@contextlib.contextmanager
def capture_fd1():
    """Capture what the solver prints: on file descriptor 1 and through ``sys.stdout``.

    Clarabel writes through Python's ``sys.stdout`` when it is replaced (Jupyter,
    pytest capture) and to descriptor 1 otherwise; both are collected into the log
    (the yielded :class:`io.StringIO`, filled when the block ends). Nothing is echoed.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    py = io.StringIO()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(py):
                yield buf
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            buf.write(tmp.read().decode(errors="replace"))
            buf.write(py.getvalue())


def _die_with_parent() -> None:
    """In the solver child (Linux): SIGKILL it when sosvv's process dies, so a
    killed or out-of-memory sosvv leaves no solver running."""
    try:
        import signal

        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def run_binary(cmd: list, cwd, verbose: bool, env_extra: dict | None = None):
    """Run a solver binary; stream its output (echoed live when ``verbose``).

    Returns (exit code, log text, child CPU seconds, child peak RSS MB), the last
    two from the child's own rusage (``os.wait4``). An interrupt (Ctrl-C, a timeout in
    the caller) kills the child before it propagates."""
    env = dict(os.environ)
    env.update(env_extra or {})
    sys.stdout.flush()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, env=env, preexec_fn=_die_with_parent)
    chunks = []
    try:
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode(errors="replace")
            chunks.append(line)
            if verbose:
                sys.stdout.write(line)
                sys.stdout.flush()
    except BaseException:  # interrupted (Ctrl-C, a timeout in the caller): do not leave it running
        proc.kill()
        raise
    finally:
        proc.stdout.close()
        _, status, ru = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    return (proc.returncode, "".join(chunks), ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0)


__all__ = ["run_binary", "tee_fd1", "capture_fd1"]
