"""Task runners and tasks for tests/test_executor.py that workers import (kept
light: a fresh pool worker or Dask worker imports this module to run them)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from sosvv.executor import run_task


def kill_worker_once(marker: str, victim: str, task):
    """A task runner that kills its own worker process the first time it meets
    ``victim`` (a marker file says it did), then runs the task normally."""
    if task.key == victim and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def always_kill(victim: str, task):
    """A task runner whose worker dies every time it meets ``victim``."""
    if task.key == victim:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def hog(out: str, nbytes: int) -> dict:
    """A task that needs ``nbytes`` of memory (and would then write ``out``)."""
    import numpy as np

    block = np.ones(nbytes // 8)
    Path(out).write_text(str(block.sum()))
    return {}


def touch(out: str) -> dict:
    """A task that writes ``out`` (and nothing else)."""
    Path(out).write_text("done")
    return {}
