"""Verdicts, not booleans: the report the checker hands back.

A :class:`Report` per file; inside it one :class:`LevelReport` per level run
(A exact, B rigorous binary64, C falsification) and inside that one
:class:`ObligationResult` per derived obligation.  ``category`` summarises the
file: ``proved`` (every requested rigorous level proved the claim),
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

PROVED, REFUTED, INCONCLUSIVE = "proved", "refuted", "inconclusive"
CATEGORIES = ("proved", "rejected", "stale-pin", "unpinned", "unchecked", "skipped", "malformed")
EXIT_CODES = {
    "proved": 0,
    "rejected": 1,
    "stale-pin": 1,
    "unpinned": 1,
    "unchecked": 1,
    "skipped": 0,
    "malformed": 2,
}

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
    # below the minimum of the cost on X)
    conclusions: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.category]

    def level(self, name: str) -> LevelReport | None:
        for lv in self.levels:
            if lv.level == name:
                return lv
        return None

    def to_dict(self) -> dict[str, Any]:
        return _finite(asdict(self))

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, sort_keys=False, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Report:
        d = dict(d)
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
        return cls.from_dict(json.loads(text))

    def to_text(self) -> str:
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
