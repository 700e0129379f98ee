"""The seed paper's F-16 application: plant, controllers, polynomial models,
Monte-Carlo and the three validation cases as sosvv problems.

Modules: :mod:`~sosvv.f16.plant` (Morelli aerodynamics, trim, linearisation,
:class:`~sosvv.f16.plant.F16Options` with every open modelling choice),
:mod:`~sosvv.f16.controllers` (LQR + MRAC closed loops),
:mod:`~sosvv.f16.fit` (least-squares polynomial models with sampled errors),
:mod:`~sosvv.f16.montecarlo` (vectorised simulation, the paper's method as a
baseline) and :mod:`~sosvv.f16.cases` (``build_case``) and :mod:`~sosvv.f16.reproduce`
(the reproduction table, for ``sosvv reproduce``).
"""

from sosvv.f16.cases import CASES, CONTROLLERS, PAPER, CaseSpec, build_case
from sosvv.f16.plant import DEG, F16Options, linearise, trim

__all__ = [
    "CASES",
    "CONTROLLERS",
    "DEG",
    "PAPER",
    "CaseSpec",
    "F16Options",
    "build_case",
    "linearise",
    "trim",
]
