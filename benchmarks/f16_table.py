"""The whole F-16 table (cases 1-3 x LQR / LQR+MRAC x orders 1-5) from the committed files.

For each of the paper's 30 entries this looks for the committed certificate
``certificates/valid/f16-case{C}-{lqr,mrac}-d{D}.json``, verifies it with the
independent checker, and puts beside it the recorded run that produced it (CPU s,
peak MB and, where that run's solve was accurate, gamma*), and the paper's bound and
CPU s (``sosvv.f16.PAPER``). A committed file is matched to its run by its certified
certificate hash (runs recorded since the hash was), else by its certified bound (relative
1e-12; the latest such run), so a re-certified file without a recorded run is reported, not
silently paired with an older run's figures.

Recorded runs (no solve happens here):

* ``results/f16_reproduce_orders1-3.json`` and ``results/f16_reproduce_lqr_order4_clarabel.json``
  (``sosvv reproduce``; gamma* = the run's dual bound when its status is ``optimal``);
* ``results/f16_regenerate_runs.json``: ``sosvv regenerate --only NAME`` measured with
  ``/usr/bin/time -v`` (CPU s = user + sys of the process tree, peak MB = max RSS of its
  largest process); runs that did not finish or were not proved are recorded there too,
  with their time, memory and status.

Writes ``results/f16_table.json`` (rows + the certificate hash of each committed file)
and ``results/f16_table.md`` (the table the README shows)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/f16_table.py [--readme]   # about 30 CPU s: the verifications

``--readme`` also rewrites the table in README.md (between its f16-table markers).
"""

from __future__ import annotations

import heapq
import json
import math
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sosvv.checker import verify_file  # noqa: E402
from sosvv.f16.cases import PAPER, PAPER_THRESHOLD  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
VALID = ROOT / "certificates" / "valid"
REPRODUCE = ("f16_reproduce_orders1-3.json", "f16_reproduce_lqr_order4_clarabel.json")
RUNS = "f16_regenerate_runs.json"


def _rows(name: str) -> list[dict]:
    data = json.loads((RESULTS / name).read_text())
    return data["rows"] if isinstance(data, dict) else data


def _close(a, b) -> bool:
    return a is not None and b is not None and math.isclose(a, b, rel_tol=1e-12)


def _finite(x) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def entry(case: int, ctl: str, order: int, runs: list[dict], reproduced: list[dict]) -> dict:
    """One row of the table: the committed certificate (verified now) and its recorded run."""
    name = f"valid/f16-case{case}-{ctl}-d{order}.json"
    paper = PAPER[case, ctl]
    row = {"case": case, "controller": ctl, "order": order, "certificate": name,
           "paper_bound": paper.bounds[order], "paper_cpu_seconds": paper.cpu_seconds[order],
           "verdict": None, "certified_bound": None, "proved_empty": False,
           "certificate_hash": None, "solver": None, "gamma_star": None,
           "certified_over_gamma_star_minus_1": None, "cpu_seconds": None,
           "peak_mb": None, "run": None, "note": ""}
    mine = [r for r in runs if r["certificate"] == name]
    path = ROOT / "certificates" / name
    if not path.exists():
        failed = [r for r in mine if r["status"] != "proved"]
        row["verdict"] = "not committed"
        if failed:
            r = failed[-1]
            row.update(cpu_seconds=r.get("cpu_seconds"), peak_mb=r.get("peak_mb"),
                       run=r["command"], solver=r.get("solver"),
                       note=f"{r['status']}: {r.get('note', '')}".rstrip(": "))
        return row
    t0 = time.perf_counter()
    rep = verify_file(path)
    row["verify_seconds"] = time.perf_counter() - t0
    if rep.category != "proved":
        raise SystemExit(f"{name}: the checker does not prove it:\n{rep.to_text()}")
    doc = json.loads(path.read_text())
    claim = rep.claim_bound_float
    row.update(verdict="proved", certified_bound=claim, proved_empty=bool(rep.conclusions),
               certificate_hash=doc["hashes"]["certificate"],
               solver=doc["provenance"]["solver"],
               solved_order=(int(doc["solver"]["solved_order"])
                             if "solved_order" in doc.get("solver", {}) else None))
    # the run that wrote this very file (its certificate hash), else the latest proved run with
    # its bound (every proof of emptiness claims -2: the latest is the one that made the file)
    run = next((r for r in reversed(mine) if r.get("certificate_hash")
                == doc["hashes"]["certificate"]), None) or next(
        (r for r in reversed(mine) if r["status"] == "proved" and not r.get("certificate_hash")
         and _close(r["certified_bound"], claim)), None)
    if run is not None:
        row.update(cpu_seconds=run["cpu_seconds"], peak_mb=run["peak_mb"], run=run["command"],
                   gamma_star=run.get("gamma_star"), note=run.get("note", ""))
    else:
        rec = next((e for e in reproduced if (e["case"], e["controller"], e["order"])
                    == (case, ctl, order) and _close(e["certified_bound"], claim)), None)
        if rec is None:
            raise SystemExit(f"{name}: no recorded run certified {claim!r}; measure its "
                             f"`sosvv regenerate --only {name}` and add it to {RUNS}")
        row.update(cpu_seconds=rec["cpu_seconds"], peak_mb=_finite(rec["peak_rss_mb"]),
                   run=f"sosvv reproduce (results/{rec['_file']})",
                   gamma_star=rec["dual_bound"] if rec["status"] == "optimal" else None)
    if row["proved_empty"]:
        row["gamma_star"] = None            # an unbounded SOS program has no gamma*
        row["verdict"] = "proved: no trajectory stays in X"
    if row["gamma_star"]:
        row["certified_over_gamma_star_minus_1"] = claim / row["gamma_star"] - 1
    return row


def table() -> list[dict]:
    runs = json.loads((RESULTS / RUNS).read_text())["runs"]
    reproduced = [dict(e, _file=f) for f in REPRODUCE for e in _rows(f)]
    return [entry(c, ctl, d, runs, reproduced)
            for c in (1, 2, 3) for ctl in ("lqr", "mrac") for d in (1, 2, 3, 4, 5)]


def projection(rows: list[dict], workers: int = 2) -> dict:
    """Wall time of regenerating the committed entries on ``workers`` single-core workers.

    A projection, not a measurement: each entry's recorded ``seconds`` in
    certificates/sources.toml (its regenerate solve), scheduled longest first onto the
    workers, plus every verification this process does (measured here, one after
    another: an upper bound, since they overlap with the solves in a real batch).
    """
    manifest = tomllib.loads((ROOT / "certificates" / "sources.toml").read_text())["certificate"]
    seconds = {e["output"]: float(e["seconds"]) for e in manifest}
    mine = sorted((seconds[r["certificate"]] for r in rows if r["certificate"] in seconds
                   and r["verdict"] != "not committed"), reverse=True)
    load = [0.0] * workers
    for s in mine:
        heapq.heapreplace(load, load[0] + s)
    verify = sum(r.get("verify_seconds", 0.0) for r in rows)
    return {"workers": workers, "entries": len(mine), "solve_seconds_sum": sum(mine),
            "solve_makespan_s": max(load), "verify_seconds_sum": verify,
            "projected_wall_s": max(load) + verify,
            "basis": "sources.toml seconds, longest first; verification measured here, serial"}


def _projection_text(p: dict) -> str:
    return (f"Projected wall time of regenerating the {p['entries']} committed entries on "
            f"{p['workers']} workers: {p['projected_wall_s'] / 60:.0f} min (their recorded "
            f"solve seconds, {p['solve_seconds_sum']:.0f} s in all, longest first: "
            f"{p['solve_makespan_s']:.0f} s; plus {p['verify_seconds_sum']:.0f} s of serial "
            f"verification). A projection from recorded costs, not a measured batch.")


def _g(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def markdown(rows: list[dict]) -> str:
    head = ("| case | loop | d | certified bound | certified/gamma* - 1 | solver | CPU s | peak MB "
            "| paper bound | paper CPU s |\n|---|---|---|---|---|---|---|---|---|---|\n")
    out = []
    for r in rows:
        if r["proved_empty"] and r.get("solved_order") is not None:
            bound = f"none stays in X (proved; order-{r['solved_order']} certificate, lifted)"
        elif r["proved_empty"]:
            bound = "none stays in X (proved)"
        elif r["certified_bound"] is not None:
            bound = format(r["certified_bound"], ".4g")
        else:
            bound = f"not certified ({r['note'].split(':')[0] if r['note'] else 'not attempted'})"
        out.append(f"| {r['case']} | {r['controller'].upper()} | {r['order']} | {bound} "
                   f"| {_g(r['certified_over_gamma_star_minus_1'], '.2g')} "
                   f"| {r['solver'] or '-'} | {_g(r['cpu_seconds'], '.3g')} "
                   f"| {_g(r['peak_mb'], '.0f')} | {r['paper_bound']:.5g} "
                   f"| {r['paper_cpu_seconds']:.5g} |")
    return head + "\n".join(out) + "\n"


README_BEGIN = "<!-- f16-table: python benchmarks/f16_table.py --readme -->"
README_END = "<!-- /f16-table -->"


def splice_readme(md: str) -> None:
    """Replace the table between the README's markers with ``md``."""
    readme = ROOT / "README.md"
    text = readme.read_text()
    head, sep, rest = text.partition(README_BEGIN)
    _, sep2, tail = rest.partition(README_END)
    if not (sep and sep2):
        raise SystemExit(f"README.md has no {README_BEGIN} ... {README_END} block")
    readme.write_text(head + README_BEGIN + "\n" + md + README_END + tail)


def main() -> None:
    rows = table()
    done = [r for r in rows if r["verdict"] != "not committed"]
    summary = {"entries": len(rows), "committed": len(done),
               "certified_below_threshold": sum(
                   1 for r in done if not r["proved_empty"]
                   and r["certified_bound"] < PAPER_THRESHOLD),
               "proved_empty": sum(r["proved_empty"] for r in done),
               "cpu_seconds_committed": sum(r["cpu_seconds"] or 0 for r in done),
               "peak_mb_max": max((r["peak_mb"] or 0) for r in done),
               "projection_2_workers": projection(rows)}
    (RESULTS / "f16_table.json").write_text(json.dumps(
        {"command": "python benchmarks/f16_table.py", "summary": summary, "rows": rows},
        indent=1) + "\n")
    (RESULTS / "f16_table.md").write_text(
        "# The F-16 table: every committed entry beside the paper's\n\n"
        "Generated by `python benchmarks/f16_table.py` from the committed certificates (each\n"
        "verified by the checker) and the recorded runs (`f16_reproduce_*.json`,\n"
        "`f16_regenerate_runs.json`). gamma* is the dual bound of the solve that made the\n"
        "certificate (`-`: not measured, or the SOS program is unbounded). Bounds in rad^2.\n"
        "CPU s and peak MB: the `sosvv reproduce` run's forked solve (orders 1-3) or the whole\n"
        "`sosvv regenerate --only NAME` process tree (user + sys; the others); the paper's\n"
        "CPU s are GloptiPoly 3 + MOSEK's.\n\n"
        + markdown(rows) + "\n" + _projection_text(summary["projection_2_workers"]) + "\n\n"
        + json.dumps(summary) + "\n")
    print(markdown(rows))
    print(summary)
    if "--readme" in sys.argv[1:]:
        splice_readme(markdown(rows))


if __name__ == "__main__":
    main()
