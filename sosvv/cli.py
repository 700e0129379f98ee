"""The ``sosvv`` command line: thin wrappers over library functions.

Exit codes: 0 success (for ``verify``: every file proved), 1 a result that is
not a success (rejected certificate, failed solve; for ``bound``, ``barrier``
and ``lyapunov`` with ``--verify``: any written certificate the checker does
not prove), 2 bad input (malformed file, unknown option). Errors are one-line
messages, never tracebacks (``SOSVV_DEBUG=1`` shows the traceback of an
unexpected internal error). Names and messages that come from a file are
printed escaped (``sosvv.checker.report.escape``): no control characters.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
from pathlib import Path

from . import __version__
from .atomic import check_output_dir, output_path
from .errors import SosvvError


def parse_orders(text: str) -> list[int]:
    """``"3"`` -> [3]; ``"1..5"`` -> [1..5]; ``"2,4"`` -> [2, 4]."""
    out: list[int] = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if ".." in part:
                a, b = part.split("..")
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad order list {text!r} (use 3, 1..5 or 2,4)") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"orders must be integers >= 1, got {text!r}")
    return out


def _setting(text: str):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"setting must be KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    for conv in (int, float):
        try:
            return k, conv(v)
        except ValueError:
            pass
    if v.lower() in ("true", "false"):
        return k, v.lower() == "true"
    return k, v


def _esc(text) -> str:
    """Text from a file, printable: no newline or terminal escape survives."""
    from .checker.report import escape

    return escape(text)


def _fmt(v) -> str:
    try:
        return f"{float(v):.6g}"
    except (TypeError, ValueError):
        return str(v)


def cmd_bound(args) -> int:
    from .bound import DEFAULT_BACKOFFS, bound, write_order_certificate
    from .problemfile import load_problem

    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or parse_orders(",".join(str(o) for o in defaults.get("orders", [2, 3])))
    solver = args.solver or defaults.get("solver", "auto")
    settings = dict(defaults.get("settings", {}))
    settings.update(dict(args.setting or []))
    if args.form:
        settings["form"] = args.form
    check_solver(solver, settings)  # a usage error (exit 2) before any work
    margin = None if args.no_margin else (args.margin if args.margin is not None
                                          else defaults.get("margin", DEFAULT_BACKOFFS))
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr)) if not args.quiet else None
    rows = []
    if not args.json:
        print(f"{_esc(problem.name)}: maximise phi(x(T)), T = {problem.horizon:g} {_esc(problem.time_unit)}, "
              f"{len(problem.states)} states, {len(problem.cells)} cell(s); solver {solver}")
        for line in _model_error_lines(problem):
            print(line)
        print(f"{'order':>5} {'dual (SOS)':>14} {'primal (moment)':>16} {'certified':>12} "
              f"{'cert/g*-1':>9} {'status':>15} {'build s':>8} {'solve s':>8} {'cpu s':>8} {'peak MB':>8}  certificate")
    robust = bool(_model_error_lines(problem))
    worst = 0
    done, w_last = [], None  # for --plot: the orders solved and the last worst case
    for d in orders:
        try:
            r = bound(problem, d, solver=solver, settings=settings, margin=margin,
                      primal=args.primal, verbose=args.log, progress=prog,
                      certify=not args.no_margin)
        except SosvvError as exc:
            if args.json:
                rows.append({"order": d, "error": str(exc)})
            else:
                print(f"{d:>5}  error: {_esc(exc)}")
            worst = max(worst, 1)
            continue
        cert = ""
        verdict = None
        if args.certificate_dir and r.margin is not None:
            path = output_path(args.certificate_dir, f"{problem.name}-d{d}")
            write_order_certificate(r, path)
            cert = str(path)
            if args.verify:
                verdict = _verify_file(path)
                cert += f" [{verdict}]"
                if not verdict.startswith("proved"):
                    worst = max(worst, 1)  # a written certificate the checker does not prove
        done.append(r)
        proved_empty = r.empty and r.certified == "proved" and bool(r.conclusions)
        if not r.status.converged and not proved_empty:
            worst = max(worst, 1)
        row = {"order": d, "dual_bound": r.dual_bound, "primal_bound": r.primal_bound,
               "status": r.status.value, "build_seconds": r.build_seconds,
               "solve_seconds": r.solve_seconds, "cpu_seconds": r.cpu_seconds,
               "peak_rss_mb": r.peak_rss_mb, "sizes": r.sizes, "certificate": cert or None,
               "certified_bound": r.certified_bound, "certified_excess": r.certified_excess,
               "checker": r.certified, "backoff": r.backoff,
               "verdict": verdict, "notes": r.notes, "conclusions": r.conclusions}
        if robust:
            row["eps_max"] = problem.max_model_error
        if robust and getattr(args, "nominal", False):
            row["nominal"] = _nominal_row(args, problem, d, solver, settings, margin, prog)
        rows.append(row)
        if not args.json:
            cb = _fmt(r.certified_bound) if r.certified_bound is not None else (r.certified or "-")
            ex = f"{r.certified_excess:.1e}" if r.certified_excess is not None else "-"
            print(f"{d:>5} {_fmt(r.dual_bound):>14} {_fmt(r.primal_bound):>16} {cb:>12} {ex:>9} "
                  f"{r.status.value:>15} "
                  f"{r.build_seconds:8.2f} {r.solve_seconds:8.2f} {r.cpu_seconds:8.2f} "
                  f"{r.peak_rss_mb:8.0f}  {_esc(cert)}", flush=True)
            for c in r.conclusions:
                print(f"{'':>5} => {_esc(c)} (proved by the checker)")
            if "nominal" in row:
                print(f"{'':>5}    {_nominal_text(row['nominal'], r)}")
            if robust:
                print(f"{'':>5}    eps <= {problem.max_model_error:.3g} (largest model error, "
                      "normalised units)")
            if robust and r.certified == "proved":
                print(f"{'':>5} => the bound holds for the non-polynomial system itself, with the "
                      "model error eps stated above (the checker re-proved |F - p| <= eps)")
        if getattr(args, "worst", False) and r.status.has_iterate and not r.empty and not robust:
            from .worst import worst_initial_state

            w = worst_initial_state(problem, r, bound=r.certified_bound if r.certified_bound
                                    is not None else r.dual_bound)
            row["worst"] = w.to_dict() if w is not None else None
            w_last = (r, w)
            if not args.json:
                print(f"{'':>5} {_esc(w.to_text()) if w else 'worst initial state: no start of X0 could be simulated inside X'}"
                      + ("" if w is None or r.certified_bound is not None else " (bound: solver's number, not certified)"))
    if args.plot and done:
        _bound_plots(args, problem, done, w_last, robust)
    if args.json:
        doc = {"problem": problem.name, "solver": solver, "orders": rows}
        if robust:  # eps per non-polynomial cell and row (normalised units; null: polynomial row)
            doc["model_error"] = [
                {"cell": c.name, "eps": [float(e) if t is not None else None
                                         for e, t in zip(c.model_error, c.expressions)]}
                for c in problem.normalized.cells if c.model_error is not None]
        print(json.dumps(doc, indent=1))
    elif not args.certificate_dir:
        print("(dual/primal: solver numbers, not proofs; certified: proved by the independent checker "
              "on the margin solution; --certificate-dir DIR --verify writes and re-checks the files)")
    return worst


def _nominal_row(args, problem, d, solver, settings, margin, prog) -> dict:
    """--nominal: the same order on the polynomial model alone (eps forced to 0)."""
    from .bound import bound, write_order_certificate

    nom = problem.nominal()
    try:
        r = bound(nom, d, solver=solver, settings=settings, margin=margin, primal=args.primal,
                  verbose=args.log, progress=prog, certify=not args.no_margin)
    except SosvvError as exc:
        return {"error": str(exc)}
    out = {"dual_bound": r.dual_bound, "certified_bound": r.certified_bound,
           "checker": r.certified, "status": r.status.value, "certificate": None,
           "about": "the polynomial model only (eps = 0), not the non-polynomial system"}
    if args.certificate_dir and r.margin is not None:
        path = output_path(args.certificate_dir, f"{nom.name}-d{d}")
        write_order_certificate(r, path)
        out["certificate"] = str(path)
        if args.verify:
            out["verdict"] = _verify_file(path)
    return out


def _nominal_text(nom: dict, r) -> str:
    """One line: the polynomial model's bound (eps = 0) beside the robust one, and the growth."""
    if "error" in nom:
        return f"polynomial model (eps = 0): error: {_esc(nom['error'])}"
    cb = nom["certified_bound"]
    b0 = cb if cb is not None else nom["dual_bound"]
    what = "certified" if cb is not None else "solver's number, not certified"
    grow = ""
    d0, d1 = nom["dual_bound"], r.dual_bound  # the growth between the solver's optima: the
    if d0 is not None and d1 is not None:     # certificates' back-offs would blur it
        grow = f"; growth of gamma* from eps = 0 to the rigorous eps: {_fmt(d1 - d0)}"
        if d0 > 0:
            grow += f" (x{d1 / d0:.3g})"
    return (f"polynomial model (eps = 0): bound {_fmt(b0)} ({what}; for the polynomial model "
            f"only){grow}")


def _bound_plots(args, problem, done, w_last, robust) -> None:
    """--plot for bound: the bounds against order, and v(0, .) of the last order
    with a value function, X0 and the simulated worst trajectories."""
    plots = _plot_module()
    last = next((r for r in reversed(done) if r.status.has_iterate and not r.empty), None)
    w = None
    if last is not None and not robust:
        if w_last is not None and w_last[0] is last:
            w = w_last[1]
        else:
            from .worst import worst_initial_state

            w = worst_initial_state(problem, last, bound=last.certified_bound)
    unit = ""
    _plot(args, f"{problem.name}-bounds", plots.plot_bounds, done,
          monte_carlo=None if w is None else w.cost, unit=unit)
    if last is not None:
        # a non-polynomial problem: no simulation of its polynomial model
        _plot(args, f"{problem.name}-value-d{last.order}", plots.plot_value_function, problem,
              last, worst=w, trajectories=0 if robust else 3)


def check_solver(solver, settings=None) -> None:
    """Unknown solver names and settings are usage errors (exit 2) before any work."""
    from .solvers.base import check_solver as check

    check(solver, settings)


def _check_dir(args) -> None:
    """A bad --certificate-dir or --plot DIR is a typed error before the solve, not after it."""
    if getattr(args, "certificate_dir", None):
        check_output_dir(args.certificate_dir)
    if getattr(args, "plot", None):
        check_output_dir(args.plot, what="--plot")
        _plot_module()  # matplotlib missing: a typed error (exit 2) before any solve


def _plot_module():
    """sosvv.plots, with matplotlib on the non-interactive Agg backend (no display needed)."""
    try:
        import matplotlib
    except ImportError:
        from .plots import PlotDependencyError

        raise PlotDependencyError("--plot needs matplotlib: pip install matplotlib "
                                  "(or pip install 'sosvv[all]')") from None
    matplotlib.use("Agg")
    from . import plots

    return plots


def _plot(args, name, fn, *a, **kw) -> None:
    """Draw one --plot figure into args.plot as NAME.png and print its path; a
    figure that cannot be drawn is a printed note, never a changed exit code."""
    if not getattr(args, "plot", None):
        return
    path = output_path(args.plot, name, ".png")
    try:
        fn(*a, path=path, **kw)
    except SosvvError as exc:
        print(f"plot {_esc(path)}: not drawn: {_esc(exc)}", file=sys.stderr)
        return
    print(f"plot: {_esc(path)}", file=sys.stderr if getattr(args, "json", False) else sys.stdout)
def _model_error_lines(problem) -> list[str]:
    """What a non-polynomial problem's models are: eps per cell and row (normalised units)."""
    prob = problem.normalized
    out = []
    for c in prob.cells:
        if c.model_error is None:
            continue
        eps = ", ".join(f"{_esc(n)}' {float(e):.3g}" for n, e, t in
                        zip(prob.state_names, c.model_error, c.expressions) if t is not None)
        out.append(f"  non-polynomial cell {_esc(c.name)}: polynomial model with rigorous model "
                   f"error eps: {eps} (normalised units)")
    return out


def _verify_file(path) -> str:
    """Run the independent checker on one file; return its verdict word
    (``proved <= ...`` / ``proved`` only when the checker proved the file)."""
    from .checker import verify_file  # the builder may call the checker, never the reverse

    rep = verify_file(str(path), levels=("A", "B"))
    lv = rep.level("A")
    if rep.category == "proved" and lv is not None and lv.gamma_proved_float is not None:
        return f"proved <= {lv.gamma_proved_float:.6g}"
    return rep.category  # "proved" (other kinds), "rejected" or "malformed"


def cmd_barrier(args) -> int:
    from .certificate import build_barrier_certificate, write_certificate
    from .problemfile import load_problem
    from .safety import barrier

    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    XU = defaults.get("XU") if args.unsafe else None
    if args.unsafe and XU is None:
        raise SosvvError(f"{args.problem}: --unsafe needs an [XU] table in the problem file")
    orders = args.order or [1, 2, 3]
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    form = "avoid XU" if XU is not None else "stay in X"
    print(f"{_esc(problem.name)}: barrier search ({form}, {args.horizon} horizon, decay {args.decay:g}); "
          f"solver {solver}")
    print(f"{'order':>5} {'margin':>12} {'status':>15} {'seconds':>8}  certificate")
    found_any = unproved = False
    for d in orders:
        try:
            b = barrier(problem, d, unsafe=XU, horizon=args.horizon, decay=args.decay, solver=solver)
        except SosvvError as exc:
            print(f"{d:>5}  error: {_esc(exc)}")
            continue
        cert = "" if b.found else "(none found at this order)"
        verdict = None
        if b.found and args.certificate_dir:
            path = output_path(args.certificate_dir, f"{problem.name}-barrier-d{d}")
            write_certificate(build_barrier_certificate(problem.normalized, b), path)
            cert = str(path)
            if args.verify:
                verdict = _verify_file(path)
                cert += f" [{verdict}]"
                unproved = unproved or not verdict.startswith("proved")
        print(f"{d:>5} {b.margin:12.4g} {b.status.value:>15} {b.seconds:8.2f}  {_esc(cert)}", flush=True)
        if b.found and args.plot:
            _plot(args, f"{problem.name}-barrier-d{d}", _plot_module().plot_barrier, problem, b,
                  verdict=verdict, trajectories=0 if _model_error_lines(problem) else 8)
        if b.found:
            found_any = True
            if not args.all_orders:
                break
    return 0 if found_any and not unproved else 1


def cmd_lyapunov(args) -> int:
    from .certificate import build_lyapunov_certificate, write_certificate
    from .problemfile import load_problem
    from .safety import lyapunov

    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or [1, 2, 3]
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    print(f"{_esc(problem.name)}: Lyapunov search on X; solver {solver}")
    print(f"{'order':>5} {'margin':>12} {'level c':>12} {'status':>15} {'seconds':>8}  certificate")
    for d in orders:
        try:
            L = lyapunov(problem, d, solver=solver)
        except SosvvError as exc:
            print(f"{d:>5}  error: {_esc(exc)}")
            continue
        cert = "" if L.found else "(none found at this order)"
        proved = True
        verdict = None
        if L.found and L.level is not None and args.certificate_dir:
            path = output_path(args.certificate_dir, f"{problem.name}-lyapunov-d{d}")
            write_certificate(build_lyapunov_certificate(problem.normalized, L), path)
            cert = str(path)
            if args.verify:
                verdict = _verify_file(path)
                cert += f" [{verdict}]"
                proved = verdict.startswith("proved")
        print(f"{d:>5} {L.margin:12.4g} {_fmt(L.level):>12} {L.status.value:>15} {L.seconds:8.2f}  "
              f"{_esc(cert)}", flush=True)
        if L.found and args.plot:
            _plot(args, f"{problem.name}-lyapunov-d{d}", _plot_module().plot_lyapunov, problem, L,
                  verdict=verdict)
        if L.found:
            return 0 if proved else 1  # with --verify: 1 when the written file is not proved
    return 1


def cmd_validate(args) -> int:
    from .problemfile import load_problem
    from .verdict import validate, verdict_json

    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or [1, 2, 3]
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr)) if not args.quiet else None
    v = validate(problem, orders, threshold=args.threshold, solver=solver,
                 samples=args.samples, certificate_dir=args.certificate_dir, progress=prog)
    print(verdict_json(v) if args.json else v.to_text())
    if args.plot:
        _plot(args, f"{problem.name}-trajectories", _plot_module().plot_trajectories, problem,
              samples=min(args.samples, 40),
              title=f"{problem.name}: verdict {v.verdict.upper()} (proofs: checker); "
                    f"{v.left_X} of {v.simulated} simulated trajectories leave X; a sample shown")
        if v.barrier_certificate:  # the barrier the checker proved, read from its file
            plots = _plot_module()
            try:
                b = plots.barrier_from_certificate(v.barrier_certificate, v.barrier_order)
            except SosvvError as exc:
                print(f"plot: barrier not drawn: {_esc(exc)}", file=sys.stderr)
            else:
                _plot(args, f"{problem.name}-barrier-d{v.barrier_order}", plots.plot_barrier,
                      problem, b, verdict="proved")
    return {"validated": 0, "bound only": 1, "inconclusive": 1, "refuted": 1,
            "inconsistent": 1}[v.verdict]


def cmd_reproduce(args) -> int:
    from .f16.reproduce import format_table, reproduce

    _check_dir(args)
    if args.solver:
        check_solver(args.solver)
    cases = args.case or [1, 2, 3]
    ctrls = args.controller or ["lqr", "mrac"]
    orders = args.order or [1, 2, 3]
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr, flush=True)) if not args.quiet else None
    from .f16.cases import variant_kwargs

    tokens = (["anchored"] if args.anchored else []) + \
        (["sideslip-deg"] if args.sideslip == "deg" else []) + \
        ([f"eint={args.eint_bound}"] if args.eint_bound is not None else [])
    case_kwargs = variant_kwargs(tokens)
    rows = reproduce(cases, ctrls, orders, solver=args.solver, certificate_dir=args.certificate_dir,
                     verify=not args.no_verify, monte_carlo_grid=args.grid,
                     full_model_monte_carlo=not args.no_full_mc, isolate=not args.no_isolate,
                     progress=prog, **case_kwargs)
    vs = {}
    if args.verdict:
        from .f16.reproduce import format_verdicts, verdicts

        vs = verdicts(rows, args.barrier_order or [1, 2, 3], solver=args.solver,
                      certificate_dir=args.certificate_dir, progress=prog, **case_kwargs)
    if args.json:
        print(json.dumps({"rows": [r.to_dict() for r in rows],
                          "verdicts": {f"case{k[0]}-{k[1]}": v.to_dict() for k, v in vs.items()}},
                         indent=1, default=str))
    else:
        print(format_table(rows))
        if vs:
            print()
            print(format_verdicts(vs))
        print("bounds on J = (r - alpha(T))^2 in rad^2; 'certified' is the independent checker's "
              "proved bound; MC poly = Monte-Carlo maximum of the same polynomial model among "
              "trajectories that stay in X; paper = GloptiPoly 3 + MOSEK (Tables I-III).")
    if args.plot:
        _reproduce_plots(args, rows)
    bad = [r for r in rows if r.verdict not in (None, "proved")]
    return 1 if bad else 0


def _reproduce_plots(args, rows) -> None:
    """--plot for reproduce: per case x controller, the bounds against order with
    the Monte-Carlo maximum of the polynomial model and the paper's bounds."""
    plots = _plot_module()
    groups: dict = {}
    for r in rows:
        groups.setdefault((r.case, r.controller), []).append(r)
    for (case, ctrl), rs in sorted(groups.items()):
        # the table's "MC poly": the polynomial model's maximum over trajectories that stay in X
        mc = max((float(r.mc_poly_in_box) for r in rs if r.mc_poly_in_box is not None
                  and float(r.mc_poly_in_box) == float(r.mc_poly_in_box)), default=None)  # no NaN
        proved = [r.certified_bound for r in rs if r.certified_bound is not None]
        title = (f"F-16 case {case} {ctrl.upper()}: J = (r - alpha(T))^2 "
                 + (f"proved <= {min(proved):.6g} (checker)" if proved
                    else "not proved by the checker")
                 + "; Monte-Carlo (stays in X): simulated")
        _plot(args, f"f16-case{case}-{ctrl}-bounds", plots.plot_bounds, rs, monte_carlo=mc,
              title=title, unit="rad^2",
              references={"paper (GloptiPoly 3 + MOSEK)": [(r.order, r.paper_bound) for r in rs]})


def cmd_regenerate(args) -> int:
    from .regenerate import regenerate

    return regenerate(args.manifest, only=args.only, max_seconds=args.max_seconds,
                      check_only=args.check, quiet=args.quiet)


def _add_limit_flag(p) -> None:
    from .problemfile import ProblemLimits

    d = ProblemLimits()
    p.add_argument("--limit", action="append", metavar="NAME=VALUE",
                   help="raise a problem-file limit (repeatable; also applies to the checker's limits "
                   "of the same name, see `sosvv verify --help`); defaults: "
                   + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in vars(d).items())
                   + " (docs/limits.md)")


def _apply_limits(pairs) -> None:
    """--limit NAME=VALUE: problem-file limits and checker limits of that name."""
    from .checker import limits as checker_limits
    from .errors import ProblemFileError
    from .problemfile import PROBLEM_LIMIT_NAMES, set_limit_overrides

    known = set(PROBLEM_LIMIT_NAMES) | set(checker_limits.LIMIT_NAMES)
    try:
        checker_limits.set_overrides(pairs, known)
        set_limit_overrides(pairs)
    except ValueError as exc:
        raise ProblemFileError(f"--limit: {exc}") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sosvv",
        description="Validate control laws of (piecewise) polynomial systems with SOS proofs.",
    )
    p.add_argument("--version", action="version", version=f"sosvv {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    b = sub.add_parser("bound", help="bound the worst terminal cost of a problem file, per order",
                       description="Solve the dual SOS relaxation (value function v, bound gamma*) "
                       "and report the moment bound beside it, per order. The numbers are "
                       "the solver's; only `sosvv verify` proves a bound. Non-polynomial "
                       "rows (sin, cos, exp, tanh, division) are replaced per cell by a "
                       "polynomial model with a rigorous error bound eps (printed); the "
                       "certificates are robust to it and hold for the non-polynomial system.")
    b.add_argument("problem", help="TOML problem file (see examples/)")
    b.add_argument("--order", type=parse_orders, help="orders: 3, 1..5 or 2,4 (default from file)")
    b.add_argument("--solver", help="auto (default: Clarabel for small programs, CSDP above Gram 35 or "
                   "m 1000, else SDPA; the choice is printed), clarabel, csdp, sdpa, dsdp, cvxpy")
    b.add_argument("--form", choices=["sos", "moment"], help="Clarabel route (default sos)")
    b.add_argument("--primal", choices=["same", "separate"], default="same",
                   help="moment bound from the same solve, or from a separately built moment program")
    b.add_argument("--margin", type=float, help="relative back-off of gamma for the certificate re-solve "
                   "(default: try 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1, 3 and keep the first the checker proves; "
                   "when gamma* is tiny beside the cost, absolute back-offs are tried as well)")
    b.add_argument("--no-margin", action="store_true", help="skip the margin re-solve")
    b.add_argument("--setting", type=_setting, action="append", metavar="KEY=VALUE",
                   help="solver setting (repeatable); unknown settings are errors")
    b.add_argument("--certificate-dir", help="write one certificate file per order here")
    b.add_argument("--verify", action="store_true", help="run the independent checker on each written file "
                   "(exit 1 if any written file is not proved)")
    b.add_argument("--log", action="store_true", help="print the solver's log")
    b.add_argument("--json", action="store_true", help="machine-readable output")
    b.add_argument("--worst", action="store_true",
                   help="per order, the worst-case initial state (from the initial measure's "
                   "moments, the value function's maxima on X0 and a local search), its "
                   "simulated cost and the gap to the bound; a simulation, not a proof")
    b.add_argument("--nominal", action="store_true",
                   help="non-polynomial problems: per order, also solve the polynomial models "
                   "alone (eps forced to 0) and print that bound (about the polynomial model "
                   "only) beside the robust one (about the system), and the growth between them")
    b.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    b.set_defaults(func=cmd_bound)

    r = sub.add_parser("barrier", help="search a barrier certificate (trajectories stay in X / avoid XU)",
                       description="Search B(t, x) with B(0, .) <= 0 on X0, dB/dt + grad B . f_j <= -decay B "
                       "on every cell, and B > 0 on the boundary of X (or on XU with --unsafe). "
                       "Stops at the first order where one is found (unless --all-orders).")
    r.add_argument("problem")
    r.add_argument("--order", type=parse_orders, help="orders to try (default 1..3)")
    r.add_argument("--solver", help="as for bound (default auto)")
    r.add_argument("--unsafe", action="store_true", help="unsafe-set form, X_u from the file's [XU] table")
    r.add_argument("--horizon", choices=["finite", "infinite"], default="finite")
    r.add_argument("--decay", type=float, default=1.0, help="kappa in dB/dt <= -kappa B (normalised time)")
    r.add_argument("--all-orders", action="store_true")
    r.add_argument("--certificate-dir")
    r.add_argument("--verify", action="store_true",
                   help="run the independent checker on each written file (exit 1 if any is not proved)")
    r.set_defaults(func=cmd_barrier)

    ly = sub.add_parser("lyapunov", help="search a Lyapunov function on X and its largest certified sublevel set",
                        description="Search V(x) with V >= eps |x|^2 and -grad V . f_j >= eps |x|^2 on X "
                        "(per cell), then maximise c with {V < c} inside X.")
    ly.add_argument("problem")
    ly.add_argument("--order", type=parse_orders)
    ly.add_argument("--solver", help="as for bound (default auto)")
    ly.add_argument("--certificate-dir")
    ly.add_argument("--verify", action="store_true",
                    help="run the independent checker on the written file (exit 1 if it is not proved)")
    ly.set_defaults(func=cmd_lyapunov)

    va = sub.add_parser("validate", help="one verdict: barrier + bound + simulation",
                        description="validated (stays in X and bound proved), bound only (no barrier "
                        "proved: the bound is conditional on staying in X), refuted (a simulated "
                        "trajectory leaves X or exceeds the threshold), or inconclusive. "
                        "Exit 0 only when validated.")
    va.add_argument("problem")
    va.add_argument("--order", type=parse_orders)
    va.add_argument("--solver", help="as for bound (default auto)")
    va.add_argument("--threshold", type=float, help="the cost must be proved <= this")
    va.add_argument("--samples", type=int, default=200, help="simulated trajectories from X0")
    va.add_argument("--certificate-dir")
    va.add_argument("--json", action="store_true")
    va.add_argument("--quiet", action="store_true")
    va.set_defaults(func=cmd_validate)

    try:
        from .checker.cli import add_verify_parser

        add_verify_parser(sub)
    except ImportError:  # pragma: no cover - the checker ships with the package
        pass

    rp = sub.add_parser("reproduce", help="the seed paper's F-16 tables: bounds per case x controller x order",
                        description="For every case (1-3) x controller (lqr, mrac) x order: dual (SOS) "
                        "and primal (moment) bounds, the checker's certified bound, CPU s and memory, "
                        "the Monte-Carlo maxima (polynomial and full model) and the paper's values. "
                        "Full table: --order 1..5 --solver sdpa (hours on 2 cores); quick subset: "
                        "--case 1 --controller lqr --order 1..3 (about a minute).")
    rp.add_argument("--case", type=int, action="append", choices=[1, 2, 3])
    rp.add_argument("--controller", action="append", choices=["lqr", "mrac"])
    rp.add_argument("--order", type=parse_orders)
    rp.add_argument("--solver", default="auto", help="as for bound (default auto)")
    rp.add_argument("--certificate-dir", help="write and verify one certificate per row here")
    rp.add_argument("--no-verify", action="store_true")
    rp.add_argument("--grid", type=int, default=11, help="Monte-Carlo grid points per X0 axis")
    rp.add_argument("--no-full-mc", action="store_true", help="skip the full-model Monte-Carlo")
    rp.add_argument("--no-isolate", action="store_true",
                    help="solve in this process (default: one forked child per order, so the MB "
                         "column is that solve's own peak and an out-of-memory solve loses one row)")
    rp.add_argument("--sideslip", choices=["rad", "deg"], default="rad",
                    help="case 3: read beta = 15 alpha + 0.1 in rad (as printed, default) or deg")
    rp.add_argument("--eint-bound", type=float, metavar="DEG_S",
                    help="half-width of the e_int box in deg s (paper: 10)")
    rp.add_argument("--anchored", action="store_true",
                    help="fit the polynomial model through the trim equilibrium")
    rp.add_argument("--verdict", action="store_true",
                    help="also search barriers and give the combined verdict per case x controller")
    rp.add_argument("--barrier-order", type=parse_orders, help="barrier orders to try (default 1..3)")
    rp.add_argument("--json", action="store_true")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)

    g = sub.add_parser("regenerate", help="rebuild the committed certificates from their sources",
                       description="Re-solve every certificate listed in the manifest into a "
                       "temporary file, verify it, and only if it is proved replace the committed "
                       "file and its problem-hash pin together (or, with --check, compare the pins).")
    g.add_argument("--manifest", default="certificates/sources.toml")
    g.add_argument("--only", action="append", help="regenerate only these names (repeatable)")
    g.add_argument("--max-seconds", type=float, default=None,
                   help="skip entries whose recorded solve time exceeds this")
    g.add_argument("--check", action="store_true",
                   help="do not write: rebuild each problem and compare its hash with the lock file")
    g.add_argument("--quiet", action="store_true")
    g.set_defaults(func=cmd_regenerate)

    for sp_, what in ((b, "the bounds against order (dual, primal, certified, simulated worst) "
                       "and the level sets of v(0, .) of the last order with X0 and the "
                       "simulated worst trajectories"),
                      (r, "per barrier found, its zero set B(0, x) = 0 against X0 (and XU) "
                       "with simulated trajectories"),
                      (ly, "the sublevel set {V <= c} with simulated trajectories"),
                      (va, "the simulated trajectories from X0, titled with the verdict, and the "
                       "zero set of the barrier the checker proved (read from its file)"),
                      (rp, "per case x controller, the bounds against order (dual, primal, "
                       "certified, the polynomial model's Monte-Carlo maximum, the paper's)")):
        sp_.add_argument("--plot", metavar="DIR",
                         help=f"write PNG figures here (needs matplotlib): {what}; more than two "
                         "states: the 2-D slice through the two with the largest X0 extent, "
                         "the others at X0's midpoint. Titles say what the checker proved "
                         "and what is simulated; the paths written are printed")
    for sp_ in (b, r, ly, va, g):
        _add_limit_flag(sp_)
    for name, modname, helptext in _EXTRA_COMMANDS:
        try:
            mod = __import__(f"sosvv.{modname}", fromlist=["add_parser"])
            mod.add_parser(sub)
        except ImportError:
            pass
    return p


# (command, module providing add_parser(subparsers), help) for application layers
_EXTRA_COMMANDS: list[tuple[str, str, str]] = [
    ("f16-refit", "f16.data", "fit the F-16 polynomial models again and compare with the data"),
]


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        if args.command != "verify" and getattr(args, "limit", None):
            _apply_limits(args.limit)
        return int(args.func(args) or 0)
    except SosvvError as exc:
        print(f"sosvv {args.command}: error: {_esc(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sosvv: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback for users; debug switch for developers
        if os.environ.get("SOSVV_DEBUG"):
            traceback.print_exc()
        print(f"sosvv {args.command}: internal error: {type(exc).__name__}: {_esc(exc)} "
              "(set SOSVV_DEBUG=1 for the traceback; please report it)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
