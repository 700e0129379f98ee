"""One way through: problem -> relaxation -> conic program -> solver -> solution -> certificate.

:func:`bound` solves the order-d SOS program (the dual bound gamma*), reads
the moment bound from the same solve (or from an independently built moment
program with ``primal="separate"``), then looks for a certificate: first the
first solve's own Gram matrices (the checker absorbs and charges the exact
residual; the claim is the checker's gamma_proved rounded up), and only when
the checker does not prove them, re-solves with gamma fixed a little above
gamma* while maximising the smallest eigenvalue of the Gram blocks (the
*margin* solution), up a ladder of back-offs. Nothing here says "certified":
only :mod:`sosvv.checker` can, from the written file.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import SolverError, UnknownOptionError
from .model import Problem, NormalizedProblem
from .relaxation.moment import MomentRelaxation
from .relaxation.sos import SOSRelaxation, SOSSolution, gram_min_eigenvalues
from .solvers import SolverResult, Status, solve


# Certification (issue 12: certify at gamma*, not at gamma*(1 + 1e-3)). The first attempt is
# the first solve's own Gram matrices, as the solver returned them: the checker absorbs the
# exact residual into s0 (Peyrl-Parrilo) and charges the rest on the box, and the claim is
# set to the checker's own gamma_proved rounded up by CLAIM_ULPS ulps (a second check
# confirms it). Only when that fails is gamma backed off: each rung re-solves with gamma fixed
# at gamma* (1 + b) + margin_abs, maximising the smallest Gram eigenvalue (an interior point),
# with the same back-end and settings. The large rungs (gamma = 2 gamma*, 4 gamma*) matter
# when gamma* is tiny beside the value function's coefficients: at an equilibrium x* of the
# model the chain gamma - v(0,x*) >= ... >= v(T,x*) - phi(x*) has total slack gamma - phi(x*),
# so every multiplier's constant term is squeezed to O(gamma) and a fractional back-off leaves
# less room than the solver's accuracy (F-16 case 2 LQR order 4: gamma* 7.3e-6, margin -2e-7
# up to back-off 0.3, proved at back-off 1). A rung that fails costs one margin re-solve.
DEFAULT_BACKOFFS = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0, 3.0)
CLAIM_ULPS = 4  # the claim: the checker's gamma_proved (a float near it) plus this many ulps
# Facial reduction: a Gram diagonal entry at most FACE_TOL x max(1, the block's largest
# diagonal) marks a numerically zero row (a direction the identities force to ~0, e.g. the
# constant monomial when the worst case is an equilibrium in X0). When the checker rejects an
# attempt, the same solution without those monomials (rows and columns dropped; what they
# carried goes to the exact residual) is checked once more before the next rung.
FACE_TOL = 1e-8
# Certification between gamma* and the proved rung (_combine): the grid of weights theta on
# the segment from the first solve's solution to the proved margin solution whose float
# positivity picks the first weight checked, then a geometric bisection with the checker (at
# most COMBINE_CHECKS checks).
# The interior re-solve (bound(shrink=True)): delta = f x max(|gamma*|, TINY_GAMMA S) for f in
# turn. On the F-16 plant's robust order 3 (first solve's gamma* 5.2164e-4, Clarabel) delta =
# 5.22e-8 gave gamma 4.5475e-4 with every Gram eigenvalue >= 5.2e-8, proved (by hand: delta =
# 1e-8 gave 5.2289e-4 and its segment to the first solve proved gamma* (1 + 2.4e-4); delta =
# 1e-6 gave 5.915e-4: Clarabel's answers on that program differ by 15 %, all above 4.5475e-4).
SHRINK_FRACTIONS = (1e-4, 1e-2)
COMBINE_GRID = tuple(float(t) for t in np.geomspace(1e-7, 0.5, 28))
COMBINE_CHECKS = 8
COMBINE_RATIO = 1.5  # the bisection on the weight stops when the proved/rejected ratio is below
COMBINE_ABOVE = 1e-6  # tried only when the proved rung is more than this above gamma* (relative)
# the first weight checked: the smallest grid weight whose float Gram blocks all have smallest
# eigenvalue at least this (the checker's rounding allowance on the F-16 programs is ~1e-11:
# proved at 1.3e-11, rejected at 3.5e-12), so that a first solve already a hair inside the cone
# does not start the search at the grid's 1e-7
COMBINE_START_LAMBDA = 1e-11

# Absolute back-offs, as fractions of the cost's magnitude S on X (see
# _cost_scale), tried only when |gamma*| <= TINY_GAMMA * S. A cost that is
# (nearly) zero on the trajectories, e.g. phi = 0, has gamma* ~ 1e-10: relative
# back-offs then add nothing beyond the solver's accuracy and margin_abs, the
# Gram margin stays negative, and no certificate can be proved (prajna: lambda
# ~ -1e-10 at every relative back-off). The floors are merged with the relative
# targets in increasing gamma, so the tightest proved bound is still kept.
DEFAULT_FLOORS = (1e-8, 1e-6, 1e-4)

# ``solver="auto"``: when the chosen back-end (CSDP) does not stop OPTIMAL, Clarabel solves
# the order again if the largest Gram block is at most this (its memory grows as N^4:
# about 0.3 GB at 70).
AUTO_FALLBACK_GRAM = 70
TINY_GAMMA = 1e-6
# first-solve statuses that say the solver did not converge: a proof of their iterate stands,
# but the interior re-solve is tried too (bound(shrink=True))
STOPPED_SHORT = frozenset({Status.NUMERICAL_ERROR, Status.ITERATION_LIMIT, Status.TIME_LIMIT})

# Emptiness is the same claim at every order: when no trajectory from X0 stays in X, the
# order-d moment relaxation is infeasible for every d above the first order that says so (a
# higher order only adds constraints), and that order's SOS certificate is a feasible point of
# every higher order's SOS program (its Gram blocks padded with zero rows). Before solving an
# order whose largest Gram block is above EMPTY_PROBE_GRAM, bound() solves order
# EMPTY_PROBE_ORDER first (F-16: about a second); when that proves emptiness, its certificate
# is lifted into the order asked and the checker decides (F-16 case-3 MRAC order 5: seconds
# instead of an hour of CSDP). Otherwise the probe's cost is all that is lost.
EMPTY_PROBE_ORDER = 2
EMPTY_PROBE_GRAM = 35


@dataclass
class MarginResult:
    """The margin re-solve: gamma fixed, the common Gram eigenvalue margin lambda
    maximised; its solution is what a certificate is made of (solver numbers)."""
    gamma: float  # the fixed gamma of the margin solve
    min_eigenvalue: float  # the common margin lambda reached (solver's value)
    status: Status
    solution: SOSSolution
    x: np.ndarray
    allowance: float  # float residual charge estimate
    solve_seconds: float
    attempt: str = ""  # which attempt made it: "first-solve", "back-off 1e-07", "floor 1e-08", ...
    claim: float | None = None  # the claim's bound set by the two-pass check (None: claim_bound)
    report: object = field(default=None, repr=False)  # the checker's last report on it
    backoff: float | None = None  # the relative back-off of its re-solve (None: first solve, floor)


@dataclass
class OrderResult:
    """One order of :func:`bound`: the dual (SOS) bound gamma*, the moment bound, the
    kept margin solution and, with ``certify``, the checker's word on it
    (``certified_bound`` is :attr:`sosvv.checker.Report.proved_bound_float`)."""
    problem: str
    order: int
    dual_bound: float  # SOS gamma* (solver's number: not a proof)
    moment_bound: float  # the moment relaxation's b'y (solver's number); JSON primal_bound
    status: Status
    build_seconds: float
    solve_seconds: float
    cpu_seconds: float
    peak_rss_mb: float
    sizes: dict
    relaxation: SOSRelaxation
    result: SolverResult
    margin: MarginResult | None = None
    moment_source: str = "same solve"  # where moment_bound comes from
    notes: list = field(default_factory=list)
    backoff: float | None = None  # the (relative) back-off of the kept margin solution
    attempt: str | None = None  # the kept (or last tried) attempt: "first-solve", "back-off b", "floor a"
    floor: float | None = None  # its absolute back-off a (gamma* + a S), when a floor was kept
    certified: str | None = None  # the checker's category for it (in memory), if asked
    certified_bound: float | None = None  # the checker's proved bound (Report.proved_bound)
    conclusions: list = field(default_factory=list)  # the checker's further Conclusions
    empty: bool = False  # the SOS program is unbounded: solver says no trajectory stays in X
    diagnostics: list = field(default_factory=list)  # why this order may be weak (weak_order_notes)
    solved_order: int | None = None  # the order solved, when not this one (a lifted certificate)

    @property
    def certified_excess(self) -> float | None:
        """``certified / gamma* - 1``: how much certification cost over the solver's optimum
        (None without a proved bound, or when gamma* is not positive)."""
        if self.certified_bound is None or not (self.dual_bound > 0) or self.empty:
            return None
        return self.certified_bound / self.dual_bound - 1.0


def _as_normalized(problem) -> NormalizedProblem:
    if isinstance(problem, Problem):
        return problem.normalized
    if isinstance(problem, NormalizedProblem):
        return problem
    raise TypeError(f"expected a sosvv Problem, got {type(problem).__name__}")


def bound(problem, order: int, *, solver: str = "auto", settings: dict | None = None,
          margin_settings: dict | None = None, margin=DEFAULT_BACKOFFS, margin_abs: float = 1e-9, floors=DEFAULT_FLOORS,
          primal: str = "same", v_degree: str = "uniform",
          certify: bool = True, combine: bool = True, probe_empty: bool = True,
          shrink: bool = True, verbose: bool = False, progress=None, split=None) -> OrderResult:
    """Bound ``sup phi(x(T)) + int h`` at relaxation order ``order``.

    Parameters
    ----------
    solver : a back-end name, or ``"auto"`` (default): chosen from the program's
        size and what is installed (:func:`sosvv.solvers.base.choose_solver`),
        announced through ``progress``.
    settings : back-end settings of every solve (the first solve and the margin re-solves).
    margin_settings : settings of the margin (back-off) re-solves only, applied over
        ``settings`` (a key in both takes this value), e.g. a tighter ``objtol`` for CSDP,
        whose gap test is absolute when the Gram margin lambda is ~1e-9, without it
        applying to the first solve. None (default): the re-solves use ``settings``.
    margin : relative back-off(s) for the certification re-solve
        (gamma_fixed = gamma* + margin |gamma*| + margin_abs). With
        ``certify=True`` the first solve's own solution is checked first and kept
        if the checker proves it (``attempt == "first-solve"``); otherwise the
        sequence is tried in order and the first back-off whose margin solution
        the independent checker proves is kept (the tightest proved one). With
        ``certify=False``: the first back-off with a positive Gram margin.
        ``None`` skips the re-solves (the first solve's solution is the candidate).
    floors : absolute back-offs a (gamma_fixed = gamma* + a S, S the cost's
        magnitude on X, 1 when the cost is zero), added only when
        |gamma*| <= 1e-6 S so that a cost near zero can be proved; merged with
        the relative targets in increasing gamma. ``()`` disables them.
    primal : ``"same"`` reads the moment bound b'y from the SOS solve;
        ``"separate"`` builds and solves the moment relaxation on its own.
    v_degree : ``"uniform"`` (default; GloptiPoly's deg v <= 2d + 1 - deg f) or
        ``"lie"``: v holds every monomial whose Lie derivative stays within degree
        2d (:func:`sosvv.relaxation.degrees.value_basis`) -- a different, tighter
        program at the same order, not comparable with the peers' order-d bounds.
    certify : run :mod:`sosvv.checker` (levels A and B) on each candidate
        certificate in memory; the verdict is in ``result.certified``.
    combine : when a back-off rung more than 1e-6 above gamma* is proved, also check
        points of the segment between the first solve's solution (at gamma*) and the proved
        one (an interior point), bisecting on the weight with the checker, and keep the
        lowest proved below the rung (attempt ``"first solve + theta x (back-off b)"``): no
        extra solve (F-16 case-1 LQR order 5: gamma* (1 + 1.6e-4) where the rungs stop at
        1.3 gamma*).
    probe_empty : before an order whose largest Gram block is above ``EMPTY_PROBE_GRAM``
        (uniform v degree, no split, ``certify``), solve order ``EMPTY_PROBE_ORDER`` first;
        when it proves that no trajectory stays in X, lift its certificate into this order
        (:func:`lift_solution`: the same polynomials, the Gram blocks on the lower order's
        monomials, i.e. the higher-order blocks with zero rows) and return it if the checker
        proves it, with no solve at this order (attempt ``"order-2 certificate lifted to
        order d"``; the moment bound and gamma* are then the probe's).
    shrink : when a margin re-solve (with ``certify``) is rejected and its common Gram margin
        lambda is not positive, i.e. it found no interior point although gamma is above
        gamma*, solve once for one the other way: gamma minimised with every Gram block
        ``>= delta I`` (:meth:`sosvv.conic.ConicProgram.shrunk`; delta = SHRINK_FRACTIONS x
        max(|gamma*|, 1e-6 S), the first the checker proves is kept, attempt ``"interior
        point (Gram blocks >= delta I)"``). A proof within ``COMBINE_ABOVE`` of gamma* (or
        below it) ends the ladder; otherwise the ladder goes on, ``combine`` certifies
        between the first solve and the proved rung, and the interior point (with its own
        segment) is kept where it proves less. The F-16 plant's robust order 3 (Clarabel)
        is proved this way (J <= 4.5475e-4, below the first solve's gamma* 5.2164e-4),
        where every margin re-solve stopped at lambda -2.8e-4 (a point with lambda
        -5.6e-10 is feasible for it: the back-end failed, not the program).
        Also when the first solve *stopped short* (``numerical_error``, ``iteration_limit``
        or ``time_limit``) and its own last iterate is proved: that proof stands, but a solve
        that did not converge can be far above the optimum (F-16 case-1 MRAC order 5: CSDP
        stuck at 6.6e-7, 13 x the converged gamma* 5.0e-8), so the interior re-solve is tried
        once and kept when it proves less (``STOPPED_SHORT``).
    progress : optional callable(str) receiving one-line progress messages.
    split : a :class:`sosvv.split.Split` (pieces of [0, T] x X, one value function each,
        glued as docs/splitting.md says), or None (one value function).
    """
    if primal not in ("same", "separate"):
        raise UnknownOptionError(f"primal must be 'same' or 'separate', got {primal!r}")
    backoffs = [] if margin is None else ([margin] if np.isscalar(margin) else list(margin))
    for mg in backoffs:
        if not (isinstance(mg, (int, float)) and np.isfinite(mg) and mg >= 0):
            raise UnknownOptionError(f"margin must be finite numbers >= 0, got {margin!r}")
    if margin_settings is not None:
        from .solvers.base import check_solver

        if not isinstance(margin_settings, dict):
            raise UnknownOptionError("margin_settings must be a dict of solver settings, got "
                                     f"{type(margin_settings).__name__}")
        check_solver(solver, {**(settings or {}), **margin_settings})  # before any work
    say = progress or (lambda s: None)
    prob = _as_normalized(problem)
    t0 = time.perf_counter()
    if split is not None and not split.is_trivial():
        from .split import SplitRelaxation

        if primal != "same":
            raise UnknownOptionError("primal='separate' is not available with a split")
        if v_degree != "uniform":
            raise UnknownOptionError("v_degree='lie' is not available with a split "
                                     "(each piece's v uses the uniform degree)")
        relax = SplitRelaxation(prob, order, split)
    else:
        relax = SOSRelaxation(prob, order, v_degree)
    build = time.perf_counter() - t0
    sizes = relax.program.summary()
    if (probe_empty and certify and backoffs and isinstance(relax, SOSRelaxation)
            and v_degree == "uniform" and primal == "same" and order > EMPTY_PROBE_ORDER
            and max(relax.program.cones.psd, default=0) > EMPTY_PROBE_GRAM):
        low = bound(prob, EMPTY_PROBE_ORDER, solver=solver, settings=settings,
                    margin_settings=margin_settings, margin=margin, margin_abs=margin_abs,
                    floors=floors, combine=False, probe_empty=False, verbose=verbose)
        lifted = _lift_empty(low, relax, order, build, sizes, say)
        if lifted is not None:
            return lifted
    auto = solver == "auto"
    if auto:  # chosen once per order: the margin re-solve uses the same back-end
        from .solvers.base import choose_solver

        solver, why = choose_solver(relax.program, {**(settings or {}), **(margin_settings or {})})
        say(f"solver: auto -> {solver} ({why})")
    say(f"order {order}: built {sizes['rows (moments)']} moments, largest Gram "
        f"{sizes['largest Gram']} in {build:.2f} s; solving with {solver}")
    res = solve(relax.program, solver, settings=settings, verbose=verbose)
    if (auto and solver != "clarabel" and res.status is not Status.OPTIMAL
            and res.status is not Status.DUAL_INFEASIBLE
            and max(relax.program.cones.psd, default=0) <= AUTO_FALLBACK_GRAM):
        # auto's back-end stopped short (as CSDP did on the F-16 MRAC programs before their
        # free columns were scaled): Clarabel, in reach at this size, solves it again
        from .solvers.base import SOLVERS, accepts, is_installed

        cl = SOLVERS.get("clarabel")
        if cl is not None and is_installed(cl) and accepts(cl, set(settings or {}) | set(margin_settings or {})):
            say(f"order {order}: {solver} stopped {res.status.value}; auto -> clarabel")
            out_cpu = res.cpu_seconds
            solver = "clarabel"
            res = solve(relax.program, solver, settings=settings, verbose=verbose)
            res = dataclasses.replace(res, cpu_seconds=res.cpu_seconds + out_cpu)  # results are frozen
    dual = res.primal_objective
    primal_val = res.dual_objective
    src = "same solve"
    cpu = res.cpu_seconds
    if primal == "separate" and res.status.has_iterate:
        say(f"order {order}: solving the moment relaxation separately")
        mom = MomentRelaxation(prob, order, v_degree)
        r2 = solve(mom.program, solver, settings=settings, verbose=verbose)
        primal_val = r2.dual_objective if r2.status.has_iterate else float("nan")
        src = f"moment program ({r2.status.value})"
        cpu += r2.cpu_seconds
    out = OrderResult(
        problem=prob.name, order=order, dual_bound=dual, moment_bound=primal_val,
        status=res.status, build_seconds=build, solve_seconds=res.solve_seconds,
        cpu_seconds=cpu, peak_rss_mb=res.peak_rss_mb, sizes=sizes, relaxation=relax,
        result=res, moment_source=src,
    )
    if res.status.has_iterate and np.isfinite(dual):
        out.diagnostics = weak_order_notes(prob, relax, dual)
    from .certificate import residual_allowance

    targets, scale = [], 1.0
    if res.status.has_iterate and np.isfinite(dual):
        targets = [(mg, dual + mg * abs(dual) + margin_abs) for mg in backoffs]
        scale = _cost_scale(prob)
        if backoffs and floors and abs(dual) <= TINY_GAMMA * scale:
            targets += [(("floor", a), dual + a * scale) for a in floors]
            targets.sort(key=lambda t: t[1])
            out.notes.append(f"gamma* {dual:.3g} is tiny beside the cost's magnitude {scale:.3g} "
                             "on X: absolute back-offs " + ", ".join(f"{a:g}" for a in floors)
                             + " of it tried as well")
    elif res.status is Status.DUAL_INFEASIBLE and backoffs:
        # SOS side unbounded below = moment side infeasible: no occupation
        # measure, so (the solver says) no trajectory from X0 stays in X on
        # [0, T].  Any gamma is feasible; one below the cost's minimum on X
        # turns the bound into a proof of that, which the checker states.
        out.empty = True
        gfix = float(np.floor(_cost_floor(prob))) - 1.0
        targets = [(None, gfix)]
        out.notes.append("the SOS program is unbounded (the moment relaxation is infeasible): "
                         f"certifying gamma = {gfix:g}, below the cost's minimum on X")
    first = first_verdict = None
    if certify and targets and not out.empty:
        # attempt 1: the first solve's own Gram matrices, claim set by the checker's residual
        first = _first_solve(relax, res)
        first_verdict = _check_in_memory(out, first)
        _keep(out, first, None, None, *first_verdict)
        say(f"order {order}: first solve's own Gram matrices (gamma {first.gamma:.9g}, lambda "
            f"{first.min_eigenvalue:.3g}): checker: {out.certified}"
            + ("" if out.certified_bound is None else f" at {out.certified_bound:.9g}"))
        _try_face(out, first, None, None, say, targets[0][1])
        if out.certified == "proved":
            targets = []
            if shrink and res.status in STOPPED_SHORT:
                _stopped_short(out, relax, solver, _resolve_settings(settings, margin_settings),
                               verbose, say, max(abs(dual), TINY_GAMMA * scale))
    msettings = _resolve_settings(settings, margin_settings)
    shrink_tried, interior = False, None  # interior: (candidate, _keep's arguments) of _shrink
    for k, (mg, gfix) in enumerate(targets):
        floor = mg[1] if isinstance(mg, tuple) else None
        mg = None if isinstance(mg, tuple) else mg
        say(f"order {order}: margin re-solve with gamma fixed at {gfix:.6g}"
            + ("" if mg is None else f" (back-off {mg:g})")
            + ("" if floor is None else f" (absolute back-off {floor:g} x {scale:.3g})"))
        mprog = relax.program.with_margin(SOSRelaxation.GAMMA, gfix)
        mres = solve(mprog, solver, settings=msettings, verbose=verbose)
        out.cpu_seconds += mres.cpu_seconds
        if not mres.status.has_iterate:
            out.notes.append(f"margin re-solve (gamma {gfix:.6g}) failed: {mres.status.value}")
            continue
        x, lam = mprog.unmargin(mres.x)
        x = project(relax, x)
        what = (f"floor {floor:g}" if floor is not None else f"back-off {mg:g}" if mg is not None
                else f"gamma {gfix:g}")
        cand = MarginResult(gfix, lam, mres.status, relax.recover(x), x,
                            residual_allowance(relax, x), mres.solve_seconds, attempt=what,
                            backoff=mg)
        if certify:
            _keep(out, cand, mg, floor, *_check_in_memory(out, cand))
            say(f"order {order}: gamma {gfix:.6g}: lambda {lam:.3g}, checker: {out.certified}"
                + "".join(f"; {c}" for c in out.conclusions))
            _try_face(out, cand, mg, floor, say,  # the last rung: one more step of its size
                      targets[k + 1][1] if k + 1 < len(targets) else gfix + max(gfix - dual, 0.0))
            if out.certified == "proved":
                break
            if lam <= 0 and shrink and not shrink_tried and first is not None:
                # the margin re-solve found no interior point above gamma*: ask for one the
                # other way (every Gram block >= delta I, gamma minimised), once. A proof at
                # gamma* (1 + COMBINE_ABOVE) or below ends the ladder; otherwise the ladder
                # goes on as before (a higher rung's segment to the first solve can prove
                # less: F-16 case-2 LQR order 5, interior point 3.2e-6, floor 1e-4's segment
                # 1.65e-7) and the lower of the two results is kept
                shrink_tried = True
                interior = _shrink(out, relax, solver, msettings, verbose, say,
                                   max(abs(dual), TINY_GAMMA * scale))
                if interior is not None and interior[1][3] <= dual + COMBINE_ABOVE * abs(dual):
                    _keep(out, interior[0], *interior[1])
                    break
        else:
            _keep(out, cand, mg, floor)
            if lam > 0:
                break
    if (combine and certify and first is not None and out.certified == "proved"
            and out.margin is not first):
        _combine(out, relax, first, say)
    if interior is not None and out.margin is not interior[0] and (
            out.certified != "proved" or interior[1][3] < out.certified_bound):
        _keep(out, interior[0], *interior[1])  # it proves less than the ladder did
        if combine and first is not None:
            _combine(out, relax, first, say)
    if out.margin is None and res.status.has_iterate:  # no attempt made: the first solve's
        first = first or _first_solve(relax, res)
        if certify and first_verdict is None:
            first_verdict = _check_in_memory(out, first)
        _keep(out, first, None, None, *(first_verdict or ()))
    return out


def _label(constraint) -> str:
    import json

    return json.dumps(constraint, sort_keys=True)


def _key(m) -> tuple:
    return tuple(int(a) for a in m)


def _positions(basis) -> dict:
    """Monomial (exponent tuple) -> its row in ``basis``."""
    return {_key(m): k for k, m in enumerate(basis)}


def lift_solution(relax: SOSRelaxation, sol: SOSSolution) -> tuple[SOSSolution, np.ndarray] | None:
    """A solution of a lower order's SOS program of the same problem as a point of ``relax``'s
    program: the same gamma and value function, and each Gram block on the lower order's
    monomials (its term restricted to them: a face of the higher order's block, whose other
    rows are zero). Returns ``(solution, x)`` with x the full vector (zeros outside), or None
    when the two programs do not nest (a monomial or a multiplier of ``sol`` that ``relax``
    lacks)."""
    from .conic import svec, svec_len

    P = relax.program
    x = np.zeros(P.cones.dim)
    x[relax.GAMMA] = sol.gamma
    u = relax.unknowns["v"]
    index = _positions(u.basis)
    vp = sol.value_function
    for e, c in zip(vp.exps, vp.coefs):
        k = index.get(_key(e))
        if k is None:
            if c != 0:
                return None
            continue
        x[u.offset + k] += c
    low = {ob.name: {_label(gt.constraint): (gt, Q) for gt, Q in terms}
           for ob, terms in zip(sol.obligations, sol.grams)}
    offsets = P.cones.psd_offsets()
    grams, used = [], 0
    for ob in relax.obligations:
        mine = low.get(ob.name, {})
        new = []
        for gt in ob.grams:
            hit = mine.get(_label(gt.constraint))
            if hit is None:
                continue  # no multiplier at the lower order: this block stays zero
            lt, Q = hit
            pos = _positions(gt.basis)
            where = [pos.get(_key(m)) for m in lt.basis]
            if None in where:
                return None
            n = len(gt.basis)
            M = np.zeros((n, n))
            M[np.ix_(where, where)] = Q
            x[offsets[gt.block]: offsets[gt.block] + svec_len(n)] = svec(M)
            keep = np.zeros(n, dtype=bool)
            keep[where] = True
            red = gt.restricted(keep)
            new.append((red, M[np.ix_(keep, keep)]))
            used += 1
        grams.append(new)
    if used != sum(len(t) for t in sol.grams) or {ob.name for ob in relax.obligations} != set(low):
        return None
    out = SOSSolution(float(sol.gamma), relax.unknown_poly(x, "v"), grams, relax.obligations, x)
    return out, x


def _lift_empty(low: "OrderResult", relax, order: int, build: float, sizes: dict, say):
    """The probe's proof of emptiness lifted into ``relax`` (order ``order``), if the checker
    proves it there; else None (and bound() solves the order as usual)."""
    if not (low.empty and low.certified == "proved" and low.margin is not None):
        return None
    lifted = lift_solution(relax, low.margin.solution)
    if lifted is None:
        return None
    sol, x = lifted
    what = f"order-{low.order} certificate lifted to order {order}"
    cand = _candidate(relax, x, low.margin.status, what, sol=sol)
    out = OrderResult(
        problem=low.problem, order=order, dual_bound=low.dual_bound,
        moment_bound=low.moment_bound, status=low.status, build_seconds=build + low.build_seconds,
        solve_seconds=low.solve_seconds, cpu_seconds=low.cpu_seconds,
        peak_rss_mb=low.peak_rss_mb, sizes=sizes, relaxation=relax, result=low.result,
        moment_source=f"the order-{low.order} solve", empty=True, solved_order=low.order)
    verdict = _check_in_memory(out, cand)
    say(f"order {order}: order {low.order} proves that no trajectory stays in X; {what}: "
        f"checker: {verdict[0]}")
    if verdict[0] != "proved":
        return None
    _keep(out, cand, None, None, *verdict)
    out.notes.append(
        f"order {low.order} (the probe) proves that no trajectory from X0 stays in X; its "
        f"certificate is a certificate of the order-{order} program too (Gram blocks on the "
        f"order-{low.order} monomials, zero elsewhere), proved by the checker: no order-{order} "
        f"solve; gamma*, the moment bound and the solver figures are the order-{low.order} "
        "solve's")
    out.notes.extend(low.notes)
    return out


def facial_reduction(m: MarginResult, tol: float | None = None) -> MarginResult | None:
    """``m`` without the Gram monomials whose diagonal entry is at most ``tol`` (default
    FACE_TOL) x max(1, the block's largest diagonal) in absolute value (None if there are
    none; a clearly negative diagonal is no zero row): their rows and columns are dropped, and
    a block with no monomial left is dropped whole (the checker then charges everything it
    carried as residual)."""
    import dataclasses

    tol = FACE_TOL if tol is None else tol
    grams, dropped = [], 0
    for ob in m.solution.grams:
        new = []
        for mu, Q in ob:
            red, Qr = mu.without_zero_rows(Q, tol)  # sosvv.relaxation.generic.GramTerm
            if red is not None:
                new.append((red, Qr))
            dropped += len(mu.basis) - (0 if red is None else len(red.basis))
        grams.append(new)
    if not dropped:
        return None
    sol = dataclasses.replace(m.solution, grams=grams)
    return dataclasses.replace(m, solution=sol, claim=None, report=None,
                               attempt=f"{m.attempt} + facial reduction ({dropped} monomials)",
                               min_eigenvalue=float(min(gram_min_eigenvalues(sol), default=0.0)))


def _try_face(out: OrderResult, m: MarginResult, backoff, floor, say, beat: float) -> None:
    """After the checker rejected ``m`` at a Gram block: check its facial reduction, and keep
    it if proved at most ``beat`` (the next rung's gamma, which no later proof can undercut;
    this also refuses the trivial bounds a reduction to almost nothing proves)."""
    if out.certified == "proved" or out.margin is not m:
        return
    refuted = [o for lv in (m.report.levels if m.report is not None else ())
               for o in lv.obligations if o.failing_block is not None]
    red = facial_reduction(m) if refuted else None
    if red is None:
        return
    verdict = _check_in_memory(out, red)
    say(f"order {out.order}: {red.attempt}: checker: {verdict[0]}"
        + ("" if verdict[1] is None else f" at {verdict[1]:.9g}"))
    if verdict[0] == "proved" and verdict[1] <= beat:
        _keep(out, red, backoff, floor, *verdict)
    elif verdict[0] == "proved":
        out.notes.append(f"{red.attempt} proved only at {verdict[1]:.9g}, above the next rung")


def _shrink(out: OrderResult, relax, solver, settings, verbose, say, base: float):
    """The interior re-solve of :func:`bound` (``shrink``): for delta = f x ``base``, f in
    SHRINK_FRACTIONS, minimise gamma with every Gram block >= delta I; check each solution
    (moved onto the identities by :func:`project`); return the first the checker proves as
    ``(candidate, (backoff, floor, category, proved bound, conclusions, claim))``, the
    arguments of :func:`_keep` (None if none is). A rejected one is noted, not kept."""
    dual = out.dual_bound
    for f in SHRINK_FRACTIONS:
        delta = f * base
        what = f"interior point (Gram blocks >= {delta:.3g} I)"
        say(f"order {out.order}: interior re-solve: gamma minimised with every Gram block "
            f">= {delta:.3g} I")
        sprog = relax.program.shrunk(delta)
        sres = solve(sprog, solver, settings=settings, verbose=verbose)
        out.cpu_seconds += sres.cpu_seconds
        if not sres.status.has_iterate:
            out.notes.append(f"{what}: the re-solve failed ({sres.status.value})")
            continue
        x = project(relax, sprog.unshrink(sres.x))
        rel = (x[relax.GAMMA] - dual) / abs(dual) if dual else None
        cand = _candidate(relax, x, sres.status, what, seconds=sres.solve_seconds, backoff=rel)
        verdict = _check_and_say(out, cand, say)
        if verdict[0] == "proved":
            if verdict[1] < dual:
                out.notes.append(
                    f"{what} is proved at {verdict[1]:.6g}, below gamma* {dual:.6g}: the first "
                    "solve stopped above the SOS program's optimum (certified/gamma* - 1 < 0)")
            return cand, (rel, None, *verdict)
        out.notes.append(f"{what} (gamma {cand.gamma:.6g}) rejected by the checker")
    return None


def _resolve_settings(settings, margin_settings):
    """The settings of the re-solves: ``settings`` with ``margin_settings`` over them."""
    return settings if margin_settings is None else {**(settings or {}), **margin_settings}


def _stopped_short(out: OrderResult, relax, solver, settings, verbose, say, base: float) -> None:
    """The first solve stopped short of convergence and its own iterate is proved (``out``):
    try the interior re-solve once and keep it when the checker proves less."""
    stuck = out.certified_bound
    say(f"order {out.order}: the first solve stopped short ({out.status.value}); its own "
        f"iterate is proved at {stuck:.9g}, maybe far above the optimum")
    interior = _shrink(out, relax, solver, settings, verbose, say, base)
    if interior is not None and interior[1][3] < stuck:
        _keep(out, interior[0], *interior[1])
        out.notes.append(f"the first solve stopped short ({out.status.value}) and its own "
                         f"iterate was proved at {stuck:.6g}; the interior re-solve proves "
                         f"{out.certified_bound:.6g}")
    elif interior is not None:
        out.notes.append(f"the first solve stopped short ({out.status.value}); its own iterate "
                         f"(proved at {stuck:.6g}) is kept: the interior re-solve proved only "
                         f"{interior[1][3]:.6g}")


def _combined_grams(g0, g1, theta: float) -> list:
    return [[(1.0 - theta) * Q0 + theta * Q1 for (_, Q0), (_, Q1) in zip(b0, b1)]
            for b0, b1 in zip(g0, g1)]


def combination_weights(first: SOSSolution, proved: SOSSolution, grid=COMBINE_GRID,
                        above: float = 0.0) -> list:
    """The weights theta of the grid at which ``(1 - theta) first + theta proved`` has every
    Gram block's smallest eigenvalue (float) above ``above`` (default: positive), smallest
    first (empty: none has).

    The smallest eigenvalue is concave along the segment, so it is at least
    ``(1 - theta) lambda_first + theta lambda_proved``: a first solve a hair outside the
    cone (lambda ~ -1e-11, at gamma*) and a proved interior point at a larger gamma give
    interior points at every gamma in between, from theta ~ |lambda_first| / lambda_proved
    up."""
    g0, g1 = first.grams, proved.grams
    if [[Q.shape for _, Q in b] for b in g0] != [[Q.shape for _, Q in b] for b in g1]:
        return []  # not the same program (e.g. a facial reduction): no segment
    out = []
    for th in grid:
        lam = min((float(np.linalg.eigvalsh(Q)[0]) for b in _combined_grams(g0, g1, th)
                   for Q in b if Q.size), default=0.0)
        if lam > above:
            out.append(th)
    return out


def _combine(out: OrderResult, relax, first: MarginResult, say) -> None:
    """Certify between gamma* and the proved rung: check points of the segment from the first
    solve's solution (gamma*, a hair outside the cone) to the proved margin solution (an
    interior point at a larger gamma), bisecting on the weight, and keep the lowest the checker
    proves below the rung's bound. Every point of the segment satisfies the identities (both
    ends do, up to rounding: they are affine), so no solve is needed; the checker decides."""
    proved = out.margin
    if proved.x is None or first.x is None or not (proved.solution.gamma > first.solution.gamma):
        return
    dual = out.dual_bound
    if not np.isfinite(dual) or out.certified_bound <= dual + COMBINE_ABOVE * abs(dual):
        return  # tight enough already
    full = relax.recover(proved.x)  # the proved one may be a facial reduction: its full form
    weights = (combination_weights(first.solution, full, above=COMBINE_START_LAMBDA)
               or combination_weights(first.solution, full))
    # bisection on the weight (geometric): lo is rejected (theta = 0, the first solve), hi is
    # proved (theta = 1, the rung); start at the smallest weight whose float Gram blocks all
    # have smallest eigenvalue >= COMBINE_START_LAMBDA (else > 0; the checker's absorption
    # may prove less, or more), go down
    # while proved, and stop when hi / lo < COMBINE_RATIO or after COMBINE_CHECKS checks
    lo, hi = 0.0, 1.0
    th = weights[0] if weights else 1e-3
    for _ in range(COMBINE_CHECKS):
        if not lo < th < hi:
            break
        x = (1.0 - th) * first.x + th * proved.x
        rel = (x[relax.GAMMA] - dual) / abs(dual) if dual else None
        cand = _candidate(relax, x, proved.status,
                          f"first solve + {th:.3g} x ({proved.attempt})", backoff=rel)
        verdict = _check_and_say(out, cand, say)
        if verdict[0] == "proved":
            hi = th
            if verdict[1] < out.certified_bound:
                _keep(out, cand, rel, None, *verdict)
        else:
            lo = th
        if lo > 0 and hi / lo < COMBINE_RATIO:
            break
        if lo > 0 and hi < 1.0:
            th = math.sqrt(lo * hi)  # both sides seen on the segment: bisect
        else:
            th = th / 4 if lo == 0 else th * 4  # only proofs yet: go down; only rejections: up


def project(relax: SOSRelaxation, x: np.ndarray) -> np.ndarray:
    """``x`` moved (least-norm, in floating point, gamma kept) onto the identities ``A x = b``.

    The checker absorbs the exact residual into s0 alone; a solver's residual (CSDP: ~1e-10)
    can then exceed the smallest eigenvalue of s0 (~1e-11) although the solution is strictly
    inside the cone once the correction is spread over every entry. Two sweeps of
    ``x -= A' (A A')^-1 (A x - b)`` over the columns other than gamma bring the residual to
    rounding level (cubic4 d=3, CSDP: 1.4e-10 -> 7.6e-15, the first solve then proved at gamma*).
    ``x`` itself is returned when the factorisation fails or the residual does not shrink."""
    import scipy.sparse.linalg as spl

    P = relax.program
    A = P.A.tocsc()
    cols = np.flatnonzero(np.arange(A.shape[1]) != SOSRelaxation.GAMMA)
    A1 = A[:, cols]
    try:
        lu = spl.splu((A1 @ A1.T).tocsc())
        y = np.array(x, dtype=float)
        for _ in range(2):
            y[cols] -= A1.T @ lu.solve(A @ y - P.b)
    except (RuntimeError, ValueError, MemoryError):  # singular or too large: leave x alone
        return x
    before = float(np.abs(A @ x - P.b).max(initial=0.0))
    after = float(np.abs(A @ y - P.b).max(initial=0.0))
    return y if np.isfinite(after) and after < before else x


def _candidate(relax, x: np.ndarray, status: Status, attempt: str, *, seconds: float = 0.0,
               backoff=None, sol: SOSSolution | None = None) -> MarginResult:
    """The certificate candidate of the point ``x`` of ``relax``'s program (``sol`` its
    recovered solution, if already at hand): its gamma, smallest Gram eigenvalue and float
    residual allowance."""
    from .certificate import residual_allowance

    sol = relax.recover(x) if sol is None else sol
    return MarginResult(float(sol.gamma), float(min(gram_min_eigenvalues(sol), default=0.0)),
                        status, sol, x, residual_allowance(relax, x), seconds, attempt=attempt,
                        backoff=backoff)


def _check_and_say(out: OrderResult, cand: MarginResult, say):
    """:func:`_check_in_memory` of ``cand``, with its one progress line."""
    verdict = _check_in_memory(out, cand)
    say(f"order {out.order}: {cand.attempt} (gamma {cand.gamma:.9g}, lambda "
        f"{cand.min_eigenvalue:.3g}): checker: {verdict[0]}"
        + ("" if verdict[1] is None else f" at {verdict[1]:.9g}"))
    return verdict


def _first_solve(relax: SOSRelaxation, res: SolverResult) -> MarginResult:
    """The first solve's own solution as a certificate candidate (attempt "first-solve")."""
    return _candidate(relax, project(relax, res.x), res.status, "first-solve")


def _keep(out: OrderResult, m: MarginResult, backoff, floor, verdict=None, proved=None,
          concl=(), claim=None) -> None:
    """Make ``m`` the result's solution (with the checker's verdict on it, if one was asked)."""
    if claim is not None:
        m.claim = claim
    out.margin, out.backoff, out.floor, out.attempt = m, backoff, floor, m.attempt
    out.certified, out.certified_bound, out.conclusions = verdict, proved, list(concl)


def _ulps_up(v: float, k: int) -> float:
    for _ in range(k):
        v = math.nextafter(v, math.inf)
    return v


def _check_in_memory(result: OrderResult, m: MarginResult):
    """Write the candidate certificate to bytes and ask the independent checker; twice.

    The first check uses the builder's claim (:func:`sosvv.certificate.claim_bound`); when
    every Gram block passed at both levels, the claim is then set to the checker's own
    level-A gamma_proved rounded up by ``CLAIM_ULPS`` ulps and checked again, and that second
    verdict is kept when it proves (or the first did not). Returns (category, proved bound or
    None, conclusions, the claim's bound)."""
    from .certificate import claim_bound

    first = claim_bound(m.solution.gamma, m.allowance)
    rep = _report(result, m, first)
    claim = first
    lv = rep.level("A")
    blocks_ok = (not rep.problems and lv is not None and lv.gamma_proved_float is not None
                 and all(o.status == "proved" for v in rep.levels for o in v.obligations))
    if blocks_ok:
        tight = _ulps_up(lv.gamma_proved_float, CLAIM_ULPS)
        if tight != first:
            rep2 = _report(result, m, tight)
            if rep2.category == "proved" or rep.category != "proved":
                rep, claim = rep2, tight
    m.report = rep
    proved = rep.proved_bound_float if rep.category == "proved" else None
    return rep.category, proved, list(rep.findings), claim


def _report(result: OrderResult, m: MarginResult, claim: float):
    import json as _json

    from .checker import verify_bytes

    doc = _document(result, m, command="(in memory)", claim=claim)
    return verify_bytes(_json.dumps(doc).encode(), levels=("A", "B"))


def _grid(box: list, per_axis: int = 5, cap: int = 200_000) -> np.ndarray | None:
    """A tensor grid of the box [(lo, hi), ...] with at most ``cap`` points (per_axis lowered
    to 2 if needed); None when even 2^n points are too many."""
    import itertools

    n, k = len(box), per_axis
    while k > 2 and k ** n > cap:
        k -= 1
    if k ** n > cap:
        return None
    return np.array(list(itertools.product(*(np.linspace(lo, hi, k) for lo, hi in box))))


def _sampled_max(prob: NormalizedProblem, sets: list, tau: float) -> float | None:
    """max of the terminal cost over grid points in every set of ``sets`` (polynomials >= 0)
    at time ``tau``, the grid on the sets' bounding box (their univariate inequalities, so a
    small X0 is sampled as finely as X): a lower estimate of its max there, float; None when
    no grid point is in them. A diagnostic only: never used in a claim."""
    from .nonpoly import cell_box

    b = cell_box(sets, prob.nvars)
    pts = _grid([(float(b[i][0]), float(b[i][1])) for i in range(1, prob.nvars)])
    if pts is None:
        return None
    P = np.hstack([np.full((len(pts), 1), tau), pts])
    keep = np.ones(len(P), dtype=bool)
    for c in sets:
        keep &= c.to_float()(P) >= -1e-6  # the box ends (cell_box widens them by 1e-9)
    return float(np.max(prob.terminal_cost.to_float()(P[keep]))) if keep.any() else None


def weak_order_notes(prob: NormalizedProblem, relax, dual: float) -> list[str]:
    """Plain-language notes on why this order's bound may say little (``OrderResult.diagnostics``;
    the solver's gamma* and sampled costs, never part of a claim):

    * gamma* equals the largest terminal cost on X (sampled) while X0 does not reach it: the
      trivial bound, i.e. no v of this order is non-increasing along the field on all of X
      (every cell, also where no trajectory from X0 goes) with a lower gamma;
    * deg v <= deg phi (uniform rule): v's top-degree part in the states cannot depend on time.
      For deg v = 2 (v = V(z) + tau l.z + a tau^2 + b tau + c) with an equilibrium at z = 0, the
      cell inequality at z = 0 gives a + b <= 0, so gamma >= max over X0 of phi(z) - l.z, which
      is >= max_X0 phi when X0 = -X0 and phi is even: such an order can show that the cost
      does not grow, not that it decays.

    Problems with a running cost get neither note (the bound is not a terminal cost's)."""
    if any(c.running_cost.to_float().coefs.any() for c in prob.cells):
        return []
    notes = []
    x_max = _sampled_max(prob, prob.X, 1.0)
    x0_max = _sampled_max(prob, prob.X0, 0.0)
    tol = 1e-6 * max(1.0, abs(x_max or 0.0))
    if (x_max is not None and x0_max is not None and abs(dual - x_max) <= tol
            and x0_max < x_max - tol):
        notes.append(
            f"gamma* = {dual:.6g} is the largest terminal cost on X (sampled: {x_max:.6g}; on X0 "
            f"{x0_max:.6g}): the trivial bound, which says only that trajectories stay in X. "
            "Either a trajectory from X0 does reach that cost, or no value function of this "
            "order proves less (the Liouville inequality holds on all of X, also where no "
            "trajectory from X0 goes): a higher order or a smaller X tells which")
    deg = relax.degrees if isinstance(relax, SOSRelaxation) else None  # a split's v may vary in time
    phi_deg = prob.terminal_cost.to_float().degree
    if (deg is not None and relax.v_degree == "uniform"
            and phi_deg >= 1 and deg.value_function <= phi_deg):
        nxt = min(2 * deg.order + 2, 2 * deg.order + 3 - deg.dynamics)
        notes.append(
            f"deg v = {deg.value_function} <= deg phi = {phi_deg} at order {deg.order} (deg f = "
            f"{deg.dynamics}): the top-degree part of v cannot depend on time, so this order can "
            "show at best that the cost does not grow, not that it decays (with X0 = -X0, an even "
            f"cost and an equilibrium at 0, gamma >= the largest cost on X0); order {deg.order + 1} "
            f"gives deg v = {nxt}")
    return notes


def _cost_scale(prob: NormalizedProblem) -> float:
    """sum |c| of the normalised terminal and (largest) running cost: >= their sup on
    [-1, 1]^n x [0, 1]; 1 when both are zero (float)."""
    phi = float(np.abs(prob.terminal_cost.to_float().coefs).sum())
    h = max((float(np.abs(c.running_cost.to_float().coefs).sum()) for c in prob.cells), default=0.0)
    s = phi + h
    return s if s > 0 and np.isfinite(s) else 1.0


def _cost_floor(prob: NormalizedProblem) -> float:
    """c0 - sum |c| of the normalised terminal cost: a lower bound on [-1, 1]^n (float)."""
    phi = prob.terminal_cost.to_float()
    const = ~phi.exps.any(axis=1)
    c0 = float(phi.coefs[const].sum())
    return c0 - float(np.abs(phi.coefs[~const]).sum())


def _document(result: OrderResult, m: MarginResult, *, command=None, safety: float = 4.0,
              claim: float | None = None) -> dict:
    from .certificate import build_certificate, claim_bound

    if claim is None:
        claim = m.claim
    bnd = claim if claim is not None else claim_bound(m.solution.gamma, m.allowance, safety)
    info = {"status": result.status.value, "raw_status": result.result.raw_status,
            "gamma_star": repr(result.dual_bound), "moment_bound": repr(result.moment_bound),
            "margin_status": m.status.value, "margin_lambda": repr(m.min_eigenvalue),
            "backoff": repr(m.backoff), "attempt": m.attempt or "first-solve",
            "v_degree": getattr(result.relaxation, "v_degree", "uniform")}
    if result.solved_order is not None:
        info["solved_order"] = result.solved_order  # the solve was this order's (lifted)
    return build_certificate(result.relaxation, m.solution, bound=bnd, solver=result.result.solver,
                             solver_version=result.result.solver_version, solver_info=info,
                             command=command)


def write_order_certificate(result: OrderResult, path, *, command: str | None = None,
                            safety: float = 4.0):
    """Write the certificate file of an :class:`OrderResult` (its margin solution)."""
    from .certificate import write_certificate

    if result.margin is None:
        raise SolverError(f"{result.problem} order {result.order}: no solution to write "
                          f"({result.status.value})")
    return write_certificate(_document(result, result.margin, command=command, safety=safety), path)
