"""LQR baseline with integral action and the paper's MRAC augmentation.

State (deviation variables about trim, rad): ``x = (e_int, alpha, q)`` with
``alpha`` the deviation of the angle of attack from ``alpha_trim``, ``q`` the
pitch rate (q_trim = 0) and ``e_int' = alpha - r``. Extended linear model at
trim: ``A_ext = [[0, 1, 0], [0, A]]``, ``B_ext = [0; B]``, ``B_r = [-1, 0, 0]``.

Control: ``u = -K1 x + u_a``; the elevator is ``de = de_trim + Lambda (u + d)``
(``F16Options.lambda_scales = "deviation"``) or ``de = Lambda (de_trim + u + d)``
("total"), clipped to ``+-elevator_limit`` in the full model.

MRAC (seed paper eq. dWmrel, Phi(x) = x, Gamma = diag(0, gamma, 0), so only the
alpha weight ``W`` moves and ``u_a = -W alpha``)::

    W' = gamma (c^2 alpha s + sigma k_w W - k_e c^2 s^2 W),   s = (x - x_r)' P B

with ``Phi_x Phi_x' = I`` (the recovery term is a constant leakage),
``sigma = -1`` (damping; the printed ``+`` is positive feedback on W) and
``c = 180/pi`` when the law acts on degree-valued signals
(``F16Options.mrac_units = "deg"``), ``c = 1`` for rad. The other two weights
stay at W(0); with W(0) = 0 (the paper's choice) they are dropped.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import sympy as sp

from sosvv.errors import ModelError
from sosvv.f16.plant import (
    DEFAULT_OPTIONS,
    DEG,
    F16Options,
    Linearisation,
    NumpyBackend,
    SympyBackend,
    linearise,
    short_period_rates,
)

K1_PAPER = np.array([-10.0000, -10.8756, -6.0565])
"""Baseline LQR gains of the paper (from Lavretsky & Wise)."""

LYAPUNOV_WEIGHT = np.diag([0.1, 100.0, 100.0])
"""R in 0 = A_r' P + P A_r + R (the paper's "Q = diag(0.1, 100, 100)")."""

T_SYM = sp.Symbol("t")
E_SYM, ALPHA_SYM, Q_SYM, W_SYM = sp.symbols("e_int alpha q W")


@dataclass(frozen=True)
class Baseline:
    """The LQR baseline: ``A_r = A_ext - B_ext K1`` (must be Hurwitz)."""

    K1: np.ndarray
    A_ext: np.ndarray
    B_ext: np.ndarray
    B_r: np.ndarray
    A_r: np.ndarray
    linearisation: Linearisation

    @property
    def eigenvalues(self) -> np.ndarray:
        """The eigenvalues of the reference model's A_r."""
        return np.linalg.eigvals(self.A_r)


def baseline(opts: F16Options = DEFAULT_OPTIONS, K1: Sequence[float] = K1_PAPER) -> Baseline:
    """Extended linearisation and reference matrix ``A_r = A_ext - B_ext K1``.

    Raises ModelError when A_r is not Hurwitz (the reference model would be unstable).
    """
    lin = linearise(opts)
    A_ext = np.zeros((3, 3))
    A_ext[0, 1] = 1.0
    A_ext[1:, 1:] = lin.A
    B_ext = np.concatenate([[0.0], lin.B])
    K = np.asarray(K1, dtype=float)
    A_r = A_ext - np.outer(B_ext, K)
    if not np.all(np.linalg.eigvals(A_r).real < 0):
        raise ModelError(f"A_r = A_ext - B_ext K1 is not Hurwitz: {np.linalg.eigvals(A_r)}")
    return Baseline(
        K1=K, A_ext=A_ext, B_ext=B_ext, B_r=np.array([-1.0, 0.0, 0.0]), A_r=A_r, linearisation=lin
    )


@dataclass(frozen=True)
class MRACLaw:
    """Simplified adaptive law (eq. dWmrel) with one weight; see the module docstring."""

    gamma: float = 2000.0
    k_e: float = 0.001
    k_w: float = 12.0
    recovery_sign: float = -1.0
    P: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    PB: np.ndarray = field(default_factory=lambda: np.zeros(3))
    signal_scale: float = 1.0  # c: 180/pi when the law sees degrees

    def rate(self, alpha, s, W):
        """``W'`` for alpha-deviation ``alpha``, ``s = e' P B`` and weight ``W`` (any backend)."""
        c2 = self.signal_scale**2
        return self.gamma * (
            c2 * alpha * s + self.recovery_sign * self.k_w * W - self.k_e * c2 * s**2 * W
        )


def mrac_law(
    base: Baseline,
    opts: F16Options = DEFAULT_OPTIONS,
    *,
    gamma: float = 2000.0,
    k_e: float = 0.001,
    k_w: float = 12.0,
    recovery_sign: float = -1.0,
    weight: np.ndarray = LYAPUNOV_WEIGHT,
) -> MRACLaw:
    """P from ``A_r' P + P A_r + weight = 0`` and the law's constants.

    ``recovery_sign`` is the sign of the adaptive-loop-recovery term: -1 damps W
    (default: the likely intent), +1 is the sign as printed in the paper.
    """
    if recovery_sign not in (-1.0, 1.0, -1, 1):
        raise ModelError(f"recovery_sign={recovery_sign} must be +1 or -1")
    P = scipy.linalg.solve_continuous_lyapunov(base.A_r.T, -weight)
    scale = 180.0 / np.pi if opts.mrac_units == "deg" else 1.0
    return MRACLaw(
        gamma=gamma,
        k_e=k_e,
        k_w=k_w,
        recovery_sign=float(recovery_sign),
        P=P,
        PB=P @ base.B_ext,
        signal_scale=scale,
    )


@dataclass(frozen=True)
class Scenario:
    """Flight condition of one case: command r (rad, on the alpha deviation),
    effectiveness Lambda, matched disturbance on/off, sideslip beta = k alpha + b on/off."""

    command: float = 0.0
    effectiveness: float = 1.0
    disturbance: bool = False
    sideslip: bool = False


def reference_state(base: Baseline, r: float) -> Callable[[float], np.ndarray]:
    """Exact ``x_r(t)`` of ``x_r' = A_r x_r + B_r r``, ``x_r(0) = 0``:
    ``x_r(t) = V diag((exp(l t) - 1) / l) V^-1 B_r r`` (A_r diagonalisable)."""
    lam, V = np.linalg.eig(base.A_r)
    w = np.linalg.solve(V, base.B_r * r)

    def x_r(t: float) -> np.ndarray:
        return np.real(V @ (np.expm1(lam * t) / lam * w))

    return x_r


def elevator_clip(opts: F16Options, backend: str | None) -> Callable:
    """Saturation ``de -> min(max(de, -limit), limit)`` (identity when ``backend`` is
    None or there is no limit); backend "numpy" or "sympy" (Min/Max, not polynomial)."""
    lim = opts.elevator_limit
    if backend is None or lim is None:
        return lambda v: v
    if backend == "numpy":
        return lambda v: np.clip(v, -lim, lim)
    return lambda v: sp.Min(sp.Max(v, -lim), lim)


@dataclass(frozen=True)
class ClosedLoop:
    """Closed loop of one scenario and controller ("lqr" or "mrac").

    ``field`` is generic in the backend; ``sympy_field`` gives expressions in
    (t, e_int, alpha, q[, W]) and ``numpy_field`` evaluates many states at once.
    """

    options: F16Options
    base: Baseline
    scenario: Scenario
    law: MRACLaw | None

    @property
    def controller(self) -> str:
        """``lqr`` or ``mrac``."""
        return "lqr" if self.law is None else "mrac"

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        """The state symbols: (e_int, alpha, q) and W for MRAC."""
        s = (E_SYM, ALPHA_SYM, Q_SYM)
        return s if self.law is None else s + (W_SYM,)

    def elevator(self, x, W, d, *, clip):
        """Total elevator (rad) for deviation state x, weight W, disturbance d."""
        tr = self.base.linearisation.trim
        u = -(self.base.K1[0] * x[0] + self.base.K1[1] * x[1] + self.base.K1[2] * x[2])
        if self.law is not None:
            u = u - W * x[1]
        lam = self.scenario.effectiveness
        if self.options.lambda_scales == "deviation":
            de = tr.elevator + lam * (u + d)
        else:
            de = lam * (tr.elevator + u + d)
        return clip(de)

    def field(self, t, x, W, d, x_ref, *, backend, clip):
        """Rows (e_int', alpha', q'[, W']) at deviation state x (rad), weight W,
        disturbance d (rad of command) and reference state x_ref (3 entries)."""
        opts, tr = self.options, self.base.linearisation.trim
        de = self.elevator(x, W, d, clip=clip)
        k_b, b0 = opts.sideslip
        beta = k_b * x[1] + b0 if self.scenario.sideslip else 0 * x[1]
        ad, qd = short_period_rates(
            tr.alpha + x[1], x[2], de, beta, opts, backend=backend, de_trim=tr.elevator
        )
        rows = [x[1] - self.scenario.command, ad, qd]
        if self.law is not None:
            pb = self.law.PB
            s = sum(pb[i] * (x[i] - x_ref[i]) for i in range(3))
            rows.append(self.law.rate(x[1], s, W))
        return rows

    # -- sympy -----------------------------------------------------------
    def sympy_field(
        self,
        *,
        disturbance_on: bool = False,
        x_ref: Sequence[sp.Expr] | None = None,
        saturate: bool = True,
    ) -> list[sp.Expr]:
        """The vector field as sympy expressions; saturation as Min/Max when on."""
        clip = elevator_clip(self.options, "sympy" if saturate else None)
        d = self.options.disturbance_amplitude if disturbance_on else 0
        x_ref = [0, 0, 0] if x_ref is None else list(x_ref)
        W = W_SYM if self.law is not None else 0
        return [
            sp.sympify(r)
            for r in self.field(
                T_SYM, (E_SYM, ALPHA_SYM, Q_SYM), W, d, x_ref, backend=SympyBackend, clip=clip
            )
        ]

    # -- numpy -----------------------------------------------------------
    def numpy_field(self, *, saturate: bool = True) -> Callable[[float, np.ndarray], np.ndarray]:
        """``f(t, X)`` with X of shape (n, N): the full model for simulation.

        Disturbance d = amplitude where |alpha| <= halfwidth (case 2); the
        reference x_r(t) exact (case 3).
        """
        clip = elevator_clip(self.options, "numpy" if saturate else None)
        amp, hw = self.options.disturbance_amplitude, self.options.disturbance_halfwidth
        x_r = reference_state(self.base, self.scenario.command)
        need_ref = self.law is not None and self.scenario.command != 0.0
        dist = self.scenario.disturbance

        def f(t: float, X: np.ndarray) -> np.ndarray:
            x = X[:3]
            W = X[3] if self.law is not None else 0.0
            d = np.where(np.abs(x[1]) <= hw, amp, 0.0) if dist else 0.0
            ref = x_r(t) if need_ref else (0.0, 0.0, 0.0)
            rows = self.field(t, x, W, d, ref, backend=NumpyBackend, clip=clip)
            return np.array([np.broadcast_to(r, X.shape[1:]) for r in rows])

        return f


def closed_loop(
    controller: str,
    scenario: Scenario = Scenario(),
    opts: F16Options = DEFAULT_OPTIONS,
    **law_kwargs,
) -> ClosedLoop:
    """Build the closed loop for ``controller`` in {"lqr", "mrac"}."""
    if controller not in ("lqr", "mrac"):
        raise ModelError(f"controller={controller!r}; expected 'lqr' or 'mrac'")
    base = baseline(opts)
    law = mrac_law(base, opts, **law_kwargs) if controller == "mrac" else None
    if controller == "lqr" and law_kwargs:
        raise ModelError(f"MRAC parameters given for the LQR controller: {sorted(law_kwargs)}")
    return ClosedLoop(options=opts, base=base, scenario=scenario, law=law)


__all__ = [
    "DEG",
    "K1_PAPER",
    "LYAPUNOV_WEIGHT",
    "Baseline",
    "ClosedLoop",
    "MRACLaw",
    "Scenario",
    "baseline",
    "closed_loop",
    "elevator_clip",
    "mrac_law",
    "reference_state",
]
