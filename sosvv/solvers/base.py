"""The solver interface, the status enum and the registry of back-ends."""

from __future__ import annotations

import dataclasses
import enum
import functools
import importlib
import os
import resource
import shutil
import subprocess
import time
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

from ..conic import ConicProgram
from ..errors import SolverError, SolverNotInstalledError, UnknownOptionError


class Status(enum.Enum):
    """What the returned (x, y) mean. None of them is a proof."""

    OPTIMAL = "optimal"  # x, y primal/dual feasible and optimal to the solver's tolerance
    ALMOST_OPTIMAL = "almost_optimal"  # as OPTIMAL at reduced tolerances
    PRIMAL_INFEASIBLE = "primal_infeasible"  # no SOS certificate exists; y is a ray
    DUAL_INFEASIBLE = "dual_infeasible"  # the moment side is infeasible; x is a ray
    ITERATION_LIMIT = "iteration_limit"  # x, y are the last iterate (may still certify)
    TIME_LIMIT = "time_limit"  # x, y are the last iterate (may still certify)
    NUMERICAL_ERROR = "numerical_error"  # x, y are the last iterate, of unknown quality
    FAILED = "failed"  # no usable data

    @property
    def has_iterate(self) -> bool:
        """x and y hold an iterate worth handing to a rigorous check."""
        return self in (Status.OPTIMAL, Status.ALMOST_OPTIMAL, Status.ITERATION_LIMIT,
                        Status.TIME_LIMIT, Status.NUMERICAL_ERROR)

    @property
    def converged(self) -> bool:
        """The solver reached its (possibly reduced) tolerances: OPTIMAL or ALMOST_OPTIMAL."""
        return self in (Status.OPTIMAL, Status.ALMOST_OPTIMAL)


@dataclass(frozen=True)
class BackendResult:
    """What a back-end's ``run`` returns: the solution of ``min c'x, Ax = b, x in K`` and of
    its dual ``max b'y, c - A'y in K``, as the solver left them. :func:`solve` adds the
    time and memory it measured around ``run`` and returns a :class:`SolverResult`; each
    is built once (an adapter or a reduction that changes a result builds a new one with
    :func:`dataclasses.replace`)."""

    status: Status
    x: np.ndarray | None
    y: np.ndarray | None
    primal_objective: float  # c'x : the SOS (dual-side) bound
    dual_objective: float  # b'y : the moment (primal-side) bound
    solver: str
    solver_version: str
    iterations: int | None = None
    raw_status: str = ""
    log: str = ""
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SolverResult(BackendResult):
    """A :class:`BackendResult` and what :func:`solve` measured around the back-end:
    wall-clock seconds, CPU seconds (``process_time`` plus a child process's own, from
    ``info['child_cpu_seconds']``) and the peak resident memory in MB (the larger of this
    process's and the child's ``info['child_peak_rss_mb']``)."""

    solve_seconds: float = field(kw_only=True)
    cpu_seconds: float = field(kw_only=True)
    peak_rss_mb: float = field(kw_only=True)

    @classmethod
    def measured(cls, res: BackendResult, *, solve_seconds: float, cpu_seconds: float,
                 peak_rss_mb: float, info: dict | None = None) -> "SolverResult":
        """``res`` with the measured figures (and ``info``, if given, in place of its own)."""
        parts = {f.name: getattr(res, f.name) for f in fields(BackendResult)}
        if info is not None:
            parts["info"] = info
        return cls(**parts, solve_seconds=solve_seconds, cpu_seconds=cpu_seconds,
                   peak_rss_mb=peak_rss_mb)


@dataclass(frozen=True)
class Backend:
    """A registered solver back-end: ``run(program, settings, verbose) -> BackendResult``
    solves a :class:`ConicProgram` (settings already checked against ``settings``, the
    generic ``free`` removed); ``module`` / ``binary`` decide whether it is installed."""

    name: str
    module: str  # python module that must import
    install_hint: str
    run: Callable  # (program, settings: dict, verbose: bool) -> BackendResult
    settings: frozenset  # accepted setting names
    description: str = ""
    binary: str | None = None  # executable that must be on PATH (subprocess back-ends)
    # how the program's free variables reach the solver when the ``free`` setting is not
    # given: "eliminate" (:class:`sosvv.solvers.reductions.FreeElimination`) or "native"
    # (the adapter's own handling: a split in an LP block for CSDP/DSDP, sdpap's
    # frvMethod for SDPA, Clarabel's free variables); benchmarks/solvers_forms.py measures it
    free_default: str = "native"
    elimination_threshold: float | None = None  # FreeElimination's pivot threshold (None: its default)


# settings every back-end takes (handled here, not by the adapter)
GENERIC_SETTINGS = frozenset({"free"})
FREE_CHOICES = ("eliminate", "native")


def accepts(backend: Backend, keys) -> bool:
    """Every setting name in ``keys`` is the back-end's own or a generic one (``free``)."""
    return set(keys) - GENERIC_SETTINGS <= set(backend.settings)


def is_installed(backend: Backend) -> bool:
    """The back-end's Python module imports (or, for a subprocess back-end, its
    binary is on PATH)."""
    if backend.binary is not None:
        return shutil.which(backend.binary) is not None
    try:
        importlib.import_module(backend.module)
        return True
    except ImportError:
        return False


SOLVERS: dict[str, Backend] = {}


def register(backend: Backend) -> None:
    """Add ``backend`` to :data:`SOLVERS` under its name (each adapter module does, on import)."""
    SOLVERS[backend.name] = backend


def available_solvers() -> list[str]:
    """The names of the registered back-ends that are installed (:func:`is_installed`)."""
    _register_all()
    return [name for name, b in SOLVERS.items() if is_installed(b)]


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB (``ru_maxrss`` / 1024)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


_ADAPTERS = ("clarabel_backend", "sdpa_backend", "cvxpy_backend", "csdp_backend", "dsdp_backend")

# ``solver="auto"`` (the default of bound/barrier/lyapunov/validate/reproduce):
# Clarabel (in-process) while the largest Gram block is at most AUTO_CLARABEL_GRAM and m at
# most AUTO_SMALL_M; then, up to AUTO_SMALL_GRAM, CSDP, else Clarabel; above, the first
# installed of AUTO_LARGE: CSDP, SDPA, then Clarabel as the last resort. Measured (benchmarks/solvers_forms.py, results/solvers_forms.md):
# from vdp2 d=3 (Gram 20, m 140) on, CSDP is both faster than Clarabel (0.07 vs 0.33 CPU
# s; vdp2 d=4 0.27 vs 1.2 s; cubic4 d=3 1.9 vs 21 s) and closer to the best-known bound
# (1e-8 vs 3e-6); on the F-16 programs (stiff MRAC rows, normalised coefficients up to
# 1e7) CSDP stopped almost_optimal with a 40 % duality gap until its adapter scaled the free
# columns (reductions.FreeScaling; benchmarks/results/f16_csdp.md); the Clarabel range
# is Gram 15 / m 1000 (the bundled examples' committed orders, F-16 LQR order 2),
# and :func:`sosvv.bound.bound` falls back to Clarabel when auto's CSDP solve is not
# OPTIMAL (``--solver csdp`` asks for CSDP outright). Each back-end's free-variable
# handling is its ``free_default`` (CSDP: split, the faster of the two forms measured;
# DSDP: eliminated). DSDP is never chosen: its moment bound is accurate on small programs but
# its Gram matrices are not (see dsdp_backend), and a certificate is made of Gram
# matrices. A back-end that does not accept every given setting is passed over (so
# ``form=moment`` keeps Clarabel). When CSDP is missing, the reason says which package
# to install.
AUTO_SMALL_GRAM = 35
AUTO_SMALL_M = 1000
AUTO_LARGE = ("csdp", "sdpa", "clarabel")
# Within the small range, from Gram 16 on (vdp2 d=3, Gram 20; F-16 MRAC order 2, Gram 21) CSDP
# comes first too: end to end (benchmarks/certify_near_gamma.py, results/certify_segment*.md)
# vdp2 d=3 takes 1.75 CPU s with CSDP, proved at gamma* itself by the first solve, against
# 5.1 s with Clarabel (proved 9e-7 above it after the back-off re-solves); vdp2 d=4 2.2 s
# against 9.9 s. Without CSDP, Clarabel keeps the small range (SDPA is 1e-5 off there).
AUTO_CLARABEL_GRAM = 15
# Many moments and small blocks (the F-16 plant's robust order 3: m 15288 over 608 blocks of at
# most 35, one per cell, model-error vertex and multiplier): CSDP's Schur complement is a dense
# m x m matrix (8 m^2 bytes, m^3 / 3 flops an iteration: 1.9 GB and ~40 s there), and its solve
# took 50 min and stopped almost_optimal (benchmarks/results/f16_plant_case1_d3_run.txt), where
# Clarabel's sparse KKT system solved it in 365 s (f16_plant_case1_d3_interior_run.txt). Above AUTO_DENSE_M moments with no
# block above AUTO_SPARSE_GRAM, auto takes Clarabel first.
AUTO_DENSE_M = 8000
AUTO_SPARSE_GRAM = 35


def choose_solver(program: ConicProgram, settings: dict | None = None) -> tuple[str, str]:
    """``solver="auto"``: (back-end name, one-line reason), from the program's size
    (largest Gram block, number of moments m) and what is installed."""
    _register_all()
    keys = set(settings or {})
    G = max(program.cones.psd, default=0)
    m = program.A.shape[0]
    size = f"largest Gram {G}, m {m}"

    def usable(name):
        b = SOLVERS.get(name)
        return b is not None and accepts(b, keys) and is_installed(b)

    small = G <= AUTO_SMALL_GRAM and m <= AUTO_SMALL_M
    if small and G <= AUTO_CLARABEL_GRAM:
        order = ("clarabel",) + AUTO_LARGE
    elif m > AUTO_DENSE_M and G <= AUTO_SPARSE_GRAM:
        order = ("clarabel",) + AUTO_LARGE  # many moments, small blocks: a sparse KKT
        size += f" (m > {AUTO_DENSE_M}: CSDP's dense m x m Schur complement)"
    elif small:
        order = ("csdp", "clarabel", "sdpa")
    else:
        order = AUTO_LARGE
    note = ""
    if order[0] == "csdp" and "csdp" in SOLVERS and not is_installed(SOLVERS["csdp"]):
        note = f"; csdp is not installed: {SOLVERS['csdp'].install_hint}"
    for name in order:
        if usable(name):
            slow = reference_blas_hint(SOLVERS[name].binary) if SOLVERS[name].binary else None
            return name, size + ("" if name == "csdp" else note) + ("" if slow is None else
                                                                     f"; {slow}")
    raise SolverNotInstalledError(
        f"no installed solver accepts the settings {sorted(keys)}; installed: {available_solvers()}")


# Debian's coinor-csdp and dsdp link libblas.so.3 / liblapack.so.3, which resolve to the
# reference (netlib) BLAS unless an optimised one is installed: measured on a 2-core AMD EPYC,
# cubic4 d=3's CSDP solve took 13.5 CPU s on the reference BLAS and 4.1 s after
# ``apt-get install libopenblas0-pthread`` (the same binary; the alternative is switched).
OPTIMISED_BLAS = ("openblas", "mkl", "blis", "atlas", "accelerate")
BLAS_HINT = "apt-get install libopenblas0-pthread"


def linked_blas(ldd_output: str) -> str | None:
    """The library ``libblas.so.3`` resolves to in ``ldd``'s output (None if not linked)."""
    for line in ldd_output.splitlines():
        if "libblas.so" in line and "=>" in line:
            path = line.split("=>", 1)[1].split("(")[0].strip()
            return os.path.realpath(path) if path and path != "not found" else None
    return None


@functools.lru_cache(maxsize=None)
def reference_blas_hint(binary: str) -> str | None:
    """One line when the solver binary ``binary`` runs on an unoptimised BLAS (the
    reference one: 3-10x slower), naming the package to install; None otherwise, or when
    that cannot be told (no binary, no ``ldd``)."""
    exe = shutil.which(binary)
    if exe is None or shutil.which("ldd") is None:
        return None
    try:
        out = subprocess.run(["ldd", exe], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    lib = linked_blas(out)
    if lib is None or any(k in lib.lower() for k in OPTIMISED_BLAS):
        return None
    return (f"{binary} runs on the reference BLAS ({lib}), 3-10x slower than OpenBLAS: "
            f"{BLAS_HINT}")


def _register_all() -> None:
    for mod in _ADAPTERS:
        importlib.import_module(f"{__package__}.{mod}")


def check_solver(solver: str, settings: dict | None = None) -> None:
    """Raise :class:`UnknownOptionError` (a usage error) for an unknown solver name, or for
    settings that the named solver (for ``auto``: every solver) does not take — before any
    work starts. Whether the solver is installed is decided when it is used."""
    _register_all()
    if solver != "auto" and solver not in SOLVERS:
        raise UnknownOptionError(f"unknown solver {solver!r}; choose one of "
                                 f"{['auto', *sorted(SOLVERS)]}")
    keys = set(settings or {})
    names = [solver] if solver != "auto" else list(SOLVERS)
    if keys and not any(accepts(SOLVERS[n], keys) for n in names):
        accepted = sorted(SOLVERS[solver].settings | GENERIC_SETTINGS) if solver != "auto" else None
        raise UnknownOptionError(
            f"unknown setting(s) {sorted(keys - GENERIC_SETTINGS - set().union(*(SOLVERS[n].settings for n in names)))}"
            f" for solver {solver!r}" + (f"; accepted: {accepted}" if accepted else
                                         "; no solver takes all of them: name one with --solver"))


def _empty_rows(program: ConicProgram) -> np.ndarray:
    """Rows of A with no nonzero entry (an identity no unknown enters: a moment that no
    monomial of the program reaches, e.g. the constant row of a Lyapunov program)."""
    return np.asarray((program.A != 0).sum(axis=1)).ravel() == 0


def _without_empty_rows(program, empty, solver, settings, free, verbose, auto) -> SolverResult:
    """Solve ``program`` without its empty rows (CSDP and DSDP refuse a file with an empty
    constraint: "Constraint 1 is empty"). A row ``0 = b_i`` with b_i = 0 says nothing (its
    moment y_i is free in the dual and is returned as 0); one with b_i != 0 cannot hold:
    the SOS program is infeasible, reported without a solve."""
    t0, c0 = time.perf_counter(), time.process_time()
    bad = np.flatnonzero(empty & (program.b != 0))
    info = {"empty_rows": int(empty.sum())} | ({"auto": auto} if auto else {})
    if len(bad):
        res = BackendResult(Status.PRIMAL_INFEASIBLE, None, None, float("nan"), float("nan"),
                            solver, "", 0, f"identity {int(bad[0])} reads 0 = "
                            f"{float(program.b[bad[0]])!r}: no unknown enters it", "", info)
        return SolverResult.measured(res, solve_seconds=time.perf_counter() - t0,
                                     cpu_seconds=time.process_time() - c0,
                                     peak_rss_mb=peak_rss_mb())
    keep = ~empty
    reduced = ConicProgram(program.A.tocsr()[keep], program.b[keep], program.c, program.cones,
                           program.meta)
    sub = solve(reduced, solver, settings={**settings, "free": free}, verbose=verbose)
    y = None
    if sub.y is not None:
        y = np.zeros(program.A.shape[0])
        y[keep] = sub.y
    return dataclasses.replace(sub, y=y, info={**sub.info, **info})


def solve(program: ConicProgram, solver: str = "auto", *, settings: dict | None = None,
          verbose: bool = False) -> SolverResult:
    """Solve a :class:`ConicProgram` with the named back-end.

    ``solver="auto"`` picks one with :func:`choose_solver` (recorded in
    ``result.info['auto']``). Unknown solver names and unknown settings raise; a
    missing back-end raises :class:`SolverNotInstalledError` with the install
    command, in one line.
    """
    _register_all()
    auto = None
    if solver == "auto":
        solver, why = choose_solver(program, settings)
        auto = f"auto -> {solver} ({why})"
    if solver not in SOLVERS:
        raise UnknownOptionError(f"unknown solver {solver!r}; choose one of {['auto', *sorted(SOLVERS)]}")
    backend = SOLVERS[solver]
    settings = dict(settings or {})
    unknown = set(settings) - set(backend.settings) - GENERIC_SETTINGS
    if unknown:
        raise UnknownOptionError(
            f"unknown setting(s) {sorted(unknown)} for solver {solver!r}; "
            f"accepted: {sorted(backend.settings | GENERIC_SETTINGS)}"
        )
    free = settings.pop("free", backend.free_default)
    if free not in FREE_CHOICES:
        raise SolverError(f"{solver}: setting free must be one of {list(FREE_CHOICES)}, got {free!r}")
    if not is_installed(backend):
        raise SolverNotInstalledError(
            f"solver {solver!r} is not installed: {backend.install_hint}"
        )
    empty = _empty_rows(program)
    if empty.any():
        return _without_empty_rows(program, empty, solver, settings, free, verbose, auto)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        extra = {}
        if free == "eliminate" and program.cones.free:
            from .reductions import FreeElimination, solve_reduced

            u = backend.elimination_threshold
            red = FreeElimination(program) if u is None else FreeElimination(program, threshold=u)
            if red.consistent:
                res = solve_reduced(red, backend.run, program, settings, verbose)
            else:  # c_f outside A_f's row space: the reduced program would be another program
                res = backend.run(program, settings, verbose)
                extra["free_variables"] = "native (elimination: dependent free columns with "\
                                          "inconsistent costs)"
        else:
            res = backend.run(program, settings, verbose)
            if "free_variables" not in res.info:
                extra["free_variables"] = "native" if program.cones.free else "none"
    except (SolverError, UnknownOptionError):
        raise
    except MemoryError:
        raise SolverError(f"{solver}: out of memory on a program of shape {program.shape}") from None
    except BaseException as exc:
        # A Rust panic inside Clarabel surfaces as pyo3's PanicException, a
        # BaseException: a failed solve, not a reason to crash with a traceback.
        if type(exc).__name__ != "PanicException":
            raise
        raise SolverError(f"{solver} failed internally on a program of shape {program.shape}: "
                          f"{exc}") from None
    solve_seconds = time.perf_counter() - t0
    # a back-end that runs the solve in a child process reports the child's own
    # rusage in info (CSDP, DSDP, SDPA with numThreads > 1): CPU adds up, the
    # peak is the larger of the two processes' peaks
    cpu = time.process_time() - c0 + float(res.info.get("child_cpu_seconds", 0.0))
    peak = max(peak_rss_mb(), float(res.info.get("child_peak_rss_mb", 0.0)))
    if auto is not None:
        extra["auto"] = auto
    return SolverResult.measured(res, solve_seconds=solve_seconds, cpu_seconds=cpu,
                                 peak_rss_mb=peak, info={**res.info, **extra})
