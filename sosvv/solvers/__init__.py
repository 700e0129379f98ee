"""Solver back-ends behind one interface.

``solve(program, solver=..., settings=...) -> SolverResult``. Each adapter maps
its solver's statuses to :class:`Status`, whose values say what the returned
vectors mean. A status never certifies anything: only the independent checker
does (``sosvv verify``).
"""

from __future__ import annotations

from .base import SOLVERS, BackendResult, SolverResult, Status, available_solvers, solve

__all__ = ["solve", "SolverResult", "BackendResult", "Status", "SOLVERS", "available_solvers"]
