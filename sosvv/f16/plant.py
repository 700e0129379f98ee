"""F-16 short-period plant of the seed paper: Morelli (1998) aerodynamics,
Stevens & Lewis aircraft data, trim and linearisation.

Equations (seed paper eq. ``longitudinal``; Stevens & Lewis with
beta = p = r = phi = 0, constant V_T, thrust along the body x axis)::

    alpha' = (1 + qbar S cbar / (2 m V^2) (Czq cos a - Cxq sin a)) q
             + qbar S / (m V) (Cz0 cos a - Cx0 sin a)
             - T / (m V) sin a + g / V cos(theta - a)
    q'     = qbar S cbar / (2 Jy V) (cbar Cmq + Delta Czq) q
             + qbar S cbar / Jy (Cm0 + (Delta / cbar) Cz0)

with ``Delta = (xcg_ref - xcg) cbar`` (ft) and Morelli's global polynomials
``Cx0(a, de)``, ``Cxq(a)``, ``Cz0(a, de, beta)``, ``Czq(a)``, ``Cm0(a, de)``,
``Cmq(a)`` (angles in rad, ``qhat = q cbar / (2 V)``).

Units: rad, rad/s, s internally, everywhere in sosvv.f16. Numbers the paper
gives in degrees are converted explicitly where they are used (``DEG``).

Every choice the paper leaves open is a field of :class:`F16Options` (see the
field comments and docs/f16-model.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import numpy as np
import scipy.optimize
import sympy as sp

from sosvv.errors import ModelError, UnknownOptionError

DEG = math.pi / 180.0
"""One degree in rad: paper numbers written in degrees are multiplied by this."""

XCG_REF = 0.35
"""Morelli's reference c.g. position (fraction of cbar)."""

# Morelli, ACC 1998, Table of global F-16 polynomial coefficients. Four
# independent public implementations agree on these digits; AeroBench's
# ``n0 = -5.19153`` is a dropped digit (see the reference page).
MORELLI_1998: Mapping[str, tuple[float, ...]] = MappingProxyType(
    {
        "a": (
            -1.943367e-2,
            2.136104e-1,
            -2.903457e-1,
            -3.348641e-3,
            -2.060504e-1,
            6.988016e-1,
            -9.035381e-1,
        ),
        "b": (4.833383e-1, 8.644627, 1.131098e1, -7.422961e1, 6.075776e1),
        "f": (-1.378278e-1, -4.211369, 4.775187, -1.026225e1, 8.399763, -4.354000e-1),
        "g": (-3.054956e1, -4.132305e1, 3.292788e2, -6.848038e2, 4.080244e2),
        "m": (
            -2.029370e-2,
            4.660702e-2,
            -6.012308e-1,
            -8.062977e-2,
            8.320429e-2,
            5.018538e-1,
            6.378864e-1,
            4.226356e-1,
        ),
        "n": (-5.159153, -3.554716, -3.598636e1, 2.247355e2, -4.120991e2, 2.411750e2),
    }
)

COEFFICIENT_SETS: Mapping[str, Mapping[str, tuple[float, ...]]] = MappingProxyType(
    {"morelli1998": MORELLI_1998}
)


@dataclass(frozen=True)
class AircraftData:
    """Stevens & Lewis F-16 data as printed in the seed paper's Table (ft, slug, lbf, s)."""

    mass: float = 636.94  # slug (20490.446 lbf / 32.17)
    wing_area: float = 300.0  # ft^2
    chord: float = 11.32  # ft (cbar)
    inertia_y: float = 55814.0  # slug ft^2
    airspeed: float = 502.0  # ft/s
    gravity: float = 32.17  # ft/s^2


@dataclass(frozen=True)
class F16Options:
    """Every open choice of the seed paper's F-16 model (reference page, choices 1-11).

    Defaults and the reason for each:

    coefficients = "morelli1998"
        (1) Morelli's global polynomials, the paper's cited source; regression-tested digits.
    xcg = 0.35
        (2) c.g. at Morelli's reference, Delta = 0: the reading under which the
        paper's LQR gains K1 are reproduced by a diagonal Q (reference page).
    gravity_theta = "zero"
        (3) theta = 0 as the paper states ("theta ~ 0"); "alpha" gives level flight
        (theta = alpha, gravity term constant g/V).
    lambda_scales = "deviation"
        (4) Lambda multiplies the deviation command, de = de_trim + Lambda (u + d), so
        the origin stays an equilibrium of cases 1-2 (paper: B Lambda (u + d)).
    elevator = "full"
        (7) Morelli's full polynomial in de (the paper's "polynomial model"); "linear"
        keeps only the terms of Cx0, Cz0, Cm0 up to first order in (de - de_trim).
    elevator_limit = 25 deg
        (7) Saturation |de| <= 25 deg (Morelli's fitted range) applied in the full
        model used for simulation; None disables it. Without it 66/121 LQR
        trajectories of case 1 diverge (de^3 reverses the control effectiveness).
        The polynomial (fitted) model sees the saturation only through its fit.
    qbar = 299.0027
        (10) lbf/ft^2 as printed in the paper (implies rho = 0.0023730 slug/ft^3).
    thrust = 8000.0
        (10) lbf, fixed as printed (about 4.6x what level flight needs here).
    trig = "exact"
        (10) sin/cos exact in the full model used for simulation; "taylor" replaces
        them by Taylor polynomials about alpha = 0 of order ``taylor_order``.
    taylor_order = 5
        (10) sin to alpha^5, cos to alpha^6 when trig = "taylor" (max error 2.1e-6
        on |alpha| <= 30 deg).
    mrac_units = "deg"
        (5) The adaptive law's numbers (Gamma = 2000, k_e = 0.001, the W box +-30)
        are read as acting on degree-valued signals: the quasi-steady weight then
        has the size of the paper's W box; in rad it would be ~1e-3 of it.
    disturbance_amplitude = 1 deg
        (11) d = 1 in Lambda (u + 1) read as 1 deg of elevator (1 rad = 57 deg would be
        beyond Morelli's fitted range and the elevator limit).
    disturbance_halfwidth = 0.0233
        (11) rad, the alpha units of the paper's boxes (pi/180 factors).
    sideslip = (15.0, 0.1)
        case 3 beta = 15 alpha + 0.1, rad, alpha the model's (deviation) state.
    """

    coefficients: str = "morelli1998"
    xcg: float = XCG_REF
    gravity_theta: str = "zero"
    lambda_scales: str = "deviation"
    elevator: str = "full"
    elevator_limit: float | None = 25.0 * DEG
    qbar: float = 299.0027
    thrust: float = 8000.0
    trig: str = "exact"
    taylor_order: int = 5
    mrac_units: str = "deg"
    disturbance_amplitude: float = 1.0 * DEG
    disturbance_halfwidth: float = 0.0233
    sideslip: tuple[float, float] = (15.0, 0.1)
    aircraft: AircraftData = AircraftData()

    _CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "coefficients": tuple(COEFFICIENT_SETS),
        "gravity_theta": ("zero", "alpha"),
        "lambda_scales": ("deviation", "total"),
        "elevator": ("full", "linear"),
        "trig": ("exact", "taylor"),
        "mrac_units": ("deg", "rad"),
    }

    def __post_init__(self) -> None:
        for name, allowed in self._CHOICES.items():
            if getattr(self, name) not in allowed:
                raise UnknownOptionError(
                    f"F16Options.{name}={getattr(self, name)!r}; expected one of {allowed}"
                )
        if self.taylor_order < 1:
            raise ModelError(f"F16Options.taylor_order={self.taylor_order} must be >= 1")
        if self.elevator_limit is not None and not self.elevator_limit > 0:
            raise ModelError(f"F16Options.elevator_limit={self.elevator_limit} must be > 0")

    def replace(self, **changes: object) -> F16Options:
        """A copy with some fields changed (unknown names raise TypeError)."""
        return dataclasses.replace(self, **changes)


DEFAULT_OPTIONS = F16Options()
"""The documented defaults (a frozen value, safe as a default argument)."""


# ---------------------------------------------------------------------------
# Aerodynamics (generic in the "backend": sympy expressions or numpy arrays).


def _horner(c: tuple[float, ...], x):
    acc = 0 * x + c[-1]
    for ck in reversed(c[:-1]):
        acc = acc * x + ck
    return acc


def aero_coefficients(alpha, de, beta, coefficients: Mapping[str, tuple[float, ...]]):
    """Morelli's six coefficients (Cx0, Cxq, Cz0, Czq, Cm0, Cmq) at (alpha, de, beta), rad.

    ``Cz0 = (f0 + ... + f4 a^4)(1 - beta^2) + f5 de``; the others are as printed
    on the reference page. Works on floats, numpy arrays and sympy expressions.
    """
    a, b, f, g, m, n = (coefficients[k] for k in "abfgmn")
    cx0 = (
        a[0]
        + a[1] * alpha
        + a[2] * de**2
        + a[3] * de
        + a[4] * alpha * de
        + a[5] * alpha**2
        + a[6] * alpha**3
    )
    cxq = _horner(b, alpha)
    cz0 = _horner(f[:5], alpha) * (1 - beta**2) + f[5] * de
    czq = _horner(g, alpha)
    cm0 = (
        m[0]
        + m[1] * alpha
        + m[2] * de
        + m[3] * alpha * de
        + m[4] * de**2
        + m[5] * alpha**2 * de
        + m[6] * de**3
        + m[7] * alpha * de**2
    )
    cmq = _horner(n, alpha)
    return cx0, cxq, cz0, czq, cm0, cmq


def _trig(x, opts: F16Options, backend):
    if opts.trig == "exact":
        return backend.sin(x), backend.cos(x)
    k = opts.taylor_order
    s = sum((-1) ** j * x ** (2 * j + 1) / math.factorial(2 * j + 1) for j in range((k + 1) // 2))
    c = sum((-1) ** j * x ** (2 * j) / math.factorial(2 * j) for j in range(k // 2 + 2))
    return s, c


class SympyBackend:
    """sin/cos for sympy expressions (the symbolic evaluation of the equations)."""

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)


class NumpyBackend:
    """sin/cos for floats and numpy arrays (vectorised simulation)."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)


def short_period_rates(alpha, q, de, beta, opts: F16Options, *, backend=NumpyBackend, de_trim=None):
    """(alpha', q') of the paper's equations at absolute alpha (rad), q (rad/s), de (rad).

    ``beta`` is the sideslip (rad) entering Cz0 only. With ``opts.elevator ==
    "linear"`` the de-dependence of Cx0, Cz0, Cm0 is replaced by its first-order
    expansion about ``de_trim`` (required then).
    """
    ac = opts.aircraft
    coeffs = COEFFICIENT_SETS[opts.coefficients]
    if opts.elevator == "linear":
        if de_trim is None:
            raise ModelError("elevator='linear' needs de_trim")
        c0 = aero_coefficients(alpha, de_trim, beta, coeffs)
        # Exact first derivative in de of the Morelli polynomials at de_trim.
        a, _b, f, _g, m, _n = (coeffs[k] for k in "abfgmn")
        dcx = 2 * a[2] * de_trim + a[3] + a[4] * alpha
        dcz = f[5]
        dcm = (
            m[2]
            + m[3] * alpha
            + 2 * m[4] * de_trim
            + m[5] * alpha**2
            + 3 * m[6] * de_trim**2
            + 2 * m[7] * alpha * de_trim
        )
        dd = de - de_trim
        cx0, cxq, cz0, czq, cm0, cmq = (
            c0[0] + dcx * dd,
            c0[1],
            c0[2] + dcz * dd,
            c0[3],
            c0[4] + dcm * dd,
            c0[5],
        )
    else:
        cx0, cxq, cz0, czq, cm0, cmq = aero_coefficients(alpha, de, beta, coeffs)
    sa, ca = _trig(alpha, opts, backend)
    qbs = opts.qbar * ac.wing_area
    V, mass, cbar = ac.airspeed, ac.mass, ac.chord
    delta = (XCG_REF - opts.xcg) * cbar
    if opts.gravity_theta == "zero":
        grav = ac.gravity / V * ca  # cos(0 - alpha)
    else:
        grav = ac.gravity / V + 0 * alpha  # theta = alpha: cos(0) = 1
    alpha_dot = (
        (1 + qbs * cbar / (2 * mass * V**2) * (czq * ca - cxq * sa)) * q
        + qbs / (mass * V) * (cz0 * ca - cx0 * sa)
        - opts.thrust / (mass * V) * sa
        + grav
    )
    q_dot = qbs * cbar / (2 * ac.inertia_y * V) * (
        cbar * cmq + delta * czq
    ) * q + qbs * cbar / ac.inertia_y * (cm0 + delta / cbar * cz0)
    return alpha_dot, q_dot


# ---------------------------------------------------------------------------
# Trim and linearisation.


@dataclass(frozen=True)
class Trim:
    """Trim point (q = 0, alpha' = q' = 0, beta = 0), rad; ``residual`` = max |(alpha', q')|."""

    alpha: float
    elevator: float
    residual: float
    options: F16Options


def trim(opts: F16Options = DEFAULT_OPTIONS) -> Trim:
    """Solve alpha'(a, 0, de) = q'(a, 0, de) = 0 for (a, de) near level flight.

    Newton's method on the 2x2 system from scipy's hybrid solver, then polished
    with exact (sympy) Jacobian Newton steps until the residual is < 1e-13.
    """

    def res(z):
        a, d = z
        r = short_period_rates(a, 0.0, d, 0.0, opts, de_trim=d)
        return np.array([float(r[0]), float(r[1])])

    sol = scipy.optimize.root(res, x0=[0.02, -0.03], method="hybr", tol=1e-12)
    if np.max(np.abs(res(sol.x))) > 1e-8:
        raise ModelError(f"trim did not converge: {sol.message}")
    z = np.array(sol.x, dtype=float)
    for _ in range(5):  # Newton polish with a central-difference Jacobian
        r = res(z)
        if np.max(np.abs(r)) < 1e-14:
            break
        h = 1e-7
        J = np.column_stack([(res(z + h * e) - res(z - h * e)) / (2 * h) for e in np.eye(2)])
        z = z - np.linalg.solve(J, r)
    residual = float(np.max(np.abs(res(z))))
    return Trim(alpha=float(z[0]), elevator=float(z[1]), residual=residual, options=opts)


@dataclass(frozen=True)
class Linearisation:
    """``(alpha', q') ~ A (alpha - a0, q) + B (de - de0)`` at the trim point, rad."""

    A: np.ndarray
    B: np.ndarray
    trim: Trim


def linearise(opts: F16Options = DEFAULT_OPTIONS, tr: Trim | None = None) -> Linearisation:
    """Exact Jacobian (sympy differentiation of the equations) at the trim point."""
    tr = trim(opts) if tr is None else tr
    a, q, d = sp.symbols("a q d")
    ad, qd = short_period_rates(a, q, d, 0, opts, backend=SympyBackend, de_trim=tr.elevator)
    at = {a: tr.alpha, q: 0.0, d: tr.elevator}
    A = np.array([[float(sp.diff(e, v).subs(at)) for v in (a, q)] for e in (ad, qd)])
    B = np.array([float(sp.diff(e, d).subs(at)) for e in (ad, qd)])
    return Linearisation(A=A, B=B, trim=tr)
