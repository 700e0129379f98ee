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
  orders, v_degree rules and splits (non-polynomial and robust-vertex cells included);
- ``splitsolve`` (only when asked for): split bounds solved and certified for real.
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


def _solved(call):
    """``call()`` with every program passed to the solver solved for real and recorded:
    (its return value, ["program:x=..:y=..", ...])."""
    from sosvv.solvers import solve as real_solve

    seen = []

    def record(program, *a, **k):
        res = real_solve(program, *a, **k)
        seen.append(f"{program_sha(program)}:x={array_sha(res.x)}:y={array_sha(res.y)}")
        return res

    saved = _patch(record)
    try:
        return call(), seen
    finally:
        _unpatch(saved)


def solve_section(out):
    from sosvv.regenerate import _kind_and_options, load_source

    for e in entries(only_small=True):
        problem, XU = load_source(e["source"], ROOT)
        kind, options = _kind_and_options(e, XU)
        _, seen = _solved(lambda: kind.solve(problem, int(e["order"]), options))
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
        splits = {"t2x2": dict(time=2, states={p.state_names[0]: 2}), "t3": dict(time=3),
                  "x3": dict(states={p.state_names[0]: 3}),
                  "all2": dict(time=[float(p.horizon) / 3], states={n: 2 for n in p.state_names})}
        for order in (2, 3):
            for label, spec in splits.items():
                if label != "t2x2" and order == 3 and p.nvars > 2:
                    continue
                try:
                    s = SplitRelaxation(p, order, make_split(p, **spec))
                except Exception as exc:  # noqa: BLE001
                    out(f"direct {name} split {label} d{order} {type(exc).__name__}")
                    continue
                obs = ";".join(f"{o.name}/{o.kind}/{o.cell}/{o.piece}/{o.after}/{o.row_offset}/"
                               f"{len(o.rows)}/{array_sha(o.rows)}/"
                               f"{[(m.block, m.constraint, array_sha(m.basis), array_sha(m.g.exps), array_sha(m.g.coefs)) for m in o.multipliers]}"
                               f"/{o.vertex}" for o in s.obligations)
                maps = "".join(array_sha(M.toarray()) for M in s._maps)
                out(f"direct {name} split {label} d{order} {program_sha(s.program)} "
                    f"obs={hashlib.sha256(obs.encode()).hexdigest()[:16]} "
                    f"maps={hashlib.sha256(maps.encode()).hexdigest()[:16]} nfree={s.nfree}")


def splitsolve_section(out):
    """Split bounds solved and certified for real (Clarabel): every program, x and y, the
    residual allowance, the verdict and the document the CLI would write (minus provenance)."""
    import json

    from sosvv.bound import _document, bound
    from sosvv.problemfile import load_problem
    from sosvv.split import make_split

    for name, order, spec in (("cubic1d", 2, dict(time=2, states={"x": 2})),
                              ("piecewise2", 2, dict(time=3)),
                              ("pendulum-uncertain", 2, dict(time=2))):
        prob = load_problem(ROOT / "examples" / f"{name}.toml")[0]
        r, seen = _solved(lambda: bound(prob, order, split=make_split(prob.normalized, **spec),
                                        solver="clarabel"))
        doc = _document(r, r.margin) if r.margin is not None else {}
        doc.pop("provenance", None)
        allow = None if r.margin is None else r.margin.allowance.hex()
        out(f"splitsolve {name} d{order} {' '.join(seen)} certified={r.certified} "
            f"bound={r.certified_bound!r} allowance={allow} doc="
            + hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16])


def main(argv):
    sections = argv or ["direct", "entry", "solve"]
    out = print
    for s in sections:
        {"entry": entry_section, "solve": solve_section, "direct": direct_section,
         "splitsolve": splitsolve_section}[s](out)
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
