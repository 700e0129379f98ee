"""How the command line prints numbers, units and default orders (issue 17 item 5).

One number format for every table and sentence: six significant digits
(:func:`num`); ``--json`` keeps the full binary64 values.  Every printed bound on
the cost carries the cost's unit (:func:`cost_unit`): the problem file's
``[cost] unit`` (``Problem(..., cost_unit=...)``), or ``(cost units)`` when the
file does not say.  :func:`default_orders` picks orders that suit the dynamics'
degree, so a cubic system does not start with an order that is too low.
"""

from __future__ import annotations

import math

NO_UNIT = "(cost units)"


def num(v, digits: int = 6) -> str:
    """A number for a table or a sentence: ``digits`` significant digits; None is ``-``."""
    if v is None:
        return "-"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    return f"{f:.{digits}g}"


def cost_unit(problem) -> str:
    """The unit of the problem's cost, or ``(cost units)`` when it has none."""
    u = str(getattr(problem, "cost_unit", "") or "").strip()
    return u or NO_UNIT


def with_unit(v, unit: str) -> str:
    """``0.333334 m^2``: a bound with its unit (``-`` stays bare)."""
    text = num(v)
    return text if text == "-" else f"{text} {unit}"


def numbers_in(obj):
    """A copy of a JSON-like value with its floats at six significant digits (for text)."""
    if isinstance(obj, float):
        return float(num(obj)) if math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: numbers_in(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [numbers_in(v) for v in obj]
    return obj


def min_order(problem, kind: str) -> int:
    """The lowest relaxation order that the dynamics' degree allows for ``kind``
    (``barrier``: deg B = 2d + 1 - deg f >= 1; ``lyapunov``: deg V >= 2), as in
    :mod:`sosvv.safety`."""
    df = max(problem.normalized.max_dynamics_degree, 1)
    need = 1 if kind == "barrier" else 2
    return max(1, math.ceil((need + df - 1) / 2))


def default_orders(problem, kind: str, count: int = 3) -> list[int]:
    """The default orders of ``barrier``, ``lyapunov`` and ``validate``: the lowest order
    the dynamics allow (:func:`min_order`) and the next ``count - 1`` (1..3 for linear
    dynamics, 2..4 for cubic ones)."""
    d0 = min_order(problem, kind)
    return list(range(d0, d0 + count))


def threshold_line(threshold, certified_bound, barrier_proved, worst_simulated, left_X,
                   unit: str) -> str:
    """Whether ``validate --threshold J`` is met, said plainly (and why)."""
    j = with_unit(threshold, unit)
    if worst_simulated is not None and worst_simulated > threshold:
        return (f"threshold {j}: NOT MET: a simulated trajectory reaches "
                f"{with_unit(worst_simulated, unit)} > {num(threshold)} (counterexample below)")
    if left_X:
        return (f"threshold {j}: not decided: a simulated trajectory leaves X, where the "
                "bound says nothing")
    if certified_bound is None:
        return f"threshold {j}: NOT SHOWN: no bound was proved at the orders tried"
    b = with_unit(certified_bound, unit)
    if certified_bound > threshold:
        return (f"threshold {j}: NOT SHOWN: the proved bound {b} is above it, and no "
                "simulated trajectory exceeds it (a higher order may prove it)")
    if not barrier_proved:
        return (f"threshold {j}: met only for trajectories that stay in X: proved "
                f"{b} <= {num(threshold)}, but no barrier proved that they stay")
    return f"threshold {j}: MET: proved cost <= {b} <= {num(threshold)}"


# ------------------------------------------------------------------ sosvv bound's table
def bound_header(verbose: bool = False) -> str:
    """The column heads of ``sosvv bound``'s table: 73 columns before the certificate's
    name; ``--verbose`` adds build and CPU seconds and the certified excess."""
    head = (f"{'order':>5} {'dual (SOS)':>11} {'primal (mom)':>13} {'certified':>11} "
            f"{'status':>15} {'solve s':>7} {'MB':>5}")
    if verbose:
        head += f" {'cert/g*-1':>9} {'build s':>8} {'cpu s':>8}"
    return head + "  certificate"


def bound_row(r, cert: str, verbose: bool = False) -> str:
    """One order of ``sosvv bound``'s table (the numbers of :func:`num`)."""
    cb = num(r.certified_bound) if r.certified_bound is not None else (r.certified or "-")
    row = (f"{r.order:>5} {num(r.dual_bound):>11} {num(r.moment_bound):>13} {cb:>11} "
           f"{r.status.value:>15} {r.solve_seconds:7.2f} {r.peak_rss_mb:5.0f}")
    if verbose:
        ex = f"{r.certified_excess:.1e}" if r.certified_excess is not None else "-"
        row += f" {ex:>9} {r.build_seconds:8.2f} {r.cpu_seconds:8.2f}"
    return row + (f"  {cert}" if cert else "")


def certificate_cell(path, verdict, full: bool = False) -> str:
    """The certificate column: the file's name (its folder is printed once above the
    table; ``full``: the whole path) and, with ``--verify``, what the checker said about
    the written file."""
    import os

    text = str(path) if full else os.path.basename(str(path))
    return text if verdict is None else f"{text} [{verdict}]"


WIDTH = 100  # the text output fits in 100 columns (tables: before a certificate's name)


def wrap(text: str, indent: int = 6) -> str:
    """A long sentence of the text output in :data:`WIDTH` columns, broken after its
    ``;`` where it can (a number keeps its unit), else between words."""
    import textwrap

    first, rest = " " * indent, " " * (indent + 2)
    lines, cur = [], first
    for piece in text.split("; "):
        sep = "" if cur.strip() == "" else "; "
        if len(cur) + len(sep) + len(piece) + 1 <= WIDTH or not cur.strip():
            cur += sep + piece
        else:
            lines.append(cur + ";")
            cur = rest + piece
    lines.append(cur)
    out = []
    for i, ln in enumerate(lines):
        if len(ln) <= WIDTH:
            out.append(ln)
        else:
            lead = first if i == 0 else rest
            out.append(textwrap.fill(ln.strip(), WIDTH, initial_indent=lead,
                                     subsequent_indent=rest, break_on_hyphens=False,
                                     break_long_words=False))
    return "\n".join(out)
