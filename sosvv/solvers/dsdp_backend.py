"""DSDP 5.8 (permissive; Debian ``dsdp``, binary ``dsdp5``) as a subprocess on an SDPA file.

DSDP is a dual-scaling method: its iterates keep the dual slack
``S = C - sum A_i y_i`` strictly positive definite, with y free, and recover the
primal matrix X at the end. In sosvv's layout (:mod:`sosvv.solvers.sdpafile`)
DSDP's y are (minus) the moments and X holds the Gram blocks.

Free variables are **eliminated** by default (``free="eliminate"``,
:class:`~sosvv.solvers.reductions.FreeElimination`, applied in
:func:`sosvv.solvers.base.solve`): with a split (``free="native"``), the moment
side's equalities ``A_f'y = c_f`` become pairs of LP inequalities whose slacks
must both vanish, the dual set has no interior, and DSDP cannot keep S positive
definite. Measured with the split: cubic1d d=2 stopped at 0.9885 against
gamma* = 1 (primal infeasibility 1.2), cubic4 d=3 at 0.04893 against 0.05328,
both *below* gamma* and reported as converged. After elimination (m -> m - rank
A_f) the moments satisfy the identities exactly by construction and DSDP's y is
interior. ``free="native"`` is kept only to reproduce that failure.

Run: ``dsdp5 problem.dat-s -save solution.sol -print 1 -gaptol ...`` in a
temporary directory; the ``-save`` file (``%.22e``) is read back; CPU seconds and
peak memory are the child's (``os.wait4``); ``verbose=True`` (``--log``)
streams DSDP's iteration lines.

Settings: DSDP's options ``gaptol`` (1e-9 here; DSDP's default 1e-6 stops about
1e-6 off), ``maxit`` (200), ``penalty`` (1e10), ``boundy`` (1e7), ``r0``,
``zbar``, ``mu0``, ``rho``, ``drho``, ``reuse``, ``pnormtol``; ``threads``
(OMP_NUM_THREADS of the child), ``row_scaling`` (True: each identity divided by its
norm, :class:`~sosvv.solvers.reductions.RowScaling`, as for CSDP); ``free``
('eliminate' | 'native', every back-end's setting).

Statuses, from DSDP's final message (its "dual" is the moment side, its "primal"
the SOS program) and the primal residual ``r = |A x - b|_inf / (1 + |b|_inf)``
of the returned x measured here (DSDP's X is computed after the dual
converges and can be less accurate than its y):

=========================================  ========================================
DSDP says                                  Status
=========================================  ========================================
Converged, r <= 1e-7                       OPTIMAL
Converged, r <= 1e-4; or small steps /     ALMOST_OPTIMAL
small gap with relative gap <= 1e-6
and r <= 1e-4
Converged or small steps otherwise         NUMERICAL_ERROR (last iterate)
Maximum Number of Iterations               ITERATION_LIMIT (last iterate)
Dual Unbounded, Primal Infeasible          PRIMAL_INFEASIBLE (no SOS certificate)
Primal Unbounded, Dual Infeasible          DUAL_INFEASIBLE (SOS objective unbounded)
(either after "Converged.", which DSDP also prints then: infeasibility wins)
Dual Objective Exceeded its Bound,         NUMERICAL_ERROR
Indefinite Schur Complement
Infeasible Starting Point, no message      FAILED
=========================================  ========================================

None of these is a proof; the returned x still has to pass the checker.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile

import numpy as np

from ..conic import ConicProgram
from ..errors import SolverError
from .base import Backend, BackendResult, Status, register
from .csdp_backend import threads_env
from .log import run_binary
from .reductions import Chain, FreeSplit, RowScaling
from .sdpafile import read_solution, write_sdpa, x_from_blocks

BINARY = "dsdp5"
INSTALL_HINT = "apt-get install dsdp (Debian/Ubuntu; provides the `dsdp5` binary)"

_FLOAT = {"gaptol", "penalty", "boundy", "r0", "zbar", "mu0", "rho", "pnormtol"}
_INT = {"maxit", "drho", "reuse"}
_OWN = {"threads", "row_scaling"}
SETTINGS = frozenset(_FLOAT | _INT | _OWN)
DEFAULTS = {"gaptol": 1e-9}


def map_status(message: str, residual: float, rel_gap: float) -> Status:
    """DSDP's final message(s), the primal residual ``r = |A x - b|_inf / (1 + |b|_inf)`` and
    the relative gap ``|c'x - b'y| / max(1, |c'x|, |b'y|)`` -> :class:`Status` (the table of
    the module docstring: infeasibility wins over "Converged")."""
    msg = message.lower()
    if "dual unbounded" in msg:
        return Status.PRIMAL_INFEASIBLE
    if "primal unbounded" in msg:
        return Status.DUAL_INFEASIBLE
    if "maximum number of iterations" in msg:
        return Status.ITERATION_LIMIT
    if "converged" in msg or "small steps" in msg:
        if not np.isfinite(residual):
            return Status.NUMERICAL_ERROR
        if "converged" in msg and residual <= 1e-7:
            return Status.OPTIMAL
        if residual <= 1e-4 and ("converged" in msg or (np.isfinite(rel_gap) and rel_gap <= 1e-6)):
            return Status.ALMOST_OPTIMAL
        return Status.NUMERICAL_ERROR
    if "exceeded its bound" in msg or "indefinite schur" in msg:
        return Status.NUMERICAL_ERROR
    return Status.FAILED


def _args(settings: dict) -> list:
    out = []
    opts = {**DEFAULTS, **{k: v for k, v in settings.items() if k in _FLOAT | _INT}}
    for key, val in opts.items():
        if key in _FLOAT:
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not np.isfinite(val):
                raise SolverError(f"dsdp: setting {key} must be a finite number, got {val!r}")
            out += [f"-{key}", repr(float(val))]
        else:
            if isinstance(val, bool) or not isinstance(val, int) or val < 0:
                raise SolverError(f"dsdp: setting {key} must be an integer >= 0, got {val!r}")
            out += [f"-{key}", str(val)]
    return out


def version() -> str:
    """The installed DSDP's version (from ``dsdp5 -v``), "5.8" if it prints none, "unknown"
    if it is not installed or does not run."""
    exe = shutil.which(BINARY)
    if exe is None:
        return "unknown"
    try:
        out = subprocess.run([exe, "-v"], capture_output=True, text=True, timeout=10)
        text = out.stdout + out.stderr
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    mm = re.search(r"([0-9]+\.[0-9]+(?:\.[0-9]+)?)", text)
    return mm.group(1) if mm else "5.8"


_MESSAGES = ("DSDP Converged", "DSDP Terminated", "DSDP Dual Unbounded", "DSDP Primal Unbounded")


def _run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
    exe = shutil.which(BINARY)
    args = _args(settings)
    env = threads_env(settings, "dsdp")
    row_scaling = bool(settings.get("row_scaling", True))
    # free variables: eliminated before (base.solve) or split by write_sdpa
    m2 = program.A.shape[0]
    rows = RowScaling(program, None if row_scaling else np.ones(m2))
    red = Chain(rows, FreeSplit(rows.reduced))  # the file has no free variables
    with tempfile.TemporaryDirectory(prefix="sosvv-dsdp-") as tmp:
        prob, sol = os.path.join(tmp, "problem.dat-s"), os.path.join(tmp, "solution.sol")
        layout = write_sdpa(red.reduced, prob)
        cmd = [exe, prob, "-save", sol, "-print", "1", *args]
        code, log, cpu, peak = run_binary(cmd, tmp, verbose, env)
        # DSDP prints "DSDP Converged." and then, on an infeasible program, a second
        # line naming it: all of them are kept (map_status reads infeasibility first)
        msg = " ".join(ln.strip() for ln in log.splitlines() if ln.strip().startswith(_MESSAGES))
        try:
            xfile, mats = read_solution(sol, m2, layout["structs"])
        except (OSError, ValueError) as e:
            tail = " | ".join(log.strip().splitlines()[-3:])
            raise SolverError(f"dsdp5 exited with code {code} and no usable solution file ({e}): "
                              f"{msg or tail}") from None
    if 2 not in mats:
        raise SolverError(f"dsdp5: the solution file has no primal matrix ({msg})")
    # the file's x is minus the moments of the reduced program (sdpafile)
    x, y = red.invert(x_from_blocks(red.reduced, mats[2]), -xfile)
    res = program.A @ x - program.b
    residual = float(np.abs(res).max(initial=0.0) / (1.0 + np.abs(program.b).max(initial=0.0)))
    pobj, dobj = float(program.c @ x), float(program.b @ y)
    rel_gap = abs(pobj - dobj) / max(1.0, abs(pobj), abs(dobj))
    status = map_status(msg, residual, rel_gap)
    if not status.has_iterate:
        pobj = dobj = float("nan")
    iters = [int(mm.group(1)) for mm in re.finditer(r"^(\d+)\s+[-+0-9.eE]+\s+[-+0-9.eE]+", log, re.M)]
    return BackendResult(
        status=status, x=x, y=y, primal_objective=pobj, dual_objective=dobj,
        solver="dsdp", solver_version=version(), iterations=max(iters, default=0),
        raw_status=msg, log=log,
        info={"exit_code": code, "message": msg, "primal_residual": residual,
              "relative_gap": rel_gap, "row_scaling": row_scaling,
              "free_variables": "split (LP block)" if program.cones.free else "none",
              "child_cpu_seconds": cpu, "child_peak_rss_mb": peak},
    )


register(Backend(
    name="dsdp",
    module="",
    binary=BINARY,
    install_hint=INSTALL_HINT,
    run=_run,
    settings=SETTINGS,
    free_default="eliminate",
    elimination_threshold=1.0,  # see sosvv.solvers.reductions.PIVOT_THRESHOLD
    description="DSDP dual-scaling interior point (permissive), subprocess; free variables eliminated",
))
