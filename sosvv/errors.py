"""Typed errors. Each names the offending item; all derive from builtins so
``except ValueError`` keeps working for callers who do not know sosvv."""


class SosvvError(Exception):
    """Base class of every error sosvv raises on purpose."""


class ModelError(SosvvError, ValueError):
    """A problem specification is invalid (names the item that is wrong)."""


class NotPolynomialError(ModelError):
    """An expression is not a polynomial in the states and time."""


class ForeignSymbolError(ModelError):
    """An expression uses a symbol that is neither a state nor time."""


class DimensionError(ModelError):
    """Lengths that must agree do not (e.g. dynamics vs states)."""


class UnboundedSetError(ModelError):
    """A state is not bounded by the set's own constraints."""


class X0OutsideXError(ModelError):
    """X0 has a point outside X (names the coordinate and the point)."""


class CellPartitionError(ModelError):
    """Cells leave part of X uncovered or overlap with positive volume."""


class OrderError(ModelError):
    """The relaxation order is too low for the problem's degrees."""


class ProblemFileError(SosvvError, ValueError):
    """A declarative problem file is malformed (names file and field)."""


class SolverError(SosvvError, RuntimeError):
    """A solver back-end failed or is misconfigured."""


class SolverNotInstalledError(SolverError, ImportError):
    """The requested solver back-end is not installed."""


class UnknownOptionError(SosvvError, TypeError):
    """An unknown solver setting or keyword was passed."""


class OutputError(SosvvError, OSError):
    """An output folder or file cannot be written (names the path)."""


class UsageError(SosvvError, ValueError):
    """A command-line option or argument that cannot be used as given."""
