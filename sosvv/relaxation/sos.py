"""The dual SOS relaxation of order d: polynomial value functions.

For the normalised problem (tau in [0, 1], z in X, see :mod:`sosvv.model`)
find v(tau, z) and gamma minimising gamma subject to, in Putinar form,

    gamma - v(0, z)                = s0 + sum_k s_k g_k          (g_k in X0)   "initial"
    v(1, z) - phi(z)               = s0 + sum_k s_k g_k          (XT, else X)  "terminal"
    -(dv/dtau + grad v . f_j) - h_j = s0 + s_t tau(1 - tau)
                                     + sum_k s_k g_k             (X, cell j)   "cell j"

For a cell with a non-polynomial row (:mod:`sosvv.nonpoly`), f_j is the
polynomial model and the true field is f_j + w with |w_i| <= eps_i: the cell
identity is imposed once per vertex sigma of W = prod [-eps_i, eps_i], with
f_j + sigma eps in place of f_j ("cell j w+-..."). The condition is affine in
w, so the vertices give it on all of W. (This vertex form needs no new
unknowns and keeps the checker's cell derivation as it is, with a shifted
field; its cost is 2^m identities for the m rows with eps_i > 0, which is 2
for a pendulum-like system with one non-polynomial row.)

with every s = b^T Q b, Q PSD. Then every trajectory from X0 that stays in X
satisfies phi(z(1)) + int h <= v(0, z(0)) <= gamma (the dual of the
piecewise occupation-measure LP, eq. ``pwise_measure`` of the seed paper).

Each identity is matched coefficient by coefficient: one row per monomial of
degree <= 2d, i.e. one row per moment of the measure dual to that obligation
(mu_0, mu_T, mu_j), so the conic dual variables are the moments.

Columns: ``[gamma, v coefficients, Gram blocks (svec) ...]``; rows: initial,
terminal, then the cells (each robust cell's vertices in turn). The identities
are assembled by the one assembler, :class:`~sosvv.relaxation.generic.GenericSOS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..conic import smat
from ..model import NormalizedProblem
from ..poly import Poly, monomials, tau_window
from ..nonpoly import vertex_label, vertices
from .degrees import Degrees, value_basis
from .generic import (GenericSOS, GramTerm, Identity, Unknown, field_at_vertex, image_fix,
                      image_identity, image_lie, multipliers_for)


# One SOS term ``s g`` of an obligation (``constraint`` as in the file format: None
# for s0, {"set": "X0", "index": k}, {"set": "time"}, ...; ``block`` its PSD block)
# and one obligation (``name``, ``kind`` "initial" | "terminal" | "cell", ``cell``,
# ``rows``, ``row_offset``, ``multipliers``, ``vertex``): the values of the one assembler
Multiplier = GramTerm
Obligation = Identity


@dataclass(frozen=True, eq=False)
class SOSSolution:
    """What a solve of the SOS program means as polynomials and Gram matrices."""

    gamma: float
    value_function: Poly
    grams: list  # per obligation: list of (Multiplier, Q full matrix)
    obligations: tuple[Obligation, ...]
    x: np.ndarray


class SOSRelaxation(GenericSOS):
    """Build the order-``order`` SOS program for a :class:`NormalizedProblem`.

    The obligations are identities over the unknowns gamma (column 0) and v
    (columns 1..), assembled by :class:`~sosvv.relaxation.generic.GenericSOS`.
    Attributes: ``program`` (:class:`ConicProgram`), ``degrees``, ``v_basis``,
    ``obligations``; :meth:`recover` maps a primal vector to an
    :class:`SOSSolution`, :meth:`moments` maps a dual vector to moments.
    """

    GAMMA = 0

    def __init__(self, prob: NormalizedProblem, order: int, v_degree: str = "uniform"):
        self.problem = prob
        self.degrees = deg = Degrees.for_problem(prob, order)
        self.v_degree = v_degree
        nv = prob.nvars
        state_vars = list(range(1, nv))
        # v's monomials: the uniform rule deg v <= 2d + 1 - deg f (GloptiPoly's, default) or
        # "lie" (every monomial whose Lie derivative stays within 2d; degrees.value_basis)
        self.v_basis = value_basis(prob, deg, v_degree)
        d2 = deg.identity
        x_rows = monomials(nv, d2, active=state_vars)
        tx_rows = monomials(nv, d2)
        gamma = Unknown("gamma", np.zeros((1, nv), dtype=np.int64))
        v = Unknown("v", self.v_basis)

        def mults(sets, active):
            # (label, g) of s0 and of every constraint of the named sets, by the one rule
            gs = [(None, None)] + [({"set": name, "index": k}, g.to_float())
                                   for name, polys in sets for k, g in enumerate(polys)]
            return tuple(multipliers_for(gs, deg.order, nv, active))

        ids = []
        # initial: gamma * 1 - v(0, z)
        ids.append(Identity("initial", "initial", x_rows,
                            [image_identity(gamma), image_fix(v, 0, 0.0, -1.0)], None,
                            mults([("X0", prob.X0)], state_vars), {"cell": None}))
        # terminal: v(1, z) - phi  (phi moves to b)
        tset, tname = (prob.XT, "XT") if prob.XT is not None else (prob.X, "X")
        ids.append(Identity("terminal", "terminal", x_rows, [image_fix(v, 0, 1.0)],
                            -prob.terminal_cost.to_float(), mults([(tname, tset)], state_vars),
                            {"cell": None}))
        # cells: -(dv/dtau + sum_i dv/dz_i f_i) - h  (h moves to b), once per model-error vertex
        time_g = (({"set": "time"}, tau_window(nv)),)
        for j, cell in enumerate(prob.cells):
            for vx in vertices(cell.model_error):
                name = f"cell {j}" if vx is None else f"cell {j} w{vertex_label(vx)}"
                h = cell.running_cost.to_float()
                if not self.v_basis.any() and h.is_zero():
                    # Facial reduction of a trivial identity: with v constant and h = 0 the cell
                    # identity is 0 = 0, and every Gram matrix in it would be forced to zero (no
                    # interior point, so no certificate could pass a PSD check). No rows, no blocks.
                    ids.append(Identity(name, "cell", tx_rows[:0], [], None, (),
                                        {"cell": j, "vertex": vx}))
                    continue
                gs = ([(None, None)] + list(time_g)
                      + [({"set": "X", "index": k}, g.to_float()) for k, g in enumerate(prob.X)]
                      + [({"set": "region", "index": k}, g.to_float())
                         for k, g in enumerate(cell.region)])
                ids.append(Identity(name, "cell", tx_rows,
                                    [image_lie(v, field_at_vertex(cell, vx), 0, -1.0)],
                                    None if h.is_zero() else -h,
                                    tuple(multipliers_for(gs, deg.order, nv, None)),
                                    {"cell": j, "vertex": vx}))
        meta = {"kind": "sos", "problem": prob.name, "order": deg.order, "v_degree": v_degree}
        super().__init__(nv, [gamma, v], ids, {("gamma", 0): 1.0}, d2 + 2, meta)
        self.obligations = self.identities

    # ------------------------------------------------------------------
    def recover(self, x: np.ndarray) -> SOSSolution:
        """gamma, v and the Gram matrices of a primal solution x."""
        x = np.asarray(x, dtype=float)
        return SOSSolution(float(x[self.GAMMA]), self.unknown_poly(x, "v"), self.grams(x),
                           self.obligations, x)

    def moments(self, y: np.ndarray) -> dict:
        """Dual vector -> moments of each measure, keyed by obligation name."""
        return {ob.name: (ob.rows, np.asarray(y)[ob.row_offset : ob.row_offset + len(ob.rows)])
                for ob in self.obligations}


def gram_min_eigenvalues(sol: SOSSolution) -> list[float]:
    """The smallest eigenvalue of every Gram block of a solution (floats)."""
    return [float(np.linalg.eigvalsh(Q)[0]) if Q.size else 0.0 for ob in sol.grams for _, Q in ob]


__all__ = ["SOSRelaxation", "SOSSolution", "Obligation", "Multiplier", "gram_min_eigenvalues", "smat"]
