"""Degree bookkeeping of the order-d relaxation, in GloptiPoly's convention.

- every identity (and every moment) has degree <= 2d;
- Gram bases have degree d; a Putinar multiplier of g has a Gram basis of
  degree d - ceil(deg g / 2), i.e. the multiplier has degree 2d - deg g
  rounded down to even;
- v(t, x) has the highest degree keeping the Liouville identities within 2d:
  deg v = min(2d, 2d + 1 - deg f), deg f = max over cells and components.
  deg v = 0 is allowed (GloptiPoly does the same): v is a constant and the
  bound is max phi over X (XT) — the paper's order-1 entries are exactly that.

That uniform rule is the default (``v_degree="uniform"``). ``v_degree="lie"``
(:func:`value_basis`) is a *different, tighter program* at the same order: v
holds every monomial t^k z^a of degree <= 2d whose Lie derivative stays within
degree 2d, i.e. k + |a| - 1 + deg f_i <= 2d for every state i with a_i > 0
(deg f_i: the largest degree of the i-th component over the cells). The
identities, moments and Gram bases are the same; only v (and, on the moment
side, the test functions of the Liouville equalities) grows. Its bound is <= the
uniform one; GloptiPoly, SOSTOOLS and YALMIP use the uniform rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OrderError, UnknownOptionError

V_DEGREE_RULES = ("uniform", "lie")


@dataclass(frozen=True)
class Degrees:
    """The degrees of the order-d relaxation (see the module docstring)."""
    order: int
    identity: int
    value_function: int
    dynamics: int

    @staticmethod
    def for_problem(prob, order: int) -> "Degrees":
        """The degrees at ``order``: identity 2d, value function
        ``min(2d, 2d + 1 - deg f)``; a typed error when the order is too low."""
        if not isinstance(order, int) or isinstance(order, bool) or order < 1:
            raise OrderError(f"relaxation order must be an integer >= 1, got {order!r}")
        df = max(prob.max_dynamics_degree, 0)
        dv = min(2 * order, 2 * order + 1 - df)
        if dv < 0:
            raise OrderError(
                f"{prob.name}: order {order} is too low for dynamics of degree {df}: "
                f"v would have degree {dv} (need 2d + 1 - deg f >= 0, so d >= {max(1, df // 2)})"
            )
        phi_deg = prob.terminal_cost.to_float().degree
        if phi_deg > 2 * order:
            raise OrderError(
                f"{prob.name}: order {order} is too low for a terminal cost of degree {phi_deg}"
            )
        for c in prob.cells:
            hd = c.running_cost.to_float().degree
            if hd > 2 * order:
                raise OrderError(
                    f"{prob.name}: order {order} is too low for a running cost of degree {hd}"
                )
        return Degrees(order=order, identity=2 * order, value_function=dv, dynamics=df)

    def gram_degree(self, gdeg: int) -> int:
        """Gram basis degree of the multiplier of a constraint of degree ``gdeg``."""
        return gram_degree(self.order, gdeg)


def gram_degree(order: int, gdeg: int) -> int:
    """``d - ceil(deg g / 2)``: the Gram basis degree of the Putinar multiplier of a
    constraint of degree ``gdeg`` at order d (negative: no multiplier fits)."""
    return order - (gdeg + 1) // 2


def value_basis(prob, deg: Degrees, rule: str = "uniform") -> np.ndarray:
    """Exponents (t first) of v's monomials under ``rule`` (see the module docstring)."""
    from ..poly import monomials

    if rule not in V_DEGREE_RULES:
        raise UnknownOptionError(f"v_degree must be one of {list(V_DEGREE_RULES)}, got {rule!r}")
    nv = prob.nvars
    if rule == "uniform":
        return monomials(nv, deg.value_function)
    d2 = deg.identity
    E = monomials(nv, d2)
    # degree of the i-th component over the cells (a model-error vertex adds a constant: >= 0)
    df = np.full(nv - 1, -1, dtype=np.int64)
    for c in prob.cells:
        eps = c.model_error or [0.0] * (nv - 1)
        for i, p in enumerate(c.dynamics_float):
            df[i] = max(df[i], p.degree, 0 if eps[i] > 0 else -1)
    tot = E.sum(axis=1)
    ok = np.ones(len(E), dtype=bool)
    for i in range(nv - 1):
        if df[i] < 0:  # f_i == 0 in every cell: d v / d z_i never enters
            continue
        ok &= (E[:, 1 + i] == 0) | (tot - 1 + df[i] <= d2)
    return E[ok]
