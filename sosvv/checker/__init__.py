"""The independent certificate checker: ``sosvv verify``.

Trust boundary: this package imports nothing from sosvv except
:mod:`sosvv.format` (a test walks its imports).  It has its own strict loader,
its own exact polynomial arithmetic, derives every obligation from the file's
problem data, proves exactly that the cells' regions cover X x [0, T]
(:mod:`sosvv.checker.coverage`, shared by A and B), and decides the claim at
three levels:

* A - exact: exact residual, Peyrl-Parrilo absorption, box charge, exact or
  ball-arithmetic LDL^T of every Gram block;
* B - rigorous binary64: Rump/ValidSDP Cholesky criterion with the residual as
  radius;
* C - falsification: sampling of every obligation's set and simulation of
  trajectories; it can only refute.

Problem kinds: ``terminal_cost_bound`` (docs/certificate-format.md),
``barrier_safety``, ``lyapunov`` and ``peak_bound`` (docs/certificate-kinds.md).

Layers, bottom up (no module imports one above it, function-level imports included;
tests/test_checker_imports.py): the leaves (:mod:`.poly`, :mod:`.box`, :mod:`.outcomes`,
:mod:`.errors`, :mod:`.limits`, :mod:`.expr`, :mod:`.psd`, :mod:`.report`,
:mod:`.coverage`, :mod:`.enclosure`); the shared machinery :mod:`.loader` (parsing),
:mod:`.obligations` (derived obligations, matching), :mod:`.gluing` (split
certificates), :mod:`.verify` (the analysis, levels A and B) and :mod:`.falsify`
(level C); one module per kind (:mod:`.kind_bound`, :mod:`.kind_barrier`,
:mod:`.kind_lyapunov`, :mod:`.kind_peak`: claim, obligations, conclusion, words,
simulation); the registry :mod:`.kinds` (``KINDS``, one line per kind); the driver
:mod:`.driver` (load -> derive -> check -> conclude -> falsify, looking the kind's entry up
once and passing it down); then :mod:`.cli` and this package's public face.  Adding a
kind is its module plus one registry line (docs/certificate-kinds.md, "Adding a kind").

Public API::

    verify_file(path, levels=("A", "B"), samples=200, seed=0) -> Report
    verify_bytes(data, levels=..., file="<bytes>") -> Report
    load_file(path) -> Certificate            # raises MalformedCertificate
    verify_certificate(cert, levels=...) -> Report
    Report.category: Category                  # proved / rejected / ... (outcomes.py)
    Report.claim: ClaimCode                    # what a proof establishes
    Report.proved_bound(_float)                # the one certified number of a cost or peak bound
    Report.concludes(ConclusionCode.X) -> bool # a further conclusion, by code

The builder (sosvv.bound, sosvv.cli, sosvv.verdict, ...) imports only the names
in ``__all__`` below, never a submodule (tests/test_checker_imports.py).

Resource limits (file size, states, degree, terms, Gram block size, Gram
entries, checking time and memory) are enforced while loading and checking:
:mod:`sosvv.checker.limits`.
"""

from __future__ import annotations

from . import limits
from .errors import CheckerError, MalformedCertificate
from .driver import (
    load_bytes,
    load_document,
    load_file,
    verify_bytes,
    verify_certificate,
    verify_file,
)
from .loader import Certificate
from .outcomes import EXIT_CODES, Category, ClaimCode, Conclusion, ConclusionCode, ExitCode, Status
from .report import LevelReport, ObligationResult, Report, escape
from .verify import LEVELS


def implied_box(polys, nvars: int) -> list:
    """The checker's own rule for the box that inequalities ``g >= 0`` imply: per variable
    the exact interval (lo, hi) as Fractions, or None. ``polys`` are sequences of
    (exponent tuple, coefficient) pairs. Public so that a builder can predict which
    obligations the checker treats as vacuous (a wrong prediction is a rejection, never
    a false proof)."""
    from .box import derive_box
    from .poly import from_terms

    return derive_box([from_terms(terms) for terms in polys], nvars)


def add_verify_parser(subparsers):
    """Add the ``verify`` subcommand to an argparse ``subparsers`` (see :mod:`.cli`)."""
    from .cli import add_verify_parser as add

    return add(subparsers)


__all__ = [
    "implied_box",
    "EXIT_CODES",
    "LEVELS",
    "Category",
    "Certificate",
    "CheckerError",
    "ClaimCode",
    "Conclusion",
    "ConclusionCode",
    "ExitCode",
    "LevelReport",
    "MalformedCertificate",
    "ObligationResult",
    "Report",
    "Status",
    "add_verify_parser",
    "escape",
    "limits",
    "load_bytes",
    "load_document",
    "load_file",
    "verify_bytes",
    "verify_certificate",
    "verify_file",
]
