"""The ``peak_bound`` kind, as the checker knows it: claim, obligations, conclusion, words.

Claim: every trajectory from X0 that stays in X on [0, T] has ``p(x(t)) <= bound``
for every t in [0, T], p the file's ``problem.observable`` (in the normalised
states; Cho & Stockbridge, Fantuzzi & Goluskin 2020).  With v the certificate's
value function, gamma its gamma and the obligations, in Putinar form,

* initial: ``gamma - v(0, z) = s0 + sum_k s_k g_k``, g_k in X0;
* cell j:  ``-(dv/dtau + grad_z v . f_j) = s0 + s_t tau (1 - tau) + sum_k s_k g_k``,
  g_k over X and over cell j's region; for a non-polynomial cell (its ``nonpolynomial``
  block: the true field F with ``|F_i - f_j,i| <= eps_i``, re-proved by
  :mod:`.enclosure`) one such obligation per vertex sigma of W = prod [-eps_i, eps_i], with
  the field ``f_j + sigma eps``: the Liouville inequality is affine in the disturbance, so
  v decreases along every field in ``f_j + W``, the true one included;
* peak:    ``v(tau, z) - p(z) = s0 + s_t tau (1 - tau) + sum_k s_k g_k``, g_k in X,

with exact residual charges e_initial, e_cell (the largest over the cells) and
e_peak on the sets' boxes, a trajectory that stays in X has, at every tau in
[0, 1], ``p(z(tau)) <= v(tau, z(tau)) + e_peak <= v(0, z(0)) + tau e_cell + e_peak
<= gamma + e_initial + e_cell + e_peak =: gamma_proved``; the claim is proved iff
``gamma_proved <= claim.bound`` (and every Gram block is PSD).

Level C (:func:`simulate`) simulates trajectories from X0: one that stays in X
and whose largest sampled ``p`` exceeds the bound refutes the claim, and ``v``
rising along it by more than the cell charge refutes the cell obligations.
"""

from __future__ import annotations

from fractions import Fraction

from . import poly as P
from .loader import Certificate, _poly, parse_number
from .obligations import (DerivedObligation, _cell_constraints, robust_fields, robust_label,
                          time_constraint)
from .outcomes import ClaimCode
from .verify import _robust_words


def load_claim(d: dict, claim: dict, nvars: int, XU) -> dict:
    """peak_bound: the observable p (no time) and the claimed bound."""
    return {"observable": _poly(d["observable"], "problem.observable", nvars, True),
            "bound": parse_number(claim["bound"], "problem.claim.bound")}


def derive(cert: Certificate) -> list[DerivedObligation]:
    """peak_bound obligations: ``gamma - v(0, z)`` on X0, ``-(dv/dtau + grad v . f_j)``
    per cell on [0, 1] x X_j, and ``v - p`` on [0, 1] x X (the module docstring)."""
    prob = cert.problem
    n = prob.nvars
    v = cert.value_function
    tc = time_constraint(n)
    out = [
        DerivedObligation(
            "initial", None, "initial", P.sub(P.constant(cert.gamma, n), P.substitute_value(v, 0, 0)),
            {("X0", k): g for k, g in enumerate(prob.X0)}, prob.X0, True, n, fixed=((0, 0.0),),
        )
    ]  # fmt: skip
    for j, cell in enumerate(prob.cells):
        # a non-polynomial cell ("nonpolynomial" block): one obligation per vertex of W, with
        # the field p + vertex eps (robust_fields), so that v decreases along the true field
        for vx, field in robust_fields(cell, n):
            label = robust_label(j, vx)
            out.append(
                DerivedObligation(
                    "cell", j, label, P.scale(P.lie_derivative(v, field), -1),
                    _cell_constraints(prob, j, tc), (tc,) + prob.X + cell.region, False, n,
                    vertex=vx,
                )
            )  # fmt: skip
    peak_cons = {("time", None): tc} | {("X", k): g for k, g in enumerate(prob.X)}
    out.append(DerivedObligation("peak", None, "peak", P.sub(v, prob.extra["observable"]),
                                 peak_cons, (tc,) + prob.X, False, n))
    return out


def conclude(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """``gamma_proved = gamma + e_initial + max_j e_cell_j + e_peak <= claim.bound``."""
    worst = {k: max(by_kind.get(k, []), default=Fraction(0)) for k in ("initial", "cell", "peak")}
    gp = cert.gamma + sum(worst.values())
    bound = cert.problem.bound
    ok = gp <= bound
    why = "" if ok else (f"gamma_proved {P.to_float(gp):.10g} exceeds the claimed bound "
                         f"{P.to_float(bound):.10g}")
    return ok, {"gamma_proved": gp}, why


def claim(prob) -> ClaimCode:
    """What a proof establishes: :attr:`ClaimCode.PEAK_BOUND`."""
    return ClaimCode.PEAK_BOUND


def sentence(cert: Certificate, figures: dict) -> str:
    """The proved claim in words."""
    return (f"peak of the observable p over [0, T] <= {P.to_float(cert.problem.bound):.10g} "
            f"along every trajectory from X0 that stays in X on [0, T]"
            f"{_robust_words(cert.problem)}")


def simulate(cert: Certificate, an, n_traj: int, rng, fb, flow, Xg, v) -> dict:
    """Level C: trajectories from X0 that stay in X must keep p below the bound
    (and v non-increasing up to the cell charge); a violation refutes."""
    import numpy as np

    from .falsify import REL_TOL, _FastPoly, _inside, _sample_set, _worst_charge

    prob = cert.problem
    starts = _sample_set(prob.X0, prob.nvars, fb, n_traj, rng, {0: 0.0})
    if not len(starts):
        return {"trajectories": 0, "note": "no sample point found in X0"}
    p = _FastPoly(prob.extra["observable"], prob.nvars)
    bound = P.to_float(prob.bound)
    tol = REL_TOL * (1.0 + abs(bound)) + 1e-9
    drift = _worst_charge(an, "cell")
    left, failed, worst, refuted = 0, 0, -np.inf, None
    for z0 in starts:
        run = flow.run(z0[1:], 1.0, npts=401)
        if run is None:
            failed += 1
            continue
        pts, _ = run
        if not _inside(Xg, pts).all():
            left += 1  # the claim is about trajectories that stay in X
            continue
        vals = p(pts)
        k = int(np.argmax(vals))
        worst = max(worst, float(vals[k]))
        if vals[k] > bound + tol and refuted is None:
            refuted = (f"trajectory from z0 = {list(map(float, z0[1:]))} stays in X and reaches "
                       f"p = {float(vals[k]):.10g} > bound {bound:.10g} at tau = {pts[k, 0]:.4g}")
        vv = v(pts)
        rise = float(np.max(np.diff(vv), initial=0.0))
        if rise > tol * (1 + float(np.max(np.abs(vv)))) + drift and refuted is None:
            refuted = (f"v increases by {rise:.3g} along the trajectory from "
                       f"z0 = {list(map(float, z0[1:]))}")
    stayed = len(starts) - left - failed
    details = {
        "trajectories": len(starts),
        "left_X_share": round(left / len(starts), 6),
        "integration_failures": failed,
        "worst_simulated_peak": None if stayed == 0 else worst,
        "tightness": None if stayed == 0 or bound <= 0 else worst / bound,
    }
    if refuted:
        details["_refuted"] = refuted
    return details
