"""``sosvv verify FILE_OR_DIR... [--level A,B,C] [--json] [--lock LOCKFILE] [--allow-unpinned]
[--samples N] [--seed S] [--junit FILE]``

``--json`` prints one object ``{"exit_code": int, "reports": [Report.to_dict(), ...]}``.

Exit status: 0 if every file is proved, 1 if any is rejected / refuted / not
proved / off its lock-file pin / unpinned / not a certificate in a pinned
folder, 2 if any is malformed or unreadable, 3 if the checker itself failed
(``internal-error``: a bug, never a proof; the worst code wins).  Never a
traceback: anything unexpected is reported as an internal error naming the
file (exit 3, the same code as every other ``sosvv`` command, see
:class:`~sosvv.checker.outcomes.ExitCode`).

Directories are searched recursively for ``*.json``.  What is a certificate is
decided by its schema, never by its name or its first bytes: a file that
parses as a JSON object with a ``format`` key is a certificate and is checked
(a file that does not parse as JSON at all is checked too, and is malformed).
Any other file is listed with the reason it is not checked: ``skipped`` for a
lock file (the ``--lock`` file, or an object whose only key is
``certificates``) and, without ``--lock``, for any other JSON document;
``unchecked`` (exit 1) with ``--lock``, since a pinned folder must hold
nothing that escapes the check.  A file named on the command line is always
checked.

Lock file (``certificates/lock.json``)::

    {"certificates": {"valid/foo.json": "sha256:<problem hash>", ...}}

Paths are relative to the lock file's directory.  With ``--lock``, a verified
file whose problem hash differs from its pin is ``stale-pin`` (exit 1), a
pinned file missing below a directory argument is reported as stale too, and a
certificate with no pin is ``unpinned`` (exit 1; ``--allow-unpinned`` accepts
it, with a note).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from . import limits
from .outcomes import Category, ExitCode
from .report import Report, escape
from .verify import LEVELS


def add_verify_parser(subparsers) -> argparse.ArgumentParser:
    """Mount ``verify`` on an ``argparse`` sub-parsers object; sets ``func``."""
    p = subparsers.add_parser(
        "verify",
        help="check certificate files with the independent checker",
        description="Check sosvv certificate files (levels: A exact, B rigorous float, "
        "C falsification).",
    )
    _configure(p)
    return p


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "paths",
        nargs="+",
        metavar="FILE_OR_DIR",
        help="certificate files, or directories searched for *.json",
    )
    p.add_argument(
        "--level", default="A,B", help="comma-separated levels among A, B, C (default A,B)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable JSON reports")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="text output: only the files that are not proved, and the summary line "
        "(the exit code says the rest)",
    )
    p.add_argument(
        "--lock",
        type=Path,
        default=None,
        help="lock file pinning the problem hash of committed certificates; with it, "
        "a certificate without a pin and a file below a searched directory that is not "
        "a certificate are failures (exit 1)",
    )
    p.add_argument(
        "--allow-unpinned",
        action="store_true",
        help="with --lock: accept certificates that have no pin (noted in the report)",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=200,
        help="level C sample points per obligation (default 200)",
    )
    p.add_argument("--seed", type=int, default=0, help="level C random seed")
    p.add_argument(
        "--junit",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write a JUnit XML report (one test case per file) for CI systems",
    )
    limits.add_argument(p)
    p.set_defaults(func=run_verify)


def _levels(text: str) -> list[str]:
    out = []
    for part in text.split(","):
        lv = part.strip().upper()
        if lv not in LEVELS:
            raise ValueError(f"unknown level {part.strip()!r} (choose from A, B, C)")
        if lv not in out:
            out.append(lv)
    if not out:
        raise ValueError("no level given")
    return out


def collect(paths: Sequence[str]) -> tuple[list[tuple[Path, bool]], list[Path]]:
    """Files to look at, each with whether it was found by a directory search
    (directories searched recursively for ``*.json``), and the directories
    that were searched."""
    files, dirs = [], []
    for p in map(Path, paths):
        if p.is_dir():
            dirs.append(p)
            files.extend((f, True) for f in sorted(p.rglob("*.json")) if f.is_file())
        else:
            files.append((p, False))
    return files, dirs


def not_a_certificate(path: Path) -> tuple[str, bool] | None:
    """Why a file found by a directory search is not a certificate, and whether
    it is a lock file; None when it is one (a JSON object with a ``format``
    key) or does not parse as JSON (then the loader reports it malformed)."""
    from .errors import MalformedCertificate
    from .loader import parse_json_bytes

    try:
        with open(path, "rb") as fh:
            doc = parse_json_bytes(fh.read())
    except (OSError, MalformedCertificate):
        return None
    if isinstance(doc, dict) and "format" in doc:
        return None
    if isinstance(doc, dict) and set(doc) == {"certificates"}:
        return "a lock file (an object whose only key is 'certificates')", True
    what = "a JSON object" if isinstance(doc, dict) else "a JSON value that is not an object"
    return f"not a certificate: {what} without a 'format' key", False


def _not_checked(file: Path, why: str, failure: bool) -> Report:
    """A file below a searched directory that is not a certificate: listed with
    the reason; a failure (``unchecked``) in a pinned folder unless it is a lock."""
    if failure:
        why += " (with --lock, a searched folder may hold only certificates and lock files)"
    category = "unchecked" if failure else "skipped"
    return Report(file=str(file), category=category, message=f"not checked: {why}")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _load_lock(path: Path) -> dict[str, str]:
    doc = json.loads(limits.read_regular(path).decode("utf-8"))  # a FIFO must not block
    pins = doc.get("certificates") if isinstance(doc, dict) else None
    if not isinstance(pins, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in pins.items()
    ):
        raise ValueError('lock file must be {"certificates": {"<path>": "sha256:<hex>"}}')
    return pins


def _apply_pin(
    report: Report, file: Path, lock_dir: Path, pins: dict[str, str], allow_unpinned=False
) -> None:
    try:
        rel = os.path.relpath(file.resolve(), lock_dir.resolve()).replace(os.sep, "/")
    except ValueError:
        rel = str(file.resolve())
    pin = pins.get(rel)
    if report.category == "malformed":
        return
    if pin is None:
        note = f"no pin for {rel} in the lock file"
        if allow_unpinned:
            note += " (allowed by --allow-unpinned)"
        elif report.category == "proved":
            report.category = "unpinned"
            note += " (pin it, or pass --allow-unpinned)"
        report.message = note + (f"; {report.message}" if report.message else "")
        return
    if report.problem_hash != pin:
        report.category = "stale-pin"
        report.message = (
            f"problem hash {report.problem_hash} differs from its pin {pin} "
            f"in the lock file ({rel})"
        ) + (f"; {report.message}" if report.message else "")


def run_verify(args: argparse.Namespace, out=None) -> int:
    """``sosvv verify``: check every file (directories searched), apply the lock
    file's pins, print text or JSON (and JUnit), return the worst exit code."""
    from .driver import verify_file

    out = out or sys.stdout
    try:
        levels = _levels(args.level)
        limits.set_overrides(getattr(args, "limit", None))
    except ValueError as e:
        print(f"sosvv verify: {e}", file=sys.stderr)
        return 2
    pins, lock_dir = {}, None
    if args.lock is not None:
        try:
            pins = _load_lock(args.lock)
            lock_dir = args.lock.parent
        except Exception as e:  # noqa: BLE001 - unreadable lock file: nothing can be trusted
            print(escape(f"sosvv verify: cannot read lock file {args.lock}: {e}"), file=sys.stderr)
            return 2
    allow_unpinned = bool(getattr(args, "allow_unpinned", False))
    files, dirs = collect(args.paths)
    reports: list[Report] = []
    for f, searched in files:
        if searched and args.lock is not None and _same_file(f, args.lock):
            reports.append(_not_checked(f, "the lock file given by --lock", False))
            continue
        try:
            r = verify_file(f, levels, samples=args.samples, seed=args.seed)
        except Exception as e:  # noqa: BLE001 - a checker bug must not look like a proof or a traceback
            r = Report(
                file=str(f),
                category=Category.INTERNAL_ERROR,
                message=f"internal error while checking: {type(e).__name__}: {e} "
                        "(a checker bug, please report it with the file)",
            )
        if searched and r.category == "malformed":
            # decided by the schema (parsed only for files the loader refused, so a
            # certificate is read once): no 'format' key -> not a certificate
            why = not_a_certificate(f)
            if why is not None:
                reports.append(_not_checked(f, why[0], lock_dir is not None and not why[1]))
                continue
        if lock_dir is not None:
            _apply_pin(r, f, lock_dir, pins, allow_unpinned)
        reports.append(r)
    if lock_dir is not None:
        for rel in sorted(pins):
            target = (lock_dir / rel).resolve()
            if not target.exists() and any(_under(target, d) for d in dirs):
                reports.append(
                    Report(
                        file=str(lock_dir / rel),
                        category="stale-pin",
                        message="pinned certificate is missing",
                    )
                )
    if not reports:
        print("sosvv verify: no certificate files found", file=sys.stderr)
        return 2
    if all(r.category == "skipped" for r in reports):
        for r in reports:
            out.write(r.to_text() + "\n")
        print("sosvv verify: no certificate files found", file=sys.stderr)
        return 2
    code = max(r.exit_code for r in reports)
    junit = getattr(args, "junit", None)
    if junit is not None:
        from .junit import write_junit

        try:
            write_junit(reports, junit)
        except OSError as e:
            print(escape(f"sosvv verify: cannot write --junit {junit}: {e.strerror}"),
                  file=sys.stderr)
            return 2
    if args.json:
        payload = {"exit_code": code, "reports": [r.to_dict() for r in reports]}
        out.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    else:
        for r in reports:
            if not (getattr(args, "quiet", False) and r.category == "proved"):
                out.write(r.to_text() + "\n")
        if len(reports) > 1 or getattr(args, "quiet", False):
            counts = {}
            for r in reports:
                counts[r.category] = counts.get(r.category, 0) + 1
            out.write(
                escape("summary: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
                + "\n"
            )
    return code


def _under(path: Path, d: Path) -> bool:
    try:
        path.relative_to(d.resolve())
        return True
    except ValueError:
        return False


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m sosvv.checker.cli FILE...``."""
    p = argparse.ArgumentParser(prog="sosvv verify", description="Check sosvv certificate files.")
    _configure(p)
    try:
        args = p.parse_args(list(argv) if argv is not None else None)
    except SystemExit as e:  # argparse: usage errors exit 2, --help exits 0
        return int(e.code or 0)
    try:
        return args.func(args)
    except BrokenPipeError:  # `sosvv verify ... | head`: stop quietly, and claim nothing
        import os

        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return ExitCode.NOT_PROVED
    except Exception as e:  # noqa: BLE001 - never a traceback
        print(escape(f"sosvv verify: internal error: {type(e).__name__}: {e}"), file=sys.stderr)
        return ExitCode.INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
