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
* no candidate (bisection or move) lowers gamma* by more than ``1e-6`` relative ("no
  refinement helps"),
* the next split would exceed ``max_pieces`` pieces (with ``rule="occupation"``; with
  the sensitivity rule moves go on until none helps).

With ``rule="sensitivity"`` (the default) the break points are also *moved*, by the
sensitivity of the bound to them (arXiv 2409.11196).  The SOS program is
``min c'x s.t. A(theta) x = b, x in K`` with the break points theta entering A only
(the box constraints (s - a)(b - s) of a piece's multipliers, the time_glue rows
v_p(t_k, .) - v_q(t_k, .), and the factors (z_i - c) of the face-exact
parametrisation); its Lagrangian is c'x - y'(A(theta) x - b), so by the envelope
theorem, at a solver's optimal pair (x, y),

    d gamma* / d theta_j = - y' (dA/d theta_j) x,

the multipliers y of the identities (the gluing rows among them) weighing how much
each identity moves with the break.  dA/d theta_j is the central difference of the
assembled A at theta_j +- h (A is polynomial in theta, so it is accurate to O(h^2);
no solve).  Where the dual is not available (no dual vector, or moving the break
changes the program's structure, e.g. an obligation becomes vacuous) the fallback is
the finite difference of two re-solves.  Each step then, after the bisection trials,
takes the best of the kept split and its trials and tries up to ``moves`` moved
versions of it (:func:`move`): every break moves against its derivative, the largest
derivative by a fraction (1/4 at first) of the room to its neighbour, the others in
proportion, or by the secant step -g dtheta/dg where two solved positions of the same
breaks show positive curvature; a move that lowers gamma* is kept (and the next one
moves from it, with the derivatives of its own solve), one that does not halves the
fraction.  When the piece limit is reached the search goes on with moves alone.
``rule="occupation"`` is the search without moves.

The best certified step is the result.  Nothing here is a proof: every figure
reported as certified is the independent checker's (a sensitivity and a trial's gamma*
are the solver's numbers, used only to choose what to certify).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .bound import DEFAULT_BACKOFFS, OrderResult, bound
from .errors import UnknownOptionError
from .split import MAX_PIECES, Split, SplitRelaxation

RULES = ("sensitivity", "occupation")
GRID = 4096  # moved break points are multiples of 1/GRID in normalised units


@dataclass
class Trial:
    """One refinement tried at a step: what was bisected or moved, the split, its gamma*
    (solver's number), seconds, ranking score (occupation score of a bisection; for a move
    the first-order predicted change of gamma*)."""
    what: str
    split: Split
    gamma_star: float
    seconds: float
    score: float
    kind: str = "bisect"  # "bisect" | "move"
    result: OrderResult | None = field(default=None, repr=False)  # dropped after its step


@dataclass(frozen=True)
class Sensitivity:
    """d gamma* / d (one break point): per normalised unit and per the problem's unit."""
    var: int  # 0: time, i + 1: state i
    index: int  # which break of that variable (0-based, increasing)
    at: Fraction  # the break, normalised
    label: str  # "t at 5 s", "alpha at 0"
    value: float  # d gamma* / d break, normalised units
    per_unit: float  # d gamma* / d break in the problem's units (per s, per rad, ...)
    unit: str
    method: str  # "dual" | "finite difference"


@dataclass
class AutoStep:
    """One kept step of the search: the split, the certified OrderResult and what was tried."""
    step: int
    split: Split
    what: str
    result: OrderResult
    seconds: float  # wall time of this step (trials + certification)
    tried: list = field(default_factory=list)
    sensitivity: list | None = None  # of this step's split (rule "sensitivity"), when computed
    # (derivatives here, derivatives at another position of the same breaks) from the moves
    # that found this split: the next step's first move starts with a secant step
    carry: tuple | None = field(default=None, repr=False)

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


def break_points(split: Split) -> list[tuple[int, int, Fraction]]:
    """Every break of ``split`` as (variable, index, normalised position): time first."""
    out = [(0, k, t) for k, t in enumerate(split.time)]
    for i, b in split.states:
        out += [(i + 1, k, c) for k, c in enumerate(b)]
    return out


def with_break(split: Split, var: int, index: int, at: Fraction) -> Split:
    """``split`` with break ``index`` of variable ``var`` (0 time, i + 1 state i) at ``at``."""
    if var == 0:
        tb = list(split.time)
        tb[index] = at
        return Split(tuple(tb), split.states)
    st = dict(split.states)
    b = list(st[var - 1])
    b[index] = at
    st[var - 1] = tuple(b)
    return Split(split.time, tuple(sorted(st.items())))


def _neighbours(split: Split, var: int, index: int) -> tuple[Fraction, Fraction]:
    """The ends of the room of a break: the previous and next break (or the range's ends)."""
    if var == 0:
        e = [Fraction(0), *split.time, Fraction(1)]
    else:
        e = [Fraction(-1), *dict(split.states)[var - 1], Fraction(1)]
    return e[index], e[index + 2]


def _label(prob, var: int, at: Fraction) -> tuple[str, str, float]:
    """(label in the problem's units, unit, d(user)/d(normalised))."""
    if var == 0:
        return f"t at {float(at * prob.horizon):g} {prob.time_unit}", prob.time_unit, \
            float(prob.horizon)
    i = var - 1
    o, sc = prob.offsets[i], prob.scales[i]
    unit = prob.state_units[i] or ""
    return f"{prob.state_names[i]} at {float(o + sc * at):g}", unit, float(sc)


def _same_structure(a, b) -> bool:
    return (a.program.shape == b.program.shape and a.cones == b.cones
            and [o.name for o in a.obligations] == [o.name for o in b.obligations])


def sensitivities(prob, order: int, split: Split, r: OrderResult | None, *,
                  method: str = "dual", fallback: bool = True, solver: str = "auto",
                  settings: dict | None = None) -> list[Sensitivity]:
    """d gamma*/d break for every break of ``split``, from the solve ``r`` of that split.

    ``method="dual"``: ``-y' (dA/d theta) x`` at the solver's pair (x, y) of ``r`` (the
    envelope theorem; module docstring), dA by central differences of the assembled
    program at theta +- h, h = min(2^-12, room / 8).  A break whose moved program has
    another structure (or a result without x and y) gets the finite difference of two
    re-solves at theta +- h (``method="finite difference"``, h = room / 16), or is left
    out when ``fallback`` is False; ``method="finite difference"`` uses the re-solves for
    every break (``r`` is then not read).  Solver numbers: a choice aid, never a bound.
    """
    if method not in ("dual", "finite difference"):
        raise UnknownOptionError(f"method must be 'dual' or 'finite difference', got {method!r}")
    prob = prob.normalized if hasattr(prob, "normalized") else prob
    res = None if r is None else r.result
    dual_ok = (method == "dual" and res is not None and res.x is not None and res.y is not None
               and res.status.has_iterate and isinstance(r.relaxation, SplitRelaxation)
               and r.relaxation.split == split)
    out = []
    for var, k, at in break_points(split):
        lo, hi = _neighbours(split, var, k)
        room = min(at - lo, hi - at)
        label, unit, scale = _label(prob, var, at)
        val, method = None, "dual"
        if dual_ok:
            h = min(Fraction(1, GRID), room / 8)
            plus = SplitRelaxation(prob, order, with_break(split, var, k, at + h))
            minus = SplitRelaxation(prob, order, with_break(split, var, k, at - h))
            if _same_structure(plus, r.relaxation) and _same_structure(minus, r.relaxation):
                x = np.asarray(res.x, dtype=float)
                y = np.asarray(res.y, dtype=float)
                dA = (plus.program.A - minus.program.A) / float(2 * h)
                db = (plus.program.b - minus.program.b) / float(2 * h)
                val = float(-(y @ (dA @ x)) + y @ db)
        if val is None and (fallback or method != "dual"):
            h = room / 16
            g = [bound(prob, order, split=with_break(split, var, k, at + sg * h), margin=None,
                       certify=False, solver=solver, settings=settings).dual_bound
                 for sg in (1, -1)]
            val, method = (g[0] - g[1]) / float(2 * h), "finite difference"
        if val is None or not np.isfinite(val):
            continue
        out.append(Sensitivity(var, k, at, label, val, val / scale, unit, method))
    return out


def move(split: Split, sens: list[Sensitivity], step: float,
         prev: list[Sensitivity] | None = None) -> tuple[Split, float, list] | None:
    """Every break against its derivative.  With ``prev``, the derivatives at another
    solved position of the same breaks, a break whose derivative grew with its position
    (positive curvature: a minimum lies along it) takes the secant step -g dtheta/dg;
    the others take a scaled gradient step: the largest |derivative| moves ``step`` of
    the room towards its neighbour, the others in proportion.  No break moves more than
    0.45 of its room (so no two cross); positions are rounded to multiples of 1/GRID.
    Returns (moved split, first-order predicted change of gamma*, [(Sensitivity, new
    position)]) or None when no break moves."""
    g_max = max((abs(s.value) for s in sens), default=0.0)
    if not g_max > 0:
        return None
    before = {(p.var, p.index): p for p in prev or ()}
    new, pred, parts = split, 0.0, []
    for s in sens:
        lo, hi = _neighbours(split, s.var, s.index)
        room = float((s.at - lo) if s.value > 0 else (hi - s.at))
        d = -step * room * s.value / g_max
        p = before.get((s.var, s.index))
        if p is not None and p.at != s.at:
            curv = (s.value - p.value) / float(s.at - p.at)
            if curv > 0:
                d = -s.value / curv
        d = max(-0.45 * float(s.at - lo), min(0.45 * float(hi - s.at), d))
        to = Fraction(round((float(s.at) + d) * GRID), GRID)
        to = min(max(to, lo + Fraction(1, GRID)), hi - Fraction(1, GRID))
        if to == s.at:
            continue
        new = with_break(new, s.var, s.index, to)
        pred += s.value * float(to - s.at)
        parts.append((s, to))
    if not parts:
        return None
    return new, pred, parts


def _describe_move(prob, origin: Split, new: Split) -> str:
    """"move t 0.5 s -> 0.4375 s, x 0 -> 0.1": the breaks of ``new`` that differ from
    ``origin`` (same break count per variable)."""
    moved = []
    for (var, _, a), (_, _, b) in zip(break_points(origin), break_points(new)):
        if a != b:
            name, _, old = _label(prob, var, a)[0].partition(" at ")
            moved.append(f"{name} {old} -> {_label(prob, var, b)[0].partition(' at ')[2]}")
    return "move " + ", ".join(moved)


def _sens_line(step: int, sens: list[Sensitivity], at: bool = False) -> str:
    if not sens:
        return f"auto split step {step}: no derivative available"
    how = sorted({s.method for s in sens})
    return (f"auto split step {step}: d gamma*/d break{' there' if at else ''} "
            f"({', '.join(how)}): "
            + "; ".join(f"{s.label}: {s.per_unit:+.3g}" + (f" /{s.unit}" if s.unit else "")
                        for s in sens))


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
               rule: str = "sensitivity", moves: int = 2, progress=None) -> AutoResult:
    """Greedy split search at relaxation order ``order`` (module docstring).

    ``target``: stop when the certified bound is <= target (the cost's units);
    ``budget``: stop starting new solves after this many wall seconds; ``rule``:
    "sensitivity" (bisect by occupation, then move the breaks by d gamma*/d break) or
    "occupation" (bisect only); ``moves``: move trials per step (sensitivity rule);
    ``progress``: callable(str) for one line per solve (and per step's sensitivities).
    Returns every step with its certified result.
    """
    if budget is not None and not (np.isfinite(budget) and budget > 0):
        raise UnknownOptionError(f"budget must be a positive number of seconds, got {budget!r}")
    if target is not None and not np.isfinite(target):
        raise UnknownOptionError(f"target must be a finite number, got {target!r}")
    if not (isinstance(max_pieces, int) and 1 <= max_pieces <= MAX_PIECES):
        raise UnknownOptionError(f"max_pieces must be an integer in 1..{MAX_PIECES}")
    if not (isinstance(tries, int) and tries >= 1):
        raise UnknownOptionError(f"tries must be an integer >= 1, got {tries!r}")
    if rule not in RULES:
        raise UnknownOptionError(f"rule must be one of {', '.join(RULES)}, got {rule!r}")
    if isinstance(moves, bool) or not (isinstance(moves, int) and moves >= 0):
        raise UnknownOptionError(f"moves must be an integer >= 0, got {moves!r}")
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
    sensitive = rule == "sensitivity" and moves > 0
    t0 = time.perf_counter()
    r = bound(prob, order, split=split, margin=margin, certify=True, **kw)
    steps = [AutoStep(0, split, "start: " + split.describe(prob), r, time.perf_counter() - t0)]
    say(_line(steps[-1]))
    stop = ""

    def spent() -> bool:
        return budget is not None and time.perf_counter() - t_start > budget

    def trial(what, new, score, kind) -> Trial:
        t1 = time.perf_counter()
        rt = bound(prob, order, split=new, margin=None, certify=False, **kw)
        tr = Trial(what, new, rt.dual_bound, time.perf_counter() - t1, score, kind, rt)
        tried.append(tr)
        how = (f"occupation score {score:.3g}" if kind == "bisect"
               else f"predicted change {score:+.3g}")
        say(f"auto split step {len(steps)}: try {what} ({new.npieces} pieces, {how}): "
            f"gamma* {rt.dual_bound:.10g} ({tr.seconds:.2f} s)")
        return tr

    while True:
        cur = steps[-1]
        if target is not None and cur.certified is not None and cur.certified <= target:
            stop = f"target reached (certified {cur.certified:.10g} <= {target:g})"
            break
        if spent():
            stop = f"budget spent ({time.perf_counter() - t_start:.1f} s > {budget:g} s)"
            break
        cands = candidates(prob, cur.split, cur.result, max_pieces)
        if not cands and not (sensitive and cur.split.time + cur.split.states):
            stop = f"no refinement within {max_pieces} pieces"
            break
        t_step = time.perf_counter()
        tried: list[Trial] = []
        for score, what, new in shortlist(cands, tries):
            if spent():
                break
            trial(what, new, score, "bisect")
        ref = cur.result.dual_bound
        ok = [t for t in tried if np.isfinite(t.gamma_star)]
        if sensitive:
            # move the breaks of the best so far (the kept split or its best bisection)
            best = min(ok, key=lambda t: t.gamma_star, default=None)
            base_split, base_r, base_what = cur.split, cur.result, ""
            if best is not None and best.gamma_star < ref:
                base_split, base_r, base_what = best.split, best.result, best.what + ", then "
            origin, frac, prev = base_split, 0.25, None
            if base_split is cur.split and cur.carry is not None:
                sens, prev = cur.carry
            else:
                sens = sensitivities(prob, order, base_split, base_r, solver=solver,
                                     settings=settings) if not spent() else []
            if base_split is cur.split:
                cur.sensitivity = sens
            if sens or base_split.time or base_split.states:
                say(_sens_line(len(steps), sens))
            for _ in range(moves):
                if spent():
                    break
                mv = move(base_split, sens, frac, prev)
                if mv is None:
                    break
                new, pred, _ = mv
                tr = trial(base_what + _describe_move(prob, origin, new), new, pred, "move")
                if not np.isfinite(tr.gamma_star):
                    frac /= 2
                    continue
                # the trial's own derivatives (dual only: no extra solves), for the next
                # move's secant or as the new base's
                got = sensitivities(prob, order, new, tr.result, fallback=False)
                say(_sens_line(len(steps), got, at=True))
                if tr.gamma_star < base_r.dual_bound:
                    prev, sens = sens, got
                    base_split, base_r = new, tr.result
                else:
                    prev = got
                    frac /= 2
        ok = [t for t in tried if np.isfinite(t.gamma_star)]
        if not ok:
            stop = ("budget spent" if spent() else "no trial solved" if tried else
                    "no refinement within the piece limit and no move left (every break's "
                    "next move rounds to its position)")
            break
        best = min(ok, key=lambda t: t.gamma_star)
        if not best.gamma_star < ref - 1e-6 * abs(ref):  # relative (F-16 bounds are ~1e-5)
            stop = (f"no refinement{' or move' if sensitive else ''} helps (best gamma* "
                    f"{best.gamma_star:.10g} vs {ref:.10g})")
            break
        for t in tried:  # the trials' programs and solutions are not kept
            t.result = None
        r = bound(prob, order, split=best.split, margin=margin, certify=True, **kw)
        steps.append(AutoStep(len(steps), best.split, best.what, r, time.perf_counter() - t_step,
                              tried))
        if sensitive and best.kind == "move" and best.split == base_split and prev is not None:
            steps[-1].carry = (sens, prev)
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


__all__ = ["auto_split", "AutoResult", "AutoStep", "Trial", "Sensitivity", "candidates",
           "piece_masses", "shortlist", "sensitivities", "move", "break_points", "with_break",
           "RULES"]
