"""Figures of what sosvv computed: bounds against order, the value function's
level sets, barrier zero sets, Lyapunov sublevel sets, simulated trajectories.

Every function takes the objects the API already returns
(:class:`~sosvv.bound.OrderResult`, :class:`~sosvv.safety.CertificateSolve`,
:class:`~sosvv.worst.WorstCase`) and the problem, draws in the user's units
and returns a :class:`Plot` (the matplotlib ``Figure`` and the drawn curves in
user units); with ``path`` the figure is also written as a PNG.

Titles say which parts are *proved* (only when the caller passes the
independent checker's word, e.g. ``verdict="proved"``) and which are
*simulated* or the solver's numbers. Nothing here decides a proof.

Dimensions: one state is drawn as a curve over x (trajectories as x(t)); two
states as the plane; more than two as the 2-D slice through the two states with
the largest X0 extent (user units), the others fixed at the midpoint of X0's
bounding box, stated in the axis title (trajectories are projected onto it).

matplotlib is imported only inside these functions (``pip install matplotlib``,
or the ``[all]`` extra); without it they raise :class:`PlotDependencyError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SosvvError

FIGSIZE = (6.4, 4.8)
DPI = 100


class PlotDependencyError(SosvvError, ImportError):
    """matplotlib is not installed."""


@dataclass(repr=False)
class Plot:
    """A drawn figure, the PNG it was written to, and its curves (user units)."""
    figure: object  # matplotlib.figure.Figure
    path: object = None  # the PNG written, if any
    curves: dict = field(default_factory=dict)  # label -> list of (N, 2) arrays, user units
    slice: dict = field(default_factory=dict)  # axes and fixed states of a 2-D slice

    def __repr__(self) -> str:
        return f"Plot(path={self.path!r}, curves={sorted(self.curves)})"

    def _repr_png_(self):  # shown as the figure in a notebook
        import io

        buf = io.BytesIO()
        self.figure.savefig(buf, format="png", dpi=DPI)
        return buf.getvalue()


def _figure():
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise PlotDependencyError("plots need matplotlib: pip install matplotlib "
                                  "(or pip install 'sosvv[all]')") from None
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    return fig, fig.add_subplot(1, 1, 1)


def _finish(fig, path) -> object:
    if path is None:
        return None
    from pathlib import Path

    from .atomic import write_bytes_atomic
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return write_bytes_atomic(Path(path), buf.getvalue())


def _norm(problem):
    return problem.normalized if hasattr(problem, "normalized") else problem


def _label(prob, i) -> str:
    u = prob.state_units[i] if i < len(prob.state_units) else ""
    return prob.state_names[i] + (f" [{u}]" if u else "")


def _tunit(prob) -> str:
    return f"t [{prob.time_unit}]" if getattr(prob, "time_unit", "") else "t"


# ------------------------------------------------------------------ geometry
class _Slice:
    """A 1-D or 2-D view of the normalised state space: axes ``dims``, the other
    states fixed at ``mid`` (X0's bounding-box midpoint, normalised)."""

    def __init__(self, prob, grid: int = 201):
        from .simulate import _interval_box

        self.prob = prob
        n = prob.nstates
        self.lo0, self.hi0 = _interval_box([g.to_float() for g in prob.X0], prob.nvars)
        self.mid = (self.lo0 + self.hi0) / 2
        scales = np.array([abs(float(s)) for s in prob.scales])
        extent = (self.hi0 - self.lo0) * scales
        if n <= 2:
            self.dims = list(range(n))
        else:
            self.dims = sorted(np.argsort(-extent, kind="stable")[:2].tolist())
        self.grid = grid
        self.offsets = np.array([float(c) for c in prob.offsets])
        self.scales = np.array([float(s) for s in prob.scales])

    @property
    def fixed(self) -> dict:
        return {self.prob.state_names[i]: float(self.prob.to_user(self.mid)[i])
                for i in range(self.prob.nstates) if i not in self.dims}

    def note(self) -> str:
        if not self.fixed:
            return ""
        return "slice: " + ", ".join(f"{k} = {v:.3g}" for k, v in self.fixed.items())

    def points(self, tau: float = 0.0):
        """Grid of full (tau, z) points over X's box [-1, 1] in the slice axes;
        returns (user-unit axis arrays, (tau, z) rows)."""
        axes = [np.linspace(-1, 1, self.grid) for _ in self.dims]
        mesh = np.meshgrid(*axes, indexing="xy")
        m = mesh[0].size
        z = np.tile(self.mid, (m, 1))
        for d, M in zip(self.dims, mesh):
            z[:, d] = M.ravel()
        full = np.column_stack([np.full(m, tau), z])
        user = [self.offsets[d] + self.scales[d] * a for d, a in zip(self.dims, axes)]
        return user, full, mesh[0].shape

    def user_xy(self, z):
        z = np.atleast_2d(z)
        return np.column_stack([self.offsets[d] + self.scales[d] * z[:, d] for d in self.dims])


def _set_value(polys, full):
    """min_k g_k at the points (>= 0 inside the set), +1 if there are none."""
    if not polys:
        return np.ones(len(full))
    return np.min([np.asarray(g(full), float) for g in polys], axis=0)


def _contour(ax, sl, values, shape, level, user, **kw):
    """Draw {values = level} (2-D) and return its paths in user units."""
    V = values.reshape(shape)
    if not (np.nanmin(V) < level < np.nanmax(V)):
        return []
    cs = ax.contour(user[0], user[1], V, levels=[level], **kw)
    out = []
    for seg_list in cs.allsegs:
        out.extend(np.asarray(s) for s in seg_list if len(s) > 1)
    return out


def _draw_sets(ax, sl, sets, tau=0.0):
    """Boundaries of named sets of normalised polynomials (label -> (polys, style))."""
    user, full, shape = sl.points(tau)
    curves = {}
    for label, (polys, style) in sets.items():
        vals = _set_value(polys, full)
        if len(sl.dims) == 1:
            inside = vals >= 0
            if inside.any():
                ax.axvspan(user[0][inside].min(), user[0][inside].max(), alpha=0.15,
                           color=style.get("colors", "grey"), label=label)
                curves[label] = [np.array([[user[0][inside].min(), 0], [user[0][inside].max(), 0]])]
            continue
        paths = _contour(ax, sl, vals, shape, 0.0, user, **style)
        if paths:
            ax.plot([], [], color=style.get("colors", "k"), linestyle=style.get("linestyles", "-"),
                    label=label)
        curves[label] = paths
    return curves


def _title(ax, title, note):
    import textwrap

    text = "\n".join(textwrap.wrap(title, 72)) if title else ""
    if note:
        text = (text + "\n" if text else "") + note
    ax.set_title(text, fontsize=9)


def _axes_labels(ax, sl, title, what_y=None):
    prob = sl.prob
    ax.set_xlabel(_label(prob, sl.dims[0]))
    if len(sl.dims) > 1:
        ax.set_ylabel(_label(prob, sl.dims[1]))
    elif what_y:
        ax.set_ylabel(what_y)
    _title(ax, title, sl.note())


# ------------------------------------------------------------------ trajectories
def _paths(prob, z0s, rtol=1e-8, max_switches=50, npts=80):
    """Dense trajectories (tau, z) from normalised starts, cell by cell
    (:func:`sosvv.simulate._trajectory`), stopped where they leave X."""
    from .simulate import _trajectory, simulation_cells

    X = [g.to_float() for g in prob.X]
    cells = simulation_cells(prob)  # a non-polynomial row: its own expression
    out = []
    for z0 in z0s:
        pts = [(0.0, np.asarray(z0, float))]
        z_end, left, t_end, _ = _trajectory(z0, cells, X, rtol, "LSODA", max_switches,
                                            path=pts, npts=npts)
        pts.append((t_end, np.asarray(z_end, float)))
        out.append((np.array([t for t, _ in pts]), np.array([z for _, z in pts]), left))
    return out


def _starts(prob, samples, seed):
    from .simulate import _interval_box

    rng = np.random.default_rng(seed)

    X0 = [g.to_float() for g in prob.X0]
    lo, hi = _interval_box(X0, prob.nvars)
    got = []
    for _ in range(200):
        z = rng.uniform(lo, hi, (64, prob.nstates))
        full = np.column_stack([np.zeros(len(z)), z])
        ok = np.all([g(full) >= 0 for g in X0], axis=0) if X0 else np.ones(len(z), bool)
        got.extend(z[ok])
        if len(got) >= samples:
            break
    return np.array(got[:samples]).reshape(-1, prob.nstates)


def _draw_paths(ax, sl, paths, color, label):
    prob = sl.prob
    horizon = float(prob.horizon)
    drawn = []
    for k, (ts, zs, left) in enumerate(paths):
        if len(zs) == 0:
            continue
        if len(sl.dims) == 1:
            xy = np.column_stack([ts * horizon, sl.user_xy(zs)[:, 0]])
        else:
            xy = sl.user_xy(zs)
        c = "tab:red" if left else color
        ax.plot(xy[:, 0], xy[:, 1], color=c, lw=0.9, alpha=0.8,
                label=label if k == 0 else None)
        ax.plot(xy[0, 0], xy[0, 1], "o", color=c, ms=3)
        drawn.append(xy)
    return drawn


def plot_trajectories(problem, *, samples: int = 20, seed: int = 0, starts=None, path=None,
                      title: str | None = None) -> Plot:
    """Simulated trajectories from samples of X0 (or ``starts``, user units) with X0's
    and X's boundaries; red ones leave X. A simulation, not a proof."""
    prob = _norm(problem)
    sl = _Slice(prob)
    fig, ax = _figure()
    if starts is not None:
        z0s = (np.atleast_2d(np.asarray(starts, float)) - sl.offsets) / sl.scales
    else:
        z0s = _starts(prob, samples, seed)
    paths = _paths(prob, z0s)
    nleft = sum(p[2] for p in paths)
    curves = {}
    if len(sl.dims) == 1:
        lo, hi = sl.offsets[0] - abs(sl.scales[0]), sl.offsets[0] + abs(sl.scales[0])
        ax.axhspan(lo, hi, alpha=0.06, color="k", label="X")
        l0, h0 = sorted(sl.user_xy(np.array([[sl.lo0[0]], [sl.hi0[0]]]))[:, 0])
        ax.plot([0, 0], [l0, h0], color="tab:green", lw=4, alpha=0.6, label="X0")
    else:
        # the axes span X's box: only X0 (and X's own inequalities if X is not a box)
        sets = {"X0": ([g.to_float() for g in prob.X0], {"colors": "tab:green"})}
        if len(prob.X) > prob.nstates:
            sets["X"] = ([g.to_float() for g in prob.X[prob.nstates:]], {"colors": "k"})
        curves = _draw_sets(ax, sl, sets)
    curves["trajectories"] = _draw_paths(ax, sl, paths, "tab:blue", "simulated")
    ax.legend(loc="best", fontsize=8)
    base = title or f"{prob.name}: {len(paths)} simulated trajectories, {nleft} leave X"
    _axes_labels(ax, sl, base + " (simulated, not a proof)")
    if len(sl.dims) == 1:
        ax.set_xlabel(_tunit(prob))
        ax.set_ylabel(_label(prob, sl.dims[0]))
    return Plot(fig, _finish(fig, path), curves, {"axes": [prob.state_names[d] for d in sl.dims],
                                                  "fixed": sl.fixed})


# ------------------------------------------------------------------ bounds
def plot_bounds(results, *, monte_carlo: float | None = None, path=None,
                title: str | None = None, unit: str = "", references=None) -> Plot:
    """Bound against order: dual (SOS) and moment (the "primal" curve), the solver's numbers;
    certified, the checker's proved bound (``OrderResult.certified_bound``);
    optionally a Monte-Carlo / simulated worst cost (a lower bound on the truth).

    ``results``: objects with ``order``, ``dual_bound``, ``moment_bound`` and
    ``certified_bound`` (:class:`~sosvv.bound.OrderResult`, or the rows of
    :func:`sosvv.f16.reproduce.reproduce`); ``references``: optional
    ``{label: [(order, value), ...]}`` drawn as further lines (e.g. a paper's)."""
    fig, ax = _figure()
    rs = [r for r in results if r is not None]
    if not rs:
        raise SosvvError("plot_bounds: no order results to plot")
    name = getattr(rs[0], "problem", "")
    curves = {}

    def line(key, get, style, label):
        pts = [(r.order, get(r)) for r in rs]
        pts = np.array([(o, float(v)) for o, v in pts if v is not None and np.isfinite(float(v))])
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], style, label=label)
            curves[key] = [pts]

    line("dual", lambda r: r.dual_bound, "o--", "dual (SOS, solver's number)")
    line("primal", lambda r: r.moment_bound, "s:", "primal (moment, solver's number)")
    line("certified", lambda r: r.certified_bound, "D-", "certified (proved by the checker)")
    for label, pts in (references or {}).items():
        pts = np.array([(o, float(v)) for o, v in pts if v is not None and np.isfinite(float(v))])
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], "x-.", color="grey", label=label)
            curves[label] = [pts]
    if monte_carlo is not None and np.isfinite(monte_carlo):
        ax.axhline(monte_carlo, color="tab:red", lw=1, label="simulated worst (lower bound)")
        curves["monte_carlo"] = [np.array([[min(r.order for r in rs), monte_carlo],
                                           [max(r.order for r in rs), monte_carlo]])]
    ax.set_xticks(sorted({r.order for r in rs}))
    ax.set_xlabel("relaxation order")
    ax.set_ylabel("bound on the cost" + (f" [{unit}]" if unit else ""))
    proved = [r for r in rs if r.certified_bound is not None]
    if title is None:
        title = (f"{name}: proved <= {min(r.certified_bound for r in proved):.6g} (checker)"
                 if proved else f"{name}: no order proved by the checker")
    _title(ax, title, "")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return Plot(fig, _finish(fig, path), curves)


# ------------------------------------------------------------------ value function
def plot_value_function(problem, result, *, worst=None, trajectories: int = 3, seed: int = 0,
                        levels: int = 12, path=None, title: str | None = None) -> Plot:
    """Level sets of v(0, x) (the margin solution's value function, else the
    dual solve's) over X, X0's boundary, and the simulated trajectories from the
    worst initial state ``worst`` (a :class:`~sosvv.worst.WorstCase`) and from
    the ``trajectories - 1`` starts of X0 where v(0, .) is largest."""
    prob = _norm(problem)
    if result.margin is not None:
        v = result.margin.solution.value_function
    else:
        if result.result.x is None:
            raise SosvvError(f"{prob.name} order {result.order}: the solve returned no value "
                             "function to plot")
        v = result.relaxation.recover(result.result.x).value_function
    sl = _Slice(prob)
    fig, ax = _figure()
    user, full, shape = sl.points(0.0)
    vals = np.asarray(v(full), float)
    X0 = [g.to_float() for g in prob.X0]
    curves = {}
    if len(sl.dims) == 1:
        ax.plot(user[0], vals, color="tab:blue", label="v(0, x) (solver's)")
        curves["v"] = [np.column_stack([user[0], vals])]
        curves.update(_draw_sets(ax, sl, {"X0": (X0, {"colors": "tab:green"})}))
        if worst is not None:
            ax.axvline(float(worst.x0[sl.dims[0]]), color="tab:red", lw=1,
                       label=f"worst start (simulated cost {worst.cost:.4g})")
        _axes_labels(ax, sl, "", "v(0, x)")
    else:
        V = vals.reshape(shape)
        cs = ax.contour(user[0], user[1], V, levels=levels, cmap="viridis", linewidths=0.8)
        ax.clabel(cs, fontsize=7, fmt="%.3g")
        curves["v"] = [np.asarray(s) for segs in cs.allsegs for s in segs if len(s) > 1]
        curves.update(_draw_sets(ax, sl, {"X0": (X0, {"colors": "tab:green",
                                                      "linewidths": 2})}))
        starts = []
        if worst is not None:
            starts.append(np.asarray(worst.z0, float))
            ax.plot(*sl.user_xy(worst.z0)[0], "*", color="tab:red", ms=12,
                    label=f"worst start (simulated cost {worst.cost:.4g})")
        k = max(trajectories - len(starts), 0)
        if k:
            cand = full[_set_value(X0, full) >= 0]
            if len(cand):
                top = cand[np.argsort(-np.asarray(v(cand), float))]
                # spread: pick from distinct points along the sorted list
                for p in top[:: max(len(top) // (4 * k), 1)][:k]:
                    starts.append(p[1:])
        paths = _paths(prob, starts)
        curves["trajectories"] = _draw_paths(ax, sl, paths, "tab:orange", "simulated")
        _axes_labels(ax, sl, "")
    ax.legend(loc="best", fontsize=8)
    if title is None:
        cb = result.certified_bound
        title = (f"{prob.name} order {result.order}: v(0, x) (solver's); bound "
                 + (f"proved <= {cb:.6g} (checker)" if cb is not None
                    else f"{result.dual_bound:.6g}, not certified")
                 + "; trajectories simulated")
    _title(ax, title, sl.note())
    return Plot(fig, _finish(fig, path), curves, {"axes": [prob.state_names[d] for d in sl.dims],
                                                  "fixed": sl.fixed})


# ------------------------------------------------------------------ barrier / Lyapunov
def _word(verdict) -> str:
    if verdict is None:
        return "solver's candidate, not checked"
    v = str(verdict)
    return f"{v} (checker)" if v.startswith("proved") else f"checker: {v}"


def plot_barrier(problem, solve, *, verdict: str | None = None, trajectories: int = 8,
                 seed: int = 0, path=None, title: str | None = None) -> Plot:
    """The zero set B(0, x) = 0 of a barrier (:func:`sosvv.safety.barrier`'s
    result) against X0, X and X_U, with simulated trajectories from X0.
    ``verdict``: the checker's word on the certificate ("proved", "rejected",
    ...); without it the title says the barrier is not checked."""
    prob = _norm(problem)
    if solve.polynomial is None or not solve.found:
        raise SosvvError(f"{prob.name}: no barrier was found at order {solve.order}; "
                         "nothing to plot")
    B = solve.polynomial
    sl = _Slice(prob)
    fig, ax = _figure()
    user, full, shape = sl.points(0.0)
    vals = np.asarray(B(full), float)
    XU = (solve.info or {}).get("unsafe")
    sets = {"X0": ([g.to_float() for g in prob.X0], {"colors": "tab:green", "linewidths": 2})}
    if XU:
        sets["XU"] = (list(XU), {"colors": "tab:red", "linewidths": 2})
    curves = {}
    if len(sl.dims) == 1:
        ax.plot(user[0], vals, color="tab:purple", label="B(0, x)")
        ax.axhline(0, color="k", lw=0.6)
        curves["B"] = [np.column_stack([user[0], vals])]
        curves.update(_draw_sets(ax, sl, sets))
        _axes_labels(ax, sl, "", "B(0, x)")
    else:
        V = vals.reshape(shape)
        ax.contourf(user[0], user[1], V, levels=[0, max(V.max(), 1e-12)], colors=["tab:purple"],
                    alpha=0.10)
        curves["B=0"] = _contour(ax, sl, vals, shape, 0.0, user, colors="tab:purple",
                                 linewidths=2)
        ax.plot([], [], color="tab:purple", lw=2, label="B(0, x) = 0 (B > 0 shaded)")
        curves.update(_draw_sets(ax, sl, sets))
        if trajectories:
            paths = _paths(prob, _starts(prob, trajectories, seed))
            curves["trajectories"] = _draw_paths(ax, sl, paths, "tab:blue", "simulated")
        _axes_labels(ax, sl, "")
    ax.legend(loc="best", fontsize=8)
    form = (solve.info or {}).get("form", "")
    claim = "no trajectory from X0 enters XU" if XU else "trajectories from X0 stay in X"
    if title is None:
        title = (f"{prob.name}: barrier order {solve.order} ({form}): {claim}: {_word(verdict)}"
                 + ("; trajectories simulated" if trajectories and len(sl.dims) > 1 else ""))
    _title(ax, title, sl.note())
    return Plot(fig, _finish(fig, path), curves, {"axes": [prob.state_names[d] for d in sl.dims],
                                                  "fixed": sl.fixed})


def plot_lyapunov(problem, solve, *, verdict: str | None = None, trajectories: int = 8,
                  seed: int = 0, path=None, title: str | None = None) -> Plot:
    """The sublevel set {V <= c} (``solve.level``, from :func:`sosvv.safety.lyapunov`)
    inside X, a few other level sets of V, and simulated trajectories."""
    prob = _norm(problem)
    if solve.polynomial is None or not solve.found:
        raise SosvvError(f"{prob.name}: no Lyapunov function was found at order {solve.order}; "
                         "nothing to plot")
    Vp = solve.polynomial
    sl = _Slice(prob)
    sl.mid = np.zeros(prob.nstates)  # V is about the equilibrium z = 0: slice through it
    fig, ax = _figure()
    user, full, shape = sl.points(0.0)
    vals = np.asarray(Vp(full), float)
    c = solve.level
    curves = {}
    if len(sl.dims) == 1:
        ax.plot(user[0], vals, color="tab:purple", label="V(x)")
        if c is not None:
            ax.axhline(c, color="tab:red", lw=1, label=f"level c = {c:.4g}")
            inside = vals <= c
            curves["V<=c"] = [np.column_stack([user[0][inside], vals[inside]])]
        _axes_labels(ax, sl, "", "V(x)")
    else:
        V = vals.reshape(shape)
        cs = ax.contour(user[0], user[1], V, levels=10, cmap="Greys", linewidths=0.5)
        curves["V"] = [np.asarray(s) for segs in cs.allsegs for s in segs if len(s) > 1]
        if c is not None:
            ax.contourf(user[0], user[1], V, levels=[V.min(), c], colors=["tab:purple"], alpha=0.15)
            curves["V=c"] = _contour(ax, sl, vals, shape, c, user, colors="tab:purple",
                                     linewidths=2)
            ax.plot([], [], color="tab:purple", lw=2, label=f"V = c = {c:.4g}")
        if trajectories:
            paths = _paths(prob, _starts(prob, trajectories, seed))
            curves["trajectories"] = _draw_paths(ax, sl, paths, "tab:blue", "simulated")
        _axes_labels(ax, sl, "")
    ax.legend(loc="best", fontsize=8)
    if title is None:
        what = "{V < c} invariant, attracted to 0" if c is not None else "V decreases (no level)"
        title = (f"{prob.name}: Lyapunov order {solve.order}: {what}: {_word(verdict)}"
                 + ("; trajectories simulated" if trajectories and len(sl.dims) > 1 else ""))
    _title(ax, title, sl.note())
    return Plot(fig, _finish(fig, path), curves, {"axes": [prob.state_names[d] for d in sl.dims],
                                                  "fixed": sl.fixed})


def barrier_from_certificate(path, order: int | None = None):
    """The barrier B of a written ``barrier_safety`` certificate file, as an object
    :func:`plot_barrier` takes (``polynomial``, ``found``, ``order``, ``info``). It
    only reads the file: whether it is proved is the checker's to say."""
    import json
    from fractions import Fraction
    from types import SimpleNamespace

    from .poly import Poly

    def num(text):
        text = str(text)
        try:
            return float.fromhex(text) if "0x" in text.lower() else float(Fraction(text))
        except (ValueError, ZeroDivisionError):
            raise SosvvError(f"{path}: barrier coefficient {text!r} is not a number") from None

    try:
        doc = json.loads(open(path, encoding="utf-8").read())
        cert, prob = doc["certificate"], doc["problem"]
        B = Poly(np.array(cert["barrier"]["exponents"], dtype=np.int64),
                 np.array([num(c) for c in cert["barrier"]["coefficients"]]))
        XU = (prob.get("sets") or {}).get("XU")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SosvvError(f"{path}: not a readable barrier certificate ({exc})") from None
    unsafe = None
    if XU:
        unsafe = [Poly(np.array(g["exponents"], dtype=np.int64),
                       np.array([num(c) for c in g["coefficients"]])) for g in XU]
    return SimpleNamespace(polynomial=B, found=True, order=order, info={
        "form": "unsafe set" if unsafe else "stay in X", "unsafe": unsafe})


__all__ = ["Plot", "PlotDependencyError", "barrier_from_certificate", "plot_barrier",
           "plot_bounds", "plot_lyapunov", "plot_trajectories", "plot_value_function"]
