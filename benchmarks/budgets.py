"""The speed targets that used to be assertions in tests (a wall-clock limit in a test
fails whenever the machine is busy; here they are figures).

Usage (from the repository root; see benchmarks/README.md)::

    nice python benchmarks/budgets.py                # about a minute
    nice python benchmarks/budgets.py --tag budgets_here --repeat 3

Measured, every one in its own child process (peak memory = that child's ``ru_maxrss``):

- **checker at scale**: one Gram block of all monomials of degree <= 5 in 3, 4, 5 states
  (56, 126, 252 rows; solver-like hex-float entries, a 2^-60 identity error on every
  coefficient) through the exact identity, the residual/absorption, level A (ball LDL^T)
  and level B (Rump). Target: the 252 block in <= 10 s wall in all (was
  tests/test_checker_scale.py ``total < 10.0``). Ratios: each size / the 56 block of the
  same run (the scaling, free of the machine's speed).
- **Monte-Carlo speed-up**: ``compare_with_paper_method`` (process CPU seconds of the
  vectorised integrator vs the paper's per-trajectory loop, extrapolated), on the toy
  x' = -x (50 trajectories, the old tests/test_f16_montecarlo.py case) and on F-16
  case 1 LQR (grid 3^3). Target: speed-up > 1 (was ``c.speedup > 1``).
- **baseline**: a child that only imports sosvv.checker (its peak memory).

Wall times on a shared machine are inflated by the load (printed with the table); CPU
seconds are the steadier figure. Results: ``benchmarks/results/<tag>.json`` and ``.md``.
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
BUDGET_252_S = 10.0


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _clock():
    return time.perf_counter(), time.process_time()


def _since(t):
    return time.perf_counter() - t[0], time.process_time() - t[1]


# ------------------------------------------------------------------ child side
def checker_block(nst: int) -> dict:
    import itertools
    from fractions import Fraction

    import numpy as np

    from sosvv import format as fmt
    from sosvv.checker import poly as P
    from sosvv.checker.loader import Multiplier, Obligation
    from sosvv.checker.obligations import DerivedObligation
    from sosvv.checker.verify import level_a_obligation, level_b_obligation, residual

    basis = sorted((0,) + e for e in itertools.product(range(6), repeat=nst) if sum(e) <= 5)
    n = len(basis)
    rng = np.random.default_rng(0)
    M = rng.standard_normal((n, n)) / np.sqrt(n)
    Q = M @ M.T + 1e-3 * np.eye(n)
    text = tuple(fmt.encode_number(float(Q[i, j])) for j in range(n) for i in range(j + 1))
    gram = tuple(Fraction(float.fromhex(s)) for s in text)
    out = {"n": n}
    t = _clock()
    target = P.gram_form(basis, gram)
    for k, e in enumerate(sorted(target)):
        target[e] += Fraction((-1) ** k, 2**60)
    out["identity_s"], out["identity_cpu"] = _since(t)
    nv = nst + 1
    box = ({(0,) * nv: Fraction(1), tuple(2 if i == 1 else 0 for i in range(nv)): Fraction(-1)},)
    d = DerivedObligation("initial", None, "initial", target, {}, box, True, nv)
    o = Obligation("initial", "initial", None, (Multiplier(None, tuple(basis), gram, text),))
    t = _clock()
    res = residual(d, o)
    out["residual_s"], out["residual_cpu"] = _since(t)
    names = ("t",) + tuple(f"x{i}" for i in range(nst))
    t = _clock()
    a = level_a_obligation(d, o, res, names)
    out["A_s"], out["A_cpu"] = _since(t)
    t = _clock()
    b = level_b_obligation(d, o, res, names)
    out["B_s"], out["B_cpu"] = _since(t)
    out["total_s"] = out["identity_s"] + out["residual_s"] + out["A_s"] + out["B_s"]
    out["total_cpu"] = out["identity_cpu"] + out["residual_cpu"] + out["A_cpu"] + out["B_cpu"]
    out["A"], out["B"] = a.status, b.status
    return out


def montecarlo(which: str) -> dict:
    import numpy as np

    from sosvv.f16.montecarlo import SimModel, compare_with_paper_method, grid_samples

    if which == "toy":
        model = SimModel(name="x' = -x", field=lambda t, X: -X, horizon=10.0,
                         box=np.array([[-1.0, 1.0]]), cost=lambda X: X[0] ** 2)
        X0 = np.linspace(-0.5, 0.5, 50)[None, :]
        c = compare_with_paper_method(model, X0, step=1e-2, baseline_seconds_of_flight=0.05)
    else:
        from sosvv.f16.cases import build_case

        cs = build_case(1, "lqr", check_points=2000)
        X0 = grid_samples(cs.X0, [3] * cs.X0.shape[0])
        c = compare_with_paper_method(cs.poly_model, X0, step=1e-3)
    return {"trajectories": c.n_trajectories, "vectorised_cpu": c.vectorised_seconds,
            "baseline_cpu": c.baseline_seconds, "measured_steps": c.measured_steps,
            "speedup": c.speedup}


def child(task: dict) -> dict:
    if task["kind"] == "baseline":
        import sosvv.checker  # noqa: F401

        out = {}
    elif task["kind"] == "checker":
        out = checker_block(task["states"])
    else:
        out = montecarlo(task["model"])
    out["peak_mb"] = _peak_mb()
    return out


# ----------------------------------------------------------------- parent side
def run_child(task: dict) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(task)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(HERE.parent)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1:] or [f"exit {p.returncode}"]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["child_wall_s"] = wall
    return out


def _best(runs: list[dict], key: str) -> dict:
    ok = [r for r in runs if "error" not in r]
    return min(ok, key=lambda r: r[key]) if ok else runs[0]


def report(rows: dict, meta: dict) -> str:
    L = [f"# budgets ({meta['date']}, {meta['machine']}, load {meta['load']})", ""]
    L.append("## Checker at scale (best of the repeats; ratios to the 56 block of this run)")
    L.append("")
    L.append("| rows | identity s | residual s | A s | B s | total s | total CPU s | "
             "total / 56-block | A | B | peak MB |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    base = rows["checker"].get(3, {})
    for nst in sorted(rows["checker"]):
        r = rows["checker"][nst]
        if "error" in r:
            L.append(f"| {nst} states | error: {r['error']} |")
            continue
        ratio = r["total_s"] / base["total_s"] if base.get("total_s") else float("nan")
        L.append(f"| {r['n']} | {r['identity_s']:.2f} | {r['residual_s']:.2f} | {r['A_s']:.2f} | "
                 f"{r['B_s']:.2f} | {r['total_s']:.2f} | {r['total_cpu']:.2f} | {ratio:.1f}x | "
                 f"{r['A']} | {r['B']} | {r['peak_mb']:.0f} |")
    big = rows["checker"].get(5, {})
    if "total_s" in big:
        met = big["total_s"] <= BUDGET_252_S and big["A"] == big["B"] == "proved"
        L += ["", f"Target: 252 block proved at A and B in <= {BUDGET_252_S:g} s wall: "
                  f"{'met' if met else 'MISSED'} ({big['total_s']:.2f} s wall, "
                  f"{big['total_cpu']:.2f} s CPU)."]
    L += ["", "## Monte-Carlo: vectorised vs the paper's per-trajectory loop (process CPU s)", "",
          "| model | trajectories | vectorised CPU s | loop CPU s (extrapolated) | speed-up | "
          "target > 1 | peak MB |", "|---|---|---|---|---|---|---|"]
    for name, r in rows["montecarlo"].items():
        if "error" in r:
            L.append(f"| {name} | error: {r['error']} |")
            continue
        L.append(f"| {name} | {r['trajectories']} | {r['vectorised_cpu']:.3f} | "
                 f"{r['baseline_cpu']:.3g} | {r['speedup']:.0f}x | "
                 f"{'met' if r['speedup'] > 1 else 'MISSED'} | {r['peak_mb']:.0f} |")
    L += ["", f"Baseline child (imports sosvv.checker only): {rows['baseline'].get('peak_mb', 0):.0f} MB."]
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--repeat", type=int, default=1, help="repeats per measurement (best kept)")
    ap.add_argument("--tag", default="budgets", help="results/<tag>.json and .md")
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    rows = {"baseline": run_child({"kind": "baseline"}), "checker": {}, "montecarlo": {}}
    for nst in (3, 4, 5):
        runs = [run_child({"kind": "checker", "states": nst}) for _ in range(args.repeat)]
        rows["checker"][nst] = _best(runs, "total_s")
        print(f"checker {nst} states: {rows['checker'][nst]}", file=sys.stderr, flush=True)
    for model in ("toy", "f16-case1-lqr"):
        runs = [run_child({"kind": "montecarlo", "model": model}) for _ in range(args.repeat)]
        rows["montecarlo"][model] = _best(runs, "vectorised_cpu")
        print(f"montecarlo {model}: {rows['montecarlo'][model]}", file=sys.stderr, flush=True)
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "machine": " ".join(x for x in (platform.machine(), platform.processor(),
                                            f"{os.cpu_count()} CPUs") if x),
            "load": " ".join(f"{x:.1f}" for x in os.getloadavg()), "python": platform.python_version(),
            "repeat": args.repeat}
    text = report(rows, meta)
    print(text)
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    (res / f"{args.tag}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (res / f"{args.tag}.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
