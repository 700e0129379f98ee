"""The solver interface, the status enum and the registry of back-ends."""

from __future__ import annotations

import enum
import importlib
import resource
import time
from dataclasses import dataclass, field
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
        return self in (Status.OPTIMAL, Status.ALMOST_OPTIMAL)


@dataclass
class SolverResult:
    """Solution of ``min c'x, Ax = b, x in K`` and its dual ``max b'y``."""

    status: Status
    x: np.ndarray | None
    y: np.ndarray | None
    primal_objective: float  # c'x : the SOS (dual-side) bound
    dual_objective: float  # b'y : the moment (primal-side) bound
    solver: str
    solver_version: str
    solve_seconds: float
    cpu_seconds: float
    peak_rss_mb: float
    iterations: int | None = None
    raw_status: str = ""
    log: str = ""
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Backend:
    name: str
    module: str  # python module that must import
    install_hint: str
    run: Callable  # (program, settings: dict, verbose: bool) -> SolverResult fields
    settings: frozenset  # accepted setting names
    description: str = ""


SOLVERS: dict[str, Backend] = {}


def register(backend: Backend) -> None:
    SOLVERS[backend.name] = backend


def available_solvers() -> list[str]:
    out = []
    for name, b in SOLVERS.items():
        try:
            importlib.import_module(b.module)
            out.append(name)
        except ImportError:
            pass
    return out


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


_ADAPTERS = ("clarabel_backend", "sdpa_backend", "cvxpy_backend")


def _register_all() -> None:
    for mod in _ADAPTERS:
        importlib.import_module(f"{__package__}.{mod}")


def solve(program: ConicProgram, solver: str = "clarabel", *, settings: dict | None = None,
          verbose: bool = False) -> SolverResult:
    """Solve a :class:`ConicProgram` with the named back-end.

    Unknown solver names and unknown settings raise; a missing back-end raises
    :class:`SolverNotInstalledError` with the install command.
    """
    _register_all()

    if solver not in SOLVERS:
        raise UnknownOptionError(f"unknown solver {solver!r}; choose one of {sorted(SOLVERS)}")
    backend = SOLVERS[solver]
    settings = dict(settings or {})
    unknown = set(settings) - set(backend.settings)
    if unknown:
        raise UnknownOptionError(
            f"unknown setting(s) {sorted(unknown)} for solver {solver!r}; "
            f"accepted: {sorted(backend.settings)}"
        )
    try:
        importlib.import_module(backend.module)
    except ImportError:
        raise SolverNotInstalledError(
            f"solver {solver!r} is not installed: {backend.install_hint}"
        ) from None
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = backend.run(program, settings, verbose)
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
    res.solve_seconds = time.perf_counter() - t0
    res.cpu_seconds = time.process_time() - c0
    res.peak_rss_mb = peak_rss_mb()
    return res
