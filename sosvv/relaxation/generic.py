"""A small generic SOS-program assembler for certificates other than value functions.

Unknowns are polynomials ``p = sum_c u_c m_c`` over a monomial basis (and
scalars, as degree-0 polynomials). An *identity* says

    (linear image of the unknowns) + constant = s0 + sum_k s_k g_k

coefficient by coefficient over its monomials, with every ``s`` a Gram form.
The linear images used by barrier and Lyapunov certificates are vectorised
over the basis: the unknown itself, its value at a fixed coordinate
(``z_i = +-1``, ``tau = 0``), and its Lie derivative along a vector field.
Columns of the resulting :class:`~sosvv.conic.ConicProgram`: the free
unknowns first, then one svec block per Gram matrix (the packing of
:mod:`sosvv.conic`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..conic import Cones, ConicProgram
from ..poly import Poly, monomials
from .degrees import gram_degree
from .terms import gram_terms, lie_terms, row_positions


@dataclass(frozen=True, eq=False)
class Unknown:
    """An unknown polynomial: its monomial basis and its first column in x."""
    name: str
    basis: np.ndarray  # (n, nvars) exponent rows
    offset: int = 0  # first column


@dataclass(frozen=True, eq=False)
class Term:
    """A linear image of an unknown: rows (exps), basis index, coefficient."""

    unknown: str
    exps: np.ndarray
    index: np.ndarray
    coef: np.ndarray


def image_identity(u: Unknown, scale: float = 1.0) -> Term:
    """The term ``scale * u`` of an identity."""
    return Term(u.name, u.basis.copy(), np.arange(len(u.basis)), np.full(len(u.basis), scale))


def image_fix(u: Unknown, var: int, value: float, scale: float = 1.0) -> Term:
    """p with variable ``var`` set to ``value`` (the variable keeps exponent 0)."""
    E = u.basis.copy()
    coef = scale * float(value) ** E[:, var]
    E[:, var] = 0
    keep = coef != 0
    return Term(u.name, E[keep], np.arange(len(E))[keep], coef[keep])


def image_lie(u: Unknown, field: list[Poly], time_index: int | None = 0, scale: float = 1.0) -> Term:
    """``scale * (dp/dtau + grad_z p . f)`` (``time_index=None``: no time derivative).

    Variable 0 is time; ``field[i]`` moves variable ``i + 1``.
    """
    E, idx, coef = lie_terms(u.basis, field, time_index)
    return Term(u.name, E, idx, scale * coef)


@dataclass(frozen=True, eq=False)
class GramTerm:
    """One Putinar term ``s g`` with ``s = b' Q b``: constraint label, g, basis, PSD block."""
    constraint: dict | None
    g: Poly
    basis: np.ndarray
    block: int = -1


@dataclass(eq=False)
class Identity:
    """One identity ``sum terms + constant = sum_k s_k g_k``, matched on the monomials ``rows``."""
    name: str
    kind: str
    rows: np.ndarray  # monomials matched
    terms: list  # Term
    constant: Poly | None  # moves to the right-hand side with a minus sign
    grams: list  # GramTerm
    meta: dict = field(default_factory=dict)
    row_offset: int = 0


class GenericSOS:
    """Assemble identities over unknowns into a :class:`ConicProgram`.

    ``objective`` maps (unknown name, basis index) -> cost coefficient (minimised).
    """

    def __init__(self, nvars: int, unknowns: list[Unknown], identities: list[Identity],
                 objective: dict, radix: int):
        self.nvars = nvars
        off = 0
        self.unknowns = {}
        for u in unknowns:
            self.unknowns[u.name] = Unknown(u.name, u.basis, off)
            off += len(u.basis)
        self.nfree = off
        blocks = []
        for ob in identities:
            new = []
            for gt in ob.grams:
                new.append(GramTerm(gt.constraint, gt.g, gt.basis, len(blocks)))
                blocks.append(len(gt.basis))
            ob.grams = new
        self.identities = identities
        self.radix = radix
        self.cones = Cones(self.nfree, 0, tuple(blocks))
        self.program = self._assemble(objective)

    def _rows(self, ob: Identity, exps):
        return ob.row_offset + row_positions(ob.rows, exps, self.radix, ob.name)

    def _assemble(self, objective: dict) -> ConicProgram:
        off = 0
        for ob in self.identities:
            ob.row_offset = off
            off += len(ob.rows)
        nrows = off
        ri, ci, vals = [], [], []
        b = np.zeros(nrows)
        offsets = self.cones.psd_offsets()
        for ob in self.identities:
            for t in ob.terms:
                if len(t.coef) == 0:
                    continue
                u = self.unknowns[t.unknown]
                ri.append(self._rows(ob, t.exps))
                ci.append(u.offset + t.index)
                vals.append(t.coef)
            if ob.constant is not None and not ob.constant.is_zero():
                np.add.at(b, self._rows(ob, ob.constant.exps), -ob.constant.coefs)
            for gt in ob.grams:
                E, k, coef = gram_terms(gt.basis, gt.g)
                ri.append(self._rows(ob, E))
                ci.append(offsets[gt.block] + k)
                vals.append(-coef)
        A = sps.coo_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))),
                           shape=(nrows, self.cones.dim)).tocsr()
        A.sum_duplicates()
        c = np.zeros(self.cones.dim)
        for (name, k), val in objective.items():
            c[self.unknowns[name].offset + k] = val
        return ConicProgram(A, b, c, self.cones, {"kind": "generic"})

    def unknown_poly(self, x, name: str) -> Poly:
        """The unknown ``name`` of a solution x, as a polynomial."""
        u = self.unknowns[name]
        return Poly(u.basis, np.asarray(x)[u.offset: u.offset + len(u.basis)])

    def grams(self, x):
        """Per identity, (Gram term, Gram matrix) of a solution x."""
        mats = self.program.blocks(np.asarray(x))
        return [[(gt, mats[gt.block]) for gt in ob.grams] for ob in self.identities]

    def residual_norms(self, x) -> dict:
        """Per identity, the 1-norm of ``A x - b`` on its rows."""
        r = self.program.A @ np.asarray(x) - self.program.b
        return {ob.name: float(np.abs(r[ob.row_offset: ob.row_offset + len(ob.rows)]).sum())
                for ob in self.identities}


def multipliers_for(gs: list[tuple[dict | None, Poly | None]], order: int, nvars: int,
                    active, exclude_constant: bool = False) -> list[GramTerm]:
    """Gram terms of degree order - ceil(deg g / 2) for each (label, g); g None = s0.

    ``exclude_constant`` drops the monomial 1 from every basis: the facial
    reduction for identities that vanish to second order at z = 0 (Lyapunov
    conditions), where any Gram matrix containing 1 would be singular.
    """
    out = []
    for label, g in gs:
        gd = 0 if g is None else g.degree
        bd = gram_degree(order, gd)
        if bd < 0:
            continue
        gp = Poly.constant(1.0, nvars) if g is None else g
        basis = monomials(nvars, bd, active=active)
        if exclude_constant:
            basis = basis[basis.sum(axis=1) > 0]
            if len(basis) == 0:
                continue
        out.append(GramTerm(label, gp, basis))
    return out
