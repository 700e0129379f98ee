"""The batch of the manifest's small entries on 1 and 2 local workers, and its
projection to N machines (sosvv.executor, ``sosvv regenerate --executor``).

    OPENBLAS_NUM_THREADS=1 python benchmarks/batch_executor.py [--workers 1,2]
    python benchmarks/batch_executor.py --executor dask://HOST:8786 --workers 16

For each pool size: ``sosvv.regenerate.regenerate`` on a copy of the small
entries of ``certificates/sources.toml`` in a scratch folder (the committed
files are never touched), wall seconds of the whole batch (pool start,
solves, this process's verification and installation), CPU seconds (the
solves' own, from ``wait4``, plus this process's) and per entry: wall
seconds on the worker, CPU, peak MB, verification seconds. The projection
to N single-core workers schedules the measured per-entry CPU seconds (what
a solve costs on a core of its own: the solves are single-threaded, and on a
shared machine their wall seconds mostly measure the other users' load)
longest first onto N workers (the batch can be no shorter than its longest
entry, nor than the verification this process does one after another); the
largest entry's peak memory is what every worker must have. The same
projection for the whole manifest uses the recorded seconds of
``certificates/sources.toml``, the seconds this process takes to verify each
committed certificate (measured here) and the peak memory recorded in
``benchmarks/results/f16_reproduce_*.json``.

Writes ``benchmarks/results/batch_executor.{json,md}``.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
import resource
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sosvv.executor import usable_cores  # noqa: E402
from sosvv.regenerate import regenerate  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
MACHINES = (1, 2, 4, 8, 16, 32)


def small_manifest(folder: Path) -> list[dict]:
    entries = tomllib.loads((ROOT / "certificates" / "sources.toml").read_text())["certificate"]
    small = [e for e in entries if e.get("small")]
    text = "".join("[[certificate]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in e.items())
                   + "\n" for e in small)
    (folder / "sources.toml").write_text(text)
    return small


def run(workers: int, executor: str | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="sosvv-batch-bench-") as td:
        folder = Path(td)
        small_manifest(folder)
        report: list[dict] = []
        c0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        rc = regenerate(folder / "sources.toml", executor=executor or f"local:{workers}",
                        quiet=True, report=report)
        wall = time.perf_counter() - t0
        c1 = resource.getrusage(resource.RUSAGE_SELF)
    parent_cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    solve_cpu = sum(r["cpu_seconds"] or 0.0 for r in report)
    return {"workers": workers, "executor": executor or f"local:{workers}", "exit_code": rc, "wall_seconds": wall,
            "cpu_seconds": solve_cpu + parent_cpu, "solve_cpu_seconds": solve_cpu,
            "parent_cpu_seconds": parent_cpu,
            "entries": [{"entry": r["key"], "wall_seconds": r["seconds"],
                         "cpu_seconds": r["cpu_seconds"], "peak_mb": r["peak_mb"],
                         "verify_seconds": r["verify_seconds"], "proved": r["proved"]}
                        for r in sorted(report, key=lambda r: r["key"])]}


def makespan(costs: list[float], n: int) -> float:
    """Longest-first greedy onto n workers (within 4/3 of the best schedule)."""
    loads = [0.0] * n
    heapq.heapify(loads)
    for c in sorted(costs, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + c)
    return max(loads)


def projection(costs: list[float], serial: float, memory_mb: float | None) -> list[dict]:
    return [{"machines": n, "wall_seconds": max(makespan(costs, n), serial),
             "lower_bound_seconds": max(max(costs), sum(costs) / n, serial),
             "per_worker_memory_mb": memory_mb} for n in MACHINES]


def whole_manifest() -> tuple[list[dict], float | None]:
    """Recorded seconds of every manifest entry, and the peak MB recorded for it."""
    peaks = {}
    for f in sorted(RESULTS.glob("f16_reproduce_*.json")):
        d = json.loads(f.read_text())
        for r in d["rows"] if isinstance(d, dict) else d:
            if r.get("peak_rss_mb"):
                k = f"valid/f16-case{r['case']}-{r['controller']}-d{r['order']}.json"
                peaks[k] = max(peaks.get(k, 0.0), r["peak_rss_mb"])
    entries = tomllib.loads((ROOT / "certificates" / "sources.toml").read_text())["certificate"]
    from sosvv.checker import verify_file

    out = []
    for e in entries:  # what this process's verification of each one costs
        t0 = time.perf_counter()
        verdict = verify_file(ROOT / "certificates" / e["output"], levels=("A", "B")).category
        out.append({"entry": e["output"], "recorded_seconds": float(e.get("seconds", 0)),
                    "peak_mb": peaks.get(e["output"]), "committed_verdict": verdict,
                    "verify_seconds": time.perf_counter() - t0})
    known = [e["peak_mb"] for e in out if e["peak_mb"]]
    return out, max(known) if known else None


def markdown(res: dict) -> str:
    lines = [f"# Batch of the small manifest entries on a local pool ({res['machine']})", "",
             f"Command: `{res['command']}`", "",
             "| workers | wall s | CPU s (solves + parent) | entries | proved |",
             "|---:|---:|---:|---:|---:|"]
    for r in res["runs"]:
        lines.append(f"| {r['workers']} | {r['wall_seconds']:.1f} | {r['cpu_seconds']:.1f} "
                     f"({r['solve_cpu_seconds']:.1f} + {r['parent_cpu_seconds']:.1f}) | "
                     f"{len(r['entries'])} | {sum(e['proved'] for e in r['entries'])} |")
    lines += ["", "Per entry (1 worker): wall s on the worker, CPU s of the solve, peak MB, "
              "verification s in the parent", "",
              "| entry | wall s | CPU s | peak MB | verify s |", "|---|---:|---:|---:|---:|"]
    for e in res["runs"][0]["entries"]:
        lines.append(f"| {e['entry']} | {e['wall_seconds']:.2f} | {e['cpu_seconds']:.2f} | "
                     f"{e['peak_mb']:.0f} | {e['verify_seconds']:.2f} |")
    for title, rows in (("the small entries, from the measured per-entry CPU seconds",
                         res["projection_small"]),
                        ("the whole manifest, from its recorded seconds",
                         res["projection_manifest"])):
        lines += ["", f"Projection to N single-core workers: {title}", "",
                  "| machines | wall s (longest first) | lower bound s | memory per worker MB |",
                  "|---:|---:|---:|---:|"]
        for p in rows:
            mem = "-" if p["per_worker_memory_mb"] is None else f"{p['per_worker_memory_mb']:.0f}"
            lines.append(f"| {p['machines']} | {p['wall_seconds']:.1f} | "
                         f"{p['lower_bound_seconds']:.1f} | {mem} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2", help="pool sizes, comma-separated")
    ap.add_argument("--executor", help="one run on this executor instead (dask://HOST:PORT, "
                    "dask-local:N, ...); --workers then names its number of workers")
    ap.add_argument("--project-only", action="store_true",
                    help="no runs: recompute the projections from the recorded JSON")
    args = ap.parse_args()
    os.chdir(ROOT)  # the manifest's sources are relative to the repository
    if args.project_only:
        old = json.loads((RESULTS / "batch_executor.json").read_text())
        runs, args.workers = old["runs"], ",".join(str(r["workers"]) for r in old["runs"])
    elif args.executor:
        runs = [run(int(args.workers.split(",")[0]), args.executor)]
    else:
        runs = [run(int(n)) for n in args.workers.split(",")]
    one = runs[0]
    costs = [e["cpu_seconds"] for e in one["entries"]]
    serial = sum(e["verify_seconds"] for e in one["entries"])
    manifest, manifest_mem = whole_manifest()
    res = {
        "command": "OPENBLAS_NUM_THREADS=1 python benchmarks/batch_executor.py --workers "
                   + args.workers,
        "machine": f"{platform.node()}, {usable_cores()} cores, "
                   f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}",
        "load_average_at_start": (old["load_average_at_start"] if args.project_only
                                  else os.getloadavg()[0]),
        "runs": runs,
        "projection_small": projection(costs, serial, max(e["peak_mb"] for e in one["entries"])),
        "manifest": manifest,
        "projection_manifest": projection([e["recorded_seconds"] for e in manifest],
                                          sum(e["verify_seconds"] for e in manifest),
                                          manifest_mem),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "batch_executor.json").write_text(json.dumps(res, indent=1) + "\n")
    (RESULTS / "batch_executor.md").write_text(markdown(res))
    print(markdown(res))
    return 0 if all(r["exit_code"] == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
