"""Resource limits of the checker, enforced while a certificate is read.

Every limit is checked *before* the work it bounds (the size of a file before
it is parsed, the length of a list before its entries are converted, the size
of a Gram block before any arithmetic on it), and a hit is a
:class:`LimitExceeded` -- a :class:`MalformedCertificate` naming the field and
the limit, so ``sosvv verify`` exits 2 and ``verify_bytes`` returns a report
instead of raising.  The defaults fit every committed certificate in
``certificates/valid/`` with room to spare (largest: 0.5 MB, 4 states, degree
8, 210 terms in one polynomial, a 70 x 70 Gram block, 19 425 Gram entries in
one file, checked in under 4 s) and the order-5 runs of the 4-state F-16
problem (Gram blocks of 252 = C(10, 5)); ``docs/limits.md`` lists them.  Raise them
with ``sosvv verify --limit NAME=VALUE`` (repeatable), the environment
variable ``SOSVV_LIMITS="NAME=VALUE,..."``, or :func:`set_overrides`.

Numbers of any length the format allows (``MAX_NUMBER_CHARS`` characters) are
converted without Python's int-string limit (:func:`decimal_int`).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import signal
import stat
import threading
from dataclasses import dataclass, fields, replace

from .errors import MalformedCertificate


@dataclass(frozen=True)
class CheckerLimits:
    """The checker's resource limits (docs/limits.md); raised with ``--limit`` or ``SOSVV_LIMITS``."""
    max_file_bytes: int = 32 * 1024 * 1024  # one certificate file
    max_states: int = 16                    # problem.variables minus time
    max_degree: int = 24                    # total degree of any monomial (2 x basis degree)
    max_terms: int = 20_000                 # terms of one polynomial
    max_cells: int = 256
    max_obligations: int = 4_096
    max_gram_block: int = 256               # n of one n x n Gram block (basis length)
    max_gram_entries: int = 500_000         # packed Gram entries in the whole file
    check_seconds: float = 600.0            # wall-clock budget for checking one file
    max_memory_mb: int = 4096               # address space the check may add to the process


LIMIT_NAMES = tuple(f.name for f in fields(CheckerLimits))
_INT_CHUNK = 4000  # below Python's default int-string limit of 4300 digits


class LimitExceeded(MalformedCertificate):
    """A certificate exceeds a stated limit (``limit`` names it)."""

    def __init__(self, path: str, limit: str, what: str, value=None):
        self.limit = limit
        self.value = value
        bound = getattr(active(), limit)
        super().__init__(
            path,
            f"{what} exceeds the limit {limit} = {_show(bound)} "
            f"(raise it with --limit {limit}=N if the file is genuine)",
        )


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


_override: dict = {}


def parse_overrides(pairs) -> dict:
    """``["max_gram_block=400", "check_seconds=600"]`` or ``"a=1,b=2"`` -> dict.
    Names of other components' limits are ignored; a bad value is ValueError."""
    out = {}
    if isinstance(pairs, str):
        pairs = [pairs]
    types = {f.name: f.type for f in fields(CheckerLimits)}
    for item in pairs or ():
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                raise ValueError(f"limit must be NAME=VALUE, got {part!r}")
            k, v = (x.strip() for x in part.split("=", 1))
            if k not in types:
                continue
            try:
                val = float(v) if types[k] in (float, "float") else int(float(v))
            except (ValueError, OverflowError):
                raise ValueError(f"limit {k}: expected a number, got {v!r}") from None
            if not val > 0:
                raise ValueError(f"limit {k}: must be positive, got {v!r}")
            out[k] = val
    return out


def set_overrides(pairs, known=LIMIT_NAMES) -> None:
    """Replace the limits of every later load (``--limit`` values); a name
    outside ``known`` is a ValueError."""
    global _override
    for item in pairs or ():
        for part in str(item).split(","):
            name = part.split("=", 1)[0].strip()
            if part.strip() and name not in known:
                raise ValueError(f"unknown limit {name!r}; known: {', '.join(sorted(known))}")
    _override = parse_overrides(pairs)


def active() -> CheckerLimits:
    """The limits in force: the defaults, ``SOSVV_LIMITS`` and ``--limit`` overrides."""
    env = os.environ.get("SOSVV_LIMITS", "")
    try:
        kw = parse_overrides(env) if env else {}
    except ValueError:
        kw = {}
    kw.update(_override)
    return replace(CheckerLimits(), **kw)


def add_argument(parser) -> None:
    """``--limit NAME=VALUE`` on an argparse parser (the CLI hook)."""
    d = CheckerLimits()
    parser.add_argument(
        "--limit",
        action="append",
        metavar="NAME=VALUE",
        help="raise a checker limit (repeatable); defaults: "
        + ", ".join(f"{f.name}={_show(getattr(d, f.name))}" for f in fields(d))
        + " (docs/limits.md)",
    )


# --- reading ---------------------------------------------------------------


def read_regular(path) -> bytes:
    """The bytes of ``path`` if it is a regular file within ``max_file_bytes``;
    a FIFO, device or directory is refused without blocking on it."""
    lim = active().max_file_bytes
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise MalformedCertificate("", f"cannot read file: {e.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MalformedCertificate("", "not a regular file (only regular files are read)")
        if st.st_size > lim:
            raise LimitExceeded("", "max_file_bytes", f"file of {st.st_size} bytes", st.st_size)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(lim + 1)
    except OSError as e:
        raise MalformedCertificate("", f"cannot read file: {e.strerror}") from None
    finally:
        os.close(fd)
    check_size(len(data))
    return data


def check_size(n: int) -> None:
    """Refuse a file larger than ``max_file_bytes``."""
    if n > active().max_file_bytes:
        raise LimitExceeded("", "max_file_bytes", f"file of {n} bytes", n)


# --- counting while the document is validated -------------------------------

_gram_total: contextvars.ContextVar[list] = contextvars.ContextVar("sosvv_gram_total")


@contextlib.contextmanager
def document():
    """Scope of one document: the running total of Gram entries."""
    token = _gram_total.set([0, active()])
    try:
        yield
    finally:
        _gram_total.reset(token)


def _lim() -> CheckerLimits:
    st = _gram_total.get(None)
    return st[1] if st else active()


def check_count(path: str, limit: str, n: int, what: str) -> None:
    """Refuse ``n`` items at ``path`` when above the limit named ``limit``."""
    if n > getattr(_lim(), limit):
        raise LimitExceeded(path, limit, f"{n} {what}", n)


def check_degree(path: str, deg: int) -> None:
    """Refuse a monomial degree above ``max_degree``."""
    if deg > _lim().max_degree:
        raise LimitExceeded(path, "max_degree", f"degree {deg}", deg)


def count_gram(path: str, n_basis: int, n_entries: int) -> None:
    """A Gram block of ``n_basis`` monomials with ``n_entries`` packed entries."""
    check_count(path, "max_gram_block", n_basis, "basis monomials (Gram block size)")
    st = _gram_total.get(None)
    if st is None:
        return
    st[0] += n_entries
    if st[0] > st[1].max_gram_entries:
        raise LimitExceeded(
            path, "max_gram_entries", f"{st[0]} Gram entries in the file so far", st[0]
        )


# --- numbers -----------------------------------------------------------------


def decimal_int(digits: str) -> int:
    """``int(digits)`` for a ``-?[0-9]+`` string of any length, without
    Python's int-string conversion limit (converted in 4000-digit chunks)."""
    neg = digits.startswith("-")
    s = digits[1:] if neg else digits
    if len(s) <= _INT_CHUNK:
        v = int(s)
    else:
        v = 0
        for i in range(0, len(s), _INT_CHUNK):
            chunk = s[i : i + _INT_CHUNK]
            v = v * 10 ** len(chunk) + int(chunk)
    return -v if neg else v


# --- the time budget -----------------------------------------------------------


class _Timeout(BaseException):
    """Raised by the alarm inside the checked block (BaseException, so that no
    ``except Exception`` on the way swallows it)."""


def _vm_size() -> int | None:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


@contextlib.contextmanager
def memory_budget(path: str = ""):
    """Let the block add at most ``max_memory_mb`` of address space to the
    process (``RLIMIT_AS`` = current size + budget, restored afterwards); an
    allocation beyond it is :class:`LimitExceeded`.  A no-op where the limit
    cannot be set (no ``resource`` module or ``/proc``) or is already lower."""
    budget = int(active().max_memory_mb) * 1024 * 1024
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        yield
        return
    size = _vm_size()
    new = None if size is None else size + budget
    if new is not None and hard != resource.RLIM_INFINITY:
        new = min(new, hard)
    if new is None or (soft != resource.RLIM_INFINITY and soft <= new):
        yield
        return
    try:
        resource.setrlimit(resource.RLIMIT_AS, (new, hard))
    except (OSError, ValueError):
        yield
        return
    try:
        yield
    except MemoryError:
        raise LimitExceeded(
            path, "max_memory_mb", f"memory use of more than {budget >> 20} MB", budget
        ) from None
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@contextlib.contextmanager
def time_budget(path: str = ""):
    """Abort the block with :class:`LimitExceeded` after ``check_seconds`` of
    wall-clock time, or when it allocates more than ``max_memory_mb``
    (:func:`memory_budget`).  The clock uses ``SIGALRM``, so only in the main
    thread and only when no one else has installed an alarm handler."""
    with memory_budget(path):
        with _clock(path):
            yield


@contextlib.contextmanager
def _clock(path: str = ""):
    seconds = active().check_seconds
    usable = (
        hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None)
        and signal.getitimer(signal.ITIMER_REAL)[0] == 0
    )
    if not usable:
        yield
        return

    def _alarm(signum, frame):
        raise _Timeout

    signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except _Timeout:
        raise LimitExceeded(
            path, "check_seconds", f"checking time of more than {seconds:g} s", seconds
        ) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
