"""What the barrier and Lyapunov kinds share: a feasibility solve with a Gram margin.

All conditions are homogeneous in (B, eps) resp. (V, eps), so eps = 1 is no
loss of generality; the solve maximises the smallest Gram eigenvalue lambda
(``ConicProgram.with_margin``): lambda > 0 means a strictly feasible
candidate, lambda < 0 that none was found at this order. Only the checker
proves anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..conic import ConicProgram
from ..errors import ModelError
from ..model import NormalizedProblem, Problem
from ..poly import Poly
from ..relaxation.generic import GenericSOS
from ..solvers import Status, solve


def normalized(problem) -> NormalizedProblem:
    """The NormalizedProblem of a Problem (or the argument itself)."""
    return problem.normalized if isinstance(problem, Problem) else problem


def refuse_nonpolynomial(prob: NormalizedProblem, what: str) -> None:
    """A typed error for a kind that is not robust to the model error yet."""
    if any(getattr(c, "model_error", None) is not None for c in prob.cells):
        # not robust to the model error yet: a certificate about the polynomial model alone
        # would be misread as one about the real system
        raise ModelError(f"{prob.name}: {what} certificates for non-polynomial dynamics are not "
                         "supported yet (`sosvv bound`, `sosvv barrier` and `sosvv peak` are robust "
                         "to the model error)")



def constant_states(prob: NormalizedProblem) -> set[int]:
    """States i (0-based) whose dynamics row is exactly zero in every cell."""
    return {i for i in range(prob.nstates)
            if all(not any(c.dynamics[i].coefs) for c in prob.cells)}


def uses_time(prob: NormalizedProblem) -> bool:
    """Some cell's dynamics or region depends on tau."""
    polys = [f for c in prob.cells for f in c.dynamics] + [g for c in prob.cells for g in c.region]
    return any(p.to_float().degree_in(0) > 0 for p in polys)


@dataclass
class CertificateSolve:
    """A solved barrier or Lyapunov program (solver numbers; not proofs)."""

    kind: str
    order: int
    status: Status
    margin: float  # lambda: the smallest Gram eigenvalue reached (> 0: strictly feasible)
    builder: GenericSOS
    x: np.ndarray | None
    polynomial: Poly | None  # B or V
    level: float | None = None  # c for Lyapunov
    level_builder: GenericSOS | None = None
    level_x: np.ndarray | None = None
    seconds: float = 0.0
    solver: str = "clarabel"
    solver_version: str = ""
    info: dict = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """A strictly feasible solution: an iterate with Gram margin lambda > 0."""
        return self.x is not None and self.status.has_iterate and self.margin > 0


def solve_feasibility(gs: GenericSOS, eps_unknown: str, solver, settings):
    """Fix eps = 1 and maximise the common Gram margin lambda."""
    k = gs.unknowns[eps_unknown].offset
    mprog: ConicProgram = gs.program.with_margin(k, 1.0)
    res = solve(mprog, solver, settings=settings)
    if not res.status.has_iterate:
        return res, None, float("-inf")
    x, lam = mprog.unmargin(res.x)
    return res, x, lam

