"""Levels A and B, and the analysis the levels share (:func:`analyse`).

Residual accounting (shared by A and B).  For an obligation p = s0 + sum s_k g_k
let r = p - b0^T Q0 b0 - sum_k (b_k^T Q_k b_k) g_k, computed exactly.  A
monomial x^alpha of r that is a product b0_i b0_j of the s0 basis is absorbed
into s0 (Peyrl-Parrilo): ``Q0[i, j] += r_alpha / n_alpha`` for each of the
n_alpha ordered pairs of that class.  The rest r' is charged on the box B the
set's own inequalities imply: on the set, ``p >= -e`` with
``e = sum |r'_alpha| prod R_i^alpha_i >= sup_B |r'|``.  Then

    gamma_proved = gamma + e_initial + e_terminal + max_j e_cell_j

(normalized time has length 1), and the claim is proved iff every Gram block
(with the absorption) is PSD and gamma_proved <= claim.bound.  Each kind combines the
charges as its registry entry's ``conclude`` says (:func:`conclude`; the driver
:mod:`sosvv.checker.driver` runs the levels and passes the entry down).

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
    structural_problems,
)
from .psd import psd_exact_or_ball, rump_posdef, unpack
from .outcomes import Status
from .report import INCONCLUSIVE, PROVED, REFUTED, LevelReport, ObligationResult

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
    entry: object = None  # the kind's registry entry (sosvv.checker.kinds.CheckerKind)


def analyse(cert: Certificate, entry) -> Analysis:
    """Derive the obligations (``entry``, the kind's registry entry, passed down by the
    driver :mod:`sosvv.checker.driver`), pair them with the file's, add the kind's
    problem-level ``checks``, prove coverage, and compute every residual: what levels A,
    B and C share."""
    t0 = time.perf_counter()
    pairs, problems = match(cert, entry.derive(cert))
    timeless = entry.timeless(cert.problem)
    problems = entry.checks(cert, timeless) + problems
    coverage = check_coverage(cert.problem, timeless)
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
        cert, pairs, problems, residuals, structural, time.perf_counter() - t0, coverage, entry
    )


def conclude(cert: Certificate, charges: dict, entry) -> tuple[bool | None, dict, str]:
    """Whether the residual charges still prove the claim, the certified figures,
    and a sentence when they do not.  ``None``: a charge is missing.  Each kind's
    rule is its registry entry's (``entry``) ``conclude``.
    """
    if any(c is None for c in charges.values()):
        return None, {}, ""
    by_kind: dict[str, list[Fraction]] = {}
    for (kind, *_), c in charges.items():
        by_kind.setdefault(kind, []).append(c)
    return entry.conclude(cert, charges, by_kind)


def worst_charge(by_kind: dict, kind: str) -> Fraction:
    """The largest charge of the obligations of ``kind`` (0 when there is none)."""
    return max(by_kind.get(kind, []), default=Fraction(0))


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
    ok, figures, why = conclude(an.cert, charges, an.entry)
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


def _robust_words(prob) -> str:
    """The claim's words for non-polynomial cells: the bound is for the true field F."""
    eps = [e for c in prob.cells if getattr(c, "model_eps", None) is not None for e in c.model_eps]
    if not eps:
        return ""
    return (f" for the non-polynomial system itself (model error |F - p| <= eps proved on every "
            f"cell, max eps {P.to_float(max(eps)):.3g} in normalised units)")


