"""``--split auto``: a greedy search for a split that lowers the certified bound.

Each step starts from the kept split S (at first the problem's own, usually none)
and its solve.  The candidate refinements are: bisect time slab k, or bisect the
m-th interval of state i (a state not yet split has one interval, [-1, 1]).  They
are ranked by where the occupation measure sits, read from the solve's dual
vector: the rows of a cell identity are the moments of the occupation measure on
that (piece, cell), so its constant-row entry is that measure's mass, the share
of the trajectories' time spent there; a piece where the worst trajectories spend
much time is where a better value function pays.  The score is that mass times
the width of the interval to bisect (in normalised units).  The ``tries``
best-ranked candidates, and the best time bisection when it is not among them, are
solved (the SOS bound gamma*, a solver number), the one
with the lowest gamma* is kept and certified (the checker's proved bound is the
step's figure), and the search goes on until

* the certified bound is <= ``target`` ("target reached"),
* the wall time since the start exceeds ``budget`` seconds ("budget spent"; a solve
  that has started runs to its end, so the total can exceed it by one solve),
* no candidate lowers gamma* by more than ``1e-6`` relative ("no refinement helps"),
* the next split would exceed ``max_pieces`` pieces.

The best certified step is the result.  Nothing here is a proof: every figure
reported as certified is the independent checker's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .bound import DEFAULT_BACKOFFS, OrderResult, bound
from .errors import UnknownOptionError
from .split import MAX_PIECES, Split


@dataclass
class Trial:
    """One refinement tried at a step: what was bisected, the split, its gamma* (solver's number), seconds, ranking score."""
    what: str
    split: Split
    gamma_star: float
    seconds: float
    score: float


@dataclass
class AutoStep:
    """One kept step of the search: the split, the certified OrderResult and what was tried."""
    step: int
    split: Split
    what: str
    result: OrderResult
    seconds: float  # wall time of this step (trials + certification)
    tried: list = field(default_factory=list)

    @property
    def certified(self) -> float | None:
        """The checker's proved bound of this step (None if not proved)."""
        return self.result.certified_bound


@dataclass
class AutoResult:
    """The search at one order: its steps, why it stopped and the wall seconds."""
    order: int
    steps: list
    stop: str
    seconds: float

    @property
    def best(self) -> AutoStep:
        """The step with the lowest proved bound (else the lowest gamma*)."""
        proved = [s for s in self.steps if s.certified is not None]
        if proved:
            return min(proved, key=lambda s: s.certified)
        return min(self.steps, key=lambda s: s.result.dual_bound)


def _intervals(split: Split, i: int) -> list[tuple[Fraction, Fraction]]:
    b = dict(split.states).get(i, ())
    e = [Fraction(-1), *b, Fraction(1)]
    return list(zip(e[:-1], e[1:]))


def _with_time(split: Split, t: Fraction) -> Split:
    return Split(tuple(sorted(split.time + (t,))), split.states)


def _with_state(split: Split, i: int, c: Fraction) -> Split:
    st = dict(split.states)
    st[i] = tuple(sorted(st.get(i, ()) + (c,)))
    return Split(split.time, tuple(sorted(st.items())))


def piece_masses(r: OrderResult) -> list[float]:
    """Occupation-measure mass per piece (|constant moment| summed over its cells)."""
    relax = r.relaxation
    y = r.result.y
    npieces = len(getattr(relax, "pieces", [None]))
    out = [0.0] * npieces
    if y is None:
        return out
    y = np.asarray(y, dtype=float)
    for ob in relax.obligations:
        if ob.kind == "cell" and len(ob.rows):
            out[getattr(ob, "piece", 0)] += abs(float(y[ob.row_offset]))
    return out


def candidates(prob, split: Split, r: OrderResult, max_pieces: int) -> list[tuple]:
    """(score, description, refined split), best first."""
    nv = prob.nvars
    pieces = split.pieces(nv)
    mass = piece_masses(r)
    if len(mass) != len(pieces):
        mass = [1.0] * len(pieces)
    total = sum(mass) or 1.0
    out = []
    T = prob.horizon
    for k, (a, b) in enumerate(split.slabs):
        m = sum(w for p, w in zip(pieces, mass) if p.slab == k) / total
        new = _with_time(split, (a + b) / 2)
        if new.npieces <= max_pieces:
            out.append((m * float(b - a), f"bisect time [{float(a * T):g}, {float(b * T):g}] "
                        f"{prob.time_unit}", new))
    for i in range(prob.nstates):
        o, s = prob.offsets[i], prob.scales[i]
        for lo, hi in _intervals(split, i):
            m = sum(w for p, w in zip(pieces, mass) if p.box[i + 1] == (lo, hi)) / total
            new = _with_state(split, i, (lo + hi) / 2)
            if new.npieces <= max_pieces:
                out.append((m * float(hi - lo) / 2,
                            f"bisect {prob.state_names[i]} [{float(o + s * lo):g}, "
                            f"{float(o + s * hi):g}]", new))
    out.sort(key=lambda c: -c[0])
    return out


def shortlist(cands: list[tuple], tries: int) -> list[tuple]:
    """The candidates to solve: the ``tries`` best-scored, plus the best time bisection
    when it is not among them (the scores of time and of states compare only roughly;
    halving a time slab is the refinement that most often pays, so it is always measured)."""
    picked = list(cands[:tries])
    timed = next((c for c in cands if c[1].startswith("bisect time")), None)
    if timed is not None and timed not in picked:
        picked.append(timed)
    return picked


def auto_split(problem, order: int, *, start: Split | None = None, target: float | None = None,
               budget: float | None = None, max_pieces: int = 16, tries: int = 3,
               solver: str = "auto", settings: dict | None = None, margin=DEFAULT_BACKOFFS,
               progress=None) -> AutoResult:
    """Greedy split search at relaxation order ``order`` (module docstring).

    ``target``: stop when the certified bound is <= target (the cost's units);
    ``budget``: stop starting new solves after this many wall seconds; ``progress``:
    callable(str) for one line per solve.  Returns every step with its certified result.
    """
    if budget is not None and not (np.isfinite(budget) and budget > 0):
        raise UnknownOptionError(f"budget must be a positive number of seconds, got {budget!r}")
    if target is not None and not np.isfinite(target):
        raise UnknownOptionError(f"target must be a finite number, got {target!r}")
    if not (isinstance(max_pieces, int) and 1 <= max_pieces <= MAX_PIECES):
        raise UnknownOptionError(f"max_pieces must be an integer in 1..{MAX_PIECES}")
    if not (isinstance(tries, int) and tries >= 1):
        raise UnknownOptionError(f"tries must be an integer >= 1, got {tries!r}")
    say = progress or (lambda s: None)
    prob = problem.normalized if hasattr(problem, "normalized") else problem
    t_start = time.perf_counter()
    split = start or Split()
    if solver == "auto":  # one back-end for every step, so the bounds compare
        from .relaxation.sos import SOSRelaxation
        from .solvers.base import choose_solver

        solver, why = choose_solver(SOSRelaxation(prob, order).program, settings)
        say(f"auto split: solver {solver} ({why})")
    kw = dict(solver=solver, settings=settings)
    t0 = time.perf_counter()
    r = bound(prob, order, split=split, margin=margin, certify=True, **kw)
    steps = [AutoStep(0, split, "start: " + split.describe(prob), r, time.perf_counter() - t0)]
    say(_line(steps[-1]))
    stop = ""
    while True:
        cur = steps[-1]
        if target is not None and cur.certified is not None and cur.certified <= target:
            stop = f"target reached (certified {cur.certified:.10g} <= {target:g})"
            break
        if budget is not None and time.perf_counter() - t_start > budget:
            stop = f"budget spent ({time.perf_counter() - t_start:.1f} s > {budget:g} s)"
            break
        cands = candidates(prob, cur.split, cur.result, max_pieces)
        if not cands:
            stop = f"no refinement within {max_pieces} pieces"
            break
        t_step = time.perf_counter()
        tried = []
        for score, what, new in shortlist(cands, tries):
            if budget is not None and time.perf_counter() - t_start > budget:
                break
            t1 = time.perf_counter()
            rt = bound(prob, order, split=new, margin=None, certify=False, **kw)
            tr = Trial(what, new, rt.dual_bound, time.perf_counter() - t1, score)
            tried.append(tr)
            say(f"auto split step {len(steps)}: try {what} ({new.npieces} pieces, occupation "
                f"score {score:.3g}): gamma* {rt.dual_bound:.10g} ({tr.seconds:.2f} s)")
        ok = [t for t in tried if np.isfinite(t.gamma_star)]
        if not ok:
            stop = "budget spent" if not tried else "no trial solved"
            break
        best = min(ok, key=lambda t: t.gamma_star)
        ref = cur.result.dual_bound
        if not best.gamma_star < ref - 1e-6 * max(1.0, abs(ref)):
            stop = f"no refinement helps (best gamma* {best.gamma_star:.10g} vs {ref:.10g})"
            break
        r = bound(prob, order, split=best.split, margin=margin, certify=True, **kw)
        steps.append(AutoStep(len(steps), best.split, best.what, r, time.perf_counter() - t_step,
                              tried))
        say(_line(steps[-1]))
    out = AutoResult(order, steps, stop, time.perf_counter() - t_start)
    say(f"auto split: stopped: {stop}; best {out.best.split.describe(prob)}")
    return out


def _line(s: AutoStep) -> str:
    r = s.result
    cb = f"{r.certified_bound:.10g}" if r.certified_bound is not None else (r.certified or "-")
    n = s.split.npieces
    return (f"auto split step {s.step}: kept {s.what} -> {n} piece{'s' * (n > 1)}: gamma* "
            f"{r.dual_bound:.10g}, certified {cb} ({s.seconds:.2f} s)")


__all__ = ["auto_split", "AutoResult", "AutoStep", "Trial", "candidates", "piece_masses",
           "shortlist"]
