"""Levels A and B, and :func:`verify_certificate` which runs the requested levels.

Residual accounting (shared by A and B).  For an obligation p = s0 + sum s_k g_k
let r = p - b0^T Q0 b0 - sum_k (b_k^T Q_k b_k) g_k, computed exactly.  A
monomial x^alpha of r that is a product b0_i b0_j of the s0 basis is absorbed
into s0 (Peyrl-Parrilo): ``Q0[i, j] += r_alpha / n_alpha`` for each of the
n_alpha ordered pairs of that class.  The rest r' is charged on the box B the
set's own inequalities imply: on the set, ``p >= -e`` with
``e = sum |r'_alpha| prod R_i^alpha_i >= sup_B |r'|``.  Then

    gamma_proved = gamma + e_initial + e_terminal + max_j e_cell_j

(normalized time has length 1), and the claim is proved iff every Gram block
(with the absorption) is PSD and gamma_proved <= claim.bound.  The other kinds
(barrier_safety, lyapunov) combine the charges as :func:`conclude` says.

Level A decides PSD exactly or with ball arithmetic after the absorption;
level B applies Rump's floating-point criterion to the blocks as stored, with the
absorbed residual and the rounding of the entries to binary64 as entrywise radius.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .box import derive_box, radii
from .coverage import Coverage, check_coverage
from .loader import Certificate, Multiplier, Obligation
from .obligations import (
    QUADRATIC_CHARGE,
    DerivedObligation,
    match,
    problem_level_problems,
    structural_problems,
)
from .psd import psd_exact_or_ball, rump_posdef, unpack
from .outcomes import Category, ClaimCode, Conclusion, ConclusionCode, Status
from .report import INCONCLUSIVE, PROVED, REFUTED, LevelReport, ObligationResult, Report

LEVELS = ("A", "B", "C")


@dataclass
class Residual:
    """The exact residual of one obligation and how it is accounted for."""

    s0: int | None  # index of the s0 multiplier
    absorbed: dict  # alpha -> (r_alpha, [(i, j), ...]) absorbed into s0
    rest: P.Poly  # charged on the box
    charge: Fraction | None  # sup bound of ``rest`` on the box, None if no box
    unbounded: tuple[int, ...]  # variables of ``rest`` without a derived bound
    blocker: str | None = None  # why ``rest`` cannot be charged at all


def residual(d: DerivedObligation, o: Obligation) -> Residual:
    """The exact residual ``r = p - b0' Q0 b0 - sum_k (b_k' Q_k b_k) g_k`` of one
    obligation, split into what s0 absorbs (Peyrl-Parrilo) and the rest charged
    on the set's box (see the module docstring)."""
    r = dict(d.target)
    s0 = None
    for k, m in enumerate(o.multipliers):
        if m.constraint is None and s0 is None:
            s0 = k
        s = P.gram_form(m.basis, m.gram)
        if m.constraint is None:
            P.add_into(r, s, -1)
        elif m.constraint in d.constraints:
            P.add_into(r, P.mul(s, d.constraints[m.constraint]), -1)
    absorbed = {}
    if s0 is not None:
        classes = P.product_classes(o.multipliers[s0].basis)
        for alpha in list(r):
            pairs = classes.get(alpha)
            if pairs:
                absorbed[alpha] = (r.pop(alpha), pairs)
    if not r:
        return Residual(s0, absorbed, r, Fraction(0), ())
    if d.charge == QUADRATIC_CHARGE:
        # charged against eps |z|^2: |z^alpha| <= |z|^2 on [-1, 1]^n needs |alpha| >= 2
        low = sorted(e for e in r if sum(e) <= 1)
        if low:
            why = f"residual has terms of degree <= 1 ({len(low)}), which eps |z|^2 cannot absorb"
            return Residual(s0, absorbed, r, None, (), why)
        return Residual(s0, absorbed, r, sum((abs(c) for c in r.values()), Fraction(0)), ())
    R = radii(derive_box(d.set_polys, d.nvars))
    charge = P.box_norm(r, R)
    unbounded = tuple(sorted(i for i in P.variables_used(r) if R[i] is None))
    return Residual(s0, absorbed, r, charge, unbounded)


def absorbed_gram(m: Multiplier, absorbed: dict) -> list[list[Fraction]]:
    """The s0 Gram matrix with the absorbed residual: ``Q0[i, j] += r_alpha / n_alpha``
    for each of the n_alpha ordered pairs (i, j) with b_i b_j = x^alpha."""
    n = len(m.basis)
    Q = unpack(m.gram, n)
    Q = [list(row) for row in Q]
    for ra, pairs in absorbed.values():
        delta = ra / len(pairs)
        for i, j in pairs:
            if i <= j:  # (i, j) and (j, i) are the same stored entry
                Q[i][j] += delta
                if i != j:
                    Q[j][i] = Q[i][j]
    return Q


def _min_eig(Q: Sequence[Sequence]) -> float | None:
    try:
        import numpy as np

        lam = float(np.linalg.eigvalsh(np.array([[P.to_float(x) for x in row] for row in Q]))[0])
        return lam if math.isfinite(lam) else None
    except Exception:  # noqa: BLE001 - informative only
        return None


def _result(d: DerivedObligation, o: Obligation | None, **kw) -> ObligationResult:
    return ObligationResult(
        name=o.name if o is not None else d.label, kind=d.kind, cell=d.cell, **kw
    )


def _charge_fields(res: Residual) -> dict:
    if res.charge is None:
        return {}
    return {
        "residual_bound": fmt.encode_number(res.charge),
        "residual_bound_float": P.report_float(res.charge),
    }


def _unbounded_reason(res: Residual, variables) -> str:
    names = ", ".join(variables[i] for i in res.unbounded)
    return f"residual involves {names}, which the set's inequalities do not bound"


def _psd_done(d, o, res: Residual, variables) -> ObligationResult:
    """Every block passed: proved, unless the residual cannot be charged."""
    if res.charge is None:
        why = res.blocker or _unbounded_reason(res, variables)
        return _result(d, o, status=INCONCLUSIVE, reason=why)
    return _result(d, o, status=PROVED, **_charge_fields(res))


def level_a_obligation(d, o, res: Residual, variables) -> ObligationResult:
    """Level A on one obligation: every Gram block (s0 with the absorption) PSD by
    an exact or ball-arithmetic LDL^T, and the residual charged."""
    for k, m in enumerate(o.multipliers):
        Q = absorbed_gram(m, res.absorbed) if k == res.s0 else unpack(m.gram, len(m.basis))
        v = psd_exact_or_ball(Q)
        if v.status == "not_psd":
            return _result(
                d,
                o,
                status=REFUTED,
                failing_block=k,
                min_eigenvalue=_min_eig(Q),
                reason=f"Gram block {k} is not PSD ({v.method}: {v.detail} at step {v.pivot})",
                **_charge_fields(res),
            )
        if v.status != "psd":
            return _result(
                d,
                o,
                status=INCONCLUSIVE,
                failing_block=k,
                min_eigenvalue=_min_eig(Q),
                reason=f"Gram block {k}: {v.method} inconclusive ({v.detail})",
                **_charge_fields(res),
            )
    return _psd_done(d, o, res, variables)


def _to_float_block(m: Multiplier) -> tuple[list[list[float]], Fraction]:
    """Round to binary64; return the matrix and the largest rounding error."""
    err = Fraction(0)
    flat = []
    for q in m.gram:
        f = P.to_float(q)
        if not math.isfinite(f):
            return unpack([math.inf] * len(m.gram), len(m.basis)), Fraction(0)
        e = abs(q - Fraction(f))
        err = max(err, e)
        flat.append(f)
    return unpack(flat, len(m.basis)), err


def level_b_obligation(d, o, res: Residual, variables) -> ObligationResult:
    """Level B on one obligation: Rump's criterion on the blocks as stored, with
    the rounding to binary64 and the absorbed share as entrywise radius."""
    for k, m in enumerate(o.multipliers):
        A, rho = _to_float_block(m)
        if k == res.s0:  # entrywise radius: rounding error + largest absorbed share
            rho += max(
                (abs(ra) / len(pairs) for ra, pairs in res.absorbed.values()), default=Fraction(0)
            )
        v = rump_posdef(A, rho)
        if v.status != "psd":
            return _result(
                d,
                o,
                status=INCONCLUSIVE,
                failing_block=k,
                min_eigenvalue=_min_eig(A),
                reason=f"Gram block {k}: {v.method} not conclusive ({v.detail})",
                **_charge_fields(res),
            )
    return _psd_done(d, o, res, variables)


@dataclass
class Analysis:
    """Everything the levels share: derived obligations, pairing, residuals."""

    cert: Certificate
    pairs: list
    problems: list[str]
    residuals: dict  # index into pairs -> Residual
    structural: dict  # index into pairs -> list[str]
    seconds: float
    coverage: Coverage | None = None  # exact: the cells cover X x [0, 1] (shared by A and B)


def analyse(cert: Certificate) -> Analysis:
    """Derive the obligations (the kind's registry entry), pair them with the file's,
    prove coverage, and compute every residual: what levels A and B share."""
    t0 = time.perf_counter()
    from .kinds import KINDS

    pairs, problems = match(cert, KINDS[cert.problem.kind].derive(cert))
    problems = problem_level_problems(cert) + problems
    coverage = check_coverage(cert.problem)
    if not coverage.proved:  # no claim stands on cells that leave part of X uncovered
        problems.insert(0, coverage.message)
    if cert.pieces:  # split certificate: the pieces tile [0, 1] x [-1, 1]^n, faces agree
        from .gluing import grid_problems

        problems = grid_problems(cert) + problems
    if any(c.model_eps is not None for c in cert.problem.cells):
        from .enclosure import enclosure_problems  # non-polynomial cells: |F - p| <= eps

        problems = problems + enclosure_problems(cert)
    residuals, structural = {}, {}
    for i, (d, o) in enumerate(pairs):
        if o is None:
            continue
        structural[i] = structural_problems(d, o, cert.problem.variables)
        residuals[i] = residual(d, o)
    return Analysis(
        cert, pairs, problems, residuals, structural, time.perf_counter() - t0, coverage
    )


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


def conclude(cert: Certificate, charges: dict) -> tuple[bool | None, dict, str]:
    """Whether the residual charges still prove the claim, the certified figures,
    and a sentence when they do not.  ``None``: a charge is missing.  Each kind's
    rule is its entry's ``conclude`` in :data:`sosvv.checker.kinds.KINDS`.
    """
    from .kinds import KINDS

    if any(c is None for c in charges.values()):
        return None, {}, ""
    by_kind: dict[str, list[Fraction]] = {}
    for (kind, *_), c in charges.items():
        by_kind.setdefault(kind, []).append(c)
    return KINDS[cert.problem.kind].conclude(cert, charges, by_kind)


def worst_charge(by_kind: dict, kind: str) -> Fraction:
    """The largest charge of the obligations of ``kind`` (0 when there is none)."""
    return max(by_kind.get(kind, []), default=Fraction(0))


def conclude_bound(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """terminal_cost_bound: ``gamma_proved <= claim.bound``."""
    prob = cert.problem
    gp = gamma_proved(cert, charges)
    ok = gp <= prob.bound
    why = "" if ok else (
        f"gamma_proved {P.to_float(gp):.10g} exceeds the claimed bound "
        f"{P.to_float(prob.bound):.10g}"
    )  # fmt: skip
    return ok, {"gamma_proved": gp}, why


def conclude_barrier(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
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


def conclude_lyapunov(cert: Certificate, charges: dict, by_kind: dict) -> tuple[bool, dict, str]:
    """lyapunov: ``eps_positive = eps - R_positive > 0``, ``eps_cell = eps - max_j
    R_cell_j > 0`` and ``level_proved = level - max_faces r_face > 0``."""
    eps = cert.params["epsilon"]
    figures = {
        "eps_positive": eps - worst_charge(by_kind, "positive"),
        "eps_cell": eps - worst_charge(by_kind, "cell"),
        "level_proved": cert.params["level"] - worst_charge(by_kind, "face"),
    }
    bad = [k for k, v in figures.items() if v <= 0]
    why = "" if not bad else ", ".join(f"{k} = {P.to_float(figures[k]):.6g} <= 0" for k in bad)
    return not bad, figures, why


def run_rigorous_level(an: Analysis, level: str) -> LevelReport:
    """Run level A or B on every obligation and decide the claim (:func:`conclude`)."""
    t0 = time.perf_counter()
    engine = level_a_obligation if level == "A" else level_b_obligation
    variables = an.cert.problem.variables
    results, charges = [], {}
    for i, (d, o) in enumerate(an.pairs):
        t1 = time.perf_counter()
        if o is None:
            r = _result(d, None, status=REFUTED, reason="obligation missing from the certificate")
            charges[d.key] = None
        elif an.structural[i]:
            r = _result(d, o, status=REFUTED, reason="; ".join(an.structural[i]))
            charges[d.key] = an.residuals[i].charge
        else:
            r = engine(d, o, an.residuals[i], variables)
            charges[d.key] = an.residuals[i].charge
        r.seconds = time.perf_counter() - t1
        results.append(r)
    ok, figures, why = conclude(an.cert, charges)
    all_proved = all(r.status == PROVED for r in results) and not an.problems
    if all_proved and ok:
        status = PROVED
    elif any(r.status == REFUTED for r in results) or an.problems or (all_proved and ok is False):
        status = Status.REJECTED
    else:
        status = INCONCLUSIVE
    details = {"claim": why} if all_proved and why else {}
    if an.coverage is not None:
        details["coverage"] = an.coverage.message
    if an.cert.pieces and not any("piece" in p for p in an.problems):
        details["pieces"] = (f"{len(an.cert.pieces)} pieces tile [0, 1] x [-1, 1]^n and agree "
                             "on every shared state face: proved (exact)")
    gp = figures.get("gamma_proved")
    return LevelReport(
        level=level,
        status=status,
        gamma_proved=None if gp is None else fmt.encode_number(gp),
        gamma_proved_float=P.report_float(gp),
        obligations=results,
        seconds=time.perf_counter() - t0 + an.seconds,
        details=details,
        figures={k: fmt.encode_number(v) for k, v in figures.items()},
    )


def claim_code(cert: Certificate) -> ClaimCode:
    """What a proof of this file establishes, as a code (see :func:`claim_sentence`)."""
    from .kinds import KINDS

    return KINDS[cert.problem.kind].claim(cert.problem)


def leaves_X_conclusion(prob, floor: Fraction) -> Conclusion:
    """A proved bound below ``floor <= min_X phi``: no trajectory from X0 stays in X
    on [0, T] (with XT: none stays in X and ends in XT), as a code and a sentence."""
    code = (ConclusionCode.NO_TRAJECTORY_STAYS_IN_X_AND_ENDS_IN_XT if prob.XT
            else ConclusionCode.NO_TRAJECTORY_STAYS_IN_X)
    ends = AND_ENDS_IN_XT if prob.XT else ""
    return Conclusion(code, f"{NO_TRAJECTORY_STAYS}{ends} (proved: the bound is below the "
                            f"cost's minimum on X, >= {P.to_float(floor):.6g})")


def claim_sentence(cert: Certificate, figures: dict | None = None) -> str:
    """What a proof of this file establishes, in the checker's own words."""
    from .kinds import KINDS

    return KINDS[cert.problem.kind].sentence(cert, figures or {})


def bound_sentence(cert: Certificate, figures: dict) -> str:
    """terminal_cost_bound: worst terminal cost <= claim.bound (and where it speaks)."""
    prob = cert.problem
    among = AMONG_ENDING_IN_XT if prob.XT else ""
    start = "" if x0_in_box(prob) else FROM_X0_CAP_X
    return (f"worst terminal cost <= {P.to_float(prob.bound):.10g}{start}{among}"
            f"{_robust_words(prob)}")


def barrier_sentence(cert: Certificate, figures: dict) -> str:
    """barrier_safety: stays in X, or never enters XU, on [0, T] or for all t >= 0."""
    prob = cert.problem
    when = "for all t >= 0" if prob.horizon_kind == "infinite" else "on [0, T]"
    if prob.form == "stay_in_X":
        return f"every trajectory from X0 stays in X {when}{_robust_words(prob)}"
    return f"no trajectory from X0 that stays in X enters XU {when}{_robust_words(prob)}"


def lyapunov_sentence(cert: Certificate, figures: dict) -> str:
    """lyapunov: {V < level_proved} is invariant and attracted to 0."""
    level = figures.get("level_proved")
    lv = f" {P.to_float(Fraction(level) if isinstance(level, str) else level):.6g}" if level else ""
    return (
        f"V is a Lyapunov function on X; {{V < level_proved{lv}}} is invariant and attracted to 0"
    )


def _robust_words(prob) -> str:
    """The claim's words for non-polynomial cells: the bound is for the true field F."""
    eps = [e for c in prob.cells if getattr(c, "model_eps", None) is not None for e in c.model_eps]
    if not eps:
        return ""
    return (f" for the non-polynomial system itself (model error |F - p| <= eps proved on every "
            f"cell, max eps {P.to_float(max(eps)):.3g} in normalised units)")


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


def bound_consequences(prob) -> list[Conclusion]:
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


def verify_certificate(
    cert: Certificate,
    levels: Sequence[str] = ("A", "B"),
    *,
    samples: int = 200,
    seed: int = 0,
    file: str = "<memory>",
) -> Report:
    """Run the requested levels on a loaded certificate and summarise.

    The file is ``proved`` iff every requested rigorous level (A, B) proves the
    claim and level C (if requested) refutes nothing; otherwise ``rejected``.
    """
    t0 = time.perf_counter()
    for lv in levels:
        if lv not in LEVELS:
            raise ValueError(f"unknown level {lv!r}; choose from {', '.join(LEVELS)}")
    prob = cert.problem
    report = Report(
        file=file,
        category=Category.REJECTED,
        claim=claim_code(cert),
        problem_name=prob.name,
        problem_hash=cert.problem_hash,
        claim_bound=None if prob.bound is None else fmt.encode_number(prob.bound),
        claim_bound_float=P.report_float(prob.bound),
        gamma=None if cert.gamma is None else fmt.encode_number(cert.gamma),
        gamma_float=P.report_float(cert.gamma),
        kind=prob.kind,
    )
    an = analyse(cert)
    report.problems = list(an.problems)
    for lv in ("A", "B"):
        if lv in levels:
            report.levels.append(run_rigorous_level(an, lv))
            an.seconds = 0.0  # charge the shared analysis once
    if "C" in levels:
        from .falsify import run_level_c

        report.levels.append(run_level_c(an, samples=samples, seed=seed))
    rigorous = [r for r in report.levels if r.level in ("A", "B")]
    refuted = any(r.status == REFUTED for r in report.levels if r.level == "C")
    if rigorous and all(r.status == PROVED for r in rigorous) and not refuted:
        report.category = Category.PROVED
        report.message = "claim proved: " + claim_sentence(cert, rigorous[0].figures)
        from .kinds import KINDS  # the registry imports this module

        for c in KINDS[prob.kind].consequences(prob):
            report.add_conclusion(c)
    else:
        bad = [
            f"level {r.level} {r.status}"
            for r in report.levels
            if r.status != PROVED and not (r.level == "C" and r.status != REFUTED)
        ]
        report.message = "; ".join(bad) if bad else "no rigorous level requested"
        if an.problems:
            report.message = "; ".join(an.problems[:3]) + ("; " + report.message if bad else "")
    report.seconds = time.perf_counter() - t0
    return report
