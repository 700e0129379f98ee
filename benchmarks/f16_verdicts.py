"""Combined verdict per F-16 loop (barrier + proved bound + simulation) from recorded rows.

    python benchmarks/f16_verdicts.py                       # all six loops, about 40 s
    python benchmarks/f16_verdicts.py --case 3 --out x.json
    python benchmarks/f16_verdicts.py --case 3 --variant sideslip-deg --variant eint=20 \
        --rows results/f16_case3_variant.json --out results/f16_case3_variant_verdicts.json

It reads the reproduction rows recorded by ``sosvv reproduce --json`` (the best
bound the checker proved per loop, and any proved "no trajectory stays in X"),
then calls :func:`sosvv.f16.reproduce.verdicts`: simulation of the polynomial
model from X0 first, a barrier search at orders 1-3 unless a trajectory is seen
to leave X, every certificate checked by the independent checker.
"""

import argparse
import json
import time
from pathlib import Path

from sosvv.f16.reproduce import ReproRow, format_verdicts, verdicts

HERE = Path(__file__).parent / "results"
ROWS = [HERE / "f16_reproduce_orders1-3.json", HERE / "f16_reproduce_lqr_order4_clarabel.json"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=int, action="append", choices=[1, 2, 3])
    ap.add_argument("--rows", action="append", type=Path, help="recorded rows (JSON)")
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--certificate-dir", default="verdict-certificates")
    ap.add_argument("--out", type=Path, default=HERE / "f16_verdicts.json")
    ap.add_argument("--variant", action="append", default=[],
                    help="F-16 variant token (anchored, sideslip-deg, eint=N), as in the manifest")
    a = ap.parse_args()
    from sosvv.f16.cases import variant_kwargs

    case_kwargs = variant_kwargs(a.variant)
    cases = set(a.case or (1, 2, 3))
    rows = []
    for f in a.rows or ROWS:
        d = json.loads(f.read_text())
        rows += [ReproRow.from_dict(e) for e in (d["rows"] if isinstance(d, dict) else d)
                 if e["case"] in cases]
    t0 = time.perf_counter()
    vs = verdicts(rows, (1, 2, 3), samples=a.samples, certificate_dir=a.certificate_dir,
                  **case_kwargs, progress=lambda s: print(f"[{time.perf_counter() - t0:7.1f} s] {s}", flush=True))
    secs = time.perf_counter() - t0
    print(format_verdicts(vs))
    print(f"total {secs:.1f} s")
    a.out.write_text(json.dumps({
        "command": "python benchmarks/f16_verdicts.py"
                   + "".join(f" --variant {t}" for t in a.variant), "seconds": round(secs, 1),
        "samples": a.samples, "threshold": 3e-3,
        "verdicts": {f"case{k[0]}-{k[1]}": v.to_dict() for k, v in vs.items()}},
        indent=1, default=float))


if __name__ == "__main__":
    main()
