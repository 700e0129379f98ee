"""The F-16 polynomial models as committed, exact data files.

A problem's exact content — every coefficient, every set, the horizon — is
*data*: it must not depend on which BLAS kernel ran a least-squares fit on the
machine that builds it. The polynomial models the certificates are about are
therefore committed as problem files in ``sosvv/f16/data/`` (one per case x
controller x variant; ordinary sosvv problem files, so ``sosvv bound
sosvv/f16/data/f16-case1-lqr.toml --order 2`` works on them), with every
coefficient an exact rational, and the fit's source, options, sample sizes and
sampled errors beside the coefficients in an informational ``[model]`` table.

:func:`~sosvv.f16.cases.build_case` reads these files. Fitting is an explicit,
separate step (:func:`refit`, ``sosvv f16-refit``): it recomputes the fits on
this machine, reports how far each coefficient moved from the committed data
(relative to the row's largest coefficient: floating-point noise is ~1e-15),
and rewrites the files only when asked (``--write``), after which the
certificates of the changed problems must be regenerated.
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import sympy as sp

from ..errors import ModelError
from ..provenance import machine

DATA_DIR = Path(__file__).with_name("data")
FORMAT = "sosvv-f16-model/1"

# Variants with committed data: the manifest sources of certificates/sources.toml.
# name -> (case, controller, variant tokens); "interval" marks the Lambda-interval case.
VARIANTS: dict[str, tuple] = {
    "f16-case1-lqr": (1, "lqr", ()),
    "f16-case1-mrac": (1, "mrac", ()),
    "f16-case1-mrac-anchored": (1, "mrac", ("anchored",)),
    "f16-case2-lqr": (2, "lqr", ()),
    "f16-case2-mrac": (2, "mrac", ()),
    "f16-case3-lqr": (3, "lqr", ()),
    "f16-case3-mrac": (3, "mrac", ()),
    "f16-case3-lqr-sideslip-deg-eint20": (3, "lqr", ("sideslip-deg", "eint=20")),
    "f16-case3-mrac-sideslip-deg-eint20": (3, "mrac", ("sideslip-deg", "eint=20")),
    "f16-case1-lqr-Lambda0.4-1": ("interval", (0.4, 1.0)),
}


def data_path(name: str) -> Path:
    """The data file of a variant ``name`` (``sosvv/f16/data/NAME.toml``)."""
    return DATA_DIR / f"{name}.toml"


def has_data(name: str) -> bool:
    """A committed exact data file exists for ``name``."""
    return name in VARIANTS and data_path(name).is_file()


# ------------------------------------------------------------------ writing
def _rat(c) -> str:
    c = sp.Rational(c)
    return str(c.p) if c.q == 1 else f"{c.p}/{c.q}"


def _poly_text(expr, gens) -> str:
    """An exact polynomial as text: one term per line, graded order, rational coefficients."""
    expr = sp.expand(sp.sympify(expr))
    expr = expr.xreplace({f: sp.Rational(f) for f in expr.atoms(sp.Float)})
    if expr == 0:
        return "0"
    p = sp.Poly(expr, *gens)
    terms = sorted(p.terms(), key=lambda mc: (sum(mc[0]), tuple(-e for e in mc[0])))
    out = []
    for k, (mon, c) in enumerate(terms):
        c = sp.Rational(c)
        sign = "-" if c < 0 else "+"
        mag = _rat(abs(c))
        factors = [f"{g}" if e == 1 else f"{g}**{e}" for g, e in zip(gens, mon) if e]
        body = "*".join(([mag] if (mag != "1" or not factors) else []) + factors)
        out.append((f"-{body}" if sign == "-" else body) if k == 0 else f"{sign} {body}")
    return "\n".join(out)


def _toml_str(s: str) -> str:
    if "\n" in s:
        return '"""\n' + s + '"""'
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return '"inf"' if v > 0 else ('"-inf"' if v < 0 else '"nan"')
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '"none"'
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


@dataclass(frozen=True)
class CaseData:
    """What a data file holds beside the problem: the fit record (informational)."""

    name: str
    problem: object  # sosvv.model.Problem
    model: dict  # the [model] table


def render(problem, model: dict) -> str:
    """The text of a data file for ``problem`` (user units) and its ``[model]`` record."""
    syms = list(problem.symbols)
    params = list(problem.parameters)
    states = [s for s in problem.states if s.symbol not in params]
    gens = [problem.time] + syms
    L = [
        f"# {problem.name}: the polynomial model sosvv's certificates of this problem are about.",
        "# Exact data (every coefficient an exact rational; box bounds are binary64 values, written",
        "# so that they read back exactly). Not a fit: `sosvv f16-refit` recomputes the fit and",
        "# reports the difference; `sosvv f16-refit --write` rewrites this file. The [model] table",
        "# is informational (what was fitted, how, and the sampled errors); it is not part of the",
        "# problem and not in any hash.",
        f"name = {_toml_str(problem.name)}",
        "",
        "[time]",
        f'symbol = "{problem.time}"',
        f"horizon = {problem.horizon!r}",
        f'unit = "{problem.time_unit}"',
    ]
    for s in states:
        L += ["", "[[states]]", f'name = "{s.symbol}"', f"unit = {_toml_str(s.unit)}"]
    for label, box in (("X", problem.X), ("X0", problem.X0)):
        b = box.bounds
        items = ", ".join(f"{s} = [{float(b[s][0])!r}, {float(b[s][1])!r}]" for s in syms
                          if s in b and s not in params)
        L += ["", f"[{label}]", f"box = {{ {items} }}"]
    if params:
        L += ["", "[parameters]"]
        for p, (lo, hi) in problem.parameters.items():
            L.append(f"{p} = [{float(lo)!r}, {float(hi)!r}]")
    L += ["", "[cost]", f"terminal = {_toml_str(_poly_text(problem.terminal_cost, syms))}"]
    nstate = len(states)
    for c in problem.cells:
        L += ["", "[[cells]]", f"name = {_toml_str(c.name)}",
              "region = [" + ", ".join(_toml_str(_poly_text(g, gens)) for g in c.region) + "]",
              "dynamics = ["]
        for f in list(c.dynamics)[:nstate]:
            L.append(_toml_str(_poly_text(f, gens)) + ",")
        L.append("]")
    L += ["", "[model]"]
    scalars = {k: v for k, v in model.items() if not isinstance(v, list) or
               not (v and isinstance(v[0], dict))}
    tables = {k: v for k, v in model.items() if k not in scalars}
    for k, v in scalars.items():
        L.append(f"{k} = {_toml_value(v)}")
    for k, rows in tables.items():
        for row in rows:
            L += ["", f"[[model.{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in row.items()]
    return "\n".join(L) + "\n"


def write(problem, model: dict, path: Path) -> Path:
    """Write a data file atomically (unique temporary file, fsync, rename)."""
    from ..atomic import write_text_atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, render(problem, model))


# ------------------------------------------------------------------ reading
def load(name: str) -> CaseData:
    """The committed problem ``name`` (a key of :data:`VARIANTS`) and its fit record."""
    from ..errors import ProblemFileError
    from ..problemfile import load_problem

    path = data_path(name)
    if not path.is_file():
        raise ModelError(f"no committed F-16 model data {path.name} (known: {sorted(VARIANTS)})")
    problem, _ = load_problem(path)
    try:
        model = tomllib.loads(path.read_text(encoding="utf-8")).get("model", {})
    except (OSError, tomllib.TOMLDecodeError) as exc:  # pragma: no cover - load_problem read it
        raise ProblemFileError(f"{path}: {exc}") from None
    if model.get("format") != FORMAT:
        raise ProblemFileError(f"{path}: field 'model.format': expected {FORMAT!r}, "
                               f"got {model.get('format')!r}")
    return CaseData(name=name, problem=problem, model=model)


# ------------------------------------------------------------------ refitting
def fitted(name: str):
    """(Problem, model record) fitted now, on this machine (the floating-point step)."""
    v = VARIANTS[name]
    if v[0] == "interval":
        from .interval import effectiveness_interval_case

        problem, fit = effectiveness_interval_case(v[1], check_points=20_000)
        model = _model_record(fit.source, [("all", fit, None)], "effectiveness_interval_case",
                              {"lam": list(v[1]), "fit_degree": 3, "eps": 1e-3,
                               "check_points": 20_000})
        return problem, model
    from .cases import variant_kwargs, fit_case

    case, controller, tokens = v
    kw = variant_kwargs(tokens)
    spec = fit_case(case, controller, **kw)
    cells = [(c.name, c.plant_fit, c.reference) for c in spec.cells]
    opts = {"case": case, "controller": controller, "variant": list(tokens), "fit_degree": 3,
            "reference_degree": 1, "eps": 1e-3, "w_bound": 30.0,
            "eint_bound": float(kw.get("eint_bound", 10.0)),
            "anchor_equilibrium": bool(kw.get("anchor_equilibrium", False)),
            "check_points": 50_000}
    model = _model_record(cells[0][1].source, cells, "build_case", opts,
                          options=spec.options)
    return spec.problem, model


def _model_record(source, cells, builder, build_options, options=None) -> dict:
    rec = {
        "format": FORMAT,
        "what": ("least-squares polynomial model of the alpha' and q' rows of the full model "
                 "(saturated elevator, exact trig) per cell; the other rows are the closed "
                 "loop's own polynomial rows with the controller's gains as computed in floating "
                 "point. Errors are SAMPLED (max over the check sample), not rigorous bounds."),
        "source": source,
        "builder": builder,
        "fit_method": ("total degree 3, Legendre basis in the box-scaled variables, "
                       "Chebyshev-Lobatto tensor grid of max(2 d + 3, 9) nodes per axis, "
                       "numpy.linalg.lstsq"),
        "fitted_at": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "machine": " / ".join(f"{k} {v}" for k, v in machine().items()),
    }
    rec.update({f"build_{k}": v for k, v in build_options.items()})
    if options is not None:
        rec["f16_options"] = " ".join(f"{f}={getattr(options, f)!r}"
                                      for f in options.__dataclass_fields__)
    rows = []
    for name, fit, ref in cells:
        row = {
            "name": name,
            "fit_box": [list(map(float, b)) for b in fit.box],
            "fit_points": int(fit.n_fit_points),
            "check_points": int(fit.n_check_points),
            "rows": ["alpha", "q"],
            "max_error": [r.max_error for r in fit.rows],
            "rms_error": [r.rms_error for r in fit.rows],
            "max_abs_value": [r.max_abs_value for r in fit.rows],
            "argmax_error": [list(r.argmax_error) for r in fit.rows],
        }
        if ref is not None:
            row["reference_interval"] = list(ref.interval)
            row["reference_max_error"] = list(ref.max_error)
            row["reference"] = [str(sp.nsimplify(0) + p) for p in ref.polynomials]
        rows.append(row)
    rec["cells"] = rows
    return rec


def coefficient_distance(a, b) -> float:
    """Largest |coefficient difference| / max |coefficient| over every row, region and the
    cost of two problems with the same structure (inf if the structure differs)."""
    A, B = a.normalized, b.normalized
    if len(A.cells) != len(B.cells) or A.variables != B.variables:
        return math.inf

    def d(p, q) -> float:
        cp = dict(zip(map(tuple, p.exps), p.coefs))
        cq = dict(zip(map(tuple, q.exps), q.coefs))
        scale = max([abs(Fraction(v)) for v in list(cp.values()) + list(cq.values())] or [1])
        if scale == 0:
            return 0.0
        keys = set(cp) | set(cq)
        return max(float(abs(Fraction(cp.get(k, 0)) - Fraction(cq.get(k, 0))) / scale)
                   for k in keys) if keys else 0.0

    out = d(A.terminal_cost, B.terminal_cost)
    for ca, cb in zip(A.cells, B.cells):
        if len(ca.region) != len(cb.region):
            return math.inf
        for p, q in list(zip(ca.dynamics, cb.dynamics)) + list(zip(ca.region, cb.region)):
            out = max(out, d(p, q))
    return out


def refit(names=None, *, write_files: bool = False, progress=print) -> dict[str, float]:
    """Fit every committed model again here; return name -> coefficient distance to the data.

    With ``write_files`` the data files are rewritten from the new fits (then every
    certificate of a changed problem must be regenerated: its pin no longer matches)."""
    out = {}
    for name in names or VARIANTS:
        if name not in VARIANTS:
            raise ModelError(f"unknown F-16 model {name!r}; known: {sorted(VARIANTS)}")
        problem, model = fitted(name)
        dist = coefficient_distance(problem, load(name).problem) if has_data(name) else math.inf
        out[name] = dist
        if write_files:
            write(problem, model, data_path(name))
        if progress:
            progress(f"{name}: max relative coefficient change {dist:.3g}"
                     + (" (rewritten)" if write_files else ""))
    return out


def add_parser(sub) -> None:
    """``sosvv f16-refit``: the explicit floating-point step, kept apart from every problem."""
    p = sub.add_parser(
        "f16-refit", help="fit the F-16 polynomial models again and compare with the committed data",
        description="Recompute the least-squares fits (and gains) of the committed F-16 models "
        "on this machine and report, per model, the largest coefficient change relative to the "
        "row's largest coefficient. The problems sosvv solves and the certificates' pins come "
        "from the data files in sosvv/f16/data/, never from a fit; --write rewrites those files "
        "from the new fits (then regenerate the certificates of every changed model: their pins "
        "no longer match).")
    p.add_argument("--only", action="append", metavar="NAME", choices=sorted(VARIANTS),
                   help="only this model (repeatable)")
    p.add_argument("--write", action="store_true", help="rewrite the data files from the new fits")
    p.add_argument("--tolerance", type=float, default=1e-9,
                   help="exit 1 when a model moved by more than this (default 1e-9)")
    p.add_argument("--json", action="store_true",
                   help="one JSON document: the change per model, the largest, the exit code")
    p.add_argument("--quiet", action="store_true", help="print nothing; the exit code says it")
    p.set_defaults(func=_cmd_refit)


def _cmd_refit(args) -> int:
    import json

    if not (args.tolerance >= 0):
        raise ModelError(f"--tolerance {args.tolerance!r} must be >= 0")
    text = not (args.json or args.quiet)
    dist = refit(args.only, write_files=args.write, progress=print if text else None)
    worst = max(dist.values())
    code = 0 if args.write or worst <= args.tolerance else 1
    if args.json:
        print(json.dumps({"models": dist, "largest": worst, "tolerance": args.tolerance,
                          "written": bool(args.write), "exit_code": code}, indent=1))
    elif text:
        print(f"largest relative coefficient change {worst:.3g} (tolerance {args.tolerance:g})")
    return code


__all__ = ["DATA_DIR", "VARIANTS", "CaseData", "coefficient_distance", "data_path", "fitted",
           "has_data", "load", "refit", "render", "write"]
