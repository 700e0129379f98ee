"""Splitting versus raising the order (issue 13): certified bound, time and memory.

Usage (from the repository root; one solve at a time, each in its own child process)::

    nice python benchmarks/splitting.py                       # the recorded run
    nice python benchmarks/splitting.py --only vdp2 --timeout 300
    nice python benchmarks/splitting.py --tag splitting_here

Every row is one call of :func:`sosvv.bound.bound` with ``certify=True``: the SOS solve,
the margin re-solve(s) and the independent checker (levels A and B) in memory, so
"certified" is the checker's proved bound and the seconds are the whole pipeline a user
waits for.  ``auto`` rows run :func:`sosvv.autosplit.auto_split` (all its trial solves
count).  Per row: wall seconds, CPU seconds (the child's and its solver subprocesses',
e.g. CSDP) and peak memory (``ru_maxrss``, the larger of the child and its largest
subprocess) of the child, which is killed after ``--timeout`` seconds (600 by default).  Solver: auto
(Clarabel up to Gram 35, then SDPA/CSDP), the same rule for every row.

Results: ``benchmarks/results/<tag>.json`` (everything) and ``<tag>.md`` (the tables).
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
ROOT = HERE.parent

# (problem, order, split): split None = unsplit, a dict = make_split(**dict),
# "auto:N" = auto_split(rule="occupation") with at most N pieces (bisections ranked by the
# occupation measure), "auto-sens:N" = auto_split(rule="sensitivity"): the same, and the
# break points moved by d gamma*/d break (the search `--split auto` runs)
RUNS = [
    ("vdp2", 2, None), ("vdp2", 3, None), ("vdp2", 4, None),
    ("vdp2", 2, {"time": 2}), ("vdp2", 2, {"time": 4}),
    ("vdp2", 2, {"states": {"x2": 2}}), ("vdp2", 2, {"time": 2, "states": {"x2": 2}}),
    ("vdp2", 2, {"time": 2, "states": {"x1": 2, "x2": 2}}), ("vdp2", 2, "auto:8"),
    ("vdp2", 3, {"time": 2}), ("vdp2", 3, {"states": {"x2": 2}}),
    ("vdp2", 3, {"time": 2, "states": {"x2": 2}}),
    ("cubic4", 2, None), ("cubic4", 3, None), ("cubic4", 4, None),
    ("cubic4", 2, {"time": 2}), ("cubic4", 2, {"time": 4}),
    ("cubic4", 2, {"states": {"x1": 2}}), ("cubic4", 2, {"time": 2, "states": {"x1": 2}}),
    ("cubic4", 2, "auto:8"), ("cubic4", 3, {"time": 2}),
    ("f16-case1-lqr", 2, None), ("f16-case1-lqr", 3, None),
    ("f16-case1-lqr", 2, {"time": 4}), ("f16-case1-lqr", 2, {"time": 8}),
    ("f16-case1-lqr", 2, {"time": 4, "states": {"alpha": 2}}),
    ("f16-case1-lqr", 2, "auto:8"),
    # issue 13's goal table: unsplit orders 3-5 beside splits at orders 2-3
    ("vdp2", 5, None), ("vdp2", 3, {"time": 4}),
    ("cubic4", 3, {"time": 4}), ("cubic4", 2, {"time": 8}),
    ("f16-case1-lqr", 3, {"time": 2}), ("f16-case1-lqr", 3, {"time": 4}),
    ("f16-case2-lqr", 2, None), ("f16-case2-lqr", 3, None),
    ("f16-case2-lqr", 2, {"time": 4}), ("f16-case2-lqr", 2, {"time": 4, "states": {"alpha": 2}}),
    ("vdp2", 2, "auto-sens:8"), ("f16-case1-lqr", 2, "auto-sens:8"), ("vdp2", 3, "auto-sens:4"),
    ("f16-case2-lqr", 2, "auto-sens:8"), ("f16-case2-lqr", 3, {"time": 2}),
    ("f16-case1-lqr", 3, {"time": 8}),
    ("cubic4", 2, "auto-sens:8"), ("f16-case2-lqr", 2, "auto:8"),
    ("f16-case1-lqr", 3, {"states": {"alpha": 2}}), ("f16-case2-lqr", 3, {"time": 4}),
    # order 4 per piece (Gram 70 instead of order 5's 126): case 1 beats the unsplit order 5
    ("f16-case1-lqr", 4, {"time": 2}), ("f16-case1-lqr", 4, {"time": 4}),
    ("f16-case2-lqr", 4, {"time": 2}),
]


def load(name: str):
    if name == "vdp2":
        from sosvv.problemfile import load_problem

        return load_problem(ROOT / "examples" / "vdp2.toml")[0]
    if name.startswith("f16"):
        from sosvv.problemfile import load_problem

        return load_problem(ROOT / "sosvv" / "f16" / "data" / f"{name}.toml")[0]
    sys.path.insert(0, str(HERE))
    from problems import PROBLEMS

    return PROBLEMS[name]()


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def child(spec: dict) -> dict:
    from sosvv.bound import bound
    from sosvv.split import make_split

    prob = load(spec["problem"])
    base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # after imports
    t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
    split = spec["split"]
    out = {}
    if isinstance(split, str) and split.startswith("auto"):
        from sosvv.autosplit import auto_split

        rule = "sensitivity" if split.startswith("auto-sens") else "occupation"
        res = auto_split(prob, spec["order"], max_pieces=int(split.split(":")[1]), rule=rule)
        best = res.best
        r, sp_ = best.result, best.split
        out["auto_steps"] = [{"what": s.what, "pieces": s.split.npieces,
                              "dual_bound": s.result.dual_bound,
                              "certified_bound": s.result.certified_bound,
                              "seconds": s.seconds,
                              "tried": [{"what": t.what, "kind": t.kind,
                                         "gamma_star": t.gamma_star, "seconds": t.seconds}
                                        for t in s.tried],
                              "sensitivity": None if s.sensitivity is None else [
                                  {"break": d.label, "per_unit": d.per_unit, "unit": d.unit,
                                   "method": d.method} for d in s.sensitivity]}
                             for s in res.steps]
        out["auto_stop"] = res.stop
    else:
        sp_ = make_split(prob, **split) if split else None
        r = bound(prob, spec["order"], split=sp_)
    out.update({
        "pieces": 1 if sp_ is None else sp_.npieces,
        "split_description": "none" if sp_ is None else sp_.describe(prob.normalized),
        "dual_bound": r.dual_bound, "certified_bound": r.certified_bound,
        "checker": r.certified, "status": r.status.value, "solver": r.result.solver,
        "largest_gram": r.sizes["largest Gram"], "rows": r.sizes["rows (moments)"],
        "psd_blocks": r.sizes["psd blocks"],
        "wall_seconds": time.perf_counter() - t0,
        # the solver subprocesses (CSDP, SDPA files) count: their CPU and their peak
        "cpu_seconds": time.process_time() - c0 + _children_cpu() - k0,
        "peak_rss_mb": max(resource.getrusage(who).ru_maxrss for who in
                           (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)) / 1024.0,
        "base_rss_mb": base_rss,
    })
    return out


def run_one(spec: dict, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)],
                           capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {**spec, "error": f"timeout after {timeout:g} s",
                "wall_seconds": time.perf_counter() - t0}
    if p.returncode != 0:
        return {**spec, "error": (p.stderr.strip().splitlines() or ["?"])[-1]}
    return {**spec, **json.loads(p.stdout.strip().splitlines()[-1])}


def _f(v, fmt="{:.6g}"):
    return "-" if v is None else fmt.format(v)


def table(rows: list[dict]) -> str:
    out = []
    for prob in dict.fromkeys(r["problem"] for r in rows):
        rs = [r for r in rows if r["problem"] == prob]
        ref = {r["order"]: r for r in rs if r["split"] is None and "error" not in r}
        top = ref[max(ref)] if ref else None
        out.append(f"\n## {prob}\n")
        if top:
            out.append(f"Reference: unsplit order {top['order']}, certified "
                       f"{_f(top['certified_bound'])} in {top['wall_seconds']:.1f} s wall, "
                       f"{top['peak_rss_mb']:.0f} MB.\n")
        out.append("| order | pieces | split | certified | gamma* | solver | largest Gram | rows "
                   "| wall s | CPU s | peak MB | wall / ref | bound <= ref |")
        out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rs:
            if "error" in r:
                sp_ = "none" if r["split"] is None else json.dumps(r["split"])
                out.append(f"| {r['order']} | | {sp_} | {r['error']} | | | | | | | | | |")
                continue
            ratio = (f"{r['wall_seconds'] / top['wall_seconds']:.2f}" if top else "-")
            le = "-"
            if top and r["certified_bound"] is not None and top["certified_bound"] is not None:
                le = "yes" if r["certified_bound"] <= top["certified_bound"] else "no"
            what = r["split_description"] + (
                (" (auto, sensitivity)" if r["split"].startswith("auto-sens") else " (auto)")
                if isinstance(r["split"], str) else "")
            out.append(f"| {r['order']} | {r['pieces']} | {what} | {_f(r['certified_bound'])} | "
                       f"{_f(r['dual_bound'])} | {r['solver']} | {r['largest_gram']} | {r['rows']} "
                       f"| {r['wall_seconds']:.2f} | {r['cpu_seconds']:.2f} | "
                       f"{r['peak_rss_mb']:.0f} | {ratio} | {le} |")
    return "\n".join(out) + "\n"


GOAL_ORDER = 5  # issue 13: the unsplit order-5 certified bound in <= 1/10 of its time and memory
# the accuracy of the order-5 reference itself: cubic4's order-5 CSDP bound 0.0532785656 is
# 1.5e-7 relative above GloptiPoly + SeDuMi's order-4 bound 0.0532785573 (an order-5 optimum
# can only be lower), so a split within this of the reference reaches it to the reference's own
# accuracy; reported beside the strict test, never instead of it
NEAR_REL = 1e-7


def recorded(problem: str, order: int) -> dict | None:
    """An unsplit order too slow or too big to run here, from an earlier run's results file
    (read, not copied): certified bound (None: not certified), gamma*, CPU s, peak MB."""
    res = HERE / "results"
    if problem == "cubic4" and order == 5 and (res / "cubic4_d5_csdp.json").exists():
        # `sosvv bound benchmarks/cubic4.toml --order 5 --solver csdp --verify`, the whole process
        f = "cubic4_d5_csdp.json"
        run = json.loads((res / f).read_text())
        row = run["result"]["orders"][0]
        return {"certified_bound": row["certified_bound"], "dual_bound": row["dual_bound"],
                "cpu_seconds": run["process"]["user_s"] + run["process"]["sys_s"],
                "peak_rss_mb": run["process"]["peak_rss_mb"], "source": f,
                "note": f"CSDP, checker: {row['checker']} ({row['attempt']})"}
    if problem == "cubic4" and order == 5:
        f = "cubic4_d5_sdpa_1thread.json"
        sv = json.loads((res / f).read_text())["rows"][0]["solves"]["sdpa"]
        return {"certified_bound": None, "dual_bound": sv["bound"], "cpu_seconds": sv["cpu_s"],
                "peak_rss_mb": sv["peak_mb"], "source": f,
                "note": f"SDPA solve only ({sv['status']}), no certification run"}
    if problem in ("f16-case1-lqr", "f16-case2-lqr") and order in (4, 5):
        # the committed certificate of that entry (CSDP, `sosvv regenerate`), as
        # benchmarks/f16_table.py reports it: its proved bound, gamma*, and the CPU s / peak
        # MB of the regenerate run that made it (the whole process tree)
        f = "f16_table.json"
        case = int(problem[8])
        row = next(r for r in json.loads((res / f).read_text())["rows"]
                   if r["case"] == case and r["controller"] == "lqr" and r["order"] == order)
        return {"certified_bound": row["certified_bound"] if row["verdict"] == "proved" else None,
                "dual_bound": row["gamma_star"], "cpu_seconds": row["cpu_seconds"],
                "peak_rss_mb": row["peak_mb"],
                "source": f"{f}: the committed {row['certificate']}",
                "note": f"checker: {row['verdict']}", "paper_bound": row.get("paper_bound")}
    return None


GOAL_COLUMNS = ["problem", "unsplit reference", "certified", "CPU s", "peak MB", "best split",
                "split certified", "split CPU s", "split MB", "CPU ratio", "MB ratio",
                "reaches it in <= 1/10 CPU and MB", "to within 1e-7 relative"]
GOAL_TEXT = ("Reference: the unsplit order 5 run here, else an earlier run's figures (file named); "
             "when order 5 has no certified bound, the tightest certified unsplit order up to 5, "
             "and the row below it compares the splits with order 5's gamma* (a solver number). "
             "Peak MB includes about 100 MB that any run pays after its imports (Python, NumPy, "
             "SciPy, sosvv; `base_rss_mb` in the JSON for the rows that record it), so a "
             "1/10 memory ratio is out of reach for any reference below about 1 GB. The last column "
             "asks the same to within 1e-7 relative of the reference: the reference's own "
             "accuracy (cubic4's order-5 bound is 1.5e-7 above the peer's order-4 bound, and an "
             "order-5 optimum can only be lower); the strict column is the goal.")


def goal_rows(rows: list[dict]) -> list[dict]:
    """The issue's goal per problem (GOAL_COLUMNS): the unsplit order-5 certified bound (here,
    or recorded) beside the best split, and whether a split reaches it in <= 1/10 of its CPU
    time and memory; a note row (only "unsplit reference") when order 5 is not certified."""
    out = []
    for prob in dict.fromkeys(r["problem"] for r in rows):
        rs = [r for r in rows if r["problem"] == prob and "error" not in r]
        flat = {r["order"]: {**r, "source": "this run"} for r in rs if r["split"] is None}
        for d in range(3, GOAL_ORDER + 1):
            if d not in flat and recorded(prob, d):
                flat[d] = {**recorded(prob, d), "order": d}
        notes = []
        splits = [r for r in rs if r["split"] is not None and r["certified_bound"] is not None]
        ref = flat.get(GOAL_ORDER)
        if ref is None or ref["certified_bound"] is None:
            if ref is not None:
                g5 = ref
                below = [r for r in splits if r["certified_bound"] <= g5["dual_bound"]]
                c = min(below, key=lambda r: r["cpu_seconds"], default=None)
                notes.append(f"order {GOAL_ORDER}: gamma* {_f(g5['dual_bound'], '{:.8g}')}, "
                             f"{g5['cpu_seconds']:.1f} CPU s, {g5['peak_rss_mb']:.0f} MB, not "
                             f"certified ({g5.get('note') or g5['checker']}; {g5['source']}); "
                             + ("no split certifies <= it" if c is None else
                                f"order {c['order']} x {c['pieces']} pieces certifies "
                                f"{_f(c['certified_bound'], '{:.8g}')} <= it in "
                                f"{c['cpu_seconds'] / g5['cpu_seconds']:.3f} of its CPU and "
                                f"{c['peak_rss_mb'] / g5['peak_rss_mb']:.2f} of its MB"))
            else:
                notes.append(f"order {GOAL_ORDER}: not run (too slow or too big here) and "
                             "no recorded figure")
            cert = [r for d, r in flat.items() if d <= GOAL_ORDER and r["certified_bound"] is not None]
            ref = min(cert, key=lambda r: (r["certified_bound"], -r["order"]), default=None)
        if ref is None:
            continue
        best = min(splits, key=lambda r: r["certified_bound"], default=None)
        paper = (recorded(prob, GOAL_ORDER) or {}).get("paper_bound")
        if paper is not None and best is not None:
            notes.append(f"the seed paper's order-{GOAL_ORDER} bound (its own model fit): "
                         f"{paper:.5g}; the best split here certifies "
                         f"{best['certified_bound']:.5g}, "
                         + ("at least as tight" if best["certified_bound"] <= paper else "looser"))
        hit = [r for r in splits if r["certified_bound"] <= ref["certified_bound"]
               and r["cpu_seconds"] <= ref["cpu_seconds"] / 10
               and r["peak_rss_mb"] <= ref["peak_rss_mb"] / 10]
        reach = [r for r in splits if r["certified_bound"] <= ref["certified_bound"]]
        if hit:
            verdict = "yes"
        elif reach:
            c = min(reach, key=lambda r: r["cpu_seconds"])
            verdict = (f"bound yes (order {c['order']} x {c['pieces']} pieces, "
                       f"{c['cpu_seconds'] / ref['cpu_seconds']:.2f} of its CPU, "
                       f"{c['peak_rss_mb'] / ref['peak_rss_mb']:.2f} of its MB), 1/10 no")
        else:
            verdict = "no (no split reaches the bound)"
        near = [r for r in splits
                if r["certified_bound"] <= ref["certified_bound"] + NEAR_REL * abs(ref["certified_bound"])]
        fast = [r for r in near if r["cpu_seconds"] <= ref["cpu_seconds"] / 10]
        if near:
            c = min(fast or near, key=lambda r: (r["peak_rss_mb"], r["cpu_seconds"]))
            close = (f"order {c['order']} x {c['pieces']} pieces: "
                     f"{c['certified_bound'] / ref['certified_bound'] - 1:+.1e}, "
                     f"{c['cpu_seconds'] / ref['cpu_seconds']:.2f} of its CPU, "
                     f"{c['peak_rss_mb'] / ref['peak_rss_mb']:.2f} of its MB: "
                     + ("1/10 CPU yes" if fast else "1/10 CPU no")
                     + (", 1/10 MB yes" if c["peak_rss_mb"] <= ref["peak_rss_mb"] / 10
                        else ", 1/10 MB no"))
        else:
            close = "no split within 1e-7"
        row = {"problem": prob, "unsplit reference": f"order {ref['order']} ({ref['source']})",
               "certified": _f(ref["certified_bound"], "{:.8g}"),
               "CPU s": f"{ref['cpu_seconds']:.1f}", "peak MB": f"{ref['peak_rss_mb']:.0f}",
               "reaches it in <= 1/10 CPU and MB": verdict, "to within 1e-7 relative": close}
        if best:
            auto = (" (auto, sensitivity)" if best["split"].startswith("auto-sens") else " (auto)"
                    ) if isinstance(best["split"], str) else ""
            row.update({"best split": f"order {best['order']}, {best['split_description']}{auto}",
                        "split certified": _f(best["certified_bound"], "{:.8g}"),
                        "split CPU s": f"{best['cpu_seconds']:.1f}",
                        "split MB": f"{best['peak_rss_mb']:.0f}",
                        "CPU ratio": f"{best['cpu_seconds'] / ref['cpu_seconds']:.2f}",
                        "MB ratio": f"{best['peak_rss_mb'] / ref['peak_rss_mb']:.2f}"})
        out.append(row)
        out += [{"unsplit reference": n} for n in notes]
    return out


def goal(rows: list[dict]) -> str:
    """The goal table as Markdown (results/<tag>.md)."""
    lines = [f"\n## The goal: the unsplit order-{GOAL_ORDER} certified bound in <= 1/10 of its "
             "time and memory\n", GOAL_TEXT + "\n",
             "| " + " | ".join(GOAL_COLUMNS) + " |", "|" + "---|" * len(GOAL_COLUMNS)]
    for r in goal_rows(rows):
        lines.append("| " + " | ".join(str(r.get(c, "")) for c in GOAL_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write(res: Path, tag: str, when: str, cmd: str, rows: list[dict], merge: bool) -> None:
    """results/<tag>.json and .md; with ``merge`` the rows replace their namesakes in the
    recorded file and the others are kept, in their order."""
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    history = [{"when": when, "load": load, "command": cmd}]
    if merge:  # keep the other rows of the recorded run, in their order
        prev = json.loads((res / f"{tag}.json").read_text())
        history = [h for h in prev.get("runs", [{"when": prev["when"], "load": prev["load"],
                                                 "command": "python benchmarks/splitting.py "
                                                            "--timeout 600"}])
                   if (h["when"], h["command"]) != (when, cmd)] + history
        old = prev["rows"]
        new = {(r["problem"], r["order"], json.dumps(r["split"])): r for r in rows}
        rows = [new.pop((r["problem"], r["order"], json.dumps(r["split"])), r) for r in old]
        rows += list(new.values())
    head = (f"# {tag} ({platform.machine()} {os.cpu_count()} CPUs)\n\nRuns (later ones "
            "replace their rows):\n\n" + "".join(f"- {h['when']}, load {h['load']}: "
                                                 f"`{h['command']}`\n" for h in history)
            + "\nEach row: one "
            "`bound(..., certify=True)` (or one `auto_split`) in its own child process; "
            "certified = the checker's proved bound; wall / CPU / peak memory of that child. "
            "The machine is shared (8 engineers on 2 cores): wall times are inflated by the "
            "load, CPU seconds are the steadier figure.\n")
    res.mkdir(exist_ok=True)
    (res / f"{tag}.json").write_text(json.dumps({"when": when, "load": load, "runs": history,
                                                 "rows": rows}, indent=1) + "\n")
    (res / f"{tag}.md").write_text(head + goal(rows) + table(rows))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child")
    ap.add_argument("--only", action="append", help="problem name(s) to run")
    ap.add_argument("--timeout", type=float, default=600.0, help="per row, seconds")
    ap.add_argument("--tag", default="splitting")
    ap.add_argument("--auto-only", action="store_true", help="run only the auto rows")
    ap.add_argument("--merge", action="store_true",
                    help="replace the rows run in results/<tag>.json, keep the others")
    ap.add_argument("--missing", action="store_true",
                    help="run only the rows not yet in results/<tag>.json (implies --merge)")
    ap.add_argument("--rewrite", action="store_true",
                    help="rewrite results/<tag>.md from its .json (no runs)")
    a = ap.parse_args()
    if a.rewrite:
        d = json.loads((HERE / "results" / f"{a.tag}.json").read_text())
        head = (HERE / "results" / f"{a.tag}.md").read_text().split("\n## ")[0]
        (HERE / "results" / f"{a.tag}.md").write_text(head + goal(d["rows"]) + table(d["rows"]))
        return 0
    if a.child:
        print(json.dumps(child(json.loads(a.child))))
        return 0
    runs = [r for r in RUNS if not a.only or r[0] in a.only]
    runs = [r for r in runs if not a.auto_only or isinstance(r[2], str)]
    res = HERE / "results"
    if a.missing:
        a.merge = True
        have = {(r["problem"], r["order"], json.dumps(r["split"]))
                for r in json.loads((res / f"{a.tag}.json").read_text())["rows"]}
        runs = [r for r in runs if (r[0], r[1], json.dumps(r[2])) not in have]
    cmd = ("python benchmarks/splitting.py" + "".join(f" --only {o}" for o in a.only or [])
           + f" --timeout {a.timeout:g}" + (f" --tag {a.tag}" if a.tag != "splitting" else "")
           + (" --auto-only" if a.auto_only else "")
           + (" --missing" if a.missing else " --merge" if a.merge else ""))
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = []
    for k, (prob, order, split) in enumerate(runs, 1):
        spec = {"problem": prob, "order": order, "split": split}
        print(f"[{k}/{len(runs)}] {prob} order {order} split {split} ...", end=" ", flush=True)
        r = run_one(spec, a.timeout)
        rows.append(r)
        print(r.get("error") or f"certified {_f(r['certified_bound'])} ({r['pieces']} pieces, "
              f"{r['wall_seconds']:.1f} s, {r['peak_rss_mb']:.0f} MB)", flush=True)
        if a.merge:  # written after every row, so a long run's finished rows are kept
            write(res, a.tag, when, cmd, rows, True)
    write(res, a.tag, when, cmd, rows, a.merge)
    print(f"wrote {res / a.tag}.json and .md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
