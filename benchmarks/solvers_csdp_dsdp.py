"""Clarabel, SDPA, CSDP and DSDP side by side on vdp2 and cubic4 (issue 12).

Usage (from the repository root; see benchmarks/README.md)::

    nice python benchmarks/solvers_csdp_dsdp.py                  # vdp2 d=3..5, cubic4 d=3..4
    nice python benchmarks/solvers_csdp_dsdp.py --cases vdp2:3 --backends csdp,dsdp

Each (problem, order, back-end) runs ``sosvv.bound.bound`` in its own child
process (1 BLAS/OpenMP thread), so CPU seconds and peak MB are the child's
rusage (``os.wait4``), including the CSDP/DSDP grandchildren. Per row: the
dual (SOS) bound gamma* = c'x and the moment bound b'y of the first solve, the
first solve's CPU s, the whole run's CPU s and peak MB, the relative
difference of gamma* to the other back-ends' (the CSDP value is the reference
column), and the checker's certified bound / gamma* - 1 (the margin re-solve
ladder starting at 1e-6). Clarabel is skipped above Gram 70 (memory ~ Gram^4).
Results: ``benchmarks/results/<tag>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BACKOFFS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)


def child(problem: str, order: int, backend: str) -> dict:
    sys.path.insert(0, str(HERE))
    import numpy as np

    from problems import PROBLEMS

    from sosvv.bound import bound
    from sosvv.problemfile import load_problem

    prob = PROBLEMS[problem]() if problem in PROBLEMS else load_problem(ROOT / "examples" / f"{problem}.toml")[0]
    r = bound(prob, order, solver=backend, margin=BACKOFFS)
    res = r.result
    x = res.x
    P = r.relaxation.program
    resid = float(np.abs(P.A @ x - P.b).max()) if x is not None else None
    cert = r.certified_bound
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"peak_mb": max(me.ru_maxrss, kids.ru_maxrss) / 1024.0,
            "child_cpu_s": me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime,
            "status": r.status.value, "raw_status": res.raw_status, "gamma_star": r.dual_bound,
            "moment_bound": r.moment_bound, "first_solve_cpu_s": res.cpu_seconds,
            "first_solve_wall_s": res.solve_seconds, "iterations": res.iterations,
            "primal_residual": resid, "m": r.sizes["rows (moments)"],
            "largest_gram": r.sizes["largest Gram"], "certified": r.certified,
            "certified_bound": cert, "backoff": r.backoff,
            "certified_over_gamma_minus_1": (cert / r.dual_bound - 1.0) if cert is not None and r.dual_bound else None}


def run_python(code: str, root: Path, timeout: float) -> dict:
    """Run ``python -c code`` in ``root`` (1 BLAS/OpenMP thread, PYTHONPATH=root), killed at
    ``timeout`` s: its stdout, stderr, wall seconds, whether it was killed, return code."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=str(root))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, cwd=root)
    try:
        out, err = proc.communicate(timeout=timeout)
        killed = False
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        killed = True
    # communicate() reaped the child: its rusage is in RUSAGE_CHILDREN deltas; measure that way
    return {"out": out.decode(errors="replace"), "err": err.decode(errors="replace"),
            "wall_s": time.perf_counter() - t0, "killed": killed, "rc": proc.returncode}


def run_child(problem, order, backend, timeout) -> dict:
    code = (f"import json,sys; sys.path.insert(0,{str(HERE)!r}); from solvers_csdp_dsdp import child; "
            f"print('RESULT '+json.dumps(child({problem!r},{order},{backend!r})))")
    return run_python(code, ROOT, timeout)


def main(argv=None):
    import resource

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="vdp2:3,vdp2:4,vdp2:5,cubic4:3,cubic4:4")
    ap.add_argument("--backends", default="clarabel,sdpa,csdp,dsdp")
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--clarabel-max-gram", type=int, default=70)
    ap.add_argument("--tag", default="solvers_csdp_dsdp")
    ap.add_argument("--report", nargs="+", metavar="JSON",
                    help="only write results/<tag>.md from these result files' rows (no solves)")
    a = ap.parse_args(argv)
    if a.report:
        rows = [r for f in a.report for r in json.loads(Path(f).read_text())["rows"]]
        (HERE / "results" / f"{a.tag}.json").write_text(json.dumps({"cases": "merged: " + ", ".join(a.report),
                                                                    "rows": rows}, indent=1))
        write_report(rows, a.tag)
        return
    sys.path.insert(0, str(HERE))
    from problems import PROBLEMS

    from sosvv.problemfile import load_problem
    from sosvv.relaxation.sos import SOSRelaxation

    rows = []
    out_json = HERE / "results" / f"{a.tag}.json"
    for case in a.cases.split(","):
        problem, order = case.split(":")
        order = int(order)
        prob = PROBLEMS[problem]() if problem in PROBLEMS else load_problem(ROOT / "examples" / f"{problem}.toml")[0]
        G = SOSRelaxation(prob.normalized, order).program.summary()["largest Gram"]
        for be in a.backends.split(","):
            row = {"problem": problem, "order": order, "backend": be}
            if be == "clarabel" and G > a.clarabel_max_gram:
                row["skipped"] = f"Gram {G} > {a.clarabel_max_gram}"
                rows.append(row)
                continue
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            rc = run_child(problem, order, be, a.timeout)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            row["cpu_s"] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            row["wall_s"] = rc["wall_s"]
            res = [ln for ln in rc["out"].splitlines() if ln.startswith("RESULT ")]
            if res:
                row.update(json.loads(res[-1][7:]))
            else:
                row["error"] = ("killed at timeout" if rc["killed"] else
                                " | ".join(rc["err"].strip().splitlines()[-2:]))
            rows.append(row)
            print(json.dumps(row), flush=True)
            out_json.write_text(json.dumps({"cases": a.cases, "rows": rows}, indent=1))
    write_report(rows, a.tag)


def write_report(rows: list, tag: str) -> None:
    # relative differences against CSDP's gamma*
    ref = {(r["problem"], r["order"]): r.get("gamma_star") for r in rows if r["backend"] == "csdp"}
    lines = ["| problem | d | m | Gram | back-end | status | gamma* (dual) | moment bound | rel. diff vs CSDP: dual / moment | "
             "first solve CPU s | run CPU s | peak MB | certified/gamma* - 1 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g = ref.get((r["problem"], r["order"]))
        gs = r.get("gamma_star")
        mb = r.get("moment_bound")
        rel = (f"{(gs - g) / abs(g):.1e} / {(mb - g) / abs(g):.1e}"
               if (g and gs is not None and mb is not None) else "")
        gs = f"{gs:.10g}" if gs is not None else None
        c = r.get("certified_over_gamma_minus_1")
        st = r.get("skipped") or r.get("error") or r.get("status")
        if "cpu_s" not in r:  # skipped
            lines.append(f"| {r['problem']} | {r['order']} | | | {r['backend']} | {st} | | | | | | | |")
            continue
        lines.append(f"| {r['problem']} | {r['order']} | {r.get('m', '')} | {r.get('largest_gram', '')} | "
                     f"{r['backend']} | {st} | {gs if gs is not None else ''} | {'' if mb is None else f'{mb:.10g}'} | "
                     f"{rel} | {r.get('first_solve_cpu_s', 0):.3g} | {r.get('cpu_s', 0):.3g} | "
                     f"{r.get('peak_mb', 0):.0f} | "
                     f"{'' if c is None else f'{c:.1e} '}({r.get('certified') or 'not run'}) |")
    md = "\n".join(lines) + "\n"
    (HERE / "results" / f"{tag}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
