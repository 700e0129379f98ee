"""The ``terminal_cost_bound`` kind, as the checker knows it: claim, obligations,
conclusion, words, level C (docs/certificate-format.md).

With z the states, tau in [0, 1] normalized time, f_j the dynamics and h_j the
running cost of cell j, phi the terminal cost and (v, gamma) the certificate's value
function and gamma, the obligations (:func:`derive`) are

* initial:  ``gamma - v(0, z) = s0 + sum_k s_k g_k``, g_k in X0;
* terminal: ``v(1, z) - phi(z) = s0 + sum_k s_k g_k``, g_k in XT (X when XT is null);
* cell j:   ``-(dv/dtau + grad_z v . f_j) - h_j = s0 + s_t tau (1 - tau) + sum_k s_k g_k``,
  g_k over X and over cell j's region.

Integrating the cell inequality along a trajectory that stays in X gives
``phi(z(1)) + int_0^1 h dtau <= v(0, z(0)) <= gamma`` - the claim.  With the exact
residual charges, ``gamma_proved = gamma + e_initial + e_terminal + max_j e_cell_j``
(:func:`gamma_proved`) and the claim is proved iff ``gamma_proved <= claim.bound``
(:func:`conclude`).  A split certificate (``pieces``, docs/splitting.md) has its own
obligations and gluing (:mod:`sosvv.checker.gluing`).

Level C (:func:`simulate`): a trajectory from X0 that stays in X, ends in XT (when the
problem has a terminal set: the claim is about those trajectories only) and ends with
``phi(z(1)) + int h > claim.bound + tol`` refutes the claim; ``v(tau, z) + int_0^tau h``
increasing by more than the tolerance refutes the cell obligations (they hold on X,
whatever the end point).  Reported: the share of trajectories that leave X (the claim's
assumption), the share that stay in X but end outside XT, and the tightness = worst
simulated cost (among those the claim is about) / bound.
"""

from __future__ import annotations

from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .box import derive_box, radii
from .loader import Certificate, _poly, parse_number
from .obligations import (DerivedObligation, _cell_constraints, robust_fields, robust_label,
                          time_constraint)
from .outcomes import ClaimCode, Conclusion, ConclusionCode
from .verify import _robust_words

CERTIFICATE_OPTIONAL_KEYS = fmt.CERTIFICATE_OPTIONAL_KEYS  # a split bound's ``pieces``


def load_claim(d: dict, claim: dict, nvars: int, XU) -> dict:
    """terminal_cost_bound: the terminal cost phi and the claimed bound."""
    return {"terminal_cost": _poly(d["terminal_cost"], "problem.terminal_cost", nvars, True),
            "bound": parse_number(claim["bound"], "problem.claim.bound")}


def derive(cert: Certificate) -> list[DerivedObligation]:
    """terminal_cost_bound obligations: ``gamma - v(0, z)`` on X0 (initial),
    ``v(1, z) - phi(z)`` on X (XT) (terminal), and per cell
    ``-(dv/dtau + grad v . f_j) - h_j`` on [0, 1] x X_j (cell j); a split
    certificate (``pieces``) has its own per-piece obligations and gluing
    (:func:`sosvv.checker.gluing.derive_split`)."""
    if cert.pieces:
        from .gluing import derive_split

        return derive_split(cert)
    prob = cert.problem
    n = prob.nvars
    v = cert.value_function
    out = []
    init = P.sub(P.constant(cert.gamma, n), P.substitute_value(v, 0, 0))
    out.append(
        DerivedObligation(
            "initial", None, "initial", init,
            {("X0", k): g for k, g in enumerate(prob.X0)}, prob.X0, True, n,
            fixed=((0, 0.0),),
        )
    )  # fmt: skip
    tset_name, tset = ("XT", prob.XT) if prob.XT is not None else ("X", prob.X)
    term = P.sub(P.substitute_value(v, 0, 1), prob.terminal_cost)
    out.append(
        DerivedObligation(
            "terminal", None, "terminal", term,
            {(tset_name, k): g for k, g in enumerate(tset)}, tset, True, n,
            fixed=((0, 1.0),),
        )
    )  # fmt: skip
    tc = time_constraint(n)
    for j, cell in enumerate(prob.cells):
        for vx, field in robust_fields(cell, n):
            lie = P.lie_derivative(v, field)
            target = P.sub(P.scale(lie, -1), cell.running_cost)
            label = robust_label(j, vx)
            out.append(
                DerivedObligation(
                    "cell", j, label, target, _cell_constraints(prob, j, tc),
                    ((tc,) if tc else ()) + prob.X + cell.region, False, n, vertex=vx,
                )
            )  # fmt: skip
    return out


def gamma_proved(cert: Certificate, charges: dict) -> Fraction | None:
    """gamma + e_initial + e_terminal + max_j e_cell_j; None if a charge is missing."""
    if any(c is None for c in charges.values()):
        return None
    if cert.pieces:
        from .gluing import gamma_proved_split

        return gamma_proved_split(cert, charges)
    e_cells = [c for (kind, _, _), c in charges.items() if kind == "cell"]
    return (
        cert.gamma
        + charges.get(("initial", None, None), Fraction(0))
        + charges.get(("terminal", None, None), Fraction(0))
        + max(e_cells, default=Fraction(0))
    )


def conclude(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """terminal_cost_bound: ``gamma_proved <= claim.bound``."""
    prob = cert.problem
    gp = gamma_proved(cert, charges)
    ok = gp <= prob.bound
    why = "" if ok else (
        f"gamma_proved {P.to_float(gp):.10g} exceeds the claimed bound "
        f"{P.to_float(prob.bound):.10g}"
    )  # fmt: skip
    return ok, {"gamma_proved": gp}, why


def claim(prob) -> ClaimCode:
    """What a proof establishes: :attr:`ClaimCode.COST_BOUND`."""
    return ClaimCode.COST_BOUND


def sentence(cert: Certificate, figures: dict) -> str:
    """terminal_cost_bound: worst terminal cost <= claim.bound (and where it speaks)."""
    prob = cert.problem
    among = AMONG_ENDING_IN_XT if prob.XT else ""
    start = "" if x0_in_box(prob) else FROM_X0_CAP_X
    return (f"worst terminal cost <= {P.to_float(prob.bound):.10g}{start}{among}"
            f"{_robust_words(prob)}")


NO_TRAJECTORY_STAYS = "no trajectory from X0 stays in X on [0, T]"
# appended to the terminal-cost claim when X0 is not shown inside X's box: the bound
# speaks of trajectories that stay in X, so of none that starts in X0 outside X
FROM_X0_CAP_X = " among trajectories from X0 that start in X (X0 is not shown inside X)"


def x0_in_box(prob) -> bool:
    """X0's own inequalities put every state in [-1, 1] (X's box)."""
    box = derive_box(prob.X0, prob.nvars)
    return all(b is not None and -1 <= b[0] and b[1] <= 1 for b in box[1:])
AND_ENDS_IN_XT = " and ends in XT"  # appended when the problem has a terminal set XT
# appended to the terminal-cost claim when the problem has a terminal set XT: the
# terminal obligation holds on XT only, so the bound says nothing about the others
AMONG_ENDING_IN_XT = " among trajectories that end in XT"


def leaves_X_conclusion(prob, floor: Fraction) -> Conclusion:
    """A proved bound below ``floor <= min_X phi``: no trajectory from X0 stays in X
    on [0, T] (with XT: none stays in X and ends in XT), as a code and a sentence."""
    code = (ConclusionCode.NO_TRAJECTORY_STAYS_IN_X_AND_ENDS_IN_XT if prob.XT
            else ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)
    ends = AND_ENDS_IN_XT if prob.XT else ""
    return Conclusion(code, f"{NO_TRAJECTORY_STAYS}{ends} (proved: the bound is below the "
                            f"cost's minimum on X, >= {P.to_float(floor):.6g})")


def consequences(prob) -> list[Conclusion]:
    """What a proved cost bound implies beyond itself: when ``bound < min_X phi``
    (:func:`cost_floor`) no trajectory stays in X (``phi(x(T)) <= bound < min_X phi``
    is impossible for one that does: the set of such trajectories is empty)."""
    floor = cost_floor(prob)
    if floor is not None and prob.bound < floor:
        return [leaves_X_conclusion(prob, floor)]
    return []


def cost_floor(prob) -> Fraction | None:
    """An exact lower bound of the cost on X: ``phi >= c0 - sup_box |phi - c0|``.

    The box is the one X's own inequalities imply; None when a running cost is
    present (the floor would need its sign) or phi involves an unbounded
    variable.
    """
    if any(c.running_cost for c in prob.cells):
        return None
    phi = prob.terminal_cost
    zero = (0,) * prob.nvars
    c0 = phi.get(zero, Fraction(0))
    rest = {e: c for e, c in phi.items() if e != zero}
    R = radii(derive_box(prob.X, prob.nvars))
    sup = P.box_norm(rest, R)
    return None if sup is None else c0 - sup


def simulate(cert, an, n_traj, rng, fb, flow, Xg, f) -> dict:
    """Trajectories from X0 that stay in X (and end in XT): their cost
    ``phi(z(1)) + int h`` must not exceed the bound, and ``v + int h`` (``f``) must not
    increase along them beyond the cells' residual charge."""
    import numpy as np

    from .falsify import _NO_X0_SAMPLE, REL_TOL, _FastPoly, _inside, _sample_set, _worst_charge

    prob = cert.problem
    nvars = prob.nvars
    starts = _sample_set(prob.X0, nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return dict(_NO_X0_SAMPLE)
    phi = _FastPoly(prob.terminal_cost, nvars)
    XTg = [_FastPoly(g, nvars) for g in prob.XT] if prob.XT else None
    bound = P.to_float(prob.bound)
    tol = REL_TOL * (1.0 + abs(bound)) + 1e-9
    left, worst, refuted, failed, outside_XT = 0, -np.inf, None, 0, 0
    for z0 in starts:
        run = flow.run(z0[1:], 1.0)
        if run is None:
            failed += 1
            continue
        pts, J = run
        if not _inside(Xg, pts).all():
            left += 1
            continue
        total = float(phi(pts[-1:])[0]) + float(J[-1])
        # with a terminal set the claim is about trajectories that end in XT
        # (tested strictly: a float end point on XT's boundary is no counterexample)
        in_XT = XTg is None or bool(_inside(XTg, pts[-1:], tol=-1e-9)[0])
        if not in_XT:
            outside_XT += 1
        else:
            worst = max(worst, total)
        if in_XT and total > bound + tol and refuted is None:
            refuted = (
                f"trajectory from z0 = {list(map(float, z0[1:]))} stays in X"
                f"{', ends in XT' if XTg is not None else ''} and has "
                f"cost {total:.10g} > bound {bound:.10g}"
            )
        mono = f(pts) + J
        rise = np.max(np.diff(mono), initial=0.0)
        if (
            rise > tol * (1 + float(np.max(np.abs(mono)))) + _worst_charge(an, "cell")
            and refuted is None
        ):
            refuted = (
                f"v + int h increases by {rise:.3g} along the trajectory from z0 = "
                f"{list(map(float, z0[1:]))}"
            )
    stayed = len(starts) - left - failed - outside_XT
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        **({"ended_outside_XT_share": round(outside_XT / len(starts), 6)} if XTg else {}),
        "integration_failures": failed,
        "worst_simulated_cost": None if stayed == 0 else float(worst),
        "tightness": None if stayed == 0 or bound <= 0 else float(worst) / bound,
    }
    if refuted:
        details["_refuted"] = refuted
    return details
