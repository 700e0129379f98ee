"""Problem specifications: states, time, cells, sets, costs, horizon.

The problem (user units)::

    maximise  phi(x(T)) + int_0^T h(t, x(t)) dt
    over      x(0) in X0, x(t) in X for t in [0, T],
              dx/dt = f_j(t, x)  while (t, x) lies in cell j.

Every state is scaled affinely to [-1, 1] and time to [0, 1] (the paper's
normalisation)::

    x_i = c_i + s_i z_i,   t = T tau,   dz_i/dtau = (T / s_i) f_i(T tau, c + s z),

with c, s the midpoint and half-width of the bounding box that X's own
constraints imply. The normalisation is done in exact rational arithmetic
(float inputs are taken as the dyadic rationals they are), so the normalised
problem written into a certificate is exactly the user's problem rescaled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import sympy as sp

from .errors import (
    CellPartitionError,
    DimensionError,
    ForeignSymbolError,
    ModelError,
    NotPolynomialError,
    UnboundedSetError,
    X0OutsideXError,
)
from .cover import TooBig as CoverTooBig
from .cover import uncovered_point
from . import nonpoly
from .poly import ExactPoly, Poly, exact_from_sympy


# --------------------------------------------------------------------- sets
@dataclass(frozen=True)
class State:
    """A state variable: its sympy symbol and unit (for reporting)."""

    symbol: sp.Symbol
    unit: str = ""

    @property
    def name(self) -> str:
        """The state's name (its symbol's)."""
        return str(self.symbol)


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``{x : lo_i <= x_i <= hi_i}``; ``bounds`` maps symbol -> (lo, hi)."""

    bounds: dict

    def constraints(self, symbols) -> list:
        """The box as constraints ``(x - lo)(hi - x) >= 0`` over ``symbols``."""
        out = []
        for s in symbols:
            if s in self.bounds:
                lo, hi = self.bounds[s]
                out.append((sp.nsimplify(0) + s - lo) * (hi - s))
        return out

    def __and__(self, other: "Semialgebraic") -> "Semialgebraic":
        return Semialgebraic(list(other.inequalities), box=self)


@dataclass(frozen=True)
class Semialgebraic:
    """``{x : g_k(x) >= 0 for all k}`` (optionally intersected with a box)."""

    inequalities: list
    box: Box | None = None

    def constraints(self, symbols) -> list:
        """The box's constraints (if any) followed by the inequalities ``g >= 0``."""
        base = self.box.constraints(symbols) if self.box is not None else []
        return base + [sp.sympify(g) for g in self.inequalities]


@dataclass(frozen=True)
class Cell:
    """A cell of a piecewise system: region ``{(t, x): g_k >= 0}`` and its vector field."""

    dynamics: list
    region: list = field(default_factory=list)  # inequalities g_k, or a Semialgebraic / Box
    name: str = ""

    def __post_init__(self):
        if isinstance(self.region, Semialgebraic):
            box = self.region.box
            extra = [] if box is None else box.constraints(list(box.bounds))
            object.__setattr__(self, "region", extra + [sp.sympify(g) for g in self.region.inequalities])
        elif isinstance(self.region, Box):
            object.__setattr__(self, "region", self.region.constraints(list(self.region.bounds)))
        elif isinstance(self.region, (str, bytes)) or not hasattr(self.region, "__iter__"):
            raise ModelError(f"cell {self.name or ''}: region must be a list of inequalities "
                             f"g >= 0, a Semialgebraic or a Box, got {type(self.region).__name__}")


def _box_bounds(set_, symbols, what: str, partial: bool = False) -> dict:
    """Bounds each state by X's own constraints; raise if one is unbounded.

    ``partial=True`` (used for X0): an unbounded side is +-inf and zero-width
    ranges are allowed (X0 may be a point).

    Recognised forms (after expansion): ``(x - a)(b - x)`` (from a Box),
    ``x - a`` / ``b - x`` linear bounds, and balls/ellipsoids
    ``r - sum_i w_i (x_i - m_i)^2`` with ``w_i > 0``.
    """
    lows: dict = {}
    highs: dict = {}
    if isinstance(set_, Box):
        for s in symbols:
            if s in set_.bounds:
                lo, hi = set_.bounds[s]
                lows[s], highs[s] = float(lo), float(hi)
        gs = []
    else:
        if set_.box is not None:
            for s in symbols:
                if s in set_.box.bounds:
                    lo, hi = set_.box.bounds[s]
                    lows[s], highs[s] = float(lo), float(hi)
        gs = [sp.expand(sp.sympify(g)) for g in set_.inequalities]
    for g in gs:
        foreign = g.free_symbols - set(symbols)
        if foreign:
            raise ForeignSymbolError(
                f"{what}: constraint {g} uses {', '.join(sorted(map(str, foreign)))}, "
                "which are not states (X may not depend on time)"
            )
        try:
            p = sp.Poly(g, *symbols)
        except sp.PolynomialError:
            raise NotPolynomialError(f"{what}: constraint {g} is not a polynomial") from None
        if p.total_degree() == 1:
            (s,) = [s for s in symbols if p.degree(s) > 0] or [None]
            if s is None or len([t for t in symbols if p.degree(t) > 0]) != 1:
                continue
            a = float(p.coeff_monomial(s))
            c0 = float(p.coeff_monomial(1))
            if a > 0:
                lows[s] = max(lows.get(s, -np.inf), -c0 / a)
            else:
                highs[s] = min(highs.get(s, np.inf), -c0 / a)
        elif p.total_degree() == 2:
            # ellipsoid / interval test: all quadratic terms are -w_i x_i^2 (w_i > 0)
            quad = {m: c for m, c in p.terms() if sum(m) == 2}
            diag = {}
            ok = True
            for m, c in quad.items():
                if max(m) == 2 and float(c) < 0:
                    diag[symbols[list(m).index(2)]] = -float(c)
                else:
                    ok = False
            if not ok or not diag:
                continue
            # complete the square: g = r - sum w_i (x_i - m_i)^2
            centre = {}
            for s, w in diag.items():
                lin = float(p.coeff_monomial(s))
                centre[s] = lin / (2 * w)
            linear_others = [
                s for s in symbols if s not in diag and float(p.coeff_monomial(s)) != 0.0
            ]
            if linear_others:
                continue
            r = float(p.coeff_monomial(1)) + sum(w * centre[s] ** 2 for s, w in diag.items())
            if r < 0:
                if partial:
                    continue
                raise ModelError(f"{what}: constraint {g} >= 0 describes an empty set")
            for s, w in diag.items():
                half = np.sqrt(r / w)
                lows[s] = max(lows.get(s, -np.inf), centre[s] - half)
                highs[s] = min(highs.get(s, np.inf), centre[s] + half)
    if partial:
        return {s: (lows.get(s, -np.inf), highs.get(s, np.inf)) for s in symbols}
    for s in symbols:
        if not (np.isfinite(lows.get(s, -np.inf)) and np.isfinite(highs.get(s, np.inf))):
            raise UnboundedSetError(
                f"{what}: state {s} is not bounded by the set's own constraints "
                "(give a Box bound, linear bounds, or an interval/ball constraint)"
            )
        if lows[s] > highs[s]:
            raise ModelError(f"{what}: state {s} has an empty range [{lows[s]}, {highs[s]}]")
        if lows[s] == highs[s]:
            raise ModelError(f"{what}: state {s} has a zero-width range; make it a parameter")
    return {s: (lows[s], highs[s]) for s in symbols}


# ------------------------------------------------------------ the problem
@dataclass(frozen=True, eq=False)
class NormalizedCell:
    """One cell in the normalised variables (tau, z): exact dynamics
    ``dz_i/dtau = (T / s_i) f_i``, region, running cost ``T h``, and the model
    error eps of a non-polynomial cell."""
    name: str
    dynamics: list  # ExactPoly per state, in (tau, z)
    region: list  # ExactPoly list in (tau, z)
    running_cost: ExactPoly
    # non-polynomial rows (sosvv.nonpoly): eps_i >= sup |F_i - p_i| on the cell (Fraction, a
    # binary64 value; 0 for a polynomial row) and F_i as text in the certificate grammar
    # (None for a polynomial row); both None for a plain polynomial cell
    model_error: list | None = None
    expressions: list | None = None

    @property
    def dynamics_float(self) -> list[Poly]:
        """The dynamics rows as float polynomials."""
        return [p.to_float() for p in self.dynamics]


@dataclass(frozen=True, eq=False)
class NormalizedProblem:
    """The problem in normalised variables ``(tau, z_1..z_n)``, exactly.

    Variable 0 is time ``tau in [0, 1]``; X contains ``1 - z_i^2 >= 0`` for each i.
    """

    name: str
    variables: list[str]
    state_names: list[str]
    state_units: list[str]
    offsets: list[Fraction]
    scales: list[Fraction]
    horizon: Fraction
    time_unit: str
    X: list  # ExactPoly
    X0: list
    XT: list | None
    cells: list[NormalizedCell]
    terminal_cost: ExactPoly
    XU: list | None = None  # ExactPoly: the unsafe set (barrier certificates), if any

    @property
    def nvars(self) -> int:
        """Number of variables, tau included."""
        return len(self.variables)

    @property
    def nstates(self) -> int:
        """Number of states."""
        return len(self.variables) - 1

    @property
    def max_dynamics_degree(self) -> int:
        """The largest total degree of any dynamics row in any cell."""
        return max(p.to_float().degree for c in self.cells for p in c.dynamics)

    def to_user(self, z) -> np.ndarray:
        """Map normalised states to user units."""
        z = np.asarray(z, dtype=float)
        return np.array([float(c) for c in self.offsets]) + np.array(
            [float(s) for s in self.scales]
        ) * z


def _row_error(exc, what, user_expr, scaling, cell, row) -> ModelError:
    """A dynamics row that cannot be modelled, said in the user's terms: the row as the user
    wrote it (not its normalised form) and where it fails in user units; ``cell`` and
    ``row`` are kept on the error so a problem file can name its field."""
    where = getattr(exc, "where", None)
    if not where:
        err, text = exc, str(exc)
        reason = text[len(what) + 2:] if text.startswith(what + ": ") else text
    else:
        parts = []
        for v, (lo, hi) in where.items():
            name, scale, off = scaling[v]
            a, b = sorted(float(off + scale * sp.Rational(u)) for u in (lo, hi))
            tiny = 1e-9 * max(1.0, abs(float(scale)))
            if b - a <= tiny:  # a point: say x = 0, not x in [0, 2.8e-301]
                m = (a + b) / 2
                parts.append(f"{name} = {0.0 if abs(m) <= tiny else m:.4g}")
            else:
                parts.append(f"{name} in [{a:.4g}, {b:.4g}]")
        reason = (f"its model error cannot be bounded: not finite near {', '.join(parts)} (a "
                  "division by zero or an overflow there); a divisor must stay away from zero "
                  "on its cell: split the cell where it vanishes, or shrink X")
        err = NotPolynomialError(f"{what}: {user_expr}: {reason}")
    err.cell, err.row, err.reason = cell, row, reason
    return err


class Problem:
    """A (piecewise) terminal-cost bounding problem in user units.

    Dynamics rows may be non-polynomial (:mod:`sosvv.nonpoly`): each is replaced on each cell
    by a polynomial model with a rigorous error bound, and the certificates are robust to it.

    Parameters
    ----------
    states : list of State (or sympy symbols)
    time : sympy Symbol for time
    horizon : float, T > 0
    cells : list of Cell; a single vector field is one Cell with an empty region
    X : Box or Semialgebraic; must bound every state by its own constraints
    X0, XT : Box or Semialgebraic (XT optional)
    XU : Box or Semialgebraic, optional: the unsafe set, which a barrier certificate in the
        unsafe-set form separates from X0 (may constrain parameters too)
    terminal_cost : phi(x), polynomial, maximised at t = T
    running_cost : h(t, x), polynomial (added as int_0^T h dt)
    name : str
    check_cells : bool, prove that the cells cover X exactly and sample-check them for
        overlaps (default True)
    model_degree : int, or a dict state -> int, degree of the polynomial model of each
        non-polynomial dynamics row (sin, cos, exp, tanh, division; see :mod:`sosvv.nonpoly`),
        default 3
    model_auto : bool, the degree is a cap: per cell and row the lowest degree whose eps is
        within a factor 1.25 of the smallest over 0..cap is used (default False)
    model_slack : number in [0, 10], eps = (1 + slack) times the rigorous bound (default
        1/128); a larger slack makes the checker's re-proof of the enclosure much faster
    model_polynomials : bool, polynomial rows of higher degree than their model degree are
        modelled too (a lower-degree fit with a rigorous eps), so that the low relaxation
        orders exist (default False: polynomial rows are kept exactly)
    cost_unit : str, the unit of the cost (e.g. ``"m^2"``), printed with every bound
    """

    def __init__(
        self,
        *,
        states,
        time,
        horizon,
        cells,
        X,
        X0,
        terminal_cost,
        XT=None,
        XU=None,
        running_cost=0,
        name="problem",
        time_unit="s",
        check_cells=True,
        cell_samples=20000,
        parameters=None,
        model_degree=None,
        cost_unit="",
        model_auto=False,
        model_polynomials=False,
        model_slack=None,
    ):
        self.name = str(name)
        self.cost_unit = str(cost_unit or "")  # printed with every bound; not in certificates
        self.states = [s if isinstance(s, State) else State(sp.Symbol(str(s))) for s in states]
        # Uncertain constant parameters become states with zero dynamics over their interval
        # (in X and in X0), so one certificate covers every value in the interval.
        self.parameters = dict(parameters or {})
        if self.parameters:
            X, X0, cells = _with_parameters(self.name, self.states, self.parameters, X, X0, cells)
            self.states = self.states + [State(p, "") for p in self.parameters]
        self.symbols = [s.symbol for s in self.states]
        if len(set(self.symbols)) != len(self.symbols):
            raise ModelError(f"{name}: repeated state symbols {self.symbols}")
        if not isinstance(time, sp.Symbol):
            raise ModelError(f"{name}: time must be a sympy Symbol, got {time!r}")
        if time in self.symbols:
            raise ModelError(f"{name}: time symbol {time} is also a state")
        self.time = time
        try:
            self.horizon = float(horizon)
        except (TypeError, ValueError):
            raise ModelError(f"{name}: horizon must be a number, got {horizon!r}") from None
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ModelError(f"{name}: horizon must be finite and > 0, got {horizon!r}")
        if not cells:
            raise ModelError(f"{name}: at least one cell (vector field) is needed")
        self.cells = [c if isinstance(c, Cell) else Cell(dynamics=list(c)) for c in cells]
        for j, c in enumerate(self.cells):
            if len(c.dynamics) != len(self.symbols):
                raise DimensionError(
                    f"{name}: cell {c.name or j} has {len(c.dynamics)} dynamics components "
                    f"for {len(self.symbols)} states"
                )
        for label, s in (("X", X), ("X0", X0), ("XT", XT), ("XU", XU)):
            if s is not None and not isinstance(s, (Box, Semialgebraic)):
                raise ModelError(f"{name}: {label} must be a Box or Semialgebraic set, got {s!r}")
        if X is None or X0 is None:
            raise ModelError(f"{name}: X and X0 are required")
        for label, s in (("X", X), ("X0", X0), ("XT", XT)):
            if isinstance(s, Box):
                for k, (lo, hi) in s.bounds.items():
                    if k not in self.symbols:
                        raise ModelError(f"{name}: {label} bounds unknown state {k}")
                    if not float(lo) <= float(hi):
                        raise ModelError(f"{name}: {label} has lower > upper bound for {k}")
        self.X, self.X0, self.XT, self.XU = X, X0, XT, XU
        self.bounds = _box_bounds(X, self.symbols, f"{name}: X")
        _check_X0_inside_X(self.name, X, X0, self.symbols, self.bounds)
        self.cells = nonpoly.split_saturations(self.cells, self.symbols, self.time, self.bounds,
                                               self.name)
        self.terminal_cost = sp.sympify(terminal_cost)
        self.running_cost = sp.sympify(running_cost)
        self.time_unit = time_unit
        self.model_degree = model_degree
        self.model_auto = bool(model_auto)
        self.model_polynomials = bool(model_polynomials)
        self.model_slack = model_slack
        if model_slack is not None and not (isinstance(model_slack, (int, float, Fraction))
                                            and not isinstance(model_slack, bool)
                                            and 0 <= model_slack <= 10):
            raise ModelError(f"{name}: model slack must be a number in [0, 10], "
                             f"got {model_slack!r}")
        if isinstance(model_degree, dict):
            unknown = sorted(str(k) for k in model_degree if sp.Symbol(str(k)) not in self.symbols)
            if unknown:
                raise ModelError(f"{name}: model degree given for unknown state(s) {unknown}")
        self._normalized = self._normalize()
        if check_cells:
            check_cover(self._normalized)  # exact, one cell included
            if len(self.cells) > 1:
                check_partition(self._normalized, samples=cell_samples)

    @property
    def max_model_error(self) -> float:
        """The largest eps of any non-polynomial cell and row (normalised units; 0: none)."""
        return max((float(e) for c in self._normalized.cells for e in (c.model_error or ())),
                   default=0.0)

    def nominal(self) -> Problem:
        """The same problem with every eps forced to 0: the polynomial models alone, without
        their error bounds. Its bounds (and certificates) are about the polynomial model
        only, not about the non-polynomial system; named ``NAME-model``."""
        import copy
        import dataclasses

        q = copy.copy(self)
        q.name = f"{self.name}-model"
        cells = [dataclasses.replace(c, model_error=None, expressions=None)
                 for c in self._normalized.cells]
        q._normalized = dataclasses.replace(self._normalized, name=q.name, cells=cells)
        return q

    def _row_degree(self, state) -> int:
        """The model degree of the row of ``state`` (the cap when ``model_auto``)."""
        d = self.model_degree
        if isinstance(d, dict):
            d = {str(k): v for k, v in d.items()}.get(str(state))
        return nonpoly.DEFAULT_DEGREE if d is None else d

    # ------------------------------------------------------------------
    @property
    def normalized(self) -> NormalizedProblem:
        """The exact normalised problem (tau in [0, 1], z in [-1, 1]^n)."""
        return self._normalized

    def _scaling(self):
        """(tau, zs, T, offsets, scales, sub, allv, user_syms, conv): the one path from
        user units to the normalised variables (tau, z) in [0, 1] x [-1, 1]^n.

        ``conv(expr, what, allow_time=True, already_normalized=False)`` validates a
        sympy expression in the user's symbols (so messages name them), turns its
        floats into their exact dyadic rationals *before* substituting
        ``x_i = o_i + k_i z_i``, ``t = T tau``, and returns the exact polynomial.
        """
        tau = sp.Symbol("t")
        zs = [sp.Symbol(f"z{i + 1}") for i in range(len(self.symbols))]
        T = sp.Rational(self.horizon)
        offs, scls = [], []
        for s in self.symbols:
            lo, hi = self.bounds[s]
            lo, hi = sp.Rational(lo), sp.Rational(hi)
            offs.append((lo + hi) / 2)
            scls.append((hi - lo) / 2)
        sub = {s: o + k * z for s, o, k, z in zip(self.symbols, offs, scls, zs)}
        sub[self.time] = T * tau
        allv = [tau] + zs
        user_syms = [self.time] + self.symbols
        nm = self.name

        def conv(expr, what, allow_time=True, already_normalized=False):
            expr = sp.sympify(expr)
            if already_normalized:
                return exact_from_sympy(sp.expand(expr), allv, what=f"{nm}: {what}")
            # validate in user symbols first so the message names the user's symbols
            exact_from_sympy(expr, user_syms if allow_time else self.symbols, what=f"{nm}: {what}")
            e2 = sp.expand(expr.xreplace({f: sp.Rational(f) for f in expr.atoms(sp.Float)}).xreplace(sub))
            return exact_from_sympy(e2, allv, what=f"{nm}: {what}")

        return tau, zs, T, offs, scls, sub, allv, user_syms, conv

    def normalize_set(self, constraints, what: str) -> list[ExactPoly]:
        """User-unit constraints ``g >= 0`` of a set (no time) in the normalised
        variables (tau, z), exactly, by the path X, X0 and XT take; ``what`` names
        the set in messages (``"{what} constraint {k}"``)."""
        conv = self._scaling()[-1]
        return [conv(g, f"{what} constraint {k}", False) for k, g in enumerate(constraints)]

    def _normalize(self) -> NormalizedProblem:
        tau, zs, T, offs, scls, sub, allv, user_syms, conv = self._scaling()

        X = [conv(1 - z**2, "X box", already_normalized=True) for z in zs]
        # every set (X, X0, XT, and the barrier's XU in sosvv.kinds.barrier) takes one path
        if isinstance(self.X, Semialgebraic):
            X += self.normalize_set(self.X.inequalities, "X")
        X0 = self.normalize_set(self.X0.constraints(self.symbols), "X0")
        XT = None
        if self.XT is not None:
            XT = self.normalize_set(self.XT.constraints(self.symbols), "XT")
        XU = None
        if self.XU is not None:
            XU = self.normalize_set(self.XU.constraints(self.symbols), "unsafe")
        cells = []
        for j, c in enumerate(self.cells):
            label = c.name or f"cell {j}"
            # floats become their exact dyadic rationals *before* the rescaling: a Float times
            # T / k would be rounded by sympy's Float arithmetic, and the normalised problem
            # would then not be exactly the user's problem rescaled
            reg = [conv(g, f"region constraint {k} of {label}") for k, g in enumerate(c.region)]
            dyn, eps, texts = [], [], []
            for f, k, s in zip(c.dynamics, scls, self.symbols):
                what = f"{self.name}: dynamics of {s} in {label}"
                fe = _exact(f) * T / k
                degree = self._row_degree(s)
                if nonpoly.is_polynomial(fe, user_syms):
                    ep = conv(fe, f"dynamics of {s} in {label}")
                    if not (self.model_polynomials and
                            max((sum(x) for x in ep.exps), default=0) > degree):
                        dyn.append(ep)
                        eps.append(Fraction(0))
                        texts.append(None)
                        continue
                    # a polynomial row of too high a degree: modelled like a non-polynomial one
                nonpoly.check_supported(fe, what)
                _check_symbols(fe, user_syms, what)
                try:
                    terms, e, text, _ = nonpoly.model_row(
                        fe.xreplace(sub), allv, nonpoly.cell_box(reg, len(allv)), degree, what,
                        region=nonpoly.region_exprs(reg, allv), auto=self.model_auto,
                        slack=None if self.model_slack is None else Fraction(self.model_slack))
                except ModelError as exc:
                    raise _row_error(exc, what, f, dict(zip(allv, [(self.time, T, 0)] + list(
                        zip(self.symbols, scls, offs)))), label, self.symbols.index(s)) from None
                ex = tuple(sorted(terms))
                dyn.append(ExactPoly(ex, tuple(terms[m] for m in ex), len(allv)))
                eps.append(e)
                texts.append(text)
            h = conv(_exact(self.running_cost) * T, "running cost")
            if any(t is not None for t in texts):
                cells.append(NormalizedCell(label, dyn, reg, h, eps, texts))
            else:
                cells.append(NormalizedCell(label, dyn, reg, h))
        phi = conv(self.terminal_cost, "terminal cost", False)
        return NormalizedProblem(
            name=self.name,
            variables=["t"] + [f"z{i + 1}" for i in range(len(zs))],
            state_names=[str(s) for s in self.symbols],
            state_units=[s.unit for s in self.states],
            offsets=[Fraction(int(o.p), int(o.q)) for o in offs],
            scales=[Fraction(int(k.p), int(k.q)) for k in scls],
            horizon=Fraction(int(T.p), int(T.q)),
            time_unit=self.time_unit,
            X=X,
            X0=X0,
            XT=XT,
            cells=cells,
            terminal_cost=phi,
            XU=XU,
        )


def _check_X0_inside_X(name, X, X0, symbols, bounds, samples: int = 2000, seed: int = 0):
    """Raise :class:`X0OutsideXError` with a point of X0 outside X, if one is found.

    Candidates: X0's own box (from its constraints, as for X; an unbounded side
    is taken as X's range widened by its width) at the midpoint with one
    coordinate moved to an end of its range, then uniform samples of that box.
    A candidate is confirmed in exact rational arithmetic (in X0, outside X)
    before it is reported. Finding none proves nothing: the checker decides
    whether X0 lies inside X from the certificate file.
    """
    try:
        box0 = _box_bounds(X0, symbols, f"{name}: X0", partial=True)
    except ModelError:
        return  # a malformed X0 is reported, with its own message, by the normalisation
    lo, hi = [], []
    for s in symbols:
        a, b = box0[s]
        xa, xb = bounds[s]
        w = xb - xa
        lo.append(a if np.isfinite(a) else min(xa - w, b if np.isfinite(b) else xa - w))
        hi.append(b if np.isfinite(b) else max(xb + w, a if np.isfinite(a) else xb + w))
    lo, hi = np.array(lo, float), np.array(hi, float)
    if np.any(lo > hi):
        return  # X0 is empty
    mid = (lo + hi) / 2
    cands = []
    for i in range(len(symbols)):
        for end in (lo[i], hi[i]):
            p = mid.copy()
            p[i] = end
            cands.append(p)
    rng = np.random.default_rng(seed)
    pts = np.vstack([np.array(cands), rng.uniform(lo, hi, (samples, len(symbols)))])
    g0 = [sp.sympify(g) for g in X0.constraints(symbols)]
    gx = [sp.sympify(g) for g in X.constraints(symbols)]

    def values(gs):
        out = []
        for g in gs:
            f = sp.lambdify(symbols, g, "numpy")
            v = np.broadcast_to(np.asarray(f(*pts.T), dtype=float), (len(pts),))
            out.append(v)
        return np.array(out).reshape(len(gs), len(pts))

    in0 = np.all(values(g0) >= 0, axis=0)
    outX = np.any(values(gx) < 0, axis=0)
    for k in np.nonzero(in0 & outX)[0][:50]:
        sub = {s: sp.Rational(float(v)) for s, v in zip(symbols, pts[k])}
        if all(g.xreplace(sub) >= 0 for g in (_exact(g) for g in g0)) and any(
                g.xreplace(sub) < 0 for g in (_exact(g) for g in gx)):
            p = pts[k]
            where = [str(s) for s, v in zip(symbols, p) if not bounds[s][0] <= v <= bounds[s][1]]
            if where:
                s = next(t for t in symbols if str(t) == where[0])
                why = (f"{where[0]} = {p[symbols.index(s)]:.6g} is outside X's range "
                       f"[{bounds[s][0]:.6g}, {bounds[s][1]:.6g}]")
            else:
                why = "it violates one of X's constraints"
            point = ", ".join(f"{s} = {v:.6g}" for s, v in zip(symbols, p))
            raise X0OutsideXError(
                f"{name}: X0 is not inside X: the point ({point}) satisfies X0's constraints "
                f"but {why}; every initial state must lie in X (shrink X0 or widen X)")
def _check_symbols(expr, allowed, what):
    foreign = sp.sympify(expr).free_symbols - set(allowed)
    if foreign:
        names = ", ".join(sorted(str(s) for s in foreign))
        raise ForeignSymbolError(f"{what}: symbol(s) {names} are neither states nor time")


def _exact(expr):
    """``expr`` with every Float replaced by the dyadic rational it is (exactly)."""
    expr = sp.sympify(expr)
    return expr.xreplace({f: sp.Rational(f) for f in expr.atoms(sp.Float)})


def _with_parameters(name, states, parameters, X, X0, cells):
    syms = {s.symbol for s in states}
    for p, rng in parameters.items():
        if not isinstance(p, sp.Symbol):
            raise ModelError(f"{name}: parameter {p!r} must be a sympy Symbol")
        if p in syms:
            raise ModelError(f"{name}: parameter {p} is also a state")
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            raise ModelError(f"{name}: parameter {p} needs an interval (lo, hi), got {rng!r}") from None
        if not lo < hi:
            raise ModelError(f"{name}: parameter {p} has an empty or zero-width interval [{lo}, {hi}]")
    pbox = {p: tuple(float(v) for v in rng) for p, rng in parameters.items()}

    def widen(set_, label):
        if isinstance(set_, Box):
            return Box({**set_.bounds, **pbox})
        if isinstance(set_, Semialgebraic):
            base = set_.box.bounds if set_.box is not None else {}
            return Semialgebraic(list(set_.inequalities), box=Box({**base, **pbox}))
        raise ModelError(f"{name}: {label} must be a Box or Semialgebraic set")

    new_cells = []
    for c in cells:
        c = c if isinstance(c, Cell) else Cell(dynamics=list(c))
        new_cells.append(Cell(dynamics=list(c.dynamics) + [0] * len(parameters), region=c.region,
                              name=c.name))
    return widen(X, "X"), widen(X0, "X0"), new_cells


def check_cover(prob: NormalizedProblem) -> None:
    """Prove exactly that the cells' closed regions cover [0, 1] x [-1, 1]^n (which
    contains [0, 1] x X), or raise CellPartitionError naming a point no cell contains.

    Decided exactly for region constraints that each involve one normalised
    variable, and for constraints in several variables through each one's own
    polynomial as a variable (:mod:`sosvv.cover`, as in the checker, which would
    reject the certificate otherwise).
    """
    try:
        gap = uncovered_point([c.region for c in prob.cells], prob.nvars)
    except CoverTooBig as e:
        raise CellPartitionError(
            f"{prob.name}: cannot decide whether the cells cover X ({e}); "
            "simplify the cell regions"
        ) from None
    if gap is None:
        return
    tau, z = gap.point[0], gap.point[1:]
    user = prob.to_user(z)
    where = ", ".join(f"{n} = {float(v):.6g}" for n, v in zip(prob.state_names, user))
    msg = (
        f"{prob.name}: the cells leave part of X x [0, T] uncovered, e.g. at t = "
        f"{float(tau * prob.horizon):.6g} {prob.time_unit}, {where} (normalised (t, z) = "
        f"{[round(v, 6) for v in gap.point]}); no cell's region contains that point, so no "
        "certificate could be proved; check the regions (a region g >= 0 that misses X, "
        "such as a mistyped sign or constant, covers nothing)"
    )
    if gap.derived:
        msg = (
            f"{prob.name}: cannot prove that the cells cover X x [0, T]: their region "
            "constraints in several variables, decided through each one's own polynomial, "
            f"leave a gap near normalised (t, z) = {[round(v, 6) for v in gap.point]} "
            f"(t = {float(tau * prob.horizon):.6g} {prob.time_unit}, {where}); cells cut by one "
            "shared polynomial (u <= a, a <= u <= b, u >= b) are proved, other multivariate "
            "layouts may not be: split the regions along single variables"
        )
    if gap.skipped:
        names = ", ".join(prob.cells[j].name for j in gap.skipped)
        msg += (
            f"; cell(s) {names} have a region constraint in several variables, which sosvv "
            "cannot prove covering, so they count as covering nothing"
        )
    raise CellPartitionError(msg)


def check_partition(prob: NormalizedProblem, samples: int = 20000, seed: int = 0, tol=1e-9):
    """Sample-check that the cells cover X and do not overlap with positive volume.

    Points (tau, z) are drawn uniformly from [0, 1] x [-1, 1]^n and kept when
    they satisfy X's constraints. A kept point that satisfies no cell's
    constraints (to -tol) shows a gap; a point strictly inside two cells
    (every constraint > tol) shows an overlap of positive volume. Sampling
    cannot prove a partition, only refute one; a gap or overlap thinner than
    the sample spacing can pass.
    """
    rng = np.random.default_rng(seed)
    n = prob.nstates
    pts = np.column_stack([rng.uniform(0, 1, samples), rng.uniform(-1, 1, (samples, n))])
    inX = np.all([g.to_float()(pts) >= -tol for g in prob.X], axis=0)
    pts = pts[inX]
    inside = []
    strictly = []
    for c in prob.cells:
        if c.region:
            vals = np.array([g.to_float()(pts) for g in c.region])
            inside.append(np.all(vals >= -tol, axis=0))
            strictly.append(np.all(vals > tol, axis=0))
        else:
            inside.append(np.ones(len(pts), bool))
            strictly.append(np.ones(len(pts), bool))
    inside = np.array(inside)
    strictly = np.array(strictly)
    gap = ~inside.any(axis=0)
    if gap.any():
        p = pts[np.argmax(gap)]
        raise CellPartitionError(
            f"{prob.name}: the cells leave part of X uncovered, e.g. at normalised (t, z) = "
            f"{np.round(p, 6).tolist()} (user units x = {np.round(prob.to_user(p[1:]), 6).tolist()})"
        )
    over = strictly.sum(axis=0) >= 2
    if over.any():
        k = int(np.argmax(over))
        which = [prob.cells[j].name for j in np.nonzero(strictly[:, k])[0]]
        raise CellPartitionError(
            f"{prob.name}: cells {which} overlap with positive volume, e.g. at normalised "
            f"(t, z) = {np.round(pts[k], 6).tolist()}"
        )
