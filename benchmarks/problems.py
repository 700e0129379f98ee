"""Benchmark problems (shared/reference/solvers.md, "Peer tools on two shared problems").

``cubic4``: x' = A x + q(x) with

    A = [[-0.5, 1, 0, 0], [-1, -0.3, 0.4, 0], [0, 0, -0.4, 1], [0.3, 0, -1, -0.2]]
    q = (0.2 x2 x3, -0.3 x1 x4 - 0.5 x1^3, 0.1 x1 x2 - 0.4 x2^2 x3, -0.2 x3^2 - 0.5 x4^3)

X0 = (0.5, 0, 0, 0) + [-0.1, 0.1]^4, X = [-1.5, 1.5]^4, maximise x1(1)^2, T = 1.
Vector field of degree 3; at order 5 the largest Gram block is 252 and m = 5005.

``cubic3``: its first three states with x4 = 0 (degree 3 still: -0.5 x1^3 and
-0.4 x2^2 x3 remain), X0 = (0.5, 0, 0) + [-0.1, 0.1]^3, X = [-1.5, 1.5]^3.
"""

from __future__ import annotations

import sympy as sp

from sosvv.model import Box, Cell, Problem, State

A4 = [[-0.5, 1, 0, 0], [-1, -0.3, 0.4, 0], [0, 0, -0.4, 1], [0.3, 0, -1, -0.2]]


def cubic(n: int) -> Problem:
    if n not in (3, 4):
        raise ValueError("cubic(n): n is 3 or 4")
    xs = sp.symbols("x1:5")
    t = sp.Symbol("t")
    x1, x2, x3, x4 = xs
    q = [0.2 * x2 * x3, -0.3 * x1 * x4 - 0.5 * x1**3, 0.1 * x1 * x2 - 0.4 * x2**2 * x3,
         -0.2 * x3**2 - 0.5 * x4**3]
    f = [sum(sp.Rational(str(A4[i][j])) * xs[j] for j in range(4)) + q[i] for i in range(4)]
    if n == 3:
        f = [sp.expand(fi.subs(x4, 0)) for fi in f[:3]]
    xs = xs[:n]
    centre = [0.5, 0, 0, 0]
    return Problem(
        states=[State(x) for x in xs], time=t, horizon=1.0, cells=[Cell(f)],
        X=Box({x: (-1.5, 1.5) for x in xs}),
        X0=Box({x: (centre[i] - 0.1, centre[i] + 0.1) for i, x in enumerate(xs)}),
        terminal_cost=xs[0] ** 2, name=f"cubic{n}",
    )


PROBLEMS = {"cubic3": lambda: cubic(3), "cubic4": lambda: cubic(4)}
