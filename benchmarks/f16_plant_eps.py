"""The rigorous model errors eps of a plant problem file, per cell and row (no solve).

    python benchmarks/f16_plant_eps.py sosvv/f16/data/f16-case1-mrac-plant.toml [...]

Loads each file as `sosvv bound` would (sat split into cells, every non-polynomial row
modelled per cell by a polynomial with a rigorous error bound eps: the slow part) and prints
a Markdown table of eps per cell and row (normalised units) with the CPU seconds it took.
Used for the MRAC loops on the plant, whose eps decides whether a solve is worth running.
"""

import sys
import time
from pathlib import Path


def main(paths) -> int:
    from sosvv.problemfile import load_problem

    for path in paths:
        t0 = time.process_time()
        prob, _ = load_problem(path)
        cpu = time.process_time() - t0
        names = [str(getattr(s, "symbol", s)) for s in prob.states]
        print(f"## {Path(path).name}\n\n{len(prob.cells)} cells; models and eps in {cpu:.0f} CPU s; "
              f"largest eps {prob.max_model_error:.4g} (normalised units)\n")
        print("| cell | " + " | ".join(f"eps {n}'" for n in names) + " |")
        print("|---|" + "---|" * len(names))
        for c in prob.normalized.cells:
            eps = [float(e) for e in (c.model_error or [0] * len(names))]
            label = (c.name or "?").split(" deg")[0] + " deg, elevator " + (c.name or "?").rsplit(" ", 1)[-1]
            print(f"| {label} | " + " | ".join(f"{e:.3g}" for e in eps) + " |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
