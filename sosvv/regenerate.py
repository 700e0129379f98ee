"""Rebuild the committed certificates from their problem sources (``sosvv regenerate``).

The manifest ``certificates/sources.toml`` lists every committed certificate::

    [[certificate]]
    output = "valid/cubic1d-d3.json"    # relative to the manifest's folder
    source = "examples/cubic1d.toml"    # a problem file, or "f16:CASE:CONTROLLER[:anchored]"
    order = 3
    solver = "clarabel"
    small = true                        # cheap enough to re-solve in CI

``certificates/lock.json`` pins the problem hash (``hashes.problem``) of every
committed file. ``regenerate`` re-solves into a temporary file beside the
committed one, verifies it with the independent checker, and only if it is
proved renames it into place and updates its pin, both under the lock file's
lock with SIGINT/SIGTERM held (a REJECTED re-solve leaves the committed file
and its pin untouched; an interruption leaves the old pair or the new pair); ``regenerate --check`` writes
nothing: for every entry it rebuilds the problem block from the source (with
the committed claim bound) and compares its hash with the pin, and re-solves
the small entries into a temporary folder and verifies them, and re-verifies
the committed files of the others with the checker (none is skipped silently).

The solves are tasks of :mod:`sosvv.executor` (``--executor local[:N]``,
``dask://HOST:PORT``, ...): a worker writes each certificate atomically into a
staging folder beside the manifest (``.regenerate-*``, removed at the end), this
process verifies it and installs it with its pin as described above, as each
task finishes; ``--resume`` skips the entries already proved and pinned for
their source, so an interrupted batch goes on where it stopped.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from .atomic import signals_held, unlink_quietly
from .errors import OutputError, ProblemFileError
from .format import sha256_of

_ENTRY = {"output", "source", "order", "solver", "small", "settings", "margin", "seconds",
          "margin_settings", "kind", "unsafe", "horizon", "decay", "of"}  # of: the peak kind's observable


def _entries(manifest: Path) -> list[dict]:
    from .problemfile import _read_regular, current_limits

    try:
        raw = _read_regular(manifest, current_limits().max_file_bytes)  # regular files only
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProblemFileError(f"{manifest}: not valid UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{manifest}: not valid TOML: {exc}") from None
    out = []
    for i, e in enumerate(data.get("certificate", [])):
        extra = set(e) - _ENTRY
        if extra:
            raise ProblemFileError(f"{manifest}: certificate[{i}]: unknown key(s) {sorted(extra)}")
        for k in ("output", "source", "order"):
            if k not in e:
                raise ProblemFileError(f"{manifest}: certificate[{i}]: '{k}' is required")
        dest = e["output"]
        if (not isinstance(dest, str) or not dest.endswith(".json") or Path(dest).is_absolute()
                or ".." in Path(dest).parts or "\\" in dest):
            raise ProblemFileError(f"{manifest}: certificate[{i}]: output must be a relative "
                                   f"path to a .json file inside the manifest's folder, "
                                   f"got {dest!r}")
        from .kinds import KINDS

        if not isinstance(e.get("unsafe", False), bool):
            raise ProblemFileError(f"{manifest}: certificate[{i}]: unsafe must be true or false "
                                   f"(true: the barrier's unsafe-set form, with the source's [XU])")
        if e.get("kind", "bound") not in KINDS:
            raise ProblemFileError(f"{manifest}: certificate[{i}]: kind must be one of "
                                   f"{tuple(KINDS)}")
        if "margin_settings" in e and (not isinstance(e["margin_settings"], dict)
                                       or e.get("kind", "bound") != "bound"):
            raise ProblemFileError(f"{manifest}: certificate[{i}]: margin_settings (a table of "
                                   "solver settings for the back-off re-solves, over 'settings') "
                                   "is for kind = \"bound\" only, e.g. margin_settings = "
                                   "{ objtol = 1e-12 }")
        if ("of" in e) != (e.get("kind") == "peak") or not isinstance(e.get("of", ""), str):
            raise ProblemFileError(f"{manifest}: certificate[{i}]: 'of' (a string: the "
                                   "observable) is required for kind = \"peak\" and only there")
        out.append(e)
    return out


def load_source(source: str, root: Path):
    """The Problem of a manifest source: a TOML path (its unsafe set, if any, is
    ``Problem.XU``), ``f16:CASE:CONTROLLER[:VARIANT...]`` or ``f16-interval:LO:HI``."""
    if source.startswith("f16-interval:"):
        from .f16 import data
        from .f16.interval import effectiveness_interval_case

        try:
            _, lo, hi = source.split(":")
            lo, hi = float(lo), float(hi)
        except ValueError:
            raise ProblemFileError(f"bad source {source!r}: use f16-interval:LO:HI") from None
        name = f"f16-case1-lqr-Lambda{lo:g}-{hi:g}"
        if data.has_data(name):  # committed exact data: the same problem on every machine
            return data.load(name).problem
        return effectiveness_interval_case((lo, hi))[0]
    if source.startswith("f16:"):
        from .errors import ModelError
        from .f16.cases import Variant, build_case

        try:
            case, controller, variant = Variant.from_source(source)
        except ModelError as exc:
            raise ProblemFileError(f"bad source {source!r}: {exc}") from None
        from .f16 import data

        name = variant.name(case, controller)
        known = data.VARIANTS.get(name)
        if (data.has_data(name) and known[:2] == (case, controller)
                and Variant.from_tokens(known[2]) == variant):
            return data.load(name).problem  # the committed exact model
        return build_case(case, controller, **variant.kwargs()).problem
    from .problemfile import load_problem

    return load_problem(root / source)[0]


def _lock_path(manifest: Path) -> Path:
    return manifest.parent / "lock.json"


def _read_lock(manifest: Path) -> dict:
    p = _lock_path(manifest)
    if not p.exists():
        return {}
    return json.loads(p.read_text(encoding="utf-8")).get("certificates", {})


def _lock_text(pins: dict) -> str:
    return json.dumps({"certificates": dict(sorted(pins.items()))}, indent=1) + "\n"


@contextlib.contextmanager
def _lock_guard(manifest: Path):
    """The exclusive file lock that serialises every read-modify-write of the
    lock file (``lock.json.lock`` beside it)."""
    import fcntl

    p = _lock_path(manifest)
    with open(p.with_name(p.name + ".lock"), "a") as guard:
        fcntl.flock(guard, fcntl.LOCK_EX)
        yield


def _write_pin(manifest: Path, rel: str, pin: str) -> None:
    """Set one pin: read-modify-write of the lock file under an exclusive lock,
    replaced atomically, so that two regenerate runs at once cannot undo each
    other's pins (a run used to write back the whole lock it had read at start)."""
    from .atomic import write_text_atomic

    with _lock_guard(manifest):
        pins = _read_lock(manifest)
        pins[rel] = pin
        with signals_held():
            write_text_atomic(_lock_path(manifest), _lock_text(pins))


def _install(manifest: Path, candidate: Path, out: Path, rel: str, pin: str) -> None:
    """Replace the certificate ``out`` by the proved ``candidate`` (a temporary
    file in the same folder) and set its pin, as one transaction: the new lock
    file is written to its own temporary file first, then both renames happen
    under the lock file's lock with SIGINT/SIGTERM held, so an interruption
    leaves either the old certificate and old pin or the new ones."""
    from .atomic import replace_into, temp_path_for

    lock = _lock_path(manifest)
    with _lock_guard(manifest):
        pins = _read_lock(manifest)
        pins[rel] = pin
        lock_tmp = temp_path_for(lock)
        backup = None
        try:
            with open(lock_tmp, "w", encoding="utf-8") as fh:
                fh.write(_lock_text(pins))
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(lock_tmp, 0o644)
            if out.exists():  # a second name for the old file, to roll back to
                backup = temp_path_for(out)
                os.unlink(backup)
                try:
                    os.link(out, backup)
                except OSError:  # no hard links here: a copy will do
                    import shutil

                    shutil.copy2(out, backup)
            with signals_held():
                replace_into(candidate, out)
                try:
                    replace_into(lock_tmp, lock)
                except BaseException as exc:
                    if backup is not None:  # the pin could not be set: old file back
                        os.replace(backup, out)
                        backup = None
                    else:
                        _unlink_quietly(out)
                    if isinstance(exc, OSError):
                        raise OutputError(f"{lock}: cannot write the lock file "
                                          f"({exc.strerror or exc}); {out} is left as it was") from None
                    raise
                lock_tmp = None
        finally:
            if lock_tmp is not None:
                _unlink_quietly(lock_tmp)
            if backup is not None:
                _unlink_quietly(backup)


_unlink_quietly = unlink_quietly


def _kind_and_options(entry):
    """The entry's kind (from :data:`sosvv.kinds.KINDS`) and how to solve it
    (``unsafe = true``: the unsafe-set form, with the source's own XU)."""
    from .bound import DEFAULT_BACKOFFS
    from .kinds import KINDS, KindOptions

    return KINDS[entry.get("kind", "bound")], KindOptions(
        solver=entry.get("solver", "clarabel"), settings=entry.get("settings"),
        backoffs=entry.get("margin", DEFAULT_BACKOFFS),
        margin_settings=entry.get("margin_settings"),
        unsafe=bool(entry.get("unsafe", False)), horizon=entry.get("horizon", "finite"),
        decay=float(entry.get("decay", 1.0)),
        extra={"of": entry["of"]} if "of" in entry else {})


def _problem_hash_from_source(entry, problem, committed: dict) -> str:
    kind, options = _kind_and_options(entry)
    return sha256_of(kind.problem_block(problem, options, committed))


def _solve_entry(entry, problem, out: Path, command: str):
    kind, options = _kind_and_options(entry)
    result = kind.solve(problem, int(entry["order"]), options)
    kind.write(problem, result, out, command)
    return result


def _solve_task(entry, problem, out, command) -> dict:
    """The task a worker runs: one entry's solve into ``out``; a JSON-able summary."""
    r = _solve_entry(entry, problem, Path(out), command)
    return {"what": _kind_and_options(entry)[0].describe(r)}


def _committed_is_current(e, problem, out: Path, pin) -> bool:
    """The committed file is there, pinned, and its problem hash is the one
    the source gives now (what ``--check`` compares)."""
    if pin is None or not out.is_file():
        return False
    try:
        committed = json.loads(out.read_text(encoding="utf-8"))
        return (committed["hashes"]["problem"] == pin
                and _problem_hash_from_source(e, problem, committed) == pin)
    except (OSError, ValueError, KeyError, TypeError):
        return False


def regenerate(manifest="certificates/sources.toml", *, only=None, max_seconds=None,
               check_only=False, quiet=False, executor=None, task_memory=None, resume=False,
               retries=1, runner=None, report=None) -> int:
    """Rebuild (or, with ``check_only``, check) the manifest's certificates.

    The solves are tasks on ``executor`` (:func:`sosvv.executor.parse_executor`;
    default ``inline``: in this process, one after another; the command line's
    default is ``local``, a process pool); this process verifies every
    certificate with the checker and installs the proved ones with their pins
    as they arrive. ``resume``: entries whose committed certificate is pinned
    with the problem hash the source gives now and proved by the checker are
    skipped (and said to be). ``check_only``: small entries are re-solved,
    the others re-verified; an entry over ``max_seconds`` is re-verified
    instead of re-solved. ``task_memory``: bytes (or ``8G``) per solve.
    ``report``: a list to append one dict per task to (its record, ``proved``: whether
    the checker proved it, and the seconds this process spent verifying), for benchmarks.
    """
    import shutil

    from .checker import verify_file
    from .executor import Batch, Pool, Task, check_spec, parse_executor, parse_size, run_task

    manifest = Path(manifest)
    root = Path.cwd()
    spec = parse_executor(executor or "inline")
    if isinstance(task_memory, str):
        task_memory = parse_size(task_memory)
    check_spec(spec, task_memory)
    entries = _entries(manifest)
    if only:
        names = set(only)
        entries = [e for e in entries if e["output"] in names or Path(e["output"]).stem in names]
        if not entries:
            raise ProblemFileError(f"{manifest}: no entry named {sorted(names)}")
    pins = _read_lock(manifest)
    failures = 0
    counts = {"re-solved": 0, "re-verified": 0, "skipped": 0}
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))

    def err(s):
        print(s, file=sys.stderr, flush=True)

    heads = {e["output"]: f"[{k}/{len(entries)}] {e['output']}" for k, e in enumerate(entries, 1)}
    # submitted longest recorded solve first (a stable sort: ties keep the manifest's order), so
    # that the longest solve does not start last and set the batch's wall time alone
    entries = sorted(entries, key=lambda e: -float(e.get("seconds", 0) or 0))
    reverify = []
    staging = _staging_folder(manifest, check_only, spec)
    batch = None
    try:
        with contextlib.ExitStack() as stack:  # the pool closes before staging is removed
            stack.enter_context(_sigterm_interrupts())
            for e in entries:  # each task is submitted as soon as its source is built
                rel = e["output"]
                out, head = manifest.parent / rel, heads[rel]
                over = max_seconds is not None and float(e.get("seconds", 0)) > max_seconds
                if over and not check_only:
                    say(f"{head}: skipped (recorded {e.get('seconds')} s > {max_seconds} s)")
                    counts["skipped"] += 1
                    continue
                problem = load_source(e["source"], root)
                command = f"sosvv regenerate --only {Path(rel).stem}"
                if check_only:
                    if not out.exists():
                        err(f"{head}: committed file is missing")
                        failures += 1
                        continue
                    committed = json.loads(out.read_text(encoding="utf-8"))
                    h = _problem_hash_from_source(e, problem, committed)
                    pin = pins.get(rel)
                    if h != pin or committed["hashes"]["problem"] != pin:
                        err(f"{head}: problem hash from source {h} does not match pin {pin} "
                            f"(file has {committed['hashes']['problem']})")
                        failures += 1
                        continue
                    if not e.get("small") or over:
                        reverify.append((e, over))
                        continue
                elif resume and _committed_is_current(e, problem, out, pins.get(rel)):
                    rep = verify_file(out, levels=("A", "B"))
                    if rep.category == "proved":
                        say(f"{head}: already proved and pinned with this source's problem "
                            "hash: skipped (--resume)")
                        counts["skipped"] += 1
                        continue
                    say(f"{head}: committed file is pinned but {rep.category}: solving it again")
                if batch is None:  # the first task: start the workers
                    pool = stack.enter_context(Pool(spec, task_memory=task_memory,
                                                    tasks=len(entries), retries=retries))
                    batch = Batch(pool, runner=runner or run_task, progress=not quiet)
                if not check_only:
                    say(f"{head}: solving {e['source']} at order {e['order']} with "
                        f"{e.get('solver', 'clarabel')}")
                staged = staging / rel.replace("/", "__")
                batch.submit(Task(rel, _solve_task, (e, problem, str(staged), command),
                                  out=str(staged), memory_limit=task_memory,
                                  isolate=spec.kind != "inline", cost=_cost(e)))
            for _ in range(counts["skipped"] if batch is not None else 0):
                batch.skip()
            for e, over in reverify:  # while the workers solve: the expensive ones, here
                head = heads[e["output"]]
                t0 = time.perf_counter()
                rep = verify_file(manifest.parent / e["output"], levels=("A", "B"))
                why = (f"recorded {e.get('seconds')} s > {max_seconds} s" if over
                       else "not small")
                say(f"{head}: pin ok; committed certificate re-verified ({why}, not re-solved) "
                    f"in {time.perf_counter() - t0:.1f} s: {rep.category}")
                counts["re-verified"] += 1
                if rep.category != "proved":
                    err(f"{head}: committed certificate {rep.category}: {rep.message}")
                    failures += 1
            for t, rec in (batch.results() if batch is not None else ()):
                v0 = time.perf_counter()
                failed = _finish(manifest, t, rec, heads[t.key], check_only, say, err,
                                 verify_file)
                failures += failed
                counts["re-solved"] += rec.status != "failed"
                if report is not None:
                    report.append({**rec.to_dict(), "proved": not failed,
                                   "verify_seconds": time.perf_counter() - v0})
            return _summary(say, failures, counts)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises KeyboardInterrupt here (main thread), so that the workers
    are stopped and the staging folder removed as after Ctrl-C."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _staging_folder(manifest: Path, check_only: bool, spec) -> Path:
    """Where the workers write: beside the manifest (same filesystem as the
    committed files, so that installing is a rename; seen by remote Dask
    workers), or, for ``--check`` on this machine, the system's temporary
    folder (a read-only checkout can be checked)."""
    where = None if check_only and spec.kind != "dask" else manifest.parent
    try:
        return Path(tempfile.mkdtemp(prefix=".regenerate-", dir=where))
    except OSError as exc:
        raise OutputError(f"{where or tempfile.gettempdir()}: cannot create the staging folder "
                          f"for the new certificates ({exc.strerror or exc})") from None


def _cost(e) -> float | None:
    try:
        return float(e["seconds"]) if "seconds" in e else None
    except (TypeError, ValueError):
        return None


def _finish(manifest, task, rec, head, check_only, say, err, verify_file) -> int:
    """Verify one task's certificate here and, if proved (and not --check),
    install it with its pin. Returns 1 for a failure, else 0."""
    rel = task.key
    if rec.status == "failed":
        err(f"{head}: {rec.error}" + ("" if check_only else
                                      "; the committed file and its pin are left unchanged"))
        return 1
    if rec.status != "written":
        err(f"{head}: the solve wrote no certificate"
            + ("" if check_only else "; the committed file and its pin are left unchanged"))
        return 1
    staged, out = Path(rec.path), manifest.parent / rel
    try:
        rep = verify_file(staged, levels=("A", "B"))
        mem = f", {rec.peak_mb:.0f} MB" if rec.peak_mb is not None else ""
        if check_only:
            say(f"{head}: pin ok; re-solved in {rec.seconds:.1f} s{mem}: {rep.category}")
            if rep.category != "proved":
                err(f"{head}: re-solved certificate not proved: {rep.message}")
                return 1
            return 0
        if rep.category == "proved":
            doc = json.loads(staged.read_text(encoding="utf-8"))
            out.parent.mkdir(parents=True, exist_ok=True)  # the staging folder's filesystem
            _install(manifest, staged, out, rel, doc["hashes"]["problem"])
        say(f"{head}: {(rec.summary or {}).get('what', 'solved')}, {rep.category}"
            + (f" <= {rep.proved_bound_float:.6g}" if rep.proved_bound_float is not None else "")
            + f" ({rec.seconds:.1f} s{mem})"
            + "".join(f"; {c}" for c in rep.conclusions))
        if rep.category != "proved":
            err(f"{head}: re-solved certificate {rep.category}, so the committed file and its "
                f"pin are left unchanged: {rep.message}")
            return 1
        return 0
    finally:
        _unlink_quietly(staged)


def _summary(say, failures, counts) -> int:
    say(f"regenerate: {counts['re-solved']} re-solved, {counts['re-verified']} re-verified, "
        f"{counts['skipped']} skipped, {failures} failed")
    return 1 if failures else 0
