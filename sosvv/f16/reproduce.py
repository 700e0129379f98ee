"""The reproduction table of the seed paper's Tables I-III, as a library function.

For every case x controller x order: the dual (SOS) bound and the moment
(primal) bound from one solve, the solver status, CPU seconds and peak
memory, optionally the certificate file and the checker's verdict with its
certified bound, beside the Monte-Carlo maxima of the same polynomial model
and of the full model, and the paper's values. ``sosvv reproduce`` (cli) is a
thin wrapper around :func:`reproduce`.

Numbers are labelled by their model: ``mc_poly_*`` come from the polynomial
model (the Problem's dynamics, so a certified bound must be >=
``mc_poly_in_box``); ``mc_full_*`` from the full model.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

from sosvv.checker.verify import NO_TRAJECTORY_STAYS
from sosvv.f16.cases import CASES, CONTROLLERS, build_case
from sosvv.f16.montecarlo import STEP


@dataclass(frozen=True)
class ReproRow:
    """One line of the reproduction table (see the module docstring)."""

    case: int
    controller: str
    order: int
    dual_bound: float | None
    primal_bound: float | None
    status: str
    cpu_seconds: float | None
    peak_rss_mb: float | None  # the solving process's own peak (a forked child, see isolate)
    certificate: str | None
    verdict: str | None
    certified_bound: float | None
    mc_poly_max: float
    mc_poly_in_box: float
    mc_poly_left_box: int
    mc_full_max: float
    mc_full_left_box: int
    mc_trajectories: int
    paper_bound: float | None
    paper_cpu_seconds: float | None
    paper_mc_max: float
    fit_error_alpha: float
    fit_error_q: float
    note: str = ""
    base_rss_mb: float | None = None  # the parent's resident memory when the child was forked

    def to_dict(self) -> dict:
        return asdict(self)


def reproduce(
    cases: Iterable[int] = CASES,
    controllers: Iterable[str] = CONTROLLERS,
    orders: Iterable[int] = (1, 2, 3),
    *,
    solver: str = "clarabel",
    certificate_dir: str | Path | None = None,
    verify: bool = True,
    monte_carlo_grid: int = 11,
    full_model_monte_carlo: bool = True,
    monte_carlo_step: float = STEP,
    isolate: bool = True,
    progress: Callable[[str], None] | None = None,
    **case_kwargs,
) -> list[ReproRow]:
    """Solve every requested case x controller x order; one :class:`ReproRow` each.

    ``certificate_dir``: write ``{problem name}-d{order}.json`` there (the name is
    ``f16-case{c}-{ctrl}`` plus the variant, see :func:`~sosvv.f16.cases.case_name`) and,
    when ``verify``, check it with :func:`sosvv.checker.verify_file` (levels A, B).
    ``case_kwargs`` go to :func:`~sosvv.f16.cases.build_case`. Orders too low
    for the dynamics' degree, and failed solves, give a row with a note.

    ``isolate`` (default): every order is solved in a forked child
    (:func:`sosvv.isolate.run_isolated`), so ``peak_rss_mb`` is that solve's own
    peak resident set (``os.wait4``; pages shared with the parent count once
    the child touches them; ``base_rss_mb`` is the parent's at the fork), and a
    solve that runs out of memory costs its row only. The certificate is
    written by the child and checked by the parent.
    """
    from sosvv.errors import SosvvError

    say = progress or (lambda s: None)
    rows: list[ReproRow] = []
    for case in cases:
        for controller in controllers:
            t0 = time.perf_counter()
            cs = build_case(case, controller, **case_kwargs)
            say(
                f"case {case} {controller}: built in {time.perf_counter() - t0:.1f} s; "
                f"Monte-Carlo on a {monte_carlo_grid}-point grid ..."
            )
            mc_p = cs.monte_carlo("poly", grid=monte_carlo_grid, step=monte_carlo_step)
            mc_f = (
                cs.monte_carlo("full", grid=monte_carlo_grid, step=monte_carlo_step)
                if full_model_monte_carlo
                else None
            )
            for d in orders:
                say(f"case {case} {controller} order {d}: solving ({solver}) ...")
                cert = verdict = None
                certified = None
                note = ""
                path = (None if certificate_dir is None
                        else Path(certificate_dir) / f"{cs.problem.name}-d{d}.json")
                base = _current_rss_mb()
                command = (f"sosvv reproduce --case {case} --controller {controller} --order {d}"
                           f" --solver {solver}" + _variant_flags(case_kwargs))
                try:
                    if isolate:
                        from sosvv.isolate import run_isolated

                        out, mem, _ = run_isolated(_solve_order, cs.problem, d, solver, path,
                                                   command, progress)
                    else:
                        out = _solve_order(cs.problem, d, solver, path, command, progress)
                        mem = out["peak_mb"]
                    dual, primal, status = out["dual"], out["primal"], out["status"]
                    cpu = out["cpu"]
                    note = "; ".join(out["notes"])
                    if out["written"]:
                        cert = str(path)
                        if verify:
                            from sosvv.checker import verify_file

                            rep = verify_file(path)
                            verdict = rep.category
                            certified = rep.claim_bound_float if verdict == "proved" else None
                            if verdict == "proved" and rep.conclusions:
                                note = "; ".join(rep.conclusions)
                except SosvvError as e:
                    dual = primal = cpu = mem = None
                    status, note = "not solved", f"{type(e).__name__}: {e}"
                rows.append(
                    ReproRow(
                        case=case,
                        controller=controller,
                        order=d,
                        dual_bound=dual,
                        primal_bound=primal,
                        status=status,
                        cpu_seconds=cpu,
                        peak_rss_mb=mem,
                        base_rss_mb=base if isolate else None,
                        certificate=cert,
                        verdict=verdict,
                        certified_bound=certified,
                        mc_poly_max=mc_p.max_cost,
                        mc_poly_in_box=mc_p.max_cost_in_box,
                        mc_poly_left_box=mc_p.n_left_box,
                        mc_full_max=mc_f.max_cost if mc_f else float("nan"),
                        mc_full_left_box=mc_f.n_left_box if mc_f else -1,
                        mc_trajectories=mc_p.n_trajectories,
                        paper_bound=cs.paper.bounds.get(d),
                        paper_cpu_seconds=cs.paper.cpu_seconds.get(d),
                        paper_mc_max=cs.paper.monte_carlo_max,
                        fit_error_alpha=cs.fit_error["alpha"],
                        fit_error_q=cs.fit_error["q"],
                        note=note,
                    )
                )
                say(
                    f"case {case} {controller} order {d}: {status} dual {dual} "
                    f"(paper {cs.paper.bounds.get(d)})"
                )
    return rows


def _solve_order(problem, d, solver, path, command, progress=None) -> dict:
    """One order: bound, certificate file (if ``path``); a JSON-able summary."""
    from sosvv.bound import bound, write_order_certificate

    r = bound(problem, d, solver=solver, progress=progress)
    written = False
    if path is not None and r.margin is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_order_certificate(r, path, command=command)
        written = True
    return {"dual": r.dual_bound, "primal": r.primal_bound, "status": r.status.value,
            "cpu": r.cpu_seconds, "peak_mb": r.peak_rss_mb, "notes": list(r.notes),
            "written": written}


def _variant_flags(kw: dict) -> str:
    from sosvv.f16.cases import SIDESLIP_DEG

    out = ""
    if kw.get("anchor_equilibrium"):
        out += " --anchored"
    opts = kw.get("options")
    if opts is not None and tuple(opts.sideslip) == SIDESLIP_DEG:
        out += " --sideslip deg"
    if kw.get("eint_bound") is not None:
        out += f" --eint-bound {kw['eint_bound']:g}"
    return out


def _current_rss_mb() -> float | None:
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def verdicts(rows: Iterable[ReproRow], orders: Iterable[int] = (1, 2, 3), *, threshold: float = 3e-3,
             solver: str = "clarabel", samples: int = 100, certificate_dir=None,
             progress: Callable[[str], None] | None = None, **case_kwargs) -> dict:
    """The combined verdict per case x controller (see :mod:`sosvv.verdict`).

    Uses the best bound the checker proved among ``rows`` and searches a
    barrier ("every trajectory from X0 stays in X on [0, T]") at ``orders``;
    simulation of the polynomial model can refute. Threshold: the paper's
    X_T = {J <= 3e-3}.
    """
    from sosvv.verdict import validate

    rows = list(rows)
    out = {}
    for key in sorted({(r.case, r.controller) for r in rows}):
        mine = [r for r in rows if (r.case, r.controller) == key]
        empty = [r.certificate for r in mine if r.verdict == "proved" and NO_TRAJECTORY_STAYS in r.note]
        proved = [(r.certified_bound, r.order) for r in mine
                  if r.certified_bound is not None and r.certificate not in empty]
        best = min(proved) if proved else None
        cs = build_case(key[0], key[1], **case_kwargs)
        v = validate(cs.problem, tuple(orders), threshold=threshold, solver=solver,
                     samples=samples, certificate_dir=certificate_dir, progress=progress,
                     bound_orders=(), certified_bound=best,
                     proved_leaves_X=empty[0] if empty else None)
        out[key] = v
    return out


def format_verdicts(vs: dict) -> str:
    lines = [f"{'case':>4} {'ctrl':>5}  {'verdict':<12} {'barrier':<34} {'certified bound':<22} "
             f"{'simulated: left X':<18}"]
    for (case, ctrl), v in vs.items():
        bar = (f"proved, order {v.barrier_order}" if v.barrier_order is not None
               else f"none (orders {','.join(map(str, v.barrier_orders_tried))})"
               if v.barrier_orders_tried else "not searched")
        if v.refutation_proved:
            bar += "; leaving X proved"
        bnd = (f"{v.certified_bound:.4g} (order {v.bound_order})" if v.certified_bound is not None
               else "-")
        lines.append(f"{case:>4} {ctrl:>5}  {v.verdict:<12} {bar:<34} {bnd:<22} "
                     f"{v.left_X}/{v.simulated}")
    return "\n".join(lines)


def format_table(rows: Iterable[ReproRow]) -> str:
    """Plain-text table of the rows (bounds in rad^2, times in s)."""

    def g(v):
        return "-" if v is None else f"{v:.4g}"

    head = (
        f"{'case':>4} {'ctrl':>5} {'d':>2} {'dual':>10} {'primal':>10} {'certified':>10} "
        f"{'cpu s':>7} {'MB':>6} {'MC poly':>10} {'MC full':>10} {'paper':>10} "
        f"{'paper s':>8} {'paper MC':>9}  status"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r.case:>4} {r.controller:>5} {r.order:>2} {g(r.dual_bound):>10} "
            f"{g(r.primal_bound):>10} {g(r.certified_bound):>10} {g(r.cpu_seconds):>7} "
            f"{g(r.peak_rss_mb):>6} {g(r.mc_poly_in_box):>10} {g(r.mc_full_max):>10} "
            f"{g(r.paper_bound):>10} {g(r.paper_cpu_seconds):>8} {g(r.paper_mc_max):>9}  "
            f"{r.status}{' ' + r.verdict if r.verdict else ''}{' ' + r.note if r.note else ''}"
        )
    return "\n".join(lines)


__all__ = ["ReproRow", "format_table", "format_verdicts", "reproduce", "verdicts"]
