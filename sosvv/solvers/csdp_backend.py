"""CSDP 6 (CPL/EPL; Debian ``coinor-csdp``, binary ``csdp``) as a subprocess on an SDPA file.

The program is written as an SDPA sparse file (:mod:`sosvv.solvers.sdpafile`
says how: Gram blocks = CSDP's primal X, one constraint per moment, moments =
minus CSDP's free y, free variables split in an LP block by default; with
``free="eliminate"`` they are removed before, :mod:`sosvv.solvers.reductions`:
measured 1.3-1.8x slower, since CSDP's Schur complement cost grows with the square
of the row density that the elimination raises, at the same accuracy,
benchmarks/results/solvers_forms.md), ``csdp problem.dat-s
solution.sol`` runs in a temporary directory holding ``param.csdp``, and the
solution file (``%.18e``, full double precision) is read back. CPU seconds and
peak memory are the child's own (``os.wait4``); ``SolverResult.cpu_seconds``
and ``peak_rss_mb`` include them (see :func:`sosvv.solvers.base.solve`).
``verbose=True`` (``--log``) streams CSDP's iteration lines as they come.

Free-column scaling (``free_scaling``, default True): with free variables split,
each free column of A is first scaled to unit norm
(:class:`~sosvv.solvers.reductions.FreeScaling`; without it CSDP stopped short on
the F-16 MRAC programs, whose free columns span 1 .. 6e7). Row scaling
(``row_scaling``, default True): then row i of ``A x = b`` is divided by its
Euclidean norm (:class:`~sosvv.solvers.reductions.RowScaling`, as in the SDPA and
DSDP adapters): the file holds ``(D A S, D b, S c)`` and the moments are ``y = D y'``.

Settings: CSDP's own ``param.csdp`` keys (``axtol``, ``atytol``, ``objtol``
(1e-8 each), ``pinftol``, ``dinftol`` (1e8), ``maxiter`` (100),
``minstepfrac``, ``maxstepfrac``, ``minstepp``, ``minstepd``, ``usexzgap``,
``tweakgap``, ``affine``, ``perturbobj`` (1), ``fastmode`` (0),
``printlevel`` (1)); ``threads`` (OMP_NUM_THREADS of the child; the
environment's by default); ``free_scaling``; ``row_scaling``; ``cost_scale`` (S > 0, default 1:
the file holds ``S c``, the moments read back are divided by S; CSDP's gap test is
``|gap| / (1 + |pobj| + |dobj|)``, absolute when the objective is tiny, and S moves it: the
F-16 margin re-solves, objective -lambda ~ -1e-7, reach lambda 1.1e-7 with S = 1e3 where S = 1
with objtol 1e-12 stopped at 3e-10); ``free`` (``native`` | ``eliminate``,
every back-end's setting).

Statuses (CSDP's exit code = its return code; CSDP's *primal* is the SOS
program, its *dual* the moment program):

====  ==========================================  =======================
code  CSDP's meaning                              Status
====  ==========================================  =======================
0     solved to full accuracy                     OPTIMAL
1     primal infeasible (y certificate)           PRIMAL_INFEASIBLE: no SOS certificate
2     dual infeasible (X certificate)             DUAL_INFEASIBLE: SOS objective unbounded
3     partial success (reduced accuracy)          ALMOST_OPTIMAL
4     maximum iterations                          ITERATION_LIMIT (last iterate)
5     stuck at edge of primal feasibility         NUMERICAL_ERROR (last iterate)
6     stuck at edge of dual infeasibility         NUMERICAL_ERROR (last iterate)
7     lack of progress                            NUMERICAL_ERROR (last iterate)
8     X, Z or O singular                          NUMERICAL_ERROR (last iterate)
9     NaN or Inf detected                         FAILED
else  (input error, killed, ...)                  FAILED, or a SolverError if no solution file
====  ==========================================  =======================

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
from .log import run_binary
from .reductions import Chain, FreeScaling, FreeSplit, RowScaling
from .sdpafile import read_solution, write_sdpa, x_from_blocks

BINARY = "csdp"
INSTALL_HINT = "apt-get install coinor-csdp (Debian/Ubuntu; provides the `csdp` binary)"

_FLOAT = {"axtol", "atytol", "objtol", "pinftol", "dinftol", "minstepfrac", "maxstepfrac",
          "minstepp", "minstepd", "perturbobj"}
_INT = {"maxiter", "usexzgap", "tweakgap", "affine", "printlevel", "fastmode"}
_OWN = {"threads", "row_scaling", "free_scaling", "cost_scale"}
SETTINGS = frozenset(_FLOAT | _INT | _OWN)

STATUS = {
    0: Status.OPTIMAL,
    1: Status.PRIMAL_INFEASIBLE,
    2: Status.DUAL_INFEASIBLE,
    3: Status.ALMOST_OPTIMAL,
    4: Status.ITERATION_LIMIT,
    5: Status.NUMERICAL_ERROR,
    6: Status.NUMERICAL_ERROR,
    7: Status.NUMERICAL_ERROR,
    8: Status.NUMERICAL_ERROR,
    9: Status.FAILED,
}


def map_status(code: int) -> Status:
    """CSDP's exit code -> :class:`Status` (the table of the module docstring; FAILED for
    any code not in it)."""
    return STATUS.get(code, Status.FAILED)


def _params(settings: dict) -> str:
    lines = []
    for key, val in settings.items():
        if key in _FLOAT:
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not np.isfinite(val):
                raise SolverError(f"csdp: setting {key} must be a finite number, got {val!r}")
            lines.append(f"{key}={float(val)!r}")
        elif key in _INT:
            if isinstance(val, bool) or not isinstance(val, int) or val < 0:
                raise SolverError(f"csdp: setting {key} must be an integer >= 0, got {val!r}")
            lines.append(f"{key}={val}")
    return "\n".join(lines) + "\n"


def threads_env(settings: dict, name: str) -> dict:
    """The child's environment for setting ``threads``: ``OMP_NUM_THREADS`` and
    ``OPENBLAS_NUM_THREADS`` (nothing when it is not given: the environment's own)."""
    th = settings.get("threads")
    if th is None:
        return {}
    if isinstance(th, bool) or not isinstance(th, int) or th < 1:
        raise SolverError(f"{name}: setting threads must be a positive integer, got {th!r}")
    return {"OMP_NUM_THREADS": str(th), "OPENBLAS_NUM_THREADS": str(th)}


def version() -> str:
    """The installed CSDP's version ("CSDP 6.2.0" in its banner), "6.x" if it prints none,
    "unknown" if it is not installed or does not run."""
    exe = shutil.which(BINARY)
    if exe is None:
        return "unknown"
    try:  # csdp prints "CSDP 6.2.0" first when it starts; with no argument it prints usage
        out = subprocess.run([exe], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    mm = re.search(r"CSDP\s+([0-9][0-9.]*)", out)
    return mm.group(1) if mm else "6.x"


def _cost_scale(settings: dict) -> float:
    s = settings.get("cost_scale", 1.0)
    if isinstance(s, bool) or not isinstance(s, (int, float)) or not (np.isfinite(s) and s > 0):
        raise SolverError(f"csdp: setting cost_scale must be a finite number > 0, got {s!r}")
    return float(s)


def _run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
    exe = shutil.which(BINARY)
    params = _params(settings)
    env = threads_env(settings, "csdp")
    scale = _cost_scale(settings)
    original = program
    if scale != 1.0:  # the file holds S c: the same x, moments S y (divided back below)
        program = ConicProgram(program.A, program.b, program.c * scale, program.cones,
                               program.meta)
    free_scaled = bool(program.cones.free) and bool(settings.get("free_scaling", True))
    steps = [FreeScaling(program)] if free_scaled else []
    solved = steps[-1].reduced if steps else program
    m = program.A.shape[0]
    rows = RowScaling(solved, None if settings.get("row_scaling", True) else np.ones(m))
    red = Chain(*steps, rows, FreeSplit(rows.reduced))  # the file has no free variables
    with tempfile.TemporaryDirectory(prefix="sosvv-csdp-") as tmp:
        prob, sol = os.path.join(tmp, "problem.dat-s"), os.path.join(tmp, "solution.sol")
        layout = write_sdpa(red.reduced, prob)
        with open(os.path.join(tmp, "param.csdp"), "w") as fh:
            fh.write(params)
        code, log, cpu, peak = run_binary([exe, prob, sol], tmp, verbose, env)
        status = map_status(code)
        try:
            xfile, mats = read_solution(sol, m, layout["structs"])
        except (OSError, ValueError) as e:
            if status is Status.FAILED:
                tail = " | ".join(log.strip().splitlines()[-3:])
                raise SolverError(f"csdp exited with code {code} and no solution "
                                  f"(out of memory? killed?): {tail}") from None
            raise SolverError(f"csdp: cannot read its solution file: {e}") from None
    if 2 not in mats:
        raise SolverError(f"csdp: the solution file has no primal matrix (exit code {code})")
    # the file's x is minus the moments of the reduced program (sdpafile)
    x, y = red.invert(x_from_blocks(red.reduced, mats[2]), -xfile)
    y = y / scale
    pobj, dobj = float(original.c @ x), float(original.b @ y)
    if not status.has_iterate:
        pobj = dobj = float("nan")
    iters = len(re.findall(r"^Iter:\s*\d+", log, flags=re.M))
    msg = next((ln.strip() for ln in log.splitlines()
                if ln.startswith(("Success", "Partial", "Failure", "Declaring", "Stuck", "Lack"))), "")
    return BackendResult(
        status=status, x=x, y=y, primal_objective=pobj, dual_objective=dobj,
        solver="csdp", solver_version=version(), iterations=max(iters - 1, 0),
        raw_status=f"{code}: {msg}".strip(), log=log,
        info={"exit_code": code, "message": msg, "free_variables": "split (LP block)",
              "row_scaling": bool(settings.get("row_scaling", True)), "free_scaling": free_scaled,
              "cost_scale": scale,
              "child_cpu_seconds": cpu, "child_peak_rss_mb": peak},
    )


register(Backend(
    name="csdp",
    module="",
    binary=BINARY,
    install_hint=INSTALL_HINT,
    run=_run,
    settings=SETTINGS,
    description="CSDP primal-dual interior point (CPL/EPL), subprocess; accurate at orders 4-6",
))
