"""One way through: problem -> relaxation -> conic program -> solver -> solution -> certificate.

:func:`bound` solves the order-d SOS program (the dual bound gamma*), reads
the moment bound from the same solve (or from an independently built moment
program with ``primal="separate"``), then re-solves with gamma fixed a little
above gamma* while maximising the smallest eigenvalue of the Gram blocks (the
*margin* solution, which is what a certificate is made of). Nothing here says
"certified": only :mod:`sosvv.checker` can, from the written file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import SolverError, UnknownOptionError
from .model import Problem, NormalizedProblem
from .relaxation.moment import MomentRelaxation
from .relaxation.sos import SOSRelaxation, SOSSolution, gram_min_eigenvalues
from .solvers import SolverResult, Status, solve


@dataclass
class MarginResult:
    gamma: float  # the fixed gamma of the margin solve
    min_eigenvalue: float  # the common margin lambda reached (solver's value)
    status: Status
    solution: SOSSolution
    x: np.ndarray
    allowance: float  # float residual charge estimate
    solve_seconds: float


@dataclass
class OrderResult:
    problem: str
    order: int
    dual_bound: float  # SOS gamma* (solver's number: not a proof)
    primal_bound: float  # moment bound (solver's number)
    status: Status
    build_seconds: float
    solve_seconds: float
    cpu_seconds: float
    peak_rss_mb: float
    sizes: dict
    relaxation: SOSRelaxation
    result: SolverResult
    margin: MarginResult | None = None
    primal_source: str = "same solve"
    notes: list = field(default_factory=list)


def _as_normalized(problem) -> NormalizedProblem:
    if isinstance(problem, Problem):
        return problem.normalized
    if isinstance(problem, NormalizedProblem):
        return problem
    raise TypeError(f"expected a sosvv Problem, got {type(problem).__name__}")


def bound(problem, order: int, *, solver: str = "clarabel", settings: dict | None = None,
          margin: float | None = 1e-3, margin_abs: float = 1e-9, primal: str = "same",
          verbose: bool = False, progress=None) -> OrderResult:
    """Bound ``sup phi(x(T)) + int h`` at relaxation order ``order``.

    Parameters
    ----------
    margin : relative back-off for the certification re-solve
        (gamma_fixed = gamma* + margin |gamma*| + margin_abs); ``None`` skips it.
    primal : ``"same"`` reads the moment bound b'y from the SOS solve;
        ``"separate"`` builds and solves the moment relaxation on its own.
    progress : optional callable(str) receiving one-line progress messages.
    """
    if primal not in ("same", "separate"):
        raise UnknownOptionError(f"primal must be 'same' or 'separate', got {primal!r}")
    if margin is not None and not (np.isfinite(margin) and margin >= 0):
        raise UnknownOptionError(f"margin must be a finite number >= 0, got {margin!r}")
    say = progress or (lambda s: None)
    prob = _as_normalized(problem)
    t0 = time.perf_counter()
    relax = SOSRelaxation(prob, order)
    build = time.perf_counter() - t0
    sizes = relax.program.summary()
    say(f"order {order}: built {sizes['rows (moments)']} moments, largest Gram "
        f"{sizes['largest Gram']} in {build:.2f} s; solving with {solver}")
    res = solve(relax.program, solver, settings=settings, verbose=verbose)
    dual = res.primal_objective
    primal_val = res.dual_objective
    src = "same solve"
    cpu = res.cpu_seconds
    if primal == "separate" and res.status.has_iterate:
        say(f"order {order}: solving the moment relaxation separately")
        mom = MomentRelaxation(prob, order)
        r2 = solve(mom.program, solver, settings=settings, verbose=verbose)
        primal_val = r2.dual_objective if r2.status.has_iterate else float("nan")
        src = f"moment program ({r2.status.value})"
        cpu += r2.cpu_seconds
    out = OrderResult(
        problem=prob.name, order=order, dual_bound=dual, primal_bound=primal_val,
        status=res.status, build_seconds=build, solve_seconds=res.solve_seconds,
        cpu_seconds=cpu, peak_rss_mb=res.peak_rss_mb, sizes=sizes, relaxation=relax,
        result=res, primal_source=src,
    )
    if margin is not None and res.status.has_iterate and np.isfinite(dual):
        gfix = dual + margin * abs(dual) + margin_abs
        say(f"order {order}: margin re-solve with gamma fixed at {gfix:.6g}")
        mprog = relax.program.with_margin(SOSRelaxation.GAMMA, gfix)
        mres = solve(mprog, solver, settings=settings, verbose=verbose)
        out.cpu_seconds += mres.cpu_seconds
        if mres.status.has_iterate:
            x, lam = mprog.unmargin(mres.x)
            sol = relax.recover(x)
            from .certificate import residual_allowance

            out.margin = MarginResult(gfix, lam, mres.status, sol, x,
                                      residual_allowance(relax, x), mres.solve_seconds)
        else:
            out.notes.append(f"margin re-solve failed ({mres.status.value}); "
                             "certificate falls back to the optimum")
    if out.margin is None and res.status.has_iterate:
        sol = relax.recover(res.x)
        from .certificate import residual_allowance

        out.margin = MarginResult(float(sol.gamma), float(min(gram_min_eigenvalues(sol), default=0.0)),
                                  res.status, sol, res.x, residual_allowance(relax, res.x), 0.0)
    return out


def write_order_certificate(result: OrderResult, path, *, command: str | None = None,
                            safety: float = 4.0):
    """Write the certificate file of an :class:`OrderResult` (margin solution)."""
    from .certificate import build_certificate, claim_bound, write_certificate

    if result.margin is None:
        raise SolverError(f"{result.problem} order {result.order}: no solution to write "
                          f"({result.status.value})")
    m = result.margin
    bnd = claim_bound(m.solution.gamma, m.allowance, safety)
    info = {"status": result.status.value, "raw_status": result.result.raw_status,
            "gamma_star": repr(result.dual_bound), "moment_bound": repr(result.primal_bound),
            "margin_status": m.status.value, "margin_lambda": repr(m.min_eigenvalue)}
    doc = build_certificate(result.relaxation, m.solution, bound=bnd, solver=result.result.solver,
                            solver_version=result.result.solver_version, solver_info=info,
                            command=command)
    return write_certificate(doc, path)
