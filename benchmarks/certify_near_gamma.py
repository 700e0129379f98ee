"""How far above the solver's gamma* the certificate is proved: ``certified/gamma* - 1`` (issue 12 item 3).

Usage (from the repository root; one case at a time, each in its own child process
with 1 BLAS/OpenMP thread and a wall cap)::

    nice python benchmarks/certify_near_gamma.py --tag after               # this checkout
    nice python benchmarks/certify_near_gamma.py --tag before --root /work/main
    nice python benchmarks/certify_near_gamma.py --cases vdp2:4,cubic1d:3 --tag quick
    nice python benchmarks/certify_near_gamma.py --cases vdp2:3 --solver clarabel \
        --setting preset=default --tag clarabel_default      # solver settings compared

``--root`` is the checkout whose ``sosvv`` is imported (PYTHONPATH), so the same script
measures an older version of the code. Each case runs ``sosvv.bound.bound(problem,
order)`` with every default (``solver="auto"``, the default certification ladder and
solver settings) and records gamma* (the first solve's dual bound), the checker's
proved bound, ``certified/gamma* - 1``, which attempt was kept (``attempt``: the first
solve's own Gram matrices, a relative back-off, or an absolute floor; older code has no
``attempt`` field and reports its back-off), the solver, and the child's CPU seconds and
peak MB (``getrusage`` of the child and its grandchildren). Results:
``benchmarks/results/certify_<tag>.json`` and ``.md``.

Cases: the bundled examples at the orders ``certificates/sources.toml`` uses for their
terminal-cost certificates (the others at their problem file's first order), vdp2
d=3..5, cubic4 d=3..4 (``benchmarks/problems.py``) and the F-16 case-1 LQR problem file
at order 3.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

CASES = [
    ("cubic1d", 3), ("cubic1d", 4), ("piecewise2", 3), ("vdp2", 4),
    ("pendulum-sin", 2), ("pendulum-uncertain", 2), ("sin1d", 2), ("prajna", 2),
    ("vdp2", 3), ("vdp2", 5), ("cubic4", 3), ("cubic4", 4), ("f16-case1-lqr", 3),
]


def child(problem: str, order: int, root: str, solver: str = "auto", settings=None) -> dict:
    sys.path.insert(0, str(HERE))
    from problems import PROBLEMS

    from sosvv.bound import bound
    from sosvv.problemfile import load_problem

    if problem in PROBLEMS:
        prob = PROBLEMS[problem]()
    elif problem.startswith("f16-"):
        prob = load_problem(Path(root) / "sosvv" / "f16" / "data" / f"{problem}.toml")[0]
    else:
        prob = load_problem(Path(root) / "examples" / f"{problem}.toml")[0]
    t0 = time.perf_counter()
    r = bound(prob, order, solver=solver, settings=settings or None)
    wall = time.perf_counter() - t0
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cert = r.certified_bound
    excess = (cert / r.dual_bound - 1.0) if cert is not None and r.dual_bound > 0 else None
    attempt = getattr(r, "attempt", None)
    if attempt is None:  # code without the first-solve attempt: name the kept rung
        attempt = (f"floor {r.floor:g}" if getattr(r, "floor", None) is not None else
                   f"back-off {r.backoff:g}" if r.backoff is not None else "first-solve")
    return {"solver": r.result.solver, "status": r.status.value, "gamma_star": r.dual_bound,
            "moment_bound": r.moment_bound, "certified": r.certified, "certified_bound": cert,
            "certified_over_gamma_minus_1": excess, "attempt": attempt,
            "largest_gram": r.sizes["largest Gram"], "m": r.sizes["rows (moments)"],
            "first_solve_cpu_s": r.result.cpu_seconds, "bound_wall_s": wall,
            "iterations": r.result.iterations, "settings": settings or {},
            "cpu_s": me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime,
            "peak_mb": max(me.ru_maxrss, kids.ru_maxrss) / 1024.0}


def run_child(problem: str, order: int, root: Path, timeout: float, solver: str = "auto",
              settings=None) -> dict:
    code = (f"import json,sys; sys.path.insert(0,{str(HERE)!r}); from certify_near_gamma import child; "
            f"print('RESULT '+json.dumps(child({problem!r},{order},{str(root)!r},{solver!r},"
            f"{settings!r})))")
    from solvers_csdp_dsdp import run_python

    ran = run_python(code, root, timeout)
    row = {"problem": problem, "order": order, "wall_s": ran["wall_s"]}
    for line in ran["out"].splitlines():
        if line.startswith("RESULT "):
            row.update(json.loads(line[7:]))
            return row
    tail = ran["err"].strip().splitlines()[-1:] or [""]
    row["error"] = f"killed at the {timeout:g} s cap" if ran["killed"] else f"rc {ran['rc']}: {tail[0]}"
    return row


def _f(v, spec):
    return "" if v is None else format(v, spec)


def table(rows: list[dict]) -> str:
    head = ("| problem | d | solver | Gram | gamma* | certified | certified/gamma* - 1 | kept attempt "
            "| first solve CPU s (iterations) | run CPU s | peak MB |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['problem']} | {r['order']} | | | | {r['error']} | | | | | |")
            continue
        cert = _f(r["certified_bound"], ".10g") or f"({r['certified']})"
        lines.append(
            f"| {r['problem']} | {r['order']} | {r['solver']} | {r['largest_gram']} "
            f"| {r['gamma_star']:.10g} | {cert} | {_f(r['certified_over_gamma_minus_1'], '.1e')} "
            f"| {r['attempt']} | {r['first_solve_cpu_s']:.3g} ({r.get('iterations')}) | {r['cpu_s']:.3g} | {r['peak_mb']:.0f} |")
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(ROOT), help="checkout whose sosvv is measured")
    ap.add_argument("--cases", help="comma-separated problem:order (default: all)")
    ap.add_argument("--tag", required=True)
    ap.add_argument("--timeout", type=float, default=600.0, help="wall cap per case (s)")
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                    help="a solver setting (number or text), repeatable")
    a = ap.parse_args(argv)
    settings = {}
    for kv in a.setting:
        k, _, v = kv.partition("=")
        try:
            settings[k] = int(v) if v.lstrip("-").isdigit() else float(v)
        except ValueError:
            settings[k] = v
    cases = CASES if not a.cases else [(c.split(":")[0], int(c.split(":")[1]))
                                       for c in a.cases.split(",")]
    rows = []
    out = HERE / "results" / f"certify_{a.tag}"
    for prob, d in cases:
        row = run_child(prob, d, Path(a.root), a.timeout, a.solver, settings)
        row["root"] = a.root
        rows.append(row)
        print(json.dumps(row), flush=True)
        out.with_suffix(".json").write_text(json.dumps(rows, indent=1) + "\n")
        out.with_suffix(".md").write_text(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
