"""The worst-case initial state: where to look, what it costs, and how tight the bound is.

GloptiPoly's ``msol`` reads the maximiser off the moments; sosvv does the same from the
moments of the *initial* measure mu_0 that the SOS solve returns beside the value function
(they are the dual vector of the same solve). When mu_0's order-1 moment matrix
``[[m, y'], [y, Y]]`` has rank one (a flat extension of order 1: ``Y = y y' / m``), mu_0 is a
Dirac at ``y / m`` and that point is the relaxation's worst initial state; otherwise the mean
is only a hint. Candidates from the moments, from the maxima of the value function v(0, .)
on X0 and from random points of X0 are simulated (the file's own piecewise ODE, cell by
cell), and the best one is refined by a local search on the simulated cost.

What is reported is a *simulated* worst cost: a lower bound on the true worst cost (for a
trajectory that stays in X), never a proof. The gap ``certified bound - simulated worst``
is the honest measure of how tight the analysis is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class WorstCase:
    """The simulated worst initial state: x0, its simulated cost (a lower bound on
    the worst cost), the bound it is compared with, and where x0 came from."""
    z0: np.ndarray  # normalised initial state
    x0: np.ndarray  # in the user's units
    cost: float  # simulated phi(x(T)) (a lower bound on the worst cost)
    source: str  # "moment atom (rank-1 moment matrix)", "moment mean", "value function", ...
    rank_one: bool  # the initial measure's order-1 moment matrix is (numerically) rank one
    stays_in_X: bool
    evaluations: int
    bound: float | None = None  # the bound it is compared with (certified if given)
    names: list = field(default_factory=list)
    units: list = field(default_factory=list)

    @property
    def gap(self) -> float | None:
        """bound - simulated cost (None without a bound)."""
        return None if self.bound is None else self.bound - self.cost

    def to_dict(self) -> dict:
        """JSON-able data."""
        return {"x0": dict(zip(self.names, map(float, self.x0))), "units": self.units,
                "simulated_cost": self.cost, "source": self.source, "rank_one": self.rank_one,
                "stays_in_X": self.stays_in_X, "bound": self.bound, "gap": self.gap,
                "evaluations": self.evaluations}

    def to_text(self, unit: str = "") -> str:
        """One line; ``unit`` (the cost's) follows the cost, the bound and the gap."""
        pts = ", ".join(f"{n} = {v:.6g}{(' ' + u) if u else ''}"
                        for n, v, u in zip(self.names, self.x0, self.units))
        cu = f" {unit}" if unit else ""
        s = f"worst initial state ({self.source}): {pts}; simulated cost {self.cost:.6g}{cu}"
        if self.bound is not None:
            s += f"; bound {self.bound:.6g}{cu}, gap {self.gap:.3g}{cu}"
            if self.bound:
                s += f" ({self.gap / abs(self.bound):.2%} of the bound)"
        return s


def _moment_candidate(result):
    """(z, rank_one) from the initial measure's first and second moments, or None."""
    res = result.result
    if res.y is None or not np.all(np.isfinite(res.y)):
        return None
    try:
        rows, vals = result.relaxation.moments(res.y)["initial"]
    except (KeyError, ValueError):
        return None
    rows = np.asarray(rows)
    n = rows.shape[1] - 1
    lookup = {tuple(r): float(v) for r, v in zip(rows, vals)}
    e0 = (0,) * (n + 1)
    m = lookup.get(e0)
    if not m or not np.isfinite(m):
        return None

    def unit(*idx):
        e = [0] * (n + 1)
        for i in idx:
            e[1 + i] += 1
        return tuple(e)

    y = np.array([lookup.get(unit(i), np.nan) for i in range(n)]) / m
    if not np.all(np.isfinite(y)):
        return None
    Y = np.array([[lookup.get(unit(i, j), np.nan) for j in range(n)] for i in range(n)]) / m
    rank_one = bool(np.all(np.isfinite(Y)) and
                    np.max(np.abs(Y - np.outer(y, y))) <= 1e-6 * max(1.0, np.max(np.abs(Y))))
    return y, rank_one


def worst_initial_state(problem, result, *, samples: int = 64, refine: int = 60,
                        seed: int = 0, bound: float | None = None) -> WorstCase | None:
    """The best simulated worst case of ``problem`` near what ``result`` (an
    :class:`~sosvv.bound.OrderResult`) points to; None if no start can be simulated."""
    from scipy.optimize import minimize

    from .simulate import _interval_box, _trajectory, simulation_cells

    prob = problem.normalized if hasattr(problem, "normalized") else problem
    if any(any(c != 0 for c in cell.running_cost.coefs) for cell in prob.cells):
        return None  # the simulation here integrates phi only, not a running cost
    nv = prob.nvars
    X0 = [g.to_float() for g in prob.X0]
    X = [g.to_float() for g in prob.X]
    phi = prob.terminal_cost.to_float()
    cells = simulation_cells(prob)  # a non-polynomial row: its own expression
    lo, hi = _interval_box(X0, nv)

    def in_X0(z):
        p = np.concatenate([[0.0], z])[None, :]
        return all(g(p)[0] >= -1e-12 for g in X0) and all(g(p)[0] >= -1e-12 for g in X)

    evals = [0]

    def cost(z):
        evals[0] += 1
        zf, left, _, ok = _trajectory(np.asarray(z, float), cells, X, 1e-9, "LSODA", 200)
        if left or not ok:
            return None
        return float(phi(np.concatenate([[1.0], zf])[None, :])[0])

    rng = np.random.default_rng(seed)
    cands: list[tuple[np.ndarray, str]] = []
    mom = _moment_candidate(result) if result is not None else None
    rank_one = False
    if mom is not None:
        z, rank_one = mom
        z = np.clip(z, lo, hi)
        cands.append((z, "moment atom (rank-1 moment matrix)" if rank_one else "moment mean"))
    pts = rng.uniform(lo, hi, (max(samples * 8, 64), nv - 1))
    pts = np.array([p for p in pts if in_X0(p)][: samples * 4] or np.zeros((0, nv - 1)))
    if result is not None and result.margin is not None and len(pts):
        v = result.margin.solution.value_function
        vals = v(np.column_stack([np.zeros(len(pts)), pts]))
        for k in np.argsort(-vals)[:4]:
            cands.append((pts[k], "value function maximum on X0"))
    for p in pts[:samples]:
        cands.append((p, "random point of X0"))
    best = None
    for z, src in cands:
        if not in_X0(z):
            continue
        c = cost(z)
        if c is not None and (best is None or c > best[1]):
            best = (np.asarray(z, float), c, src)
    if best is None:
        return None
    z_best, c_best, src = best

    def neg(z):
        if not in_X0(z):
            return -c_best + 1.0 + float(np.sum(np.abs(z - z_best)))  # outside X0: worse
        c = cost(z)
        return 1e300 if c is None else -c

    if refine > 0:
        span = np.maximum(hi - lo, 1e-12)
        simplex = np.vstack([z_best] + [np.clip(z_best + 0.1 * span * e, lo, hi)
                                        for e in np.eye(nv - 1)])
        opt = minimize(neg, z_best, method="Nelder-Mead",
                       options={"maxfev": refine, "initial_simplex": simplex,
                                "xatol": 1e-10, "fatol": 1e-14})
        if in_X0(opt.x) and -opt.fun > c_best:
            z_best, c_best, src = np.asarray(opt.x, float), float(-opt.fun), src + ", refined"
    x0 = prob.to_user(z_best)
    return WorstCase(z0=z_best, x0=x0, cost=c_best, source=src, rank_one=rank_one,
                     stays_in_X=True, evaluations=evals[0], bound=bound,
                     names=list(prob.state_names), units=list(prob.state_units))


__all__ = ["WorstCase", "worst_initial_state"]
