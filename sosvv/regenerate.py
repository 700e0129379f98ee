"""Rebuild the committed certificates from their problem sources (``sosvv regenerate``).

The manifest ``certificates/sources.toml`` lists every committed certificate::

    [[certificate]]
    output = "valid/cubic1d-d3.json"    # relative to the manifest's folder
    source = "examples/cubic1d.toml"    # a problem file, or "f16:CASE:CONTROLLER"
    order = 3
    solver = "clarabel"
    small = true                        # cheap enough to re-solve in CI

``certificates/lock.json`` pins the problem hash (``hashes.problem``) of every
committed file. ``regenerate`` re-solves, writes, verifies with the
independent checker and updates the pins; ``regenerate --check`` writes
nothing: for every entry it rebuilds the problem block from the source (with
the committed claim bound) and compares its hash with the pin, and re-solves
the small entries into a temporary folder and verifies them.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from .errors import ProblemFileError
from .format import sha256_of

_ENTRY = {"output", "source", "order", "solver", "small", "settings", "margin", "seconds"}


def _entries(manifest: Path) -> list[dict]:
    try:
        data = tomllib.loads(manifest.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProblemFileError(f"{manifest}: cannot read: {exc.strerror}") from None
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
        out.append(e)
    return out


def load_source(source: str, root: Path):
    """A Problem from a manifest source: a TOML path or ``f16:CASE:CONTROLLER``."""
    if source.startswith("f16:"):
        from .f16.cases import build_case

        _, case, ctrl = source.split(":")
        return build_case(int(case), ctrl).problem
    from .problemfile import load_problem

    return load_problem(root / source)[0]


def _lock_path(manifest: Path) -> Path:
    return manifest.parent / "lock.json"


def _read_lock(manifest: Path) -> dict:
    p = _lock_path(manifest)
    if not p.exists():
        return {}
    return json.loads(p.read_text(encoding="utf-8")).get("certificates", {})


def _write_lock(manifest: Path, pins: dict) -> None:
    p = _lock_path(manifest)
    p.write_text(json.dumps({"certificates": dict(sorted(pins.items()))}, indent=1) + "\n",
                 encoding="utf-8")


def _problem_hash_from_source(problem, committed: dict) -> str:
    from .certificate import problem_block

    claim = committed["problem"]["claim"]
    block = problem_block(problem.normalized, 0.0, claim["statement"])
    block["claim"]["bound"] = claim["bound"]  # the committed claim, exactly as written
    return sha256_of(block)


def _solve_entry(entry, problem, out: Path, command: str):
    from .bound import bound, write_order_certificate

    r = bound(problem, int(entry["order"]), solver=entry.get("solver", "clarabel"),
              settings=entry.get("settings"), margin=entry.get("margin", 1e-3))
    write_order_certificate(r, out, command=command)
    return r


def regenerate(manifest="certificates/sources.toml", *, only=None, max_seconds=None,
               check_only=False, quiet=False) -> int:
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
        problem = load_source(e["source"], root)
        command = f"sosvv regenerate --only {Path(rel).stem}"
        if check_only:
            if not out.exists():
                print(f"{head}: committed file is missing", file=sys.stderr)
                failures += 1
                continue
            committed = json.loads(out.read_text(encoding="utf-8"))
            h = _problem_hash_from_source(problem, committed)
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
                    _solve_entry(e, problem, tmp, command)
                    rep = verify_file(tmp, levels=("A", "B"))
                    say(f"{head}: pin ok; re-solved in {time.perf_counter() - t0:.1f} s: {rep.category}")
                    if rep.category != "proved":
                        print(f"{head}: re-solved certificate not proved: {rep.message}", file=sys.stderr)
                        failures += 1
            else:
                say(f"{head}: pin ok")
            continue
        t0 = time.perf_counter()
        say(f"{head}: solving {e['source']} at order {e['order']} with {e.get('solver', 'clarabel')}")
        r = _solve_entry(e, problem, out, command)
        rep = verify_file(out, levels=("A", "B"))
        doc = json.loads(out.read_text(encoding="utf-8"))
        pins[rel] = doc["hashes"]["problem"]
        lv = rep.level("A")
        say(f"{head}: gamma* {r.dual_bound:.6g}, {rep.category}"
            + (f" <= {lv.gamma_proved_float:.6g}" if lv and lv.gamma_proved_float is not None else "")
            + f" ({time.perf_counter() - t0:.1f} s)")
        if rep.category != "proved":
            failures += 1
        _write_lock(manifest, pins)
    return 1 if failures else 0
