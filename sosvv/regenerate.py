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
the small entries into a temporary folder and verifies them.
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

from .atomic import signals_held
from .errors import OutputError, ProblemFileError
from .format import sha256_of

_ENTRY = {"output", "source", "order", "solver", "small", "settings", "margin", "seconds",
          "kind", "unsafe", "horizon", "decay"}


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

        if e.get("kind", "bound") not in KINDS:
            raise ProblemFileError(f"{manifest}: certificate[{i}]: kind must be one of "
                                   f"{tuple(KINDS)}")
        out.append(e)
    return out


def load_source(source: str, root: Path):
    """(Problem, XU or None) from a manifest source: a TOML path,
    ``f16:CASE:CONTROLLER[:VARIANT...]`` or ``f16-interval:LO:HI``."""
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
            return data.load(name).problem, None
        return effectiveness_interval_case((lo, hi))[0], None
    if source.startswith("f16:"):
        from .errors import ModelError
        from .f16.cases import Variant, build_case

        parts = source.split(":")
        if len(parts) < 3 or parts[1] not in ("1", "2", "3"):
            raise ProblemFileError(f"bad source {source!r}: use f16:CASE:CONTROLLER[:VARIANT...] "
                                   "(variants: anchored, sideslip-deg, eint=N)")
        try:
            variant = Variant.from_tokens(parts[3:])
        except ModelError as exc:
            raise ProblemFileError(f"bad source {source!r}: {exc}") from None
        from .f16 import data

        case, controller = int(parts[1]), parts[2]
        name = variant.name(case, controller)
        known = data.VARIANTS.get(name)
        if (data.has_data(name) and known[:2] == (case, controller)
                and Variant.from_tokens(known[2]) == variant):
            return data.load(name).problem, None  # the committed exact model
        return build_case(case, controller, **variant.kwargs()).problem, None
    from .problemfile import load_problem

    p, relax = load_problem(root / source)
    return p, relax.get("XU")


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


def _unlink_quietly(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _kind_and_options(entry, XU):
    """The entry's kind (from :data:`sosvv.kinds.KINDS`) and how to solve it."""
    from .bound import DEFAULT_BACKOFFS
    from .kinds import KINDS, KindOptions

    return KINDS[entry.get("kind", "bound")], KindOptions(
        solver=entry.get("solver", "clarabel"), settings=entry.get("settings"),
        margin=entry.get("margin", DEFAULT_BACKOFFS),
        unsafe=XU if entry.get("unsafe") else None, horizon=entry.get("horizon", "finite"),
        decay=float(entry.get("decay", 1.0)))


def _problem_hash_from_source(entry, problem, XU, committed: dict) -> str:
    kind, options = _kind_and_options(entry, XU)
    return sha256_of(kind.problem_block(problem, options, committed))


def _solve_entry(entry, problem, XU, out: Path, command: str):
    kind, options = _kind_and_options(entry, XU)
    result = kind.solve(problem, int(entry["order"]), options)
    kind.write(problem, result, out, command)
    return result


def regenerate(manifest="certificates/sources.toml", *, only=None, max_seconds=None,
               check_only=False, quiet=False) -> int:
    """Re-solve, verify and install every manifest entry (or with ``check_only``,
    compare the pins and re-solve the small ones); 1 if any failed, else 0."""
    from .checker import verify_file

    manifest = Path(manifest)
    root = Path.cwd()
    entries = _entries(manifest)
    if only:
        names = set(only)
        entries = [e for e in entries if e["output"] in names or Path(e["output"]).stem in names]
        if not entries:
            raise ProblemFileError(f"{manifest}: no entry named {sorted(names)}")
    pins = _read_lock(manifest)
    failures = 0
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))
    for k, e in enumerate(entries, 1):
        rel = e["output"]
        out = manifest.parent / rel
        head = f"[{k}/{len(entries)}] {rel}"
        if max_seconds is not None and float(e.get("seconds", 0)) > max_seconds:
            say(f"{head}: skipped (recorded {e.get('seconds')} s > {max_seconds} s)")
            continue
        problem, XU = load_source(e["source"], root)
        command = f"sosvv regenerate --only {Path(rel).stem}"
        if check_only:
            if not out.exists():
                print(f"{head}: committed file is missing", file=sys.stderr)
                failures += 1
                continue
            committed = json.loads(out.read_text(encoding="utf-8"))
            h = _problem_hash_from_source(e, problem, XU, committed)
            pin = pins.get(rel)
            if h != pin or committed["hashes"]["problem"] != pin:
                print(f"{head}: problem hash from source {h} does not match pin {pin} "
                      f"(file has {committed['hashes']['problem']})", file=sys.stderr)
                failures += 1
                continue
            if e.get("small"):
                with tempfile.TemporaryDirectory() as td:
                    tmp = Path(td) / Path(rel).name
                    t0 = time.perf_counter()
                    _solve_entry(e, problem, XU, tmp, command)
                    rep = verify_file(tmp, levels=("A", "B"))
                    say(f"{head}: pin ok; re-solved in {time.perf_counter() - t0:.1f} s: {rep.category}")
                    if not rep.proved:
                        print(f"{head}: re-solved certificate not proved: {rep.message}", file=sys.stderr)
                        failures += 1
            else:
                say(f"{head}: pin ok")
            continue
        t0 = time.perf_counter()
        say(f"{head}: solving {e['source']} at order {e['order']} with {e.get('solver', 'clarabel')}")
        # The new certificate goes to a temporary file beside the committed one;
        # it replaces the committed file (and its pin) only once it is proved.
        from .atomic import temp_path_for

        out.parent.mkdir(parents=True, exist_ok=True)
        candidate = temp_path_for(out)
        try:
            r = _solve_entry(e, problem, XU, candidate, command)
            rep = verify_file(candidate, levels=("A", "B"))
            if rep.proved:
                doc = json.loads(candidate.read_text(encoding="utf-8"))
                pins[rel] = doc["hashes"]["problem"]
                _install(manifest, candidate, out, rel, pins[rel])
                candidate = None
        finally:
            if candidate is not None:
                _unlink_quietly(candidate)
        say(f"{head}: {_kind_and_options(e, XU)[0].describe(r)}, {rep.category}"
            + (f" <= {rep.proved_bound_float:.6g}" if rep.proved_bound_float is not None else "")
            + f" ({time.perf_counter() - t0:.1f} s)"
            + "".join(f"; {c}" for c in rep.conclusions))
        if not rep.proved:
            print(f"{head}: re-solved certificate {rep.category}, so the committed file and its "
                  f"pin are left unchanged: {rep.message}", file=sys.stderr)
            failures += 1
    return 1 if failures else 0
