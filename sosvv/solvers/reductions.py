"""Reductions of a :class:`~sosvv.conic.ConicProgram`: apply/invert pairs.

A reduction maps a program P to a program P' that a back-end solves better,
and maps solutions back. Each reduction here has

- ``reduced``: the program P' handed to the back-end;
- ``apply(x, y)``: a primal-dual pair of P -> the corresponding pair of P';
- ``invert(x', y')``: a pair of P' -> a pair of P (what sosvv reads back);
- ``offset``: ``c'x = c''x' + offset`` and ``b'y = b''y' + offset`` on feasible
  points, so both objectives (the SOS bound and the moment bound) carry over.

:class:`FreeElimination` removes the free variables (gamma and v's
coefficients of the SOS program) so that a back-end without free variables
(CSDP, DSDP, SDPA through an SDPA file) sees only cone blocks and no
unbounded optimal face (which splitting ``x_f = x_+ - x_-`` creates).

The free variables enter linearly: ``A_f x_f + A_K x_K = b``. Choose r =
rank(A_f) pivot pairs (row, free column) by a sparse Markowitz elimination on
A_f (threshold pivoting, u = 0.2 by default; the cost of a pivot counts the Gram entries
its row would copy into the other rows, so rows that no other row needs --
column singletons, e.g. the initial identity's constant row for gamma -- go
first and cost nothing). With B the pivot rows, N the others and
``G = A_fN A_fB^{-1}``::

    P':  min (c_K - A_KB' w)' x_K + w' b_B
         s.t. (A_KN - G A_KB) x_K = b_N - G b_B,   x_K in K,      w = A_fB^{-T} c_f

i.e. the rows of P' are the combinations ``Z' A`` with Z = [-G'; I] a basis of
the left null space of A_f. The dual of P' is over z in R^{|N|}; the moments of P
are ``y = y0 + Z z``: ``y_N = z``, ``y_B = w - G' z``, so ``A_f' y = c_f`` (the
moment side's equalities: mass 1 and the Liouville identities tested on v's
monomials) holds by construction, and ``c_K - A_K' y = c2 - A2' z``: the Gram
matrices and the moments come out of the same solve, the moment bound is
``b'y = b2'z + w'b_B``.

Recovery of the free variables (``invert``): given x_K,

    x_f = argmin || A_f x_f - (b - A_K x_K) ||_2 = A_f^+ (b - A_K x_K),

computed by LSMR started from the pivot solution ``A_fB^{-1}(b_B - A_KB x_K)``
(exact when x_K satisfies P''s rows; the least-squares form spreads any
residual of an inexact x_K over all identities instead of leaving it on the
non-pivot rows). Free columns that are linearly dependent (none in sosvv's
programs) start at 0 and get LSMR's correction; when c_f is not in A_f's row space
the reduced program would be another program (``consistent`` is False) and
:func:`sosvv.solvers.base.solve` keeps the native form.

Measured (benchmarks/results/solvers_forms.md): Gram nonzeros 1.5-8x those of A_K
(vdp2 d=6 16e3 -> 128e3, cubic4 d=4 40e3 -> 119e3; the dense LU it replaced gave
2.8e5 already at cubic4 d=3), built in 0.1-0.3 s; CSDP is faster on the split
form, DSDP needs this one, SDPA and Clarabel are more accurate with it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..conic import Cones, ConicProgram

# threshold partial pivoting: |a_ip| >= u max_k |a_kp|. 0.2 keeps the fill low (cubic4 d=4:
# 39.6e3 Gram nonzeros -> 138e3, against 3.0e6 at u = 0.5); DSDP needs u = 1 (plain partial
# pivoting: at u = 0.2 its moment bound on vdp2 d=4 stopped 6 % low, "small steps")
PIVOT_THRESHOLD = 0.2
_DROP = 1e-14  # |entries| below _DROP * max|G| in G are round-off of exact cancellations


def _markowitz_pivots(Af: sps.csr_matrix, gram_support: list, threshold: float, ncand: int = 8):
    """Pivot sequence [(row, col)] of a sparse Gaussian elimination of the columns of Af.

    Numeric elimination on dicts (Af is small: free columns only); ``gram_support[i]``
    lists the Gram columns of row i (kept exact as rows are combined). A pivot (i, p)
    costs (count_p - 1) * (|Gram support of row i| + len(row_i) - 1): the entries row i
    would add to the other rows holding column p. Among the ``ncand`` columns of
    smallest count, the cheapest pivot passing the threshold test is taken.
    """
    m, f = Af.shape
    rows = [dict() for _ in range(m)]
    coo = Af.tocoo()
    for i, j, v in zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist()):
        if v != 0.0:
            rows[i][j] = rows[i].get(j, 0.0) + v
    cols = [set() for _ in range(f)]
    for i, r in enumerate(rows):
        for j in r:
            cols[j].add(i)
    # the Gram columns each row holds (exact supports, updated as rows are combined)
    ksup = [set(r) for r in gram_support]
    scale = max((abs(v) for r in rows for v in r.values()), default=1.0)
    tiny = 1e-12 * scale
    alive_cols = set(j for j in range(f) if cols[j])
    used_rows = set()
    pivots = []
    while alive_cols:
        cand = sorted(alive_cols, key=lambda j: len(cols[j]))[:ncand]
        best = None
        for p in cand:
            colmax = max(abs(rows[i][p]) for i in cols[p])
            if colmax <= tiny:
                continue
            cp = len(cols[p]) - 1
            for i in cols[p]:
                a = abs(rows[i][p])
                if a < threshold * colmax:
                    continue
                cost = cp * (len(ksup[i]) + len(rows[i]) - 1)
                key = (cost, -a / colmax)
                if best is None or key < best[0]:
                    best = (key, i, p)
        if best is None:  # the remaining columns are (numerically) dependent
            break
        _, i, p = best
        piv_row = rows[i]
        apiv = piv_row[p]
        for k in list(cols[p]):
            if k == i:
                continue
            rk = rows[k]
            fac = rk[p] / apiv
            for j, v in piv_row.items():
                nv = rk.get(j, 0.0) - fac * v
                if j == p or abs(nv) <= 1e-15 * scale:
                    if j in rk:
                        del rk[j]
                        cols[j].discard(k)
                else:
                    if j not in rk:
                        cols[j].add(k)
                    rk[j] = nv
            ksup[k] |= ksup[i]
        for j in piv_row:
            cols[j].discard(i)
        alive_cols.discard(p)
        cols[p] = set()
        used_rows.add(i)
        rows[i] = {}
        pivots.append((i, p))
        alive_cols = set(j for j in alive_cols if cols[j])
    return pivots


class FreeElimination:
    """Remove the free variables of a program exactly (see the module docstring)."""

    kind = "eliminate free variables"

    def __init__(self, program: ConicProgram, threshold: float = PIVOT_THRESHOLD):
        import scipy.sparse.linalg as spl

        k = program.cones
        f = k.free
        self.program = program
        A = program.A.tocsc()
        m = A.shape[0]
        self.Af = A[:, :f].tocsr()
        AK = A[:, f:].tocsr()
        if f:
            pivots = _markowitz_pivots(self.Af, np.split(AK.indices, AK.indptr[1:-1]), threshold)
        else:
            pivots = []
        self.r = r = len(pivots)
        B = np.array([i for i, _ in pivots], dtype=np.int64)
        cols = np.array([p for _, p in pivots], dtype=np.int64)
        mask = np.ones(m, dtype=bool)
        mask[B] = False
        N = np.flatnonzero(mask)
        self.B, self.N, self.cols = B, N, cols
        if r:
            AfB = self.Af[B][:, cols].tocsc()
            # the pivot order is the elimination order: no further pivoting
            self._lu = spl.splu(AfB, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                options={"SymmetricMode": False})
            AfN = self.Af[N][:, cols]
            Gt = self._lu.solve(AfN.T.toarray(), trans="T") if len(N) else np.zeros((r, 0))
            Gt[np.abs(Gt) < _DROP * max(np.abs(Gt).max(initial=0.0), 1e-300)] = 0.0
            self.G = sps.csr_matrix(Gt.T)
            self.w = self._lu.solve(program.c[:f][cols].astype(float), trans="T")
        else:
            self._lu = None
            self.G = sps.csr_matrix((len(N), 0))
            self.w = np.zeros(0)
        self.AKB = AK[B]
        A2 = (AK[N] - self.G @ self.AKB).tocsr()
        A2.eliminate_zeros()
        b = program.b
        b2 = b[N] - self.G @ b[B]
        c2 = program.c[f:] - self.AKB.T @ self.w
        self.offset = float(self.w @ b[B])
        # dependent free columns (r < f) are fixed at 0: that leaves the feasible set of x_K
        # unchanged, and the program itself too iff c_f lies in the row space of A_f (else the
        # SOS side is unbounded: the moment side has no point with A_f' y = c_f)
        y0 = np.zeros(m)
        y0[B] = self.w
        cf = program.c[:f]
        self.consistent = bool(np.abs(self.Af.T @ y0 - cf).max(initial=0.0)
                               <= 1e-9 * (1.0 + np.abs(cf).max(initial=0.0)))
        meta = dict(program.meta)
        meta["reduction"] = {"kind": self.kind, "free": f, "rank": r,
                             "rows": [m, len(N)], "nonzeros": [int(A.nnz), int(A2.nnz)]}
        self.reduced = ConicProgram(A2, b2, c2, Cones(0, k.nonneg, k.psd), meta)

    # -------------------------------------------------------------- maps
    def apply(self, x: np.ndarray, y: np.ndarray | None = None):
        """(x, y) of the program -> (x_K, z) of the reduced program."""
        f = self.program.cones.free
        xK = np.asarray(x, dtype=float)[f:].copy()
        z = None if y is None else np.asarray(y, dtype=float)[self.N].copy()
        return xK, z

    def free_part(self, xK: np.ndarray) -> np.ndarray:
        """x_f = A_f^+ (b - A_K x_K) (LSMR from the pivot solution)."""
        import scipy.sparse.linalg as spl

        P = self.program
        f = P.cones.free
        xf = np.zeros(f)
        if not f:
            return xf
        rhs = P.b - P.A[:, f:] @ xK
        if self.r:
            xf[self.cols] = self._lu.solve(rhs[self.B].astype(float))
        d = spl.lsmr(self.Af, rhs - self.Af @ xf, atol=1e-16, btol=1e-16, conlim=1e12,
                     maxiter=10 * f)[0]
        return xf + d

    def invert(self, xK: np.ndarray, z: np.ndarray | None = None):
        """(x_K, z) of the reduced program -> (x, y) of the program."""
        xK = np.asarray(xK, dtype=float)
        x = np.concatenate([self.free_part(xK), xK])
        if z is None:
            return x, None
        y = np.zeros(self.program.A.shape[0])
        y[self.N] = z
        if self.r:
            y[self.B] = self.w - self.G.T @ np.asarray(z, dtype=float)
        return x, y


class FreeScaling:
    """Scale every free column of ``A`` to unit Euclidean norm: ``x_f = s * x_f'``.

    The free variables of sosvv's SOS programs are gamma and the value function's
    coefficients; a coefficient of v enters every Liouville identity it appears in with the
    vector field's coefficients, which on the F-16 MRAC loops (normalised time, adaptive
    gain) reach 3e7 (column norms 1 .. 6e7 against Gram columns 0.03 .. 1.3e3). Split into
    ``x_+ - x_-`` in CSDP's LP block, such columns left CSDP stuck at the edge of primal
    feasibility with a 40 % duality gap (case-1 MRAC order 3); and a row scaling alone cannot
    help, since each such row is then dominated by its free entries and the Gram entries
    of the row are left at down to 4e-8 of its norm. Scaled here, the same split solves to
    optimality with the program's sparsity kept (benchmarks/results/f16_csdp.md).

    ``reduced`` is ``min (S c)'x', (A S) x' = b, x' in K`` with S = diag(s, 1, ..., 1):
    the same cone, rows and right-hand side, so the moments ``y`` are unchanged,
    ``c - A'y`` becomes ``S (c - A'y)`` (the cone part is the same), and both objectives
    carry over exactly (``offset`` 0).
    """

    kind = "scale free columns"
    offset = 0.0

    def __init__(self, program: ConicProgram):
        f = program.cones.free
        A = program.A.tocsc()
        norms = np.sqrt(np.asarray(A[:, :f].multiply(A[:, :f]).sum(axis=0)).ravel())
        self.program = program
        self.s = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
        S = np.ones(A.shape[1])
        S[:f] = self.s
        self._S = S
        meta = dict(program.meta)
        meta["reduction"] = {"kind": self.kind, "free": f,
                             "norms": [float(norms.min(initial=0.0)), float(norms.max(initial=0.0))]}
        self.reduced = ConicProgram((A @ sps.diags(S)).tocsr(), program.b, S * program.c,
                                    program.cones, meta)

    def apply(self, x: np.ndarray, y: np.ndarray | None = None):
        """(x, y) of the program -> (x', y) of the scaled program."""
        return np.asarray(x, dtype=float) / self._S, y

    def invert(self, x: np.ndarray, y: np.ndarray | None = None):
        """(x', y) of the scaled program -> (x, y) of the program."""
        return self._S * np.asarray(x, dtype=float), y


def solve_reduced(reduction, run, program: ConicProgram, settings: dict, verbose: bool):
    """Run a back-end's ``run`` on ``reduction.reduced`` and map its result back to
    ``program`` (x, y, both objectives); the reduction's sizes go in ``info``."""
    res = run(reduction.reduced, settings, verbose)
    if res.x is not None:
        res.x, res.y = reduction.invert(res.x, res.y)
        if res.status.has_iterate:
            res.primal_objective = float(program.c @ res.x)
            res.dual_objective = float(program.b @ res.y) if res.y is not None else float("nan")
    meta = reduction.reduced.meta["reduction"]
    res.info["free_variables"] = "eliminated"
    res.info["pivots"] = meta["rank"]
    res.info["reduced_rows"] = meta["rows"][1]
    res.info["reduced_nonzeros"] = meta["nonzeros"][1]
    return res


__all__ = ["FreeElimination", "FreeScaling", "solve_reduced"]
