"""Certificate kinds as values: one module per kind, one table that names them.

Each kind module (:mod:`.bound`, :mod:`.barrier`, :mod:`.lyapunov`, :mod:`.peak`) owns its
relaxation (or the call into it), its problem block and its certificate block,
and offers the same hooks: ``solve(problem, order, options)``,
``found(result)``, ``write(problem, result, path, command)``,
``problem_block(problem, options, committed)`` (what the problem hash is taken
of) and ``describe(result)``, plus ``FILE_KIND`` (``problem.kind`` in the file)
and ``SUFFIX`` (of the certificate's file name).  ``sosvv regenerate`` and the
CLI dispatch from :data:`KINDS`; adding a kind is one new module and one line
here (and its entry in the checker's registry, :mod:`sosvv.checker.kinds`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from . import barrier, bound, lyapunov, peak


@dataclass(frozen=True)
class KindOptions:
    """How to solve one kind at one order (the manifest entry's or the CLI's choices).

    ``unsafe`` selects the barrier kind's form: True for the unsafe-set form with
    the problem's own unsafe set (``Problem.XU``, normalised with the problem),
    False for "stay in X" (:func:`.barrier.selected_unsafe`).
    ``backoffs`` is the bound kind's back-off ladder (``bound(margin=...)``, manifest
    ``margin``): ``"default"`` for :data:`sosvv.bound.DEFAULT_BACKOFFS`, None to skip
    the margin re-solve;
    ``margin_settings`` the bound kind's settings of the margin re-solves only, over
    ``settings`` (``bound(margin_settings=...)``, manifest ``margin_settings``);
    ``extra`` more keywords of :func:`sosvv.bound.bound` (``primal``, ``verbose``,
    ``certify``).
    """

    solver: str = "clarabel"
    settings: dict | None = None
    backoffs: Any = "default"
    margin_settings: dict | None = None
    unsafe: Any = False
    horizon: str = "finite"
    decay: float = 1.0
    progress: Callable[[str], None] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Kind:
    """One certificate kind: its name and the module that implements its hooks."""

    name: str
    module: ModuleType

    @property
    def file_kind(self) -> str:
        """``problem.kind`` in the file (:mod:`sosvv.format`)."""
        return self.module.FILE_KIND

    def stem(self, problem_name: str, order: int) -> str:
        """The certificate file's name without ``.json``: ``{problem}{suffix}-d{order}``."""
        return f"{problem_name}{self.module.SUFFIX}-d{order}"

    def solve(self, problem, order: int, options: KindOptions):
        """Solve the kind's relaxation at ``order`` (solver numbers, not proofs)."""
        return self.module.solve(problem, order, options)

    def found(self, result) -> bool:
        """The solve produced something to write."""
        return self.module.found(result)

    def write(self, problem, result, path, command: str | None = None):
        """Write the certificate file of ``result`` to ``path`` (typed error if none)."""
        return self.module.write(problem, result, path, command)

    def problem_block(self, problem, options: KindOptions, committed: dict | None = None) -> dict:
        """The file's ``problem`` object from the source (its hash is the pin)."""
        return self.module.problem_block(problem, options, committed)

    def describe(self, result) -> str:
        """One line on the solve, for progress output."""
        return self.module.describe(result)


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("bound", bound),
    Kind("barrier", barrier),
    Kind("lyapunov", lyapunov),
    Kind("peak", peak),
)}

__all__ = ["KINDS", "Kind", "KindOptions"]
