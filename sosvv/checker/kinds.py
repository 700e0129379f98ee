"""The checker's registry of certificate kinds: one value per ``problem.kind``.

Each :class:`CheckerKind` says, for its kind, how to load the claim's own
fields (the loader reads everything the kinds share), which obligations the
problem data imply, which conditions of the whole problem it needs, whether
its claim is for all time, how the residual charges combine into what is
proved, what a proof establishes (a :class:`~sosvv.checker.outcomes.ClaimCode`,
a sentence, further conclusions) and how level C tries to refute it.

Layers: every kind is one module (:mod:`.kind_bound`, :mod:`.kind_barrier`,
:mod:`.kind_lyapunov`, :mod:`.kind_peak`) that calls the shared machinery below
it (:mod:`.loader`, :mod:`.obligations`, :mod:`.verify`, :mod:`.falsify`); this
registry imports the kind modules; the driver (:mod:`.driver`) above it looks a
file's entry up once and passes it down (the shared modules never import this
one).  Adding a kind is its module plus one line here (and its keys in
:mod:`sosvv.format`); docs/certificate-kinds.md, "Adding a kind".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sosvv import format as fmt

from . import kind_barrier, kind_bound, kind_lyapunov, kind_peak


@dataclass(frozen=True)
class CheckerKind:
    """One certificate kind, as the checker knows it.

    ``load_claim(d, claim, nvars, XU) -> dict`` the kind's Problem fields
    (``terminal_cost``, ``bound``, ``form``, ``horizon_kind``) from the problem
    object ``d`` and its claim; ``derive(cert)`` the obligations;
    ``conclude(cert, charges, by_kind) -> (ok, figures, why)``;
    ``claim(problem) -> ClaimCode``; ``sentence(cert, figures) -> str``;
    ``checks(cert, timeless) -> list[str]`` the problem-level conditions the claim
    needs (each a problem that blocks the proof; ``timeless`` is this entry's
    ``timeless(problem)``); ``timeless(problem) -> bool`` the claim is for all time
    (tau ranges over [0, inf) and nothing may depend on it);
    ``consequences(problem) -> list[Conclusion]`` what a proof implies beyond the
    claim; ``falsify(cert, an, n_traj, rng, fb, flow, Xg, f) -> dict`` level C's
    simulation (``f`` the certified function as a fast polynomial);
    ``certificate_optional_keys`` the certificate object's optional keys (a split
    bound's ``pieces``). A kind in a module of its own is :meth:`from_module`.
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
        ``consequences``, no optional certificate keys (``CERTIFICATE_OPTIONAL_KEYS``)."""
        return cls(name, module.load_claim, module.derive, module.conclude, module.claim,
                   module.sentence, getattr(module, "checks", lambda cert, timeless: []),
                   getattr(module, "timeless", _infinite_horizon),
                   getattr(module, "consequences", lambda prob: []), module.simulate,
                   getattr(module, "CERTIFICATE_OPTIONAL_KEYS", ()))


def _infinite_horizon(prob) -> bool:
    return prob.horizon_kind == "infinite"


KINDS: dict[str, CheckerKind] = {
    k.name: k
    for k in (
        CheckerKind.from_module(fmt.PROBLEM_KIND, kind_bound),
        CheckerKind.from_module(fmt.BARRIER_KIND, kind_barrier),
        CheckerKind.from_module(fmt.LYAPUNOV_KIND, kind_lyapunov),
        CheckerKind.from_module(fmt.PEAK_KIND, kind_peak),
    )
}

__all__ = ["KINDS", "CheckerKind"]
