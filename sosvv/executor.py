"""Batches of independent solves over one ``concurrent.futures.Executor``.

``sosvv regenerate`` and ``sosvv reproduce`` turn their work into :class:`Task`
objects, one (problem, kind, order, solver settings) solve each, and run them
through :class:`Batch` on the executor named by ``--executor``:

``local[:N]`` (the command-line default)
    a local process pool of ``N`` workers; without ``N``,
    :func:`default_workers`: one per usable core, at most one per
    ``--task-memory`` (2 GiB if not given) of available memory, at most one
    per task. A worker that dies (killed, out of memory) breaks the pool;
    the tasks that had not finished are resubmitted once on a fresh pool.
``dask://HOST:PORT``
    a running Dask scheduler (``distributed.Client(addr).get_executor()``);
    a task whose worker dies is rescheduled by the scheduler on another
    worker (up to ``distributed.scheduler.allowed-failures`` times) and a
    task that raises is retried ``retries`` times. The workers must see the
    manifest's folder (or ``--certificate-dir``) at the same path (a shared
    filesystem): they write the certificate files there.
``dask-local[:N]``
    a ``distributed.LocalCluster`` of ``N`` single-threaded worker processes.
``inline``
    in this process, one task after another (no pool; for debugging).

Each task runs :func:`run_task` on a worker: the solve runs in a forked child
(:func:`sosvv.isolate.run_in_child`, so its peak memory is its own and, with
``--task-memory``, its address space is limited: a solve that needs more fails
alone with a message naming the task and the limit), writes its certificate
atomically (temporary name, then rename) and returns a small
:class:`TaskRecord` (path, hashes, status, seconds, peak MB). The parent
verifies every certificate itself with the independent checker; nothing here
decides what is proved.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .atomic import unlink_quietly
from .errors import SosvvError, UsageError

DEFAULT_TASK_MEMORY = 2 << 30  # what the default pool size assumes one solve needs
DASK_PORT = 8786


# ------------------------------------------------------------------ specs
@dataclass(frozen=True)
class ExecutorSpec:
    """A parsed ``--executor`` value: its kind (inline, local, dask, dask-local), worker count and address."""
    kind: str  # "local", "dask", "dask-local", "inline"
    workers: int | None = None  # None: the default rule (local, dask-local)
    address: str | None = None  # dask: tcp://HOST:PORT

    def __str__(self) -> str:
        if self.kind == "dask":
            return self.address
        return self.kind + (f":{self.workers}" if self.workers else "")


def parse_executor(text: str | None) -> ExecutorSpec:
    """``local``, ``local:N``, ``dask://HOST:PORT``, ``tcp://HOST:PORT``,
    ``dask-local[:N]`` or ``inline``; a :class:`UsageError` otherwise."""
    text = (text or "local").strip()
    m = re.fullmatch(r"(local|dask-local)(?::(\d+))?", text)
    if m:
        n = int(m.group(2)) if m.group(2) else None
        if n is not None and n < 1:
            raise UsageError(f"--executor {text}: the number of workers must be at least 1")
        return ExecutorSpec(m.group(1), n)
    if text == "inline":
        return ExecutorSpec("inline", 1)
    m = re.fullmatch(r"(?:dask|tcp)://([^:/\s]+)(?::(\d+))?/?", text)
    if m:
        return ExecutorSpec("dask", None, f"tcp://{m.group(1)}:{m.group(2) or DASK_PORT}")
    raise UsageError(f"--executor {text!r}: use local, local:N, dask://HOST:PORT, dask-local[:N] "
                     "or inline")


_SIZE = re.compile(r"(\d+(?:\.\d+)?)\s*([kmgt]?)(i?b?)", re.IGNORECASE)


def parse_size(text: str) -> int:
    """Bytes from ``8G``, ``8GiB``, ``512M``, ``8GB`` or ``1000000``: a bare
    letter or ``iB`` is binary (``8G`` = 8 GiB, as ``ulimit``), ``KB``/``MB``/
    ``GB``/``TB`` decimal (as ``dask worker --memory-limit``)."""
    m = _SIZE.fullmatch(str(text).strip())
    if not m:
        raise UsageError(f"--task-memory {text!r}: use a size such as 8G, 512M or 8GB")
    num, unit, suf = float(m.group(1)), m.group(2).lower(), m.group(3).lower()
    power = "kmgt".index(unit) + 1 if unit else 0
    base = 1000 if suf == "b" and unit else 1024
    n = int(num * base**power)
    if n < 1 << 20:
        raise UsageError(f"--task-memory {text!r}: at least 1M")
    return n


def check_spec(spec: ExecutorSpec, task_memory: int | None) -> None:
    """Usage errors of a spec with these options, before any work is done."""
    if spec.kind == "inline" and task_memory is not None:
        raise UsageError("--task-memory needs a process executor (local, dask): "
                         "--executor inline solves in this process")


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def available_memory() -> int | None:
    """Bytes of memory available to new work (MemAvailable), None when unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def default_workers(task_memory: int | None = None, tasks: int | None = None) -> int:
    """The default local pool size: the usable cores, at most one worker per
    ``task_memory`` (2 GiB if None) of available memory, at most ``tasks``;
    never below 1."""
    n = usable_cores()
    mem = available_memory()
    if mem is not None:
        n = min(n, max(1, mem // (task_memory or DEFAULT_TASK_MEMORY)))
    if tasks is not None:
        n = min(n, max(1, tasks))
    return max(1, n)


# ------------------------------------------------------------------ tasks
@dataclass
class Task:
    """One solve: ``fn(*args)`` (a module-level function, so that it pickles)
    writes ``out`` atomically (or nothing) and returns a JSON-able summary."""

    key: str  # what messages call it (a manifest entry, a table row)
    fn: Callable
    args: tuple
    out: str | None = None
    memory_limit: int | None = None
    isolate: bool = True  # in a forked child (peak memory, memory limit)
    cost: float | None = None  # the recorded seconds, for the estimate
    attempt: int = 0


@dataclass
class TaskRecord:
    """What a task sends back: small, JSON-able."""

    key: str
    status: str  # "written" (a file to verify), "no file", "failed"
    # error: why it failed, without the key (messages put the key in front)
    path: str | None = None
    sha256: str | None = None  # of the file's bytes (differs with provenance.created)
    problem_hash: str | None = None  # hashes.problem: what the lock file pins
    certificate_hash: str | None = None  # hashes.certificate: the certificate block
    seconds: float | None = None  # wall seconds on the worker
    cpu_seconds: float | None = None  # the solve's own CPU (the child's, from wait4)
    peak_mb: float | None = None  # the solve's own peak resident set
    base_mb: float | None = None  # the worker's resident set when the child was forked
    summary: dict | None = None  # what fn returned
    error: str | None = None
    host: str | None = None
    attempts: int = 1
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The record as a JSON-able dict."""
        return asdict(self)


def run_task(task: Task) -> TaskRecord:
    """Run one task (on a worker); never raises for a failed solve."""
    import platform

    from .isolate import MemoryLimitError, run_in_child

    _warm()
    t0 = time.perf_counter()
    rec = TaskRecord(task.key, "failed", path=task.out, host=platform.node(),
                     attempts=task.attempt + 1)
    try:
        if task.out is not None and not Path(task.out).parent.is_dir():
            raise SosvvError(f"{Path(task.out).parent} does not exist on {platform.node()}: the "
                             "workers must see the batch's folder at the same path (a shared "
                             "filesystem)")
        if task.isolate:
            rec.base_mb = current_rss_mb()
            summary, rec.peak_mb, rec.cpu_seconds = run_in_child(
                task.fn, task.args, memory_limit=task.memory_limit)
        else:
            c0 = time.process_time()
            summary = task.fn(*task.args)
            rec.cpu_seconds = time.process_time() - c0
            rec.peak_mb = (summary or {}).get("peak_mb") if isinstance(summary, dict) else None
        rec.summary = summary
        rec.status = "no file"
        if task.out is not None and Path(task.out).is_file():
            _hash_file(rec, Path(task.out))
            rec.status = "written"
    except MemoryLimitError as exc:
        rec.error = str(exc)
    except Exception as exc:  # noqa: BLE001 - one task's failure must not end the batch
        rec.error = f"{type(exc).__name__}: {exc}"
    rec.seconds = time.perf_counter() - t0
    return rec


# imported once per worker before the first fork: the children inherit them (no
# import under --task-memory's limit, no import time in every task)
_WARM = ("numpy", "scipy.sparse", "scipy.linalg", "clarabel", "sympy", "sosvv.bound",
         "sosvv.safety", "sosvv.certificate", "sosvv.checker", "sosvv.regenerate")


def _warm() -> None:
    import importlib

    for name in _WARM:
        try:
            importlib.import_module(name)
        except ImportError:
            pass


def _hash_file(rec: TaskRecord, path: Path) -> None:
    data = path.read_bytes()
    rec.sha256 = "sha256:" + hashlib.sha256(data).hexdigest()
    try:
        hashes = json.loads(data).get("hashes", {})
        rec.problem_hash, rec.certificate_hash = hashes.get("problem"), hashes.get("certificate")
    except (ValueError, AttributeError):
        pass


def current_rss_mb() -> float | None:
    """This process's resident set size in MB (from /proc), None when unknown."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


# ------------------------------------------------------------------ executors
class InlineExecutor(cf.Executor):
    """Runs each call at submit time, in this process (``--executor inline``)."""

    def submit(self, fn, /, *args, **kwargs):
        """Run or queue one task; returns its future."""
        f = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - KeyboardInterrupt etc. propagate
            f.set_exception(exc)
        return f


class Pool:
    """The executor behind a spec, with what :class:`Batch` needs to know
    about it: its number of workers and how to replace it when it breaks."""

    def __init__(self, spec: ExecutorSpec, *, task_memory: int | None = None,
                 tasks: int | None = None, retries: int = 1):
        self.spec, self.task_memory, self.retries = spec, task_memory, retries
        self.client = self.cluster = None
        check_spec(spec, task_memory)
        if spec.kind == "inline":
            self.workers = 1
        elif spec.kind == "local":
            self.workers = spec.workers or default_workers(task_memory, tasks)
        else:
            self._start_dask(tasks)
        self.executor = self._new_executor()

    def _start_dask(self, tasks) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise UsageError(f"--executor {self.spec}: needs Dask distributed "
                             "(pip install 'sosvv[dask]')") from None
        if self.spec.kind == "dask-local":
            n = self.spec.workers or default_workers(self.task_memory, tasks)
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        memory_limit=self.task_memory or "auto",
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.spec.address, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"--executor {self.spec}: cannot reach the Dask scheduler "
                                 f"({exc}); start one with `dask scheduler` and workers with "
                                 f"`dask worker {self.spec.address}`") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def _new_executor(self) -> cf.Executor:
        if self.spec.kind == "inline":
            return InlineExecutor()
        if self.spec.kind == "local":
            import multiprocessing
            import threading

            # fork is cheap and keeps this process's state; with other threads
            # running (a Dask client, say) forking them is unsafe: forkserver
            if threading.active_count() == 1:
                ctx = multiprocessing.get_context("fork")
            else:
                ctx = multiprocessing.get_context("forkserver")
                ctx.set_forkserver_preload(list(_WARM))  # once, in the server: cheap workers
            return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                          initializer=_worker_init)
        return self.client.get_executor(retries=self.retries, pure=False)

    def restart(self) -> None:
        """A fresh local pool after a worker died (the old one is broken)."""
        self._shutdown_executor(kill=True)
        self.executor = self._new_executor()

    def _shutdown_executor(self, kill: bool) -> None:
        ex = self.executor
        if isinstance(ex, cf.ProcessPoolExecutor):
            if kill:  # a worker still solving would go on burning a core
                for p in list(getattr(ex, "_processes", {}).values()):
                    try:
                        p.kill()
                    except (OSError, AttributeError):
                        pass
            ex.shutdown(wait=True, cancel_futures=True)
        elif ex is not None:
            ex.shutdown(wait=not kill)

    def close(self, kill: bool = False) -> None:
        """Shut the workers down (and the Dask client or cluster this pool opened)."""
        try:
            self._shutdown_executor(kill)
        finally:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_):
        self.close(kill=exc_type is not None)


class Batch:
    """Submit tasks, get their records in the order they finish, with
    progress lines (done / running / failed, elapsed, estimate) on stderr.

    Local pool: when a worker process dies the pool breaks and every
    unfinished future fails with it. The tasks that were executing (each
    leaves a claim file while it runs) are charged an attempt and rerun one
    at a time beside the others, so a task that kills its worker again fails
    alone after ``retries`` reruns; the ones that were only queued are
    resubmitted free.
    """

    def __init__(self, pool: Pool, *, runner: Callable = run_task, progress: bool = True,
                 stream=None, heartbeat: float = 30.0):
        import tempfile

        self.pool, self.runner = pool, runner
        self.stream = stream if stream is not None else sys.stderr
        self.progress, self.heartbeat = progress, heartbeat
        self.pending: dict[cf.Future, Task] = {}
        self.total = self.done = self.failed = self.skipped = 0
        self.t0 = time.perf_counter()
        self._measured: list[tuple[float | None, float]] = []  # (recorded, measured) seconds
        self._claims = (tempfile.mkdtemp(prefix="sosvv-batch-")
                        if pool.spec.kind == "local" else None)
        self._ids = 0
        self._suspects: list[Task] = []  # charged after a break: rerun one at a time
        self._suspect: Task | None = None

    def submit(self, task: Task) -> None:
        """Run or queue one task; returns its future."""
        self.total += 1
        self._submit(task)

    def _submit(self, task: Task) -> None:
        try:
            if self._claims is None:
                fut = self.pool.executor.submit(self.runner, task)
            else:
                self._ids += 1
                task._claim = os.path.join(self._claims, str(self._ids))
                fut = self.pool.executor.submit(_claimed, self.runner, task._claim, task)
        except cf.process.BrokenProcessPool as exc:  # it broke before results() looked
            fut = cf.Future()
            fut.set_exception(exc)
        except OSError as exc:
            if self._claims is None:
                raise
            # the local pool broke while this submit started a worker (its wake-up pipe was
            # already closed: "handle is closed"): the same as a broken pool, so results()
            # rebuilds it and runs the task again
            fut = cf.Future()
            fut.set_exception(cf.process.BrokenProcessPool(
                f"the local pool broke while a worker was starting ({exc})"))
        self.pending[fut] = task

    def skip(self) -> None:
        """Count a task that was not run (resumed, over --max-seconds)."""
        self.total += 1
        self.skipped += 1

    def results(self):
        """Yield ``(task, record)`` as tasks finish, until none is pending."""
        try:
            yield from self._results()
        finally:
            if self._claims is not None:
                import shutil

                shutil.rmtree(self._claims, ignore_errors=True)

    def _results(self):
        last = time.perf_counter()
        while self.pending:
            finished, _ = cf.wait(list(self.pending), timeout=self.heartbeat,
                                  return_when=cf.FIRST_COMPLETED)
            if not finished:
                self._say()
                last = time.perf_counter()
                continue
            broken = []
            for f in finished:
                task = self.pending.pop(f)
                try:
                    rec = f.result()
                except cf.process.BrokenProcessPool:
                    broken.append(task)
                    continue
                except Exception as exc:  # noqa: BLE001 - a dask worker died too often, ...
                    rec = TaskRecord(task.key, "failed", path=task.out, error=_describe(exc),
                                     attempts=task.attempt + 1)
                yield task, self._finished(task, rec)
            if broken:
                yield from self._recover(broken)
            if time.perf_counter() - last > 1.0 or not self.pending:
                self._say()
                last = time.perf_counter()

    def _recover(self, broken: list[Task]):
        """A local worker died: every unfinished future of the pool failed with it."""
        for f in list(self.pending):  # the rest of the broken pool's futures
            try:
                f.result()
            except cf.process.BrokenProcessPool:
                broken.append(self.pending.pop(f))
            except Exception:  # noqa: BLE001 - handled by results()
                pass
        self.pool.restart()
        if self._suspect in broken:
            self._suspect = None
        free, charged = [], []
        for task in broken:
            claim = getattr(task, "_claim", None)
            (charged if claim and os.path.exists(claim) else free).append(task)
            if claim:
                unlink_quietly(claim)
        for task in free:
            self._submit(task)
        for task in charged:
            if task in self._suspects:
                continue
            if task.attempt < self.pool.retries:
                task.attempt += 1
                self._note(f"{task.key}: a worker process died while it ran; resubmitted on a "
                           f"fresh pool (attempt {task.attempt + 1})")
                self._suspects.append(task)
            else:
                rec = TaskRecord(task.key, "failed", path=task.out, attempts=task.attempt + 1,
                                 error=f"the worker process running it died {task.attempt + 1} "
                                       "times (killed? out of memory? try --task-memory)")
                yield task, self._finished(task, rec)
        self._feed()

    def _feed(self) -> None:
        if self._suspect is None and self._suspects:
            self._suspect = self._suspects.pop(0)
            self._submit(self._suspect)

    def _finished(self, task: Task, rec: TaskRecord) -> TaskRecord:
        if task is self._suspect:
            self._suspect = None
            self._feed()
        if rec.status == "failed":
            self.failed += 1
        else:
            self.done += 1
            if rec.seconds is not None:
                self._measured.append((task.cost, rec.seconds))
        return rec

    def estimate(self) -> float | None:
        """Seconds left: the recorded costs of the unfinished tasks, scaled by
        measured / recorded of the finished ones, over the workers."""
        left = list(self.pending.values()) + self._suspects
        if not left:
            return 0.0
        pairs = [(r, m) for r, m in self._measured if r]
        ratio = (sum(m for _, m in pairs) / sum(r for r, _ in pairs)) if pairs else 1.0
        if all(t.cost for t in left):
            work = ratio * sum(t.cost for t in left)
        elif self._measured:
            work = len(left) * sum(m for _, m in self._measured) / len(self._measured)
        else:
            return None
        return work / max(1, min(self.pool.workers, len(left)))

    def status_line(self) -> str:
        """One progress line: done / failed / skipped, running, queued, elapsed, estimate."""
        running = min(self.pool.workers, len(self.pending))
        queued = len(self.pending) + len(self._suspects) - running
        est = self.estimate()
        return (f"batch: {self.done + self.failed + self.skipped}/{self.total} finished "
                f"({self.done} done, {self.failed} failed, {self.skipped} skipped), "
                f"{running} running, {queued} queued; "
                f"{time.perf_counter() - self.t0:.0f} s elapsed, "
                + ("estimate unknown" if est is None else f"about {est:.0f} s left")
                + f" [{self.pool.spec}, {self.pool.workers} worker"
                + ("s" if self.pool.workers != 1 else "") + "]")

    def _say(self) -> None:
        if self.progress:
            print(self.status_line(), file=self.stream, flush=True)

    def _note(self, text: str) -> None:
        print(text, file=self.stream, flush=True)


def _worker_init() -> None:
    """A local pool worker leaves Ctrl-C to the parent (which stops the pool) and
    dies quietly on SIGTERM (not the parent's handler, inherited by fork)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _claimed(runner: Callable, claim: str, task: Task):
    """Run ``runner(task)`` with a claim file present (a local pool's worker)."""
    with open(claim, "w") as fh:
        fh.write(str(os.getpid()))
    try:
        return runner(task)
    finally:
        unlink_quietly(claim)


def _describe(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("the Dask workers running it died too often (killed? out of memory? "
                "see distributed.scheduler.allowed-failures and --task-memory)")
    return f"{name}: {exc}"


__all__ = ["Batch", "ExecutorSpec", "Pool", "Task", "TaskRecord", "default_workers",
           "parse_executor", "parse_size", "run_task"]
