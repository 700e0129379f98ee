"""Solver-independent conic programs and the one PSD packing convention.

Standard form (SeDuMi layout)::

    primal (SOS side):     minimise c'x   s.t.  A x = b,   x in K
    dual   (moment side):  maximise b'y   s.t.  c - A'y in K*   (K self-dual)

with ``K = R^f x R_+^l x S_+^{n_1} x ... x S_+^{n_k}``. The free block holds
gamma and the coefficients of v; each PSD block is one Gram matrix; the rows
of A are coefficient-matching identities, one per moment, so ``y`` holds the
moments of the measures (the dual of the SOS program is the moment relaxation).

Packing (this module owns it): a symmetric n x n matrix M is stored as
``svec(M)``: the upper triangle column by column, ``M[0,0], M[0,1], M[1,1],
M[0,2], ...``, off-diagonal entries multiplied by sqrt(2), so that
``svec(A) . svec(B) = trace(A B)``. It is Clarabel's PSDTriangleCone layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

SQRT2 = np.sqrt(2.0)


def svec_len(n: int) -> int:
    """n (n + 1) / 2: the length of svec of an n x n matrix."""
    return n * (n + 1) // 2


def svec_indices(n: int):
    """Row/col indices (i <= j) of svec positions, in packing order."""
    jj, ii = np.meshgrid(np.arange(n), np.arange(n))
    mask = ii <= jj
    # column by column: sort by j then i
    i, j = ii[mask], jj[mask]
    order = np.lexsort((i, j))
    return i[order], j[order]


def svec(M: np.ndarray) -> np.ndarray:
    """The upper triangle of symmetric M column by column, off-diagonals times sqrt 2,
    so that ``svec(A) . svec(B) = trace(A B)``."""
    M = np.asarray(M, dtype=float)
    i, j = svec_indices(M.shape[0])
    w = np.where(i == j, 1.0, SQRT2)
    return M[i, j] * w


def smat(v: np.ndarray) -> np.ndarray:
    """The inverse of :func:`svec`: ``smat(svec(M)) == M``."""
    v = np.asarray(v, dtype=float)
    n = int(round((np.sqrt(8 * len(v) + 1) - 1) / 2))
    if svec_len(n) != len(v):
        raise ValueError(f"smat: length {len(v)} is not n(n+1)/2")
    i, j = svec_indices(n)
    w = np.where(i == j, 1.0, 1.0 / SQRT2)
    M = np.zeros((n, n))
    M[i, j] = v * w
    M[j, i] = v * w
    return M


@dataclass(frozen=True)
class Cones:
    """K = R^free x R_+^nonneg x S_+^{psd[0]} x ..., in this order in x."""
    free: int
    nonneg: int = 0
    psd: tuple[int, ...] = ()

    @property
    def dim(self) -> int:
        """free + nonneg + sum_k n_k (n_k + 1) / 2."""
        return self.free + self.nonneg + sum(svec_len(n) for n in self.psd)

    def psd_offsets(self) -> list[int]:
        """Where each PSD block starts in x."""
        out, pos = [], self.free + self.nonneg
        for n in self.psd:
            out.append(pos)
            pos += svec_len(n)
        return out


@dataclass(eq=False)
class ConicProgram:
    """``min c'x s.t. A x = b, x in K`` (and its dual); see the module docstring."""

    A: sps.csr_matrix
    b: np.ndarray
    c: np.ndarray
    cones: Cones
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.A = sps.csr_matrix(self.A)
        self.b = np.asarray(self.b, dtype=float)
        self.c = np.asarray(self.c, dtype=float)
        m, N = self.A.shape
        if self.b.shape != (m,):
            raise ValueError(f"ConicProgram: b has shape {self.b.shape}, A has {m} rows")
        if self.c.shape != (N,):
            raise ValueError(f"ConicProgram: c has shape {self.c.shape}, A has {N} columns")
        if self.cones.dim != N:
            raise ValueError(f"ConicProgram: cones have dimension {self.cones.dim}, A has {N} columns")
        if not (np.isfinite(self.A.data).all() and np.isfinite(self.b).all() and np.isfinite(self.c).all()):
            raise ValueError("ConicProgram: non-finite data")

    @property
    def shape(self):
        """The shape of A (rows, columns)."""
        return self.A.shape

    def blocks(self, x: np.ndarray) -> list[np.ndarray]:
        """Unpack the PSD part of a primal vector into full symmetric matrices."""
        return [smat(x[o : o + svec_len(n)]) for o, n in zip(self.cones.psd_offsets(), self.cones.psd)]

    def summary(self) -> dict:
        """Sizes for progress output: rows, columns, nonzeros, free, PSD blocks, largest Gram."""
        return {
            "rows (moments)": self.A.shape[0],
            "columns": self.A.shape[1],
            "nonzeros": int(self.A.nnz),
            "free": self.cones.free,
            "psd blocks": len(self.cones.psd),
            "largest Gram": max(self.cones.psd, default=0),
        }

    def dump(self, path) -> None:
        """Write the program to an .npz file (for bug reports and replay)."""
        np.savez_compressed(
            path,
            A_data=self.A.data, A_indices=self.A.indices, A_indptr=self.A.indptr,
            A_shape=np.array(self.A.shape), b=self.b, c=self.c, free=self.cones.free,
            nonneg=self.cones.nonneg, psd=np.array(self.cones.psd, dtype=np.int64),
        )

    @classmethod
    def load(cls, path) -> "ConicProgram":
        """Read a program written by :meth:`dump`."""
        d = np.load(path)
        A = sps.csr_matrix((d["A_data"], d["A_indices"], d["A_indptr"]), shape=tuple(d["A_shape"]))
        return cls(A, d["b"], d["c"], Cones(int(d["free"]), int(d["nonneg"]), tuple(int(n) for n in d["psd"])))

    def with_margin(self, gamma_index: int, gamma_value: float, lam_cap: float = 1.0) -> "ConicProgram":
        """:meth:`MarginReduction.apply` of this program; ``meta['margin']`` holds the
        :class:`MarginInverse` that :meth:`unmargin` reads."""
        reduced, inverse = MarginReduction(gamma_index, gamma_value, lam_cap).apply(self)
        reduced.meta["margin"] = inverse
        return reduced

    def unmargin(self, x2: np.ndarray) -> tuple[np.ndarray, float]:
        """Map a solution of :meth:`with_margin`'s program back: (x, lam)."""
        return MarginReduction.invert(x2, self.meta["margin"])

    def psd_identity(self) -> np.ndarray:
        """The vector x with every PSD block the identity matrix (svec) and zeros elsewhere."""
        ident = np.zeros(self.cones.dim)
        for o, n in zip(self.cones.psd_offsets(), self.cones.psd):
            i, j = svec_indices(n)
            ident[o : o + svec_len(n)] = (i == j).astype(float)
        return ident

    def shrunk(self, delta: float) -> "ConicProgram":
        """:class:`ShrinkReduction` of this program: the same objective, every Gram block
        ``Q_k = Q'_k + delta I`` with ``Q'_k`` PSD; ``meta['shrink']`` holds delta, which
        :meth:`unshrink` reads."""
        return ShrinkReduction(delta).apply(self)

    def unshrink(self, x2: np.ndarray) -> np.ndarray:
        """Map a solution of :meth:`shrunk`'s program back: ``Q_k = Q'_k + delta I``."""
        return ShrinkReduction.invert(x2, self)


@dataclass(frozen=True)
class MarginInverse:
    """What :meth:`MarginReduction.invert` needs: the fixed gamma and the original cones."""

    gamma_index: int
    gamma: float
    free_map: tuple[int, ...]  # original free indices kept, in the reduced order
    cones: Cones  # of the original program


@dataclass(frozen=True)
class MarginReduction:
    """Fix ``x[gamma_index] = gamma`` and maximise a common Gram eigenvalue margin lam.

    ``apply`` maps ``min c'x s.t. A x = b, x in K`` to

        minimise -lam  s.t.  A (x with Q_k = Q'_k + lam I) = b,  lam + s = lam_cap,
                             Q'_k PSD, s >= 0

    in the variable order ``[lam, free (without gamma), s, nonneg, psd (Q'_k)...]``
    and returns it with a :class:`MarginInverse`; ``invert`` maps a solution of
    the reduced program back to ``(x, lam)`` with ``Q_k = Q'_k + lam I`` (so every
    Gram block of x has smallest eigenvalue >= lam) and ``x[gamma_index] = gamma``.
    In cvxpy's terms a reduction: ``apply(problem) -> (problem, inverse_data)``.
    """

    gamma_index: int
    gamma: float
    lam_cap: float = 1.0

    def apply(self, prog: ConicProgram) -> tuple[ConicProgram, MarginInverse]:
        """The reduced program and the data to invert its solutions (see the class)."""
        A = prog.A.tocsc()
        m = A.shape[0]
        f = prog.cones.free
        keep_free = [i for i in range(f) if i != self.gamma_index]
        b = prog.b - A[:, self.gamma_index].toarray().ravel() * self.gamma
        # column of lam: A_psd @ svec(I) summed over blocks
        lam_col = sps.csc_matrix(A @ prog.psd_identity()).reshape(m, 1)
        rest = A[:, f:]
        top = sps.hstack([lam_col, A[:, keep_free], sps.csc_matrix((m, 1)), rest]).tocsr()
        cap = sps.csr_matrix(([1.0, 1.0], ([0, 0], [0, len(keep_free) + 1])), shape=(1, top.shape[1]))
        A2 = sps.vstack([top, cap]).tocsr()
        b2 = np.concatenate([b, [self.lam_cap]])
        c2 = np.zeros(top.shape[1])
        c2[0] = -1.0
        cones = Cones(1 + len(keep_free), 1 + prog.cones.nonneg, prog.cones.psd)
        inverse = MarginInverse(self.gamma_index, self.gamma, tuple(keep_free), prog.cones)
        return ConicProgram(A2, b2, c2, cones, dict(prog.meta)), inverse

    @staticmethod
    def invert(x2: np.ndarray, inverse: MarginInverse) -> tuple[np.ndarray, float]:
        """``(x, lam)`` of the original program from a solution ``x2`` of the reduced one."""
        lam = float(x2[0])
        nf = len(inverse.free_map)
        free = np.zeros(nf + 1)
        free[inverse.gamma_index] = inverse.gamma
        free[list(inverse.free_map)] = x2[1 : 1 + nf]
        rest = x2[1 + nf + 1 :].copy()  # after lam, the kept free variables and s
        nonneg = inverse.cones.nonneg
        psd_part = rest[nonneg:]
        pos = 0
        out_psd = []
        for n in inverse.cones.psd:
            k = svec_len(n)
            blk = psd_part[pos : pos + k].copy()
            i, j = svec_indices(n)
            blk[i == j] += lam
            out_psd.append(blk)
            pos += k
        return np.concatenate([free, rest[:nonneg]] + out_psd), lam

    def lift(self, x: np.ndarray, lam: float, inverse: MarginInverse) -> np.ndarray:
        """The reduced program's point for an original ``x`` (with x[gamma_index] =
        gamma) and a margin ``lam``: ``Q'_k = Q_k - lam I``, ``s = lam_cap - lam``
        (the forward map; ``invert(lift(x, lam)) == (x, lam)``)."""
        cones = inverse.cones
        free = x[list(inverse.free_map)]
        nonneg = x[cones.free : cones.free + cones.nonneg]
        blocks = []
        for o, n in zip(cones.psd_offsets(), cones.psd):
            blk = x[o : o + svec_len(n)].copy()
            i, j = svec_indices(n)
            blk[i == j] -= lam
            blocks.append(blk)
        return np.concatenate([[lam], free, [self.lam_cap - lam], nonneg] + blocks)


@dataclass(frozen=True)
class ShrinkReduction:
    """Shrink every PSD cone by ``delta``: ``min c'x s.t. A x = b, Q_k - delta I PSD``.

    ``apply`` substitutes ``Q_k = Q'_k + delta I``: the program in x' (the same columns and
    cones) is ``min c'x' s.t. A x' = b - delta A e, x' in K`` with e the vector of identity
    blocks (:meth:`ConicProgram.psd_identity`); the objective changes only by the constant
    ``delta c'e``, which ``invert`` restores with x = x' + delta e. Any solution of it is a
    point of the original program whose every Gram block has smallest eigenvalue at least
    delta, at the least objective (gamma) that allows: an interior point found by the same
    kind of solve as the first one (the margin program, gamma fixed and the common
    eigenvalue maximised, is another way to one, and not always as well posed for a
    back-end: F-16 plant order 3, Clarabel, issue 15).
    """

    delta: float

    def apply(self, prog: ConicProgram) -> ConicProgram:
        """The shrunk program: ``b - delta A e`` in place of b, delta in its meta."""
        e = prog.psd_identity()
        meta = dict(prog.meta)
        meta["shrink"] = float(self.delta)
        return ConicProgram(prog.A, prog.b - self.delta * (prog.A @ e), prog.c, prog.cones, meta)

    @staticmethod
    def invert(x2: np.ndarray, prog: ConicProgram) -> np.ndarray:
        """``x = x' + delta e`` (``prog`` is the shrunk program: its meta holds delta)."""
        return np.asarray(x2, dtype=float) + prog.meta["shrink"] * prog.psd_identity()
