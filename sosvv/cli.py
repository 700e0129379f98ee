"""The ``sosvv`` command line: thin wrappers over library functions.

Exit codes (one policy for every command, ``verify`` included:
:class:`sosvv.checker.ExitCode`): 0 success (for ``verify``: every file
proved), 1 a result that is not a success (rejected certificate, failed solve;
for ``bound``, ``barrier`` and ``lyapunov`` with ``--verify``: any written
certificate the checker does not prove), 2 bad input (malformed file, unknown
option), 3 an internal error (a bug: please report it), 130 interrupted.
Errors are one-line messages, never tracebacks (``SOSVV_DEBUG=1`` shows the
traceback of an unexpected internal error). Names and messages that come from a file are
printed escaped (``sosvv.checker.escape``): no control characters.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import traceback

from . import __version__, clitext
from .atomic import check_output_dir, output_path
from .errors import SosvvError, UnknownOptionError, UsageError
from .progress import Heartbeat
from .progress import wanted as progress_wanted


def parse_margins(text: str) -> list[float]:
    """``"0.3"`` -> [0.3]; ``"0.1,0.3,1"`` -> the back-offs tried in that order (the manifest's
    ``margin`` list); each a finite number >= 0."""
    out: list[float] = []
    for part in str(text).split(","):
        try:
            v = float(part.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad back-off list {text!r} (use 0.3 or 0.1,0.3,1)") \
                from None
        if not (math.isfinite(v) and v >= 0):
            raise argparse.ArgumentTypeError(f"back-off {part.strip()!r} must be a finite number >= 0")
        out.append(v)
    return out


def parse_orders(text: str) -> list[int]:
    """``"3"`` -> [3]; ``"1..5"`` -> [1..5]; ``"2,4"`` -> [2, 4]."""
    out: list[int] = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if ".." in part:
                a, b = part.split("..")
                if int(b) < int(a):  # 3..1: an empty range, not "orders must be >= 1"
                    raise argparse.ArgumentTypeError(f"empty order range {part!r} (the lower "
                                                     f"order comes first: {int(b)}..{int(a)})")
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad order list {text!r} (use 3, 1..5 or 2,4)") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"orders must be integers >= 1, got {text!r} "
                                         "(the relaxation order d: 1, 2, 3, ...)")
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
    from .checker import escape

    return escape(text)


def _leaves_x_codes():
    from .checker import ConclusionCode

    return (ConclusionCode.NO_TRAJECTORY_STAYS_IN_X,
            ConclusionCode.NO_TRAJECTORY_STAYS_IN_X_AND_ENDS_IN_XT)


_LEAVES_X = _leaves_x_codes()


def _fmt(v) -> str:
    """Six significant digits: the one number format of the text output (sosvv.clitext)."""
    return clitext.num(v)


def cmd_bound(args) -> int:
    """``sosvv bound``: the sweep over orders of the bound kind, formatted."""
    from .bound import DEFAULT_BACKOFFS
    from .kinds import KINDS, KindOptions
    from .problemfile import load_problem
    from .sweep import sweep

    _check_solver_early(args)
    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or parse_orders(",".join(str(o) for o in defaults.get("orders", [2, 3])))
    solver = args.solver or defaults.get("solver", "auto")
    settings = dict(defaults.get("settings", {}))
    settings.update(dict(args.setting or []))
    if args.form:
        settings["form"] = args.form
    check_solver(solver, settings)  # a usage error (exit 2) before any work
    margin_settings = dict(args.margin_setting) if args.margin_setting else None
    if margin_settings:
        check_solver(solver, {**settings, **margin_settings})
    v_degree = args.v_degree or defaults.get("v_degree", "uniform")
    backoffs = None if args.no_margin else (args.margin if args.margin is not None
                                          else defaults.get("margin", DEFAULT_BACKOFFS))
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr)) if not args.quiet else None
    split = defaults.get("split")
    if args.split is not None:
        from .split import parse_split_text

        split = None if args.split == "none" else parse_split_text(args.split, problem)
    if split is not None and (args.plot or getattr(args, "worst", False)):
        raise UnknownOptionError("--plot and --worst are not available with a split yet "
                                 "(drop them, or use --split none)")
    if split != "auto" and (args.target is not None or args.budget is not None
                            or getattr(args, "split_rule", None) is not None):
        raise UnknownOptionError("--target, --budget and --split-rule belong to --split auto")
    if split == "auto" and margin_settings:
        raise UnknownOptionError("--margin-setting is not available with --split auto "
                                 "(use --setting, which applies to every solve)")
    if split == "auto":
        return _bound_auto(args, problem, orders, solver, settings, backoffs, prog)
    rows = []
    unit = _esc(clitext.cost_unit(problem))
    if not args.json:
        print(f"{_esc(problem.name)}: maximise phi(x(T)), T = {problem.horizon:g} {_esc(problem.time_unit)}, "
              f"{len(problem.states)} states, {len(problem.cells)} cell(s); solver {solver}; "
              f"bounds in {unit}"
              + (f"; split: {_esc(split.describe(problem.normalized))}" if split else "")
              + ("" if v_degree == "uniform" else f"; v-degree {v_degree}"))
        for line in _model_error_lines(problem):
            print(line)
        for line in _blas_lines(solver):
            print(line)
        if args.certificate_dir and not args.verbose:
            print(f"certificates: {_esc(args.certificate_dir)}")
        print(clitext.bound_header(args.verbose))
    robust = bool(_model_error_lines(problem))
    worst = 0
    done, w_last = [], None  # for --plot: the orders solved and the last worst case
    kind = KINDS["bound"]
    extra = {"primal": args.primal, "verbose": args.log, "certify": not args.no_margin,
             "split": split}
    if args.no_empty_probe:
        extra["probe_empty"] = False
    if v_degree != "uniform":
        extra["v_degree"] = v_degree
    options = KindOptions(solver=solver, settings=settings, backoffs=backoffs, progress=prog,
                          margin_settings=margin_settings, extra=extra)
    for o in sweep(kind, problem, orders, options, certificate_dir=args.certificate_dir,
                   verify=args.verify, heartbeat="order" if progress_wanted(args) else None,
                   suffix=f"-split{split.npieces}" if split else ""):
        d, r = o.order, o.result
        if o.error is not None:
            if args.json:
                rows.append({"order": d, "error": o.error})
            else:
                print(f"{d:>5}  error: {_esc(o.error)}")
            worst = max(worst, 1)
            continue
        worst = max(worst, _bound_exit(o))
        done.append(r)
        row = _bound_row(o)
        if robust:
            row["eps_max"] = problem.max_model_error
        if robust and getattr(args, "nominal", False):
            row["nominal"] = _nominal_row(args, problem, d, solver, settings, backoffs, prog,
                                          margin_settings)
        rows.append(row)
        if not args.json:
            _print_bound_row(o, robust, args.verbose)
            if "nominal" in row:
                print(f"{'':>5}    {_nominal_text(row['nominal'], r)}")
            if robust:
                print(f"{'':>5}    eps <= {problem.max_model_error:.3g} (largest model error, "
                      "normalised units)")
        if getattr(args, "worst", False) and r.status.has_iterate and not r.empty and not robust:
            from .worst import worst_initial_state

            w = worst_initial_state(problem, r, bound=r.certified_bound if r.certified_bound
                                    is not None else r.dual_bound)
            row["worst"] = w.to_dict() if w is not None else None
            w_last = (r, w)
            if not args.json:
                print(clitext.wrap(f"{_esc(w.to_text(unit)) if w else 'worst initial state: no start of X0 could be simulated inside X'}"
                      + ("" if w is None or r.certified_bound is not None else " (bound: solver's number, not certified)")))
    if args.plot and done:
        _bound_plots(args, problem, done, w_last, robust)
    if args.json:
        doc = {"problem": problem.name, "solver": solver, "cost_unit": problem.cost_unit or None,
               "orders": rows}
        if split:
            doc["split"] = {"pieces": split.npieces, **split.to_spec(problem.normalized)}
        if robust:  # eps per non-polynomial cell and row (normalised units; null: polynomial row)
            doc["model_error"] = [
                {"cell": c.name, "eps": [float(e) if t is not None else None
                                         for e, t in zip(c.model_error, c.expressions)]}
                for c in problem.normalized.cells if c.model_error is not None]
        print(json.dumps(doc, indent=1))
    elif not args.certificate_dir:
        print(clitext.wrap(f"(bounds in {unit}; dual/primal: solver numbers, not proofs; certified: "
                           "proved by the independent checker on the margin solution; "
                           "--certificate-dir DIR --verify writes and re-checks the files; "
                           "--verbose adds build and CPU seconds; --json has every field)", 0))
    return worst


def _cert_cell(o) -> str:
    """The certificate column: the file, and the checker's word on it with --verify."""
    cert = o.certificate or ""
    return cert + (f" [{o.checked}]" if o.checked is not None else "")


def _bound_exit(o) -> int:
    """1 when an order of ``sosvv bound`` is not a success: a written file the checker
    does not prove (--verify), or a solve that did not converge (unless the checker
    proved that no trajectory stays in X), else 0."""
    r = o.result
    proved_empty = r.empty and r.certified == "proved" and any(
        c.code in _LEAVES_X for c in r.conclusions)
    return int(o.proved is False or (not r.status.converged and not proved_empty))


def _bound_row(o) -> dict:
    """The --json row of one order of ``sosvv bound``."""
    r = o.result
    return {"order": o.order, "dual_bound": r.dual_bound, "primal_bound": r.moment_bound,
            "status": r.status.value, "build_seconds": r.build_seconds,
            "solve_seconds": r.solve_seconds, "cpu_seconds": r.cpu_seconds,
            "peak_rss_mb": r.peak_rss_mb, "sizes": r.sizes, "certificate": _cert_cell(o) or None,
            "certified_bound": r.certified_bound, "certified_excess": r.certified_excess,
            "checker": r.certified, "backoff": r.backoff, "attempt": r.attempt,
            "verdict": o.checked, "notes": r.notes,
            "diagnostics": list(getattr(r, "diagnostics", ())),
            "conclusions": [c.text for c in r.conclusions],
            "conclusion_codes": [c.code for c in r.conclusions]}


def _print_bound_row(o, robust: bool, verbose: bool = False) -> None:
    """The text row of one order of ``sosvv bound`` and what the checker concluded."""
    r = o.result
    cell = clitext.certificate_cell(o.certificate, o.checked, verbose) if o.certificate else ""
    print(clitext.bound_row(r, _esc(cell), verbose), flush=True)
    for c in r.conclusions:
        print(f"{'':>5} => {_esc(c)} (proved by the checker)")
    for n in getattr(r, "diagnostics", ()):
        print(clitext.wrap(f"note: {_esc(n)}", 6))
    if robust and r.certified == "proved":
        print(f"{'':>5} => the bound holds for the non-polynomial system itself, with the "
              "model error eps stated above (the checker re-proved |F - p| <= eps)")
def _bound_auto(args, problem, orders, solver, settings, backoffs, prog) -> int:
    """``bound --split auto``: the greedy split search per order (sosvv.autosplit)."""
    from .autosplit import auto_split
    from .bound import write_order_certificate

    out, worst = [], 0
    if not args.json:
        tgt = "no target" if args.target is None else f"target {args.target:g}"
        bud = "no budget" if args.budget is None else f"budget {args.budget:g} s"
        print(f"{_esc(problem.name)}: automatic split search ({tgt}, {bud}, at most "
              f"{args.max_pieces} pieces, rule {args.split_rule or 'sensitivity'}); "
              "progress on stderr")
        print(f"{'order':>5} {'step':>4} {'pieces':>6} {'dual (SOS)':>14} {'certified':>12} "
              f"{'step s':>8} {'peak MB':>8}  split")
    for d in orders:
        res = auto_split(problem, d, target=args.target, budget=args.budget,
                         max_pieces=args.max_pieces, solver=solver, settings=settings,
                         margin=backoffs, rule=args.split_rule or "sensitivity", progress=prog)
        best = res.best
        rows = []
        for st in res.steps:
            r = st.result
            desc = st.split.describe(problem.normalized)
            rows.append({"step": st.step, "what": st.what, "pieces": st.split.npieces,
                         "split": st.split.to_spec(problem.normalized),
                         "dual_bound": r.dual_bound, "certified_bound": r.certified_bound,
                         "checker": r.certified, "seconds": st.seconds,
                         "peak_rss_mb": r.peak_rss_mb,
                         "tried": [{"what": t.what, "gamma_star": t.gamma_star,
                                    "seconds": t.seconds} for t in st.tried]})
            if not args.json:
                cb = _fmt(r.certified_bound) if r.certified_bound is not None else (r.certified or "-")
                print(f"{d:>5} {st.step:>4} {st.split.npieces:>6} {_fmt(r.dual_bound):>14} "
                      f"{cb:>12} {st.seconds:8.2f} {r.peak_rss_mb:8.0f}  {_esc(desc)}", flush=True)
        cert = None
        if args.certificate_dir and best.result.margin is not None:
            stem = f"{problem.name}-d{d}-split{best.split.npieces}"
            path = output_path(args.certificate_dir, stem)
            write_order_certificate(best.result, path)
            cert = str(path)
            if args.verify:
                from .sweep import check_file

                verdict = check_file(path)
                cert += f" [{verdict}]"
                if not verdict.startswith("proved"):
                    worst = max(worst, 1)
        if best.result.certified != "proved":
            worst = max(worst, 1)
        out.append({"order": d, "steps": rows, "stop": res.stop, "seconds": res.seconds,
                    "best_step": best.step, "certificate": cert})
        if not args.json:
            print(f"{'':>5} stopped: {_esc(res.stop)}; best: step {best.step}, "
                  f"{_esc(best.split.describe(problem.normalized))}"
                  + (f"; certificate {_esc(cert)}" if cert else ""))
    if args.json:
        print(json.dumps({"problem": problem.name, "solver": solver,
                          "rule": args.split_rule or "sensitivity", "auto_split": out}, indent=1))
    return worst


def _blas_lines(solver: str) -> list:
    """A note per solver binary that ``solver`` may run (auto: CSDP) and that is linked to the
    reference BLAS (:func:`sosvv.solvers.base.reference_blas_hint`)."""
    from .solvers.base import SOLVERS, _register_all, reference_blas_hint

    _register_all()
    names = ["csdp"] if solver == "auto" else [solver]
    out = []
    for nm in names:
        b = SOLVERS.get(nm)
        hint = reference_blas_hint(b.binary) if b is not None and b.binary else None
        if hint:
            out.append(f"note: {_esc(hint)}")
    return out


def _nominal_row(args, problem, d, solver, settings, backoffs, prog,
                 margin_settings=None) -> dict:
    """--nominal: the same order on the polynomial model alone (eps forced to 0)."""
    from .bound import bound, write_order_certificate

    nom = problem.nominal()
    try:
        r = bound(nom, d, solver=solver, settings=settings, margin_settings=margin_settings,
                  margin=backoffs, primal=args.primal,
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
            from .sweep import check_file

            out["verdict"] = check_file(path)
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
    unit = problem.cost_unit  # the y axis: "bound on the cost [m^2]"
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


def _check_solver_early(args) -> None:
    """--solver and --setting given on the command line: a usage error (exit 2) before the
    problem file is read (reading it can already be work: non-polynomial rows are modelled
    there). A solver named by the file is checked as soon as the file is read."""
    if getattr(args, "solver", None):
        check_solver(args.solver, dict(getattr(args, "setting", None) or []) or None)


def _text_printer(args):
    """``print`` for the text output; under --json a no-op (stdout holds the JSON only)."""
    import builtins

    return (lambda *a, **k: None) if getattr(args, "json", False) else builtins.print


def _print_json(doc) -> None:
    print(json.dumps(doc, indent=1, default=str))


def _orders_text(orders, given) -> str:
    """``2..4`` (or ``2,4``), and where the orders came from when the user gave none."""
    run = len(orders) > 2 and list(orders) == list(range(orders[0], orders[-1] + 1))
    text = f"{orders[0]}..{orders[-1]}" if run else ",".join(map(str, orders))
    return text if given else f"{text} (default: from the dynamics' degree; --order to choose)"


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


def cmd_barrier(args) -> int:
    """``sosvv barrier``: the sweep over orders of the barrier kind, formatted; exit 0
    when one was found (and, with --verify, every written file is proved)."""
    from .kinds import KINDS, KindOptions
    from .problemfile import load_problem
    from .sweep import sweep

    _check_solver_early(args)
    kind = KINDS["barrier"]
    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    if args.unsafe and problem.XU is None:
        raise SosvvError(f"{args.problem}: --unsafe needs an [XU] table in the problem file")
    orders = args.order or clitext.default_orders(problem, "barrier")
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    options = KindOptions(solver=solver, unsafe=args.unsafe, horizon=args.horizon, decay=args.decay)
    form = "avoid XU" if args.unsafe else "stay in X"
    print = _text_printer(args)  # noqa: A001 - nothing but the JSON document under --json
    print(f"{_esc(problem.name)}: barrier search ({form}, {args.horizon} horizon, decay {args.decay:g}); "
          f"solver {solver}; orders {_orders_text(orders, args.order)}")
    print(f"{'order':>5} {'margin':>12} {'status':>15} {'seconds':>8}  certificate")
    found_any = unproved = False
    rows = []
    for o in sweep(kind, problem, orders, options, certificate_dir=args.certificate_dir,
                   verify=args.verify, stop_when_found=not args.all_orders,
                   heartbeat="barrier order" if progress_wanted(args) else None):
        if o.error is not None:
            print(f"{o.order:>5}  error: {_esc(o.error)}")
            rows.append({"order": o.order, "error": o.error})
            continue
        b = o.result
        unproved = unproved or o.proved is False
        cert = _cert_cell(o) if b.found else "(none found at this order)"
        print(f"{o.order:>5} {b.margin:12.4g} {b.status.value:>15} {b.seconds:8.2f}  {_esc(cert)}",
              flush=True)
        rows.append({"order": o.order, "found": b.found, "margin": b.margin,
                     "status": b.status.value, "seconds": b.seconds,
                     "certificate": o.certificate, "verdict": o.checked})
        if b.found and args.plot:
            _plot(args, f"{problem.name}-barrier-d{o.order}", _plot_module().plot_barrier, problem,
                  b, verdict=o.checked, trajectories=0 if _model_error_lines(problem) else 8)
        found_any = found_any or b.found
    if args.json:
        _print_json({"problem": problem.name, "solver": solver, "form": form,
                     "horizon": args.horizon, "decay": args.decay, "orders": rows,
                     "found": found_any})
    return 0 if found_any and not unproved else 1


def cmd_lyapunov(args) -> int:
    """``sosvv lyapunov``: the sweep over orders of the Lyapunov kind up to the first
    order that finds one, formatted; exit 0 when found (and proved, with --verify)."""
    from .kinds import KINDS, KindOptions
    from .problemfile import load_problem
    from .sweep import sweep

    _check_solver_early(args)
    kind = KINDS["lyapunov"]
    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or clitext.default_orders(problem, "lyapunov")
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    print = _text_printer(args)  # noqa: A001 - nothing but the JSON document under --json
    print(f"{_esc(problem.name)}: Lyapunov search on X; solver {solver}; "
          f"orders {_orders_text(orders, args.order)}")
    print(f"{'order':>5} {'margin':>12} {'level c':>12} {'status':>15} {'seconds':>8}  certificate")
    rows, code = [], 1
    for o in sweep(kind, problem, orders, KindOptions(solver=solver),
                   certificate_dir=args.certificate_dir, verify=args.verify,
                   stop_when_found=True,
                   heartbeat="Lyapunov order" if progress_wanted(args) else None):
        if o.error is not None:
            print(f"{o.order:>5}  error: {_esc(o.error)}")
            rows.append({"order": o.order, "error": o.error})
            continue
        L = o.result
        found = kind.found(L)
        inner = L.info.get("inner")
        cert = _cert_cell(o) if found else "(none found at this order)"
        if L.found and L.level is None:
            cert = "(V found, but no sublevel set {V < c} inside X was certified)"
        elif L.found and L.info.get("robust") and inner is None:
            cert = ("(V and {V < c} found, but no inner level: the decrease along every field "
                    "p + w, |w| <= eps, was not certified)")
        print(f"{o.order:>5} {L.margin:12.4g} {clitext.num(L.level):>12} {L.status.value:>15} "
              f"{L.seconds:8.2f}  {_esc(cert)}", flush=True)
        if inner is not None:
            print(f"{'':>5}    ultimate bound (non-polynomial system, robust to eps <= "
                  f"{problem.max_model_error:.3g}): trajectories from {{V < c}} enter "
                  f"{{V <= {inner['inner_level']:.4g}}} and stay; convergence to 0 is not "
                  "claimed", flush=True)
        rows.append({"order": o.order, "found": found, "margin": L.margin, "level": L.level,
                     "inner_level": None if inner is None else inner["inner_level"],
                     "decrease": None if inner is None else inner["decrease"],
                     "status": L.status.value, "seconds": L.seconds,
                     "certificate": o.certificate, "verdict": o.checked})
        if found and args.plot:
            _plot(args, f"{problem.name}-lyapunov-d{o.order}", _plot_module().plot_lyapunov,
                  problem, L, verdict=o.checked)
        if found:  # with --verify: 1 when the written file is not proved
            code = 1 if o.proved is False else 0
    if args.json:
        _print_json({"problem": problem.name, "solver": solver, "orders": rows,
                     "found": any(r.get("found") for r in rows)})
    return code


def cmd_peak(args) -> int:
    """``sosvv peak``: the sweep over orders of the peak kind (the bound of max_t p(x(t))),
    formatted; exit 0 when some order's bound was proved (and, with --verify, every
    written file is proved), else 1."""
    from .kinds import KINDS, KindOptions
    from .kinds.peak import min_order, observable
    from .problemfile import load_problem
    from .sweep import sweep

    _check_solver_early(args)
    kind = KINDS["peak"]
    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    obs = observable(problem, args.of)  # a typed error for a bad EXPR before any solve
    d0 = min_order(problem.normalized, obs.poly)
    orders = args.order or list(range(d0, d0 + 3))
    solver = args.solver or defaults.get("solver", "auto")
    settings = dict(defaults.get("settings", {}))
    settings.update(dict(args.setting or []))
    check_solver(solver, settings)
    prog = (lambda s: sys.stderr.write(f"  .. {_esc(s)}\n")) if not args.quiet else None
    options = KindOptions(solver=solver, settings=settings or None, progress=prog,
                          extra={"of": obs})
    print = _text_printer(args)  # noqa: A001 - nothing but the JSON document under --json
    eps = problem.max_model_error
    about = (f"the non-polynomial system itself (robust to the model error, eps <= {eps:.3g} "
             "in normalised units)" if eps > 0 else "the polynomial dynamics as given")
    print(f"{_esc(problem.name)}: peak bound of p = {_esc(obs.text)} over [0, T] along "
          f"trajectories from X0 that stay in X; solver {solver}; orders "
          f"{_orders_text(orders, args.order)}")
    print(f"about: {about}")
    print(f"{'order':>5} {'gamma*':>14} {'proved <=':>14} {'status':>15} {'seconds':>8}  certificate")
    rows, proved_any, unproved = [], False, False
    for o in sweep(kind, problem, orders, options, certificate_dir=args.certificate_dir,
                   verify=args.verify, heartbeat="peak order" if progress_wanted(args) else None):
        if o.error is not None:
            print(f"{o.order:>5}  error: {_esc(o.error)}")
            rows.append({"order": o.order, "error": o.error})
            continue
        r = o.result
        unproved = unproved or o.proved is False
        proved_any = proved_any or r.found
        cert = _cert_cell(o) if r.found else "(no bound the checker proves at this order)"
        print(f"{o.order:>5} {r.gamma_star:14.9g} {clitext.num(r.proved_bound, 9):>14} "
              f"{r.status.value:>15} {r.seconds:8.2f}  {_esc(cert)}", flush=True)
        rows.append({"order": o.order, "gamma_star": r.gamma_star, "proved_bound": r.proved_bound,
                     "claim": r.claim, "attempt": r.attempt, "status": r.status.value,
                     "seconds": r.seconds, "certificate": o.certificate, "verdict": o.checked})
    best = min((r["proved_bound"] for r in rows if r.get("proved_bound") is not None), default=None)
    print(f"peak of {_esc(obs.text)}: " + (
        f"<= {clitext.num(best, 9)} (proved by the independent checker in memory"
        + (", and on the written files" if args.verify and args.certificate_dir else "") + ")"
        if best is not None else "no bound proved at the orders tried"))
    if args.json:
        _print_json({"problem": problem.name, "observable": obs.text, "solver": solver,
                     "about": about, "orders": rows, "proved_bound": best})
    return 0 if proved_any and not unproved else 1


def cmd_validate(args) -> int:
    """``sosvv validate``: barrier + bound + simulation, one verdict; exit 0 only when validated."""
    from .problemfile import load_problem
    from .verdict import validate, verdict_json

    _check_solver_early(args)
    problem, defaults = load_problem(args.problem)
    _check_dir(args)
    orders = args.order or clitext.default_orders(problem, "barrier")
    solver = args.solver or defaults.get("solver", "auto")
    check_solver(solver)
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr)) if not args.quiet else None
    if prog and not args.order:
        prog(f"orders {_orders_text(orders, args.order)}")
    with Heartbeat("validate", progress_wanted(args)):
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
    """``sosvv reproduce``: the seed paper's F-16 tables (and, with --verdict, the verdicts)."""
    from .f16.reproduce import format_table, reproduce

    _check_dir(args)
    if args.solver:
        check_solver(args.solver)
    cases = args.case or [1, 2, 3]
    ctrls = args.controller or ["lqr", "mrac"]
    orders = args.order or [1, 2, 3]
    prog = (lambda s: print(f"  .. {s}", file=sys.stderr, flush=True)) if not args.quiet else None
    from .f16.cases import Variant

    variant = Variant.from_args(args)
    case_kwargs = variant.kwargs()
    from .executor import parse_size

    if args.no_isolate and args.executor not in (None, "inline"):
        raise UsageError("--no-isolate solves in this process: it cannot be used with "
                         f"--executor {args.executor}")
    executor = "inline" if args.no_isolate else (args.executor or "local")
    with Heartbeat("reproduce", progress_wanted(args)):
        rows = reproduce(cases, ctrls, orders, solver=args.solver,
                         certificate_dir=args.certificate_dir, verify=not args.no_verify,
                         monte_carlo_grid=args.grid, full_model_monte_carlo=not args.no_full_mc,
                         isolate=not args.no_isolate, progress=prog, executor=executor,
                         retries=args.retries, resume=args.resume,
                         task_memory=parse_size(args.task_memory) if args.task_memory else None,
                         **case_kwargs)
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
    bad = [r for r in rows if r.category not in (None, "proved")]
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
    """``sosvv regenerate``: rebuild (or with --check, compare) the committed certificates."""
    from .regenerate import regenerate

    report = [] if args.json else None
    code = regenerate(args.manifest, only=args.only, max_seconds=args.max_seconds,
                      check_only=args.check, quiet=args.quiet or args.json,
                      executor=args.executor or "local", task_memory=args.task_memory,
                      resume=args.resume, retries=args.retries, report=report)
    if args.json:  # the solved entries (re-verified and skipped ones are in the exit code)
        _print_json({"manifest": args.manifest, "check": bool(args.check), "exit_code": code,
                     "solved": report})
    return code


def _retries(text: str) -> int:
    n = int(text)
    if n < 0:
        raise argparse.ArgumentTypeError("must be 0 or more")
    return n


def _add_executor_flags(p) -> None:
    from .executor import DEFAULT_TASK_MEMORY, default_workers

    p.add_argument("--executor", metavar="SPEC", default=None,
                   help="where the solves run: local[:N] (default: a local process pool of one "
                   "worker per core, at most one per --task-memory (2G if not given) of "
                   f"available memory; here {default_workers()}), dask://HOST:PORT (a running "
                   "Dask scheduler; workers must see this folder at the same path), "
                   "dask-local[:N] (a Dask LocalCluster) or inline (in this process, one "
                   "after another). Dask needs pip install 'sosvv[dask]'")
    p.add_argument("--task-memory", metavar="SIZE",
                   help="address-space limit per solve, e.g. 8G or 512M (binary; 8GB is "
                   "decimal): a solve that needs more fails alone with a message naming it; "
                   f"also sizes the default pool (default assumption {DEFAULT_TASK_MEMORY >> 30}G)")
    p.add_argument("--retries", type=_retries, default=1, metavar="N",
                   help="resubmit a task whose local worker died (or that raised on a Dask "
                   "worker) up to N times (default 1); Dask reschedules tasks of dead workers "
                   "itself (distributed.scheduler.allowed-failures)")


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
    """The ``sosvv`` argument parser with every subcommand."""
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
    b.add_argument("--solver", help="auto (default: Clarabel up to Gram 15 and m 1000, CSDP above "
                   "(up to Gram 35 Clarabel when CSDP is missing, above it SDPA), and Clarabel "
                   "again when CSDP does not stop optimal up to Gram 70; the choice is "
                   "printed), clarabel, csdp, sdpa, dsdp, cvxpy")
    b.add_argument("--form", choices=["sos", "moment"], help="Clarabel route (default sos)")
    b.add_argument("--v-degree", choices=["uniform", "lie"],
                   help="v's monomials: uniform (default; deg v <= 2d + 1 - deg f, GloptiPoly's rule, "
                   "comparable with the peers) or lie (every monomial whose Lie derivative stays "
                   "within degree 2d: a different, tighter program at the same order)")
    b.add_argument("--primal", choices=["same", "separate"], default="same",
                   help="moment bound from the same solve, or from a separately built moment program")
    b.add_argument("--margin", type=parse_margins, help="relative back-off(s) of gamma for the "
                   "certificate re-solve, tried in the order given (e.g. 0.3 or 0.1,0.3,1, as the "
                   "manifest's margin list) when the first solve's own Gram matrices are not proved "
                   "(default: try 1e-7, "
                   "1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1, 3 and keep the first the checker "
                   "proves; when gamma* is tiny beside the cost, absolute back-offs are tried as well; "
                   "a proved back-off more than 1e-6 above gamma* is then tightened, without a solve, "
                   "by checking points between it and the first solve)")
    b.add_argument("--no-margin", action="store_true", help="skip the margin re-solve")
    b.add_argument("--no-empty-probe", action="store_true",
                   help="solve every order itself: without this, an order whose largest Gram "
                   "block is above 35 first solves order 2, and when that proves that no "
                   "trajectory stays in X, its certificate (lifted) is checked for this order")
    b.add_argument("--setting", type=_setting, action="append", metavar="KEY=VALUE",
                   help="solver setting (repeatable); unknown settings are errors")
    b.add_argument("--margin-setting", type=_setting, action="append", metavar="KEY=VALUE",
                   help="solver setting of the back-off re-solves only, over --setting "
                   "(repeatable), e.g. objtol=1e-12 for csdp while the first solve keeps its default")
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
    b.add_argument("--verbose", action="store_true",
                   help="wider table: also the certified excess cert/g*-1, build and CPU seconds, "
                   "and the certificates' full paths (--json has every field)")
    b.add_argument("--split", metavar="SPEC",
                   help="split [0, T] x X into pieces, one value function each (docs/splitting.md): "
                        "time=K (K equal time pieces), time=0.5:1.5 (break points), x1=0.0 or "
                        "x1=-0.5:0.5 (break points of a state), x1=2 (equal pieces), joined by "
                        "commas; 'auto' searches greedily (--target, --budget); 'none' ignores "
                        "the file's [split]")
    b.add_argument("--target", type=float, metavar="BOUND",
                   help="--split auto: stop once the certified bound is <= BOUND")
    b.add_argument("--budget", type=float, metavar="SECONDS",
                   help="--split auto: start no new solve after SECONDS of wall time")
    b.add_argument("--max-pieces", type=int, default=16, metavar="N",
                   help="--split auto: at most N pieces (default 16)")
    b.add_argument("--split-rule", choices=("sensitivity", "occupation"), default=None,
                   help="--split auto: how break points are chosen: sensitivity (default; "
                        "bisect, then move each break point against the bound's derivative "
                        "from the solve's own primal and dual) or occupation (bisect the "
                        "piece holding most of the occupation measure, no moves)")
    b.set_defaults(func=cmd_bound)

    r = sub.add_parser("barrier", help="search a barrier certificate (trajectories stay in X / avoid XU)",
                       description="Search B(t, x) with B(0, .) <= 0 on X0, dB/dt + grad B . f_j <= -decay B "
                       "on every cell, and B > 0 on the boundary of X (or on XU with --unsafe). "
                       "Stops at the first order where one is found (unless --all-orders).")
    r.add_argument("problem", help="TOML problem file (see examples/)")
    r.add_argument("--order", type=parse_orders,
                   help="orders to try: 3, 1..5 or 2,4 (default: the lowest order the dynamics' "
                   "degree allows and the next two: 1..3 for linear, 2..4 for cubic dynamics)")
    r.add_argument("--solver", help="as for bound (default auto)")
    r.add_argument("--unsafe", action="store_true", help="unsafe-set form, X_u from the file's [XU] table")
    r.add_argument("--horizon", choices=["finite", "infinite"], default="finite",
                   help="finite: on [0, T] (default); infinite: for all time (unsafe-set form, "
                   "time-invariant dynamics, decay > 0)")
    r.add_argument("--decay", type=float, default=1.0, help="kappa in dB/dt <= -kappa B (normalised time)")
    r.add_argument("--all-orders", action="store_true",
                   help="try every order (default: stop at the first order where one is found)")
    r.add_argument("--certificate-dir", help="write one certificate file per barrier found here")
    r.add_argument("--verify", action="store_true",
                   help="run the independent checker on each written file (exit 1 if any is not proved)")
    r.add_argument("--json", action="store_true", help="machine-readable output")
    r.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    r.set_defaults(func=cmd_barrier)

    ly = sub.add_parser("lyapunov", help="search a Lyapunov function on X and its largest certified sublevel set",
                        description="Search V(x) with V >= eps |x|^2 and -grad V . f_j >= eps |x|^2 on X "
                        "(per cell), then maximise c with {V < c} inside X. On non-polynomial "
                        "dynamics (robust to the model error eps) it proves an ultimate bound "
                        "instead of convergence to 0: the smallest inner level c_in with "
                        "-grad V . (p_j + w) > 0 wherever V >= c_in, for every |w| <= eps, so "
                        "trajectories from {V < c} enter {V <= c_in} and stay there.")
    ly.add_argument("problem", help="TOML problem file (see examples/)")
    ly.add_argument("--order", type=parse_orders,
                    help="orders to try, stopping at the first where one is found: 3, 1..5 or "
                    "2,4 (default: the lowest order the dynamics' degree allows and the next "
                    "two: 1..3 for linear, 2..4 for cubic dynamics)")
    ly.add_argument("--solver", help="as for bound (default auto)")
    ly.add_argument("--certificate-dir", help="write the certificate of the Lyapunov function found here")
    ly.add_argument("--verify", action="store_true",
                    help="run the independent checker on the written file (exit 1 if it is not proved)")
    ly.add_argument("--json", action="store_true", help="machine-readable output")
    ly.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    ly.set_defaults(func=cmd_lyapunov)

    pk = sub.add_parser("peak", help="bound the peak of an observable p(x(t)) over [0, T], per order",
                        description="Search v(t, x) and gamma minimising gamma with gamma >= v(0, .) on "
                        "X0, dv/dt + grad v . f_j <= 0 on every cell and v >= p on [0, T] x X: every "
                        "trajectory from X0 that stays in X has p(x(t)) <= gamma for all t in [0, T] "
                        "(Fantuzzi & Goluskin 2020). Each order's bound is the one the independent "
                        "checker proves (finite horizon). Non-polynomial dynamics: the cell "
                        "condition holds for every field p_j + w, |w| <= eps (the rigorous model "
                        "error), so the bound holds for the system itself.")
    pk.add_argument("problem", help="TOML problem file (see examples/)")
    pk.add_argument("--of", required=True, metavar="EXPR",
                    help="the observable p: a polynomial in the problem's state names, in their "
                    "units (e.g. 'x2', 'alpha - 2', 'x1^2 + x2^2'); no time")
    pk.add_argument("--order", type=parse_orders,
                    help="orders: 3, 1..5 or 2,4 (default: the lowest order the degrees of the "
                    "dynamics and of p allow, and the next two)")
    pk.add_argument("--solver", help="as for bound (default auto)")
    pk.add_argument("--setting", type=_setting, action="append", metavar="KEY=VALUE",
                    help="solver setting (repeatable); unknown settings are errors")
    pk.add_argument("--certificate-dir", "--out", dest="certificate_dir", metavar="DIR",
                    help="write one certificate file per order here ({problem}-peak-d{order}.json)")
    pk.add_argument("--verify", action="store_true",
                    help="run the independent checker on each written file (exit 1 if any is not proved)")
    pk.add_argument("--json", action="store_true", help="machine-readable output")
    pk.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    pk.set_defaults(func=cmd_peak)

    va = sub.add_parser("validate", help="one verdict: barrier + bound + simulation",
                        description="validated (stays in X and bound proved), bound only (no barrier "
                        "proved: the bound is conditional on staying in X), refuted (a simulated "
                        "trajectory leaves X or exceeds the threshold), or inconclusive. "
                        "Exit 0 only when validated.")
    va.add_argument("problem", help="TOML problem file (see examples/)")
    va.add_argument("--order", type=parse_orders,
                    help="orders for the barrier and the bound: 3, 1..5 or 2,4 (default: the "
                    "lowest order the dynamics' degree allows for a barrier and the next two)")
    va.add_argument("--solver", help="as for bound (default auto)")
    va.add_argument("--threshold", type=float,
                    help="the cost must be proved <= this (in the cost's unit); the output says "
                    "whether it is met")
    va.add_argument("--samples", type=int, default=200, help="simulated trajectories from X0")
    va.add_argument("--certificate-dir", help="keep the barrier and bound certificates here "
                    "(default: a temporary folder)")
    va.add_argument("--json", action="store_true", help="machine-readable output")
    va.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    va.set_defaults(func=cmd_validate)

    try:
        from .checker import add_verify_parser

        add_verify_parser(sub)
    except ImportError:  # pragma: no cover - the checker ships with the package
        pass

    rp = sub.add_parser("reproduce", help="the seed paper's F-16 tables: bounds per case x controller x order",
                        description="For every case (1-3) x controller (lqr, mrac) x order: dual (SOS) "
                        "and primal (moment) bounds, the checker's certified bound, CPU s and memory, "
                        "the Monte-Carlo maxima (polynomial and full model) and the paper's values. "
                        "Full table: --order 1..5 --solver sdpa (hours on 2 cores); quick subset: "
                        "--case 1 --controller lqr --order 1..3 (about 30 s of CPU: 28-33 s "
                        "measured; wall time grows with the machine's load, 2.5-4 min at load "
                        "5-17 on 2 cores). The certified column is the checker's verdict on "
                        "each order's margin solution, with or without --certificate-dir.")
    rp.add_argument("--case", type=int, action="append", choices=[1, 2, 3],
                    help="the paper's case (repeatable; default all three)")
    rp.add_argument("--controller", action="append", choices=["lqr", "mrac"],
                    help="the control law (repeatable; default both)")
    rp.add_argument("--order", type=parse_orders, help="orders: 3, 1..5 or 2,4 (default 1..3)")
    rp.add_argument("--solver", default="auto", help="as for bound (default auto)")
    rp.add_argument("--certificate-dir", help="write and verify one certificate per row here")
    rp.add_argument("--no-verify", action="store_true",
                    help="do not re-check the written certificate files (the rows' certified "
                    "column is the checker's in-memory result either way)")
    rp.add_argument("--grid", type=int, default=11, help="Monte-Carlo grid points per X0 axis")
    rp.add_argument("--no-full-mc", action="store_true", help="skip the full-model Monte-Carlo")
    rp.add_argument("--no-isolate", action="store_true",
                    help="solve in this process, one order after another (default: every order is "
                         "a task on --executor, solved in a forked child, so the MB column is that "
                         "solve's own peak and an out-of-memory solve loses one row)")
    from .f16.variant import Variant

    Variant.add_arguments(rp)  # --sideslip, --eint-bound, --anchored: generated from the variant
    rp.add_argument("--verdict", action="store_true",
                    help="also search barriers and give the combined verdict per case x controller")
    rp.add_argument("--barrier-order", type=parse_orders, help="barrier orders to try (default 1..3)")
    rp.add_argument("--resume", action="store_true",
                    help="with --certificate-dir: do not solve an order whose certificate is "
                    "already there, about the problem built now and proved by the checker (its "
                    "row comes from the file, without CPU s and MB); each skip is printed")
    _add_executor_flags(rp)
    rp.add_argument("--json", action="store_true", help="machine-readable output")
    rp.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    rp.set_defaults(func=cmd_reproduce)

    g = sub.add_parser("regenerate", help="rebuild the committed certificates from their sources",
                       description="Re-solve every certificate listed in the manifest into a "
                       "temporary file, verify it, and only if it is proved replace the committed "
                       "file and its problem-hash pin together (or, with --check, compare the pins, "
                       "re-solve the small entries and re-verify the others). The solves run on "
                       "--executor; this process verifies and installs each result as it comes; "
                       "progress (done / running / failed, elapsed, estimate) goes to stderr.")
    g.add_argument("--manifest", default="certificates/sources.toml",
                   help="the list of certificates and their sources (default %(default)s)")
    g.add_argument("--only", action="append", help="regenerate only these names (repeatable)")
    g.add_argument("--max-seconds", type=float, default=None,
                   help="skip entries whose recorded solve time exceeds this (with --check: "
                   "re-verify their committed files instead of re-solving them)")
    g.add_argument("--check", action="store_true",
                   help="do not write: rebuild each problem and compare its hash with the lock "
                   "file, re-solve the small entries and re-verify the others' committed files")
    g.add_argument("--resume", action="store_true",
                   help="skip the entries whose committed certificate is pinned with the problem "
                   "hash its source gives now and proved by the checker (an interrupted batch "
                   "goes on where it stopped); each skip is printed")
    _add_executor_flags(g)
    g.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    g.add_argument("--json", action="store_true",
                   help="one JSON document on stdout: every solved entry's record (path, "
                   "hashes, seconds, peak MB, proved) and the exit code; no text lines")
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
    for sp_ in (b, r, ly, pk, va, g):
        _add_limit_flag(sp_)
    for sp_ in (b, r, ly, pk, va, rp):
        sp_.add_argument("--progress", action="store_true",
                         help="a heartbeat on stderr while a solve runs (elapsed seconds, "
                         "Clarabel's iteration) even when stderr is not a terminal (on a "
                         "terminal it is on by default; --quiet turns it off)")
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
    """``sosvv ARGS``: parse, run the command, map its outcome to the exit-code policy."""
    from .checker import ExitCode

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not getattr(args, "command", None):
        parser.print_help()
        return ExitCode.USAGE
    try:
        if args.command != "verify" and getattr(args, "limit", None):
            _apply_limits(args.limit)
        return int(args.func(args) or 0)
    except SosvvError as exc:
        print(f"sosvv {args.command}: error: {_esc(exc)}", file=sys.stderr)
        return ExitCode.USAGE
    except KeyboardInterrupt:
        print("sosvv: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except BrokenPipeError:  # `sosvv ... | head`: the reader left; not a bug
        return _broken_pipe()
    except Exception as exc:  # never a traceback for users; debug switch for developers
        if os.environ.get("SOSVV_DEBUG"):
            traceback.print_exc()
        print(f"sosvv {args.command}: internal error: {type(exc).__name__}: {_esc(exc)} "
              "(set SOSVV_DEBUG=1 for the traceback; please report it)", file=sys.stderr)
        return ExitCode.INTERNAL


def _broken_pipe() -> int:
    """The reader of stdout closed it (``| head``): stop quietly. Exit 1, not 0: the
    command did not finish, so nothing it would have said (a proof) can be assumed."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes at exit
    except (OSError, ValueError):
        pass
    from .checker import ExitCode

    return ExitCode.NOT_PROVED


if __name__ == "__main__":
    sys.exit(main())
