"""SDPA (GPL-2.0) through ``sdpa-python`` (module ``sdpap``), SeDuMi format.

sdpap solves ``min c'x s.t. A x = b, x in K`` with ``K = (K.f free, K.l,
K.s)`` and each PSD block stored as its FULL n x n matrix, vectorised column
by column (n^2 entries). sosvv stores PSD blocks as ``svec`` (upper triangle
column by column, off-diagonals times sqrt 2, see :mod:`sosvv.conic`). The
adapter maps a column of A (and an entry of c) with svec coefficient ``a`` at
an off-diagonal position (i, j) to ``a / sqrt 2`` at both (i, j) and (j, i),
and a diagonal coefficient unchanged, so that ``a * svec(X)_ij = (a/sqrt 2)
(X_ij + X_ji)`` and the two programs are the same. The full solution matrix
is symmetrised and packed back with ``svec``. This map and the two scalings
below are reductions (:mod:`sosvv.solvers.reductions`), applied in this order:
``Chain(RowScaling(d, beta), SvecToFull, ObjectiveScaling(kappa))``; the chain's
``invert`` gives ``x = beta svec(sym X)`` and ``y = (kappa d) y'``.

Row scaling. Row i of ``A x = b`` (one coefficient-matching identity = one
moment) is divided by its Euclidean norm ``r_i`` (over the svec columns):
SDPA solves ``(D A) x = D b`` with ``D = diag(1 / r_i)`` and returns a dual
``y'``; the moments of the unscaled program are ``y = D y'`` (since
``(D A)' y' = A' (D y')`` and ``(D b)' y' = b' (D y')``), so ``b'y`` is
unchanged. Scaling was required for SDPA on the badly conditioned F-16-like
problems (``shared/reference/solvers.md``). Setting ``row_scaling=False``
turns it off.

Objective scaling. SDPA starts from ``X = Y = lambdaStar I`` and judges
infeasibility against that scale, so a program whose solution is far larger
than ``lambdaStar`` (default 100) is misreported: measured on x' = -x^3 with
phi = 1e4 x^2 (bound 3333.3), SDPA returned ``pFEAS_dINF`` ("moments
infeasible") and with 1e6 x^2 ``noINFO``. The adapter therefore also solves
with ``b / beta`` and ``c / kappa`` (beta = max |D b|, kappa = max |c|, each 1
if zero) and maps back ``x = beta x'``, ``y = kappa y'`` (so ``c'x = kappa beta
c'x'``); ``rhs_scaling=False`` turns it off.

Free variables (gamma and the coefficients of v). SDPA itself has none;
sdpap removes them before calling it, by ``frvMethod``:

- ``'split'`` (sdpap's default): x_f = x_+ - x_-, both >= 0. Keeps the Schur
  complement size m but makes the primal optimal face unbounded (x_+ and x_-
  can grow together), which SDPA tolerates in practice.
- ``'elimination'``: an LU factorisation of the free columns removes rank(A_f)
  rows (m shrinks by the number of free variables), at the price of fill-in.
  sdpa-python 0.2.3's implementation crashes under Python 3 (``ordering =
  range(...)`` followed by item assignment); the adapter makes that name a
  list inside sdpap's module so the method runs unchanged.

Measured (cubic benchmarks of ``benchmarks/``, same machine, same run):
``split`` is the default (``DEFAULT_FRV``). cubic3 d=4 (m = 825, 211 free):
split 4.6 s, pdOPT; elimination 17.0 s, pdFEAS. cubic4 d=3 (m = 882): split
2.3 s, pdOPT; elimination 5.5 s, pdFEAS. x' = -x^3, d = 2..4: both pdFEAS,
elimination a little closer (gap 1e-7 vs 1e-6). Elimination shrinks m but
its LU substitution fills the PSD columns, and SDPA's Schur complement gets
denser and slower.

Settings (anything else raises :class:`UnknownOptionError`): SDPA's
``maxIteration`` (default 100), ``epsilonStar`` (1e-7, feasibility and
relative gap), ``epsilonDash`` (1e-7, relative gap), ``lambdaStar`` (100,
initial point scale), ``omegaStar`` (2), ``lowerBound`` / ``upperBound``
(-/+1e5, in the scaled objective: see above), ``betaStar`` (0.1), ``betaBar``
(0.2), ``gammaStar`` (0.9), ``numThreads`` (1 here; more threads run
the solve in a forked child, see ``_call_sdpap``), ``frvMethod``
('split' | 'elimination'), ``rho`` and ``zeroPoint`` (of the free-variable
methods); the adapter's ``row_scaling`` and ``rhs_scaling`` (True) and
``almost_gap`` (1e-5); ``preset`` ('default' | 'stable' = the SDPA manual's
STABLE_BUT_SLOW parameters | 'accurate' = those with epsilonStar = epsilonDash =
1e-9; see ``PRESETS``; explicit settings override a preset). Values are type-checked here, because sdpap replaces a
mistyped value by its default with only a printed note. ``verbose=True``
echoes SDPA's log (one line per iteration) live; the log is always in
``SolverResult.log``.

Statuses. SDPA's own ``sdpainfo['phasevalue']`` names the SeDuMi-form
program as given: ``p`` = the SOS program ``min c'x``, ``d`` = the moment
program ``max b'y``. (sdpa-python 0.2.3 also returns ``sdpapinfo['phasevalue']``
with p and d swapped, a flip meant for its LMI conversion that it applies even
when no conversion ran, as here (J = equalities only): on a planted infeasible
SOS program it says ``pUNBD``. The adapter reads SDPA's own value; the tests
plant an infeasible and an unbounded program to pin this down.) The mapping:

=============  ==========================================================
``pdOPT``      OPTIMAL: both feasible, gap within epsilonStar/epsilonDash
``pdFEAS``     both iterates feasible, gap not within tolerance: ALMOST_OPTIMAL
               if the relative gap ``|c'x - b'y| / max(1, |c'x|, |b'y|)`` is
               at most ``almost_gap`` (default 1e-5), ITERATION_LIMIT at
               maxIteration, else NUMERICAL_ERROR
``pFEAS``      only x (SOS side) feasible: ITERATION_LIMIT at maxIteration,
``dFEAS``      only y (moment side): else NUMERICAL_ERROR (last iterate)
``dUNBD``      moment objective unbounded above: PRIMAL_INFEASIBLE (no SOS
               certificate exists)
``pINF_dFEAS`` PRIMAL_INFEASIBLE
``pUNBD``      SOS objective unbounded below: DUAL_INFEASIBLE
``pFEAS_dINF`` DUAL_INFEASIBLE
``pdINF``      FAILED (both infeasible; no usable data)
``noINFO``     ITERATION_LIMIT at maxIteration, else FAILED
=============  ==========================================================

None of these is a proof; the returned x still has to pass the checker.
"""

from __future__ import annotations

import builtins
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import warnings

import numpy as np

from ..conic import ConicProgram
from ..errors import SolverError
from .base import Backend, BackendResult, Status, register
from .log import tee_fd1
from .reductions import Chain, ObjectiveScaling, RowScaling, SvecToFull

DEFAULT_FRV = "split"

# SDPA's own parameters (passed to sdpap as they are) and their types.
_FLOAT = {
    "epsilonStar", "epsilonDash", "lambdaStar", "omegaStar", "lowerBound", "upperBound",
    "betaStar", "betaBar", "gammaStar", "rho", "zeroPoint",
}
_INT = {"maxIteration", "numThreads"}
_STR = {"frvMethod"}
_OWN = {"row_scaling", "rhs_scaling", "almost_gap", "preset"}

# Parameter presets (setting ``preset``; explicit settings override them).
# "stable": the SDPA manual's STABLE_BUT_SLOW set (section "parameters"): a
# larger initial point and shorter steps; measured (shared/reference/solvers.md,
# second study) to fix SDPA's default stopping at -1467 instead of -24.88 on a
# badly scaled Putinar program. "accurate": STABLE_BUT_SLOW with epsilonStar =
# epsilonDash = 1e-9, which reproduced the peers' bounds to ~1e-7 on vdp2 where
# the defaults stop 1e-5 off (issue 12); more iterations.
PRESETS = {
    "default": {},
    "stable": {"maxIteration": 1000, "epsilonStar": 1e-7, "lambdaStar": 1e4, "omegaStar": 2.0,
               "betaStar": 0.1, "betaBar": 0.3, "gammaStar": 0.8, "epsilonDash": 1e-7},
    "accurate": {"maxIteration": 1000, "epsilonStar": 1e-9, "lambdaStar": 1e4, "omegaStar": 2.0,
                 "betaStar": 0.1, "betaBar": 0.3, "gammaStar": 0.8, "epsilonDash": 1e-9},
}
SETTINGS = frozenset(_FLOAT | _INT | _STR | _OWN)

# maxIteration: sdpap's default, needed to tell ITERATION_LIMIT; numThreads: see _call_sdpap
_DEFAULTS = {"maxIteration": 100, "numThreads": 1}

_INFEASIBLE = {
    "dUNBD": Status.PRIMAL_INFEASIBLE,
    "pINF_dFEAS": Status.PRIMAL_INFEASIBLE,
    "pUNBD": Status.DUAL_INFEASIBLE,
    "pFEAS_dINF": Status.DUAL_INFEASIBLE,
    "pdINF": Status.FAILED,
}


def map_status(phase: str, iterations: int, max_iter: int, rel_gap: float,
               almost_gap: float = 1e-5) -> Status:
    """SDPA phasevalue (of the SeDuMi-form program) -> :class:`Status` (table above)."""
    at_limit = iterations >= max_iter
    if phase == "pdOPT":
        return Status.OPTIMAL
    if phase in _INFEASIBLE:
        return _INFEASIBLE[phase]
    if phase == "pdFEAS":
        if np.isfinite(rel_gap) and rel_gap <= almost_gap:
            return Status.ALMOST_OPTIMAL
        return Status.ITERATION_LIMIT if at_limit else Status.NUMERICAL_ERROR
    if phase in ("pFEAS", "dFEAS"):
        return Status.ITERATION_LIMIT if at_limit else Status.NUMERICAL_ERROR
    if phase == "noINFO" and at_limit:
        return Status.ITERATION_LIMIT
    return Status.FAILED


def _patch_elimination() -> None:
    """sdpap 0.2.3: ``fvelim.eliminate`` assigns into ``range(...)`` (a Python 2
    idiom). A module-level ``range`` returning a list fixes it without touching
    sdpap's code."""
    import sdpap.fvelim.fvelim as fv

    if getattr(fv, "range", builtins.range) is builtins.range:
        fv.range = lambda *a: list(builtins.range(*a))


# ------------------------------------------------------------------- run
def _options(settings: dict) -> dict:
    preset = settings.get("preset", "default")
    if preset not in PRESETS:
        raise SolverError(f"sdpa: preset must be one of {sorted(PRESETS)}, got {preset!r}")
    opt = {}
    for key, val in {**PRESETS[preset], **settings}.items():
        if key in _FLOAT:
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise SolverError(f"sdpa: setting {key} must be a number, got {val!r}")
            opt[key] = float(val)
        elif key in _INT:
            if isinstance(val, bool) or not isinstance(val, int) or val < 1:
                raise SolverError(f"sdpa: setting {key} must be a positive integer, got {val!r}")
            opt[key] = val
        elif key == "frvMethod":
            if val not in ("split", "elimination"):
                raise SolverError(f"sdpa: frvMethod must be 'split' or 'elimination', got {val!r}")
            opt[key] = val
    opt.setdefault("frvMethod", DEFAULT_FRV)
    for k, v in _DEFAULTS.items():
        opt.setdefault(k, v)
    return opt


def _plain(d: dict) -> dict:
    return {k: (v if isinstance(v, (str, int, float, bool)) or v is None
                else float(v) if np.isscalar(v) else str(v)) for k, v in d.items()}


def _call_sdpap(Af, bf, cf, K, J, opt, shape) -> dict:
    """One ``sdpap.solve``; JSON-ready result (it may run in a forked child).

    sdpa-python 0.2.3 with ``numThreads`` > 1 corrupts a solve that follows a
    solve of a different size in the same process (measured: x' = A x, order 3
    after order 2 ended ``noINFO`` / ``pFEAS`` / ``pINF_dFEAS`` at random,
    while the same program alone is ``pdOPT`` every time; with one thread every
    sequence is exact and repeatable). A forked child inherits the bad state
    too (measured). So the adapter defaults to one thread and runs
    multi-threaded solves in a fresh interpreter (:func:`_call_in_fresh_process`);
    the child's peak memory and CPU time go to ``info``.
    """
    import sdpap

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            xs, ys, pinfo, tinfo, sinfo = sdpap.solve(Af, bf, cf, K, J, dict(opt))
        except (ValueError, TypeError, RuntimeError, np.linalg.LinAlgError) as e:
            raise SolverError(f"sdpa: sdpap.solve failed on a program of shape {shape}: {e}") from e
    return {"x": np.asarray(xs.todense()).ravel().tolist(), "y": np.asarray(ys.todense()).ravel().tolist(),
            "pinfo": _plain(pinfo), "tinfo": _plain(tinfo), "sinfo": _plain(sinfo)}


def _call_in_fresh_process(Af, bf, cf, K, J, opt, shape) -> dict:
    """:func:`_call_sdpap` in a new ``python`` process (not a fork, not
    multiprocessing's spawn, which would re-run an unguarded user script).
    Arguments and result travel as pickles in temporary files; the child's
    stdout is ours (so its log is captured), its own rusage is returned."""
    with tempfile.TemporaryDirectory(prefix="sosvv-sdpa-") as tmp:
        src, dst = os.path.join(tmp, "in.pkl"), os.path.join(tmp, "out.pkl")
        with open(src, "wb") as fh:
            pickle.dump((Af, bf, cf, K, J, opt, shape), fh, protocol=pickle.HIGHEST_PROTOCOL)
        code = f"from {__name__} import _child_main; _child_main({src!r}, {dst!r})"
        sys.stdout.flush()
        proc = subprocess.run([sys.executable, "-c", code], stdout=1, stderr=subprocess.PIPE,
                              check=False)
        try:
            with open(dst, "rb") as fh:
                out = pickle.load(fh)
        except (OSError, EOFError, pickle.UnpicklingError):
            tail = proc.stderr.decode(errors="replace").strip().splitlines()[-3:]
            raise SolverError(f"sdpa: the solver process exited with code {proc.returncode} and no "
                              f"result (killed? out of memory?): {' | '.join(tail)}") from None
    if "error" in out:
        raise SolverError(out["error"])
    return out


def _child_main(src: str, dst: str) -> None:
    with open(src, "rb") as fh:
        args = pickle.load(fh)
    try:
        out = _call_sdpap(*args)
    except SolverError as e:
        out = {"error": str(e)}
    ru = resource.getrusage(resource.RUSAGE_SELF)
    out.update(peak_mb=ru.ru_maxrss / 1024.0, cpu_s=ru.ru_utime + ru.ru_stime)
    sys.stdout.flush()
    with open(dst, "wb") as fh:
        pickle.dump(out, fh, protocol=pickle.HIGHEST_PROTOCOL)


def _run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
    import sdpap

    opt = _options(settings)
    row_scaling = bool(settings.get("row_scaling", True))
    almost_gap = float(settings.get("almost_gap", 1e-5))
    if opt["frvMethod"] == "elimination":
        _patch_elimination()
    opt["print"] = "display"  # always collect the log; echoed only when verbose

    # P -> (D A, D b / beta, c) -> full blocks -> objective / kappa (see the module docstring)
    rhs = bool(settings.get("rhs_scaling", True))
    m = program.A.shape[0]
    rows = RowScaling(program, None if row_scaling else np.ones(m), rhs_scaling=rhs)
    full = SvecToFull(rows.reduced)
    objective = ObjectiveScaling(full.reduced, enabled=rhs)
    chain = Chain(rows, full, objective)
    Af, bf, cf = chain.reduced.A, chain.reduced.b, chain.reduced.c
    k = program.cones
    K = sdpap.SymCone(f=k.free, l=k.nonneg, s=tuple(int(n) for n in k.psd))
    J = sdpap.SymCone(f=m)

    isolated = opt["numThreads"] > 1
    child_stats: dict = {}
    with tee_fd1(verbose) as log:
        if isolated:  # a fresh interpreter per solve: see _call_sdpap
            out = _call_in_fresh_process(Af, bf, cf, K, J, opt, program.shape)
            child_stats = {"child_peak_rss_mb": out["peak_mb"], "child_cpu_seconds": out["cpu_s"]}
        else:
            out = _call_sdpap(Af, bf, cf, K, J, opt, program.shape)
    text = log.getvalue()
    pinfo, tinfo, sinfo = out["pinfo"], out["tinfo"], out["sinfo"]

    x, y = chain.invert(np.asarray(out["x"], dtype=float), np.asarray(out["y"], dtype=float))
    pobj, dobj = float(program.c @ x), float(program.b @ y)
    rel_gap = abs(pobj - dobj) / max(1.0, abs(pobj), abs(dobj))
    phase = str(sinfo["phasevalue"])  # not pinfo's: see the module docstring
    iters = int(sinfo.get("iteration", 0))
    status = map_status(phase, iters, opt["maxIteration"], rel_gap, almost_gap)
    if not status.has_iterate:
        pobj = dobj = float("nan")
    D = rows.d
    return BackendResult(
        status=status, x=x, y=y, primal_objective=pobj, dual_objective=dobj,
        solver="sdpa", solver_version=_version(sdpap), iterations=iters, raw_status=phase, log=text,
        info={
            "frvMethod": opt["frvMethod"],
            "row_scaling": row_scaling,
            "rhs_scale": rows.beta,
            "objective_scale": objective.kappa,
            "row_norm_range": [float(1 / D.max()), float(1 / D.min())] if row_scaling else None,
            "relative_gap": rel_gap,
            "sdpap_phase": str(pinfo.get("phasevalue")),
            "sdpa_seconds": float(tinfo.get("sdpa", float("nan"))),
            "convert_seconds": float(tinfo.get("convert", float("nan"))),
            "numThreads": opt["numThreads"],
            "isolated": isolated,
            **child_stats,
        },
    )


def _version(mod) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sdpa-python")
    except PackageNotFoundError:  # pragma: no cover - sdpap installed without metadata
        return getattr(mod, "__version__", "unknown")


register(Backend(
    name="sdpa",
    module="sdpap",
    install_hint="pip install sdpa-python (GPL-2.0, optional extra: pip install 'sosvv[sdpa]')",
    run=_run,
    settings=SETTINGS,
    description="SDPA primal-dual interior point (GPL-2.0, optional); for orders >= 4",
))
