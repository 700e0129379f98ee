"""Is the F-16 Monte-Carlo converged in its step? Counts and maxima at several steps.

    nice python benchmarks/mc_convergence.py                       # cases 1-3, both loops
    nice python benchmarks/mc_convergence.py --cases 1 --steps 4e-3,2e-3,1e-3,5e-4
    nice python benchmarks/mc_convergence.py --cases 1,2 --steps 2.5e-4 --append

For each case x controller x model ("poly": the polynomial model the bounds are
about, "full": exact trigonometry, saturated elevator), the Monte-Carlo of
``CaseSpec.monte_carlo`` (11 x 11 grid of (alpha_0, q_0) over X0, RK4 with the
stiff W row integrated exactly, :mod:`sosvv.f16.montecarlo`) at each step:
how many trajectories leave X, how many diverge, the maximum cost over those
that stay in X. Writes ``benchmarks/results/mc_convergence.json`` (read by the
book's F-16 chapters, which simulate at ``sosvv.f16.montecarlo.STEP``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sosvv.atomic import write_text_atomic  # noqa: E402
from sosvv.f16.cases import build_case  # noqa: E402
from sosvv.f16.montecarlo import STEP  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="1,2,3")
    ap.add_argument("--controllers", default="lqr,mrac")
    ap.add_argument("--models", default="poly,full")
    ap.add_argument("--steps", default="4e-3,2e-3,1e-3,5e-4")
    ap.add_argument("--grid", type=int, default=11)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mc_convergence.json"))
    ap.add_argument("--append", action="store_true",
                    help="add these rows to --out (same case, loop, model, step: replaced)")
    a = ap.parse_args(argv)
    steps = [float(s) for s in a.steps.split(",")]
    command = "python benchmarks/mc_convergence.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    old = json.loads(Path(a.out).read_text()) if a.append else {"rows": [], "commands": []}
    rows = []

    def write():
        new = {(r["case"], r["controller"], r["model"], r["step"]) for r in rows}
        kept = [r for r in old["rows"]
                if (r["case"], r["controller"], r["model"], r["step"]) not in new]
        doc = {"what": "F-16 Monte-Carlo at several steps (benchmarks/mc_convergence.py)",
               "commands": (old.get("commands")
                            or [old[k] for k in ("command",) if k in old]) + [command],
               "book_step": STEP, "grid": a.grid, "python": platform.python_version(),
               "machine": platform.machine(),
               "rows": sorted(kept + rows, key=lambda r: (r["case"], r["controller"],
                                                          r["model"], -r["step"]))}
        write_text_atomic(a.out, json.dumps(doc, indent=1) + "\n")

    for case in (int(c) for c in a.cases.split(",")):
        for ctl in a.controllers.split(","):
            cs = build_case(case, ctl)
            for model in a.models.split(","):
                for h in steps:
                    c0 = time.process_time()
                    mc = cs.monte_carlo(model, grid=a.grid, step=h)
                    cpu = time.process_time() - c0
                    row = {"case": case, "controller": ctl, "model": model, "step": h,
                           "trajectories": mc.n_trajectories, "left_X": mc.n_left_box,
                           "diverged": mc.n_diverged,
                           "max_cost_in_X": (None if math.isnan(mc.max_cost_in_box)
                                             else mc.max_cost_in_box),
                           "cpu_seconds": round(cpu, 2)}
                    rows.append(row)
                    print(json.dumps(row), flush=True)
                    write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
