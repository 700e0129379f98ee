"""F-16 loops (LQR and MRAC) on the full Morelli plant: robust bounds that hold for the plant, beside the
polynomial-model bounds, the paper's values and the Monte-Carlo of the full model.

    # 1. the robust solves (the slow part: the per-cell models and their eps take minutes)
    sosvv bound sosvv/f16/data/f16-case1-lqr-plant.toml --order 1,2,3 \
        --certificate-dir certificates/plant --verify [--nominal]
    # 2. this script: re-checks every certificate in certificates/plant with the independent
    #    checker (SOS identities and its own enclosure re-proof), runs the Monte-Carlo of the
    #    full model, reads the polynomial-model bounds recorded in f16_reproduce_orders1-3.json
    python benchmarks/f16_plant.py [--log NAME=cli-output.txt ...] [--recheck]
    # with --log, the verdicts the logged run's --verify printed are used (the checker's
    # enclosure re-proof takes minutes); --recheck runs the checker again on every file

Writes benchmarks/results/f16_plant.{json,md}. Verdict words: "validated for the plant" only
when a certificate about the plant (robust, eps re-proved by the checker) proves J <= 3e-3;
"validated for the polynomial model only" when only the polynomial model's certificate does.
"""

import argparse
import json
import re
import time
from fractions import Fraction
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = ROOT / "benchmarks" / "results"
CERTS = ROOT / "certificates" / "plant"
THRESHOLD = 3e-3


def _num(s) -> float:
    s = str(s)
    return float.fromhex(s) if "x" in s else float(Fraction(s))


def eps_table(doc) -> list:
    """Per cell: its name and eps per row (normalised units; 0 for an exact row)."""
    out = []
    for c in doc["problem"]["cells"]:
        npb = c.get("nonpolynomial")
        out.append({"cell": c.get("name", "?"),
                    "eps": [_num(e) for e in npb["eps"]] if npb else None})
    return out


def check(path: Path) -> dict:
    from sosvv.checker import verify_file

    t0 = time.process_time()
    rep = verify_file(str(path), levels=("A", "B"))
    lv = rep.level("A")
    return {"file": str(path.relative_to(ROOT)), "category": rep.category,
            "proved_bound": lv.gamma_proved_float if lv is not None else None,
            "message": rep.message[:400], "checker_cpu_s": round(time.process_time() - t0, 1)}


def from_log(text: str) -> tuple[dict, dict]:
    """(plant, nominal) per order from a `sosvv bound --certificate-dir D --verify --nominal`
    text output: the checker's verdicts that run printed (no re-check)."""
    plant, nominal, last = {}, {}, None
    row = re.compile(r"^\s*(\d+)\s+(\S+)\s+(\S+)\s+(\S+)\s.*?(\S+\.json) \[([^\]]*)\]")
    nom = re.compile(r"polynomial model \(eps = 0\): bound (\S+) \((certified|solver's)")
    for line in text.splitlines():
        m = row.match(line)
        if m:
            last = int(m.group(1))
            verdict = m.group(6)
            ok = verdict.startswith("proved <=")
            plant[last] = {"file": m.group(5), "category": verdict.split()[0],
                           "proved_bound": float(verdict.split("<=")[1]) if ok else None,
                           "dual_bound": float(m.group(2)), "message": verdict,
                           "checked_by": "the --verify of the logged run"}
            continue
        m = nom.search(line)
        if m and last is not None:
            nominal[last] = {"category": "proved" if m.group(2) == "certified" else "not proved",
                             "proved_bound": float(m.group(1)) if m.group(2) == "certified"
                             else None, "about": "the plant's polynomial models, eps = 0"}
    return plant, nominal


def eps_from_log(text: str) -> list | None:
    """The eps table the logged run printed (cell name, eps per row; e_int' is exact)."""
    cell = re.compile(r"non-polynomial cell (.*): polynomial model with rigorous model error "
                      r"eps: alpha' (\S+), q' (\S+) \(normalised")
    out = [{"cell": m.group(1), "eps": [0.0, float(m.group(2)), float(m.group(3))]}
           for m in map(cell.search, text.splitlines()) if m]
    return out or None


def verdicts(case, orders, plant, model, threshold=THRESHOLD) -> dict:
    out = {}
    for d in orders:
        p, m = plant.get(d), model.get(d)
        if p is not None and p["category"] == "proved" and p["proved_bound"] is not None:
            b = p["proved_bound"]
            if b <= threshold:
                v = "validated for the plant"
            else:
                v = (f"not decided for the plant: proved J <= {b:.4g}, {b / threshold:.3g} x the "
                     f"threshold {threshold:g}")
        elif p is not None:
            v = f"no proof for the plant at this order (checker: {p['category']})"
        else:
            v = "no plant certificate at this order (not run or not finished)"
        if m is not None and m <= threshold and not v.startswith("validated"):
            v += "; validated for the polynomial model only"
        out[d] = v
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", default="1,2,3")
    ap.add_argument("--grid", type=int, default=11, help="Monte-Carlo grid per axis of X0")
    ap.add_argument("--log", action="append", default=[],
                    help="NAME=PATH of a recorded `sosvv bound` output (text), kept verbatim")
    ap.add_argument("--recheck", action="store_true",
                    help="re-check the certificates even when a --log has the run's verdicts")
    ap.add_argument("--note", action="append", default=[],
                    help="NAME=TEXT: a note kept with a loop's results (e.g. an unfinished run)")
    a = ap.parse_args()
    from sosvv.f16.cases import PAPER, build_case
    from sosvv.f16.plantfile import PLANT_VARIANTS

    orders = [int(x) for x in a.orders.split(",")]
    logs = dict(x.split("=", 1) for x in a.log)
    reproduced = json.loads((HERE / "f16_reproduce_orders1-3.json").read_text())
    reproduced = reproduced["rows"] if isinstance(reproduced, dict) else reproduced
    doc = {"command": "python benchmarks/f16_plant.py"
           + "".join(f" --log {k}={v}" for k, v in logs.items())
           + (" --recheck" if a.recheck else ""),
           "threshold": THRESHOLD, "loops": {}}
    for name, (case, controller, pieces) in PLANT_VARIANTS.items():
        cs = build_case(case, controller)
        t0 = time.process_time()
        mc = cs.monte_carlo("full", grid=a.grid, step=1e-3)
        mc_cpu = time.process_time() - t0
        plant, nominal, eps = {}, {}, None
        if name in logs:
            eps = eps_from_log(Path(logs[name]).read_text())
            if not a.recheck:
                plant, nominal = from_log(Path(logs[name]).read_text())
        for d in orders:
            f = CERTS / f"{name}-d{d}.json"
            if f.is_file():
                if d not in plant:
                    plant[d] = check(f)
                eps = eps_table(json.loads(f.read_text()))
            g = CERTS / f"{name}-model-d{d}.json"
            if g.is_file() and d not in nominal:
                nominal[d] = check(g)
        model = {r["order"]: r["certified_bound"] for r in reproduced
                 if r["case"] == case and r["controller"] == controller and r["verdict"] == "proved"}
        loop = {"problem_file": f"sosvv/f16/data/{name}.toml", "case": case,
                "controller": controller, "alpha_pieces": pieces,
                "plant_certificates": plant, "plant_model_eps0_certificates": nominal,
                "eps_per_cell_normalised": eps,
                "eps_max_normalised": (None if eps is None else
                                       [max(c["eps"][i] for c in eps if c["eps"])
                                        for i in range(3)]),
                "polynomial_fit_model_bound": model,
                "paper_bound": {d: PAPER[(case, controller)].bounds[d] for d in orders},
                "paper_monte_carlo": PAPER[(case, controller)].monte_carlo_max,
                "monte_carlo_full_plant": {"max_cost_in_X": mc.max_cost_in_box,
                                           "max_cost": mc.max_cost, "left_X": mc.n_left_box,
                                           "diverged": mc.n_diverged,
                                           "trajectories": mc.n_trajectories, "step_s": 1e-3,
                                           "cpu_s": round(mc_cpu, 1)},
                "verdicts": verdicts(case, orders, plant, model)}
        notes = [t.split("=", 1)[1] for t in a.note if t.split("=", 1)[0] == name]
        if notes:
            loop["notes"] = notes
        if name in logs:
            loop["bound_log"] = Path(logs[name]).read_text().splitlines()
        doc["loops"][name] = loop
    (HERE / "f16_plant.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    (HERE / "f16_plant.md").write_text(markdown(doc))
    print(markdown(doc))


def markdown(doc) -> str:
    lines = ["# F-16 loops on the full Morelli plant", "",
             f"`{doc['command']}` (threshold J <= {doc['threshold']:g} rad^2). Plant bounds are "
             "proved by the independent checker, which also re-proves every model-error "
             "enclosure |F - p| <= eps itself; they hold for the plant. The polynomial-fit "
             "bounds are about the fitted model only.", ""]
    for name, L in doc["loops"].items():
        mc = L["monte_carlo_full_plant"]
        lines += [f"## {name}", "",
                  f"Problem file `{L['problem_file']}`; alpha cut into {L['alpha_pieces']} "
                  f"cells; largest eps (normalised, rows e_int', alpha', q'): "
                  f"{L['eps_max_normalised']}. Monte-Carlo of the full plant "
                  f"({mc['trajectories']} trajectories, RK4 {mc['step_s']:g} s): max J in X "
                  f"{mc['max_cost_in_X']:.3g}, {mc['left_X']} left X. Paper's Monte-Carlo: "
                  f"{L['paper_monte_carlo']:.3g}.", "",
                  *[f"Note: {t}" for t in L.get("notes", [])], "",
                  "| order | plant bound (proved) | plant model, eps = 0 | polynomial-fit model "
                  "bound | paper | verdict |", "|---|---|---|---|---|---|"]
        for d, v in L["verdicts"].items():
            p = L["plant_certificates"].get(d) or L["plant_certificates"].get(str(d))
            n = (L["plant_model_eps0_certificates"].get(d)
                 or L["plant_model_eps0_certificates"].get(str(d)))
            m = L["polynomial_fit_model_bound"].get(d) or L["polynomial_fit_model_bound"].get(str(d))

            def show(c):
                if c is None:
                    return "-"
                return (f"{c['proved_bound']:.4g}" if c["category"] == "proved"
                        and c["proved_bound"] is not None else c["category"])

            lines.append(f"| {d} | {show(p)} | {show(n)} | "
                         f"{'-' if m is None else f'{m:.4g}'} | "
                         f"{L['paper_bound'].get(d, L['paper_bound'].get(str(d)))} | {v} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
