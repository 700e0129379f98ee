"""Fingerprint of what a change to the kinds could alter, per committed certificate.

For every [[certificate]] entry of certificates/sources.toml: the sha256 of the
entry's problem block (the pin's input) and of the first conic program its kind
hands to the solver at the entry's order (A.indptr/indices/data, b, c, cones),
captured by wrapping the solver entry points and stopping there (no solve).
Run before and after a change and diff the output (issue 16's byte-identical
rule):

    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 python3 benchmarks/kind_fingerprint.py > before.txt
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np


class _Captured(Exception):
    pass


def _digest(prog) -> str:
    h = hashlib.sha256()
    A = prog.A.tocsr()
    for arr in (A.indptr, A.indices, A.data, prog.b, prog.c):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(repr(prog.cones).encode())
    return h.hexdigest()[:16]


def main(manifest: str = "certificates/sources.toml") -> int:
    import sosvv.bound
    import sosvv.kinds.feasibility
    import sosvv.kinds.lyapunov
    import sosvv.kinds.peak
    from sosvv.format import sha256_of
    from sosvv.regenerate import _entries, _kind_and_options, load_source

    seen = {}

    def fake(prog, *a, **k):
        seen["digest"] = _digest(prog)
        raise _Captured

    sosvv.bound.solve = fake
    sosvv.kinds.feasibility.solve = fake
    sosvv.kinds.lyapunov.solve_program = fake
    sosvv.kinds.peak.solve_program = fake
    for e in _entries(Path(manifest)):
        if only and e["output"] not in only:
            continue
        problem, XU = load_source(e["source"], Path.cwd())
        kind, options = _kind_and_options(e, XU)
        pb = sha256_of(kind.problem_block(problem, options, None))[7:23]
        seen.clear()
        try:
            kind.solve(problem, int(e["order"]), options)
        except _Captured:
            pass
        print(f"{e['output']:60s} problem {pb} program {seen.get('digest', '-')}", flush=True)
    return 0


only = set(sys.argv[1:])
if __name__ == "__main__":
    sys.exit(main())
