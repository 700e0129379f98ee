"""Run a function in a forked child to measure its own peak memory and CPU time.

``run_isolated(fn, *args)`` forks, runs ``fn(*args)`` in the child, sends its
JSON-serialisable result back through a temporary file and returns
``(result, peak_rss_mb, cpu_seconds)`` read from ``os.wait4`` — the child's
own resource usage, not the parent's running maximum. Exceptions in the child
come back as :class:`~sosvv.errors.SolverError` with the child's message.

``run_in_child(fn, args, kwargs, memory_limit=N)`` is the same with the child's
address space limited to ``N`` bytes (``RLIMIT_AS``): a solve that needs more
fails alone, as a :class:`MemoryLimitError` naming the limit. The child also
asks the kernel to kill it when its parent dies (``PR_SET_PDEATHSIG``), so a
killed batch worker leaves no orphaned solve behind.
"""

from __future__ import annotations

import json
import os
import tempfile
import traceback

from .errors import SolverError


class MemoryLimitError(SolverError):
    """A solve in a child with an address-space limit ran out of memory."""


def run_isolated(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child: (result, the child's peak RSS in
    MB, its CPU seconds); the result must be JSON-able."""
    return run_in_child(fn, args, kwargs)


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this (child) process when its parent dies."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def run_in_child(fn, args=(), kwargs=None, *, memory_limit: int | None = None):
    """``run_isolated`` with an optional ``RLIMIT_AS`` of ``memory_limit`` bytes."""
    kwargs = kwargs or {}
    if not hasattr(os, "fork"):  # pragma: no cover - not on Linux
        return fn(*args, **kwargs), float("nan"), float("nan")
    fd, path = tempfile.mkstemp(suffix=".json")
    os.close(fd)
    pid = os.fork()
    if pid == 0:  # child
        code = 0
        try:
            _die_with_parent()
            if memory_limit is not None:
                import resource

                resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))
            out = {"ok": fn(*args, **kwargs)}
        except MemoryError:
            out = {"error": "MemoryError", "memory": True}
            code = 1
        except BaseException as exc:  # report everything to the parent
            out = {"error": f"{type(exc).__name__}: {exc}", "trace": traceback.format_exc(),
                   "memory": _out_of_memory(exc)}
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
        data = {"error": f"child exited with status {status} and no result (killed? out of memory?)",
                "memory": memory_limit is not None}
    finally:
        os.unlink(path)
    if "error" in data:
        if os.environ.get("SOSVV_DEBUG") and "trace" in data:
            print(data["trace"])
        if memory_limit is not None and data.get("memory"):
            raise MemoryLimitError(f"the solve ran out of memory under the per-task limit of "
                                   f"{format_bytes(memory_limit)} ({data['error']}); "
                                   "raise --task-memory or use a machine with more memory")
        raise SolverError(data["error"])
    return data["ok"], ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime


def _out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` (or what caused it) is a failed allocation: a MemoryError,
    ENOMEM, or a shared library that could not be mapped (an import under RLIMIT_AS)."""
    import errno

    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, MemoryError) or getattr(exc, "errno", None) == errno.ENOMEM:
            return True
        text = str(exc).lower()
        if "cannot allocate memory" in text or "failed to map segment" in text:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def format_bytes(n: int) -> str:
    """``8G`` for 8 GiB, ``512M`` for 512 MiB (binary units, as ``--task-memory`` reads them)."""
    for unit, k in (("T", 40), ("G", 30), ("M", 20), ("K", 10)):
        if n >= 1 << k and n % (1 << k) == 0:
            return f"{n >> k}{unit}"
    for unit, k in (("G", 30), ("M", 20), ("K", 10)):
        if n >= 1 << k:
            return f"{n / (1 << k):.1f}{unit}"
    return f"{n}B"
