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
    M = np.asarray(M, dtype=float)
    i, j = svec_indices(M.shape[0])
    w = np.where(i == j, 1.0, SQRT2)
    return M[i, j] * w


def smat(v: np.ndarray) -> np.ndarray:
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
    free: int
    nonneg: int = 0
    psd: tuple[int, ...] = ()

    @property
    def dim(self) -> int:
        return self.free + self.nonneg + sum(svec_len(n) for n in self.psd)

    def psd_offsets(self) -> list[int]:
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
        return self.A.shape

    def blocks(self, x: np.ndarray) -> list[np.ndarray]:
        """Unpack the PSD part of a primal vector into full symmetric matrices."""
        return [smat(x[o : o + svec_len(n)]) for o, n in zip(self.cones.psd_offsets(), self.cones.psd)]

    def summary(self) -> dict:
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
        d = np.load(path)
        A = sps.csr_matrix((d["A_data"], d["A_indices"], d["A_indptr"]), shape=tuple(d["A_shape"]))
        return cls(A, d["b"], d["c"], Cones(int(d["free"]), int(d["nonneg"]), tuple(int(n) for n in d["psd"])))

    def with_margin(self, gamma_index: int, gamma_value: float, lam_cap: float = 1.0) -> "ConicProgram":
        """Fix x[gamma_index] = gamma_value and maximise a common eigenvalue margin.

        Substitutes every Gram block ``Q_k = Q'_k + lam I`` with ``Q'_k`` PSD,
        adds ``lam`` as a free variable with ``lam + s = lam_cap, s >= 0`` and
        minimises ``-lam``. New variable order: ``[lam, free (without gamma),
        s, nonneg, psd...]``; ``meta['margin']`` records how to map back.
        """
        A = self.A.tocsc()
        m, N = A.shape
        f = self.cones.free
        keep_free = [i for i in range(f) if i != gamma_index]
        b = self.b - A[:, gamma_index].toarray().ravel() * gamma_value
        # column of lam: A_psd @ svec(I) summed over blocks
        ident = np.zeros(N)
        for o, n in zip(self.cones.psd_offsets(), self.cones.psd):
            i, j = svec_indices(n)
            ident[o : o + svec_len(n)] = (i == j).astype(float)
        lam_col = sps.csc_matrix(A @ ident).reshape(m, 1)
        rest = A[:, f:]
        top = sps.hstack([lam_col, A[:, keep_free], sps.csc_matrix((m, 1)), rest]).tocsr()
        cap = sps.csr_matrix(([1.0, 1.0], ([0, 0], [0, len(keep_free) + 1])), shape=(1, top.shape[1]))
        A2 = sps.vstack([top, cap]).tocsr()
        b2 = np.concatenate([b, [lam_cap]])
        c2 = np.zeros(top.shape[1])
        c2[0] = -1.0
        cones = Cones(1 + len(keep_free), 1 + self.cones.nonneg, self.cones.psd)
        meta = dict(self.meta)
        meta["margin"] = {"gamma_index": gamma_index, "gamma": gamma_value, "free_map": keep_free}
        return ConicProgram(A2, b2, c2, cones, meta)

    def unmargin(self, x2: np.ndarray) -> tuple[np.ndarray, float]:
        """Map a solution of :meth:`with_margin`'s program back: (x, lam)."""
        mm = self.meta["margin"]
        lam = float(x2[0])
        nf = len(mm["free_map"])
        f = nf + 1
        free = np.zeros(f)
        free[mm["gamma_index"]] = mm["gamma"]
        free[[i for i in range(f) if i != mm["gamma_index"]]] = x2[1 : 1 + nf]
        rest = x2[1 + nf + 1 :].copy()
        nonneg_extra = self.cones.nonneg - 1
        psd_part = rest[nonneg_extra:]
        pos = 0
        out_psd = []
        for n in self.cones.psd:
            k = svec_len(n)
            blk = psd_part[pos : pos + k].copy()
            i, j = svec_indices(n)
            blk[i == j] += lam
            out_psd.append(blk)
            pos += k
        x = np.concatenate([free, rest[:nonneg_extra]] + out_psd)
        return x, lam
