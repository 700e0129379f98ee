"""Record the solves behind ``tests/data/replay_cubic1d.json`` (the ``test-replay`` fake back-end).

Runs ``bound(examples/cubic1d.toml, order 3)`` - the main SOS solve and every margin
re-solve it asks for - with Clarabel, then the margin re-solve of the ladder's first
rung (which the liars and ``test-lie-first`` answer with), and writes each program's hash (tests/fakes.py:
program_key), shape, status and the x, y vectors as hex floats. Re-run it when the builder
changes the conic program (the replay test then says so):

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python3 tests/data/make_replay.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE.parent))

from fakes import REPLAY_FILE, encode_vector, program_key, shape_key  # noqa: E402

from sosvv.bound import bound  # noqa: E402
from sosvv.problemfile import load_problem  # noqa: E402
from sosvv.solvers import base  # noqa: E402

PROBLEM = ROOT / "examples" / "cubic1d.toml"
ORDER = 3


def main() -> None:
    base._register_all()
    clarabel = base.SOLVERS["clarabel"]
    solves = []

    def record(program, settings, verbose):
        res = clarabel.run(program, settings, verbose)
        solves.append({"program": program_key(program), "shape": shape_key(program),
                       "margin_gamma": getattr(program.meta.get("margin"), "gamma", None),
                       "status": res.status.value, "raw_status": res.raw_status,
                       "x": encode_vector(res.x), "y": encode_vector(res.y)})
        return res

    base.register(base.Backend(name="record-clarabel", module="clarabel", install_hint="",
                               run=record, settings=clarabel.settings))
    problem, _ = load_problem(PROBLEM)
    r = bound(problem, ORDER, solver="record-clarabel")
    if r.certified != "proved":
        raise SystemExit(f"the recorded run is not proved ({r.certified}); not writing")
    from sosvv.bound import DEFAULT_BACKOFFS
    from sosvv.relaxation.sos import SOSRelaxation

    if not any(s["margin_gamma"] is not None for s in solves):  # the first rung's re-solve
        gfix = r.dual_bound + DEFAULT_BACKOFFS[0] * abs(r.dual_bound) + 1e-9
        record(r.relaxation.program.with_margin(SOSRelaxation.GAMMA, gfix), {}, False)
    import clarabel as cl

    doc = {"about": "Clarabel solves of bound(examples/cubic1d.toml, order 3), replayed by "
                    "tests/fakes.py; written by tests/data/make_replay.py",
           "problem": "examples/cubic1d.toml", "order": ORDER, "clarabel": cl.__version__,
           "gamma_star": r.dual_bound, "certified_bound": r.certified_bound,
           "solves": solves}
    REPLAY_FILE.write_text(json.dumps(doc, indent=1) + "\n", "utf-8")
    print(f"wrote {REPLAY_FILE.relative_to(ROOT)}: {len(solves)} solves, gamma* {r.dual_bound:.9g}, "
          f"proved <= {r.certified_bound:.9g}")


if __name__ == "__main__":
    main()
