"""Free variables split (or native) vs eliminated, per back-end (issue 12 item 2).

Usage (from the repository root)::

    nice python benchmarks/solvers_forms.py                                   # the default cases
    nice python benchmarks/solvers_forms.py --cases vdp2:3,cubic4:2 --backends csdp --forms eliminate \\
        --v-degrees uniform,lie --tag solvers_forms_lie
    python benchmarks/solvers_forms.py --report results/a.json results/b.json   # merge, no solves

Each (problem, order, v-degree rule, back-end, form) builds the SOS program and
solves it ONCE (the first solve: the dual bound gamma* = c'x and, from the same
solve, the moment bound b'y) in its own child process with 1 BLAS/OpenMP
thread, one child at a time. ``form`` is the ``free`` setting of
:func:`sosvv.solvers.base.solve`: ``native`` = the adapter's own handling
(CSDP/DSDP: split x_f = x_+ - x_- in an LP block; SDPA: sdpap's split;
Clarabel: free variables), ``eliminate`` = :class:`sosvv.solvers.reductions.
FreeElimination`. Per row: solve CPU s (sosvv's process plus the solver child,
``os.wait4``), solve wall s, peak MB of the child tree, iterations, status,
gamma*, moment bound, residual max|Ax - b| of the returned x, and the relative
difference of gamma* to the reference: ``--reference FILE`` (a JSON object
``{"vdp2:3": value, ...}``, e.g. GloptiPoly + SeDuMi's bound from the peer run),
else CSDP's eliminated-form gamma* of the same case. Results:
``benchmarks/results/<tag>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_CASES = "vdp2:3,vdp2:4,vdp2:5,vdp2:6,cubic4:3,cubic4:4,cubic4:5"


def load(problem: str):
    sys.path.insert(0, str(HERE))
    from problems import PROBLEMS

    from sosvv.problemfile import load_problem

    return PROBLEMS[problem]() if problem in PROBLEMS else load_problem(ROOT / "examples" / f"{problem}.toml")[0]


def child(problem: str, order: int, vdeg: str, backend: str, form: str) -> dict:
    import numpy as np

    from sosvv.relaxation.sos import SOSRelaxation
    from sosvv.solvers.base import solve

    t0 = time.process_time()
    relax = SOSRelaxation(load(problem).normalized, order, vdeg)
    build = time.process_time() - t0
    P = relax.program
    res = solve(P, backend, settings={"free": form})
    x = res.x
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"status": res.status.value, "raw_status": res.raw_status,
            "gamma_star": res.primal_objective, "moment_bound": res.dual_objective,
            "solve_cpu_s": res.cpu_seconds, "solve_wall_s": res.solve_seconds,
            "build_cpu_s": build, "iterations": res.iterations,
            "peak_mb": max(me.ru_maxrss, kids.ru_maxrss) / 1024.0,
            "residual": float(np.abs(P.A @ x - P.b).max()) if x is not None else None,
            "m": P.A.shape[0], "largest_gram": max(P.cones.psd), "free": P.cones.free,
            "free_variables": res.info.get("free_variables"),
            "reduced_rows": res.info.get("reduced_rows"), "reduced_nonzeros": res.info.get("reduced_nonzeros"),
            "nonzeros": int(P.A.nnz)}


def run_child(args: tuple, timeout: float) -> dict:
    code = (f"import json,sys; sys.path.insert(0,{str(HERE)!r}); from solvers_forms import child; "
            f"print('RESULT '+json.dumps(child(*{args!r})))")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, cwd=ROOT, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        killed = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the child and its solver grandchild
        out, err = proc.communicate()
        killed = True
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    row = {"process_wall_s": time.perf_counter() - t0,
           "process_cpu_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
           "load_after": open("/proc/loadavg").read().split()[0]}
    res = [ln for ln in out.decode(errors="replace").splitlines() if ln.startswith("RESULT ")]
    if res:
        row.update(json.loads(res[-1][7:]))
    else:
        row["error"] = (f"killed at the {timeout:g} s cap" if killed else
                        " | ".join(err.decode(errors="replace").strip().splitlines()[-2:]))
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=DEFAULT_CASES)
    ap.add_argument("--backends", default="csdp,dsdp,sdpa,clarabel")
    ap.add_argument("--forms", default="native,eliminate")
    ap.add_argument("--v-degrees", default="uniform")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--clarabel-max-gram", type=int, default=56)
    ap.add_argument("--reference", help="JSON {\"problem:d\": best-known gamma*}")
    ap.add_argument("--tag", default="solvers_forms")
    ap.add_argument("--report", nargs="+", metavar="JSON",
                    help="merge these result files, a later file's row replacing an earlier one of the "
                    "same case (no solves)")
    a = ap.parse_args(argv)
    ref = json.loads(Path(a.reference).read_text()) if a.reference else {}
    out_json = HERE / "results" / f"{a.tag}.json"
    if a.report:
        # a later file's row replaces an earlier one of the same case (a re-run)
        merged: dict = {}
        for f in a.report:
            for r in json.loads(Path(f).read_text())["rows"]:
                key = (r["problem"], r["order"], r.get("v_degree", "uniform"), r["backend"], r["form"])
                merged[key] = r  # (keeps the first one's place in the table)
        rows = list(merged.values())
        out_json.write_text(json.dumps({"merged": a.report, "reference": ref, "rows": rows}, indent=1))
        write_report(rows, a.tag, ref)
        return
    from sosvv.relaxation.sos import SOSRelaxation

    rows = []
    for case in a.cases.split(","):
        problem, order = case.split(":")
        order = int(order)
        for vdeg in a.v_degrees.split(","):
            G = max(SOSRelaxation(load(problem).normalized, order, vdeg).program.cones.psd)
            for be in a.backends.split(","):
                for form in a.forms.split(","):
                    row = {"problem": problem, "order": order, "v_degree": vdeg, "backend": be, "form": form}
                    if be == "clarabel" and G > a.clarabel_max_gram:
                        row["skipped"] = f"Gram {G} > {a.clarabel_max_gram} (KKT memory ~ Gram^4)"
                    else:
                        row.update(run_child((problem, order, vdeg, be, form), a.timeout))
                    rows.append(row)
                    print(json.dumps(row), flush=True)
                    out_json.write_text(json.dumps({"cases": a.cases, "reference": ref, "rows": rows}, indent=1))
    write_report(rows, a.tag, ref)


def write_report(rows: list, tag: str, ref: dict) -> None:
    csdp = {(r["problem"], r["order"], r.get("v_degree", "uniform")): r.get("gamma_star") for r in rows
            if r["backend"] == "csdp" and r.get("form") == "eliminate" and r.get("status") == "optimal"}
    lines = ["| problem | d | v | m | Gram | back-end | free variables | status | iterations | "
             "solve CPU s | solve wall s | peak MB | gamma* (dual) | moment bound | rel. diff vs ref. | "
             "residual |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        key = (r["problem"], r["order"], r.get("v_degree", "uniform"))
        g = ref.get(f"{r['problem']}:{r['order']}") if key[2] == "uniform" else None
        g = g if g is not None else csdp.get(key)
        gs, mb = r.get("gamma_star"), r.get("moment_bound")
        rel = f"{(gs - g) / abs(g):.1e}" if g and gs is not None and gs == gs else ""
        st = r.get("skipped") or r.get("error") or r.get("status")

        def f(k, fmt):
            v = r.get(k)
            return "" if v is None else format(v, fmt)

        lines.append(f"| {r['problem']} | {r['order']} | {key[2]} | {f('m', 'd')} | {f('largest_gram', 'd')} | "
                     f"{r['backend']} | {r['form']} | {st} | {f('iterations', 'd')} | {f('solve_cpu_s', '.3g')} | "
                     f"{f('solve_wall_s', '.3g')} | {f('peak_mb', '.0f')} | {f('gamma_star', '.10g')} | "
                     f"{f('moment_bound', '.10g')} | {rel} | {f('residual', '.1e')} |")
    src = ("GloptiPoly 3.9 + SeDuMi 1.3.8 (benchmarks/results/peers_side_by_side.md) where given, else "
           "CSDP with free variables eliminated")
    md = (f"# Free-variable handling per back-end (`{tag}`)\n\nReference value: {src}.\n\n"
          + "\n".join(lines) + "\n")
    (HERE / "results" / f"{tag}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
