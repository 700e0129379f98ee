"""The barrier kind (``barrier_safety`` files): relaxation, problem block, certificate block.

**Barrier, "stay in X" form** (finite horizon): find B(tau, z) with

    -B(0, z)                     = s0 + sum s_k g_k         on X0           "initial"
    -(dB/dtau + grad B . f_j) - kappa B = s0 + s_t tau(1-tau) + ... on [0,1] x X_j  "cell j"
    B(tau, z)|_{z_i = +-1} - eps = s0 + s_t tau(1-tau) + ... on each face    "face i+-"

A state whose dynamics are identically zero in every cell (an uncertain
parameter, see ``Problem(parameters=...)``) is constant along every
trajectory, and X0 lies inside X, so it never reaches its own faces: they are
left out (``constant_states``; proof in docs/certificate-kinds.md). The
checker derives the same set from the file itself.

Then dB/dtau <= -kappa B along trajectories in X, so (Gronwall)
B(tau, z(tau)) <= exp(-kappa tau) B(0, z(0)) <= 0 while z stays in X (any
real kappa; ``decay`` = kappa >= 0, default 1, keeps the identities strictly
feasible at equilibria, where dB/dtau = 0), and B >= eps > 0
on the boundary: no trajectory from X0 reaches the boundary of X before
tau = 1, i.e. every trajectory stays in X on [0, T].

**Barrier, unsafe-set form**: the faces are replaced by ``B - eps = s0 + ...``
on X_u: no trajectory from X0 that stays in X reaches X_u. With
``horizon="infinite"`` (time-invariant dynamics) B does not depend on time and
the claim holds for all t >= 0 (Prajna & Jadbabaie).

The unsafe set XU is part of the problem (``Problem(XU=...)``, ``[XU]`` in a
problem file), normalised with the rest of it (``NormalizedProblem.XU``);
``unsafe=True`` selects the unsafe-set form. The relaxation and the problem
block (and so the problem hash) both read it through :func:`selected_unsafe`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ModelError, OrderError
from ..model import Problem
from ..nonpoly import vertices
from ..poly import Poly, monomials, tau_window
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
from ..certificate import _envelope, _float_poly, _generic_obligations
from ..certificate import problem_block as _base_block
from ..format import encode_number
from ..model import NormalizedProblem
from .feasibility import CertificateSolve, constant_states, normalized, solve_feasibility, uses_time


def barrier(problem, order: int, *, unsafe=None, horizon: str = "finite", decay: float = 1.0,
            solver="auto", settings=None) -> CertificateSolve:
    """Search a barrier certificate of order ``order`` (see the module docstring).

    ``unsafe``: None or False for the "stay in X" form; True for the unsafe-set
    form with the problem's own unsafe set (``NormalizedProblem.XU``); or an
    explicit X_u: a list of normalised constraint polynomials (Poly in (tau, z)),
    or a user-unit :class:`~sosvv.model.Box` / :class:`~sosvv.model.Semialgebraic`
    (converted with the problem's scaling when ``problem`` is a :class:`Problem`).
    """
    import time as _t

    t0 = _t.perf_counter()
    prob = normalized(problem)
    if not (np.isfinite(decay) and decay >= 0):
        raise ModelError(f"decay must be a finite number >= 0, got {decay!r}")
    if horizon == "infinite" and decay <= 0:
        raise ModelError("an infinite-horizon barrier needs decay > 0 (residuals would accumulate)")
    if horizon not in ("finite", "infinite"):
        raise ModelError(f"horizon must be 'finite' or 'infinite', got {horizon!r}")
    if horizon == "infinite" and uses_time(prob):
        raise ModelError(f"{prob.name}: an infinite-horizon barrier needs time-invariant dynamics and cells")
    XU = selected_unsafe(problem, unsafe)
    if horizon == "infinite" and XU is None:
        raise ModelError("the infinite-horizon barrier is available in the unsafe-set form only")
    nv = prob.nvars
    sv = list(range(1, nv))
    tv = horizon == "finite"
    df = max(prob.max_dynamics_degree, 1)
    dB = min(2 * order, 2 * order + 1 - df)
    if dB < 1:
        raise OrderError(f"{prob.name}: order {order} is too low for a barrier with dynamics of degree {df}")
    B = Unknown("B", monomials(nv, dB, active=None if tv else sv))
    eps = Unknown("eps", np.zeros((1, nv), dtype=np.int64))
    d2 = 2 * order
    zrows = monomials(nv, d2, active=sv)
    rows = monomials(nv, d2) if tv else zrows
    act = None if tv else sv
    tg = tau_window(nv)
    X = [g.to_float() for g in prob.X]
    ids = []
    init_term = image_fix(B, 0, 0.0, -1.0) if tv else image_identity(B, -1.0)
    ids.append(Identity("initial", "initial", zrows, [init_term], None,
                        multipliers_for([(None, None)] + [({"set": "X0", "index": k}, g.to_float())
                                                          for k, g in enumerate(prob.X0)], order, nv, sv)))
    for j, cell in enumerate(prob.cells):
        gs = [(None, None)] + ([({"set": "time"}, tg)] if tv else [])
        gs += [({"set": "X", "index": k}, g) for k, g in enumerate(X)]
        gs += [({"set": "region", "index": k}, g.to_float()) for k, g in enumerate(cell.region)]
        # a non-polynomial cell: one identity per vertex of the model-error box W
        # (sosvv.nonpoly), with the shifted field f_j + sigma eps
        for vx in vertices(cell.model_error):
            fld = field_at_vertex(cell, vx)
            name, meta = cell_identity_label(j, vx)
            ids.append(Identity(name, "cell", rows,
                                [image_lie(B, fld, 0 if tv else None, -1.0),
                                 image_identity(B, -float(decay))], None,
                                multipliers_for(gs, order, nv, act), meta))
    eps_term = lambda: image_identity(eps, -1.0)  # noqa: E731
    if XU is None:
        if len(prob.X) != prob.nstates:
            raise ModelError(f"{prob.name}: the 'stay in X' barrier needs X to be a box; "
                             "use the unsafe-set form for a semialgebraic X")
        fixed = constant_states(prob)
        for i in range(1, nv):
            if i - 1 in fixed:
                continue  # a parameter: constant, inside X from the start, never on its face
            for side in (-1, 1):
                act_f = [k for k in (range(nv) if tv else sv) if k != i]
                frows = monomials(nv, d2, active=act_f)
                gs = [(None, None)] + ([({"set": "time"}, tg)] if tv else [])
                gs += [({"set": "X", "index": k}, g.substitute(i, side)) for k, g in enumerate(X)
                       if k != i - 1]
                ids.append(Identity(f"face {i}{'+' if side > 0 else '-'}", "face", frows,
                                    [image_fix(B, i, float(side)), eps_term()], None,
                                    multipliers_for(gs, order, nv, act_f),
                                    {"state": i - 1, "side": side}))
    else:
        gs = [(None, None)] + ([({"set": "time"}, tg)] if tv else [])
        gs += [({"set": "XU", "index": k}, g) for k, g in enumerate(XU)]
        ids.append(Identity("unsafe", "unsafe", rows, [image_identity(B), eps_term()], None,
                            multipliers_for(gs, order, nv, act)))
    gsos = GenericSOS(nv, [eps, B], ids, {}, radix=d2 + 2)
    res, x, lam = solve_feasibility(gsos, "eps", solver, settings)
    out = CertificateSolve("barrier", order, res.status, lam, gsos, x,
                           None if x is None else gsos.unknown_poly(x, "B"),
                           solver=res.solver, solver_version=res.solver_version,
                           info={"form": "stay in X" if XU is None else "unsafe set",
                                 "horizon": horizon, "unsafe": XU, "decay": float(decay)})
    out.seconds = _t.perf_counter() - t0
    return out


def unsafe_polys(problem, unsafe):
    """The unsafe set XU as normalised float constraints (Poly in (tau, z)), or None.

    A user-unit :class:`~sosvv.model.Box` / :class:`~sosvv.model.Semialgebraic`
    takes the problem's own normalisation path (:meth:`sosvv.model.Problem.normalize_set`),
    so it needs the :class:`Problem`; polynomials already normalised pass through.
    """
    if unsafe is None:
        return None
    from ..model import Box, Semialgebraic

    if isinstance(unsafe, (Box, Semialgebraic)):
        if not isinstance(problem, Problem):
            raise ModelError("a user-unit unsafe set needs the Problem (for its scaling)")
        return [g.to_float() for g in
                problem.normalize_set(unsafe.constraints(problem.symbols), "unsafe")]
    return [p if isinstance(p, Poly) else p.to_float() for p in unsafe]


def selected_unsafe(problem, unsafe):
    """The unsafe set the form ``unsafe`` selects, by :func:`unsafe_polys`, or None.

    None / False: the "stay in X" form (None); True: the problem's own XU
    (``NormalizedProblem.XU``; a :class:`ModelError` when it has none); anything
    else is an explicit unsafe set, as :func:`barrier` takes it.
    """
    if unsafe is None or unsafe is False:
        return None
    if unsafe is True:
        prob = normalized(problem)
        if prob.XU is None:
            raise ModelError(f"{prob.name}: the unsafe-set form needs the problem's unsafe set XU "
                             "(an [XU] table in a problem file)")
        return unsafe_polys(problem, prob.XU)
    return unsafe_polys(problem, unsafe)


# ---------------------------------------------------------------- the file's blocks
def barrier_problem_block(prob: NormalizedProblem, XU, horizon: str) -> dict:
    """The ``problem`` object of a ``barrier_safety`` file (deterministic from the source)."""
    form = "stay_in_X" if XU is None else "avoid_XU"
    base = _base_block(prob, 0.0)
    what = ("stays in X on [0, T]" if form == "stay_in_X"
            else "that stays in X never enters XU")
    when = "for all t >= 0" if horizon == "infinite" else f"on [0, T], T = {float(prob.horizon):g}"
    keys = ("name", "region", "dynamics", "nonpolynomial")
    of = (" of the non-polynomial system (its true dynamics, given by the cells' "
          "'nonpolynomial' expressions)") if any(c.model_error is not None for c in prob.cells) else ""
    return {
        "kind": "barrier_safety", "name": prob.name, "variables": base["variables"],
        "scaling": base["scaling"], "horizon": base["horizon"],
        "sets": {"X": base["sets"]["X"], "X0": base["sets"]["X0"],
                 "XU": None if XU is None else [_float_poly(g) for g in XU]},
        "cells": [{k: c[k] for k in keys if k in c} for c in base["cells"]],
        "claim": {"statement": f"Every trajectory{of} of '{prob.name}' from X0 {what} ({when}).",
                  "form": form, "horizon": horizon},
    }


def build_barrier_certificate(prob: NormalizedProblem, cs, *, command: str | None = None) -> dict:
    """File for a :func:`sosvv.safety.barrier` solve (kind ``barrier_safety``)."""
    if cs.x is None:
        raise ValueError("no barrier solution to write")
    problem = barrier_problem_block(prob, cs.info.get("unsafe"), cs.info.get("horizon", "finite"))
    cert = {"epsilon": encode_number(1.0), "decay": encode_number(float(cs.info.get("decay", 1.0))),
            "barrier": _float_poly(cs.polynomial),
            "obligations": _generic_obligations(cs.builder, cs.x)}
    info = {"status": cs.status.value, "margin_lambda": repr(cs.margin)}
    return _envelope(problem, cert, cs.solver, cs.solver_version, cs.order, info, command)


# ---------------------------------------------------------------- the kind's hooks (sosvv.kinds.Kind)
FILE_KIND = "barrier_safety"
SUFFIX = "-barrier"


def solve(problem, order: int, options) -> CertificateSolve:
    """:func:`barrier` at ``order`` with the options' unsafe set, horizon, decay and solver."""
    return barrier(problem, order, unsafe=options.unsafe, horizon=options.horizon,
                   decay=options.decay, solver=options.solver, settings=options.settings)


def found(result: CertificateSolve) -> bool:
    """A strictly feasible barrier (Gram margin > 0) was found."""
    return result.found


def write(problem, result: CertificateSolve, path, command: str | None = None):
    """Write the barrier's certificate file; a typed error when none was found."""
    from ..certificate import write_certificate
    from ..errors import SolverError

    if not result.found:
        raise SolverError(f"{Path(path).name}: no barrier found at order {result.order} "
                          f"(margin {result.margin:.3g})")
    return write_certificate(build_barrier_certificate(problem.normalized, result,
                                                       command=command), path)


def problem_block(problem, options, committed: dict | None = None) -> dict:
    """The ``problem`` object from the source, XU as :func:`selected_unsafe` gives it."""
    return barrier_problem_block(problem.normalized, selected_unsafe(problem, options.unsafe),
                                 options.horizon)


def describe(result: CertificateSolve) -> str:
    """One line on the solve: the Gram margin lambda."""
    return f"{result.kind} margin {result.margin:.3g}"
