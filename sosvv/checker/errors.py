"""The checker's typed errors (independent of ``sosvv.errors`` by design)."""

from __future__ import annotations


class CheckerError(Exception):
    """Base class of the errors the checker raises on purpose."""


class MalformedCertificate(CheckerError, ValueError):
    """The file is not a well-formed version-1 certificate.

    ``path`` names the offending field, e.g.
    ``certificate.obligations[2].multipliers[1].gram[5]``; ``reason`` says what
    is wrong with it.
    """

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}" if path else reason)
