"""The bound kind (``terminal_cost_bound`` files): the worst-cost bound of :mod:`sosvv.bound`.

Its relaxation is :class:`sosvv.relaxation.sos.SOSRelaxation`, solved and backed
off by :func:`sosvv.bound.bound`; its blocks are
:func:`sosvv.certificate.problem_block` and ``certificate_block``.  This module
gives them the shape every kind has (:class:`sosvv.kinds.Kind`).
"""

from __future__ import annotations

from ..format import PROBLEM_KIND


def solve(problem, order: int, options):
    """:func:`sosvv.bound.bound` at ``order`` with the options' solver, settings, back-offs
    (``"default"``: the default ladder; None: no margin re-solve), the margin re-solves'
    own settings and extra keywords."""
    from ..bound import DEFAULT_BACKOFFS, bound

    margin = DEFAULT_BACKOFFS if options.backoffs == "default" else options.backoffs
    return bound(problem, order, solver=options.solver, settings=options.settings,
                 margin_settings=options.margin_settings, margin=margin,
                 progress=options.progress, **options.extra)


def found(result) -> bool:
    """A margin solution exists, so there is a certificate to write."""
    return result.margin is not None


def write(problem, result, path, command: str | None = None):
    """Write the result's certificate (:func:`sosvv.bound.write_order_certificate`)."""
    from ..bound import write_order_certificate

    return write_order_certificate(result, path, command=command)


def problem_block(problem, options, committed: dict | None = None) -> dict:
    """The ``problem`` object, with the committed file's claim (bound and statement)
    when one is given: the bound is the solve's, so a pin compares the rest."""
    from ..certificate import problem_block as block

    if committed is None:
        return block(problem.normalized, 0.0)
    claim = committed["problem"]["claim"]
    out = block(problem.normalized, 0.0, claim["statement"])
    out["claim"]["bound"] = claim["bound"]  # the committed claim, exactly as written
    return out


def describe(result) -> str:
    """One line on the solve: gamma*, or an unbounded SOS program (and the order that said
    so, when the certificate is a lower order's, lifted)."""
    if not result.empty:
        return f"gamma* {result.dual_bound:.6g}"
    low = getattr(result, "solved_order", None)
    if low is None:
        return "SOS program unbounded"
    return f"SOS program unbounded at order {low} (certificate lifted to order {result.order})"


FILE_KIND = PROBLEM_KIND
SUFFIX = ""
