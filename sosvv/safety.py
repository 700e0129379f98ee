"""Barrier and Lyapunov certificates (normalised variables, see :mod:`sosvv.model`).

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

**Lyapunov** (time-invariant dynamics, equilibrium at the centre z = 0 of X):

    V(z) - eps |z|^2             = s0 + sum s_k g_k   on X             "positive"
    -grad V . f_j - eps |z|^2    = s0 + ...           on X_j           "cell j"
    V|_{z_i = +-1} - c           = s0 + ...           on each face     "face i+-"

V(0) = 0 by construction (no constant term). Then the part of {V < c}
containing 0 lies inside X, is positively invariant, and every trajectory
starting in it converges to 0. ``c`` is maximised in a second solve.

All conditions are homogeneous in (B, eps) resp. (V, eps), so eps = 1 is no
loss of generality; the solve maximises the smallest Gram eigenvalue lambda
(``ConicProgram.with_margin``): lambda > 0 means a strictly feasible
candidate, lambda < 0 that none was found at this order. Only the checker
proves anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .conic import ConicProgram
from .errors import ModelError, OrderError
from .nonpoly import vertex_label, vertices
from .model import NormalizedProblem, Problem
from .poly import Poly, monomials
from .relaxation.generic import (
    GenericSOS,
    Identity,
    Unknown,
    image_fix,
    image_identity,
    image_lie,
    multipliers_for,
)
from .solvers import Status, solve


def _norm(problem) -> NormalizedProblem:
    return problem.normalized if isinstance(problem, Problem) else problem


def _refuse_nonpolynomial(prob: NormalizedProblem, what: str) -> None:
    if any(getattr(c, "model_error", None) is not None for c in prob.cells):
        # not robust to the model error yet: a certificate about the polynomial model alone
        # would be misread as one about the real system
        raise ModelError(f"{prob.name}: {what} certificates for non-polynomial dynamics are not "
                         "supported yet (`sosvv bound` and `sosvv barrier` are robust to the "
                         "model error)")


def _time_poly(nv):
    return Poly(np.array([[1] + [0] * (nv - 1), [2] + [0] * (nv - 1)]), np.array([1.0, -1.0]))


def _sq_norm(nv):
    E = np.zeros((nv - 1, nv), dtype=np.int64)
    for i in range(1, nv):
        E[i - 1, i] = 2
    return Poly(E, np.ones(nv - 1))


def constant_states(prob: NormalizedProblem) -> set[int]:
    """States i (0-based) whose dynamics row is exactly zero in every cell."""
    return {i for i in range(prob.nstates)
            if all(not any(c.dynamics[i].coefs) for c in prob.cells)}


def _uses_time(prob: NormalizedProblem) -> bool:
    polys = [f for c in prob.cells for f in c.dynamics] + [g for c in prob.cells for g in c.region]
    return any(p.to_float().degree_in(0) > 0 for p in polys)


@dataclass
class CertificateSolve:
    """A solved barrier or Lyapunov program (solver numbers; not proofs)."""

    kind: str
    order: int
    status: Status
    margin: float  # lambda: the smallest Gram eigenvalue reached (> 0: strictly feasible)
    builder: GenericSOS
    x: np.ndarray | None
    polynomial: Poly | None  # B or V
    level: float | None = None  # c for Lyapunov
    level_builder: GenericSOS | None = None
    level_x: np.ndarray | None = None
    seconds: float = 0.0
    solver: str = "clarabel"
    solver_version: str = ""
    info: dict = field(default_factory=dict)

    @property
    def found(self) -> bool:
        return self.x is not None and self.status.has_iterate and self.margin > 0


def _solve_feasibility(gs: GenericSOS, eps_unknown: str, solver, settings):
    """Fix eps = 1 and maximise the common Gram margin lambda."""
    k = gs.unknowns[eps_unknown].offset
    mprog: ConicProgram = gs.program.with_margin(k, 1.0)
    res = solve(mprog, solver, settings=settings)
    if not res.status.has_iterate:
        return res, None, float("-inf")
    x, lam = mprog.unmargin(res.x)
    return res, x, lam


def barrier(problem, order: int, *, unsafe=None, horizon: str = "finite", decay: float = 1.0,
            solver="auto", settings=None) -> CertificateSolve:
    """Search a barrier certificate of order ``order`` (see the module docstring).

    ``unsafe``: None for the "stay in X" form, else a list of normalised
    constraint polynomials (Poly in (tau, z)) describing X_u, or a user-unit
    :class:`~sosvv.model.Box` / :class:`~sosvv.model.Semialgebraic` (converted
    with the problem's scaling when ``problem`` is a :class:`Problem`).
    """
    import time as _t

    t0 = _t.perf_counter()
    prob = _norm(problem)
    if not (np.isfinite(decay) and decay >= 0):
        raise ModelError(f"decay must be a finite number >= 0, got {decay!r}")
    if horizon == "infinite" and decay <= 0:
        raise ModelError("an infinite-horizon barrier needs decay > 0 (residuals would accumulate)")
    if horizon not in ("finite", "infinite"):
        raise ModelError(f"horizon must be 'finite' or 'infinite', got {horizon!r}")
    if horizon == "infinite" and _uses_time(prob):
        raise ModelError(f"{prob.name}: an infinite-horizon barrier needs time-invariant dynamics and cells")
    if horizon == "infinite" and unsafe is None:
        raise ModelError("the infinite-horizon barrier is available in the unsafe-set form only")
    XU = _unsafe_polys(problem, unsafe)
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
    tg = _time_poly(nv)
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
            fld = cell.dynamics_float
            if vx is not None:
                fld = [f + Poly.constant(float(sg * e), nv) if sg else f
                       for f, sg, e in zip(fld, vx, cell.model_error)]
            name = f"cell {j}" if vx is None else f"cell {j} w{vertex_label(vx)}"
            meta = {"cell": j} if vx is None else {"cell": j, "vertex": vx}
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
    res, x, lam = _solve_feasibility(gsos, "eps", solver, settings)
    out = CertificateSolve("barrier", order, res.status, lam, gsos, x,
                           None if x is None else gsos.unknown_poly(x, "B"),
                           solver=res.solver, solver_version=res.solver_version,
                           info={"form": "stay in X" if XU is None else "unsafe set",
                                 "horizon": horizon, "unsafe": XU, "decay": float(decay)})
    out.seconds = _t.perf_counter() - t0
    return out


def _unsafe_polys(problem, unsafe):
    if unsafe is None:
        return None
    from .model import Box, Semialgebraic

    if isinstance(unsafe, (Box, Semialgebraic)):
        if not isinstance(problem, Problem):
            raise ModelError("a user-unit unsafe set needs the Problem (for its scaling)")
        import sympy as sp

        from .poly import exact_from_sympy

        prob = problem.normalized
        tau = sp.Symbol("t")
        zs = [sp.Symbol(f"z{i + 1}") for i in range(prob.nstates)]
        sub = {s: sp.Rational(prob.offsets[i].numerator, prob.offsets[i].denominator)
               + sp.Rational(prob.scales[i].numerator, prob.scales[i].denominator) * zs[i]
               for i, s in enumerate(problem.symbols)}
        out = []
        for k, g in enumerate(unsafe.constraints(problem.symbols)):
            g = sp.sympify(g)
            exact_from_sympy(g, problem.symbols, what=f"unsafe constraint {k}")
            g = g.xreplace({f: sp.Rational(f) for f in g.atoms(sp.Float)})
            out.append(exact_from_sympy(sp.expand(g.xreplace(sub)), [tau] + zs,
                                        what=f"unsafe constraint {k}").to_float())
        return out
    return [p if isinstance(p, Poly) else p.to_float() for p in unsafe]


def lyapunov(problem, order: int, *, solver="auto", settings=None,
             level: bool = True) -> CertificateSolve:
    """Search a Lyapunov function on X (per cell) and the largest certified sublevel set."""
    import time as _t

    _refuse_nonpolynomial(_norm(problem), "Lyapunov")

    t0 = _t.perf_counter()
    prob = _norm(problem)
    if _uses_time(prob):
        raise ModelError(f"{prob.name}: a Lyapunov certificate needs time-invariant dynamics and cells")
    nv = prob.nvars
    sv = list(range(1, nv))
    for c in prob.cells:
        f0 = [float(p.to_float()(np.zeros((1, nv)))[0]) for p in c.dynamics]
        inside = all(float(g.to_float()(np.zeros((1, nv)))[0]) >= 0 for g in c.region)
        if inside and max(abs(v) for v in f0) > 1e-12:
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
    e_sq = lambda: _eps_times(eps, n2)  # noqa: E731
    ids = [Identity("positive", "positive", rows, [image_identity(V), e_sq()], None,
                    multipliers_for([(None, None)] + [({"set": "X", "index": k}, g)
                                                      for k, g in enumerate(X)], order, nv, sv,
                                    exclude_constant=True))]
    for j, cell in enumerate(prob.cells):
        gs = [(None, None)] + [({"set": "X", "index": k}, g) for k, g in enumerate(X)]
        gs += [({"set": "region", "index": k}, g.to_float()) for k, g in enumerate(cell.region)]
        ids.append(Identity(f"cell {j}", "cell", rows,
                            [image_lie(V, cell.dynamics_float, None, -1.0), e_sq()], None,
                            multipliers_for(gs, order, nv, sv, exclude_constant=True), {"cell": j}))
    gsos = GenericSOS(nv, [eps, V], ids, {}, radix=2 * order + 2)
    res, x, lam = _solve_feasibility(gsos, "eps", solver, settings)
    out = CertificateSolve("lyapunov", order, res.status, lam, gsos, x,
                           None if x is None else gsos.unknown_poly(x, "V"),
                           solver=res.solver, solver_version=res.solver_version)
    if level and out.found:
        if len(prob.X) != prob.nstates:
            raise ModelError(f"{prob.name}: the sublevel-set search needs X to be a box")
        out.level, out.level_builder, out.level_x = _max_level(prob, out.polynomial, order,
                                                               solver, settings)
    out.seconds = _t.perf_counter() - t0
    return out


def _eps_times(eps: Unknown, poly: Poly):
    """-eps * poly as a Term of the scalar unknown eps."""
    from .relaxation.generic import Term

    return Term(eps.name, poly.exps.copy(), np.zeros(len(poly.coefs), dtype=np.int64), -poly.coefs)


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
    res = solve(gsos.program, solver, settings=settings)
    if not res.status.has_iterate:
        return None, gsos, None
    cstar = float(res.x[0])
    # back off and re-solve with a margin so the Gram blocks are strictly inside the cone
    cfix = cstar - 1e-3 * abs(cstar) - 1e-9
    mprog = gsos.program.with_margin(0, cfix)
    mres = solve(mprog, solver, settings=settings)
    if mres.status.has_iterate:
        x, _ = mprog.unmargin(mres.x)
        return cfix, gsos, x
    return cstar, gsos, res.x
