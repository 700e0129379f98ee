"""Level C: falsification by sampling and simulation.  It can only refute.

* Every obligation is evaluated at points sampled in its own set (uniform in
  the set's derived box, kept when every inequality holds; X's box or [-1, 1]
  stands in for a variable the set does not bound).  A point where the
  obligation polynomial p satisfies ``p < -(e + tol)`` (e the residual charge,
  tol a small relative tolerance), confirmed in exact arithmetic, refutes the
  obligation: its certificate cannot be valid.
* Trajectories from points of X0 are simulated (scipy ``solve_ivp``) with the
  dynamics of the cell whose region holds the current point.  A trajectory that
  stays in X, ends in XT (when the problem has a terminal set: the claim is
  about those trajectories only) and ends with ``phi(z(1)) + int h >
  claim.bound + tol`` refutes the claim; ``v(tau, z) + int_0^tau h`` increasing
  by more than the tolerance refutes the cell obligations (they hold on X,
  whatever the end point).  Reported: the share of trajectories that leave X
  (the claim's assumption), the share that stay in X but end outside XT, and
  the tightness = worst simulated cost (among those the claim is about) / bound.
* barrier_safety: trajectories from X0 must not leave X (stay_in_X) or, while in
  X, enter XU (avoid_XU), and B must stay below its certified ceiling;
  lyapunov: trajectories from the certified sublevel set must keep V
  non-increasing and stay in X.  "For all t >= 0" is simulated over 10
  normalized time units.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction

import numpy as np


from . import poly as P
from .box import derive_box
from .obligations import QUADRATIC_CHARGE
from .report import REFUTED, LevelReport, ObligationResult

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


class _PiecewisePoly:
    """A split certificate's value function: v_p on the first piece whose closed box
    holds the point (at a time break, the piece before it: V may drop there, never rise)."""

    def __init__(self, pieces, nvars: int):
        self.parts = [(np.array([[float(lo), float(hi)] for lo, hi in p.box]),
                       _FastPoly(p.value_function, nvars)) for p in pieces]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        out = np.full(len(X), np.nan)
        for box, f in self.parts:
            todo = np.isnan(out) & np.all((X >= box[:, 0]) & (X <= box[:, 1]), axis=1)
            if todo.any():
                out[todo] = f(X[todo])
        return out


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


def _tolerance(d, res, pts) -> np.ndarray:
    """The residual allowance at each point: e (box charge) or R |z|^2 (quadratic)."""
    if res is None or res.charge is None:
        return np.zeros(len(pts))
    e = P.to_float(res.charge)
    if d.charge == QUADRATIC_CHARGE:
        return e * np.sum(pts[:, 1:] ** 2, axis=1)
    return np.full(len(pts), e)


def run_level_c(an, samples: int = 200, seed: int = 0) -> LevelReport:
    """Level C (falsification): sample every obligation's set and simulate
    trajectories; it can only refute, never prove."""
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
        pts = _sample_set(d.set_polys, nvars, fb, samples, rng, dict(d.fixed) or None)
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
            allow = _tolerance(d, res, pts)
            bad = np.nonzero(vals < -(allow + REL_TOL * (1.0 + fp.scale(pts))))[0]
            for b in bad[:5]:
                x = [Fraction(float(v)) for v in pts[b]]
                exact = P.evaluate_exact(d.target, x)
                if math.isfinite(allow[b]) and exact < -Fraction(float(allow[b])):
                    r.status = REFUTED
                    r.counterexample = [float(v) for v in pts[b]]
                    r.reason = (
                        f"obligation polynomial = {P.to_float(exact):.6g} < "
                        f"-{allow[b]:.3g} at a point of its set"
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


class _Flow:
    """The piecewise vector field: the first cell whose region holds the point
    (the closest one when none does), with its running cost as an extra state."""

    def __init__(self, prob):
        n = prob.nvars
        self.ns = n - 1
        self.regions = [[_FastPoly(g, n) for g in c.region] for c in prob.cells]
        self.dyn = [[_FastPoly(f, n) for f in c.dynamics] for c in prob.cells]
        self.cost = [_FastPoly(c.running_cost, n) for c in prob.cells]

    def cell_at(self, x) -> int:
        best, best_val = 0, -np.inf
        for j, gs in enumerate(self.regions):
            m = min((float(g(x)[0]) for g in gs), default=0.0)
            if m >= 0:
                return j
            if m > best_val:
                best, best_val = j, m
        return best

    def __call__(self, tau, y):
        x = np.concatenate([[tau], y[: self.ns]])[None, :]
        j = self.cell_at(x)
        out = [float(f(x)[0]) for f in self.dyn[j]]
        out.append(float(self.cost[j](x)[0]))
        return out

    def run(self, z0, t_end: float, npts: int = 101):
        """Integrate from z0 over [0, t_end]; stop early (terminal event) when the
        state runs far outside the normalized box.  Returns the sampled path
        (rows (tau, z)) and the running-cost integral, or None on failure."""
        from scipy.integrate import solve_ivp

        ns = self.ns

        def escape(tau, y):
            return ESCAPE_RADIUS - float(np.max(np.abs(y[:ns])))

        escape.terminal = True
        sol = solve_ivp(self, (0.0, t_end), list(z0) + [0.0], dense_output=True,
                        events=escape, rtol=1e-10, atol=1e-12, method="RK45")  # fmt: skip
        if sol.status == -1 or sol.sol is None:
            return None
        grid = np.linspace(0.0, float(sol.t[-1]), npts)
        y = sol.sol(grid)
        return np.column_stack([grid, y[:ns].T]), y[ns]


ESCAPE_RADIUS = 10.0  # normalized units: far outside X = [-1, 1]^n


def _inside(polys, pts, tol=1e-9) -> np.ndarray:
    ok = np.ones(len(pts), dtype=bool)
    for g in polys:
        ok &= g(pts) >= -tol
    return ok


INFINITE_HORIZON = 10.0  # normalized time units simulated for "for all t >= 0" claims


def _simulate(cert, an, samples, rng, fb) -> dict:
    prob = cert.problem
    nvars = prob.nvars
    n_traj = max(5, samples // 10)
    flow = _Flow(prob)
    Xg = [_FastPoly(g, nvars) for g in prob.X]
    f = _PiecewisePoly(cert.pieces, nvars) if cert.pieces else _FastPoly(cert.value_function, nvars)
    from .kinds import KINDS  # the registry imports this module

    return KINDS[prob.kind].falsify(cert, an, n_traj, rng, fb, flow, Xg, f)


_NO_X0_SAMPLE = {"trajectories": 0, "note": "no sample point found in X0"}


def simulate_bound(cert, an, n_traj, rng, fb, flow, Xg, f) -> dict:
    """Trajectories from X0 that stay in X (and end in XT): their cost
    ``phi(z(1)) + int h`` must not exceed the bound, and ``v + int h`` (``f``) must not
    increase along them beyond the cells' residual charge."""
    prob = cert.problem
    nvars = prob.nvars
    starts = _sample_set(prob.X0, nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return dict(_NO_X0_SAMPLE)
    phi = _FastPoly(prob.terminal_cost, nvars)
    XTg = [_FastPoly(g, nvars) for g in prob.XT] if prob.XT else None
    bound = P.to_float(prob.bound)
    tol = REL_TOL * (1.0 + abs(bound)) + 1e-9
    left, worst, refuted, failed, outside_XT = 0, -np.inf, None, 0, 0
    for z0 in starts:
        run = flow.run(z0[1:], 1.0)
        if run is None:
            failed += 1
            continue
        pts, J = run
        if not _inside(Xg, pts).all():
            left += 1
            continue
        total = float(phi(pts[-1:])[0]) + float(J[-1])
        # with a terminal set the claim is about trajectories that end in XT
        # (tested strictly: a float end point on XT's boundary is no counterexample)
        in_XT = XTg is None or bool(_inside(XTg, pts[-1:], tol=-1e-9)[0])
        if not in_XT:
            outside_XT += 1
        else:
            worst = max(worst, total)
        if in_XT and total > bound + tol and refuted is None:
            refuted = (
                f"trajectory from z0 = {list(map(float, z0[1:]))} stays in X"
                f"{', ends in XT' if XTg is not None else ''} and has "
                f"cost {total:.10g} > bound {bound:.10g}"
            )
        mono = f(pts) + J
        rise = np.max(np.diff(mono), initial=0.0)
        if (
            rise > tol * (1 + float(np.max(np.abs(mono)))) + _worst_charge(an, "cell")
            and refuted is None
        ):
            refuted = (
                f"v + int h increases by {rise:.3g} along the trajectory from z0 = "
                f"{list(map(float, z0[1:]))}"
            )
    stayed = len(starts) - left - failed - outside_XT
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        **({"ended_outside_XT_share": round(outside_XT / len(starts), 6)} if XTg else {}),
        "integration_failures": failed,
        "worst_simulated_cost": None if stayed == 0 else float(worst),
        "tightness": None if stayed == 0 or bound <= 0 else float(worst) / bound,
    }
    if refuted:
        details["_refuted"] = refuted
    return details


def simulate_barrier(cert, an, n_traj, rng, fb, flow, Xg, B) -> dict:
    """Trajectories from X0: stay_in_X - they must not leave X; avoid_XU - while in X
    they must not enter XU; in both forms B must stay below its certified ceiling
    ``max e_initial + max e_cell`` (``/ kappa`` for an infinite horizon)."""
    prob = cert.problem
    nvars = prob.nvars
    starts = _sample_set(prob.X0, nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return dict(_NO_X0_SAMPLE)
    t_end = 1.0 if prob.horizon_kind == "finite" else INFINITE_HORIZON
    XU = [_FastPoly(g, nvars) for g in (prob.XU or ())]
    kappa = P.to_float(cert.params["decay"])
    drift = _worst_charge(an, "cell")
    if prob.horizon_kind == "infinite" and kappa > 0:
        drift /= kappa
    ceiling = _worst_charge(an, "initial") + drift
    left, entered, failed, refuted, worst_B = 0, 0, 0, None, -np.inf
    for z0 in starts:
        run = flow.run(z0[1:], t_end)
        if run is None:
            failed += 1
            continue
        pts, _ = run
        tau = pts[:, :1].copy()
        if prob.horizon_kind == "infinite":
            pts = pts.copy()
            pts[:, 0] = 0.0  # time-invariant certificate
        inside = _inside(Xg, pts)
        first_out = len(pts) if inside.all() else int(np.argmin(inside))
        if first_out < len(pts):
            left += 1
            if prob.form == "stay_in_X" and refuted is None:
                refuted = (f"trajectory from z0 = {list(map(float, z0[1:]))} leaves X at "
                           f"tau = {float(tau[first_out, 0]):.4g}")  # fmt: skip
        seg = pts[:first_out]
        if XU and len(seg):
            hit = _inside(XU, seg, tol=-1e-9)
            if hit.any():
                entered += 1
                if refuted is None:
                    refuted = (f"trajectory from z0 = {list(map(float, z0[1:]))} enters XU "
                               "while in X")  # fmt: skip
        if len(seg):
            bmax = float(np.max(B(seg)))
            worst_B = max(worst_B, bmax)
            if bmax > ceiling + 1e-7 * (1 + abs(bmax)) and refuted is None:
                refuted = (f"B reaches {bmax:.6g} > {ceiling:.3g} along the trajectory from "
                           f"z0 = {list(map(float, z0[1:]))}")  # fmt: skip
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "entered_XU_share": round(entered / len(starts), 6),
        "integration_failures": failed,
        "worst_B_along_trajectories": None if worst_B == -np.inf else worst_B,
    }
    if refuted:
        details["_refuted"] = refuted
    return details


def simulate_lyapunov(cert, an, n_traj, rng, fb, flow, Xg, V) -> dict:
    """Trajectories from the certified sublevel set ``{V < level - max e_face}`` within
    X: V must not increase and z must stay in X."""
    prob = cert.problem
    nvars = prob.nvars
    level = P.to_float(cert.params["level"]) - _worst_charge(an, "face")
    cand = _sample_set(prob.X, nvars, fb, 20 * n_traj, rng, {0: 0.0})
    starts = cand[V(cand) < level][:n_traj] if len(cand) else cand
    if not len(starts):
        return {"trajectories": 0, "note": "no sample point found in the sublevel set"}
    left, failed, refuted, final = 0, 0, None, 0.0
    for z0 in starts:
        run = flow.run(z0[1:], INFINITE_HORIZON)
        if run is None:
            failed += 1
            continue
        pts, _ = run
        pts = pts.copy()
        pts[:, 0] = 0.0
        if not _inside(Xg, pts).all():
            left += 1
            if refuted is None:
                refuted = f"trajectory from z0 = {list(map(float, z0[1:]))} leaves X"
        vals = V(pts)
        rise = float(np.max(np.diff(vals), initial=0.0))
        if rise > REL_TOL * (1 + float(np.max(np.abs(vals)))) and refuted is None:
            refuted = (f"V increases by {rise:.3g} along the trajectory from "
                       f"z0 = {list(map(float, z0[1:]))}")  # fmt: skip
        final = max(final, float(np.linalg.norm(pts[-1, 1:])))
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "integration_failures": failed,
        "largest_final_norm": final,
    }
    if refuted:
        details["_refuted"] = refuted
    return details


def _worst_charge(an, kind: str) -> float:
    """Largest residual charge over the obligations of one kind (0 if none)."""
    worst = 0.0
    for i, (d, _o) in enumerate(an.pairs):
        res = an.residuals.get(i)
        if d.kind == kind and res is not None and res.charge is not None:
            worst = max(worst, P.to_float(res.charge))
    return worst
