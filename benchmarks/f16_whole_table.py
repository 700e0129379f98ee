"""The whole F-16 table (30 entries) regenerated from a clean checkout, with one command.

    OPENBLAS_NUM_THREADS=1 python benchmarks/f16_whole_table.py [--workers 2] [--keep DIR]

What it does:

1. ``git clone`` of this repository's HEAD into a temporary folder (a clean checkout: the
   committed manifest, sources and code, nothing of the working tree);
2. in it, ``sosvv regenerate --only f16-case{1,2,3}-{lqr,mrac}-d{1..5} --executor local:N
   --json`` under ``/usr/bin/time -v`` (every entry re-solved by its manifest settings on N
   single-core workers, longest recorded first; this process's checker verifies and installs
   each certificate);
3. records the batch's wall time, the CPU time and peak memory of the whole process tree, each
   entry's solve seconds, peak MB and verdict, and whether each regenerated certificate claims
   the same bound as the committed one, in ``results/f16_whole_table_run.{json,md}``.

The machine's load before the run is recorded too: a busy machine makes the wall time longer.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
NAMES = [f"f16-case{c}-{ctl}-d{d}" for c in (1, 2, 3) for ctl in ("lqr", "mrac")
         for d in (1, 2, 3, 4, 5)]


def _time_v(text: str) -> dict:
    def num(pat):
        m = re.search(pat, text)
        return float(m.group(1)) if m else None
    return {"user_s": num(r"User time \(seconds\): ([\d.]+)"),
            "sys_s": num(r"System time \(seconds\): ([\d.]+)"),
            "max_rss_mb": (num(r"Maximum resident set size \(kbytes\): (\d+)") or 0) / 1024}


def _claim(path: Path) -> tuple[float | None, str | None]:
    """The file's claimed bound and certificate hash."""
    try:
        doc = json.loads(path.read_text())
        b = doc["problem"]["claim"]["bound"]  # a hex float string in the file format
        return (float.fromhex(b) if isinstance(b, str) else float(b)), doc["hashes"]["certificate"]
    except (OSError, ValueError, KeyError, TypeError):
        return None, None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", help="clone into this folder and keep it (default: a temporary one)")
    args = ap.parse_args()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="sosvv-table-")
    work = Path(args.keep or tmp.name) / "sosvv"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(work)], check=True)
    committed = {n: _claim(ROOT / "certificates" / "valid" / f"{n}.json") for n in NAMES}
    cmd = [sys.executable, "-m", "sosvv.cli", "regenerate", "--executor",
           f"local:{args.workers}", "--json"]
    for n in NAMES:
        cmd += ["--only", n]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(work))
    load = os.getloadavg()
    started = dt.datetime.now(dt.timezone.utc)
    t0 = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-v", *cmd], cwd=work, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    try:
        doc = json.loads(proc.stdout)
    except ValueError:
        print(proc.stdout[-2000:], proc.stderr[-4000:], file=sys.stderr)
        return 1
    tv = _time_v(proc.stderr)
    rows = []
    for rec in doc["solved"]:
        name = Path(rec["key"]).stem
        new, new_hash = _claim(work / "certificates" / rec["key"])
        old, old_hash = committed.get(name, (None, None))
        rows.append({"entry": name, "status": rec["status"], "proved": rec["proved"],
                     "solve_seconds": rec.get("seconds"), "cpu_seconds": rec.get("cpu_seconds"),
                     "peak_mb": rec.get("peak_mb"), "certified_bound": new,
                     "committed_bound": old, "same_bound_as_committed": new == old,
                     "same_certificate_as_committed": new_hash == old_hash})
    rows.sort(key=lambda r: NAMES.index(r["entry"]) if r["entry"] in NAMES else 99)
    out = {"date": started.isoformat(timespec="seconds"), "commit": head,
           "machine": f"{platform.machine()} {os.cpu_count()} CPUs", "load_before": load,
           "command": " ".join(["OPENBLAS_NUM_THREADS=1", "sosvv regenerate",
                                f"--executor local:{args.workers}", "--json",
                                "--only f16-case{1,2,3}-{lqr,mrac}-d{1..5}"]),
           "exit_code": doc["exit_code"], "wall_seconds": wall,
           "cpu_seconds": (tv["user_s"] or 0) + (tv["sys_s"] or 0),
           "largest_process_peak_mb": tv["max_rss_mb"], "entries": len(rows),
           "proved": sum(r["proved"] for r in rows), "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "f16_whole_table_run.json").write_text(json.dumps(out, indent=1) + "\n")
    md = [f"# The whole F-16 table regenerated from a clean checkout\n",
          f"`python benchmarks/f16_whole_table.py --workers {args.workers}` at {out['date']} "
          f"(commit {head[:10]}, {out['machine']}, load before "
          f"{', '.join(f'{x:.1f}' for x in load)}): `{out['command']}`.\n",
          f"**{out['proved']} of {out['entries']} entries proved; wall {wall / 60:.1f} min; CPU "
          f"{out['cpu_seconds']:.0f} s (process tree); largest process {tv['max_rss_mb']:.0f} "
          f"MB; exit code {out['exit_code']}.**\n",
          "| entry | proved | solve wall s | solve CPU s | peak MB | certified bound "
          "| same bound / certificate as committed |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['entry']} | {r['proved']} | {r['solve_seconds'] or 0:.1f} "
                  f"| {r['cpu_seconds'] or 0:.1f} | {r['peak_mb'] or 0:.0f} "
                  f"| {r['certified_bound']!r} | {r['same_bound_as_committed']} / "
                  f"{r['same_certificate_as_committed']} |")
    (RESULTS / "f16_whole_table_run.md").write_text("\n".join(md) + "\n")
    print("\n".join(md[:3]))
    return 0 if out["proved"] == out["entries"] == len(NAMES) and not doc["exit_code"] else 1


if __name__ == "__main__":
    sys.exit(main())
