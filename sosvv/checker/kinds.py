"""The checker's registry of certificate kinds: one value per ``problem.kind``.

Each :class:`CheckerKind` says, for its kind, how to load the claim's own
fields (the loader reads everything the kinds share), which obligations the
problem data imply, which conditions of the whole problem it needs, whether
its claim is for all time, how the residual charges combine into what is
proved, what a proof establishes (a :class:`~sosvv.checker.outcomes.ClaimCode`,
a sentence, further conclusions) and how level C tries to refute it.  The
loader, :mod:`.obligations`, :mod:`.coverage`, :mod:`.verify` and
:mod:`.falsify` dispatch through :data:`KINDS`; adding a kind is its functions
(one module, e.g. :mod:`.kind_peak`) plus one line here (and its keys in
:mod:`sosvv.format`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sosvv import format as fmt

from . import falsify, kind_peak, loader, obligations, verify
from .outcomes import ClaimCode


@dataclass(frozen=True)
class CheckerKind:
    """One certificate kind, as the checker knows it.

    ``load_claim(d, claim, nvars, XU) -> dict`` the kind's Problem fields
    (``terminal_cost``, ``bound``, ``form``, ``horizon_kind``) from the problem
    object ``d`` and its claim; ``derive(cert)`` the obligations;
    ``conclude(cert, charges, by_kind) -> (ok, figures, why)``;
    ``claim(problem) -> ClaimCode``; ``sentence(cert, figures) -> str``;
    ``checks(cert) -> list[str]`` the problem-level conditions the claim needs (each
    a problem that blocks the proof); ``timeless(problem) -> bool`` the claim is for
    all time (tau ranges over [0, inf) and nothing may depend on it);
    ``consequences(problem) -> list[Conclusion]`` what a proof implies beyond the
    claim; ``falsify(cert, an, n_traj, rng, fb, flow, Xg, f) -> dict`` level C's
    simulation (``f`` the certified function as a fast polynomial);
    ``certificate_optional_keys`` the certificate object's optional keys (a split
    bound's ``pieces``). A kind in a module of its own (:mod:`.kind_peak`) is
    :meth:`from_module`.
    """

    name: str
    load_claim: Callable
    derive: Callable
    conclude: Callable
    claim: Callable
    sentence: Callable
    checks: Callable
    timeless: Callable
    consequences: Callable
    falsify: Callable
    certificate_optional_keys: tuple = ()

    @classmethod
    def from_module(cls, name: str, module) -> "CheckerKind":
        """The kind whose hooks are ``module``'s functions of the same names
        (``load_claim``, ``derive``, ``conclude``, ``claim``, ``sentence`` and
        ``simulate``, level C's test); the optional ones default to: no
        problem-level ``checks``, ``timeless`` for an infinite horizon, no further
        ``consequences``, no optional certificate keys."""
        return cls(name, module.load_claim, module.derive, module.conclude, module.claim,
                   module.sentence, getattr(module, "checks", lambda cert: []),
                   getattr(module, "timeless", _infinite_horizon),
                   getattr(module, "consequences", lambda prob: []), module.simulate,
                   getattr(module, "CERTIFICATE_OPTIONAL_KEYS", ()))


def _barrier_claim(prob) -> ClaimCode:
    return ClaimCode.STAYS_IN_X if prob.form == "stay_in_X" else ClaimCode.AVOIDS_XU


def _infinite_horizon(prob) -> bool:
    return prob.horizon_kind == "infinite"


KINDS: dict[str, CheckerKind] = {
    k.name: k
    for k in (
        CheckerKind(fmt.PROBLEM_KIND, loader.bound_claim, obligations.derive_terminal,
                    verify.conclude_bound, lambda prob: ClaimCode.COST_BOUND,
                    verify.bound_sentence, lambda cert: [], _infinite_horizon,
                    verify.bound_consequences, falsify.simulate_bound,
                    fmt.CERTIFICATE_OPTIONAL_KEYS),
        CheckerKind(fmt.BARRIER_KIND, loader.barrier_claim, obligations.derive_barrier,
                    verify.conclude_barrier, _barrier_claim, verify.barrier_sentence,
                    obligations.barrier_checks, _infinite_horizon, lambda prob: [],
                    falsify.simulate_barrier),
        CheckerKind(fmt.LYAPUNOV_KIND, loader.lyapunov_claim, obligations.derive_lyapunov,
                    verify.conclude_lyapunov, lambda prob: ClaimCode.LYAPUNOV,
                    verify.lyapunov_sentence, obligations.lyapunov_checks, lambda prob: True,
                    lambda prob: [], falsify.simulate_lyapunov),
        CheckerKind.from_module(fmt.PEAK_KIND, kind_peak),
    )
}

__all__ = ["KINDS", "CheckerKind"]
