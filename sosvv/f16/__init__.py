"""The seed paper's F-16 application: plant, controllers, polynomial models,
Monte-Carlo and the three validation cases as sosvv problems.

Modules: :mod:`~sosvv.f16.plant` (Morelli aerodynamics, trim, linearisation,
:class:`~sosvv.f16.plant.F16Options` with every open modelling choice),
:mod:`~sosvv.f16.controllers` (LQR + MRAC closed loops),
:mod:`~sosvv.f16.fit` (least-squares polynomial models with sampled errors),
:mod:`~sosvv.f16.montecarlo` (vectorised simulation, the paper's method as a
baseline) and :mod:`~sosvv.f16.cases` (``build_case``) and :mod:`~sosvv.f16.reproduce`
(the reproduction table, for ``sosvv reproduce``); :mod:`~sosvv.f16.variant` (a
problem variant as a value, light enough for the CLI's parser).

The names below load on first use (PEP 562), so that importing a light submodule
such as :mod:`sosvv.f16.variant` or :mod:`sosvv.f16.data` does not import the plant,
sympy and scipy.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "CASES": "sosvv.f16.cases",
    "CONTROLLERS": "sosvv.f16.cases",
    "PAPER": "sosvv.f16.cases",
    "CaseSpec": "sosvv.f16.cases",
    "build_case": "sosvv.f16.cases",
    "DEG": "sosvv.f16.plant",
    "F16Options": "sosvv.f16.plant",
    "linearise": "sosvv.f16.plant",
    "trim": "sosvv.f16.plant",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'sosvv.f16' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_NAMES))
