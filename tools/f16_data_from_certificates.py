"""One-off migration (kept for the record): write sosvv/f16/data/*.toml from the committed
certificates, so that the data files hold exactly the polynomial models the committed
certificates are about (fitted on 2026-12-13 on the machine that made them).

For every F-16 model the exact normalised dynamics, cell regions and terminal cost are read
from a committed certificate of that model and mapped back to user units exactly
(f_i(t, x) = (s_i / T) F_i(t / T, (x - o) / s)); the [model] record (fit options, sample
sizes, sampled errors) comes from a fit on this machine. Then every manifest entry's problem
hash, rebuilt from the new data file, is compared with its pin.

    python tools/f16_data_from_certificates.py
"""

import json
import sys
import tomllib
import types
from fractions import Fraction
from pathlib import Path

import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sosvv.f16 import data as D  # noqa: E402
from sosvv.f16.cases import Variant  # noqa: E402
from sosvv.regenerate import _problem_hash_from_source, load_source  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
manifest = tomllib.loads((ROOT / "certificates/sources.toml").read_text())["certificate"]
pins = json.loads((ROOT / "certificates/lock.json").read_text())["certificates"]


def source_of(name):
    """The manifest source of a committed F-16 data set (:meth:`Variant.source`)."""
    v = D.VARIANTS[name]
    if v[0] == "interval":
        return f"f16-interval:{v[1][0]:g}:{v[1][1]:g}"
    return Variant.from_tokens(v[2]).source(v[0], v[1])


def user_poly(p, gens, subs, factor=1):
    """A certificate polynomial ``p`` (exact) in user units: ``factor * sum c_k
    prod subs[g]^e_k`` over the generators ``gens``, expanded."""
    expr = 0
    for e, c in zip(p["exponents"], p["coefficients"]):
        term = sp.Rational(Fraction(c).numerator, Fraction(c).denominator)
        for g, k in zip(gens, e):
            term *= subs[g] ** k
        expr += term
    return sp.expand(factor * expr)


bad = 0
for name in D.VARIANTS:
    src = source_of(name)
    entries = [e for e in manifest if e["source"] == src]
    cert = next((e for e in entries if e.get("kind", "bound") == "bound"), entries[0])
    prob = json.loads((ROOT / "certificates" / cert["output"]).read_text())["problem"]
    fitted, model = D.fitted(name)
    T = Fraction(prob["scaling"]["time"]["scale"])
    assert Fraction(prob["scaling"]["time"]["offset"]) == 0
    syms = list(fitted.symbols)
    gens = [sp.Symbol(v) for v in prob["variables"]]
    sub = {gens[0]: fitted.time / sp.Rational(T.numerator, T.denominator)}
    scales = []
    for g, s, st in zip(gens[1:], syms, prob["scaling"]["states"]):
        assert st["name"] == str(s), (st["name"], s)
        o, k = Fraction(st["offset"]), Fraction(st["scale"])
        o, k = sp.Rational(o.numerator, o.denominator), sp.Rational(k.numerator, k.denominator)
        sub[g] = (s - o) / k
        scales.append(k)
    Tq = sp.Rational(T.numerator, T.denominator)
    cells = []
    for c, fc in zip(prob["cells"], fitted.cells):
        assert c["name"] == fc.name
        dyn = [user_poly(p, gens, sub, k / Tq) for p, k in zip(c["dynamics"], scales)]
        reg = [user_poly(p, gens, sub) for p in c["region"]]
        cells.append(types.SimpleNamespace(name=c["name"], dynamics=dyn, region=reg))
    phi = (user_poly(prob["terminal_cost"], gens, sub) if "terminal_cost" in prob
           else fitted.terminal_cost)
    view = types.SimpleNamespace(
        name=fitted.name, symbols=fitted.symbols, parameters=fitted.parameters,
        states=fitted.states, time=fitted.time, horizon=fitted.horizon,
        time_unit=fitted.time_unit, X=fitted.X, X0=fitted.X0, terminal_cost=phi, cells=cells)
    model["fitted_at"] = "2026-12-13 (the fit the committed certificates were made from)"
    model["machine"] = ("not recorded (the certificates' machine); the sampled errors below "
                        "are of a refit on " + model["machine"])
    D.write(view, model, D.data_path(name))
    data = D.load(name)
    print(name, "refit distance", f"{D.coefficient_distance(fitted, data.problem):.3g}")
    for e in entries:
        problem = load_source(e["source"], ROOT)
        committed = json.loads((ROOT / "certificates" / e["output"]).read_text())
        h = _problem_hash_from_source(e, problem, committed)
        ok = h == pins[e["output"]]
        bad += not ok
        print(f"   {e['output']}: {'pin ok' if ok else 'MISMATCH'}")
sys.exit(1 if bad else 0)
