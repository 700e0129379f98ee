"""Vectorised Monte-Carlo of the F-16 closed loops, and the paper's method as a baseline.

Integrator: classical RK4 with fixed step ``h`` on all initial states at once
(numpy arrays of shape (n, N)). For MRAC the adaptive-weight row is very stiff
(``W' = a(t, x) - b(t, x) W`` with ``b >= gamma k_w = 24000 1/s``), so that row
is integrated by Strang splitting: a half step of the exact solution of the
W row with x frozen, ``W <- W e^{-b h/2} + a (h/2) phi(b h/2)``,
``phi(z) = (1 - e^{-z}) / z``, then an RK4 step of the other rows with W frozen,
then another half step. It is stable for any b >= 0; in the stiff regime
(b h >> 1, here b h ~ 24 at h = 1e-3 s) Strang splitting is known to drop to
first order: measured against Radau (rtol 1e-10) on case 1 MRAC over 0.5 s the
state error is 2.1e-5 rad at h = 1e-3 and halves with h. The stiff row
must be affine in its own state (true of eq. dWmrel); ``a``, ``b`` are read off
the model by evaluating it at W = 0 and W = 1.

A trajectory *diverges* when a state becomes non-finite or exceeds
``divergence_factor`` times the box X; it *leaves X* when any state is outside
the box at any step. Its cost is infinite when it diverges.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sosvv.errors import ModelError

STEP = 1e-3
"""The fixed step (s) of every Monte-Carlo of the F-16 loops: the default of
:func:`integrate`, :func:`monte_carlo`, ``CaseSpec.monte_carlo`` and
``reproduce``, and the step of every simulation in the book. At this step the
counts of trajectories leaving X on the 11 x 11 grids of cases 1-3 are the same
as at half of it (``benchmarks/mc_convergence.py``,
``benchmarks/results/mc_convergence.json``)."""


@dataclass(frozen=True)
class SimModel:
    """A vector field for simulation, with the provenance of its numbers.

    ``name`` says which model (e.g. "full (exact trig, saturated)" or
    "poly deg 3 fit"); ``field(t, X)`` returns dX/dt for X of shape (n, N);
    ``stiff_row`` (or None) is the index of a row affine in its own state,
    integrated exactly; ``box`` is X as an (n, 2) array of [lo, hi];
    ``cost(X_T)`` the terminal cost of the case.
    """

    name: str
    field: Callable[[float, np.ndarray], np.ndarray]
    horizon: float
    box: np.ndarray
    cost: Callable[[np.ndarray], np.ndarray]
    stiff_row: int | None = None


@dataclass(frozen=True)
class MonteCarloResult:
    """Outcome of one Monte-Carlo run (all numbers from ``model``)."""

    model: str
    n_trajectories: int
    max_cost: float  # inf when a trajectory diverged
    argmax_initial_state: np.ndarray
    max_cost_finite: float  # over the trajectories that did not diverge
    max_cost_in_box: float  # over the trajectories that never left X (what a bound on
    # the problem "x(t) in X on [0, T]" must be >= to); nan when none stayed in X
    n_diverged: int
    n_left_box: int
    seconds: float  # wall clock
    cpu_seconds: float  # process CPU time (stable on a shared machine)
    step: float
    terminal_states: np.ndarray
    initial_states: np.ndarray


def _stiff_split(model: SimModel, t: float, X: np.ndarray, tau: float) -> np.ndarray:
    i, N = model.stiff_row, X.shape[1]
    # a and b from one call on 2N columns: the stiff row at W = 0 and at W = 1.
    Y = np.hstack([X, X])
    Y[i, :N], Y[i, N:] = 0.0, 1.0
    Fi = model.field(t, Y)[i]
    a, b = Fi[:N], Fi[:N] - Fi[N:]
    z = b * tau
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        phi = np.where(np.abs(z) > 1e-8, -np.expm1(-z) / np.where(z == 0, 1.0, z), 1.0)
        Xn = X.copy()
        Xn[i] = X[i] * np.exp(-z) + a * tau * phi
    return Xn


def _rk4(f, t: float, X: np.ndarray, h: float) -> np.ndarray:
    k1 = f(t, X)
    k2 = f(t + h / 2, X + h / 2 * k1)
    k3 = f(t + h / 2, X + h / 2 * k2)
    k4 = f(t + h, X + h * k3)
    return X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _step(
    model: SimModel, t: float, X: np.ndarray, h: float, first: bool = True, last: bool = True
) -> np.ndarray:
    """One step. With a stiff row: S(h/2) R(h) S(h/2); between consecutive steps
    the two half steps S(h/2) S(h/2) at the same x are one S(h) (exact, since a
    and b do not depend on W), so ``first``/``last`` say whether to do the
    leading/trailing half step here (the state between steps then carries W
    half a step ahead)."""
    if model.stiff_row is None:
        return _rk4(model.field, t, X, h)
    i = model.stiff_row
    if first:
        X = _stiff_split(model, t, X, h / 2)

    def f(s, Y):
        d = model.field(s, Y)
        d[i] = 0.0  # W frozen during the RK4 sub-step
        return d

    return _stiff_split(model, t + h, _rk4(f, t, X, h), h / 2 if last else h)


def integrate(
    model: SimModel,
    X0: np.ndarray,
    *,
    step: float = STEP,
    divergence_factor: float = 100.0,
    horizon: float | None = None,
    record_every: int = 0,
):
    """Integrate every column of X0 (shape (n, N)) to the horizon.

    Returns ``(X_T, diverged, left_box, record)``; ``record`` is a list of
    ``(t, X)`` every ``record_every`` steps (empty when 0).
    """
    X = np.array(X0, dtype=float)
    if X.ndim != 2 or X.shape[0] != model.box.shape[0]:
        raise ModelError(f"initial states must have shape ({model.box.shape[0]}, N), got {X.shape}")
    T = model.horizon if horizon is None else horizon
    n = round(T / step)
    if n < 1 or not math.isclose(n * step, T, rel_tol=1e-9):
        raise ModelError(f"step {step} does not divide the horizon {T}")
    lo, hi = model.box[:, 0:1], model.box[:, 1:2]
    half = (hi - lo) / 2
    mid = (hi + lo) / 2
    left = np.zeros(X.shape[1], dtype=bool)
    diverged = np.zeros(X.shape[1], dtype=bool)
    record = []
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            X = _step(model, k * step, X, step, first=k == 0, last=k == n - 1)
            dev = np.abs(X - mid)
            bad = ~np.all(np.isfinite(X), axis=0) | np.any(dev > divergence_factor * half, axis=0)
            if bad.any():
                diverged |= bad
                X[:, bad] = np.nan
            left |= np.any(dev > half, axis=0) | diverged
            if record_every and k % record_every == record_every - 1:
                record.append(((k + 1) * step, X.copy()))
    return X, diverged, left, record


def grid_samples(box: np.ndarray, counts: Sequence[int]) -> np.ndarray:
    """Evenly spaced grid over ``box`` ((n, 2) array) with ``counts[i]`` points on
    axis i (1 means the midpoint). Shape (n, prod(counts))."""
    axes = [
        np.linspace(lo, hi, c) if c > 1 else np.array([(lo + hi) / 2])
        for (lo, hi), c in zip(np.asarray(box, float), counts, strict=True)
    ]
    return np.vstack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")])


def random_samples(box: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` uniform samples of ``box`` (reproducible from ``seed``). Shape (dim, n)."""
    box = np.asarray(box, float)
    rng = np.random.default_rng(seed)
    return box[:, :1] + (box[:, 1:] - box[:, :1]) * rng.random((box.shape[0], n))


def monte_carlo(model: SimModel, X0: np.ndarray, *, step: float = STEP) -> MonteCarloResult:
    """Vectorised Monte-Carlo: maximum terminal cost over the columns of X0."""
    t0, c0 = time.perf_counter(), time.process_time()
    XT, diverged, left, _ = integrate(model, X0, step=step)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    cost = np.where(diverged, np.inf, model.cost(np.where(diverged, 0.0, XT)))
    k = int(np.argmax(cost))
    finite = cost[~diverged]
    kept = cost[~left]
    return MonteCarloResult(
        model=model.name,
        n_trajectories=X0.shape[1],
        max_cost=float(cost[k]),
        argmax_initial_state=X0[:, k].copy(),
        max_cost_finite=float(finite.max()) if finite.size else float("nan"),
        max_cost_in_box=float(kept.max()) if kept.size else float("nan"),
        n_diverged=int(diverged.sum()),
        n_left_box=int(left.sum()),
        seconds=seconds,
        cpu_seconds=cpu,
        step=step,
        terminal_states=XT,
        initial_states=np.asarray(X0, float),
    )


@dataclass(frozen=True)
class SpeedComparison:
    """Vectorised Monte-Carlo vs the paper's per-trajectory loop with 1e-4 s steps.

    ``baseline_seconds`` is extrapolated from ``measured_steps`` steps timed on
    ``measured_trajectories`` single trajectories (linear in steps and trajectories).
    All times are process CPU seconds, so that other load on a shared machine
    does not enter the ratio.
    """

    n_trajectories: int
    vectorised_seconds: float
    vectorised_step: float
    baseline_seconds: float
    baseline_step: float
    measured_trajectories: int
    measured_steps: int
    baseline_method: str
    speedup: float
    vectorisation_factor: float  # cost ratio per unit of simulated time at equal step
    vectorised: MonteCarloResult


def compare_with_paper_method(
    model: SimModel,
    X0: np.ndarray,
    *,
    step: float = STEP,
    baseline_step: float = 1e-4,
    baseline_trajectories: int = 2,
    baseline_seconds_of_flight: float = 0.2,
    baseline_method: str = "euler",
) -> SpeedComparison:
    """Time the vectorised Monte-Carlo on X0 and the paper's method on a few
    trajectories for part of the horizon, and extrapolate the latter to all of
    X0 and the whole horizon.

    The paper's method is a Python loop over trajectories, each integrated
    alone with explicit steps of ``baseline_step``: ``baseline_method="euler"``
    (forward Euler, one field evaluation a step: the cheapest explicit method;
    note that with b = Gamma k_w = 24000 1/s it is *unstable* on the W row at
    1e-4 s, b h = 2.4 > 2) or ``"same"`` (this module's stepper).
    """
    if baseline_method not in ("euler", "same"):
        raise ModelError(f"baseline_method={baseline_method!r}; expected 'euler' or 'same'")
    mc = monte_carlo(model, X0, step=step)
    steps = round(baseline_seconds_of_flight / baseline_step)
    k = min(baseline_trajectories, X0.shape[1])
    c0 = time.process_time()
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(k):
            x = X0[:, j : j + 1].astype(float)
            for i in range(steps):
                if baseline_method == "euler":
                    x = x + baseline_step * model.field(i * baseline_step, x)
                else:
                    x = _step(model, i * baseline_step, x, baseline_step, i == 0, i == steps - 1)
    measured = time.process_time() - c0
    per_step = measured / (k * steps)
    full_steps = model.horizon / baseline_step
    baseline_seconds = per_step * full_steps * X0.shape[1]
    return SpeedComparison(
        n_trajectories=X0.shape[1],
        vectorised_seconds=mc.cpu_seconds,
        vectorised_step=step,
        baseline_seconds=baseline_seconds,
        baseline_step=baseline_step,
        measured_trajectories=k,
        measured_steps=steps,
        baseline_method=baseline_method,
        speedup=baseline_seconds / mc.cpu_seconds,
        vectorisation_factor=per_step * X0.shape[1] / (mc.cpu_seconds * step / model.horizon),
        vectorised=mc,
    )


__all__ = [
    "MonteCarloResult",
    "STEP",
    "SimModel",
    "SpeedComparison",
    "compare_with_paper_method",
    "grid_samples",
    "integrate",
    "monte_carlo",
    "random_samples",
]
