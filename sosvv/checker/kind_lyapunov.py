"""The ``lyapunov`` kind, as the checker knows it: claim, obligations, conclusion, words,
level C (docs/certificate-kinds.md).

With V the certificate's function, epsilon and level its parameters, the obligations
(:func:`derive`) are: positive ``V - eps |z|^2`` on X; cell j ``-grad V . f_j - eps
|z|^2`` on X and the region; face (i, side) ``V|_{z_i+1 = side} - level`` on the face
of the box X.  The claim is for all time (:func:`timeless`) and proved iff
``eps_positive``, ``eps_cell`` and ``level_proved`` are positive (:func:`conclude`).

**Robust form** (a file whose cells carry ``nonpolynomial`` blocks: the true field F
with ``|F_i - f_j,i| <= eps_i`` on cell j, re-proved by :mod:`.enclosure`). A model error
that does not vanish at 0 leaves no room for ``-grad V . F >= eps |z|^2`` near 0, so the
claim is an *ultimate bound* instead: with the parameters ``inner_level`` c_in and
``decrease`` delta, cell j's obligations are, one per vertex sigma of W = prod [-eps_i,
eps_i] (robust_fields), ``-grad V . (f_j + sigma eps) - delta`` on X, the region and
``V - c_in >= 0`` (the constraint set ``outside_inner_level``).  The Liouville
inequality is affine in w, so ``dV/dt <= -delta_proved`` along the true field wherever
``V >= c_in``.  Proved iff eps_positive, ``decrease_proved = delta - max_j R_cell_j``,
level_proved and ``level_proved - c_in`` are positive: then the component of
``{V < level_proved}`` containing 0 is invariant (on its boundary V = level_proved >= c_in,
so V decreases) and every trajectory from it enters ``{V <= c_in}`` within
``(level_proved - c_in) / decrease_proved`` normalised time units and stays there.
Convergence to 0 is *not* claimed.

Level C (:func:`simulate`): trajectories from the certified sublevel set must keep V
non-increasing (robust form: while V >= c_in) and stay in X, simulated over
:data:`sosvv.checker.falsify.INFINITE_HORIZON` normalized time units.
"""

from __future__ import annotations

from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .loader import Certificate
from .obligations import (
    QUADRATIC_CHARGE,
    DerivedObligation,
    _cell_constraints,
    _faces,
    _feasibility_checks,
    _is_box,
    robust_fields,
    robust_label,
    squared_norm,
)
from .outcomes import ClaimCode
from .verify import _robust_words, worst_charge

CERTIFICATE_OPTIONAL_KEYS = fmt.KIND_CERTIFICATE_OPTIONAL_KEYS[fmt.LYAPUNOV_KIND]  # robust form


def robust(prob) -> bool:
    """Some cell carries a ``nonpolynomial`` block: the file is of the robust form."""
    return any(c.model_eps is not None for c in prob.cells)


def load_claim(d: dict, claim: dict, nvars: int, XU) -> dict:
    """lyapunov: the claim has no fields beyond its statement."""
    return {}


def derive(cert: Certificate) -> list[DerivedObligation]:
    """lyapunov obligations: ``V - eps |z|^2`` on X (positive), ``-grad V . f_j -
    eps |z|^2`` per cell, and ``V|face - level`` on each face."""
    prob = cert.problem
    n = prob.nvars
    V = cert.value_function
    eps = cert.params["epsilon"]
    level = cert.params["level"]
    eps_norm = P.scale(squared_norm(n), eps)
    out = [
        DerivedObligation(
            "positive", None, "positive", P.sub(V, eps_norm),
            {("X", k): g for k, g in enumerate(prob.X)}, prob.X, True, n,
            no_constant_basis=True, charge=QUADRATIC_CHARGE,
        )
    ]  # fmt: skip
    if not robust(prob):
        for j, cell in enumerate(prob.cells):
            grad = P.lie_derivative(V, cell.dynamics)  # V has no tau: dV/dtau = 0
            out.append(
                DerivedObligation(
                    "cell", j, f"cell {j}", P.sub(P.scale(grad, -1), eps_norm),
                    _cell_constraints(prob, j, None), prob.X + cell.region, True, n,
                    no_constant_basis=True, charge=QUADRATIC_CHARGE,
                )
            )  # fmt: skip
    elif "inner_level" in cert.params and "decrease" in cert.params:  # else checks() rejects
        outside = P.add(V, P.constant(-cert.params["inner_level"], n))  # V - c_in >= 0
        minus_delta = P.constant(-cert.params["decrease"], n)
        for j, cell in enumerate(prob.cells):
            cons = _cell_constraints(prob, j, None) | {(fmt.INNER_LEVEL_SET, None): outside}
            for vx, field in robust_fields(cell, n):
                target = P.add(P.scale(P.lie_derivative(V, field), -1), minus_delta)
                out.append(DerivedObligation("cell", j, robust_label(j, vx), target, cons,
                                             prob.X + cell.region + (outside,), True, n,
                                             vertex=vx))
    minus_level = P.constant(-level, n)
    out += _faces(
        prob, lambda var, side: P.add(P.substitute_value(V, var, side), minus_level), None, (0,)
    )
    return out


def conclude(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """lyapunov: ``eps_positive = eps - R_positive > 0``, ``eps_cell = eps - max_j
    R_cell_j > 0`` and ``level_proved = level - max_faces r_face > 0``."""
    eps = cert.params["epsilon"]
    level_proved = cert.params["level"] - worst_charge(by_kind, "face")
    if robust(cert.problem):
        if "inner_level" not in cert.params or "decrease" not in cert.params:
            return False, {}, "the robust form's inner_level and decrease are missing"
        inner = cert.params["inner_level"]
        figures = {
            "eps_positive": eps - worst_charge(by_kind, "positive"),
            "decrease_proved": cert.params["decrease"] - worst_charge(by_kind, "cell"),
            "level_proved": level_proved,
            "level_above_inner": level_proved - inner,
        }
    else:
        figures = {
            "eps_positive": eps - worst_charge(by_kind, "positive"),
            "eps_cell": eps - worst_charge(by_kind, "cell"),
            "level_proved": level_proved,
        }
    bad = [k for k, v in figures.items() if v <= 0]
    why = "" if not bad else ", ".join(f"{k} = {P.to_float(figures[k]):.6g} <= 0" for k in bad)
    return not bad, figures, why


def claim(prob) -> ClaimCode:
    """What a proof establishes: :attr:`ClaimCode.LYAPUNOV`, or for the robust form
    :attr:`ClaimCode.ULTIMATE_BOUND`."""
    return ClaimCode.ULTIMATE_BOUND if robust(prob) else ClaimCode.LYAPUNOV


def sentence(cert: Certificate, figures: dict) -> str:
    """lyapunov: {V < level_proved} is invariant and attracted to 0."""
    level = figures.get("level_proved")
    lv = f" {P.to_float(Fraction(level) if isinstance(level, str) else level):.6g}" if level else ""
    if robust(cert.problem):
        c_in = P.to_float(cert.params["inner_level"])
        return (f"the component of {{V < level_proved{lv}}} containing 0 lies in X and is "
                f"invariant, and every trajectory from it enters {{V <= {c_in:.6g}}} in finite "
                f"time and stays there (an ultimate bound: convergence to 0 is not claimed)"
                f"{_robust_words(cert.problem)}")
    return (
        f"V is a Lyapunov function on X; {{V < level_proved{lv}}} is invariant and attracted to 0"
    )


def checks(cert: Certificate, timeless: bool) -> list[str]:
    """A Lyapunov file's problem-level conditions: epsilon > 0; nothing depends on time;
    X is exactly the box ``1 - z_i^2 >= 0``; every monomial of V has degree >= 2
    (``V(0) = 0`` and ``V >= eps |z|^2``)."""
    prob = cert.problem
    out = _feasibility_checks(cert, "the Lyapunov kind", timeless)
    if not _is_box(prob.X, prob.nvars):
        out.append("the Lyapunov kind needs X to be exactly the box 1 - z_i^2 >= 0 "
                   "(the faces bound only the box's boundary)")  # fmt: skip
    if any(sum(e) < 2 for e in cert.value_function):
        out.append("V has a monomial of degree < 2 (V(0) = 0 and V >= eps |z|^2 need >= 2)")
    have = [k for k in CERTIFICATE_OPTIONAL_KEYS if k in cert.params]
    if robust(prob) and len(have) != 2:
        out.append("a Lyapunov file with non-polynomial cells needs certificate.inner_level and "
                   "certificate.decrease (the robust form: an ultimate bound)")
    elif not robust(prob) and have:
        out.append(f"certificate.{have[0]} belongs to the robust form (non-polynomial cells); "
                   "this file has none")
    return out


def timeless(prob) -> bool:
    """A Lyapunov claim is for all time: tau ranges over [0, inf) and nothing may depend on it."""
    return True


def simulate(cert, an, n_traj, rng, fb, flow, Xg, V) -> dict:
    """Trajectories from the certified sublevel set ``{V < level - max e_face}`` within
    X: V must not increase and z must stay in X."""
    import numpy as np

    from .falsify import INFINITE_HORIZON, REL_TOL, _inside, _sample_set, _worst_charge

    prob = cert.problem
    nvars = prob.nvars
    level = P.to_float(cert.params["level"]) - _worst_charge(an, "face")
    inner = (P.to_float(cert.params["inner_level"])
             if robust(prob) and "inner_level" in cert.params else None)
    cand = _sample_set(prob.X, nvars, fb, 20 * n_traj, rng, {0: 0.0})
    starts = cand[V(cand) < level][:n_traj] if len(cand) else cand
    if not len(starts):
        return {"trajectories": 0, "note": "no sample point found in the sublevel set"}
    left, failed, refuted, final = 0, 0, None, 0.0
    for z0 in starts:
        run = flow.run(z0[1:], INFINITE_HORIZON)
        if run is None:
            failed += 1
            continue
        pts, _ = run
        pts = pts.copy()
        pts[:, 0] = 0.0
        if not _inside(Xg, pts).all():
            left += 1
            if refuted is None:
                refuted = f"trajectory from z0 = {list(map(float, z0[1:]))} leaves X"
        vals = V(pts)
        steps = np.diff(vals)
        if inner is not None:  # robust form: V must decrease only while V >= inner_level
            steps = steps[(vals[:-1] > inner) & (vals[1:] > inner)]
        rise = float(np.max(steps, initial=0.0))
        if rise > REL_TOL * (1 + float(np.max(np.abs(vals)))) and refuted is None:
            refuted = (f"V increases by {rise:.3g} along the trajectory from "
                       f"z0 = {list(map(float, z0[1:]))}")  # fmt: skip
        final = max(final, float(np.linalg.norm(pts[-1, 1:])))
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "integration_failures": failed,
        "largest_final_norm": final,
    }
    if refuted:
        details["_refuted"] = refuted
    return details
