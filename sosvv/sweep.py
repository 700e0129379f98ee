"""One sweep driver: for each order, solve -> write -> verify, as frozen outcomes.

:func:`sweep` is the loop every per-order command runs (``sosvv bound``,
``barrier``, ``lyapunov``); it yields one :class:`OrderOutcome` per order, as
soon as that order is done, and the CLI only formats them.  Whether a file is
proved is the independent checker's word (:func:`check_file`), never the
solver's.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from .atomic import output_path
from .errors import SosvvError


@dataclass(frozen=True)
class OrderOutcome:
    """One order of a sweep.

    ``result`` is the kind's solve result (None when the order failed with the
    typed error ``error``); ``certificate`` the file written (None: none was
    asked for or found); ``checked`` the checker's word on it with ``verify``
    (``"proved <= 0.333334"`` for a cost bound, ``"proved"``, ``"rejected"``,
    ``"malformed"``), None without ``verify``.
    """

    order: int
    result: Any = None
    error: str | None = None
    certificate: str | None = None
    checked: str | None = None

    @property
    def proved(self) -> bool | None:
        """The checker proved the written file (None: it was not checked)."""
        return None if self.checked is None else self.checked.startswith("proved")


def check_file(path) -> str:
    """The independent checker's word on one file (levels A and B): ``proved <= B``
    with :attr:`sosvv.checker.Report.proved_bound_float` for a cost bound, else
    the category (``proved``, ``rejected``, ``malformed``)."""
    from .checker import verify_file  # the builder may call the checker, never the reverse

    rep = verify_file(str(path), levels=("A", "B"))
    if rep.proved_bound_float is not None:
        return f"proved <= {rep.proved_bound_float:.6g}"
    return str(rep.category)


def sweep(kind, problem, orders: Iterable[int], options, *, certificate_dir=None,
          verify: bool = False, stop_when_found: bool = False,
          heartbeat: str | None = None, suffix: str = "") -> Iterator[OrderOutcome]:
    """Solve ``kind`` (a :class:`sosvv.kinds.Kind`) at each order; yield its outcome.

    A typed error at one order (:class:`~sosvv.errors.SosvvError`) is that order's
    outcome and the sweep goes on; with ``certificate_dir`` every solve that found
    something writes ``{problem}{suffix}-d{order}.json`` there, checked when
    ``verify``; ``stop_when_found`` ends the sweep after the first order that found one.
    ``heartbeat``: a label (``"order"``, ``"barrier order"``): while an order solves,
    :class:`sosvv.progress.Heartbeat` prints its elapsed time to stderr; None: silent.
    ``suffix`` is appended to each file's stem (``-split8`` for a split bound).
    """
    from .progress import Heartbeat

    for d in orders:
        try:
            with Heartbeat(f"{heartbeat} {d}", heartbeat is not None):
                r = kind.solve(problem, d, options)
        except SosvvError as exc:
            yield OrderOutcome(d, error=str(exc))
            continue
        cert = checked = None
        if certificate_dir and kind.found(r):
            path = output_path(certificate_dir, kind.stem(problem.name, d) + suffix)
            kind.write(problem, r, path)
            cert = str(path)
            if verify:
                checked = check_file(path)
        yield OrderOutcome(d, r, None, cert, checked)
        if stop_when_found and kind.found(r):
            return


__all__ = ["OrderOutcome", "check_file", "sweep"]
