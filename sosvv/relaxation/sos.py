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

Columns: ``[gamma, v coefficients, Gram blocks (svec) ...]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..conic import Cones, ConicProgram, smat
from ..model import NormalizedProblem
from ..poly import Poly, monomials, tau_window
from ..nonpoly import vertex_label, vertices
from .degrees import Degrees, value_basis
from .generic import GramTerm, multipliers_for
from .terms import gram_terms, lie_terms, row_positions


# One SOS term ``s g`` of an obligation (``constraint`` as in the file format: None
# for s0, {"set": "X0", "index": k}, {"set": "time"}, ...; ``block`` its PSD block):
# the same value the generic assembler uses, built by the same rule (multipliers_for)
Multiplier = GramTerm


@dataclass(frozen=True, eq=False)
class Obligation:
    """One identity of the SOS program: its monomial rows and Putinar multipliers."""
    name: str
    kind: str  # "initial" | "terminal" | "cell"
    cell: int | None
    rows: np.ndarray  # exponent rows (monomials) matched by this identity
    row_offset: int
    multipliers: tuple[Multiplier, ...]
    vertex: tuple | None = None  # sign vector of the model-error box W (robust cells)


@dataclass(frozen=True, eq=False)
class SOSSolution:
    """What a solve of the SOS program means as polynomials and Gram matrices."""

    gamma: float
    value_function: Poly
    grams: list  # per obligation: list of (Multiplier, Q full matrix)
    obligations: tuple[Obligation, ...]
    x: np.ndarray


class SOSRelaxation:
    """Build the order-``order`` SOS program for a :class:`NormalizedProblem`.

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
        self.radix = d2 + 2
        x_rows = monomials(nv, d2, active=state_vars)
        tx_rows = monomials(nv, d2)

        f_free = 1 + len(self.v_basis)
        blocks: list[int] = []
        obligations: list[Obligation] = []
        row_offset = 0

        def make_mults(gs, labels, active):
            out = []  # the Putinar terms by the one rule, numbered into PSD blocks here
            for t in multipliers_for(list(zip(labels, gs)), deg.order, nv, active):
                out.append(Multiplier(t.constraint, t.g, t.basis, len(blocks)))
                blocks.append(len(t.basis))
            return tuple(out)

        # initial
        gs = [None] + [g.to_float() for g in prob.X0]
        labels = [None] + [{"set": "X0", "index": k} for k in range(len(prob.X0))]
        obligations.append(Obligation("initial", "initial", None, x_rows, row_offset,
                                      make_mults(gs, labels, state_vars)))
        row_offset += len(x_rows)
        # terminal
        tset, tname = (prob.XT, "XT") if prob.XT is not None else (prob.X, "X")
        gs = [None] + [g.to_float() for g in tset]
        labels = [None] + [{"set": tname, "index": k} for k in range(len(tset))]
        obligations.append(Obligation("terminal", "terminal", None, x_rows, row_offset,
                                      make_mults(gs, labels, state_vars)))
        row_offset += len(x_rows)
        # cells
        time_g = tau_window(nv)
        for j, cell in enumerate(prob.cells):
            for vx in vertices(cell.model_error):
                name = f"cell {j}" if vx is None else f"cell {j} w{vertex_label(vx)}"
                if not self.v_basis.any() and cell.running_cost.to_float().is_zero():
                    # Facial reduction of a trivial identity: with v constant and h = 0 the cell
                    # identity is 0 = 0, and every Gram matrix in it would be forced to zero (no
                    # interior point, so no certificate could pass a PSD check). No rows, no blocks.
                    obligations.append(Obligation(name, "cell", j, tx_rows[:0], row_offset, (), vx))
                    continue
                gs = [None, time_g] + [g.to_float() for g in prob.X] + [g.to_float() for g in cell.region]
                labels = (
                    [None, {"set": "time"}]
                    + [{"set": "X", "index": k} for k in range(len(prob.X))]
                    + [{"set": "region", "index": k} for k in range(len(cell.region))]
                )
                obligations.append(Obligation(name, "cell", j, tx_rows, row_offset,
                                              make_mults(gs, labels, None), vx))
                row_offset += len(tx_rows)
        self.obligations = tuple(obligations)
        self.cones = Cones(free=f_free, nonneg=0, psd=tuple(blocks))
        self.program = self._assemble(row_offset)

    # ------------------------------------------------------------------
    def _rows_of(self, ob: Obligation, exps: np.ndarray, what: str) -> np.ndarray:
        return ob.row_offset + row_positions(ob.rows, exps, self.radix, f"{ob.name}: {what}")

    def _assemble(self, nrows: int) -> ConicProgram:
        prob = self.problem
        nv = prob.nvars
        V = self.v_basis
        nV = len(V)
        ri, ci, vals = [], [], []
        b = np.zeros(nrows)

        def add(rows, cols, v):
            ri.append(np.asarray(rows, dtype=np.int64))
            ci.append(np.asarray(cols, dtype=np.int64))
            vals.append(np.asarray(v, dtype=float))

        vcols = 1 + np.arange(nV)
        offsets = self.cones.psd_offsets()
        for ob in self.obligations:
            if ob.kind == "initial":
                # gamma * 1 - v(0, z)
                add(self._rows_of(ob, np.zeros((1, nv), dtype=np.int64), "gamma"), [self.GAMMA], [1.0])
                sel = V[:, 0] == 0
                add(self._rows_of(ob, V[sel], "v(0,z)"), vcols[sel], -np.ones(sel.sum()))
            elif ob.kind == "terminal":
                # v(1, z) - phi  (phi moves to b)
                E = V.copy()
                E[:, 0] = 0
                add(self._rows_of(ob, E, "v(1,z)"), vcols, np.ones(nV))
                phi = prob.terminal_cost.to_float()
                np.add.at(b, self._rows_of(ob, phi.exps, "phi"), phi.coefs)
            else:
                cell = prob.cells[ob.cell]
                # -(dv/dtau + sum_i dv/dz_i f_i) - h   (h moves to b)
                field = cell.dynamics_float
                if ob.vertex is not None:  # the shifted field f_j + sigma eps
                    field = [f + Poly.constant(float(sg * e), nv) if sg else f
                             for f, sg, e in zip(field, ob.vertex, cell.model_error)]
                E, c, coef = lie_terms(V, field)
                add(self._rows_of(ob, E, "Lie derivative"), vcols[c], -coef)
                h = cell.running_cost.to_float()
                if not h.is_zero():
                    np.add.at(b, self._rows_of(ob, h.exps, "running cost"), h.coefs)
            for mu in ob.multipliers:
                E, k, coef = gram_terms(mu.basis, mu.g)
                add(self._rows_of(ob, E, "Gram block"), offsets[mu.block] + k, -coef)
        A = sps.coo_matrix(
            (np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))),
            shape=(nrows, self.cones.dim),
        ).tocsr()
        A.sum_duplicates()
        c = np.zeros(self.cones.dim)
        c[self.GAMMA] = 1.0
        meta = {"kind": "sos", "problem": prob.name, "order": self.degrees.order,
                "v_degree": self.v_degree}
        return ConicProgram(A, b, c, self.cones, meta)

    # ------------------------------------------------------------------
    def recover(self, x: np.ndarray) -> SOSSolution:
        """gamma, v and the Gram matrices of a primal solution x."""
        x = np.asarray(x, dtype=float)
        gamma = float(x[self.GAMMA])
        v = Poly(self.v_basis, x[1 : 1 + len(self.v_basis)])
        mats = self.program.blocks(x)
        grams = [[(mu, mats[mu.block]) for mu in ob.multipliers] for ob in self.obligations]
        return SOSSolution(gamma, v, grams, self.obligations, x)

    def moments(self, y: np.ndarray) -> dict:
        """Dual vector -> moments of each measure, keyed by obligation name."""
        return {ob.name: (ob.rows, np.asarray(y)[ob.row_offset : ob.row_offset + len(ob.rows)])
                for ob in self.obligations}

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """``A x - b``: the identities' coefficient residuals."""
        return self.program.A @ x - self.program.b


def gram_min_eigenvalues(sol: SOSSolution) -> list[float]:
    """The smallest eigenvalue of every Gram block of a solution (floats)."""
    return [float(np.linalg.eigvalsh(Q)[0]) if Q.size else 0.0 for ob in sol.grams for _, Q in ob]


__all__ = ["SOSRelaxation", "SOSSolution", "Obligation", "Multiplier", "gram_min_eigenvalues", "smat"]
