"""Dev script (not a test): sha256 fingerprints of the conic programs the builder assembles.

Used to show that a refactoring of the assemblers (issue 16 item 2) leaves every program
identical: column order, row order, every coefficient. Run it before and after and diff::

    PYTHONPATH=$PWD python3 tests/fingerprint_programs.py > /tmp/before.txt
    ... change ...
    PYTHONPATH=$PWD python3 tests/fingerprint_programs.py > /tmp/after.txt
    diff /tmp/before.txt /tmp/after.txt

Three sections:

- ``entry``: every ``[[certificate]]`` of certificates/sources.toml at its order; the first
  program its kind hands to the solver is captured (the solve is then cut short);
- ``solve``: the ``small = true`` entries solved for real (Clarabel): every program passed to
  the solver (margin and Lyapunov level programs included) and the returned x and y;
- ``direct``: SOSRelaxation / SplitRelaxation / MomentRelaxation of the examples at several
  orders, v_degree rules and splits (non-polynomial and robust-vertex cells included).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def program_sha(P) -> str:
    """sha256 of a ConicProgram's A (CSR, canonical), b, c, cones and meta."""
    import scipy.sparse as sps

    A = sps.csr_matrix(P.A)
    A.sort_indices()
    h = hashlib.sha256()
    for arr in (A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data.astype(float),
                np.asarray(P.b, float), np.asarray(P.c, float)):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(repr((A.shape, P.cones.free, P.cones.nonneg, tuple(P.cones.psd),
                   sorted((k, repr(v)) for k, v in P.meta.items()))).encode())
    return h.hexdigest()[:16]


def array_sha(a) -> str:
    """sha256 of a float array (None: '-')."""
    if a is None:
        return "-"
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, float)).tobytes()).hexdigest()[:16]


class _Captured(Exception):
    pass


def _patch(fn):
    import sosvv.bound
    import sosvv.kinds.feasibility
    import sosvv.kinds.lyapunov

    saved = (sosvv.bound.solve, sosvv.kinds.feasibility.solve, sosvv.kinds.lyapunov.solve_program)
    sosvv.bound.solve = sosvv.kinds.feasibility.solve = sosvv.kinds.lyapunov.solve_program = fn
    return saved


def _unpatch(saved):
    import sosvv.bound
    import sosvv.kinds.feasibility
    import sosvv.kinds.lyapunov

    sosvv.bound.solve, sosvv.kinds.feasibility.solve, sosvv.kinds.lyapunov.solve_program = saved


def entries(only_small: bool = False):
    from sosvv.regenerate import _entries

    for e in _entries(ROOT / "certificates" / "sources.toml"):
        if only_small and not e.get("small"):
            continue
        yield e


def entry_section(out):
    from sosvv.regenerate import _kind_and_options, load_source

    for e in entries():
        problem, XU = load_source(e["source"], ROOT)
        kind, options = _kind_and_options(e, XU)
        seen = []

        def capture(program, *a, **k):
            seen.append(program_sha(program))
            raise _Captured

        saved = _patch(capture)
        try:
            kind.solve(problem, int(e["order"]), options)
        except _Captured:
            pass
        finally:
            _unpatch(saved)
        out(f"entry {e['output']} {' '.join(seen)}")


def solve_section(out):
    from sosvv.regenerate import _kind_and_options, load_source
    from sosvv.solvers import solve as real_solve

    for e in entries(only_small=True):
        problem, XU = load_source(e["source"], ROOT)
        kind, options = _kind_and_options(e, XU)
        seen = []

        def record(program, *a, **k):
            res = real_solve(program, *a, **k)
            seen.append(f"{program_sha(program)}:x={array_sha(res.x)}:y={array_sha(res.y)}")
            return res

        saved = _patch(record)
        try:
            kind.solve(problem, int(e["order"]), options)
        finally:
            _unpatch(saved)
        for i, s in enumerate(seen):
            out(f"solve {e['output']} #{i} {s}")


def direct_section(out):
    from sosvv.problemfile import load_problem
    from sosvv.relaxation.moment import MomentRelaxation
    from sosvv.relaxation.sos import SOSRelaxation
    from sosvv.split import SplitRelaxation, make_split

    for name in ("cubic1d", "piecewise2", "vdp2", "prajna", "sin1d", "pendulum-sin",
                 "pendulum-uncertain"):
        p = load_problem(ROOT / "examples" / f"{name}.toml")[0].normalized
        for order in (1, 2, 3, 4):
            for rule in ("uniform", "lie"):
                try:
                    r = SOSRelaxation(p, order, rule)
                except Exception as exc:  # noqa: BLE001 - the error class is fingerprinted too
                    out(f"direct {name} sos d{order} {rule} {type(exc).__name__}")
                    continue
                obs = ";".join(f"{o.name}/{o.kind}/{o.cell}/{o.row_offset}/{len(o.rows)}/"
                               f"{[(m.block, m.constraint, array_sha(m.basis)) for m in o.multipliers]}"
                               f"/{getattr(o, 'vertex', None)}" for o in r.obligations)
                out(f"direct {name} sos d{order} {rule} {program_sha(r.program)} "
                    f"v={array_sha(r.v_basis)} obs={hashlib.sha256(obs.encode()).hexdigest()[:16]}")
                if rule == "uniform" and order <= 3:
                    m = MomentRelaxation(p, order)
                    out(f"direct {name} moment d{order} {program_sha(m.program)}")
        for order in (2, 3):
            try:
                s = SplitRelaxation(p, order, make_split(p, time=2, states={p.state_names[0]: 2}))
            except Exception as exc:  # noqa: BLE001
                out(f"direct {name} split d{order} {type(exc).__name__}")
                continue
            out(f"direct {name} split d{order} {program_sha(s.program)}")


def main(argv):
    sections = argv or ["direct", "entry", "solve"]
    out = print
    for s in sections:
        {"entry": entry_section, "solve": solve_section, "direct": direct_section}[s](out)
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
