"""The ODE simulator of (piecewise) polynomial and non-polynomial problems: falsification only,
never a proof.

Trajectories of the normalised model (tau in [0, 1], z in [-1, 1]^n) are
integrated cell by cell with scipy's ``solve_ivp``: each piece runs in one
cell's field until it leaves the cell's region (an event), then continues in
the cell whose own field keeps it inside (:func:`_choose_cell`), so a
discontinuity of the field is crossed exactly; a sliding mode (both sides
pushing towards the boundary) is reported as undecided. A non-polynomial row is
integrated as its own expression (sin, cos, exp, tanh, division), not as its
polynomial model (:func:`simulation_cells`).  Used by
:mod:`sosvv.verdict`, :mod:`sosvv.worst` and :mod:`sosvv.plots`.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .model import NormalizedProblem


def _interval_box(polys, nv):
    """Bounding box of {g >= 0} from one-variable quadratics -c (z - a)(z - b), c > 0, else [-1, 1]."""
    lo, hi = -np.ones(nv - 1), np.ones(nv - 1)
    for g in polys:
        used = np.nonzero(g.exps.sum(axis=0))[0]
        if len(used) != 1 or used[0] == 0 or g.degree != 2:
            continue
        i = used[0]
        c = {int(e[i]): float(v) for e, v in zip(g.exps, g.coefs)}
        a2, a1, a0 = c.get(2, 0.0), c.get(1, 0.0), c.get(0, 0.0)
        disc = a1 * a1 - 4 * a2 * a0
        if a2 < 0 and disc >= 0:
            r1, r2 = sorted(((-a1 - np.sqrt(disc)) / (2 * a2), (-a1 + np.sqrt(disc)) / (2 * a2)))
            lo[i - 1], hi[i - 1] = max(lo[i - 1], r1), min(hi[i - 1], r2)
    return lo, hi


class _ExpressionRow:
    """A non-polynomial row ``F_i(tau, z)`` of a cell (the certificate-grammar text of
    :attr:`sosvv.model.NormalizedCell.expressions`), evaluated in floating point like a
    :class:`~sosvv.poly.Poly`: called on an (N, nvars) array of points (tau, z)."""

    def __init__(self, text: str, variables: list[str]):
        import sympy as sp

        from .nonpoly import FUNCTIONS

        syms = sp.symbols(variables)
        names = {str(v): v for v in syms}
        expr = sp.sympify(text.replace("^", "**"), locals={**FUNCTIONS, **names})
        self.text = text
        self._f = sp.lambdify(syms, expr, "numpy")

    def __call__(self, pts):
        pts = np.atleast_2d(np.asarray(pts, float))
        out = self._f(*pts.T)
        return np.broadcast_to(np.asarray(out, float), (pts.shape[0],)).copy()


def simulation_cells(prob: NormalizedProblem, system: bool = True) -> list:
    """Per cell: (its region's non-constant inequalities, its field rows), as float callables
    on (N, nvars) arrays. ``system=True`` (default): a non-polynomial row is its expression
    ``F_i`` itself (the system the robust certificates are about); ``False``, or a problem
    without expressions (:meth:`sosvv.model.Problem.nominal`): the polynomial model rows."""
    out = []
    for c in prob.cells:
        region = [g for g in (r.to_float() for r in c.region) if g.exps.any()]
        rows = list(c.dynamics_float)
        if system and c.expressions:
            rows = [p if e is None else _ExpressionRow(e, prob.variables)
                    for p, e in zip(rows, c.expressions)]
        out.append((region, rows))
    return out


def _at(tau, z):
    return np.concatenate([[tau], z])[None, :]


def _choose_cell(tau, z, cells, h=1e-7):
    """The cell the trajectory continues in from (tau, z): among the cells whose
    region holds there, the first one whose own field keeps it inside for a
    short Euler step (so a boundary point goes to the cell it is entering).
    None: outside every cell; -1: no such cell (a sliding mode)."""
    p = _at(tau, z)
    holding = [k for k, (reg, _) in enumerate(cells) if all(g(p)[0] >= -1e-10 for g in reg)]
    if not holding:
        return None
    for k in holding:
        reg, dyn = cells[k]
        f = np.array([fi(p)[0] for fi in dyn])
        q = _at(tau + h, z + h * f)
        if all(g(q)[0] >= -1e-12 for g in reg):
            return k
    return -1  # every field leads out of its own cell: sliding along the boundary


def _trajectory(z0, cells, X, rtol, method, max_switches, path=None, npts=80):
    """Integrate one trajectory cell by cell: each segment uses one cell's
    (smooth) field and stops at an event where that cell's region ends, so the
    integrator never steps across a discontinuity of a piecewise field.
    Returns (final state, left X, end time, decided). With a list ``path``, the
    trajectory's (tau, z) samples (``npts`` per segment) are appended to it."""

    def leave(tau, z):
        return min(g(_at(tau, z))[0] for g in X) + 1e-9

    leave.terminal, leave.direction = True, -1
    tau, z = 0.0, np.asarray(z0, float)
    for _ in range(max_switches + 1):
        k = _choose_cell(tau, z, cells)
        if k is None or k < 0:  # in no cell (a gap, or rounding at its edge), or sliding:
            return z, False, tau, False  # the simulation cannot follow it faithfully
        reg, dyn = cells[k]

        def rhs(t, y, dyn=dyn):
            p = _at(t, y)
            return np.array([f(p)[0] for f in dyn])

        events = [leave]
        for g in reg:
            def ev(t, y, g=g):  # fires just past the boundary, so a segment starts inside
                return g(_at(t, y))[0] + 1e-12

            ev.terminal, ev.direction = True, -1
            events.append(ev)
        dense = {} if path is None else {"t_eval": np.linspace(tau, 1.0, npts)}
        try:
            sol = solve_ivp(rhs, (tau, 1.0), z, events=events, rtol=rtol, atol=1e-10,
                            method=method, **dense)
        except ValueError:  # event location failed at a boundary point (sliding)
            return z, False, tau, False
        if path is not None:
            path.extend(zip(sol.t.tolist(), sol.y.T))
        z, tau = sol.y[:, -1], float(sol.t[-1])
        if sol.status == -1:  # integration failure
            return z, False, tau, False
        if sol.status == 0:
            return z, False, 1.0, True
        if len(sol.t_events[0]):
            return sol.y_events[0][0], True, float(sol.t_events[0][0]), True
        # a region event: switch cells at the event point
        hit = next(i for i in range(1, len(events)) if len(sol.t_events[i]))
        z, tau = sol.y_events[hit][0], float(sol.t_events[hit][0])
    return z, False, tau, False  # sliding along a boundary: too many switches


def simulate(prob: NormalizedProblem, n: int = 200, seed: int = 0, grid: int | None = None,
             rtol: float = 1e-8, method: str = "LSODA", max_switches: int = 200,
             return_undecided: bool = False, system: bool = True):
    """Simulate the normalised problem from samples of X0; return (x0, final z, left-X flags, exit times).

    ``system=True`` (default) integrates a non-polynomial cell's own expressions (the
    system); ``False`` its polynomial model rows (:func:`simulation_cells`).

    Samples are drawn uniformly in X0's bounding box (interval constraints) and
    kept when they satisfy every X0 inequality. LSODA switches to a stiff method
    when needed (the adaptive-weight row of the F-16 MRAC loop is very stiff).

    A piecewise field is integrated cell by cell, with an event where the
    current cell's region ends (the integrator never steps across the
    discontinuity); a trajectory that leaves X is stopped by an event at the
    first exit. A trajectory that switches cells more than ``max_switches``
    times (sliding along a boundary) or whose integration fails is
    *undecided*: counted neither as leaving nor as staying
    (``return_undecided=True`` adds that mask to the result).
    """
    rng = np.random.default_rng(seed)
    nv = prob.nvars
    X0 = [g.to_float() for g in prob.X0]
    X = [g.to_float() for g in prob.X]
    lo, hi = _interval_box(X0, nv)
    pts = []
    tries = 0
    while len(pts) < n and tries < 200 * n:
        z = rng.uniform(lo, hi, (max(64, n), nv - 1))
        full = np.column_stack([np.zeros(len(z)), z])
        ok = np.all([g(full) >= 0 for g in X0], axis=0) if X0 else np.ones(len(z), bool)
        pts.extend(z[ok].tolist())
        tries += len(z)
    pts = np.array(pts[:n]) if pts else np.zeros((0, nv - 1))
    cells = simulation_cells(prob, system)
    finals, left, info, undecided = [], [], [], []
    for z0 in pts:
        zf, exited, t_end, ok = _trajectory(z0, cells, X, rtol, method, max_switches)
        finals.append(zf)
        left.append(exited)
        info.append(t_end)
        undecided.append(not ok)
    if return_undecided:
        return (pts, np.array(finals), np.array(left, bool), np.array(info),
                np.array(undecided, bool))
    return pts, np.array(finals), np.array(left, bool), np.array(info)
