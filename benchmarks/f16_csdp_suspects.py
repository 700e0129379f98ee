"""Why CSDP stopped short on the F-16 MRAC programs: one first solve per suspect (issue 12).

Usage (from the repository root; a few seconds of CPU per row at order 3)::

    nice -n 5 python benchmarks/f16_csdp_suspects.py                       # f16-case1-mrac, order 3
    nice -n 5 python benchmarks/f16_csdp_suspects.py --problem f16-case2-mrac --order 3 --tag f16_csdp_suspects_case2

Builds the SOS program of ``sosvv/f16/data/<problem>.toml`` at the order and solves it
once per variant, in this process, with 1 BLAS/OpenMP thread in the solver child:

- ``split``: CSDP with the free variables split in an LP block and rows scaled to unit
  norm, without the free-column scaling (the adapter before the fix), at its default
  tolerances and at tightened ones (``objtol``, ``axtol``/``atytol``, ``usexzgap=0``);
- ``split + Ruiz``: the same after a Ruiz equilibration (10 sweeps of rows, free columns,
  and Gram blocks by diagonal congruence Q = T Q' T, which keeps them PSD);
- ``eliminate`` (with and without Ruiz): :class:`sosvv.solvers.reductions.FreeElimination`;
- ``split + free scaling``: the adapter now (:class:`sosvv.solvers.reductions.FreeScaling`);
- DSDP (free variables eliminated, its default).

Per row: status, gamma* = c'x and the moment bound b'y of the original program, max|Ax - b|,
the smallest Gram eigenvalue, the column-norm spread, CPU s (sosvv + child). Results:
``benchmarks/results/<tag>.json`` and ``.md``. The numbers are the solver's, not proofs;
``benchmarks/certify_near_gamma.py`` runs the checker on the whole certification.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sps

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def ruiz(P, sweeps: int = 10):
    """(P', D, S): rows D, free columns and Gram blocks (congruence) S, inf-norm Ruiz."""
    from sosvv.conic import ConicProgram, svec_indices, svec_len

    k = P.cones
    A = P.A.tocsr()
    D, S = np.ones(A.shape[0]), np.ones(A.shape[1])
    nf = k.free + k.nonneg
    for _ in range(sweeps):
        Ak = abs(sps.diags(D) @ A @ sps.diags(S)).tocsr()
        r = np.asarray(Ak.max(axis=1).todense()).ravel()
        r[r == 0] = 1
        D /= np.sqrt(r)
        cm = np.asarray((sps.diags(1 / np.sqrt(r)) @ Ak).tocsc().max(axis=0).todense()).ravel()
        f = np.ones(A.shape[1])
        c = cm[:nf].copy()
        c[c == 0] = 1
        f[:nf] = 1 / np.sqrt(c)
        for o, n in zip(k.psd_offsets(), k.psd):
            i, j = svec_indices(n)
            M = np.zeros((n, n))
            M[i, j] = M[j, i] = cm[o:o + svec_len(n)]
            t = M.max(axis=1)
            t[t == 0] = 1
            t = t ** -0.25
            f[o:o + svec_len(n)] = t[i] * t[j]
        S *= f
    return ConicProgram(sps.diags(D) @ A @ sps.diags(S), D * P.b, S * P.c, k), D, S


def spread(P) -> str:
    A = P.A.tocsc()
    n = np.sqrt(np.asarray(A.multiply(A).sum(axis=0)).ravel())
    f = P.cones.free
    g = n[f:][n[f:] > 0]
    return f"free {n[:f].min():.2g}..{n[:f].max():.2g}, Gram {g.min():.2g}..{g.max():.2g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="f16-case1-mrac")
    ap.add_argument("--order", type=int, default=3)
    ap.add_argument("--tag", default="f16_csdp_suspects")
    a = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from sosvv.problemfile import load_problem
    from sosvv.relaxation.sos import SOSRelaxation, gram_min_eigenvalues
    from sosvv.solvers import solve
    from sosvv.solvers.reductions import FreeElimination

    prob = load_problem(ROOT / "sosvv" / "f16" / "data" / f"{a.problem}.toml")[0]
    relax = SOSRelaxation(prob.normalized, a.order)
    P = relax.program
    before = {"free_scaling": False}
    variants = [
        ("split (before)", "csdp", before, None),
        ("split (before), objtol 1e-10", "csdp", {**before, "objtol": 1e-10}, None),
        ("split (before), axtol = atytol = objtol = 1e-10", "csdp",
         {**before, "axtol": 1e-10, "atytol": 1e-10, "objtol": 1e-10}, None),
        ("split (before), usexzgap 0", "csdp", {**before, "usexzgap": 0}, None),
        ("split (before) + Ruiz", "csdp", before, "ruiz"),
        ("eliminate", "csdp", {"free": "eliminate"}, None),
        ("eliminate + Ruiz", "csdp", {}, "elim+ruiz"),
        ("split + free scaling (now)", "csdp", {}, None),
        ("dsdp (eliminated)", "dsdp", {}, None),
    ]
    rows = []
    for name, solver, settings, pre in variants:
        Q, D, S, E = P, None, None, None
        if pre == "ruiz":
            Q, D, S = ruiz(P)
        elif pre == "elim+ruiz":
            E = FreeElimination(P)
            Q, D, S = ruiz(E.reduced)
        r = solve(Q, solver, settings=settings)
        x, y = r.x, r.y
        if S is not None:
            x, y = S * x, D * y
        if E is not None:
            x, y = E.invert(x, y)
        row = {"variant": name, "solver": solver, "settings": settings, "status": r.status.value,
               "raw_status": r.raw_status, "gamma_star": float(P.c @ x), "moment_bound": float(P.b @ y),
               "residual": float(np.abs(P.A @ x - P.b).max()),
               "min_gram_eigenvalue": float(min(gram_min_eigenvalues(relax.recover(x)))),
               "cpu_s": r.cpu_seconds, "iterations": r.iterations}
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = HERE / "results" / a.tag
    meta = {"problem": a.problem, "order": a.order, "m": P.A.shape[0],
            "largest_gram": max(P.cones.psd), "column_norms": spread(P)}
    out.with_suffix(".json").write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
    lines = [f"# CSDP suspects on {a.problem}, order {a.order} (m {meta['m']}, largest Gram "
             f"{meta['largest_gram']}; column norms: {meta['column_norms']})", "",
             "| variant | status | gamma* (c'x) | moment (b'y) | max abs(Ax - b) | min Gram eig | CPU s |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['variant']} | {r['status']} ({r['raw_status']}) | {r['gamma_star']:.10g} | "
              f"{r['moment_bound']:.10g} | {r['residual']:.1e} | {r['min_gram_eigenvalue']:.1e} | "
              f"{r['cpu_s']:.3g} |" for r in rows]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
