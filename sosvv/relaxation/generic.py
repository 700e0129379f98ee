"""The one assembler of Putinar-style SOS programs (value functions, barriers, Lyapunov).

Unknowns are polynomials ``p = sum_c u_c m_c`` over a monomial basis (and
scalars, as degree-0 polynomials). An *identity* (an obligation) says

    (linear image of the unknowns) + constant = s0 + sum_k s_k g_k

coefficient by coefficient over its monomials, with every ``s`` a Gram form
(:class:`GramTerm`, which owns the Gram-degree rule and the facial
reductions). The linear images are vectorised over the basis: the unknown
itself, its value at a fixed coordinate (``z_i = +-1``, ``tau = 0``), and its
Lie derivative along a vector field. A :class:`Mapped` polynomial (a fixed linear
map of the unknowns, e.g. the value function of one piece of a split) takes
the same images, then goes through its map. Columns of the resulting
:class:`~sosvv.conic.ConicProgram`: the free unknowns first, in the order
given, then one svec block per Gram term, numbered in identity order (the
packing of :mod:`sosvv.conic`); rows: the identities in the order given, each
on its own monomials. :class:`sosvv.relaxation.sos.SOSRelaxation` (unknowns
gamma and v), :class:`sosvv.split.SplitRelaxation` (gamma and the pieces'
w polynomials; each piece's v_p mapped) and the barrier and Lyapunov kinds all
assemble through :class:`GenericSOS`.
"""

from __future__ import annotations

import dataclasses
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
class Mapped:
    """A polynomial over ``basis`` whose coefficients are a fixed linear map of the unknowns:
    ``map @ x[:nfree]`` (``map``: a sparse len(basis) x nfree matrix over the unknowns'
    columns, in the order given to :class:`GenericSOS`). Images of it are written as of an
    unknown and assembled through the map."""
    name: str
    basis: np.ndarray  # (n, nvars) exponent rows
    map: sps.csr_matrix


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


def image_times(u: Unknown, poly: Poly, scale: float = 1.0) -> Term:
    """``scale * u * poly`` for a scalar (degree-0) unknown u and a fixed polynomial."""
    return Term(u.name, poly.exps.copy(), np.zeros(len(poly.coefs), dtype=np.int64),
                scale * poly.coefs)


@dataclass(frozen=True, eq=False)
class GramTerm:
    """One Putinar term ``s g`` with ``s = b' Q b``: constraint label, g, basis, PSD block.

    ``constraint`` is the label of the file format (None for s0, ``{"set": "X0",
    "index": k}``, ``{"set": "time"}``, ...); ``block`` the PSD block (-1 until
    :class:`GenericSOS` numbers it).
    """
    constraint: dict | None
    g: Poly
    basis: np.ndarray
    block: int = -1

    @staticmethod
    def basis_degree(order: int, g: Poly | None) -> int:
        """``d - ceil(deg g / 2)`` (g None: s0, degree d): the degree of the Gram basis of
        the multiplier of g at order d, so that ``deg(s g) <= 2d`` (negative: none fits)."""
        return gram_degree(order, 0 if g is None else g.degree)

    @classmethod
    def for_constraint(cls, label: dict | None, g: Poly | None, order: int, nvars: int,
                       active=None, exclude_constant: bool = False) -> "GramTerm | None":
        """The multiplier of ``g`` (None: s0, g = 1) at ``order``: every monomial of degree
        :meth:`basis_degree` in the ``active`` variables (None: all); None when no basis fits.

        ``exclude_constant``: the facial reduction of identities that vanish to second
        order at z = 0 (Lyapunov conditions), where a Gram matrix containing the monomial
        1 would be singular: its basis drops 1 (:meth:`restricted`).
        """
        bd = cls.basis_degree(order, g)
        if bd < 0:
            return None
        gp = Poly.constant(1.0, nvars) if g is None else g
        term = cls(label, gp, monomials(nvars, bd, active=active))
        if exclude_constant:
            return term.restricted(term.basis.sum(axis=1) > 0)
        return term

    def restricted(self, keep) -> "GramTerm | None":
        """The facial reduction of this term to the basis monomials ``keep`` (a boolean
        mask): ``s = b_K' Q_KK b_K``; None when no monomial is kept."""
        keep = np.asarray(keep, dtype=bool)
        if not keep.any():
            return None
        return self if keep.all() else dataclasses.replace(self, basis=self.basis[keep])

    def without_zero_rows(self, Q: np.ndarray, tol: float):
        """The facial reduction of a solved term: drop the monomials whose Gram diagonal
        entry is at most ``tol`` x max(1, the largest diagonal) in absolute value (a
        direction the identities force to ~0; a clearly negative diagonal is no zero row).
        Returns ``(term, Q)`` reduced alike (this term and ``Q`` themselves when nothing is
        dropped), or ``(None, None)`` when no monomial is left."""
        d = np.diag(Q)
        keep = np.abs(d) > tol * max(1.0, float(np.max(np.abs(d), initial=0.0)))
        if keep.all():
            return self, Q
        term = self.restricted(keep)
        return (None, None) if term is None else (term, Q[np.ix_(keep, keep)])


@dataclass(frozen=True, eq=False)
class Identity:
    """One identity ``sum terms + constant = sum_k s_k g_k``, matched on the monomials ``rows``.

    ``meta`` carries what the certificate file says of it (``cell``, ``vertex``: the
    sign vector of the model-error box W of a robust cell, ``state`` and ``side`` of a
    face); ``row_offset`` is its first row once :class:`GenericSOS` placed it.
    """
    name: str
    kind: str
    rows: np.ndarray  # monomials matched
    terms: list  # Term
    constant: Poly | None  # moves to the right-hand side with a minus sign
    grams: tuple  # GramTerm
    meta: dict = field(default_factory=dict)
    row_offset: int = 0

    @property
    def multipliers(self) -> tuple:
        """The Gram terms (the file format's name for them)."""
        return tuple(self.grams)

    @property
    def cell(self) -> int | None:
        """The cell of a cell identity (None otherwise)."""
        return self.meta.get("cell")

    @property
    def vertex(self) -> tuple | None:
        """The model-error vertex of a robust cell identity (None otherwise)."""
        return self.meta.get("vertex")


def field_at_vertex(cell, vertex) -> list[Poly]:
    """The cell's polynomial field, shifted to ``f_j + sigma eps`` at the vertex sigma of
    the model-error box W (:mod:`sosvv.nonpoly`); None: the field itself."""
    fld = cell.dynamics_float
    if vertex is None:
        return fld
    return [f + Poly.constant(float(sg * e), f.nvars) if sg else f
            for f, sg, e in zip(fld, vertex, cell.model_error)]


def cell_identity_label(j: int, vertex) -> tuple[str, dict]:
    """Name and meta of cell j's identity at the vertex ``vertex`` of W (None: the plain
    cell identity): ``cell j`` / ``cell j w+-``, ``{"cell": j[, "vertex": vertex]}``."""
    from ..nonpoly import vertex_label

    if vertex is None:
        return f"cell {j}", {"cell": j}
    return f"cell {j} w{vertex_label(vertex)}", {"cell": j, "vertex": vertex}


class GenericSOS:
    """Assemble identities over unknowns into a :class:`ConicProgram`.

    ``objective`` maps (unknown name, basis index) -> cost coefficient (minimised);
    ``meta`` is the program's. ``identities`` holds the given identities placed
    (``row_offset``) and their Gram terms numbered (``block``), in the order given.
    ``mapped``: :class:`Mapped` polynomials the terms may name besides the unknowns;
    each term of one is the sparse product (its image over the mapped basis) @ map, and a
    program with mapped polynomials keeps no explicit zeros in A.
    """

    def __init__(self, nvars: int, unknowns: list[Unknown], identities: list[Identity],
                 objective: dict, radix: int, meta: dict | None = None, mapped=()):
        self.nvars = nvars
        off = 0
        self.unknowns = {}
        for u in unknowns:
            self.unknowns[u.name] = Unknown(u.name, u.basis, off)
            off += len(u.basis)
        self.nfree = off
        self.mapped = {m.name: m for m in mapped}
        for m in mapped:
            if m.map.shape != (len(m.basis), off):
                raise AssertionError(f"{m.name}: map {m.map.shape} is not "
                                     f"{len(m.basis)} x {off} (basis x unknowns' columns)")
        blocks, placed, row = [], [], 0
        for ob in identities:
            new = []
            for gt in ob.grams:
                new.append(dataclasses.replace(gt, block=len(blocks)))
                blocks.append(len(gt.basis))
            placed.append(dataclasses.replace(ob, grams=tuple(new), row_offset=row))
            row += len(ob.rows)
        self.identities = tuple(placed)
        self.nrows = row
        self.radix = radix
        self.cones = Cones(self.nfree, 0, tuple(blocks))
        self.program = self._assemble(objective, {"kind": "generic"} if meta is None else meta)

    def _rows(self, ob: Identity, exps):
        return ob.row_offset + row_positions(ob.rows, exps, self.radix, ob.name)

    def _assemble(self, objective: dict, meta: dict) -> ConicProgram:
        nrows = self.nrows
        ri, ci, vals = [], [], []
        b = np.zeros(nrows)
        offsets = self.cones.psd_offsets()
        products = []  # images of the mapped polynomials, through their maps
        for ob in self.identities:
            for t in ob.terms:
                if len(t.coef) == 0:
                    continue
                m = self.mapped.get(t.unknown)
                if m is not None:
                    L = sps.coo_matrix((t.coef, (self._rows(ob, t.exps), t.index)),
                                       shape=(nrows, len(m.basis))).tocsr()
                    products.append(L @ m.map)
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
        if self.mapped:
            M = (sum(products[1:], products[0]) if products
                 else sps.csr_matrix((nrows, self.nfree)))
            pad = sps.csr_matrix((nrows, self.cones.dim - self.nfree))
            A = (A + sps.hstack([M, pad]).tocsr()).tocsr()
            A.sum_duplicates()
            A.eliminate_zeros()
        else:
            A.sum_duplicates()
        c = np.zeros(self.cones.dim)
        for (name, k), val in objective.items():
            c[self.unknowns[name].offset + k] = val
        return ConicProgram(A, b, c, self.cones, meta)

    def unknown_poly(self, x, name: str) -> Poly:
        """The unknown (or mapped polynomial) ``name`` of a solution x, as a polynomial."""
        x = np.asarray(x)
        if name in self.mapped:
            m = self.mapped[name]
            return Poly(m.basis, m.map @ x[: self.nfree])
        u = self.unknowns[name]
        return Poly(u.basis, x[u.offset: u.offset + len(u.basis)])

    def grams(self, x):
        """Per identity, (Gram term, Gram matrix) of a solution x."""
        mats = self.program.blocks(np.asarray(x))
        return [[(gt, mats[gt.block]) for gt in ob.grams] for ob in self.identities]

    def residuals(self, x) -> np.ndarray:
        """``A x - b``: the identities' coefficient residuals."""
        return self.program.A @ np.asarray(x) - self.program.b

    def residual_norms(self, x) -> dict:
        """Per identity, the 1-norm of ``A x - b`` on its rows."""
        r = self.residuals(x)
        return {ob.name: float(np.abs(r[ob.row_offset: ob.row_offset + len(ob.rows)]).sum())
                for ob in self.identities}


def multipliers_for(gs: list[tuple[dict | None, Poly | None]], order: int, nvars: int,
                    active, exclude_constant: bool = False) -> list[GramTerm]:
    """The Gram terms (:meth:`GramTerm.for_constraint`) of each (label, g), g None = s0,
    in the order given; a g whose basis degree is negative gets none.

    ``exclude_constant`` drops the monomial 1 from every basis: the facial
    reduction for identities that vanish to second order at z = 0 (Lyapunov
    conditions), where any Gram matrix containing 1 would be singular.
    """
    terms = (GramTerm.for_constraint(label, g, order, nvars, active, exclude_constant)
             for label, g in gs)
    return [t for t in terms if t is not None]
