"""Case 1 with an uncertain control effectiveness: Lambda in [lo, hi] as a state.

The paper solves case 1 at Lambda = 1 and cases 2-3 at Lambda = 0.4, one value
each. Here Lambda becomes a state with zero dynamics over its interval (in X
and in X0), and the closed-loop vector field is fitted over the extended box
(x, Lambda), so one certificate covers every effectiveness in the interval:
"for every Lambda in [lo, hi] and every x(0) in X0 whose trajectory stays in
X, J <= gamma". The fit is the same least-squares polynomial model as
:func:`~sosvv.f16.cases.build_case` (degree 3 by default), now with Lambda
as a fitted coordinate; its sampled error is returned with the problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..model import Box, Cell, Problem, State
from .cases import ALPHA_SYM, T_SYM, _boxes, scenario
from .controllers import closed_loop, elevator_clip
from .fit import fit_rows
from .plant import DEFAULT_OPTIONS, NumpyBackend

LAMBDA_SYM = sp.Symbol("Lambda")


def effectiveness_interval_case(lam=(0.4, 1.0), *, controller: str = "lqr", fit_degree: int = 3,
                                eps: float = 1e-3, options=DEFAULT_OPTIONS, check_points: int = 20_000):
    """Case 1 (r = 0, no disturbance, T = 10 s) for every Lambda in ``lam``.

    Returns ``(problem, fit)``; ``fit.rows[k].max_error`` is the sampled fit error.
    """
    lo, hi = (float(v) for v in lam)
    if not 0 < lo < hi:
        raise ModelError(f"Lambda interval must satisfy 0 < lo < hi, got {lam!r}")
    if controller != "lqr":
        raise ModelError("the effectiveness-interval case is built for the LQR loop")
    base_sc = scenario(1)
    cl = closed_loop(controller, base_sc, options)
    syms = cl.symbols
    X, X0 = _boxes(controller, eps, 30.0)
    clip = elevator_clip(options, "numpy")

    def rows(Xs: np.ndarray) -> np.ndarray:
        # the full model's alpha', q' at each sample's own Lambda (last coordinate)
        # the closed loop is elementwise in the effectiveness: pass the whole sample row
        clk = dataclasses.replace(cl, scenario=dataclasses.replace(base_sc, effectiveness=Xs[3]))
        r = clk.field(0.0, Xs[:3], 0.0, 0.0, (0.0, 0.0, 0.0), backend=NumpyBackend, clip=clip)
        return np.array([np.broadcast_to(r[1], Xs.shape[1:]), np.broadcast_to(r[2], Xs.shape[1:])])

    box = np.vstack([X, [[lo, hi]]])
    fsyms = tuple(syms) + (LAMBDA_SYM,)
    fit = fit_rows(rows, box, fit_degree, fsyms, source="full model, Lambda fitted as a coordinate",
                   check_points=check_points)
    exact = cl.sympy_field(disturbance_on=False, x_ref=(0, 0, 0), saturate=False)
    dyn = [sp.expand(exact[0]), fit.rows[0].polynomial, fit.rows[1].polynomial]
    units = ("rad s", "rad", "rad/s")
    problem = Problem(
        name=f"f16-case1-lqr-Lambda{lo:g}-{hi:g}",
        states=[State(s, u) for s, u in zip(syms, units)],
        time=T_SYM, horizon=10.0, cells=[Cell(dynamics=dyn, name="all")],
        X=Box({s: (float(a), float(b)) for s, (a, b) in zip(syms, X)}),
        X0=Box({s: (float(a), float(b)) for s, (a, b) in zip(syms, X0)}),
        terminal_cost=ALPHA_SYM ** 2, parameters={LAMBDA_SYM: (lo, hi)},
    )
    return problem, fit
