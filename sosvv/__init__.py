"""sosvv: validate control laws of (piecewise) polynomial systems with SOS proofs."""

__version__ = "0.1.0"
