"""Fingerprint of what a refactor could alter: for every [[certificate]] entry of
certificates/sources.toml, the sha256 of its problem block (the pin's input) and of
the first conic program its kind hands to the solver (A.indptr/indices/data, b, c,
cones), without solving (the solve call is intercepted).

    PYTHONPATH=$PWD python3 benchmarks/kinds_fingerprint.py [--only SUBSTR] > out.txt

Compare two runs with diff; a behaviour-preserving change prints the same lines.
tests/test_program_fingerprints.py compares them with tests/data/program_fingerprints.txt
(regenerate that file with the command above when a change alters a program on purpose:
its certificates change too, and must be regenerated and pinned).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


class _Captured(Exception):
    def __init__(self, program):
        self.program = program


def _capture(program, *a, **k):
    raise _Captured(program)


def _digest(p) -> str:
    """sha256 (16 hex digits) of a ConicProgram's A (CSR arrays), b, c and cones."""
    h = hashlib.sha256()
    for arr in (p.A.indptr, p.A.indices, p.A.data, p.b, p.c):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(repr(p.cones).encode())
    return h.hexdigest()[:16]


def fingerprints(only: str = "") -> list[str]:
    """``OUTPUT PROBLEM_HASH PROGRAM_DIGEST`` for every manifest entry whose output
    contains ``only`` (the solve is intercepted: nothing is solved)."""
    import importlib
    import pkgutil

    import sosvv.bound
    import sosvv.kinds
    import sosvv.solvers.base
    from sosvv.format import sha256_of
    from sosvv.regenerate import _entries, _kind_and_options, load_source

    # every module of a kind (and bound) that holds the solvers' solve(), under any name
    mods = [sosvv.bound] + [importlib.import_module(f"sosvv.kinds.{m.name}")
                            for m in pkgutil.iter_modules(sosvv.kinds.__path__)]
    real = sosvv.solvers.base.solve
    saved = [(m, name) for m in mods for name, val in vars(m).items() if val is real]
    for m, name in saved:
        setattr(m, name, _capture)
    # the entry's own order's program, not the order-2 emptiness probe bound() solves first
    probe, sosvv.bound.EMPTY_PROBE_GRAM = sosvv.bound.EMPTY_PROBE_GRAM, float("inf")
    out = []
    try:
        manifest = ROOT / "certificates" / "sources.toml"
        for e in _entries(manifest):
            if only not in e["output"]:
                continue
            problem = load_source(e["source"], ROOT)
            kind, options = _kind_and_options(e)
            committed = json.loads((manifest.parent / e["output"]).read_text())
            ph = sha256_of(kind.problem_block(problem, options, committed)).split(":")[-1][:16]
            try:
                kind.solve(problem, int(e["order"]), options)
                prog = "no-solve"
            except _Captured as c:
                prog = _digest(c.program)
            out.append(f"{e['output']} {ph} {prog}")
    finally:
        for m, name in saved:
            setattr(m, name, real)
        sosvv.bound.EMPTY_PROBE_GRAM = probe
    return out


def main() -> None:
    """Print :func:`fingerprints` (``--only SUBSTR``: the entries whose output contains it)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default="")
    args = ap.parse_args()
    for line in fingerprints(args.only):
        print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
