"""Clarabel (Apache-2.0), direct sparse interface.

Clarabel's form is ``min q'u s.t. G u + s = h, s in C``. Two routes, each a
reduction of :mod:`sosvv.solvers.reductions` (the program in Clarabel's form and
the map of Clarabel's (u, z) back to (x, y)):

- ``form="sos"`` (default, :class:`~sosvv.solvers.reductions.SlackForm`): u = x
  (the SOS variables): rows ``A x + s = b`` in the zero cone, then
  ``-x_K + s = 0`` in K (one row per cone entry); ``y = -z_{1..m}``.
- ``form="moment"`` (:class:`~sosvv.solvers.reductions.MomentDualisation`):
  u = y (the moments): ``A' y + s = c`` with s in ``{0}^f x K``, objective
  ``-b'y``. Clarabel's dual variable z is then x.

Both give x (Gram matrices, v, gamma) and y (moments). Clarabel stores a dense
(N(N+1)/2)^2 block per N x N cone in its KKT system: memory grows as N^4
(about 52 bytes x sum over cones of (N(N+1)/2)^2, measured), so it is the
back-end for small orders; use SDPA beyond Gram size ~100.

Settings: Clarabel's own (``tol_gap_abs``, ``max_iter``, ...; see
``_CLARABEL_SETTINGS``), ``form`` and ``preset``: ``"accurate"`` (the default,
``DEFAULT_PRESET``) sets ``tol_gap_abs = tol_gap_rel = tol_feas = 1e-12``,
``"default"`` keeps Clarabel's own tolerances (1e-8). Explicit settings override
the preset. An accurate solve that stops short (``AlmostSolved``) is reported
OPTIMAL when it still meets Clarabel's own 1e-8 (``raw_status`` keeps what
Clarabel said); when it does not, and no preset was named, the program is
solved again with preset ``default`` and that answer is kept if it converged
(``info["fallback"]`` says so). Measured (``benchmarks/certify_near_gamma.py``, issue 12): at
Clarabel's defaults the bound stops 2e-6 ... 7e-6 above the peers' value and
the first solve's Gram matrices leave a residual the certificate cannot absorb
near gamma*; the accurate preset costs a few more iterations.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..conic import ConicProgram
from ..errors import SolverError, UnknownOptionError
from .base import Backend, BackendResult, Status, register
from .log import capture_fd1 as _capture_fd1  # the name book/booktools.py wraps
from .reductions import ClarabelProgram, MomentDualisation, SlackForm

_STATUS = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.ALMOST_OPTIMAL,
    "PrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "AlmostPrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "DualInfeasible": Status.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": Status.DUAL_INFEASIBLE,
    "MaxIterations": Status.ITERATION_LIMIT,
    "MaxTime": Status.TIME_LIMIT,
    "NumericalError": Status.NUMERICAL_ERROR,
    "InsufficientProgress": Status.NUMERICAL_ERROR,
}

_OWN = {"form", "preset"}

# Tolerance presets (setting ``preset``); explicit settings override them.
PRESETS = {
    "default": {},
    "accurate": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12},
}
DEFAULT_PRESET = "accurate"
# Clarabel's own tol_gap_abs = tol_gap_rel = tol_feas: an "AlmostSolved" end of an accurate
# solve that still meets them is reported OPTIMAL (raw_status keeps "AlmostSolved")
DEFAULT_TOL = 1e-8
MARGIN_PRESET = "accurate"  # for the certification re-solves (program.meta["margin"])
_CLARABEL_SETTINGS = {
    "max_iter", "time_limit", "tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio",
    "equilibrate_enable", "direct_solve_method", "max_threads", "static_regularization_enable",
    "presolve_enable", "reduced_tol_gap_abs", "reduced_tol_gap_rel", "reduced_tol_feas",
    "chordal_decomposition_enable",
}


def _cones(clarabel, form: ClarabelProgram):
    out = []
    if form.zero:
        out.append(clarabel.ZeroConeT(form.zero))
    if form.nonneg:
        out.append(clarabel.NonnegativeConeT(form.nonneg))
    out += [clarabel.PSDTriangleConeT(n) for n in form.psd]
    return out


def _run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
    import clarabel

    given = dict(settings)
    form = settings.pop("form", "sos")
    if form not in ("sos", "moment"):
        raise SolverError(f"clarabel: form must be 'sos' or 'moment', got {form!r}")
    preset = settings.pop("preset", MARGIN_PRESET if "margin" in program.meta else DEFAULT_PRESET)
    if preset not in PRESETS:
        raise SolverError(f"clarabel: preset must be one of {sorted(PRESETS)}, got {preset!r}")
    settings = {**PRESETS[preset], **settings}
    s = clarabel.DefaultSettings()
    s.verbose = True  # always collect the log; printed only when verbose
    s.max_threads = 2
    for k, v in settings.items():
        try:
            setattr(s, k, v)
        except (TypeError, ValueError, OverflowError) as exc:
            raise UnknownOptionError(f"clarabel setting {k!r}: bad value {v!r} ({exc})") from None
    # the program in Clarabel's form: u = x (SlackForm) or u = y (MomentDualisation)
    red = SlackForm(program) if form == "sos" else MomentDualisation(program)
    cp = red.reduced
    with _capture_fd1() as log:
        solver = clarabel.DefaultSolver(cp.P, cp.q, cp.G, cp.h, _cones(clarabel, cp), s)
        sol = solver.solve()
    text = log.getvalue()
    if verbose:
        print(text, end="")
    status = _STATUS.get(str(sol.status), Status.FAILED)
    if status is Status.ALMOST_OPTIMAL and preset != "default" and _meets_defaults(sol):
        status = Status.OPTIMAL  # stopped short of the preset, but within Clarabel's own 1e-8
    x, y = red.invert(np.array(sol.x), np.array(sol.z))
    if not status.has_iterate:
        pobj = dobj = float("nan")
    else:
        pobj, dobj = float(program.c @ x), float(program.b @ y)
    out = BackendResult(
        status=status, x=x, y=y, primal_objective=pobj, dual_objective=dobj,
        solver="clarabel", solver_version=clarabel.__version__, iterations=int(sol.iterations),
        raw_status=str(sol.status), log=text, info={"form": form, "preset": preset},
    )
    if status is not Status.OPTIMAL and "preset" not in given and preset != "default":
        # the default preset's last iterates went astray (Clarabel returns the last one):
        # solve again at Clarabel's own tolerances and keep that if it converged
        again = _run(program, {**given, "preset": "default"}, verbose)
        if again.status is Status.OPTIMAL:
            why = f"preset {preset} ended {sol.status}; re-solved with preset default"
            return dataclasses.replace(again, log=text + again.log,
                                       info={**again.info, "fallback": why})
    return out


def _meets_defaults(sol) -> bool:
    """The solution meets Clarabel's default tolerances (1e-8: residuals and relative gap)."""
    d = DEFAULT_TOL
    try:
        p, q = float(sol.obj_val), float(sol.obj_val_dual)
        gap = abs(p - q)
        return (float(sol.r_prim) <= d and float(sol.r_dual) <= d
                and (gap <= d or gap <= d * min(abs(p), abs(q))))
    except (TypeError, ValueError, AttributeError):
        return False


register(Backend(
    name="clarabel",
    module="clarabel",
    install_hint="pip install clarabel",
    run=_run,
    settings=frozenset(_OWN | _CLARABEL_SETTINGS),
    description="Clarabel interior point (Apache-2.0); default for small orders",
))


def check_setting(key, value) -> str | None:
    """Why ``value`` cannot be Clarabel setting ``key`` (None if it can, or if
    Clarabel is not installed); unknown keys are left to :func:`solve`."""
    if key == "preset":
        return None if value in PRESETS else f"preset must be one of {sorted(PRESETS)}"
    if key in _OWN:
        return None if value in ("sos", "moment") else "form must be 'sos' or 'moment'"
    try:
        import clarabel
    except ImportError:
        return None
    s = clarabel.DefaultSettings()
    if not hasattr(s, key):
        return None
    try:
        setattr(s, key, value)
    except (TypeError, ValueError, OverflowError) as exc:
        return str(exc)
    return None
