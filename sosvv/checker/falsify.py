"""Level C: falsification by sampling and simulation.  It can only refute.

* Every obligation is evaluated at points sampled in its own set (uniform in
  the set's derived box, kept when every inequality holds; X's box or [-1, 1]
  stands in for a variable the set does not bound).  A point where the
  obligation polynomial p satisfies ``p < -(e + tol)`` (e the residual charge,
  tol a small relative tolerance), confirmed in exact arithmetic, refutes the
  obligation: its certificate cannot be valid.
* Trajectories are simulated (scipy ``solve_ivp``) with the dynamics of the
  cell whose region holds the current point (:class:`_Flow`); what they must
  satisfy is the kind's: its registry entry's ``falsify`` (``simulate`` in
  :mod:`.kind_bound`, :mod:`.kind_barrier`, :mod:`.kind_lyapunov`,
  :mod:`.kind_peak`), handed the analysis, the flow, X and the certified function.
  "For all t >= 0" is simulated over :data:`INFINITE_HORIZON` normalized time units.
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
    return an.entry.falsify(cert, an, n_traj, rng, fb, flow, Xg, f)


_NO_X0_SAMPLE = {"trajectories": 0, "note": "no sample point found in X0"}


def _worst_charge(an, kind: str) -> float:
    """Largest residual charge over the obligations of one kind (0 if none)."""
    worst = 0.0
    for i, (d, _o) in enumerate(an.pairs):
        res = an.residuals.get(i)
        if d.kind == kind and res is not None and res.charge is not None:
            worst = max(worst, P.to_float(res.charge))
    return worst
