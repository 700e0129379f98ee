"""The seed paper's three cases x {LQR, LQR + MRAC} as sosvv problems.

Each :class:`CaseSpec` carries

* ``problem``: a :class:`sosvv.model.Problem` on the *polynomial model*
  (least-squares fits of the alpha' and q' rows over each cell, the e_int'
  and W' rows exact), user units rad, rad/s, s; maximise
  ``phi = (r - alpha(T))^2`` (the paper writes inf of -phi);
* ``full_model`` and ``poly_model``: the two vector fields as
  :class:`~sosvv.f16.montecarlo.SimModel` for simulation;
* the fit errors, the stiffness of every normalised row, and the paper's
  Tables I-III and Monte-Carlo maxima as data.

Boxes (paper, Sec. IV; angles in rad)::

    X  = [-10, 10] deg s x [-30, 30] deg x [-50, 50] deg/s x [-w_bound, w_bound]
    X0 = [-eps, eps] x [-10, 10] deg x [-10, 10] deg/s x [-eps, eps]

The paper's normalisation D = diag(1/10, 1/30, 1/50, 1/30) is consistent with
these boxes when the angles are in degrees: D maps X onto [-1, 1]^4 exactly.
sosvv normalises from the box, so in rad it applies the same map (up to the
deg/rad factor folded into the scales). The order-1 bounds of Tables I and
III, 0.27416 = (30 pi/180)^2 and 0.37316 = (35 pi/180)^2, show that the
paper's J is in rad^2 with r = 5 deg: we use the same.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import sympy as sp

from sosvv.errors import ModelError
from sosvv.f16.controllers import (
    ALPHA_SYM,
    T_SYM,
    ClosedLoop,
    Scenario,
    closed_loop,
    elevator_clip,
    reference_state,
)
from sosvv.f16.fit import PolynomialFit, RowFit, fit_rows
from sosvv.f16.montecarlo import (
    STEP,
    MonteCarloResult,
    SimModel,
    grid_samples,
    monte_carlo,
    random_samples,
)
from sosvv.f16.plant import DEFAULT_OPTIONS, DEG, F16Options, NumpyBackend
from sosvv.f16.variant import Variant  # noqa: F401  (re-exported: sosvv.f16.cases.Variant)
from sosvv.model import Box, Cell, Problem, State

CASES = (1, 2, 3)
CONTROLLERS = ("lqr", "mrac")
TIME_PARTITION = (0.0, 3.0, 9.0, 30.0)
"""Case 3: the paper's time cells [0, 3], [3, 9], [9, 30] for the reference x_r(t)."""


@dataclass(frozen=True)
class PaperValues:
    """The paper's numbers for one case and controller (GloptiPoly 3 + MOSEK, Tables I-III)."""

    bounds: Mapping[int, float]  # relaxation order -> upper bound on J
    cpu_seconds: Mapping[int, float]
    monte_carlo_max: float  # max J over the paper's grid (inf: unstable trajectories)


def _pv(bounds, cpu, mc) -> PaperValues:
    return PaperValues(
        MappingProxyType(dict(enumerate(bounds, 1))), MappingProxyType(dict(enumerate(cpu, 1))), mc
    )


PAPER: Mapping[tuple[int, str], PaperValues] = MappingProxyType(
    {
        (1, "lqr"): _pv(
            (0.27416, 0.15888, 6.6673e-05, 3.7182e-06, 1.2466e-06),
            (2.5436, 2.1279, 6.7073, 23.418, 100.84),
            2.3651e-06,
        ),
        (1, "mrac"): _pv(
            (0.27416, 0.076135, 3.2539e-05, 4.9603e-06, 1.4676e-06),
            (2.2856, 7.0605, 53.066, 353.27, 2581.9),
            3.9236e-16,
        ),
        (2, "lqr"): _pv(
            (0.062577, 0.0074407, 0.0040452, 0.003744, 0.0036062),
            (2.7994, 3.5075, 19.619, 26.364, 641.14),
            0.0015,
        ),
        (2, "mrac"): _pv(
            (0.27416, 0.0045167, 0.00080163, 0.00072375, 0.00070448),
            (2.5335, 19.141, 205.04, 1308.2, 9740.2),
            1.6399e-16,
        ),
        (3, "lqr"): _pv(
            (0.37316, 0.19736, 0.19043, 0.19039, 0.19039),
            (1.6486, 1.5352, 5.3897, 24.773, 98.103),
            math.inf,
        ),
        (3, "mrac"): _pv(
            (0.37316, 0.21402, 0.19056, 0.025865, 0.0029771),
            (7.5725, 106.68, 923.69, 10454.0, 53943.0),
            5.1801e-15,
        ),
    }
)
PAPER_THRESHOLD = 3e-3
"""X_T = {J <= 3e-3}: the paper's validation threshold (rad^2)."""


def scenario(case: int) -> Scenario:
    """Flight condition of a case: (r, Lambda, disturbance, sideslip)."""
    if case == 1:
        return Scenario(command=0.0, effectiveness=1.0)
    if case == 2:
        return Scenario(command=0.0, effectiveness=0.4, disturbance=True)
    if case == 3:
        return Scenario(command=5.0 * DEG, effectiveness=0.4, sideslip=True)
    raise ModelError(f"case={case!r}; expected one of {CASES}")


@dataclass(frozen=True)
class ReferenceFit:
    """Polynomial fit of x_r(t) on one time cell: rows (e_int_r, alpha_r, q_r)."""

    interval: tuple[float, float]
    polynomials: tuple[sp.Expr, ...]
    max_error: tuple[float, ...]


@dataclass(frozen=True)
class CellModel:
    """One cell of the polynomial model: its region and fits."""

    name: str
    region: tuple[sp.Expr, ...]
    dynamics: tuple[sp.Expr, ...]
    plant_fit: PolynomialFit
    reference: ReferenceFit | None


@dataclass(frozen=True)
class CaseSpec:
    """A case x controller: the problem, both models, fit errors, stiffness, paper data."""

    case: int
    controller: str
    problem: Problem
    closed_loop: ClosedLoop
    full_model: SimModel
    poly_model: SimModel
    cells: tuple[CellModel, ...]
    X: np.ndarray
    X0: np.ndarray
    horizon: float
    command: float
    paper: PaperValues
    stiffness: Mapping[str, float]
    options: F16Options
    model_source: str = "fitted on this machine"

    @property
    def fit_error(self) -> Mapping[str, float]:
        """Max sampled |full - poly| of alpha' and q' over the cells (rad/s, rad/s^2)."""
        return MappingProxyType(
            {
                "alpha": max(c.plant_fit.rows[0].max_error for c in self.cells),
                "q": max(c.plant_fit.rows[1].max_error for c in self.cells),
            }
        )

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        """The closed loop's state symbols (e_int, alpha, q[, W])."""
        return self.closed_loop.symbols

    def monte_carlo(
        self,
        model: str = "poly",
        *,
        grid: int = 11,
        random: int = 0,
        seed: int = 0,
        step: float = STEP,
    ) -> MonteCarloResult:
        """Monte-Carlo on ``model`` ("poly": the Problem's dynamics, or "full") over a
        grid of X0 (``grid`` points on each axis wider than 1e-2, the midpoint on the
        eps axes) plus ``random`` uniform samples."""
        if model not in ("poly", "full"):
            raise ModelError(f"model={model!r}; expected 'poly' or 'full'")
        counts = [grid if hi - lo > 1e-2 else 1 for lo, hi in self.X0]
        X0 = grid_samples(self.X0, counts)
        if random:
            X0 = np.hstack([X0, random_samples(self.X0, random, seed=seed)])
        return monte_carlo(self.poly_model if model == "poly" else self.full_model, X0, step=step)

    def describe(self) -> dict:
        """JSON-ready summary: models, fit errors, stiffness, the paper's values."""
        return {
            "case": self.case,
            "controller": self.controller,
            "problem": self.problem.name,
            "horizon_s": self.horizon,
            "command_rad": self.command,
            "states": [str(s) for s in self.symbols],
            "X": self.X.tolist(),
            "X0": self.X0.tolist(),
            "model_source": self.model_source,
            "full_model": self.full_model.name,
            "poly_model": self.poly_model.name,
            "cells": [
                {
                    "name": c.name,
                    "region": [str(g) for g in c.region],
                    "fit_max_error": [r.max_error for r in c.plant_fit.rows],
                    "fit_rms_error": [r.rms_error for r in c.plant_fit.rows],
                    "fit_max_abs_value": [r.max_abs_value for r in c.plant_fit.rows],
                    "reference_max_error": (list(c.reference.max_error) if c.reference else None),
                }
                for c in self.cells
            ],
            "normalised_max_coefficient": dict(self.stiffness),
            "paper": {
                "bounds": dict(self.paper.bounds),
                "cpu_seconds": dict(self.paper.cpu_seconds),
                "monte_carlo_max": self.paper.monte_carlo_max,
            },
            "options": {
                f: repr(getattr(self.options, f)) for f in self.options.__dataclass_fields__
            },
        }


SIDESLIP_DEG = (15 * DEG, 0.1 * DEG)  # the case-3 law beta = 15 alpha + 0.1 read in degrees


def case_name(case: int, controller: str, *, options: F16Options = DEFAULT_OPTIONS,
              eint_bound: float = 10.0, anchor_equilibrium: bool = False) -> str:
    """``f16-case{case}-{controller}`` plus a suffix for each variant the commands
    expose (so that variants never share a certificate name): ``-anchored``,
    ``-sideslip-deg`` (or ``-sideslip`` for another law), ``-eint{N}``. Other
    F16Options fields are not in the name: the problem hash tells them apart."""
    parts = [f"f16-case{case}-{controller}"]
    if anchor_equilibrium:
        parts.append("anchored")
    if case == 3 and tuple(options.sideslip) != tuple(DEFAULT_OPTIONS.sideslip):
        parts.append("sideslip-deg" if tuple(options.sideslip) == SIDESLIP_DEG else "sideslip")
    if eint_bound != 10.0:
        parts.append(f"eint{eint_bound:g}")
    return "-".join(parts)


def variant_kwargs(tokens) -> dict:
    """build_case keyword arguments from variant tokens (manifest sources
    ``f16:CASE:CONTROLLER:TOKEN...``): ``anchored``, ``sideslip-deg``, ``eint=N``
    (:meth:`Variant.from_tokens` then :meth:`Variant.kwargs`)."""
    return Variant.from_tokens(tokens).kwargs()


def _boxes(controller: str, eps: float, w_bound: float,
           eint_bound: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    X = [(-eint_bound * DEG, eint_bound * DEG), (-30 * DEG, 30 * DEG), (-50 * DEG, 50 * DEG)]
    X0 = [(-eps, eps), (-10 * DEG, 10 * DEG), (-10 * DEG, 10 * DEG)]
    if controller == "mrac":
        X.append((-w_bound, w_bound))
        X0.append((-eps, eps))
    return np.array(X), np.array(X0)


def fit_reference(
    cl: ClosedLoop, interval: tuple[float, float], degree: int, n: int = 400
) -> ReferenceFit:
    """Least-squares polynomial of degree ``degree`` in t for each component of
    the exact x_r(t) on ``interval`` (Chebyshev nodes); max error on a 4n grid."""
    x_r = reference_state(cl.base, cl.scenario.command)
    a, b = interval
    nodes = (a + b) / 2 - (b - a) / 2 * np.cos(np.pi * (np.arange(n) + 0.5) / n)
    Y = np.array([x_r(s) for s in nodes]).T
    check = np.linspace(a, b, 4 * n)
    Yc = np.array([x_r(s) for s in check]).T
    u = (T_SYM - (a + b) / 2) / ((b - a) / 2)
    polys, errs = [], []
    for i in range(3):
        c = np.polynomial.chebyshev.chebfit((nodes - (a + b) / 2) / ((b - a) / 2), Y[i], degree)
        val = np.polynomial.chebyshev.chebval((check - (a + b) / 2) / ((b - a) / 2), c)
        errs.append(float(np.max(np.abs(val - Yc[i]))))
        expr = sum(sp.Float(ck) * sp.chebyshevt(k, u) for k, ck in enumerate(c))
        polys.append(sp.expand(expr))
    return ReferenceFit(interval=(a, b), polynomials=tuple(polys), max_error=tuple(errs))


def _stiffness(problem: Problem) -> dict[str, float]:
    """Max |coefficient| of each normalised row ``(T / s_i) f_i(T tau, c + s z)`` over cells."""
    names = problem.normalized.state_names
    out = {n: 0.0 for n in names}
    for cell in problem.normalized.cells:
        for n, p in zip(names, cell.dynamics_float):
            out[n] = max(out[n], float(np.max(np.abs(p.coefs))) if len(p.coefs) else 0.0)
    return out


def build_case(
    case: int,
    controller: str,
    *,
    options: F16Options = DEFAULT_OPTIONS,
    fit_degree: int = 3,
    reference_degree: int = 1,
    eps: float = 1e-3,
    w_bound: float = 30.0,
    eint_bound: float = 10.0,
    check_points: int = 50_000,
    anchor_equilibrium: bool = False,
    refit: bool = False,
    **law_kwargs,
) -> CaseSpec:
    """Case ``case`` (1, 2, 3) for ``controller`` ("lqr" or "mrac"), from committed data.

    The variants that have committed certificates (defaults, ``anchor_equilibrium``,
    the case-3 ``sideslip-deg`` / ``eint_bound=20`` variant; see
    :data:`sosvv.f16.data.VARIANTS`) are read from the exact data files in
    ``sosvv/f16/data/``: the problem is the same, bit for bit, on every machine.
    Any other choice of options (or ``refit=True``) fits the model now with
    :func:`fit_case`, whose last bits depend on this machine's BLAS;
    ``CaseSpec.model_source`` says which ("data FILE" or "fitted on this machine").
    ``check_points`` only matters for a fit (the data files carry their sampled errors).
    """
    from .data import VARIANTS, has_data, load

    name = case_name(case, controller, options=options, eint_bound=eint_bound,
                     anchor_equilibrium=anchor_equilibrium)
    v = VARIANTS.get(name)
    standard = (
        not refit and v is not None and v[0] == case and v[1] == controller
        and fit_degree == 3 and reference_degree == 1 and eps == 1e-3 and w_bound == 30.0
        and not law_kwargs and has_data(name)
    )
    if standard:
        kw = variant_kwargs(v[2])
        standard = (options == kw.get("options", DEFAULT_OPTIONS)
                    and float(eint_bound) == float(kw.get("eint_bound", 10.0))
                    and bool(anchor_equilibrium) == bool(kw.get("anchor_equilibrium", False)))
    if not standard:
        return fit_case(case, controller, options=options, fit_degree=fit_degree,
                        reference_degree=reference_degree, eps=eps, w_bound=w_bound,
                        eint_bound=eint_bound, check_points=check_points,
                        anchor_equilibrium=anchor_equilibrium, **law_kwargs)
    data = load(name)
    problem = data.problem
    sc = scenario(case)
    cl = closed_loop(controller, sc, options)
    syms = cl.symbols
    if [str(s) for s in problem.symbols] != [str(s) for s in syms]:
        raise ModelError(f"{name}: data file states {problem.symbols} are not the loop's {syms}")
    X = np.array([[float(b) for b in problem.bounds[s]] for s in problem.symbols])
    X0 = np.array([[float(b) for b in problem.X0.bounds[s]] for s in problem.symbols])
    recs = data.model.get("cells", [])
    if len(recs) != len(problem.cells):
        raise ModelError(f"{name}: [model] records {len(recs)} cells, the problem has "
                         f"{len(problem.cells)}")
    source = data.model.get("source", "?")
    cells = []
    for c, rec in zip(problem.cells, recs):
        dyn = tuple(sp.sympify(f) for f in c.dynamics)
        rows = tuple(
            RowFit(polynomial=dyn[1 + k], max_error=float(rec["max_error"][k]),
                   rms_error=float(rec["rms_error"][k]),
                   max_abs_value=float(rec["max_abs_value"][k]),
                   argmax_error=tuple(float(x) for x in rec["argmax_error"][k]))
            for k in range(2)
        )
        pf = PolynomialFit(source=source, symbols=tuple(syms),
                           box=np.array(rec["fit_box"], dtype=float), degree=3, rows=rows,
                           n_fit_points=int(rec["fit_points"]),
                           n_check_points=int(rec["check_points"]))
        ref = None
        if "reference" in rec:
            ref = ReferenceFit(interval=tuple(float(x) for x in rec["reference_interval"]),
                               polynomials=tuple(sp.sympify(e, locals={"t": T_SYM})
                                                 for e in rec["reference"]),
                               max_error=tuple(float(x) for x in rec["reference_max_error"]))
        cells.append(CellModel(name=c.name, region=tuple(sp.sympify(g) for g in c.region),
                               dynamics=dyn, plant_fit=pf, reference=ref))
    return _assemble(case, controller, cl, options, problem, cells, X, X0,
                     f"data {data_path_name(name)}")


def data_path_name(name: str) -> str:
    """The committed data file of ``name``, as a repository path."""
    from .data import data_path

    return f"sosvv/f16/data/{data_path(name).name}"


def fit_case(
    case: int,
    controller: str,
    *,
    options: F16Options = DEFAULT_OPTIONS,
    fit_degree: int = 3,
    reference_degree: int = 1,
    eps: float = 1e-3,
    w_bound: float = 30.0,
    eint_bound: float = 10.0,
    check_points: int = 50_000,
    anchor_equilibrium: bool = False,
    **law_kwargs,
) -> CaseSpec:
    """Fit case ``case`` (1, 2, 3) for ``controller`` ("lqr" or "mrac") on this machine.

    This is the floating-point step (least squares, LQR gains, trim): its last bits
    depend on the BLAS kernel that runs it. :func:`build_case` reads the committed
    result from data instead; this function is what ``sosvv f16-refit`` compares
    with the data.

    Parameters
    ----------
    fit_degree : total degree of the LS fits of the alpha' and q' rows (default 3).
    reference_degree : degree in t of the case-3 fits of x_r(t) per time cell
        (default 1: keeps the MRAC field at degree 3, so order 1 exists, as in the
        paper's Table III; degree k gives the W row degree 2k + 1).
    eps : half-width of X0 in e_int and W (the paper's epsilon << 1).
    w_bound : half-width of the W box (paper: 30).
    eint_bound : half-width of the e_int box in deg s (paper: 10; case 3's
        tracking equilibrium sits at e_int = -9 deg s, next to that edge).
    anchor_equilibrium : fit every cell that contains the trim point with the
        constraint f(0) = f_full(0), so the polynomial model keeps the
        equilibrium exactly (needed for Lyapunov certificates; default False
        keeps the plain least-squares fit the reproduction table used)
    law_kwargs : MRAC parameters passed to :func:`~sosvv.f16.controllers.mrac_law`
        (gamma, k_e, k_w, recovery_sign).
    """
    if controller not in CONTROLLERS:
        raise ModelError(f"controller={controller!r}; expected one of {CONTROLLERS}")
    sc = scenario(case)
    cl = closed_loop(controller, sc, options, **law_kwargs)
    syms = cl.symbols
    n = len(syms)
    if not (np.isfinite(eint_bound) and eint_bound > 0):
        raise ModelError(f"eint_bound={eint_bound!r}: the e_int half-width must be a positive "
                         "number of deg s")
    X, X0 = _boxes(controller, eps, w_bound, eint_bound)
    T = 30.0 if case == 3 else 10.0
    amp, hw = options.disturbance_amplitude, options.disturbance_halfwidth

    def plant_rows(d: float):
        # alpha', q' of the full model (saturated, exact trig) with a fixed disturbance.
        def f(Xs: np.ndarray) -> np.ndarray:
            x = Xs[:3]
            W = Xs[3] if n == 4 else 0.0
            rows = cl.field(
                0.0,
                x,
                W,
                d,
                (0.0, 0.0, 0.0),
                backend=NumpyBackend,
                clip=elevator_clip(options, "numpy"),
            )
            return np.array(
                [np.broadcast_to(rows[1], Xs.shape[1:]), np.broadcast_to(rows[2], Xs.shape[1:])]
            )

        return f

    # Cells: (name, region, alpha sub-interval, disturbance, time interval).
    a_lo, a_hi = X[1]
    if case == 2:
        layout = [
            ("alpha<-hw", [-hw - ALPHA_SYM], (a_lo, -hw), 0.0, None),
            ("|alpha|<=hw", [hw**2 - ALPHA_SYM**2], (-hw, hw), amp, None),
            ("alpha>hw", [ALPHA_SYM - hw], (hw, a_hi), 0.0, None),
        ]
    elif case == 3 and controller == "mrac":
        tp = TIME_PARTITION
        layout = [
            (
                f"t in [{tp[j]:g}, {tp[j + 1]:g}]",
                [(T_SYM - tp[j]) * (tp[j + 1] - T_SYM)],
                (a_lo, a_hi),
                0.0,
                (tp[j], tp[j + 1]),
            )
            for j in range(3)
        ]
    else:
        # Case 3 LQR: x_r does not enter the LQR loop, so the time cells coincide: one cell.
        layout = [("all", [], (a_lo, a_hi), 0.0, None)]

    source = _source(options)
    cells, fit_cache = [], {}
    for name, region, (lo, hi), d, tint in layout:
        box = X.copy()
        box[1] = (lo, hi)
        key = (lo, hi, d)
        if key not in fit_cache:
            inside = anchor_equilibrium and all(b[0] <= 0.0 <= b[1] for b in box)
            fit_cache[key] = fit_rows(
                plant_rows(d), box, fit_degree, syms, source=source, check_points=check_points,
                anchor=np.zeros(box.shape[0]) if inside else None,
            )
        pf = fit_cache[key]
        ref = fit_reference(cl, tint, reference_degree) if tint is not None else None
        x_ref = ref.polynomials if ref is not None else (0, 0, 0)
        exact = cl.sympy_field(disturbance_on=d != 0.0, x_ref=x_ref, saturate=False)
        dyn = (sp.expand(exact[0]), pf.rows[0].polynomial, pf.rows[1].polynomial)
        if n == 4:
            dyn = dyn + (sp.expand(exact[3]),)
        cells.append(
            CellModel(name=name, region=tuple(region), dynamics=dyn, plant_fit=pf, reference=ref)
        )

    units = ("rad s", "rad", "rad/s", "1")
    r = sc.command
    problem = Problem(
        name=case_name(case, controller, options=options, eint_bound=eint_bound,
                       anchor_equilibrium=anchor_equilibrium),
        states=[State(s, u) for s, u in zip(syms, units)],
        time=T_SYM,
        horizon=T,
        cells=[Cell(dynamics=list(c.dynamics), region=list(c.region), name=c.name) for c in cells],
        X=Box({s: (float(lo), float(hi)) for s, (lo, hi) in zip(syms, X)}),
        X0=Box({s: (float(lo), float(hi)) for s, (lo, hi) in zip(syms, X0)}),
        terminal_cost=(r - ALPHA_SYM) ** 2,
    )
    return _assemble(case, controller, cl, options, problem, cells, X, X0,
                     "fitted on this machine")


def _source(options: F16Options) -> str:
    """What the polynomial model approximates (the full model's options), in words."""
    limit = ("none" if options.elevator_limit is None
             else f"{options.elevator_limit / DEG:g} deg")
    return f"full model ({options.trig} trig, elevator {options.elevator}, limit {limit})"


def _assemble(case, controller, cl, options, problem, cells, X, X0, model_source) -> CaseSpec:
    syms = cl.symbols
    n = len(syms)
    T = float(problem.horizon)
    r = cl.scenario.command
    full_f = cl.numpy_field()
    source = _source(options)

    def cost(XT: np.ndarray) -> np.ndarray:
        return (r - XT[1]) ** 2

    poly_f = _poly_field(cells, syms, case, controller)
    stiff_row = 3 if n == 4 else None
    full_model = SimModel(
        name=source, field=full_f, horizon=T, box=X, cost=cost, stiff_row=stiff_row
    )
    poly_model = SimModel(
        name=f"poly deg {cells[0].plant_fit.degree} LS fit of {source}",
        field=poly_f,
        horizon=T,
        box=X,
        cost=cost,
        stiff_row=stiff_row,
    )
    return CaseSpec(
        case=case,
        controller=controller,
        problem=problem,
        closed_loop=cl,
        full_model=full_model,
        poly_model=poly_model,
        cells=tuple(cells),
        X=X,
        X0=X0,
        horizon=T,
        command=r,
        paper=PAPER[(case, controller)],
        stiffness=MappingProxyType(_stiffness(problem)),
        options=options,
        model_source=model_source,
    )


def _poly_field(cells, syms, case, controller):
    """Vectorised evaluation of the piecewise polynomial model (the Problem's dynamics).

    A state belongs to the first cell whose region constraints all hold (g >= 0);
    on a shared boundary the earlier cell's field is used, and a point in no
    cell (rounding past the last time cell) gets the least-violated cell's.
    """
    args = (T_SYM,) + tuple(syms)
    funs = [sp.lambdify(args, list(c.dynamics), "numpy") for c in cells]
    regions = [[sp.lambdify(args, g, "numpy") for g in c.region] for c in cells]

    def rows(fun, t, X):
        return np.array([np.broadcast_to(v, X.shape[1:]) for v in fun(t, *X)], dtype=float)

    if len(cells) == 1 and not cells[0].region:
        return lambda t, X: rows(funs[0], t, X)

    def f(t: float, X: np.ndarray) -> np.ndarray:
        out = np.full_like(X, np.nan)
        free = np.ones(X.shape[1], dtype=bool)
        worst = []  # per cell, the most violated region constraint
        for fun, gs in zip(funs, regions):
            low = np.full(X.shape[1], np.inf)
            for g in gs:
                low = np.minimum(low, np.broadcast_to(g(t, *X), low.shape))
            worst.append(low)
            mask = free & (low >= 0)
            if mask.any():
                out[:, mask] = rows(fun, t, X[:, mask])
                free &= ~mask
        if free.any():
            # in no cell: only by rounding at a cell edge, e.g. t = 30.000000000000004
            # on the last RK4 stage; use the cell whose region is violated least
            near = np.argmax(np.array(worst)[:, free], axis=0)
            idx = np.flatnonzero(free)
            for k in np.unique(near):
                cols = idx[near == k]
                out[:, cols] = rows(funs[k], t, X[:, cols])
        return out

    return f


__all__ = [
    "CASES",
    "Variant",
    "CONTROLLERS",
    "PAPER",
    "PAPER_THRESHOLD",
    "TIME_PARTITION",
    "CaseSpec",
    "CellModel",
    "PaperValues",
    "ReferenceFit",
    "build_case",
    "fit_case",
    "fit_reference",
    "scenario",
]
