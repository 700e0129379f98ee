"""The sosvv certificate file format, version 1: names, number grammar, hashing.

This package is the *leaf* that both the certificate writer (``sosvv.certificate``)
and the independent checker (``sosvv.checker``) stand on.  It holds no
mathematics: field names, the exact-number grammar, the JSON Schema shipped as
``certificate.schema.json``, RFC 8785 canonical JSON and the sha256 hashes over
it.  It imports nothing from the rest of sosvv.

Numbers (``<num>``) are JSON *strings* in one of three forms, so that every value
in a file is an exact rational:

* integer ``-?[0-9]+``
* rational ``-?[0-9]+/[0-9]+`` with a positive denominator
* binary64 hex float exactly as ``float.hex`` prints it, and only if
  ``float.hex(float.fromhex(s)) == s`` (finite values only).

The full description is ``docs/certificate-format.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from fractions import Fraction
from importlib import resources
from typing import Any

FORMAT_NAME = "sosvv-certificate"
FORMAT_VERSION = 1
PROBLEM_KIND = "terminal_cost_bound"
HASH_PREFIX = "sha256:"

# Top level and nested objects: the exact key sets (the loader rejects others).
TOP_KEYS = ("format", "version", "problem", "certificate", "solver", "provenance", "hashes")
PROBLEM_KEYS = (
    "kind",
    "name",
    "variables",
    "scaling",
    "horizon",
    "sets",
    "cells",
    "terminal_cost",
    "claim",
)
SCALING_KEYS = ("time", "states")
SCALE_ENTRY_KEYS = ("name", "unit", "offset", "scale")
SETS_KEYS = ("X", "X0", "XT")
CELL_KEYS = ("name", "region", "dynamics", "running_cost")
CLAIM_KEYS = ("statement", "bound")
POLY_KEYS = ("exponents", "coefficients")
CERTIFICATE_KEYS = ("gamma", "value_function", "obligations")
OBLIGATION_KEYS = ("name", "kind", "cell", "multipliers")
MULTIPLIER_KEYS = ("constraint", "basis", "gram")
PROVENANCE_KEYS = (
    "sosvv_version",
    "solver",
    "solver_version",
    "order",
    "created",
    "command",
)
PROVENANCE_OPTIONAL_KEYS = ("machine",)
"""``provenance.machine``: an object of strings (python, numpy, blas, cpu) saying where the
file was made. Informational only: it is in no hash and no check depends on it."""
HASHES_KEYS = ("problem", "certificate")

# Non-polynomial dynamics (terminal_cost_bound, barrier_safety, peak_bound and lyapunov;
# docs/certificate-format.md,
# "Non-polynomial dynamics").  A cell may carry the optional key "nonpolynomial":
# {"expressions": [null | <expr>] per row, "eps": [<num>] per row}, meaning the true
# field is F (the expressions, in the normalised variables; null = the row's polynomial
# itself) and |F_i - dynamics_i| <= eps_i on the cell's box.  Its cell obligations then
# carry the optional key "vertex": one entry per state in {-1, 0, 1} (0 exactly where
# eps_i = 0), one obligation per vertex of W = prod [-eps_i, eps_i], with the field
# dynamics + vertex * eps.  A file without these keys is a plain polynomial certificate.
CELL_OPTIONAL_KEYS = ("nonpolynomial",)
NONPOLY_KINDS = (PROBLEM_KIND, "barrier_safety", "peak_bound", "lyapunov")  # cells may carry it
NONPOLY_KEYS = ("expressions", "eps")
OBLIGATION_OPTIONAL_KEYS = ("vertex",)
# The expression grammar: numbers (digits, optional fraction part), the problem's variables,
# + - * / ( ), ^ with an integer exponent, and these functions of one argument.
NONPOLY_FUNCTIONS = ("sin", "cos", "exp", "tanh")
MAX_EXPRESSION_NODES = 10_000

OBLIGATION_KINDS = ("initial", "terminal", "cell")
# Constraint references inside a multiplier: {"set": S, "index": k}, or
# {"set": "time"} (no index) meaning tau * (1 - tau) >= 0.
CONSTRAINT_SETS = ("X", "X0", "XT", "XU", "region", "time", "piece", "outside_inner_level")
TIME_SET = "time"
# a robust Lyapunov file's cell obligations (non-polynomial cells): the constraint
# V - inner_level >= 0, V the file's function and inner_level its parameter (no index)
INNER_LEVEL_SET = "outside_inner_level"

# Split certificates (terminal_cost_bound only; docs/certificate-format.md, "Split
# certificates", docs/splitting.md).  The certificate object may carry the optional key
# "pieces": a list of {"name", "box": [[lo, hi] per variable, normalised], "value_function"}
# forming a tensor grid of [0, 1] x [-1, 1]^n.  Then the top-level value_function is the
# empty polynomial, every obligation carries "piece" (an index into pieces), the kind
# "time_glue" (v_p(t_k, z) - v_q(t_k, z) >= 0 at the end t_k < 1 of piece p) is allowed,
# and a multiplier may use {"set": "piece", "index": var}: (x_var - lo)(hi - x_var) >= 0
# of the obligation's piece.
PIECE_SET = "piece"
CERTIFICATE_OPTIONAL_KEYS = ("pieces",)
PIECE_KEYS = ("name", "box", "value_function")
SPLIT_OBLIGATION_KEYS = ("piece",)
SPLIT_OBLIGATION_KINDS = ("time_glue",)

# Sets a multiplier may refer to, per obligation kind of the terminal-cost bound.
# "terminal" uses XT, or X when XT is null (the checker resolves which).
ALLOWED_SETS = {
    "initial": ("X0",),
    "terminal": ("XT",),  # or ("X",) when problem.sets.XT is null
    "cell": ("time", "X", "region"),
}

# Further values of problem.kind (docs/certificate-kinds.md).  Per kind: the key
# sets of problem, problem.sets, cells, claim, certificate and obligations, and
# the obligation kinds.
BARRIER_KIND = "barrier_safety"
LYAPUNOV_KIND = "lyapunov"
PEAK_KIND = "peak_bound"  # sup over [0, T] of an observable p(x(t)) <= claim.bound
PROBLEM_KINDS = (PROBLEM_KIND, BARRIER_KIND, LYAPUNOV_KIND, PEAK_KIND)
_COMMON = ("kind", "name", "variables", "scaling", "horizon", "sets", "cells")
KIND_PROBLEM_KEYS = {
    PROBLEM_KIND: PROBLEM_KEYS,
    BARRIER_KIND: _COMMON + ("claim",),
    LYAPUNOV_KIND: _COMMON + ("claim",),
    PEAK_KIND: _COMMON + ("observable", "claim"),
}
KIND_SETS_KEYS = {
    PROBLEM_KIND: SETS_KEYS,
    BARRIER_KIND: ("X", "X0", "XU"),
    LYAPUNOV_KIND: ("X",),
    PEAK_KIND: ("X", "X0"),
}
KIND_CELL_KEYS = {
    PROBLEM_KIND: CELL_KEYS,
    BARRIER_KIND: ("name", "region", "dynamics"),
    LYAPUNOV_KIND: ("name", "region", "dynamics"),
    PEAK_KIND: ("name", "region", "dynamics"),
}
KIND_CLAIM_KEYS = {
    PROBLEM_KIND: CLAIM_KEYS,
    BARRIER_KIND: ("statement", "form", "horizon"),
    LYAPUNOV_KIND: ("statement",),
    PEAK_KIND: ("statement", "bound"),
}
KIND_CERTIFICATE_KEYS = {
    PROBLEM_KIND: CERTIFICATE_KEYS,
    BARRIER_KIND: ("epsilon", "decay", "barrier", "obligations"),
    LYAPUNOV_KIND: ("epsilon", "level", "lyapunov", "obligations"),
    PEAK_KIND: ("gamma", "value_function", "obligations"),
}
# optional certificate keys per kind: a robust Lyapunov file's (non-polynomial cells)
# inner level c_in and decrease delta (docs/certificate-kinds.md)
KIND_CERTIFICATE_OPTIONAL_KEYS = {LYAPUNOV_KIND: ("inner_level", "decrease")}
KIND_FUNCTION_KEY = {
    PROBLEM_KIND: "value_function",
    BARRIER_KIND: "barrier",
    LYAPUNOV_KIND: "lyapunov",
    PEAK_KIND: "value_function",
}
KIND_OBLIGATION_KEYS = {
    PROBLEM_KIND: OBLIGATION_KEYS,
    BARRIER_KIND: ("name", "kind", "cell", "face", "multipliers"),
    LYAPUNOV_KIND: ("name", "kind", "cell", "face", "multipliers"),
    PEAK_KIND: OBLIGATION_KEYS,
}
KIND_OBLIGATION_KINDS = {
    PROBLEM_KIND: OBLIGATION_KINDS,
    BARRIER_KIND: ("initial", "cell", "face", "unsafe"),
    LYAPUNOV_KIND: ("positive", "cell", "face"),
    PEAK_KIND: ("initial", "cell", "peak"),
}
FACE_KEYS = ("state", "side")
BARRIER_FORMS = ("stay_in_X", "avoid_XU")
BARRIER_HORIZONS = ("finite", "infinite")

INTEGER_RE = re.compile(r"-?[0-9]+\Z")
RATIONAL_RE = re.compile(r"-?[0-9]+/[0-9]+\Z")
HEXFLOAT_RE = re.compile(r"-?0x[01]\.[0-9a-f]+p[+-][0-9]+\Z")
HASH_RE = re.compile(r"sha256:[0-9a-f]{64}\Z")

MAX_NUMBER_CHARS = 10_000
MAX_TEXT_CHARS = 100_000
MAX_FILE_BYTES = 200 * 1024 * 1024
MAX_EXPONENT = 10_000


def is_number(s: object) -> bool:
    """True iff ``s`` is a string in the exact-number grammar."""
    if not isinstance(s, str) or len(s) > MAX_NUMBER_CHARS:
        return False
    if INTEGER_RE.match(s):
        return True
    if RATIONAL_RE.match(s):
        return s.split("/")[1].strip("0") != ""  # a positive denominator, without int()
    if HEXFLOAT_RE.match(s):
        try:
            return float.hex(float.fromhex(s)) == s
        except (ValueError, OverflowError):
            return False
    return False


_CHUNK = 10**4000


def int_str(n: int) -> str:
    """``str(n)`` for integers of any size, without Python's int-string limit
    (4300 digits by default): split into 4000-digit chunks."""
    if -_CHUNK < n < _CHUNK:
        return str(n)
    sign, n = ("-", -n) if n < 0 else ("", n)
    parts = []
    while n >= _CHUNK:
        n, r = divmod(n, _CHUNK)
        parts.append(str(r).rjust(4000, "0"))
    parts.append(str(n))
    return sign + "".join(reversed(parts))


def encode_number(x: Fraction | float) -> str:
    """The grammar string for an exact value.

    ``int`` -> ``"12"``; ``Fraction`` -> ``"p/q"`` (or an integer when q = 1);
    ``float`` -> ``float.hex(x)`` (finite only; the dyadic value is kept exactly).
    """
    if isinstance(x, bool):
        raise TypeError("bool is not a number here")
    if isinstance(x, int):
        return int_str(x)
    if isinstance(x, Fraction):
        n = int_str(x.numerator)
        return n if x.denominator == 1 else f"{n}/{int_str(x.denominator)}"
    if isinstance(x, float):
        if not math.isfinite(x):
            raise ValueError(f"non-finite float {x!r} has no exact encoding")
        return float.hex(x)
    raise TypeError(f"cannot encode {type(x).__name__} as an exact number")


def _utf16_key(s: str) -> bytes:
    return s.encode("utf-16-be", "surrogatepass")


def _canon(obj: Any, out: list[str]) -> None:
    if obj is None:
        out.append("null")
    elif obj is True:
        out.append("true")
    elif obj is False:
        out.append("false")
    elif isinstance(obj, int):
        if abs(obj) >= 2**53:
            raise ValueError("integer outside the exactly representable JSON range")
        out.append(str(obj))
    elif isinstance(obj, str):
        # Python's escaping with ensure_ascii=False is the ECMAScript one that
        # RFC 8785 prescribes: \" \\ \b \f \n \r \t, other C0 controls as
        # \u00xx (lower-case hex), everything else literally.
        out.append(json.dumps(obj, ensure_ascii=False))
    elif isinstance(obj, (list, tuple)):
        out.append("[")
        for i, item in enumerate(obj):
            if i:
                out.append(",")
            _canon(item, out)
        out.append("]")
    elif isinstance(obj, dict):
        for k in obj:
            if not isinstance(k, str):
                raise TypeError("object keys must be strings")
        out.append("{")
        for i, k in enumerate(sorted(obj, key=_utf16_key)):
            if i:
                out.append(",")
            out.append(json.dumps(k, ensure_ascii=False))
            out.append(":")
            _canon(obj[k], out)
        out.append("}")
    else:
        # Floats never occur in a certificate (values are strings); refusing
        # them keeps the hash independent of float formatting.
        raise TypeError(f"{type(obj).__name__} is not allowed in canonical JSON here")


def canonical_json(obj: Any) -> bytes:
    """RFC 8785 (JCS) canonical form of ``obj`` as UTF-8 bytes.

    Restricted to the JSON values a certificate holds: null, booleans, integers
    below 2**53 in magnitude, strings, arrays and objects.  Keys are sorted by
    their UTF-16 code units, no whitespace is emitted.
    """
    out: list[str] = []
    _canon(obj, out)
    return "".join(out).encode("utf-8")


def sha256_of(obj: Any) -> str:
    """``"sha256:<hex>"`` of the canonical JSON of ``obj``."""
    return HASH_PREFIX + hashlib.sha256(canonical_json(obj)).hexdigest()


def schema() -> dict:
    """The JSON Schema (draft 2020-12) of format version 1, as shipped."""
    text = resources.files(__name__).joinpath("certificate.schema.json").read_text("utf-8")
    return json.loads(text)


__all__ = [
    "ALLOWED_SETS",
    "BARRIER_FORMS",
    "BARRIER_HORIZONS",
    "BARRIER_KIND",
    "CELL_KEYS",
    "CELL_OPTIONAL_KEYS",
    "CERTIFICATE_KEYS",
    "CERTIFICATE_OPTIONAL_KEYS",
    "PEAK_KIND",
    "PIECE_KEYS",
    "PIECE_SET",
    "SPLIT_OBLIGATION_KEYS",
    "SPLIT_OBLIGATION_KINDS",
    "CLAIM_KEYS",
    "CONSTRAINT_SETS",
    "FACE_KEYS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "HASHES_KEYS",
    "HASH_PREFIX",
    "HASH_RE",
    "HEXFLOAT_RE",
    "INTEGER_RE",
    "KIND_CELL_KEYS",
    "KIND_CERTIFICATE_KEYS",
    "KIND_CLAIM_KEYS",
    "KIND_CERTIFICATE_OPTIONAL_KEYS",
    "KIND_FUNCTION_KEY",
    "KIND_OBLIGATION_KEYS",
    "KIND_OBLIGATION_KINDS",
    "KIND_PROBLEM_KEYS",
    "KIND_SETS_KEYS",
    "LYAPUNOV_KIND",
    "MAX_EXPONENT",
    "MAX_FILE_BYTES",
    "MAX_NUMBER_CHARS",
    "MAX_TEXT_CHARS",
    "MAX_EXPRESSION_NODES",
    "MULTIPLIER_KEYS",
    "NONPOLY_FUNCTIONS",
    "NONPOLY_KINDS",
    "NONPOLY_KEYS",
    "OBLIGATION_OPTIONAL_KEYS",
    "OBLIGATION_KEYS",
    "OBLIGATION_KINDS",
    "POLY_KEYS",
    "PROBLEM_KEYS",
    "PROBLEM_KIND",
    "PROBLEM_KINDS",
    "PROVENANCE_KEYS",
    "PROVENANCE_OPTIONAL_KEYS",
    "RATIONAL_RE",
    "SCALE_ENTRY_KEYS",
    "SCALING_KEYS",
    "SETS_KEYS",
    "TIME_SET",
    "INNER_LEVEL_SET",
    "TOP_KEYS",
    "canonical_json",
    "encode_number",
    "int_str",
    "is_number",
    "schema",
    "sha256_of",
]
