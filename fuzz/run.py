"""The long certificate fuzz campaign: mutants of every committed certificate.

    python fuzz/run.py [--per-file N] [--seed S] [--max-bytes B]

Writes fuzz/results/certificates-<seed>.json (the tally, every false accept, A/B
disagreement and internal error with the mutation that caused it) and prints the figures
the README's reliability section quotes. Exit 1 if any false accept, disagreement or
internal error was found: keep the mutant as a regression file in certificates/invalid/.
"""

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fuzz import certfuzz as F  # noqa: E402


def main() -> int:
    """The certificate-mutation campaign (:func:`fuzz.certfuzz.run`) over the small
    corpus; writes fuzz/results/certificates-SEED.json; 1 on a false accept, an A/B
    disagreement or an internal error."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-file", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-bytes", type=int, default=400_000,
                    help="skip certificates larger than this (level A on Gram 252 is slow)")
    a = ap.parse_args()
    corpus = F.small_corpus(a.max_bytes)
    t0 = time.perf_counter()
    t = F.run(corpus, a.per_file, seed=a.seed, progress=lambda s: print(s, flush=True))
    out = {"seed": a.seed, "per_file": a.per_file, "files": [p.name for p in corpus],
           "seconds": round(time.perf_counter() - t0, 1),
           "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
           "tally": t.as_dict(), "false_accepts": t.false_accepts,
           "ab_disagreements": t.ab_disagreements, "internal_errors": t.internal_errors}
    path = Path(__file__).with_name("results") / f"certificates-{a.seed}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out["tally"]), f"in {out['seconds']} s -> {path}")
    return 1 if (t.false_accepts or t.ab_disagreements or t.internal_errors) else 0


if __name__ == "__main__":
    sys.exit(main())
