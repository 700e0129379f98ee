"""Build time, solve time, peak memory and bound per relaxation order.

Usage (from the repository root; see benchmarks/README.md)::

    nice python benchmarks/bench_core.py --quick            # orders 1..3
    nice python benchmarks/bench_core.py --orders 1-4       # everything up to 4
    nice python benchmarks/bench_core.py --problems cubic4 --orders 5 --backends sdpa \\
        --no-peers --timeout 900                            # the order-5 target

Every measurement runs in its own child process (``--child``), so the peak
memory (the child's ``ru_maxrss``) belongs to that build or solve alone; a
baseline child that only imports sosvv and builds is measured in the same run.
Tables print the ratios against baselines measured in the same run:

- build / solve (direct sparse build vs the solve; target <= 5 %),
- each peer's build time / sosvv's direct build time (cvxpy vectorised =
  sosvv's ``cvxpy`` back-end model, cvxpy by hand, SumOfSquares),
- SDPA solve time / Clarabel solve time.

Results go to ``benchmarks/results/<tag>.json`` and ``<tag>.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

CLARABEL_MAX_GRAM = 70  # Clarabel's KKT needs ~52 B x sum (N(N+1)/2)^2: 126 -> 3.2 GB, 252 -> >20 GB


# ------------------------------------------------------------------ child side
def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _relaxation(problem: str, order: int):
    from problems import PROBLEMS

    from sosvv.relaxation.sos import SOSRelaxation

    prob = PROBLEMS[problem]().normalized
    t0 = time.perf_counter()
    rel = SOSRelaxation(prob, order)
    return prob, rel, time.perf_counter() - t0


def _partial(out: dict) -> None:
    """Print what is measured so far: kept by the parent if a later step times out."""
    print("RESULT " + json.dumps({**out, "peak_mb": _peak_mb()}), flush=True)


def child(task: dict) -> dict:
    kind, problem, order = task["kind"], task["problem"], task["order"]
    out: dict = {}
    if kind == "baseline":
        import sosvv.solvers.base  # noqa: F401

        out["peak_mb"] = _peak_mb()
        return out
    from sosvv.errors import OrderError

    try:
        prob, rel, build_s = _relaxation(problem, order)
    except OrderError as e:
        return {"skipped": f"order too low: {e}"}
    s = rel.program.summary()
    out.update(m=s["rows (moments)"], columns=s["columns"], nnz=s["nonzeros"],
               largest_gram=s["largest Gram"], blocks=s["psd blocks"], build_s=build_s)
    if kind == "build":
        reps = [build_s]
        while sum(reps) < 1.0 and len(reps) < 20:  # repeat fast builds; report the minimum
            reps.append(_relaxation(problem, order)[2])
        out["build_s"] = min(reps)
        out["build_reps"] = len(reps)
    elif kind == "solve":
        from sosvv.solvers.base import solve

        res = solve(rel.program, task["backend"], settings=task.get("settings") or {})
        # res.cpu_seconds already includes a child process's own CPU (solvers.base.solve)
        out["solver_info"] = {k: v for k, v in res.info.items() if isinstance(v, (int, float, str, bool))}
        out.update(solve_s=res.solve_seconds, cpu_s=res.cpu_seconds, status=res.status.value,
                   raw_status=res.raw_status, iterations=res.iterations,
                   bound=res.primal_objective, moment_bound=res.dual_objective,
                   solver_version=res.solver_version)
    elif kind == "cvxpy_vec":
        import cvxpy as cp

        from sosvv.solvers.cvxpy_backend import build

        t0 = time.perf_counter()
        model, _, _ = build(rel.program)
        t1 = time.perf_counter()
        model.get_problem_data(cp.CLARABEL)
        out.update(model_s=t1 - t0, compile_s=time.perf_counter() - t1)
        out["peer_build_s"] = out["model_s"] + out["compile_s"]
    elif kind == "cvxpy_hand":
        import cvxpy as cp
        from peers import cvxpy_by_hand

        t0 = time.perf_counter()
        model, gamma = cvxpy_by_hand(prob, order)
        t1 = time.perf_counter()
        model.get_problem_data(cp.CLARABEL)
        out.update(model_s=t1 - t0, compile_s=time.perf_counter() - t1)
        out["peer_build_s"] = out["model_s"] + out["compile_s"]
        if task.get("validate"):
            _partial(out)
            try:
                model.solve(solver=cp.CLARABEL)
                out["peer_bound"] = float(gamma.value)
            except Exception as e:  # noqa: BLE001 - recorded, not hidden
                out["peer_solve_error"] = f"{type(e).__name__}: {e}"[:200]
    elif kind == "sumofsquares":
        try:
            import SumOfSquares  # noqa: F401
            from peers import sumofsquares_model
        except ImportError as e:
            return {"skipped": f"SumOfSquares not importable: {e}"}
        t0 = time.perf_counter()
        model, gamma = sumofsquares_model(prob, order)
        out["peer_build_s"] = out["model_s"] = time.perf_counter() - t0
        if task.get("validate"):
            _partial(out)
            t1 = time.perf_counter()
            try:
                model.solve(solver="cvxopt")
                out["peer_bound"] = float(gamma.value)
            except Exception as e:  # noqa: BLE001 - recorded, not hidden
                out["peer_solve_error"] = f"{type(e).__name__}: {e}"[:200]
            out["peer_solve_s"] = time.perf_counter() - t1  # includes picos' own reformulation
    else:
        raise ValueError(kind)
    out["peak_mb"] = max(_peak_mb(), resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)
    return out


# ----------------------------------------------------------------- parent side
def run_child(task: dict, timeout: float) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(task)]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired as e:
        partial = _last_result(e.stdout)
        note = f"timeout after {timeout:.0f} s"
        if partial is None:
            return {**task, "error": note}
        return {**task, **partial, "peer_solve_error": note + " (validation solve)"}
    wall = time.perf_counter() - t0
    res = _last_result(p.stdout)
    if res is not None and (p.returncode == 0 or "peer_build_s" in res):
        if p.returncode != 0:
            res["peer_solve_error"] = _tail(p.stderr)
        return {**task, **res, "child_wall_s": wall}
    return {**task, "error": f"exit {p.returncode}: {_tail(p.stderr or p.stdout)}"}


def _tail(text: str) -> str:
    return " | ".join((text or "").strip().splitlines()[-2:])[:200]


def _last_result(stdout) -> dict | None:
    if isinstance(stdout, bytes):
        stdout = stdout.decode(errors="replace")
    for line in reversed((stdout or "").splitlines()):
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return None


def parse_orders(s: str) -> list[int]:
    if "-" in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in s.split(",")]


def fmt(v, spec=".3g"):
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="orders 1..3 only")
    ap.add_argument("--orders", default="1-5")
    ap.add_argument("--problems", default="cubic3,cubic4")
    ap.add_argument("--backends", default="clarabel,sdpa")
    ap.add_argument("--peers", default="cvxpy_vec,cvxpy_hand,sumofsquares",
                    help="comma list of peer builders (cvxpy_vec, cvxpy_hand, sumofsquares)")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--sdpa-threads", type=int, default=None,
                    help="SDPA numThreads (default: the adapter's, 1; more run in a fresh process)")
    ap.add_argument("--clarabel-max-gram", type=int, default=CLARABEL_MAX_GRAM)
    ap.add_argument("--timeout", type=float, default=600.0, help="per solve child, seconds")
    ap.add_argument("--peer-timeout", type=float, default=120.0, help="per peer build child, seconds")
    ap.add_argument("--validate-max-gram", type=int, default=35,
                    help="solve the peer models too (check the bound) while the Gram is at most this")
    ap.add_argument("--tag", default=None, help="results file name (default from the options)")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        res = child(json.loads(a.child))
        print("RESULT " + json.dumps(res), flush=True)
        return 0

    orders = [o for o in parse_orders(a.orders) if not a.quick or o <= 3]
    problems = a.problems.split(",")
    backends = [b for b in a.backends.split(",") if b]
    peers = [] if a.no_peers else [p for p in a.peers.split(",") if p]
    tag = a.tag or ("quick" if a.quick else f"{'-'.join(problems)}_d{orders[0]}-{orders[-1]}"
                    f"_{'-'.join(backends)}{'' if peers else '_nopeers'}")
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    print(f"sosvv benchmark {tag}: problems {problems}, orders {orders}, backends {backends}, "
          f"peers {peers}; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}", flush=True)

    baseline = run_child({"kind": "baseline", "problem": "", "order": 0}, 120)
    rows = []
    for problem in problems:
        skip_peer: set = set()
        for d in orders:
            row = {"problem": problem, "order": d}
            b = run_child({"kind": "build", "problem": problem, "order": d}, a.timeout)
            if "skipped" in b or "error" in b:
                row["note"] = b.get("skipped") or b.get("error")
                rows.append(row)
                print(f"{problem} d={d}: {row['note']}", flush=True)
                continue
            row.update({k: b[k] for k in ("m", "columns", "nnz", "largest_gram", "blocks", "build_s")})
            row["build_peak_mb"] = b["peak_mb"]
            row["solves"] = {}
            for be in backends:
                if be == "clarabel" and b["largest_gram"] > a.clarabel_max_gram:
                    row["solves"][be] = {"note": f"not run: Gram {b['largest_gram']} > "
                                                 f"{a.clarabel_max_gram} (KKT memory ~N^4)"}
                    continue
                st = {"numThreads": a.sdpa_threads} if be == "sdpa" and a.sdpa_threads else {}
                r = run_child({"kind": "solve", "problem": problem, "order": d, "backend": be,
                               "settings": st}, a.timeout)
                row["solves"][be] = r
                print(f"{problem} d={d} {be}: " + (r.get("error") or
                      f"{r['status']} bound {r['bound']:.7g} solve {r['solve_s']:.2f} s "
                      f"cpu {r['cpu_s']:.2f} s peak {r['peak_mb']:.0f} MB"), flush=True)
            row["peers"] = {}
            for pe in peers:
                if pe in skip_peer:
                    row["peers"][pe] = {"note": "skipped: timed out at a lower order"}
                    continue
                task = {"kind": pe, "problem": problem, "order": d,
                        "validate": b["largest_gram"] <= a.validate_max_gram}
                r = run_child(task, a.peer_timeout)
                if "timeout" in r.get("error", ""):  # the build itself did not finish
                    skip_peer.add(pe)
                row["peers"][pe] = r
                print(f"{problem} d={d} peer {pe}: " + (r.get("error") or r.get("skipped") or
                      f"build {r['peer_build_s']:.2f} s = {r['peer_build_s'] / row['build_s']:.0f}x "
                      f"direct" + (f", bound {r['peer_bound']:.7g}" if "peer_bound" in r else "")
                      + (f", validation solve failed: {r['peer_solve_error']}"
                         if "peer_solve_error" in r else "")),
                      flush=True)
            rows.append(row)

    meta = {"tag": tag, "started_utc": started, "argv": sys.argv[1:], "python": platform.python_version(),
            "machine": platform.machine(), "cpus": os.cpu_count(), "baseline_peak_mb": baseline.get("peak_mb"),
            "load_at_end": os.getloadavg()[0]}
    md = report(rows, backends, peers, meta)
    print("\n" + md)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{tag}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    (out / f"{tag}.md").write_text(md)
    print(f"wrote {out / (tag + '.json')} and .md")
    return 0


def report(rows, backends, peers, meta) -> str:
    L = [f"# sosvv benchmark `{meta['tag']}`", "",
         (f"Run {meta['started_utc']}, Python {meta['python']}, {meta['cpus']} CPUs (shared machine; "
          f"load at end {meta['load_at_end']:.2f}). Command: `python benchmarks/bench_core.py "
          f"{' '.join(meta['argv'])}`. Baseline child (imports only) peak memory: "
          f"{fmt(meta['baseline_peak_mb'], '.0f')} MB."), "",
         "## Build and solve per order", "",
         ("| problem | d | m | largest Gram | build s | back-end | status | bound (gamma) | solve s "
          "| CPU s | peak MB | build/solve | vs Clarabel |"),
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "note" in r:
            L.append(f"| {r['problem']} | {r['order']} | | | | | {r['note'][:60]} | | | | | | |")
            continue
        cl = r["solves"].get("clarabel", {})
        for be in backends:
            s = r["solves"].get(be, {})
            if "note" in s or "error" in s:
                L.append(f"| {r['problem']} | {r['order']} | {r['m']} | {r['largest_gram']} | "
                         f"{fmt(r['build_s'])} | {be} | {s.get('note') or s.get('error')} | | | | | | |")
                continue
            ratio = s["solve_s"] / cl["solve_s"] if be != "clarabel" and "solve_s" in cl else None
            L.append(f"| {r['problem']} | {r['order']} | {r['m']} | {r['largest_gram']} | "
                     f"{fmt(r['build_s'])} | {be} | {s['status']} ({s['raw_status']}) | "
                     f"{s['bound']:.7g} | {fmt(s['solve_s'])} | {fmt(s['cpu_s'])} | "
                     f"{fmt(s['peak_mb'], '.0f')} | {100 * r['build_s'] / s['solve_s']:.2g} % | "
                     f"{fmt(ratio, '.2f') + 'x' if ratio else '-'} |")
    if peers:
        L += ["", "## Building the same program with other tools (ratio = their build / sosvv's direct build)",
              "", "| problem | d | direct build s | " + " | ".join(peers) + " |",
              "|---|---|---|" + "---|" * len(peers)]
        for r in rows:
            if "note" in r:
                continue
            cells = []
            for pe in peers:
                p = r["peers"].get(pe, {})
                if "peer_build_s" in p:
                    c = f"{p['peer_build_s']:.3g} s ({p['peer_build_s'] / r['build_s']:.0f}x)"
                    if "peer_bound" in p:
                        c += f", bound {p['peer_bound']:.6g}"
                    if "peer_solve_error" in p:
                        c += f", its solve failed ({p['peer_solve_error'][:40]})"
                    cells.append(c)
                else:
                    cells.append(str(p.get("note") or p.get("error") or p.get("skipped") or "-")[:60])
            L.append(f"| {r['problem']} | {r['order']} | {fmt(r['build_s'])} | " + " | ".join(cells) + " |")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    sys.exit(main())
