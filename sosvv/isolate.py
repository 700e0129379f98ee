"""Run a function in a forked child to measure its own peak memory and CPU time.

``run_isolated(fn, *args)`` forks, runs ``fn(*args)`` in the child, sends its
JSON-serialisable result back through a temporary file and returns
``(result, peak_rss_mb, cpu_seconds)`` read from ``os.wait4`` — the child's
own resource usage, not the parent's running maximum. Exceptions in the child
come back as :class:`~sosvv.errors.SolverError` with the child's message.
"""

from __future__ import annotations

import json
import os
import tempfile
import traceback

from .errors import SolverError


def run_isolated(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child: (result, the child's peak RSS in
    MB, its CPU seconds); the result must be JSON-able."""
    if not hasattr(os, "fork"):  # pragma: no cover - not on Linux
        return fn(*args, **kwargs), float("nan"), float("nan")
    fd, path = tempfile.mkstemp(suffix=".json")
    os.close(fd)
    pid = os.fork()
    if pid == 0:  # child
        code = 0
        try:
            out = {"ok": fn(*args, **kwargs)}
        except BaseException as exc:  # report everything to the parent
            out = {"error": f"{type(exc).__name__}: {exc}", "trace": traceback.format_exc()}
            code = 1
        try:
            with open(path, "w") as fh:
                json.dump(out, fh)
        finally:
            os._exit(code)
    _, status, ru = os.wait4(pid, 0)
    try:
        with open(path) as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        data = {"error": f"child exited with status {status} and no result (killed? out of memory?)"}
    finally:
        os.unlink(path)
    if "error" in data:
        if os.environ.get("SOSVV_DEBUG") and "trace" in data:
            print(data["trace"])
        raise SolverError(data["error"])
    return data["ok"], ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime
