"""Table of a ../shared/peers/bench.py run: GloptiPoly 3.9 + SeDuMi 1.3.8 vs sosvv, side by side.

Usage::

    PEERS_WORK=/work/peers PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 nice python3 ../shared/peers/bench.py \\
        --case vdp2:3 ... --reps 1 --threads 1 --stacks peer,csdp --cap 600 --tag forms
    python3 benchmarks/peers_side_by_side.py /work/peers/results/runs.csv --tag forms

Reads bench.py's CSV (one row per fresh process, timed from outside) and writes
``benchmarks/results/peers_side_by_side.{md,json}``: CPU s of the whole process,
the phase split (peer: GloptiPoly modelling ``msdp`` / conversion / SeDuMi; sosvv:
imports / problem load + build / all solves, first and margin re-solves, with the solver
child's CPU / the rest: interpreter start-up, checker),
the dual bound, its relative difference to the peer's, sosvv's certified bound
and ``certified/gamma* - 1``, and the load average before each run.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent


def num(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv")
    ap.add_argument("--tag", required=True)
    ap.add_argument("--out", default="peers_side_by_side")
    a = ap.parse_args(argv)
    rows = [r for r in csv.DictReader(open(a.csv)) if r["tag"] in (a.tag, a.tag + "nm")]
    peer = {(r["problem"], r["d"]): num(r["bound"]) for r in rows if r["stack"].startswith("gloptipoly")}
    lines = ["| problem | d | stack | process CPU s | split (CPU s) | wall s | peak MB | dual bound | "
             "rel. diff vs peer | certified bound (certified/gamma* - 1) | load before |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    out = []
    for r in rows:
        cpu, wall, mb, bnd = num(r["proc_cpu"]), num(r["proc_wall"]), num(r["proc_maxrss_mb"]), num(r["bound"])
        if r["stack"].startswith("gloptipoly"):
            split = (f"model {num(r['c_model']) or 0:.2f} / convert {num(r['c_conv']) or 0:.2f} / "
                     f"SeDuMi {num(r['c_sedumi']) or 0:.2f}")
            cert = "not certified"
        else:
            # the in-process stamps (c_*) do not see the CSDP child's CPU; the solves' CPU
            # (first + margin re-solves, child included) is sosvv's own cpu_seconds
            ic, cb, js = (num(r[k]) for k in ("import_cpu", "c_built", "json_cpu_s"))
            split = (f"imports {ic or 0:.2f} / load+build {cb or 0:.2f} / solves (first + margin, "
                     f"CSDP child incl.) {js or 0:.2f} / rest (checker, start-up) "
                     f"{cpu - (ic or 0) - (cb or 0) - (js or 0):.2f}")
            cbnd = num(r["certified_bound"])
            cert = (f"{cbnd:.10g} ({cbnd / bnd - 1:.1e}, {r['checker']})" if cbnd is not None and bnd
                    else (r["checker"] or r["status"] or "-"))
        g = peer.get((r["problem"], r["d"]))
        rel = f"{(bnd - g) / abs(g):.1e}" if bnd is not None and g else ""
        bad = " (timed out)" if r["timed_out"] == "True" else ("" if r["rc"] == "0" else f" (rc {r['rc']})")
        lines.append(f"| {r['problem']} | {r['d']} | {r['stack']}{bad} | {cpu:.1f} | {split} | {wall:.1f} | "
                     f"{mb:.0f} | {'' if bnd is None else f'{bnd:.10g}'} | {rel} | {cert} | {r['load_before']} |")
        out.append(r)
    md = (f"# GloptiPoly 3.9 + SeDuMi 1.3.8 vs sosvv, side by side (bench.py tag `{a.tag}`)\n\n"
          "Same machine, same run, interleaved, 1 BLAS thread each, every run a fresh process timed "
          "from outside (CPU of the process tree). The machine is shared (2 cores, load in the last "
          "column): compare CPU seconds. Peer: Octave 7.3.0, OpenBLAS 0.3.21 (Debian), SeDuMi v1.3.8, "
          "GloptiPoly3 at Jarmill/gloptipoly3_mod 8574675 (3.9 of 29 Nov 2018); its process CPU "
          "includes Octave's start-up and a vdp2 d=2 warm-up (bench.py's default). sosvv: "
          "`sosvv bound FILE --order D --solver csdp --json` (CSDP 6.2.0, free variables split), "
          "certified by the independent checker.\n\n" + "\n".join(lines) + "\n")
    (HERE / "results" / f"{a.out}.md").write_text(md)
    (HERE / "results" / f"{a.out}.json").write_text(json.dumps({"tag": a.tag, "rows": out}, indent=1))
    print(md)


if __name__ == "__main__":
    main()
