"""The primal moment relaxation of order d, built from the measures' side.

Measures (normalised variables): mu_0 on {0} x X0, mu_j on [0, 1] x (X cap
cell j), mu_T on {1} x XT (or X). Unknowns: their moments up to degree 2d.

    maximise   int phi dmu_T + sum_j int h_j dmu_j
    s.t.       int 1 dmu_0 = 1
               int w(1, .) dmu_T - int w(0, .) dmu_0 - sum_j int L_j w dmu_j = 0
                   for every test monomial w(t, z) of degree <= deg v     (Liouville)
               M_d(y) PSD, M_{d - ceil(deg g / 2)}(g y) PSD for every constraint g,

with L_j w = dw/dt + grad w . f_j. This is written as the dual side of a
:class:`~sosvv.conic.ConicProgram` (``max b'y s.t. c - A'y in K``): the free
block holds the mass and Liouville equalities, the PSD blocks the moment and
localising matrices. It is assembled independently of :mod:`.sos` (column by
column from moment and localising matrices instead of row by row from
coefficient matching), so agreement of the two optima is a real test.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..conic import Cones, ConicProgram, svec_len
from ..model import NormalizedProblem
from ..poly import Poly, monomials, tau_window
from .degrees import Degrees, value_basis
from .terms import gram_terms, lie_terms, row_positions


class MomentRelaxation:
    """Build the order-``order`` moment program; ``measures`` lists (name, monomials, offset)."""

    def __init__(self, prob: NormalizedProblem, order: int, v_degree: str = "uniform"):
        self.problem = prob
        self.degrees = deg = Degrees.for_problem(prob, order)
        nv = prob.nvars
        sv = list(range(1, nv))
        d2 = deg.identity
        self.radix = d2 + 2
        x_mon = monomials(nv, d2, active=sv)
        tx_mon = monomials(nv, d2)
        tset = prob.XT if prob.XT is not None else prob.X
        time_g = tau_window(nv)
        # (name, monomials, constraints, active variables)
        specs = [("mu0", x_mon, [g.to_float() for g in prob.X0], sv)]
        for j, cell in enumerate(prob.cells):
            gs = [time_g] + [g.to_float() for g in prob.X] + [g.to_float() for g in cell.region]
            specs.append((f"mu{j + 1}", tx_mon, gs, None))
        specs.append(("muT", x_mon, [g.to_float() for g in tset], sv))
        self.measures = []
        off = 0
        for name, mon, gs, act in specs:
            self.measures.append((name, mon, off, gs, act))
            off += len(mon)
        self.m = off
        # Liouville test functions: v's monomials under the same rule (degrees.value_basis)
        self.test_monomials = value_basis(prob, deg, v_degree)
        self.program = self._assemble()

    def _index(self, k: int, exps: np.ndarray) -> np.ndarray:
        name, mon, off, _, _ = self.measures[k]
        return off + row_positions(mon, exps, self.radix, name)

    def _assemble(self) -> ConicProgram:
        prob, nv = self.problem, self.problem.nvars
        deg = self.degrees
        W = self.test_monomials
        nW = len(W)
        # A^T is assembled with one row per cone entry and one column per moment
        rows, cols, vals = [], [], []

        def add(r, c, v):
            rows.append(np.asarray(r, dtype=np.int64))
            cols.append(np.asarray(c, dtype=np.int64))
            vals.append(np.asarray(v, dtype=float))

        cvec = [np.array([1.0]), np.zeros(nW)]
        add([0], self._index(0, np.zeros((1, nv), dtype=np.int64)), [1.0])  # mass: 1 - y0_0 = 0
        wr = 1 + np.arange(nW)
        N0 = len(self.measures) - 1  # index of muT
        # Liouville row for w: c - A'y = 0 with A'y = int w(1) dmuT - int w(0) dmu0 - sum int L w dmu_j
        E = W.copy()
        E[:, 0] = 0
        add(wr, self._index(N0, E), np.ones(nW))
        sel = W[:, 0] == 0
        add(wr[sel], self._index(0, W[sel]), -np.ones(sel.sum()))
        for j, cell in enumerate(prob.cells):
            E, c, coef = lie_terms(W, cell.dynamics_float)
            add(wr[c], self._index(j + 1, E), -coef)
        nfree = 1 + nW
        # moment and localising matrices: c - A'y = svec(M(y))  =>  A' = -svec(B_alpha)
        psd = []
        pos = nfree
        for k, (name, mon, off, gs, act) in enumerate(self.measures):
            for g in [None] + gs:
                gp = Poly.constant(1.0, nv) if g is None else g
                bd = deg.gram_degree(0 if g is None else g.degree)
                if bd < 0:
                    continue
                B = monomials(nv, bd, active=act)
                n = len(B)
                E, kk, coef = gram_terms(B, gp)
                add(pos + kk, self._index(k, E), -coef)
                psd.append(n)
                pos += svec_len(n)
        AT = sps.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(pos, self.m)
        ).tocsr()
        AT.sum_duplicates()
        c = np.concatenate(cvec + [np.zeros(pos - nfree)])
        b = np.zeros(self.m)
        phi = prob.terminal_cost.to_float()
        np.add.at(b, self._index(N0, phi.exps), phi.coefs)
        for j, cell in enumerate(prob.cells):
            h = cell.running_cost.to_float()
            if not h.is_zero():
                np.add.at(b, self._index(j + 1, h.exps), h.coefs)
        meta = {"kind": "moment", "problem": prob.name, "order": deg.order}
        return ConicProgram(AT.T.tocsr(), b, c, Cones(nfree, 0, tuple(psd)), meta)

    def moments(self, y: np.ndarray) -> dict:
        """Per measure, (monomials, moments) of a dual solution y."""
        y = np.asarray(y)
        return {name: (mon, y[off : off + len(mon)]) for name, mon, off, _, _ in self.measures}
