"""The ``barrier_safety`` kind, as the checker knows it: claim, obligations, conclusion,
words, level C (docs/certificate-kinds.md).

With B the certificate's function, epsilon and decay kappa its parameters, the
obligations (:func:`derive`) are: initial ``-B(0, z)`` on X0; cell j
``-(dB/dtau + grad B . f_j) - kappa B`` on X and the region (times tau(1 - tau) when
finite; one per vertex of W for a non-polynomial cell, as for the terminal-cost bound);
face (i, side) ``B|_{z_i+1 = side} - eps`` on the face of the box X (stay_in_X); unsafe
``B - eps`` on XU (avoid_XU).  A state whose dynamics row is identically zero in every
cell (an uncertain parameter) and whose X0 interval lies in [-1, 1] is constant along
every trajectory and never reaches its own faces: those two faces are optional
(:func:`sosvv.checker.obligations.constant_states`, docs/certificate-kinds.md).  The
claim is proved iff ``margin_proved > 0`` (:func:`conclude`).

Level C (:func:`simulate`): trajectories from X0 must not leave X (stay_in_X) or, while
in X, enter XU (avoid_XU), and B must stay below its certified ceiling.  "For all
t >= 0" is simulated over :data:`sosvv.checker.falsify.INFINITE_HORIZON` normalized
time units.
"""

from __future__ import annotations

from sosvv import format as fmt

from . import poly as P
from .box import derive_box
from .errors import MalformedCertificate
from .loader import Certificate
from .obligations import (
    DerivedObligation,
    _cell_constraints,
    _faces,
    _feasibility_checks,
    _is_box,
    constant_states,
    robust_fields,
    robust_label,
    time_constraint,
)
from .outcomes import ClaimCode
from .verify import _robust_words, worst_charge


def load_claim(d: dict, claim: dict, nvars: int, XU) -> dict:
    """barrier_safety: the form (stay_in_X / avoid_XU, which needs XU) and the horizon."""
    form, hkind = claim["form"], claim["horizon"]
    if form not in fmt.BARRIER_FORMS:
        raise MalformedCertificate("problem.claim.form", f"unknown form {form!r}")
    if hkind not in fmt.BARRIER_HORIZONS:
        raise MalformedCertificate("problem.claim.horizon", f"unknown horizon {hkind!r}")
    if form == "avoid_XU" and XU is None:
        raise MalformedCertificate("problem.sets.XU", "the avoid_XU form needs XU")
    return {"form": form, "horizon_kind": hkind}


def derive(cert: Certificate) -> list[DerivedObligation]:
    """barrier_safety obligations: ``-B(0, z)`` on X0, ``-(dB/dtau + grad B . f_j) -
    kappa B`` per cell, and ``B - eps`` on each face (stay_in_X) or on XU (avoid_XU)."""
    prob = cert.problem
    n = prob.nvars
    B = cert.value_function
    eps = cert.params["epsilon"]
    kappa = cert.params["decay"]
    finite = prob.horizon_kind == "finite"
    tc = time_constraint(n) if finite else None
    no_tau = () if finite else (0,)
    out = [
        DerivedObligation(
            "initial", None, "initial", P.scale(P.substitute_value(B, 0, 0), -1),
            {("X0", k): g for k, g in enumerate(prob.X0)}, prob.X0, not finite, n,
            fixed=((0, 0.0),),
        )
    ]  # fmt: skip
    for j, cell in enumerate(prob.cells):
        for vx, field in robust_fields(cell, n):
            lie = P.lie_derivative(B, field)
            target = P.scale(P.add(lie, P.scale(B, kappa)), -1)
            label = robust_label(j, vx)
            out.append(
                DerivedObligation(
                    "cell", j, label, target, _cell_constraints(prob, j, tc),
                    ((tc,) if tc else ()) + prob.X + cell.region, not finite, n, vertex=vx,
                )
            )  # fmt: skip
    minus_eps = P.constant(-eps, n)
    if prob.form == "stay_in_X":
        out += _faces(
            prob, lambda var, side: P.add(P.substitute_value(B, var, side), minus_eps), tc, no_tau,
            constant_states(prob),
        )
    else:
        out.append(
            DerivedObligation(
                "unsafe", None, "unsafe", P.add(B, minus_eps),
                ({(fmt.TIME_SET, None): tc} if tc else {})
                | {("XU", k): g for k, g in enumerate(prob.XU or ())},
                ((tc,) if tc else ()) + (prob.XU or ()), not finite, n,
            )
        )  # fmt: skip
    return out


def conclude(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """barrier_safety: ``margin_proved = (eps - r_guard) - (r_initial + R) > 0`` with
    r_guard the largest face (stay_in_X) or the unsafe charge, and R the largest
    cell charge (finite horizon) or that divided by the decay (infinite)."""
    prob = cert.problem
    eps = cert.params["epsilon"]
    guard = worst_charge(by_kind, "face" if prob.form == "stay_in_X" else "unsafe")
    drift = worst_charge(by_kind, "cell")
    if prob.horizon_kind == "infinite":
        drift = drift / cert.params["decay"] if cert.params["decay"] > 0 else None
    if drift is None:
        return False, {}, "an infinite horizon needs a positive decay"
    start = worst_charge(by_kind, "initial")
    margin = (eps - guard) - (start + drift)
    why = "" if margin > 0 else (
        f"eps - r_guard = {P.to_float(eps - guard):.6g} does not exceed "
        f"r_initial + r_cell = {P.to_float(start + drift):.6g}"
    )  # fmt: skip
    return margin > 0, {"margin_proved": margin}, why


def claim(prob) -> ClaimCode:
    """What a proof establishes: :attr:`ClaimCode.STAYS_IN_X` or :attr:`ClaimCode.AVOIDS_XU`."""
    return ClaimCode.STAYS_IN_X if prob.form == "stay_in_X" else ClaimCode.AVOIDS_XU


def sentence(cert: Certificate, figures: dict) -> str:
    """barrier_safety: stays in X, or never enters XU, on [0, T] or for all t >= 0."""
    prob = cert.problem
    when = "for all t >= 0" if prob.horizon_kind == "infinite" else "on [0, T]"
    if prob.form == "stay_in_X":
        return f"every trajectory from X0 stays in X {when}{_robust_words(prob)}"
    return f"no trajectory from X0 that stays in X enters XU {when}{_robust_words(prob)}"


def checks(cert: Certificate, timeless: bool) -> list[str]:
    """A barrier's problem-level conditions: epsilon > 0; decay kappa >= 0 (> 0 for an
    infinite horizon, which must not involve time); the stay_in_X form needs X to be
    exactly the box ``1 - z_i^2 >= 0`` and X0 shown inside it."""
    prob = cert.problem
    n = prob.nvars
    out = _feasibility_checks(cert, "an infinite horizon", timeless)
    kappa = cert.params["decay"]
    if kappa < 0 or (prob.horizon_kind == "infinite" and kappa <= 0):
        out.append("decay must be >= 0 (> 0 for an infinite horizon)")
    if prob.form == "stay_in_X":
        if not _is_box(prob.X, n):
            out.append("the stay_in_X form needs X to be exactly the box 1 - z_i^2 >= 0")
        box = derive_box(prob.X0, n)
        if not all(b is not None and -1 <= b[0] and b[1] <= 1 for b in box[1:]):
            out.append("X0 is not shown to lie inside X (its inequalities imply no such box)")
    return out


def simulate(cert, an, n_traj, rng, fb, flow, Xg, B) -> dict:
    """Trajectories from X0: stay_in_X - they must not leave X; avoid_XU - while in X
    they must not enter XU; in both forms B must stay below its certified ceiling
    ``max e_initial + max e_cell`` (``/ kappa`` for an infinite horizon)."""
    import numpy as np

    from .falsify import (_NO_X0_SAMPLE, INFINITE_HORIZON, _FastPoly, _inside, _sample_set,
                          _worst_charge)

    prob = cert.problem
    nvars = prob.nvars
    starts = _sample_set(prob.X0, nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return dict(_NO_X0_SAMPLE)
    t_end = 1.0 if prob.horizon_kind == "finite" else INFINITE_HORIZON
    XU = [_FastPoly(g, nvars) for g in (prob.XU or ())]
    kappa = P.to_float(cert.params["decay"])
    drift = _worst_charge(an, "cell")
    if prob.horizon_kind == "infinite" and kappa > 0:
        drift /= kappa
    ceiling = _worst_charge(an, "initial") + drift
    left, entered, failed, refuted, worst_B = 0, 0, 0, None, -np.inf
    for z0 in starts:
        run = flow.run(z0[1:], t_end)
        if run is None:
            failed += 1
            continue
        pts, _ = run
        tau = pts[:, :1].copy()
        if prob.horizon_kind == "infinite":
            pts = pts.copy()
            pts[:, 0] = 0.0  # time-invariant certificate
        inside = _inside(Xg, pts)
        first_out = len(pts) if inside.all() else int(np.argmin(inside))
        if first_out < len(pts):
            left += 1
            if prob.form == "stay_in_X" and refuted is None:
                refuted = (f"trajectory from z0 = {list(map(float, z0[1:]))} leaves X at "
                           f"tau = {float(tau[first_out, 0]):.4g}")  # fmt: skip
        seg = pts[:first_out]
        if XU and len(seg):
            hit = _inside(XU, seg, tol=-1e-9)
            if hit.any():
                entered += 1
                if refuted is None:
                    refuted = (f"trajectory from z0 = {list(map(float, z0[1:]))} enters XU "
                               "while in X")  # fmt: skip
        if len(seg):
            bmax = float(np.max(B(seg)))
            worst_B = max(worst_B, bmax)
            if bmax > ceiling + 1e-7 * (1 + abs(bmax)) and refuted is None:
                refuted = (f"B reaches {bmax:.6g} > {ceiling:.3g} along the trajectory from "
                           f"z0 = {list(map(float, z0[1:]))}")  # fmt: skip
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "entered_XU_share": round(entered / len(starts), 6),
        "integration_failures": failed,
        "worst_B_along_trajectories": None if worst_B == -np.inf else worst_B,
    }
    if refuted:
        details["_refuted"] = refuted
    return details
