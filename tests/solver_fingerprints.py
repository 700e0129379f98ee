"""Fingerprints of every back-end's returned (x, y) on a few small programs (a dev script,
not a test: it runs 13 solver configurations on 5 programs, about a minute).

    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 python3 tests/solver_fingerprints.py OUT.json [BEFORE.json]

writes, per (program, back-end, settings), the status, raw status, iterations, both
objectives (repr) and the sha256 of ``x.tobytes()`` and ``y.tobytes()``; with BEFORE.json
it compares and prints every difference (exit 1 if any). Used to show that a refactoring
of sosvv/solvers/ leaves the solver outputs bit-identical.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sps

from sosvv.conic import Cones, ConicProgram, svec
from sosvv.problemfile import load_problem
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.solvers import available_solvers, solve

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

CONFIGS = [
    ("clarabel", {}), ("clarabel", {"form": "moment"}), ("clarabel", {"free": "eliminate"}),
    ("sdpa", {}), ("sdpa", {"frvMethod": "elimination"}), ("sdpa", {"free": "eliminate"}),
    ("sdpa", {"row_scaling": False, "rhs_scaling": False}),
    ("cvxpy", {}),
    ("csdp", {}), ("csdp", {"free": "eliminate"}), ("csdp", {"row_scaling": False}),
    ("dsdp", {}), ("dsdp", {"free": "native"}),
]


def planted(seed: int = 3) -> ConicProgram:
    """A random program with free, nonnegative and two PSD blocks, primal and dual
    strictly feasible (x0 interior, c = A'y0 + s0 with s0 interior, s0_free = 0)."""
    rng = np.random.default_rng(seed)
    cones = Cones(2, 3, (3, 2))
    m = 8
    A = sps.hstack([sps.csr_matrix(rng.normal(size=(m, 2))),  # free columns of rank 2
                    sps.random(m, cones.dim - 2, density=0.5, random_state=seed)]).tocsr()
    x0 = np.concatenate([rng.normal(size=2), rng.uniform(1, 2, 3),
                         svec(np.eye(3) + 0.1 * np.ones((3, 3))), svec(np.eye(2))])
    s0 = np.concatenate([np.zeros(2), rng.uniform(1, 2, 3), svec(2 * np.eye(3)), svec(np.eye(2))])
    y0 = rng.normal(size=m)
    return ConicProgram(A, A @ x0, A.T @ y0 + s0, cones)


def programs() -> dict:
    out = {}
    for name, order in (("cubic1d", 3), ("vdp2", 2), ("piecewise2", 2)):
        prob, _ = load_problem(EXAMPLES / f"{name}.toml")
        out[f"{name}-d{order}"] = SOSRelaxation(prob.normalized, order).program
    out["vdp2-d2-margin"] = out["vdp2-d2"].with_margin(SOSRelaxation.GAMMA, 0.5)
    out["planted"] = planted()
    return out


def _h(v) -> str | None:
    return None if v is None else hashlib.sha256(np.ascontiguousarray(v, dtype=float).tobytes()).hexdigest()[:20]


def fingerprints() -> dict:
    have = set(available_solvers())
    out = {}
    for pname, P in programs().items():
        for solver, settings in CONFIGS:
            if solver not in have:
                continue
            key = f"{pname} {solver} {json.dumps(settings, sort_keys=True)}"
            try:
                r = solve(P, solver, settings=dict(settings))
            except Exception as e:  # noqa: BLE001 - recorded, compared like a result
                out[key] = {"error": f"{type(e).__name__}: {e}"}
                continue
            out[key] = {"status": r.status.value, "raw": r.raw_status, "iterations": r.iterations,
                        "pobj": repr(r.primal_objective), "dobj": repr(r.dual_objective),
                        "x": _h(r.x), "y": _h(r.y), "solver": r.solver,
                        "free": r.info.get("free_variables")}
    return out


def main(argv) -> int:
    fp = fingerprints()
    Path(argv[1]).write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
    print(f"{len(fp)} fingerprints -> {argv[1]}")
    if len(argv) < 3:
        return 0
    before = json.loads(Path(argv[2]).read_text())
    bad = 0
    for k in sorted(set(before) | set(fp)):
        if before.get(k) != fp.get(k):
            bad += 1
            print(f"DIFF {k}\n  before {before.get(k)}\n  after  {fp.get(k)}")
    print(f"{len(fp) - bad} identical, {bad} different")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
