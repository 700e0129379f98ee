"""The same SOS program built the way a user of a general tool would build it.

Both builders take sosvv's normalised problem (so the data, the degrees and
the Gram bases are exactly those of :class:`sosvv.relaxation.sos.SOSRelaxation`,
GloptiPoly's convention) and write the three Putinar identities

    gamma - v(0, z)              = s0 + sum_k s_k g_k        on X0
    v(1, z) - phi(z)             = s0 + sum_k s_k g_k        on X
    -(dv/dt + grad v . f)        = s0 + s_t t(1 - t) + sum_k s_k g_k    on [0,1] x X

- :func:`cvxpy_by_hand`: a straightforward per-constraint cvxpy model:
  polynomials as dicts monomial -> list of cvxpy terms, ``b' Q b`` expanded
  entry by entry, one ``==`` constraint per monomial.
- :func:`sumofsquares_model`: the ``SumOfSquares`` package (PyPI, on picos):
  ``poly_variable`` for v and the multipliers, ``add_sos_constraint`` for
  each multiplier and each identity remainder (its documented usage).
"""

from __future__ import annotations

import numpy as np

from sosvv.model import NormalizedProblem
from sosvv.poly import Poly, monomials, tau_window
from sosvv.relaxation.degrees import Degrees


def _sets(prob: NormalizedProblem):
    """[(kind, constraint polys, active variables)] of the three obligations."""
    nv = prob.nvars
    states = list(range(1, nv))
    time_g = tau_window(nv)
    tset = prob.XT if prob.XT is not None else prob.X
    cell = prob.cells[0]
    return [
        ("initial", [g.to_float() for g in prob.X0], states),
        ("terminal", [g.to_float() for g in tset], states),
        ("cell", [time_g] + [g.to_float() for g in prob.X] + [g.to_float() for g in cell.region],
         None),
    ]


# --------------------------------------------------------------- cvxpy by hand
def cvxpy_by_hand(prob: NormalizedProblem, order: int):
    """A per-constraint cvxpy model; returns (problem, gamma variable)."""
    import cvxpy as cp

    if len(prob.cells) != 1:
        raise ValueError("cvxpy_by_hand: one cell only")
    deg = Degrees.for_problem(prob, order)
    nv = prob.nvars
    V = monomials(nv, deg.value_function)
    gamma = cp.Variable(name="gamma")
    cv = cp.Variable(len(V), name="v")
    cons = []
    f = prob.cells[0].dynamics_float
    phi = prob.terminal_cost.to_float()

    def put(P, mono, term):
        P.setdefault(tuple(int(e) for e in mono), []).append(term)

    for kind, gs, active in _sets(prob):
        P: dict = {}
        if kind == "initial":
            put(P, np.zeros(nv), gamma)
            for k, m in enumerate(V):
                if m[0] == 0:
                    put(P, m, -cv[k])
        elif kind == "terminal":
            for k, m in enumerate(V):
                mz = m.copy()
                mz[0] = 0
                put(P, mz, cv[k])
            for e, c in zip(phi.exps, phi.coefs):
                put(P, e, -float(c))
        else:
            for k, m in enumerate(V):
                if m[0] > 0:
                    e = m.copy()
                    e[0] -= 1
                    put(P, e, -float(m[0]) * cv[k])
                for i, fi in enumerate(f):
                    var = i + 1
                    if m[var] == 0:
                        continue
                    e = m.copy()
                    e[var] -= 1
                    for fe, fc in zip(fi.exps, fi.coefs):
                        put(P, e + fe, -float(m[var] * fc) * cv[k])
        # - sum_k s_k g_k with s_k = b' Q_k b, s0 with g = 1
        for g in [None] + list(gs):
            gd = 0 if g is None else g.degree
            bd = deg.gram_degree(gd)
            if bd < 0:
                continue
            basis = monomials(nv, bd, active=active)
            n = len(basis)
            Q = cp.Variable((n, n), PSD=True)
            gp = Poly.constant(1.0, nv) if g is None else g
            for i in range(n):
                for j in range(n):
                    for ge, gc in zip(gp.exps, gp.coefs):
                        put(P, basis[i] + basis[j] + ge, -float(gc) * Q[i, j])
        cons += [sum(terms) == 0 for terms in P.values()]
    return cp.Problem(cp.Minimize(gamma), cons), gamma


# ------------------------------------------------------------ SumOfSquares
def sumofsquares_model(prob: NormalizedProblem, order: int):
    """The SumOfSquares (picos) model; returns (SOSProblem, picos variable of gamma)."""
    import sympy as sp
    from SumOfSquares import SOSProblem, poly_variable

    if len(prob.cells) != 1:
        raise ValueError("sumofsquares_model: one cell only")
    deg = Degrees.for_problem(prob, order)
    syms = sp.symbols(" ".join(prob.variables))
    t, zs = syms[0], list(syms[1:])
    gamma = sp.Symbol("gamma")
    v = poly_variable("v", list(syms), deg.value_function)
    f = [fi.to_sympy(syms) for fi in prob.cells[0].dynamics_float]
    phi = prob.terminal_cost.to_float().to_sympy(syms)
    sos = SOSProblem()
    for kind, gs, active in _sets(prob):
        vars_ = zs if active is not None else list(syms)
        if kind == "initial":
            expr = gamma - v.subs(t, 0)
        elif kind == "terminal":
            expr = v.subs(t, 1) - phi
        else:
            expr = -(sp.diff(v, t) + sum(sp.diff(v, z) * fi for z, fi in zip(zs, f)))
        for k, g in enumerate(gs):
            bd = deg.gram_degree(g.degree)
            if bd < 0:
                continue
            s = poly_variable(f"s_{kind}_{k}", vars_, 2 * bd)
            sos.add_sos_constraint(s, vars_)
            expr = expr - s * g.to_sympy(syms)
        sos.add_sos_constraint(sp.expand(expr), vars_)
    g_var = sos.sym_to_var(gamma)
    sos.set_objective("min", g_var)
    return sos, g_var
