"""The same conic program through cvxpy (Apache-2.0), for any installed cvxpy solver.

The SOS program ``min c'x s.t. A x = b, x in K`` is written once, vectorised:

    x = [x_f ; x_l ; S_1 vec(Q_1) ; ... ; S_k vec(Q_k)]

with ``x_f`` a free Variable, ``x_l`` a nonnegative Variable, one
``Variable((n, n), PSD=True)`` per Gram block and ``S_k`` the sparse
selection that packs a column-major ``vec(Q)`` into svec (upper triangle
column by column, off-diagonals times sqrt 2: :mod:`sosvv.conic`). The
constraint is the single vector equality ``A @ x == b``.

Signs. cvxpy forms the Lagrangian of ``min f(x) s.t. g(x) == 0`` as
``f(x) + nu' g(x)`` with ``g = A x - b``; stationarity gives
``c + A' nu in K``, i.e. ``c - A'(-nu) in K``. The moments of sosvv's dual
``max b'y s.t. c - A'y in K`` are therefore ``y = -nu`` (the negated
``dual_value`` of the equality), so that ``b'y`` is the moment bound.

Settings: ``cvxpy_solver`` (any name in ``cvxpy.installed_solvers()``,
default ``"CLARABEL"``) and ``solver_options`` (a dict passed to
``Problem.solve`` as keywords, e.g. ``{"max_iter": 500}``).

Statuses: ``optimal`` -> OPTIMAL, ``optimal_inaccurate`` -> ALMOST_OPTIMAL,
``infeasible[_inaccurate]`` -> PRIMAL_INFEASIBLE (no SOS certificate),
``unbounded[_inaccurate]`` -> DUAL_INFEASIBLE, ``user_limit`` ->
ITERATION_LIMIT; cvxpy's ``SolverError`` (raised e.g. on iterates it judges
too inaccurate) -> FAILED with the message in ``log``/``info``. Note that
cvxpy canonicalises the program again and, for Schur-complement solvers,
may pass a larger (kernel) form than the direct back-ends (solvers.md):
use it for convenience and cross-checks, not for the largest orders.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time

import numpy as np
import scipy.sparse as sps

from ..conic import SQRT2, ConicProgram, svec_indices, svec_len
from ..errors import SolverError
from .base import Backend, BackendResult, Status, register
from .log import tee_fd1

SETTINGS = frozenset({"cvxpy_solver", "solver_options"})

_STATUS = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.ALMOST_OPTIMAL,
    "infeasible": Status.PRIMAL_INFEASIBLE,
    "infeasible_inaccurate": Status.PRIMAL_INFEASIBLE,
    "unbounded": Status.DUAL_INFEASIBLE,
    "unbounded_inaccurate": Status.DUAL_INFEASIBLE,
    "user_limit": Status.ITERATION_LIMIT,
}


def svec_selector(n: int) -> sps.csr_matrix:
    """S (n(n+1)/2 x n^2) with ``S @ vec(Q, order='F') = svec(Q)`` for symmetric Q."""
    i, j = svec_indices(n)
    w = np.where(i == j, 1.0, SQRT2)
    L = svec_len(n)
    return sps.csr_matrix((w, (np.arange(L), i + j * n)), shape=(L, n * n))


def build(program: ConicProgram):
    """The cvxpy model of ``program``: (problem, equality constraint, variables)."""
    import cvxpy as cp

    k = program.cones
    parts, variables = [], {}
    if k.free:
        variables["free"] = xf = cp.Variable(k.free, name="free")
        parts.append(xf)
    if k.nonneg:
        variables["nonneg"] = xl = cp.Variable(k.nonneg, nonneg=True, name="nonneg")
        parts.append(xl)
    grams = []
    for b, n in enumerate(k.psd):
        Q = cp.Variable((n, n), PSD=True, name=f"Q{b}")
        grams.append(Q)
        parts.append(svec_selector(n) @ cp.vec(Q, order="F"))
    variables["grams"] = grams
    x = cp.hstack(parts) if len(parts) > 1 else parts[0]
    eq = program.A @ x == program.b
    prob = cp.Problem(cp.Minimize(program.c @ x), [eq])
    return prob, eq, variables


def _primal(program: ConicProgram, variables) -> np.ndarray:
    from ..conic import svec

    out = []
    if "free" in variables:
        out.append(np.asarray(variables["free"].value, dtype=float).ravel())
    if "nonneg" in variables:
        out.append(np.asarray(variables["nonneg"].value, dtype=float).ravel())
    for Q in variables["grams"]:
        V = np.asarray(Q.value, dtype=float)
        out.append(svec(0.5 * (V + V.T)))
    return np.concatenate(out) if out else np.zeros(0)


@contextlib.contextmanager
def _cvxpy_log_to_stdout():
    """cvxpy logs through ``logging`` to stderr; send it to (captured) stdout."""
    logger = logging.getLogger("__cvxpy__")
    saved = [(h, h.stream) for h in logger.handlers if isinstance(h, logging.StreamHandler)]
    for h, _ in saved:
        h.setStream(sys.stdout)
    try:
        yield
    finally:
        for h, stream in saved:
            h.setStream(stream)


def _run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
    import cvxpy as cp

    name = str(settings.get("cvxpy_solver", "CLARABEL")).upper()
    if name not in cp.installed_solvers():
        raise SolverError(
            f"cvxpy: solver {name!r} is not installed for cvxpy; installed: {cp.installed_solvers()}"
        )
    opts = settings.get("solver_options", {}) or {}
    if not isinstance(opts, dict):
        raise SolverError(f"cvxpy: solver_options must be a dict, got {opts!r}")
    t0 = time.perf_counter()
    prob, eq, variables = build(program)
    build_s = time.perf_counter() - t0
    raw, message = "solver_error", ""
    with tee_fd1(verbose) as log, _cvxpy_log_to_stdout():
        try:
            prob.solve(solver=name, verbose=True, **opts)
            raw = str(prob.status)
        except cp.error.SolverError as e:
            message = str(e)
        except TypeError as e:  # an option the cvxpy solver does not take
            raise SolverError(f"cvxpy/{name}: {e}") from e
    text = log.getvalue() + (f"\ncvxpy SolverError: {message}\n" if message else "")
    status = _STATUS.get(raw, Status.FAILED)
    x = y = None
    pobj = dobj = float("nan")
    if status.has_iterate and eq.dual_value is not None:
        x = _primal(program, variables)
        y = -np.asarray(eq.dual_value, dtype=float).ravel()
        pobj, dobj = float(program.c @ x), float(program.b @ y)
    elif status in (Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE) and eq.dual_value is not None:
        y = -np.asarray(eq.dual_value, dtype=float).ravel()
    stats = prob.solver_stats
    return BackendResult(
        status=status, x=x, y=y, primal_objective=pobj, dual_objective=dobj,
        solver=f"cvxpy/{name}", solver_version=cp.__version__,
        iterations=getattr(stats, "num_iters", None) if stats is not None else None,
        raw_status=raw, log=text,
        info={
            "cvxpy_solver": name,
            "build_seconds": build_s,
            "compile_seconds": getattr(prob, "compilation_time", None),
            "solver_seconds": getattr(stats, "solve_time", None) if stats is not None else None,
            "error": message,
        },
    )


register(Backend(
    name="cvxpy",
    module="cvxpy",
    install_hint="pip install cvxpy (optional extra: pip install 'sosvv[cvxpy]')",
    run=_run,
    settings=SETTINGS,
    description="the same program modelled in cvxpy, solved by any cvxpy solver",
))
