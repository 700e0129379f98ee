"""Verdicts, not booleans: the report the checker hands back.

A :class:`Report` per file; inside it one :class:`LevelReport` per level run
(A exact, B rigorous binary64, C falsification) and inside that one
:class:`ObligationResult` per derived obligation.  ``category`` summarises the
file (a :class:`~sosvv.checker.outcomes.Category`): ``proved`` (every requested rigorous level proved the claim),
``rejected`` (something did not prove, or level C refuted), ``stale-pin``
(the problem hash differs from its lock-file pin), ``unpinned`` (with a lock
file: a certificate that has no pin), ``unchecked`` (with a lock file: a file
below a searched directory that is not a certificate), ``skipped`` (a file below
a searched directory that is not a certificate, listed with the reason; no lock
file given, or the file is a lock file) or ``malformed`` (the file could not be
loaded).  :meth:`Report.exit_code` maps these to 0 / 1 / 1 / 1 / 1 / 0 / 2.

Text from a file (names, messages, paths) is printed through :func:`escape`:
no terminal control character or line break from a file reaches the terminal.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from .outcomes import BOUND_CLAIMS, EXIT_CODES, Category, Conclusion, ConclusionCode, Status

PROVED, REFUTED, INCONCLUSIVE = Status.PROVED, Status.REFUTED, Status.INCONCLUSIVE
CATEGORIES = tuple(Category)
# keys of Report.to_dict() derived from the fields (not fields themselves)
_DERIVED = ("proved_bound", "proved_bound_float")

_SHORT_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def escape(text: object) -> str:
    """``text`` with every character Python does not call printable (control,
    format, surrogate, private-use, unassigned, line/paragraph separators and
    spaces other than " ": newlines, ESC, bidi overrides, ...) written as a
    visible escape (``\\n``, ``\\x1b``, ``\\u202e``), so text from a file can neither
    start a line of its own nor drive the terminal."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(ch if ch.isprintable() else _escape_char(ch) for ch in s)


def _escape_char(ch: str) -> str:
    if ch in _SHORT_ESCAPES:
        return _SHORT_ESCAPES[ch]
    o = ord(ch)
    return f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}" if o < 0x10000 else f"\\U{o:08x}"


@dataclass
class ObligationResult:
    """One obligation at one level.

    ``residual_bound`` is the exact sup-bound of the unabsorbed residual on the
    obligation's box (an exact-number string), ``failing_block`` the index of
    the multiplier whose Gram block failed, ``min_eigenvalue`` a float
    *estimate* of that block's smallest eigenvalue (informative), and
    ``counterexample`` a point (over ``problem.variables``) where level C found
    the obligation violated.
    """

    name: str
    kind: str
    cell: int | None
    status: str
    reason: str = ""
    residual_bound: str | None = None
    residual_bound_float: float | None = None
    failing_block: int | None = None
    min_eigenvalue: float | None = None
    counterexample: list[float] | None = None
    seconds: float = 0.0


@dataclass
class LevelReport:
    """One level's result: its status, the certified figures (exact strings in
    ``figures``; for a cost bound ``gamma_proved = gamma + e_initial + e_terminal
    + max_j e_cell_j``) and one :class:`ObligationResult` per obligation."""

    level: str
    status: str
    gamma_proved: str | None = None
    gamma_proved_float: float | None = None
    obligations: list[ObligationResult] = field(default_factory=list)
    seconds: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, str] = field(default_factory=dict)  # certified numbers, exact


@dataclass
class Report:
    """One file's report: category and levels (see the module docstring); ``proved_bound`` is the
    one certified number to quote for a cost bound."""

    file: str
    category: str
    message: str = ""
    problem_name: str | None = None
    problem_hash: str | None = None
    claim_bound: str | None = None
    claim_bound_float: float | None = None
    gamma: str | None = None
    gamma_float: float | None = None
    problems: list[str] = field(default_factory=list)
    levels: list[LevelReport] = field(default_factory=list)
    seconds: float = 0.0
    malformed_path: str | None = None
    kind: str | None = None
    # what else the proved claim implies, derived by the checker itself; so far
    # only "no trajectory from X0 stays in X on [0, T]" (a terminal-cost bound
    # below the minimum of the cost on X): the texts here, their codes
    # (ConclusionCode) in ``conclusion_codes``, index by index
    conclusions: list[str] = field(default_factory=list)
    conclusion_codes: list[str] = field(default_factory=list)
    claim: str | None = None  # a ClaimCode: what a proof of this file establishes

    @property
    def exit_code(self) -> int:
        """0 proved or skipped, 1 rejected / stale-pin / unpinned / unchecked, 2 malformed."""
        return EXIT_CODES[Category(self.category)]

    @property
    def proved(self) -> bool:
        """The file is ``proved`` (every requested rigorous level proved its claim)."""
        return self.category == Category.PROVED

    @property
    def findings(self) -> list[Conclusion]:
        """The conclusions as :class:`Conclusion` values (code and text, index by index)."""
        return [Conclusion(ConclusionCode(k), t)
                for k, t in zip(self.conclusion_codes, self.conclusions, strict=True)]

    def add_conclusion(self, c: Conclusion) -> None:
        """Record a conclusion: its text in ``conclusions``, its code beside it."""
        self.conclusions.append(c.text)
        self.conclusion_codes.append(c.code)

    def concludes(self, code: ConclusionCode) -> bool:
        """The checker proved the claim and derived the conclusion ``code`` from it."""
        return self.proved and code in self.conclusion_codes

    def _bound_level(self) -> LevelReport | None:
        if not self.proved or self.claim is not None and self.claim not in BOUND_CLAIMS:
            return None
        rigorous = [lv for lv in self.levels if lv.level in ("A", "B") and lv.status == PROVED
                    and lv.gamma_proved is not None]
        # A and B charge the same residuals, so they agree; the largest is kept
        return max(rigorous, key=lambda lv: lv.gamma_proved_float, default=None)

    @property
    def proved_bound(self) -> str | None:
        """The certified bound of a proved cost-bound file, exact (a number string).

        It is ``gamma_proved = gamma + e_initial + e_terminal + max_j e_cell_j``
        of the rigorous levels, the number the checker proved to bound the cost
        (``<= claim_bound``, the file's own claim, which it implies); for a peak
        bound (``peak_bound``) ``gamma + e_initial + max_j e_cell_j + e_peak``.  None
        unless the file is proved and states a bound (:data:`BOUND_CLAIMS`).
        """
        lv = self._bound_level()
        return None if lv is None else lv.gamma_proved

    @property
    def proved_bound_float(self) -> float | None:
        """:attr:`proved_bound` as the nearest float; None when there is none."""
        lv = self._bound_level()
        return None if lv is None else lv.gamma_proved_float

    def level(self, name: str) -> LevelReport | None:
        """The report of level ``name`` ("A", "B" or "C"), None if it was not run."""
        for lv in self.levels:
            if lv.level == name:
                return lv
        return None

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-able data: the fields, plus ``proved_bound`` and
        ``proved_bound_float`` (derived; ignored by :meth:`from_dict`)."""
        d = asdict(self)
        d["proved_bound"], d["proved_bound_float"] = self.proved_bound, self.proved_bound_float
        return _finite(d)

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`to_dict` as JSON text (no NaN or Infinity)."""
        return json.dumps(self.to_dict(), indent=indent, sort_keys=False, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Report:
        """The inverse of :meth:`to_dict`; unknown keys are an error."""
        d = dict(d)
        for k in _DERIVED:
            d.pop(k, None)
        levels = []
        for lv in d.pop("levels", []):
            lv = dict(lv)
            obs = [ObligationResult(**o) for o in lv.pop("obligations", [])]
            levels.append(LevelReport(obligations=obs, **lv))
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown report fields {sorted(unknown)}")
        return cls(levels=levels, **d)

    @classmethod
    def from_json(cls, text: str) -> Report:
        """The inverse of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    def to_text(self) -> str:
        """Human-readable lines, every one escaped (see :func:`escape`)."""
        lines = [
            f"{self.file}: {self.category.upper()}" + (f" - {self.message}" if self.message else "")
        ]
        if self.problem_name is not None:
            lines.append(f"  problem {self.problem_name!r}  {self.problem_hash}")
        if self.claim_bound is not None:
            lines.append(
                f"  claim bound {_num(self.claim_bound, self.claim_bound_float)};"
                f" certificate gamma {_num(self.gamma, self.gamma_float)}"
            )
        for p in self.problems:
            lines.append(f"  ! {p}")
        for c in self.conclusions:
            lines.append(f"  => {c}")
        for lv in self.levels:
            head = f"  level {lv.level}: {lv.status}"
            if lv.gamma_proved is not None:
                label = "gamma_proved" if lv.status == PROVED else "bound (not certified)"
                head += f", {label} = {_num(lv.gamma_proved, lv.gamma_proved_float)}"
            for k, v in lv.figures.items():
                if k != "gamma_proved":
                    head += f", {k} = {_num(v, _exact_float(v))}"
            head += f"  ({lv.seconds:.2f} s)"
            lines.append(head)
            for o in lv.obligations:
                s = f"    {o.name:<14} {o.status:<12}"
                if o.residual_bound_float is not None:
                    s += f" residual <= {o.residual_bound_float:.3g}"
                if o.reason:
                    s += f"  {o.reason}"
                if o.min_eigenvalue is not None:
                    s += f" [min eigenvalue ~ {o.min_eigenvalue:.3g}]"
                if o.counterexample is not None:
                    s += "  at (" + ", ".join(f"{x:.6g}" for x in o.counterexample) + ")"
                lines.append(s)
            for k, v in lv.details.items():
                lines.append(f"    {k}: {v}")
        # the one output boundary: each line is escaped, so a name or message
        # from the file cannot add a line of its own or a terminal escape
        return "\n".join(escape(line) for line in lines)


def _finite(x: Any) -> Any:
    """JSON has no NaN/Infinity: such floats (only ever estimates) become None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def _exact_float(text: str) -> float | None:
    from fractions import Fraction

    try:
        v = float(Fraction(float.fromhex(text)) if "x" in text else Fraction(text))
    except (ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


def _num(text: str | None, value: float | None) -> str:
    if value is None:
        return str(text)
    # repr: the shortest decimal that round-trips, so close numbers stay distinguishable
    return repr(value) if text is None or len(text) > 24 else f"{value!r} [{text}]"
