"""The reproduction table of the seed paper's Tables I-III, as a library function.

For every case x controller x order: the dual (SOS) bound and the moment
(primal) bound from one solve, the solver status, CPU seconds and peak
memory, the checker's verdict with its certified bound (on the written
certificate file when there is one, else on the same certificate in memory), beside the Monte-Carlo maxima of the same polynomial model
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

from sosvv.checker import ConclusionCode
from sosvv.f16.cases import CASES, CONTROLLERS, build_case
from sosvv.f16.montecarlo import STEP


@dataclass(frozen=True)
class ReproRow:
    """One line of the reproduction table (see the module docstring)."""

    case: int
    controller: str
    order: int
    dual_bound: float | None
    moment_bound: float | None  # JSON "primal_bound"
    status: str
    cpu_seconds: float | None
    peak_rss_mb: float | None  # the solving process's own peak (a forked child, see isolate)
    certificate: str | None
    # the checker's category (sosvv.checker.Category; JSON "verdict"): of the written file
    # when ``certificate`` is set and verified, else of the same certificate checked in
    # memory (sosvv.bound); None: nothing to check
    category: str | None
    certified_bound: float | None  # Report.proved_bound_float: the checker's proved bound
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
    conclusion_codes: tuple = ()  # the checker's ConclusionCodes for this file (note: their texts)

    def to_dict(self) -> dict:
        """The row as JSON-able data: field names as keys, except the two whose JSON keys
        predate the names (:data:`JSON_KEYS`: ``moment_bound`` is ``primal_bound``,
        ``category`` is ``verdict``)."""
        d = {JSON_KEYS.get(k, k): v for k, v in asdict(self).items()}
        d["conclusion_codes"] = list(self.conclusion_codes)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ReproRow:
        """The row of :meth:`to_dict`'s data (a recorded results file's row)."""
        back = {v: k for k, v in JSON_KEYS.items()}
        kw = {back.get(k, k): v for k, v in d.items()}
        kw["conclusion_codes"] = tuple(kw.get("conclusion_codes", ()))
        return cls(**kw)


JSON_KEYS = {"moment_bound": "primal_bound", "category": "verdict"}  # field -> JSON key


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
    executor=None,
    task_memory: int | None = None,
    retries: int = 1,
    resume: bool = False,
    **case_kwargs,
) -> list[ReproRow]:
    """Solve every requested case x controller x order; one :class:`ReproRow` each.

    ``certificate_dir``: write ``{problem name}-d{order}.json`` there (the name is
    ``f16-case{c}-{ctrl}`` plus the variant, see :func:`~sosvv.f16.cases.case_name`) and,
    when ``verify``, check it with :func:`sosvv.checker.verify_file` (levels A, B).
    ``case_kwargs`` go to :func:`~sosvv.f16.cases.build_case`. Orders too low
    for the dynamics' degree, and failed solves, give a row with a note.

    Every order is a task of :mod:`sosvv.executor` on ``executor`` (default
    ``inline``: here, one after another; ``local[:N]``, ``dask://HOST:PORT``,
    ``dask-local[:N]``): the orders of a case are submitted as soon as it is
    built, and its Monte-Carlo runs here while they solve. This process checks
    every certificate as it arrives. ``task_memory``: an address-space limit
    (bytes) per solve. ``resume``: an order whose certificate is already in
    ``certificate_dir``, about the problem built now and proved by the checker,
    is not solved again; its row comes from the file (no CPU s or MB, a note
    says so).

    ``isolate`` (default): every order is solved in a forked child
    (:func:`sosvv.isolate.run_in_child`), so ``peak_rss_mb`` is that solve's own
    peak resident set (``os.wait4``; pages shared with the parent count once
    the child touches them; ``base_rss_mb`` is the forking process's at the fork),
    and a solve that runs out of memory costs its row only. The certificate is
    written by the child (into a staging folder in ``certificate_dir``, moved
    to its name once this process has checked it) and checked by this process.
    Pool executors always isolate.
    """
    import shutil
    import tempfile

    from sosvv.atomic import replace_into
    from sosvv.executor import Batch, Pool, Task, check_spec, parse_executor

    say = progress or (lambda s: None)
    spec = parse_executor(executor or "inline")
    check_spec(spec, task_memory)
    inline = spec.kind == "inline"
    cases, controllers, orders = list(cases), list(controllers), list(orders)
    staging = None
    if certificate_dir is not None:
        Path(certificate_dir).mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".reproduce-", dir=certificate_dir))
    built, done = [], {}
    try:
        with Pool(spec, task_memory=task_memory, retries=retries,
                  tasks=len(cases) * len(controllers) * len(orders)) as pool:
            batch = Batch(pool, progress=progress is not None and not inline)
            for case in cases:
                for controller in controllers:
                    t0 = time.perf_counter()
                    cs = build_case(case, controller, **case_kwargs)
                    say(f"case {case} {controller}: built in {time.perf_counter() - t0:.1f} s")
                    for d in orders:
                        name = f"{cs.problem.name}-d{d}.json"
                        command = (f"sosvv reproduce --case {case} --controller {controller} "
                                   f"--order {d} --solver {solver}" + _variant_flags(case_kwargs))
                        staged = None if staging is None else str(staging / name)
                        key = f"case {case} {controller} order {d}"
                        if resume and staging is not None:
                            kept = _resumed(cs.problem, Path(certificate_dir) / name, key)
                            if kept is not None:
                                say(f"{key}: {kept[1]} already proved for this problem: "
                                    "skipped (--resume)")
                                done[key] = kept
                                batch.skip()
                                continue
                        say(f"case {case} {controller} order {d}: solving ({solver}) ...")
                        batch.submit(Task(key, _solve_order,
                                          (cs.problem, d, solver, staged, command,
                                           progress if inline else None),
                                          out=staged, memory_limit=task_memory,
                                          isolate=isolate or not inline))
                    say(f"case {case} {controller}: Monte-Carlo on a {monte_carlo_grid}-point "
                        "grid ...")
                    mc_p = cs.monte_carlo("poly", grid=monte_carlo_grid, step=monte_carlo_step)
                    mc_f = (cs.monte_carlo("full", grid=monte_carlo_grid, step=monte_carlo_step)
                            if full_model_monte_carlo else None)
                    built.append((case, controller, cs, mc_p, mc_f))
            for task, rec in batch.results():  # checked here as they arrive, then named
                final = (None if rec.status != "written"
                         else Path(certificate_dir) / Path(rec.path).name)
                rep = None
                if final is not None:
                    if verify:
                        from sosvv.checker import verify_file

                        rep = verify_file(rec.path)
                    replace_into(rec.path, final)
                done[task.key] = (rec, final, rep, task.isolate)
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    rows: list[ReproRow] = []
    for case, controller, cs, mc_p, mc_f in built:
        for d in orders:
            rec, final, rep, isolated = done[f"case {case} {controller} order {d}"]
            row = _row(case, controller, d, cs, mc_p, mc_f, rec, final, rep, isolated)
            rows.append(row)
            dual = "-" if row.dual_bound is None else format(row.dual_bound, ".6g")
            say(f"case {case} {controller} order {d}: {row.status} dual {dual} "
                f"(paper {cs.paper.bounds.get(d)})")
    return rows


def _resumed(problem, path: Path, key: str):
    """``done`` entry for a certificate already in place, proved and about this
    problem; None if it must be solved."""
    import json

    from sosvv.checker import verify_file
    from sosvv.executor import TaskRecord
    from sosvv.regenerate import _committed_is_current

    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        pin = doc["hashes"]["problem"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not _committed_is_current({"kind": "bound"}, problem, path, pin):
        return None
    rep = verify_file(path)
    if rep.category != "proved":
        return None
    sol = doc.get("solver", {})
    rec = TaskRecord(key, "resumed", path=str(path), problem_hash=pin, summary={
        "dual": _float(sol.get("gamma_star")), "primal": _float(sol.get("moment_bound")),
        "status": sol.get("status", "optimal"), "cpu": None, "peak_mb": None,
        "notes": ["resumed: this certificate was already proved, not solved again"]})
    return rec, path, rep, False


def _float(v):
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def _row(case, controller, d, cs, mc_p, mc_f, rec, final, rep, isolated) -> ReproRow:
    cert = category = certified = None
    codes: tuple = ()
    if rec.status == "failed":
        dual = primal = cpu = mem = None
        status, note = "not solved", rec.error or "failed"
    else:
        out = rec.summary
        dual, primal, status, cpu = out["dual"], out["primal"], out["status"], out["cpu"]
        mem = rec.peak_mb if isolated else out["peak_mb"]
        note = "; ".join(out["notes"])
        # the checker's category for the margin solution, proved in memory by
        # sosvv.bound (verify_bytes): the row's certified bound even without a file
        category = out.get("checker")
        certified = out.get("certified_bound") if category == "proved" else None
        if category == "proved" and out.get("conclusions"):
            note = "; ".join(out["conclusions"])
            codes = tuple(ConclusionCode(c) for c in out.get("conclusion_codes", ()))
        if final is not None:
            cert = str(final)
            if rep is not None:
                category = rep.category
                certified = rep.proved_bound_float  # None unless proved
                codes = tuple(rep.conclusion_codes) if rep.proved else ()
                if category == "proved" and rep.conclusions:
                    note = "; ".join(rep.conclusions + ([note] if rec.status == "resumed"
                                                        else []))
    return ReproRow(
        case=case, controller=controller, order=d, dual_bound=dual, moment_bound=primal,
        status=status, cpu_seconds=cpu, peak_rss_mb=mem,
        base_rss_mb=rec.base_mb if isolated else None, certificate=cert, category=category,
        certified_bound=certified, mc_poly_max=mc_p.max_cost,
        mc_poly_in_box=mc_p.max_cost_in_box, mc_poly_left_box=mc_p.n_left_box,
        mc_full_max=mc_f.max_cost if mc_f else float("nan"),
        mc_full_left_box=mc_f.n_left_box if mc_f else -1, mc_trajectories=mc_p.n_trajectories,
        paper_bound=cs.paper.bounds.get(d), paper_cpu_seconds=cs.paper.cpu_seconds.get(d),
        paper_mc_max=cs.paper.monte_carlo_max, fit_error_alpha=cs.fit_error["alpha"],
        fit_error_q=cs.fit_error["q"], note=note, conclusion_codes=codes)


def _solve_order(problem, d, solver, path, command, progress=None) -> dict:
    """One order: bound, certificate file (if ``path``); a JSON-able summary."""
    from sosvv.bound import bound, write_order_certificate

    r = bound(problem, d, solver=solver, progress=progress)
    written = False
    if path is not None and r.margin is not None:
        write_order_certificate(r, Path(path), command=command)
        written = True
    return {"dual": r.dual_bound, "primal": r.moment_bound, "status": r.status.value,
            "cpu": r.cpu_seconds, "peak_mb": r.peak_rss_mb, "notes": list(r.notes),
            "written": written, "checker": r.certified, "certified_bound": r.certified_bound,
            "conclusions": [str(c) for c in r.conclusions],
            "conclusion_codes": [str(c.code) for c in r.conclusions if hasattr(c, "code")]}


def _variant_flags(kw: dict) -> str:
    """The ``sosvv reproduce`` flags of the variant ``build_case(**kw)`` builds."""
    from sosvv.f16.cases import Variant

    return Variant.from_kwargs(kw).flags()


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
        empty = [r.certificate for r in mine if r.category == "proved"
                 and ConclusionCode.NO_TRAJECTORY_STAYS_IN_X in r.conclusion_codes]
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
    """Plain-text table of :func:`verdicts`: one line per case x controller, the
    verdict named for what was shown (``Verdict.outcome_text``) in the last column."""
    lines = [f"{'case':>4} {'ctrl':>5}  {'verdict':<12} {'barrier':<34} {'certified bound':<22} "
             f"{'simulated: left X':<18} shown"]
    for (case, ctrl), v in vs.items():
        bar = (f"proved, order {v.barrier_order}" if v.barrier_order is not None
               else f"none (orders {','.join(map(str, v.barrier_orders_tried))})"
               if v.barrier_orders_tried else "not searched")
        if v.refutation_proved:
            bar += "; leaving X proved"
        bnd = (f"{v.certified_bound:.4g} (order {v.bound_order})" if v.certified_bound is not None
               else "-")
        lines.append(f"{case:>4} {ctrl:>5}  {v.verdict:<12} {bar:<34} {bnd:<22} "
                     f"{f'{v.left_X}/{v.simulated}':<18} {v.outcome_text}")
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
            f"{g(r.moment_bound):>10} {g(r.certified_bound):>10} {g(r.cpu_seconds):>7} "
            f"{g(r.peak_rss_mb):>6} {g(r.mc_poly_in_box):>10} {g(r.mc_full_max):>10} "
            f"{g(r.paper_bound):>10} {g(r.paper_cpu_seconds):>8} {g(r.paper_mc_max):>9}  "
            f"{r.status}{' ' + r.category if r.category else ''}{' ' + r.note if r.note else ''}"
        )
    return "\n".join(lines)


__all__ = ["ReproRow", "format_table", "format_verdicts", "reproduce", "verdicts"]
