"""Barrier and Lyapunov searches: systems known safe, known to leave X, Prajna-Jadbabaie, linear Lyapunov."""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from sosvv.errors import ModelError
from sosvv.model import Box, Cell, Problem, Semialgebraic, State
from sosvv.safety import barrier, lyapunov

t, x, y = sp.symbols("t x y")


def one_d(rate):
    return Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([rate * x])],
                   X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=x**2, name=f"rate{rate}")


def test_safe_system_has_a_barrier():
    b = barrier(one_d(-1.0), 2)
    assert b.found and b.margin > 0.5
    # B(0, .) <= 0 on X0 and B >= eps = 1 on the faces (normalised), checked by sampling
    B = b.polynomial
    z0 = np.column_stack([np.zeros(50), np.linspace(-0.5, 0.5, 50)])
    assert (B(z0) <= 1e-6).all()
    faces = np.column_stack([np.linspace(0, 1, 50), np.ones(50)])
    assert (B(faces) >= 1 - 1e-6).all()


def test_leaving_system_has_no_barrier_and_a_simulated_exit():
    # x' = x from 0.5: x(1) = 0.5 e > 1 leaves X = [-1, 1]
    for d in (1, 2, 3, 4):
        assert not barrier(one_d(1.0), d).found
    sol = solve_ivp(lambda s, z: z, (0, 1), [0.5], rtol=1e-10)
    assert abs(sol.y[0, -1]) > 1


def test_prajna_jadbabaie_barrier():
    f = [y, -x + x**3 / 3 - y]
    p = Problem(states=[State(x), State(y)], time=t, horizon=1.0, cells=[Cell(f)],
                X=Box({x: (-3, 3), y: (-3, 3)}),
                X0=Semialgebraic([0.25 - (x - 1.5) ** 2 - y**2]), terminal_cost=0, name="prajna")
    b = barrier(p, 2, unsafe=Semialgebraic([0.16 - (x + 1) ** 2 - (y + 1) ** 2]), horizon="infinite")
    assert b.found
    # B <= 0 on X0 samples, B > 0 on X_u samples (user units -> normalised z = x / 3)
    th = np.linspace(0, 2 * np.pi, 40)
    r = np.linspace(0, 1, 6)[:, None]
    x0 = np.column_stack([np.zeros(240), ((1.5 + 0.5 * r * np.cos(th)) / 3).ravel(),
                          ((0.5 * r * np.sin(th)) / 3).ravel()])
    xu = np.column_stack([np.zeros(240), ((-1 + 0.4 * r * np.cos(th)) / 3).ravel(),
                          ((-1 + 0.4 * r * np.sin(th)) / 3).ravel()])
    assert (b.polynomial(x0) <= 1e-6).all() and (b.polynomial(xu) >= 1 - 1e-6).all()


def test_linear_lyapunov_matches_lyapunov_equation_class():
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    p = Problem(states=[State(x), State(y)], time=t, horizon=1.0,
                cells=[Cell([A[0, 0] * x + A[0, 1] * y, A[1, 0] * x + A[1, 1] * y])],
                X=Box({x: (-1, 1), y: (-1, 1)}), X0=Box({x: (-0.5, 0.5), y: (-0.5, 0.5)}),
                terminal_cost=0, name="lin")
    L = lyapunov(p, 1)
    assert L.found
    V = L.polynomial
    P = np.zeros((2, 2))
    for e, c in zip(V.exps, V.coefs):
        i = [k - 1 for k in range(1, 3) for _ in range(e[k])]
        if i[0] == i[1]:
            P[i[0], i[0]] = c
        else:
            P[0, 1] = P[1, 0] = c / 2
    # V = z'Pz with P > 0 and A'P + PA < 0: the solution class of the Lyapunov equation
    assert np.linalg.eigvalsh(P).min() > 0
    assert np.linalg.eigvalsh(A.T @ P + P @ A).max() < 0
    # the certified sublevel set {V < c} fits in the box: c <= min over faces of V
    assert 0 < L.level <= min(P[0, 0], P[1, 1]) - np.abs(P[0, 1]) ** 2 / max(P[0, 0], P[1, 1]) + 1e-6


def test_lyapunov_rejects_a_non_equilibrium_centre():
    p = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x + 0.5])],
                X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=0)
    with pytest.raises(ModelError, match="not an equilibrium"):
        lyapunov(p, 1)


def test_infinite_horizon_needs_time_invariant_dynamics():
    p = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x * t])],
                X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=0)
    with pytest.raises(ModelError, match="time-invariant"):
        barrier(p, 2, unsafe=Semialgebraic([0.01 - (x - 0.9) ** 2]), horizon="infinite")


def test_parameter_interval_covers_every_value():
    # x' = -L x with L in [0.4, 1] from x0 in [-1, 1]: max x(1)^2 = exp(-0.8), attained at L = 0.4
    from sosvv.bound import bound

    L = sp.Symbol("Lambda")
    p = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-L * x])],
                X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2,
                parameters={L: (0.4, 1.0)})
    assert p.normalized.nstates == 2
    r = bound(p, 4, margin=None)
    assert r.dual_bound >= np.exp(-0.8) * (1 - 1e-6)
    assert abs(r.dual_bound - np.exp(-0.8)) < 1e-5


def test_validate_refutes_a_system_that_leaves_X():
    from sosvv.verdict import validate

    v = validate(one_d(1.0), (1, 2), samples=20)
    assert v.verdict == "refuted" and v.left_X > 0 and v.counterexample["kind"] == "leaves X"
    # named for what was shown: a simulated exit from the analysis box, not a proof
    assert v.outcome == "leaves-X" and "leaves the analysis box X" in v.outcome_text
    assert v.to_text().splitlines()[0].endswith(v.outcome_text)
    assert v.barrier_order is None
    # the bound alone would have looked fine: it is proved, but only for trajectories that stay in X
    assert v.certified_bound is not None


def test_validate_never_validates_without_a_proved_barrier():
    from sosvv.verdict import validate

    v = validate(one_d(-1.0), (2,), samples=20)
    assert v.verdict in ("validated", "bound only")
    if v.verdict == "validated":
        assert v.barrier_order is not None and any(
            c["kind"] == "barrier_safety" and c["category"] == "proved" for c in v.certificates)
