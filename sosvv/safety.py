"""Barrier and Lyapunov certificates: the names this module has always offered.

The kinds live in their own modules since issue 16 -- :mod:`sosvv.kinds.barrier`
(barrier relaxation, unsafe-set normalisation, ``barrier_safety`` blocks) and
:mod:`sosvv.kinds.lyapunov` (Lyapunov relaxation, sublevel-set search,
``lyapunov`` blocks), with the shared feasibility solve in
:mod:`sosvv.kinds.feasibility`; this module re-exports their public names.
"""

from __future__ import annotations

from .kinds.barrier import barrier, unsafe_polys
from .kinds.feasibility import CertificateSolve, constant_states
from .kinds.lyapunov import lyapunov

__all__ = ["CertificateSolve", "barrier", "constant_states", "lyapunov", "unsafe_polys"]
