"""Level C: falsification by sampling and simulation.  It can only refute.

* Every obligation is evaluated at points sampled in its own set (uniform in
  the set's derived box, kept when every inequality holds; X's box or [-1, 1]
  stands in for a variable the set does not bound).  A point where the
  obligation polynomial p satisfies ``p < -(e + tol)`` (e the residual charge,
  tol a small relative tolerance), confirmed in exact arithmetic, refutes the
  obligation: its certificate cannot be valid.
* Trajectories from points of X0 are simulated (scipy ``solve_ivp``) with the
  dynamics of the cell whose region holds the current point.  A trajectory that
  stays in X and ends with ``phi(z(1)) + int h > claim.bound + tol`` refutes
  the claim; ``v(tau, z) + int_0^tau h`` increasing by more than the tolerance
  refutes the cell obligations.  Reported: the share of trajectories that leave
  X (the claim's assumption), and the tightness = worst simulated cost / bound.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction

import numpy as np

from . import poly as P
from .box import derive_box
from .report import INCONCLUSIVE, PROVED, REFUTED, LevelReport, ObligationResult

NOT_REFUTED = "not refuted"
REL_TOL = 1e-7


class _FastPoly:
    """A polynomial compiled for vectorised float evaluation."""

    def __init__(self, p: P.Poly, nvars: int):
        items = list(p.items())
        self.E = np.array([e for e, _ in items], dtype=float).reshape(len(items), nvars)
        self.c = np.array([P.to_float(c) for _, c in items], dtype=float)
        self.abs_c = np.abs(self.c)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """X: (m, nvars) -> (m,)"""
        if not len(self.c):
            return np.zeros(len(X))
        with np.errstate(all="ignore"):
            mon = np.prod(X[:, None, :] ** self.E[None, :, :], axis=2)
        return mon @ self.c

    def scale(self, X: np.ndarray) -> np.ndarray:
        """sum |c| |monomial|: the magnitude the float evaluation error scales with."""
        if not len(self.c):
            return np.zeros(len(X))
        with np.errstate(all="ignore"):
            mon = np.prod(np.abs(X)[:, None, :] ** self.E[None, :, :], axis=2)
        return mon @ self.abs_c


def _sample_set(polys, nvars, fallback_box, n, rng, fixed=None):
    box = derive_box(polys, nvars)
    lo = np.empty(nvars)
    hi = np.empty(nvars)
    for i in range(nvars):
        b = box[i] if box[i] is not None else fallback_box[i]
        lo[i], hi[i] = P.to_float(b[0]), P.to_float(b[1])
    if fixed:
        for i, val in fixed.items():
            lo[i] = hi[i] = val
    gs = [_FastPoly(g, nvars) for g in polys]
    pts = []
    have = 0
    for _ in range(50):
        cand = lo + (hi - lo) * rng.random((max(4 * n, 64), nvars))
        if len(pts) == 0:  # box corners first: extreme points matter most
            k = min(nvars, 8)
            corners = np.array(
                [
                    [lo[i] if (m >> i) & 1 == 0 else hi[i] for i in range(k)] + list(lo[k:])
                    for m in range(2**k)
                ]
            )
            cand = np.vstack([corners, cand])
        ok = np.ones(len(cand), dtype=bool)
        for g in gs:
            ok &= g(cand) >= 0
        pts.append(cand[ok])
        have += int(ok.sum())
        if have >= n:
            break
    allp = np.vstack(pts) if pts else np.zeros((0, nvars))
    return allp[:n]


def _fallback_box(prob):
    nvars = prob.nvars
    bx = derive_box(prob.X, nvars)
    out = [(Fraction(0), Fraction(1))]
    for i in range(1, nvars):
        out.append(bx[i] if bx[i] is not None else (Fraction(-1), Fraction(1)))
    return out


def run_level_c(an, samples: int = 200, seed: int = 0) -> LevelReport:
    t0 = time.perf_counter()
    cert = an.cert
    prob = cert.problem
    nvars = prob.nvars
    rng = np.random.default_rng(seed)
    fb = _fallback_box(prob)
    results = []
    for i, (d, o) in enumerate(an.pairs):
        t1 = time.perf_counter()
        res = an.residuals.get(i)
        e = P.to_float(res.charge) if res is not None and res.charge is not None else 0.0
        fixed = {0: 0.0} if d.kind == "initial" else {0: 1.0} if d.kind == "terminal" else None
        pts = _sample_set(d.set_polys, nvars, fb, samples, rng, fixed)
        r = ObligationResult(
            name=o.name if o else d.label,
            kind=d.kind,
            cell=d.cell,
            status=NOT_REFUTED,
            reason=f"{len(pts)} sample points",
        )
        if len(pts):
            fp = _FastPoly(d.target, nvars)
            vals = fp(pts)
            tol = e + REL_TOL * (1.0 + fp.scale(pts))
            bad = np.nonzero(vals < -tol)[0]
            for b in bad[:5]:
                x = [Fraction(float(v)) for v in pts[b]]
                exact = P.evaluate_exact(d.target, x)
                if math.isfinite(e) and exact < -Fraction(e):
                    r.status = REFUTED
                    r.counterexample = [float(v) for v in pts[b]]
                    r.reason = (
                        f"obligation polynomial = {P.to_float(exact):.6g} < "
                        f"-{e:.3g} at a point of its set"
                    )
                    break
        r.seconds = time.perf_counter() - t1
        results.append(r)
    try:
        details = _simulate(cert, an, samples, rng, fb)
    except Exception as e:  # noqa: BLE001 - numerical trouble in simulation refutes nothing
        details = {"simulation": f"failed: {type(e).__name__}: {e}"}
    traj_refuted = details.pop("_refuted", None)
    status = REFUTED if any(r.status == REFUTED for r in results) or traj_refuted else NOT_REFUTED
    if traj_refuted:
        details["refutation"] = traj_refuted
    return LevelReport(
        level="C",
        status=status,
        obligations=results,
        seconds=time.perf_counter() - t0,
        details=details,
    )


def _simulate(cert, an, samples, rng, fb) -> dict:
    from scipy.integrate import solve_ivp

    prob = cert.problem
    nvars = prob.nvars
    ns = nvars - 1
    n_traj = max(5, samples // 10)
    starts = _sample_set(prob.X0, nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return {"trajectories": 0, "note": "no sample point found in X0"}
    regions = [[_FastPoly(g, nvars) for g in c.region] for c in prob.cells]
    dyn = [[_FastPoly(f, nvars) for f in c.dynamics] for c in prob.cells]
    cost = [_FastPoly(c.running_cost, nvars) for c in prob.cells]
    Xg = [_FastPoly(g, nvars) for g in prob.X]
    phi = _FastPoly(prob.terminal_cost, nvars)
    v = _FastPoly(cert.value_function, nvars)

    def cell_at(x):
        best, best_val = 0, -np.inf
        for j, gs in enumerate(regions):
            m = min((float(g(x)[0]) for g in gs), default=0.0)
            if m >= 0:
                return j
            if m > best_val:
                best, best_val = j, m
        return best

    def rhs(tau, y):
        x = np.concatenate([[tau], y[:ns]])[None, :]
        j = cell_at(x)
        out = [float(f(x)[0]) for f in dyn[j]]
        out.append(float(cost[j](x)[0]))
        return out

    bound = P.to_float(prob.bound)
    tol = REL_TOL * (1.0 + abs(bound)) + 1e-9
    left, worst, refuted, failed = 0, -np.inf, None, 0
    grid = np.linspace(0.0, 1.0, 101)
    for z0 in starts:
        sol = solve_ivp(
            rhs,
            (0.0, 1.0),
            list(z0[1:]) + [0.0],
            t_eval=grid,
            rtol=1e-10,
            atol=1e-12,
            method="RK45",
        )
        if not sol.success or sol.y.shape[1] != len(grid):
            failed += 1
            continue
        pts = np.column_stack([grid, sol.y[:ns].T])
        inside = all(np.all(g(pts) >= -1e-9) for g in Xg)
        if not inside:
            left += 1
            continue
        J = sol.y[ns]
        total = float(phi(pts[-1:])[0]) + float(J[-1])
        worst = max(worst, total)
        if total > bound + tol and refuted is None:
            refuted = (
                f"trajectory from z0 = {list(map(float, z0[1:]))} stays in X and has "
                f"cost {total:.10g} > bound {bound:.10g}"
            )
        mono = v(pts) + J
        rise = np.max(np.diff(mono), initial=0.0)
        if rise > tol * (1 + float(np.max(np.abs(mono)))) + _cell_slack(an) and refuted is None:
            refuted = (
                f"v + int h increases by {rise:.3g} along the trajectory from z0 = "
                f"{list(map(float, z0[1:]))}"
            )
    stayed = len(starts) - left - failed
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "integration_failures": failed,
        "worst_simulated_cost": None if stayed == 0 else float(worst),
        "tightness": None if stayed == 0 or bound <= 0 else float(worst) / bound,
    }
    if refuted:
        details["_refuted"] = refuted
    return details


def _cell_slack(an) -> float:
    """Largest cell residual charge: v may rise by at most this over [0, 1]."""
    worst = 0.0
    for i, (d, _o) in enumerate(an.pairs):
        res = an.residuals.get(i)
        if d.kind == "cell" and res is not None and res.charge is not None:
            worst = max(worst, P.to_float(res.charge))
    return worst


# statuses used by verify_certificate: C never proves
__all__ = ["INCONCLUSIVE", "NOT_REFUTED", "PROVED", "run_level_c"]
