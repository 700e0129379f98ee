"""The Lyapunov kind (``lyapunov`` files): relaxation, problem block, certificate block.

**Lyapunov** (time-invariant dynamics, equilibrium at the centre z = 0 of X):

    V(z) - eps |z|^2             = s0 + sum s_k g_k   on X             "positive"
    -grad V . f_j - eps |z|^2    = s0 + ...           on X_j           "cell j"
    V|_{z_i = +-1} - c           = s0 + ...           on each face     "face i+-"

V(0) = 0 by construction (no constant term). Then the part of {V < c}
containing 0 lies inside X, is positively invariant, and every trajectory
starting in it converges to 0. ``c`` is maximised in a second solve.

**Non-polynomial dynamics** (cells with a model p_j and a rigorous model error
``|F - p_j| <= eps``, :mod:`sosvv.nonpoly`): a disturbance w with ``|w| <= eps`` need
not vanish at 0, so no V can decrease like ``eps |z|^2`` near 0 along every field in
``p_j + W``. The robust form proves an *ultimate bound* instead (the checker's
``ultimate-bound`` claim): V is searched on the model with its value at 0 removed
(``p_j - p_j(0)``: a search device, nothing is claimed of it), c as above, then, with V
fixed, the smallest inner level c_in (bisection, :data:`INNER_STEPS` solves) for which

    -grad V . (p_j + sigma eps) - delta  = s0 + ... + s_L (V - c_in)   on X_j, per vertex
                                                                  sigma of W  "cell j w.."

holds with delta > 0; a last solve fixes delta at half its maximum and centres the Gram
matrices. Then the component of {V < c} containing 0 is invariant and every trajectory of
the true system from it enters {V <= c_in} in finite time and stays there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ModelError, OrderError
from ..nonpoly import vertices
from ..poly import Poly, monomials
from ..relaxation.generic import (GenericSOS, Identity, Unknown, cell_identity_label,
                                  field_at_vertex, image_identity, image_lie, image_times,
                                  multipliers_for)
from ..solvers import solve as solve_program
from ..certificate import _envelope, _float_poly, _generic_obligations
from ..certificate import problem_block as _base_block
from ..format import encode_number
from ..model import NormalizedProblem
from .feasibility import CertificateSolve, normalized, solve_feasibility, uses_time

INNER_STEPS = 12  # bisection steps of the inner level c_in on a log scale (robust form)
INNER_LOW = 1e-8  # the smallest c_in tried, relative to the level c


def _sq_norm(nv):
    E = np.zeros((nv - 1, nv), dtype=np.int64)
    for i in range(1, nv):
        E[i - 1, i] = 2
    return Poly(E, np.ones(nv - 1))



def lyapunov(problem, order: int, *, solver="auto", settings=None,
             level: bool = True) -> CertificateSolve:
    """Search a Lyapunov function on X (per cell) and the largest certified sublevel set."""
    import time as _t

    t0 = _t.perf_counter()
    prob = normalized(problem)
    robust = _robust(prob)
    if uses_time(prob):
        raise ModelError(f"{prob.name}: a Lyapunov certificate needs time-invariant dynamics and cells")
    nv = prob.nvars
    sv = list(range(1, nv))
    z0 = np.zeros((1, nv))
    at0 = [all(float(g.to_float()(z0)[0]) >= 0 for g in c.region) for c in prob.cells]
    for c, inside in zip(prob.cells, at0):
        f0 = [float(p.to_float()(z0)[0]) for p in c.dynamics]
        if inside and max(abs(v) for v in f0) > 1e-12 and c.model_error is None:
            raise ModelError(f"{prob.name}: the centre of X (z = 0) is not an equilibrium of "
                             f"{c.name} (f(0) = {f0}); shift the states so that it is")
    df = max(prob.max_dynamics_degree, 1)
    dV = min(2 * order, 2 * order + 1 - df)
    if dV < 2:
        raise OrderError(f"{prob.name}: order {order} is too low for a Lyapunov function "
                         f"with dynamics of degree {df}")
    basis = monomials(nv, dV, active=sv)
    basis = basis[basis.sum(axis=1) > 1]  # V(0) = 0 and grad V(0) = 0: V >= eps |z|^2 needs both
    V = Unknown("V", basis)
    eps = Unknown("eps", np.zeros((1, nv), dtype=np.int64))
    rows = monomials(nv, 2 * order, active=sv)
    n2 = _sq_norm(nv)
    X = [g.to_float() for g in prob.X]
    e_sq = lambda: image_times(eps, n2, -1.0)  # noqa: E731  (-eps |z|^2)
    ids = [Identity("positive", "positive", rows, [image_identity(V), e_sq()], None,
                    multipliers_for([(None, None)] + [({"set": "X", "index": k}, g)
                                                      for k, g in enumerate(X)], order, nv, sv,
                                    exclude_constant=True))]
    for j, cell in enumerate(prob.cells):
        gs = [(None, None)] + [({"set": "X", "index": k}, g) for k, g in enumerate(X)]
        gs += [({"set": "region", "index": k}, g.to_float()) for k, g in enumerate(cell.region)]
        # the search field: on a non-polynomial cell that contains 0, the model's value at 0
        # removed (a search device only: nothing is claimed of it)
        fld = cell.dynamics_float
        if cell.model_error is not None and at0[j]:
            fld = [f - Poly.constant(float(f(z0)[0]), nv) for f in fld]
        ids.append(Identity(f"cell {j}", "cell", rows,
                            [image_lie(V, fld, None, -1.0), e_sq()], None,
                            multipliers_for(gs, order, nv, sv, exclude_constant=True), {"cell": j}))
    gsos = GenericSOS(nv, [eps, V], ids, {}, radix=2 * order + 2)
    res, x, lam = solve_feasibility(gsos, "eps", solver, settings)
    out = CertificateSolve("lyapunov", order, res.status, lam, gsos, x,
                           None if x is None else gsos.unknown_poly(x, "V"),
                           solver=res.solver, solver_version=res.solver_version)
    out.info["robust"] = robust
    if level and out.found:
        if len(prob.X) != prob.nstates:
            raise ModelError(f"{prob.name}: the sublevel-set search needs X to be a box")
        out.level, out.level_builder, out.level_x = _max_level(prob, out.polynomial, order,
                                                               solver, settings)
        if robust and out.level is not None and out.level > 0:
            out.info["inner"] = _min_inner_level(prob, out.polynomial, out.level, order,
                                                 solver, settings)
    out.seconds = _t.perf_counter() - t0
    return out


def _inner_program(prob, Vp: Poly, c_in: float, order: int) -> GenericSOS:
    """max delta s.t. -grad V . (p_j + sigma eps) - delta is SOS on X_j and V >= c_in, per
    cell j and vertex sigma of W (V fixed)."""
    nv = prob.nvars
    sv = list(range(1, nv))
    X = [g.to_float() for g in prob.X]
    delta = Unknown("delta", np.zeros((1, nv), dtype=np.int64))
    outside = Vp - Poly.constant(float(c_in), nv)
    ids = []
    d2 = 2 * order  # deg V <= 2 order + 1 - deg f (lyapunov()): grad V . f has degree <= 2 order
    for j, cell in enumerate(prob.cells):
        gs = [(None, None)] + [({"set": "X", "index": k}, g) for k, g in enumerate(X)]
        gs += [({"set": "region", "index": k}, g.to_float()) for k, g in enumerate(cell.region)]
        gs += [({"set": "outside_inner_level"}, outside)]
        for vx in vertices(cell.model_error):
            lie = Vp.lie(field_at_vertex(cell, vx), 0)  # V has no tau: dV/dtau = 0
            name, meta = cell_identity_label(j, vx)
            ids.append(Identity(name, "cell", monomials(nv, d2, active=sv),
                                [image_identity(delta, -1.0)], -lie,
                                multipliers_for(gs, d2 // 2, nv, sv), meta))
    return GenericSOS(nv, [delta], ids, {("delta", 0): -1.0}, radix=2 * order + 4)


def _min_inner_level(prob, Vp: Poly, level: float, order: int, solver, settings) -> dict | None:
    """The smallest inner level c_in in [INNER_LOW c, c) whose robust decrease program has
    delta* > 0 (bisection on log c_in), then the certificate's solve: delta fixed at half
    of delta* and the common Gram margin maximised. None when even c_in near c fails."""
    def best_delta(c_in):
        gs = _inner_program(prob, Vp, c_in, order)
        res = solve_program(gs.program, solver, settings=settings)
        if not res.status.has_iterate:
            return gs, None
        return gs, float(res.x[gs.unknowns["delta"].offset])

    hi = 0.999 * level
    _, dh = best_delta(hi)
    if dh is None or dh <= 0:
        return None
    lo = INNER_LOW * level
    _, dl = best_delta(lo)
    if dl is not None and dl > 0:
        hi = lo
    else:
        for _ in range(INNER_STEPS):
            mid = float(np.sqrt(lo * hi))
            _, dm = best_delta(mid)
            if dm is not None and dm > 0:
                hi = mid
            else:
                lo = mid
    # a little above the bisection's last feasible c_in, so that delta* is clearly positive
    for c_in in (hi, min(1.5 * hi, 0.5 * (hi + level)), 0.5 * (hi + level)):
        gs, dstar = best_delta(c_in)
        if dstar is None or dstar <= 0:
            continue
        k = gs.unknowns["delta"].offset
        mprog = gs.program.with_margin(k, 0.5 * dstar)
        mres = solve_program(mprog, solver, settings=settings)
        if not mres.status.has_iterate:
            continue
        x, lam = mprog.unmargin(mres.x)
        if lam > 0:
            return {"inner_level": float(c_in), "decrease": 0.5 * dstar, "builder": gs, "x": x,
                    "margin": float(lam)}
    return None


def _max_level(prob, Vp: Poly, order, solver, settings):
    """max c s.t. V|face - c >= 0 on every face (SOS), V fixed."""
    nv = prob.nvars
    sv = list(range(1, nv))
    X = [g.to_float() for g in prob.X]
    c = Unknown("c", np.zeros((1, nv), dtype=np.int64))
    ids = []
    d2 = max(2 * order, Vp.degree + (Vp.degree % 2))
    for i in range(1, nv):
        for side in (-1, 1):
            act = [k for k in sv if k != i]
            Vf = Vp.substitute(i, side)
            gs = [(None, None)] + [({"set": "X", "index": k}, g.substitute(i, side))
                                   for k, g in enumerate(X) if k != i - 1]
            ids.append(Identity(f"face {i}{'+' if side > 0 else '-'}", "face",
                                monomials(nv, d2, active=act),
                                [image_identity(c, -1.0)], Vf,
                                multipliers_for(gs, d2 // 2, nv, act), {"state": i - 1, "side": side}))
    # Identity: -c + V_face = sigma  ->  terms(-c) + constant(V_face) = sum grams
    gsos = GenericSOS(nv, [c], ids, {("c", 0): -1.0}, radix=d2 + 2)
    res = solve_program(gsos.program, solver, settings=settings)
    if not res.status.has_iterate:
        return None, gsos, None
    cstar = float(res.x[0])
    # back off and re-solve with a margin so the Gram blocks are strictly inside the cone
    cfix = cstar - 1e-3 * abs(cstar) - 1e-9
    mprog = gsos.program.with_margin(0, cfix)
    mres = solve_program(mprog, solver, settings=settings)
    if mres.status.has_iterate:
        x, _ = mprog.unmargin(mres.x)
        return cfix, gsos, x
    return cstar, gsos, res.x

# ---------------------------------------------------------------- the file's blocks
def lyapunov_problem_block(prob: NormalizedProblem) -> dict:
    """The ``problem`` object of a ``lyapunov`` file (deterministic from the source)."""
    base = _base_block(prob, 0.0)
    if _robust(prob):
        stmt = (f"For the non-polynomial system '{prob.name}' (its true dynamics, given by the "
                "cells' 'nonpolynomial' expressions): the component of {V < level} containing 0 "
                "lies in X and is invariant, and every trajectory from it enters "
                "{V <= inner_level} in finite time and stays there (an ultimate bound; "
                "convergence to 0 is not claimed).")
    else:
        stmt = (f"V is a Lyapunov function of '{prob.name}' on X: the component of "
                "{V < level} containing 0 is invariant and attracted to 0.")
    return {
        "kind": "lyapunov", "name": prob.name, "variables": base["variables"],
        "scaling": base["scaling"], "horizon": base["horizon"], "sets": {"X": base["sets"]["X"]},
        "cells": [{k: c[k] for k in ("name", "region", "dynamics", "nonpolynomial") if k in c}
                  for c in base["cells"]],
        "claim": {"statement": stmt},
    }


def _robust(prob: NormalizedProblem) -> bool:
    return any(c.model_error is not None for c in prob.cells)


def build_lyapunov_certificate(prob: NormalizedProblem, cs, *, command: str | None = None) -> dict:
    """File for a :func:`sosvv.safety.lyapunov` solve (kind ``lyapunov``), faces included."""
    if cs.x is None or cs.level is None or cs.level_x is None:
        raise ValueError("no Lyapunov solution with a sublevel set to write")
    problem = lyapunov_problem_block(prob)
    inner = cs.info.get("inner") if _robust(prob) else None
    if _robust(prob) and inner is None:
        raise ValueError("no inner level (robust form) to write")
    first = _generic_obligations(cs.builder, cs.x)
    if inner is not None:  # the search's cell identities are replaced by the robust ones
        first = [o for o in first if o["kind"] != "cell"]
        first += _generic_obligations(inner["builder"], inner["x"])
    obligations = first + _generic_obligations(cs.level_builder, cs.level_x)
    for o in obligations:
        if o["kind"] != "cell":
            o.pop("vertex", None)
    cert = {"epsilon": encode_number(1.0), "level": encode_number(float(cs.level)),
            "lyapunov": _float_poly(cs.polynomial), "obligations": obligations}
    info = {"status": cs.status.value, "margin_lambda": repr(cs.margin)}
    if inner is not None:
        cert["inner_level"] = encode_number(inner["inner_level"])
        cert["decrease"] = encode_number(inner["decrease"])
        info["inner_margin_lambda"] = repr(inner["margin"])
    return _envelope(problem, cert, cs.solver, cs.solver_version, cs.order, info, command)


# ---------------------------------------------------------------- the kind's hooks (sosvv.kinds.Kind)
FILE_KIND = "lyapunov"
SUFFIX = "-lyapunov"


def solve(problem, order: int, options) -> CertificateSolve:
    """:func:`lyapunov` at ``order`` with the options' solver and settings."""
    return lyapunov(problem, order, solver=options.solver, settings=options.settings)


def found(result: CertificateSolve) -> bool:
    """A Lyapunov function and a certified sublevel set were found (robust form: and an
    inner level)."""
    robust = result.info.get("robust", False)
    return result.found and result.level is not None and (
        not robust or result.info.get("inner") is not None)


def write(problem, result: CertificateSolve, path, command: str | None = None):
    """Write the Lyapunov certificate file; a typed error when none was found."""
    from ..certificate import write_certificate
    from ..errors import SolverError

    if not found(result):
        raise SolverError(f"{Path(path).name}: no Lyapunov function found at order {result.order}")
    return write_certificate(build_lyapunov_certificate(problem.normalized, result,
                                                        command=command), path)


def problem_block(problem, options, committed: dict | None = None) -> dict:
    """The ``problem`` object from the source."""
    return lyapunov_problem_block(problem.normalized)


def describe(result: CertificateSolve) -> str:
    """One line on the solve: the Gram margin lambda."""
    return f"{result.kind} margin {result.margin:.3g}"
