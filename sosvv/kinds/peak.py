"""The peak kind (``peak_bound`` files): bound the largest value of an observable p(x(t)).

Claim: every trajectory from X0 that stays in X on [0, T] satisfies
``p(x(t)) <= gamma`` for every t in [0, T] (Cho & Stockbridge; Fantuzzi &
Goluskin, "Bounding extreme events in nonlinear dynamics using convex
optimization", SIAM J. Appl. Dyn. Syst. 2020).  In the normalised variables
(tau in [0, 1], z in X, :mod:`sosvv.model`) find v(tau, z) and gamma minimising
gamma subject to, in Putinar form,

    gamma - v(0, z)              = s0 + sum_k s_k g_k                 (g_k in X0)   "initial"
    -(dv/dtau + grad v . f_j)    = s0 + s_t tau(1 - tau) + sum_k s_k g_k  (X, cell j) "cell j"
    v(tau, z) - p(z)             = s0 + s_t tau(1 - tau) + sum_k s_k g_k  (X)         "peak"

so that along a trajectory in X, p(z(tau)) <= v(tau, z(tau)) <= v(0, z(0)) <= gamma.
Finite horizon only (an infinite-horizon variant would drop tau from v and the
time multiplier; not offered).  A non-polynomial cell (:mod:`sosvv.nonpoly`: the
polynomial model p_j with the rigorous model error ``|F - p_j| <= eps`` on the cell) gets
one cell identity per vertex sigma of W = prod [-eps_i, eps_i], with the field
``p_j + sigma eps``; the file carries the cell's ``nonpolynomial`` block and the
checker re-proves the enclosure, so the bound holds for the true system.

The solve minimises gamma (gamma*, the solver's number), then looks for a
certificate the independent checker proves, as :mod:`sosvv.bound` does: first
the first solve's own Gram matrices, then re-solves with gamma fixed a little
above gamma* maximising the smallest Gram eigenvalue, up :data:`BACKOFFS`.  Each
candidate's claim is the checker's own gamma_proved rounded up by a few ulps,
checked again.  Only the checker (``sosvv verify``) proves anything.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..certificate import _envelope, _exact_poly, _float_poly, _generic_obligations
from ..certificate import problem_block as _base_block
from ..errors import ModelError, OrderError, SolverError
from ..format import PEAK_KIND, encode_number
from ..model import NormalizedProblem, Problem
from ..nonpoly import vertices
from ..poly import ExactPoly, Poly, monomials, tau_window
from ..relaxation.generic import (
    GenericSOS,
    Identity,
    Unknown,
    cell_identity_label,
    field_at_vertex,
    image_fix,
    image_identity,
    image_lie,
    multipliers_for,
)
from ..solvers import Status
from ..solvers import solve as solve_program

# relative back-offs of gamma for the margin re-solves (gamma* + b |gamma*| + 1e-9)
BACKOFFS = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
CLAIM_ULPS = 4  # the claim: the checker's gamma_proved (a float near it) plus this many ulps


@dataclass
class Observable:
    """The observable p: the user's text (or expression) and p in the normalised states."""

    text: str
    exact: ExactPoly  # in (tau, z); no tau

    @property
    def poly(self) -> Poly:
        """p as a float polynomial (the relaxation's)."""
        return self.exact.to_float()


def observable(problem: Problem, of) -> Observable:
    """Parse ``of`` (a string in the problem's state names and units, or a sympy
    expression in its symbols) and normalise it; a typed error for an unknown name,
    a non-polynomial or a time-dependent expression."""
    if isinstance(of, Observable):
        return of
    if not isinstance(problem, Problem):
        raise ModelError("the peak observable needs the Problem (its state names and scaling)")
    import sympy as sp

    if isinstance(of, str):
        from ..problemfile import _Ctx, _expr

        names = {str(s): s for s in problem.symbols}
        tname = str(problem.time)
        if tname not in names:
            names[tname] = problem.time
        expr = _expr(_Ctx(problem.name), "--of", of, names)
        text = of.strip()
    else:
        expr, text = sp.sympify(of), str(of)
    if problem.time in getattr(expr, "free_symbols", ()):
        raise ModelError(f"{problem.name}: the peak observable {text!r} depends on time "
                         f"{problem.time}; give a function of the states "
                         f"({', '.join(str(s) for s in problem.symbols)})")
    (p,) = problem.normalize_set([expr], "peak observable")
    return Observable(text, p)


@dataclass
class PeakResult:
    """A peak-bound solve (solver numbers; ``proved`` is the in-memory checker's word)."""

    order: int
    status: Status
    gamma_star: float  # the SOS program's optimum (the solver's)
    observable: Observable
    builder: GenericSOS
    x: np.ndarray | None = None  # the kept candidate (None: none the checker proves)
    gamma: float | None = None  # its gamma
    claim: float | None = None  # its claim (the checker's gamma_proved rounded up)
    proved_bound: float | None = None  # the checker's gamma_proved of the kept candidate
    attempt: str = ""
    margin: float = float("nan")  # the kept candidate's smallest Gram eigenvalue
    seconds: float = 0.0
    solver: str = "clarabel"
    solver_version: str = ""
    notes: list = field(default_factory=list)

    @property
    def found(self) -> bool:
        """The in-memory checker proved a candidate (there is a file to write)."""
        return self.x is not None and self.proved_bound is not None

    @property
    def polynomial(self) -> Poly | None:
        """v of the kept candidate."""
        return None if self.x is None else self.builder.unknown_poly(self.x, "v")


def _v_degree(prob: NormalizedProblem, order: int) -> int:
    """deg v = min(2d, 2d + 1 - deg f): the cell identity stays within degree 2d."""
    return min(2 * order, 2 * order + 1 - max(prob.max_dynamics_degree, 1))


def min_order(prob: NormalizedProblem, p: Poly) -> int:
    """The lowest order whose v can dominate p (deg v >= deg p, at least 1)."""
    d = 1
    while _v_degree(prob, d) < max(p.degree, 1):
        d += 1
    return d


def relaxation(prob: NormalizedProblem, order: int, p: Poly) -> GenericSOS:
    """The order-``order`` SOS program of the peak bound (columns: gamma, v, Gram blocks)."""
    nv = prob.nvars
    sv = list(range(1, nv))
    dv = _v_degree(prob, order)
    if dv < max(p.degree, 1):
        raise OrderError(f"{prob.name}: order {order} is too low for a peak bound of an "
                         f"observable of degree {p.degree} with dynamics of degree "
                         f"{max(prob.max_dynamics_degree, 1)} (v has degree {dv}; the lowest "
                         f"order that allows it is {min_order(prob, p)})")
    d2 = 2 * order
    gamma = Unknown("gamma", np.zeros((1, nv), dtype=np.int64))
    v = Unknown("v", monomials(nv, dv))
    rows = monomials(nv, d2)
    X = [g.to_float() for g in prob.X]
    tg = tau_window(nv)
    ids = [Identity("initial", "initial", monomials(nv, d2, active=sv),
                    [image_identity(gamma), image_fix(v, 0, 0.0, -1.0)], None,
                    multipliers_for([(None, None)] + [({"set": "X0", "index": k}, g.to_float())
                                                      for k, g in enumerate(prob.X0)], order, nv, sv))]
    on_X = [(None, None), ({"set": "time"}, tg)] + [({"set": "X", "index": k}, g)
                                                    for k, g in enumerate(X)]
    for j, cell in enumerate(prob.cells):
        gs = on_X + [({"set": "region", "index": k}, g.to_float()) for k, g in enumerate(cell.region)]
        for vx in vertices(cell.model_error):  # one per vertex of W for a non-polynomial cell
            name, meta = cell_identity_label(j, vx)
            ids.append(Identity(name, "cell", rows, [image_lie(v, field_at_vertex(cell, vx), 0, -1.0)],
                                None, multipliers_for(gs, order, nv, None), meta))
    ids.append(Identity("peak", "peak", rows, [image_identity(v)], Poly(p.exps, -p.coefs),
                        multipliers_for(on_X, order, nv, None)))
    return GenericSOS(nv, [gamma, v], ids, {("gamma", 0): 1.0}, radix=d2 + 2)


def peak(problem: Problem, order: int, of, *, solver: str = "clarabel", settings=None,
         backoffs=BACKOFFS, progress=None) -> PeakResult:
    """Bound the peak of the observable ``of`` at relaxation order ``order`` (module docstring)."""
    t0 = time.perf_counter()
    obs = observable(problem, of)
    prob = problem.normalized
    say = progress or (lambda s: None)
    gsos = relaxation(prob, order, obs.poly)
    if solver == "auto":
        from ..solvers.base import choose_solver

        solver, why = choose_solver(gsos.program, settings)
        say(f"solver: auto -> {solver} ({why})")
    res = solve_program(gsos.program, solver, settings=settings)
    out = PeakResult(order, res.status, float(res.primal_objective), obs, gsos,
                     solver=res.solver, solver_version=res.solver_version)
    if res.status.has_iterate and math.isfinite(out.gamma_star):
        k = gsos.unknowns["gamma"].offset
        candidates = [("first-solve", lambda: (res.x, float("nan")))]
        for b in backoffs:
            gfix = out.gamma_star + b * abs(out.gamma_star) + 1e-9

            def margin_solve(gfix=gfix):
                mprog = gsos.program.with_margin(k, gfix)
                mres = solve_program(mprog, solver, settings=settings)
                return mprog.unmargin(mres.x) if mres.status.has_iterate else (None, None)
            candidates.append((f"back-off {b:g}", margin_solve))
        for attempt, make in candidates:
            x, lam = make()
            if x is None:
                out.notes.append(f"{attempt}: margin re-solve failed")
                continue
            proved, claim = _check_in_memory(problem, out, np.asarray(x, dtype=float))
            say(f"order {order}: {attempt} (gamma {float(x[k]):.9g}): checker: "
                + ("proved" if proved is not None else "not proved")
                + ("" if proved is None else f" <= {claim:.9g}"))
            if proved is not None:
                out.x, out.gamma, out.claim, out.proved_bound = np.asarray(x, float), float(x[k]), claim, proved
                out.attempt, out.margin = attempt, lam
                break
    out.seconds = time.perf_counter() - t0
    return out


def _ulps_up(v: float, k: int) -> float:
    for _ in range(k):
        v = math.nextafter(v, math.inf)
    return v


def _check_in_memory(problem, result: PeakResult, x) -> tuple[float | None, float | None]:
    """Ask the independent checker (levels A and B) about the candidate ``x``, twice:
    first with its own gamma as the claim, then with the checker's gamma_proved rounded
    up.  Returns (the proved bound, the claim) or (None, None)."""
    from ..checker import verify_bytes

    gamma = float(x[result.builder.unknowns["gamma"].offset])

    def report(claim):
        doc = build_peak_certificate(problem.normalized, result, x, claim, command="(in memory)")
        return verify_bytes(json.dumps(doc).encode(), levels=("A", "B"))

    rep = report(gamma)
    lv = rep.level("A")
    if rep.problems or lv is None or lv.gamma_proved_float is None or not all(
            o.status == "proved" for v in rep.levels for o in v.obligations):
        return None, None
    claim = _ulps_up(lv.gamma_proved_float, CLAIM_ULPS)
    if rep.category != "proved":
        rep = report(claim)
    else:
        claim = gamma
    if rep.category != "proved" or rep.proved_bound_float is None:
        return None, None
    return rep.proved_bound_float, claim


# ---------------------------------------------------------------- the file's blocks
def peak_problem_block(prob: NormalizedProblem, obs: Observable, bound: float,
                       statement: str | None = None) -> dict:
    """The ``problem`` object of a ``peak_bound`` file (deterministic from the source)."""
    base = _base_block(prob, 0.0)
    robust = any(c.model_error is not None for c in prob.cells)
    of = (" of the non-polynomial system (its true dynamics, given by the cells' "
          "'nonpolynomial' expressions)") if robust else ""
    stmt = statement or (
        f"Every trajectory{of} of '{prob.name}' that starts in X0 and stays in X on [0, T] "
        f"(T = {float(prob.horizon):g} {prob.time_unit}) satisfies p(x(t)) <= bound for every "
        f"t in [0, T], p = {obs.text} (the observable, in the states' own units).")
    return {
        "kind": PEAK_KIND, "name": prob.name, "variables": base["variables"],
        "scaling": base["scaling"], "horizon": base["horizon"],
        "sets": {"X": base["sets"]["X"], "X0": base["sets"]["X0"]},
        "cells": [{k: c[k] for k in ("name", "region", "dynamics", "nonpolynomial") if k in c}
                  for c in base["cells"]],
        "observable": _exact_poly(obs.exact),
        "claim": {"statement": stmt, "bound": encode_number(float(bound))},
    }


def build_peak_certificate(prob: NormalizedProblem, result: PeakResult, x, claim: float, *,
                           command: str | None = None) -> dict:
    """The whole file of the candidate ``x`` with the claim ``claim``."""
    gs = result.builder
    obligations = [{k: o[k] for k in ("name", "kind", "cell", "multipliers", "vertex") if k in o}
                   for o in _generic_obligations(gs, x)]
    cert = {"gamma": encode_number(float(x[gs.unknowns["gamma"].offset])),
            "value_function": _float_poly(gs.unknown_poly(x, "v")), "obligations": obligations}
    info = {"status": result.status.value, "gamma_star": repr(result.gamma_star),
            "attempt": result.attempt or "first-solve", "observable": result.observable.text}
    return _envelope(peak_problem_block(prob, result.observable, claim), cert, result.solver,
                     result.solver_version, result.order, info, command)


# ---------------------------------------------------------------- the kind's hooks (sosvv.kinds.Kind)
FILE_KIND = PEAK_KIND
SUFFIX = "-peak"


def _of(options):
    of = options.extra.get("of")
    if of is None:
        raise ModelError("the peak kind needs the observable: options.extra['of'] "
                         "(`sosvv peak PROBLEM --of EXPR`, `of = \"EXPR\"` in sources.toml)")
    return of


def solve(problem, order: int, options) -> PeakResult:
    """:func:`peak` at ``order`` with the options' observable (``extra["of"]``) and solver."""
    return peak(problem, order, _of(options), solver=options.solver, settings=options.settings,
                progress=options.progress)


def found(result: PeakResult) -> bool:
    """The checker proved a candidate in memory."""
    return result.found


def write(problem, result: PeakResult, path, command: str | None = None):
    """Write the certificate file of the kept candidate; a typed error when there is none."""
    from ..certificate import write_certificate

    if not result.found:
        raise SolverError(f"{Path(path).name}: no peak bound proved at order {result.order} "
                          f"({result.status.value})")
    return write_certificate(build_peak_certificate(problem.normalized, result, result.x,
                                                    result.claim, command=command), path)


def problem_block(problem, options, committed: dict | None = None) -> dict:
    """The ``problem`` object from the source, with the committed file's claim when given."""
    obs = observable(problem, _of(options))
    if committed is None:
        return peak_problem_block(problem.normalized, obs, 0.0)
    claim = committed["problem"]["claim"]
    out = peak_problem_block(problem.normalized, obs, 0.0, claim["statement"])
    out["claim"]["bound"] = claim["bound"]
    return out


def describe(result: PeakResult) -> str:
    """One line on the solve: gamma* and the proved bound."""
    proved = "-" if result.proved_bound is None else f"{result.proved_bound:.6g}"
    return f"peak gamma* {result.gamma_star:.6g}, proved {proved}"
