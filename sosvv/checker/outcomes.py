"""The checker's closed vocabularies: what a report can say, as codes with texts.

Every outcome that travels between modules is a member of one of these
enums (a :class:`enum.StrEnum`, so it compares equal to, and is written to
JSON as, its value: ``Category.PROVED == "proved"``).  Consumers test codes,
never prose: the texts beside them are for people and may be reworded.

* :class:`Category` -- one file's summary (``Report.category``);
* :class:`Status` -- one level's or one obligation's status;
* :class:`ClaimCode` -- what a proof of the file establishes (``Report.claim``);
* :class:`ConclusionCode` with :class:`Conclusion` -- what *else* the proved
  claim implies, derived by the checker itself (``Report.conclusions`` holds
  the texts, ``Report.conclusion_codes`` the codes beside them).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum


class ExitCode(IntEnum):
    """The one exit-code policy of ``sosvv`` and ``sosvv verify`` (docs/certificate-format.md)."""

    OK = 0  # success: every file proved (verify), the command did what was asked
    NOT_PROVED = 1  # a result that is not a success: rejected, stale pin, failed solve, ...
    USAGE = 2  # bad input: malformed file, unknown option, unreadable lock file
    INTERNAL = 3  # a genuine internal bug (never a user's mistake); please report it
    INTERRUPTED = 130  # SIGINT (Ctrl-C)


class Category(StrEnum):
    """One file's summary; :data:`EXIT_CODES` maps each to the CLI's exit code."""

    PROVED = "proved"  # every requested rigorous level proved the claim
    REJECTED = "rejected"  # something did not prove, or level C refuted
    STALE_PIN = "stale-pin"  # the problem hash differs from its lock-file pin
    UNPINNED = "unpinned"  # with a lock file: a certificate that has no pin
    UNCHECKED = "unchecked"  # with a lock file: a searched file that is no certificate
    SKIPPED = "skipped"  # a searched file that is no certificate, no lock file given
    MALFORMED = "malformed"  # the file could not be loaded
    INTERNAL_ERROR = "internal-error"  # the checker failed on this file: a bug, never a proof


EXIT_CODES: dict[Category, int] = {
    Category.PROVED: ExitCode.OK,
    Category.REJECTED: ExitCode.NOT_PROVED,
    Category.STALE_PIN: ExitCode.NOT_PROVED,
    Category.UNPINNED: ExitCode.NOT_PROVED,
    Category.UNCHECKED: ExitCode.NOT_PROVED,
    Category.SKIPPED: ExitCode.OK,
    Category.MALFORMED: ExitCode.USAGE,
    Category.INTERNAL_ERROR: ExitCode.INTERNAL,
}


class Status(StrEnum):
    """The status of one level (A, B, C) or of one obligation at one level."""

    PROVED = "proved"
    REFUTED = "refuted"  # a Gram block not PSD, an obligation missing, a sample violating it
    INCONCLUSIVE = "inconclusive"  # neither proved nor refuted at this level
    REJECTED = "rejected"  # a rigorous level whose obligations do not add up to the claim
    NOT_REFUTED = "not refuted"  # level C found no counterexample (never a proof)


class ClaimCode(StrEnum):
    """What a proof of the file establishes (the text is :func:`claim_sentence`'s)."""

    COST_BOUND = "cost-bound"  # worst terminal (+ running) cost <= claim.bound
    STAYS_IN_X = "stays-in-X"  # every trajectory from X0 stays in X (barrier, stay_in_X)
    AVOIDS_XU = "avoids-XU"  # no trajectory from X0 that stays in X enters XU
    LYAPUNOV = "lyapunov"  # {V < level} is invariant and attracted to 0
    PEAK_BOUND = "peak-bound"  # p(x(t)) <= claim.bound on [0, T] from X0, while in X
    # robust Lyapunov (non-polynomial cells): {V < level} invariant, and every trajectory
    # from it enters {V <= inner_level} in finite time and stays (not convergence to 0)
    ULTIMATE_BOUND = "ultimate-bound"


# the claims a proof of which is a number (``gamma_proved``): ``Report.proved_bound``
BOUND_CLAIMS = frozenset({ClaimCode.COST_BOUND, ClaimCode.PEAK_BOUND})


class ConclusionCode(StrEnum):
    """A further consequence of a proved claim, derived by the checker."""

    # a cost bound below the cost's minimum on X: the set of trajectories from X0
    # that stay in X on [0, T] is empty (proved)
    NO_TRAJECTORY_STAYS_IN_X = "no-trajectory-stays-in-X"
    # the same with a terminal set XT: no trajectory stays in X *and* ends in XT,
    # which says less (a trajectory may stay in X and end outside XT)
    NO_TRAJECTORY_STAYS_IN_X_AND_ENDS_IN_XT = "no-trajectory-stays-in-X-and-ends-in-XT"


@dataclass(frozen=True)
class Conclusion:
    """One conclusion: a code to test and a sentence to print."""

    code: ConclusionCode
    text: str

    def __str__(self) -> str:
        return self.text


__all__ = [
    "BOUND_CLAIMS",
    "EXIT_CODES",
    "Category",
    "ExitCode",
    "ClaimCode",
    "Conclusion",
    "ConclusionCode",
    "Status",
]
