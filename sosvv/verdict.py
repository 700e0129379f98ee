"""One validation verdict that does not silently drop trajectories.

The occupation-measure bound speaks only about trajectories that stay in X
on [0, T]. :func:`validate` combines it with a barrier certificate:

- **validated**: the checker proved a barrier ("every trajectory from X0
  stays in X on [0, T]") *and* a bound ``phi(x(T)) <= gamma`` (below the
  threshold, when one is given);
- **bound only**: a bound was proved, but no barrier was proved at the orders
  tried: the bound is conditional on trajectories staying in X;
- **refuted**: a simulated trajectory from X0 leaves X before T, or ends
  with a cost above the threshold (a counterexample, reported), or the
  checker proved a bound below the cost's minimum on X -- then *no*
  trajectory from X0 stays in X (``refutation_proved``);
- **inconclusive**: nothing was proved and nothing refuted;
- **inconsistent**: the checker proved both "every trajectory from X0 stays in
  X" (a barrier) and "no trajectory from X0 stays in X" (a bound below the
  cost's minimum).  Both can hold only when X0 is empty; otherwise one of the
  two proofs is unsound.  Never reported as a refutation: the verdict names
  both certificates and asks for a report.

Beside the category ``verdict``, :attr:`Verdict.outcome` (an :class:`Outcome`
code) and ``outcome_text`` name what was shown: a simulated trajectory that
*leaves the analysis box X* is not a controller that fails, and a cost above
the threshold is not a trajectory that leaves X.  Consumers test the code.

Every "proved" comes from :mod:`sosvv.checker` reading the written file.
Simulation here is falsification only (scipy on the normalised problem: the
polynomial rows, and the expressions themselves for non-polynomial rows, whose
barrier and bound are robust to the model error; so a non-polynomial problem's
verdict is about the system, not only about its polynomial model).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from .model import Problem
from .simulate import simulate

__all__ = ["OUTCOME_TEXT", "Outcome", "Verdict", "simulate", "validate", "verdict_json"]


class Outcome(StrEnum):
    """What :func:`validate` showed, named for what was shown (texts: :data:`OUTCOME_TEXT`)."""

    VALIDATED = "validated"  # stays in X proved, and the bound proved (<= threshold)
    BOUND_ONLY = "bound-only"  # a bound proved, no barrier: conditional on staying in X
    LEAVES_X = "leaves-X"  # simulated: a trajectory from X0 leaves the analysis box X
    EXCEEDS_THRESHOLD = "exceeds-threshold"  # simulated: a final cost above the threshold
    NO_TRAJECTORY_STAYS_IN_X = "no-trajectory-stays-in-X"  # proved by the checker
    BOUND_ABOVE_THRESHOLD = "bound-above-threshold"  # proved bound, barrier, but above it
    INCONCLUSIVE = "inconclusive"  # nothing proved and nothing refuted
    INCONSISTENT = "inconsistent"  # "stays in X" and "no trajectory stays in X" both proved


OUTCOME_TEXT = {
    Outcome.VALIDATED: "stays in X (proved) and the cost bound is proved",
    Outcome.BOUND_ONLY: "cost bound proved, conditional on staying in X (no barrier proved)",
    Outcome.LEAVES_X: "a simulated trajectory leaves the analysis box X",
    Outcome.EXCEEDS_THRESHOLD: "a simulated trajectory's final cost exceeds the threshold",
    Outcome.NO_TRAJECTORY_STAYS_IN_X: "no trajectory from X0 stays in X (proved)",
    Outcome.BOUND_ABOVE_THRESHOLD: "stays in X (proved), but the proved bound is above the "
                                   "threshold",
    Outcome.INCONCLUSIVE: "nothing proved and nothing refuted",
    Outcome.INCONSISTENT: "both 'stays in X' and 'no trajectory stays in X' proved: one proof "
                          "is unsound",
}


@dataclass
class Verdict:
    """The combined verdict of :func:`validate` (see the module docstring)."""

    problem: str
    verdict: str  # validated | bound only | refuted | inconclusive | inconsistent
    barrier_order: int | None  # order at which a barrier was proved
    barrier_orders_tried: list
    bound_order: int | None
    certified_bound: float | None  # from the checker
    threshold: float | None
    simulated: int
    left_X: int
    worst_simulated_cost: float | None
    counterexample: dict | None
    certificates: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    refutation_proved: bool = False  # the checker proved that no trajectory stays in X
    barrier_certificate: str | None = None  # the file that proved "stays in X"
    refutation_certificate: str | None = None  # the file that proved "no trajectory stays"
    inconsistency: str | None = None  # both of the above were proved
    cost_unit: str = ""  # the cost's unit (the problem file's [cost] unit), for the text
    outcome: str = Outcome.INCONCLUSIVE  # an Outcome code: what was shown
    outcome_text: str = OUTCOME_TEXT[Outcome.INCONCLUSIVE]
    # what the verdict is about: the dynamics as given (polynomial), or the non-polynomial
    # system itself (its certificates robust to the model error, simulated as expressions)
    about: str = "the polynomial dynamics as given"

    def to_text(self) -> str:
        """Human-readable lines: the verdict named for what was shown, then the evidence."""
        from .clitext import NO_UNIT, numbers_in, threshold_line, with_unit

        unit = self.cost_unit or NO_UNIT
        lines = [f"{self.problem}: {self.verdict.upper()} - {self.outcome_text}",
                 f"  about: {self.about}"]
        if self.threshold is not None:
            lines.append("  " + threshold_line(self.threshold, self.certified_bound,
                                               self.barrier_order is not None,
                                               self.worst_simulated_cost, self.left_X, unit))
        if self.barrier_order is not None:
            lines.append(f"  stays in X on [0, T]: proved (barrier of order {self.barrier_order})")
        else:
            lines.append(f"  stays in X on [0, T]: not proved (barrier orders tried: "
                         f"{self.barrier_orders_tried or 'none'})")
        if self.certified_bound is not None:
            lines.append(f"  phi(x(T)) <= {with_unit(self.certified_bound, unit)}: proved (order "
                         f"{self.bound_order})"
                         + (" — conditional on staying in X" if self.barrier_order is None else ""))
        lines.append(f"  simulation: {self.simulated} trajectories, {self.left_X} left X, "
                     f"worst cost {with_unit(self.worst_simulated_cost, unit)}")
        if self.counterexample:  # six digits here; --json has the full values
            lines.append(f"  counterexample: {numbers_in(self.counterexample)}")
        if self.refutation_proved:
            lines.append("  refutation proved by the checker: no trajectory from X0 stays in X")
        if self.inconsistency:
            lines.append(f"  INCONSISTENT: {self.inconsistency}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The verdict as JSON-able data (``outcome`` and ``outcome_text`` beside ``verdict``)."""
        return asdict(self)


def _outcome(v: Verdict) -> Outcome:
    """The code of what ``v`` shows; a proof outranks a simulation."""
    if v.verdict == "inconsistent":
        return Outcome.INCONSISTENT
    if v.verdict == "refuted":
        if v.refutation_proved:
            return Outcome.NO_TRAJECTORY_STAYS_IN_X
        kind = (v.counterexample or {}).get("kind")
        return Outcome.EXCEEDS_THRESHOLD if kind == "cost above threshold" else Outcome.LEAVES_X
    if v.verdict == "validated":
        return Outcome.VALIDATED
    if v.verdict == "bound only":
        return Outcome.BOUND_ONLY
    if v.certified_bound is not None and v.barrier_order is not None:
        return Outcome.BOUND_ABOVE_THRESHOLD
    return Outcome.INCONCLUSIVE


def validate(problem: Problem, orders=(1, 2, 3), *, threshold: float | None = None,
             solver: str = "auto", settings=None, samples: int = 200, seed: int = 0,
             certificate_dir=None, progress=None, bound_orders=None,
             certified_bound: tuple[float, int] | None = None,
             proved_leaves_X: str | None = None) -> Verdict:
    """Barrier + bound + simulation -> :class:`Verdict` (see the module docstring).

    ``orders`` are tried for the barrier and (unless ``bound_orders`` is given)
    for the bound. ``certified_bound=(gamma, order)`` passes a bound the checker
    already proved elsewhere (e.g. by ``sosvv reproduce``) instead of solving;
    ``proved_leaves_X`` names a certificate file the checker proved to show that
    no trajectory from X0 stays in X (a bound below the cost's minimum).
    """
    from .atomic import output_path
    from .bound import bound, write_order_certificate
    from .certificate import build_barrier_certificate, write_certificate
    from .checker import ConclusionCode, verify_file
    from .errors import SosvvError
    from .safety import barrier

    say = progress or (lambda s: None)
    prob = problem.normalized
    robust = [float(e) for c in prob.cells for e in (c.model_error or ())]
    outdir = Path(certificate_dir) if certificate_dir else Path(tempfile.mkdtemp(prefix="sosvv-"))
    v = Verdict(prob.name, "inconclusive", None, [], None, None, threshold, 0, 0, None, None,
                cost_unit=str(getattr(problem, "cost_unit", "") or ""))
    if robust:
        v.about = "the non-polynomial system itself (robust to the model error)"
        v.notes.append(
            "non-polynomial dynamics: the trajectories are simulated with the expressions "
            "themselves (the system), and the barrier and the bound are robust to the model "
            f"error (largest eps {max(robust):.3g}, normalised units): the verdict is about the "
            "system, not only its polynomial model")
    # 1. falsification first: cheap, and a counterexample ends the matter
    pts, finals, left, texit, undecided = simulate(prob, n=samples, seed=seed,
                                                   return_undecided=True)
    phi = prob.terminal_cost.to_float()
    v.simulated = len(pts)
    v.left_X = int(left.sum())
    if undecided.any():
        v.notes.append(f"{int(undecided.sum())} simulated trajectories undecided (integration "
                       "failed, or sliding along a cell boundary): counted neither way")
    stay = ~left & ~undecided
    if stay.any():
        costs = phi(np.column_stack([np.ones(stay.sum()), finals[stay]]))
        v.worst_simulated_cost = float(costs.max())
    if left.any():
        k = int(np.argmax(left))
        v.verdict = "refuted"
        v.counterexample = {"kind": "leaves X", "x0_user": prob.to_user(pts[k]).tolist(),
                            "exit_time_user": float(texit[k] * float(prob.horizon))}
        say(f"refuted: a trajectory from X0 leaves X at t = {v.counterexample['exit_time_user']:.4g}")
    elif threshold is not None and v.worst_simulated_cost is not None and v.worst_simulated_cost > threshold:
        k = int(np.argmax(phi(np.column_stack([np.ones(len(finals)), finals]))))
        v.verdict = "refuted"
        v.counterexample = {"kind": "cost above threshold", "x0_user": prob.to_user(pts[k]).tolist(),
                            "cost": v.worst_simulated_cost}
    # 2. barrier: stays in X -- impossible once a trajectory is seen to leave X
    if left.any():
        v.notes.append("no barrier searched: a simulated trajectory leaves X, so no "
                       "'stays in X' certificate can exist")
    for d in (() if left.any() else orders):
        v.barrier_orders_tried.append(d)
        try:
            b = barrier(problem, d, solver=solver, settings=settings)
        except SosvvError as exc:
            v.notes.append(f"barrier order {d}: {exc}")
            continue
        say(f"barrier order {d}: margin {b.margin:.3g}")
        if not b.found:
            continue
        path = output_path(outdir, f"{prob.name}-barrier-d{d}")
        write_certificate(build_barrier_certificate(prob, b), path)
        rep = verify_file(path, levels=("A", "B"))
        v.certificates.append({"file": str(path), "kind": "barrier_safety", "category": rep.category})
        if rep.category == "proved":
            v.barrier_order = d
            v.barrier_certificate = str(path)
            break
        v.notes.append(f"barrier order {d}: solver found one, checker says {rep.category}: {rep.message}")
    # 3. the bound
    if certified_bound is not None:
        v.certified_bound, v.bound_order = float(certified_bound[0]), int(certified_bound[1])
    if proved_leaves_X is not None:
        _proved_refutation(v, proved_leaves_X, OUTCOME_TEXT[Outcome.NO_TRAJECTORY_STAYS_IN_X])
    for d in (orders if bound_orders is None else bound_orders):
        try:
            r = bound(problem, d, solver=solver, settings=settings)
        except SosvvError as exc:
            v.notes.append(f"bound order {d}: {exc}")
            continue
        if r.margin is None:
            continue
        path = output_path(outdir, f"{prob.name}-d{d}")
        write_order_certificate(r, path)
        rep = verify_file(path, levels=("A", "B"))
        v.certificates.append({"file": str(path), "kind": "terminal_cost_bound", "category": rep.category})
        if rep.proved and rep.conclusions:
            if rep.concludes(ConclusionCode.NO_TRAJECTORY_STAYS_IN_X):
                _proved_refutation(v, str(path), rep.conclusions[0])
            else:  # with XT: none stays in X *and* ends in XT, which says less than "leaves X"
                v.notes.append(f"bound order {d}: {rep.conclusions[0]}")
            continue
        if rep.proved_bound_float is not None:
            g = rep.proved_bound_float
            if v.certified_bound is None or g < v.certified_bound:
                v.certified_bound, v.bound_order = g, d
        say(f"bound order {d}: {rep.category}")
    if v.barrier_order is not None and v.refutation_proved:
        _inconsistent(v)
    elif v.verdict != "refuted":
        if v.certified_bound is not None:
            below = threshold is None or v.certified_bound <= threshold
            if v.barrier_order is not None and below:
                v.verdict = "validated"
            elif v.barrier_order is None:
                v.verdict = "bound only"
            else:
                v.verdict = "inconclusive"
                v.notes.append("the certified bound is above the threshold")
    v.outcome = _outcome(v)
    v.outcome_text = OUTCOME_TEXT[v.outcome]
    if v.outcome is Outcome.LEAVES_X and v.counterexample:
        v.outcome_text += (f" (at t = {v.counterexample['exit_time_user']:.4g}"
                           f"{' ' + prob.time_unit if prob.time_unit else ''})")
    return v


def _inconsistent(v: Verdict) -> None:
    """Both "stays in X" and "no trajectory stays in X" proved: not a refutation."""
    v.verdict = "inconsistent"
    v.refutation_proved = False
    if v.counterexample and v.counterexample.get("kind", "").startswith("proved: "):
        v.counterexample = None  # the proved "refutation" is half of the inconsistency
    sampled = (f"; {v.simulated} sampled points of X0 were simulated, so X0 is not empty"
               if v.simulated else "")
    v.inconsistency = (
        f"the checker proved both 'every trajectory from X0 stays in X on [0, T]' "
        f"({v.barrier_certificate}, barrier of order {v.barrier_order}) and 'no trajectory "
        f"from X0 stays in X on [0, T]' ({v.refutation_certificate}); both can hold only if "
        f"X0 is empty{sampled}, so one of the two proofs is unsound - please report it with "
        "both files"
    )
    v.notes.append(v.inconsistency)


def _proved_refutation(v: Verdict, certificate: str, conclusion: str) -> None:
    """A checker-proved bound below the cost's minimum: nothing stays in X."""
    v.verdict = "refuted"
    v.refutation_proved = True
    v.refutation_certificate = v.refutation_certificate or certificate
    v.notes.append(f"proved by {certificate}: {conclusion}")
    if v.counterexample is None:
        v.counterexample = {"kind": "proved: no trajectory from X0 stays in X",
                            "certificate": certificate}


def verdict_json(v: Verdict) -> str:
    """The verdict as JSON text (``outcome`` and ``outcome_text`` beside ``verdict``)."""
    return json.dumps(v.to_dict(), indent=1, default=float)
