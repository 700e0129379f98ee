"""The checker's registry of certificate kinds: one value per ``problem.kind``.

Each :class:`CheckerKind` says, for its kind, how to load the claim's own
fields (the loader reads everything the kinds share), which obligations the
problem data imply, how the residual charges combine into what is proved, and
what a proof establishes (a :class:`~sosvv.checker.outcomes.ClaimCode` and a
sentence).  The loader and :mod:`.verify` dispatch through :data:`KINDS`;
adding a kind is its functions (one module, e.g. :mod:`.kind_peak`) plus one
line here (and its keys in :mod:`sosvv.format`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sosvv import format as fmt

from . import kind_peak, loader, obligations, verify
from .outcomes import ClaimCode


@dataclass(frozen=True)
class CheckerKind:
    """One certificate kind, as the checker knows it.

    ``load_claim(d, claim, nvars, XU) -> dict`` the kind's Problem fields
    (``terminal_cost``, ``bound``, ``form``, ``horizon_kind``) from the problem
    object ``d`` and its claim; ``derive(cert)`` the obligations;
    ``conclude(cert, charges, by_kind) -> (ok, figures, why)``;
    ``claim(problem) -> ClaimCode``; ``sentence(cert, figures) -> str``;
    ``simulate(cert, an, n_traj, rng, fallback_box, flow, X_polys, v) -> dict`` the
    kind's own level-C trajectory test (None: :mod:`.falsify`'s built-in one).
    A kind in a module of its own (:mod:`.kind_peak`) is :meth:`from_module`.
    """

    name: str
    load_claim: Callable
    derive: Callable
    conclude: Callable
    claim: Callable
    sentence: Callable
    simulate: Callable | None = None

    @classmethod
    def from_module(cls, name: str, module) -> "CheckerKind":
        """The kind whose hooks are ``module``'s functions of the same names."""
        return cls(name, module.load_claim, module.derive, module.conclude, module.claim,
                   module.sentence, getattr(module, "simulate", None))


def _barrier_claim(prob) -> ClaimCode:
    return ClaimCode.STAYS_IN_X if prob.form == "stay_in_X" else ClaimCode.AVOIDS_XU


KINDS: dict[str, CheckerKind] = {
    k.name: k
    for k in (
        CheckerKind(fmt.PROBLEM_KIND, loader.bound_claim, obligations.derive_terminal,
                    verify.conclude_bound, lambda prob: ClaimCode.COST_BOUND,
                    verify.bound_sentence),
        CheckerKind(fmt.BARRIER_KIND, loader.barrier_claim, obligations.derive_barrier,
                    verify.conclude_barrier, _barrier_claim, verify.barrier_sentence),
        CheckerKind(fmt.LYAPUNOV_KIND, loader.lyapunov_claim, obligations.derive_lyapunov,
                    verify.conclude_lyapunov, lambda prob: ClaimCode.LYAPUNOV,
                    verify.lyapunov_sentence),
        CheckerKind.from_module(fmt.PEAK_KIND, kind_peak),
    )
}

__all__ = ["KINDS", "CheckerKind"]
