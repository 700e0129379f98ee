"""The checker's driver: one file through load -> derive -> check -> conclude -> falsify.

The top of the checker's layers.  It looks the file's kind up in the registry
(:data:`sosvv.checker.kinds.KINDS`) once and passes the entry down: to the loader
(:mod:`.loader`, the kind's claim fields and optional keys), to the analysis shared
by the levels (:func:`sosvv.checker.verify.analyse`: obligations, problem-level
checks, time domain), to levels A and B (:mod:`.verify`: the conclusion) and to
level C (:mod:`.falsify`: the simulation); what a proof establishes (claim code,
sentence, further conclusions) is the entry's too.  None of those modules imports
the registry or this one (tests/test_checker_imports.py).  The public functions are
re-exported by :mod:`sosvv.checker`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

from sosvv import format as fmt

from . import limits, loader
from . import poly as P
from .errors import MalformedCertificate
from .kinds import KINDS
from .loader import Certificate
from .outcomes import Category, ClaimCode
from .report import PROVED, REFUTED, Report
from .verify import LEVELS, analyse, run_rigorous_level


def load_file(path: str | os.PathLike) -> Certificate:
    """Read, parse and validate a certificate file (regular files only, within
    the limits of :mod:`sosvv.checker.limits`); raises MalformedCertificate."""
    return loader.load_file(path, KINDS)


def load_bytes(data: bytes) -> Certificate:
    """Load a certificate from bytes (strict JSON, then the schema); raises MalformedCertificate."""
    return loader.load_bytes(data, KINDS)


def load_document(doc) -> Certificate:
    """Validate an already-parsed JSON document (:func:`sosvv.checker.loader.parse_json_bytes`)."""
    return loader.load_document(doc, KINDS)


def claim_code(cert: Certificate) -> ClaimCode:
    """What a proof of this file establishes, as a code (see :func:`claim_sentence`)."""
    return KINDS[cert.problem.kind].claim(cert.problem)


def claim_sentence(cert: Certificate, figures: dict | None = None) -> str:
    """What a proof of this file establishes, in the checker's own words."""
    return KINDS[cert.problem.kind].sentence(cert, figures or {})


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
    entry = KINDS[prob.kind]  # looked up once, passed down
    report = Report(
        file=file,
        category=Category.REJECTED,
        claim=entry.claim(prob),
        problem_name=prob.name,
        problem_hash=cert.problem_hash,
        claim_bound=None if prob.bound is None else fmt.encode_number(prob.bound),
        claim_bound_float=P.report_float(prob.bound),
        gamma=None if cert.gamma is None else fmt.encode_number(cert.gamma),
        gamma_float=P.report_float(cert.gamma),
        kind=prob.kind,
    )
    an = analyse(cert, entry)
    report.problems = list(an.problems)
    for lv in ("A", "B"):
        if lv in levels:
            report.levels.append(run_rigorous_level(an, lv))
            an.seconds = 0.0  # charge the shared analysis once
    if "C" in levels:
        from .falsify import run_level_c  # numpy and scipy: only when level C runs

        report.levels.append(run_level_c(an, samples=samples, seed=seed))
    rigorous = [r for r in report.levels if r.level in ("A", "B")]
    refuted = any(r.status == REFUTED for r in report.levels if r.level == "C")
    if rigorous and all(r.status == PROVED for r in rigorous) and not refuted:
        report.category = Category.PROVED
        report.message = "claim proved: " + entry.sentence(cert, rigorous[0].figures or {})
        for c in entry.consequences(prob):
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


def _malformed(file: str, e: MalformedCertificate) -> Report:
    return Report(file=file, category=Category.MALFORMED, message=str(e), malformed_path=e.path)


def verify_file(
    path: str | os.PathLike,
    levels: Sequence[str] = ("A", "B"),
    *,
    samples: int = 200,
    seed: int = 0,
) -> Report:
    """Load and verify one file (levels A and B by default; C with ``samples``
    random points and ``seed``); a malformed file gives a ``malformed`` report."""
    try:
        with limits.time_budget():
            cert = load_file(path)
            return verify_certificate(cert, levels, samples=samples, seed=seed, file=str(path))
    except MalformedCertificate as e:  # LimitExceeded included
        return _malformed(str(path), e)


def verify_bytes(
    data: bytes,
    levels: Sequence[str] = ("A", "B"),
    *,
    samples: int = 200,
    seed: int = 0,
    file: str = "<bytes>",
) -> Report:
    """:func:`verify_file` for a certificate held in memory (``file`` names it in the report)."""
    try:
        with limits.time_budget():
            cert = load_bytes(data)
            return verify_certificate(cert, levels, samples=samples, seed=seed, file=file)
    except MalformedCertificate as e:  # LimitExceeded included
        return _malformed(file, e)
