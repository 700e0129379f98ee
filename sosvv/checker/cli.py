"""``sosvv verify FILE_OR_DIR... [--level A,B,C] [--json] [--lock LOCKFILE] [--samples N] [--seed S]``

``--json`` prints one object ``{"exit_code": int, "reports": [Report.to_dict(), ...]}``.

Exit status: 0 if every file is proved, 1 if any is rejected / refuted / not
proved / off its lock-file pin, 2 if any is malformed or unreadable (2 wins
over 1).  Never a traceback: anything unexpected is reported as an internal
error naming the file (exit 2).

Lock file (``certificates/lock.json``)::

    {"certificates": {"valid/foo.json": "sha256:<problem hash>", ...}}

Paths are relative to the lock file's directory.  With ``--lock``, a verified
file whose problem hash differs from its pin is ``stale-pin`` (exit 1), and a
pinned file missing below a directory argument is reported as stale too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from . import limits
from .report import Report
from .verify import LEVELS

SKIP_NAMES = {"lock.json", "EXPECTED.json"}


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
        "--lock",
        type=Path,
        default=None,
        help="lock file pinning the problem hash of committed certificates",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=200,
        help="level C sample points per obligation (default 200)",
    )
    p.add_argument("--seed", type=int, default=0, help="level C random seed")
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


def _is_lock(path: Path) -> bool:
    if path.name in SKIP_NAMES:
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(256).lstrip()
        return head.startswith(b"{") and b'"certificates"' in head[:64] and b'"format"' not in head
    except OSError:
        return False


def collect(paths: Sequence[str]) -> tuple[list[Path], list[Path]]:
    """Files to check (directories searched recursively for ``*.json``) and the
    directories that were searched."""
    files, dirs = [], []
    for p in map(Path, paths):
        if p.is_dir():
            dirs.append(p)
            files.extend(sorted(f for f in p.rglob("*.json") if f.is_file() and not _is_lock(f)))
        else:
            files.append(p)
    return files, dirs


def _load_lock(path: Path) -> dict[str, str]:
    doc = json.loads(limits.read_regular(path).decode("utf-8"))  # a FIFO must not block
    pins = doc.get("certificates") if isinstance(doc, dict) else None
    if not isinstance(pins, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in pins.items()
    ):
        raise ValueError('lock file must be {"certificates": {"<path>": "sha256:<hex>"}}')
    return pins


def _apply_pin(report: Report, file: Path, lock_dir: Path, pins: dict[str, str]) -> None:
    try:
        rel = os.path.relpath(file.resolve(), lock_dir.resolve()).replace(os.sep, "/")
    except ValueError:
        return
    pin = pins.get(rel)
    if pin is None or report.category == "malformed":
        return
    if report.problem_hash != pin:
        report.category = "stale-pin"
        report.message = (
            f"problem hash {report.problem_hash} differs from its pin {pin} "
            f"in the lock file ({rel})"
        ) + (f"; {report.message}" if report.message else "")


def run_verify(args: argparse.Namespace, out=None) -> int:
    from . import verify_file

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
            print(f"sosvv verify: cannot read lock file {args.lock}: {e}", file=sys.stderr)
            return 2
    files, dirs = collect(args.paths)
    reports: list[Report] = []
    for f in files:
        try:
            r = verify_file(f, levels, samples=args.samples, seed=args.seed)
        except Exception as e:  # noqa: BLE001 - a checker bug must not look like a proof or a traceback
            r = Report(
                file=str(f),
                category="malformed",
                message=f"internal error while checking: {type(e).__name__}: {e}",
            )
        if lock_dir is not None:
            _apply_pin(r, f, lock_dir, pins)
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
    code = max(r.exit_code for r in reports)
    if args.json:
        payload = {"exit_code": code, "reports": [r.to_dict() for r in reports]}
        out.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    else:
        for r in reports:
            out.write(r.to_text() + "\n")
        if len(reports) > 1:
            counts = {}
            for r in reports:
                counts[r.category] = counts.get(r.category, 0) + 1
            out.write("summary: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + "\n")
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
    except Exception as e:  # noqa: BLE001 - never a traceback
        print(f"sosvv verify: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
