"""Reductions of a :class:`~sosvv.conic.ConicProgram`: apply/invert pairs.

A reduction maps a program P to a program P' that a back-end solves better (or
in the form it reads), and maps solutions back. Each reduction here has

- ``reduced``: the program P' handed to the back-end;
- ``apply(x, y)``: a primal-dual pair of P -> the corresponding pair of P';
- ``invert(x', y')``: a pair of P' -> a pair of P (what sosvv reads back);
- ``offset`` and ``scale``: ``c'x = scale c''x' + offset`` and ``b'y = scale b''y' +
  offset`` on feasible points, so both objectives (the SOS bound and the moment
  bound) carry over (:class:`MomentDualisation` swaps the two: see there).

The reductions, P' and the inverse map, and who applies them:

- :class:`FreeElimination`: no free variables, ``y = y0 + Z z`` (:func:`base.solve`,
  setting ``free="eliminate"``);
- :class:`RowScaling`: ``(D A, D b / beta, c)``, ``x = beta x'``, ``y = D y'`` (SDPA,
  CSDP, DSDP; beta != 1 only for SDPA);
- :class:`FreeSplit`: ``x_f = x_+ - x_-``, both nonnegative (CSDP, DSDP with
  ``free="native"``: the SDPA file has no free variables);
- :class:`ObjectiveScaling`: ``(A, b, c / kappa)``, ``y = kappa y'`` (SDPA);
- :class:`SvecToFull`: the PSD blocks as full n x n matrices (SDPA's layout),
  ``x = svec(sym X)`` (SDPA);
- :class:`SlackForm`: Clarabel's ``G u + s = h`` with u = x (Clarabel, form sos);
- :class:`MomentDualisation`: Clarabel's form with u = y, the dual (Clarabel, form moment);
- :class:`Chain`: one after the other (SDPA: RowScaling, SvecToFull, ObjectiveScaling).

The margin re-solve (``sosvv.conic.MarginReduction``) is an apply/invert pair of
another kind: its program is not equivalent to P (gamma fixed, a Gram margin
maximised), so it has no objective offset; it lives in :mod:`sosvv.conic`.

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

import abc

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..conic import SQRT2, Cones, ConicProgram, smat, svec, svec_indices, svec_len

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


IDENTITY = "identity"  # an x_scale / y_scale: invert returns that vector unchanged


class Reduction(abc.ABC):
    """The shape every reduction here has (see the module docstring): ``program`` (P),
    ``reduced`` (P'), ``apply``, ``invert``, and ``c'x = scale c''x' + offset``,
    ``b'y = scale b''y' + offset``.

    ``x_scale`` / ``y_scale`` say what ``invert`` does to each vector: a factor f (a
    number or an array: ``x = f x'``), :data:`IDENTITY` (returned unchanged, and the
    other vector does not depend on it), or None (any other map). :class:`Chain` uses
    them to multiply consecutive scalings together before applying them (one rounding
    per entry, as a hand-written ``kappa * D * y'`` does)."""

    kind = "identity"
    offset = 0.0
    scale = 1.0
    x_scale = None
    y_scale = None

    @abc.abstractmethod
    def apply(self, x: np.ndarray, y: np.ndarray | None = None):
        """(x, y) of P -> (x', y') of P'."""

    @abc.abstractmethod
    def invert(self, x2: np.ndarray, y2: np.ndarray | None = None):
        """(x', y') of P' -> (x, y) of P."""


class FreeElimination(Reduction):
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


def row_norm_scale(program) -> np.ndarray:
    """``D_i = 1 / ||A_i||_2`` (the Euclidean norm of row i of A; 1 for an empty row)."""
    A = program.A.tocsr()
    r = np.sqrt(np.asarray(A.multiply(A).sum(axis=1)).ravel())
    return np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), 1.0)


class RowScaling(Reduction):
    """Scale the identities and the right-hand side::

        P':  min c'x'  s.t.  (D A) x' = D b / beta,  x' in K        x = beta x',  y = D y'

    with ``D = diag(d)`` positive (by default :func:`row_norm_scale`: each identity, i.e.
    each moment, divided by its Euclidean norm) and ``beta = max |D b|`` when
    ``rhs_scaling`` (1 otherwise, or if D b = 0). ``(D A)' y' = A' (D y')`` and
    ``(D b)' y' = b' (D y')``, so the moments of P are ``D y'``; ``c'x = beta c'x'`` and
    ``b'y = beta b''y'`` (``scale = beta``). SDPA, CSDP and DSDP solve P' (the F-16-like
    programs need it, ``shared/reference/solvers.md``); ``beta`` is SDPA's right-hand-side
    scaling (its infeasibility tests are relative to its initial point's scale).
    """

    kind = "row scaling"

    def __init__(self, program: ConicProgram, d: np.ndarray | None = None, *,
                 rhs_scaling: bool = False):
        self.program = program
        self.d = row_norm_scale(program) if d is None else np.asarray(d, dtype=float)
        A = program.A.tocsr()
        b = self.d * program.b
        self.beta = (float(np.abs(b).max(initial=0.0)) or 1.0) if rhs_scaling else 1.0
        self.scale = self.x_scale = self.beta
        self.y_scale = self.d
        meta = dict(program.meta)
        self.reduced = ConicProgram(sps.diags(self.d) @ A, b / self.beta, program.c,
                                    program.cones, meta)

    def apply(self, x, y=None):
        """(x, y) -> (x / beta, y / d)."""
        return (np.asarray(x, dtype=float) / self.beta,
                None if y is None else np.asarray(y, dtype=float) / self.d)

    def invert(self, x2, y2=None):
        """(x', y') -> (beta x', d y')."""
        return self.beta * x2, None if y2 is None else self.d * y2


class ObjectiveScaling(Reduction):
    """Scale the objective: ``P': min (c / kappa)'x, A x = b, x in K``; x is unchanged and
    the moments are ``y = kappa y'`` (``c - A'y = kappa (c/kappa - A'y')``), ``c'x = kappa
    c''x``, ``b'y = kappa b'y'`` (``scale = kappa``). ``kappa = max |c|`` (1 if c = 0 or
    ``enabled`` is False): SDPA's objective scaling, on the program it reads (after
    :class:`SvecToFull`, so kappa is the largest entry SDPA sees). ``program`` is any
    dataclass with fields ``A``, ``b``, ``c`` (:class:`ConicProgram` or :class:`FullProgram`).
    """

    kind = "objective scaling"

    def __init__(self, program, *, enabled: bool = True):
        self.program = program
        self.kappa = (float(np.abs(program.c).max(initial=0.0)) or 1.0) if enabled else 1.0
        self.scale = self.y_scale = self.kappa
        self.x_scale = IDENTITY
        self.reduced = dataclasses.replace(program, c=program.c / self.kappa)

    def apply(self, x, y=None):
        """(x, y) -> (x, y / kappa)."""
        return x, None if y is None else np.asarray(y, dtype=float) / self.kappa

    def invert(self, x2, y2=None):
        """(x', y') -> (x', kappa y')."""
        return x2, None if y2 is None else self.kappa * y2


class FreeSplit(Reduction):
    """Split each free variable into two nonnegative ones::

        P':  min c_f'(x_+ - x_-) + c_R'x_R  s.t.  A_f (x_+ - x_-) + A_R x_R = b,
             (x_+, x_-, x_nonneg) >= 0, Gram blocks PSD           x_f = x_+ - x_-

    (the nonnegative block of P' is [x_+, x_-, x_nonneg]). The dual is unchanged: ``c_f -
    A_f'y >= 0`` and ``-(c_f - A_f'y) >= 0`` are P's equalities ``A_f'y = c_f``; so are
    both objectives. The primal optimal set of P' is unbounded (``x_+ = x_- -> oo``), which
    CSDP tolerates (``perturbobj``) and DSDP does not (it eliminates them instead).
    ``apply`` splits into the positive and negative parts."""

    kind = "split free variables"
    y_scale = IDENTITY

    def __init__(self, program: ConicProgram):
        self.program = program
        k = program.cones
        f = k.free
        A = program.A.tocsc()
        self.reduced = ConicProgram(sps.hstack([A[:, :f], -A[:, :f], A[:, f:]]).tocsr(), program.b,
                                    np.concatenate([program.c[:f], -program.c[:f], program.c[f:]]),
                                    Cones(0, 2 * f + k.nonneg, k.psd), dict(program.meta))

    def apply(self, x, y=None):
        """(x, y) -> ([max(x_f, 0), max(-x_f, 0), x_R], y)."""
        f = self.program.cones.free
        x = np.asarray(x, dtype=float)
        return np.concatenate([np.maximum(x[:f], 0.0), np.maximum(-x[:f], 0.0), x[f:]]), y

    def invert(self, x2, y2=None):
        """(x', y) -> ([x_+ - x_-, x_R], y)."""
        f = self.program.cones.free
        return np.concatenate([x2[:f] - x2[f:2 * f], x2[2 * f:]]), y2


def svec_to_full_map(program: ConicProgram) -> sps.csc_matrix:
    """Sparse M (N_svec x N_full) such that ``A_full = A @ M`` and ``c_full = M' c``.

    Column q of A with svec coefficient a at off-diagonal (i, j) becomes a/sqrt 2 at
    the full positions (i, j) and (j, i) (column-major: i + j n); the free and
    nonnegative columns are copied. ``M vec(X) = svec(X)`` for a symmetric X."""
    k = program.cones
    nf = k.free + k.nonneg
    src, dst, w = [np.arange(nf)], [np.arange(nf)], [np.ones(nf)]
    fpos = nf
    for o, n in zip(k.psd_offsets(), k.psd):
        i, j = svec_indices(n)
        L = svec_len(n)
        diag = i == j
        idx = o + np.arange(L)
        src.append(idx)
        dst.append(fpos + i + j * n)
        w.append(np.where(diag, 1.0, 1.0 / SQRT2))
        off = ~diag
        src.append(idx[off])
        dst.append(fpos + j[off] + i[off] * n)
        w.append(np.full(int(off.sum()), 1.0 / SQRT2))
        fpos += n * n
    return sps.csc_matrix(
        (np.concatenate(w), (np.concatenate(src), np.concatenate(dst))),
        shape=(k.dim, fpos),
    )


def full_to_svec(program: ConicProgram, xf: np.ndarray) -> np.ndarray:
    """Full column-major PSD blocks -> svec: ``svec((X + X')/2)`` per block (the free and
    nonnegative entries copied)."""
    k = program.cones
    nf = k.free + k.nonneg
    out = [xf[:nf]]
    pos = nf
    for n in k.psd:
        X = xf[pos : pos + n * n].reshape((n, n), order="F")
        out.append(svec(0.5 * (X + X.T)))
        pos += n * n
    return np.concatenate(out)


@dataclass(eq=False)
class FullProgram:
    """``min c'x, A x = b, x in K`` with each PSD block of x stored as its full n x n
    matrix, column by column (n^2 entries; SeDuMi's and sdpap's layout): the cones are
    ``cones`` (the block sizes n), the vector layout is not :class:`ConicProgram`'s svec."""

    A: sps.csc_matrix
    b: np.ndarray
    c: np.ndarray
    cones: Cones
    meta: dict = field(default_factory=dict)


class SvecToFull(Reduction):
    """The svec <-> full map (see :mod:`sosvv.conic` for svec)::

        P':  min (M'c)'X  s.t.  (A M) X = b,  X in K (full blocks)      x = M X = svec(sym X)

    with M from :func:`svec_to_full_map`: ``a svec(X)_ij = (a / sqrt 2)(X_ij + X_ji)``, so
    P' is P; y and both objectives are unchanged. ``invert`` symmetrises each full block
    before packing (a solver's X may be symmetric only to rounding)."""

    kind = "svec to full"
    y_scale = IDENTITY

    def __init__(self, program: ConicProgram):
        self.program = program
        self.M = M = svec_to_full_map(program)
        self.reduced = FullProgram((program.A @ M).tocsc(), program.b, M.T @ program.c,
                                   program.cones, dict(program.meta))

    def apply(self, x, y=None):
        """(x, y) -> (vec of every block's smat(x_k), y)."""
        k = self.program.cones
        nf = k.free + k.nonneg
        parts = [np.asarray(x[:nf], dtype=float)]
        for o, n in zip(k.psd_offsets(), k.psd):
            parts.append(smat(x[o:o + svec_len(n)]).ravel(order="F"))
        return np.concatenate(parts), y

    def invert(self, x2, y2=None):
        """(X, y) -> (svec of every symmetrised block, y)."""
        return full_to_svec(self.program, x2), y2


@dataclass(eq=False)
class ClarabelProgram:
    """Clarabel's form ``min q'u + u'Pu/2  s.t.  G u + s = h,  s in C`` with C the product
    of a zero cone of ``zero`` rows, ``nonneg`` nonnegative rows and the PSD triangle cones
    ``psd`` (svec, in this order); its dual is ``max -h'z, G'z + q = 0 (P = 0), z in C*``."""

    P: sps.csc_matrix
    q: np.ndarray
    G: sps.csc_matrix
    h: np.ndarray
    zero: int
    nonneg: int
    psd: tuple


class SlackForm(Reduction):
    """P in Clarabel's form with u = x (``form="sos"``)::

        min c'u  s.t.  [A; 0 -I] u + s = [b; 0],  s in {0}^m x K       x = u,  y = -z_{1..m}

    (one zero-cone row per identity, one row ``-x_K + s = 0`` per cone entry). Clarabel's
    dual ``z`` has ``G'z + c = 0``: ``z_K = c_K - A_K'y`` (the dual slack) and the moments
    are ``y = -z_{1..m}``; ``c'x = q'u``, ``b'y = -h'z`` (scale 1)."""

    kind = "clarabel sos form"
    x_scale = IDENTITY

    def __init__(self, program: ConicProgram):
        self.program = program
        A, b, c = program.A, program.b, program.c
        m, N = A.shape
        f = program.cones.free
        nK = N - f
        G = sps.vstack([A, sps.hstack([sps.csr_matrix((nK, f)), -sps.identity(nK)])]).tocsc()
        k = program.cones
        self.reduced = ClarabelProgram(sps.csc_matrix((N, N)), c, G,
                                       np.concatenate([b, np.zeros(nK)]), m, k.nonneg, k.psd)

    def apply(self, x, y=None):
        """(x, y) -> (u = x, z = [-y; (c - A'y)_K])."""
        if y is None:
            return x, None
        P = self.program
        s = P.c - P.A.T @ y
        return x, np.concatenate([-np.asarray(y, dtype=float), s[P.cones.free:]])

    def invert(self, x2, y2=None):
        """(u, z) -> (x = u, y = -z_{1..m})."""
        m = self.program.A.shape[0]
        return x2, None if y2 is None else -y2[:m]


class MomentDualisation(Reduction):
    """P's dual (the moment program) in Clarabel's form, u = y (``form="moment"``)::

        min -b'u  s.t.  A'u + s = c,  s in {0}^f x K                   y = u,  x = z

    Clarabel's dual variable z (``A z = b``, z in R^f x K) is x. The roles of the two
    objectives swap: ``b'y = -q'u`` (Clarabel's primal objective) and ``c'x = h'z``
    (minus Clarabel's dual objective ``-h'z``); ``scale = -1`` with the swap, offset 0."""

    kind = "dualise to the moment program"
    scale = -1.0

    def __init__(self, program: ConicProgram):
        self.program = program
        k = program.cones
        m = program.A.shape[0]
        self.reduced = ClarabelProgram(sps.csc_matrix((m, m)), -program.b, program.A.T.tocsc(),
                                       program.c, k.free, k.nonneg, k.psd)

    def apply(self, x, y=None):
        """(x, y) -> (u = y, z = x)."""
        return y, x

    def invert(self, x2, y2=None):
        """(u, z) -> (x = z, y = u)."""
        return y2, x2


def _times(p, f):
    """The factor ``p`` then ``f`` (either may be :data:`IDENTITY`): ``p f``."""
    return f if p is IDENTITY else p if f is IDENTITY else p * f


def _scaled(p, v):
    """``p v`` (``v`` itself for :data:`IDENTITY` or a missing vector)."""
    return v if p is IDENTITY or v is None else p * v


class Chain(Reduction):
    """Reductions applied one after the other: ``reductions[0]`` to P, each next one to
    the previous one's ``reduced``; ``apply`` runs them forwards, ``invert`` backwards;
    ``scale`` is the product of the scales and ``offset`` composes
    (``c'x = s1 (s2 c''x'' + o2) + o1``).

    ``invert`` multiplies consecutive scalings (``x_scale`` / ``y_scale``, see
    :class:`Reduction`) together and applies the product once, when a map that is not a
    scaling of that vector comes or at the end: ``RowScaling(d, beta)``, ``SvecToFull``,
    ``ObjectiveScaling(kappa)`` give ``x = beta svec(sym X)`` and ``y = (kappa d) y'``."""

    kind = "chain"

    def __init__(self, *reductions: Reduction):
        self.reductions = reductions
        self.program = reductions[0].program
        self.reduced = reductions[-1].reduced
        self.scale, self.offset = 1.0, 0.0
        for r in reductions:
            self.offset += self.scale * r.offset
            self.scale *= r.scale

    def apply(self, x, y=None):
        """(x, y) of P through every reduction, first to last."""
        for r in self.reductions:
            x, y = r.apply(x, y)
        return x, y

    def invert(self, x2, y2=None):
        """(x', y') of the last reduced program back through every reduction, last to first."""
        vals, pending = [x2, y2], [IDENTITY, IDENTITY]
        for r in reversed(self.reductions):
            scales = (r.x_scale, r.y_scale)
            if all(f is not None for f in scales):  # a scaling of both: fused with the pending factors
                pending = [_times(p, f) for p, f in zip(pending, scales)]
                continue
            for k, f in enumerate(scales):
                if f is not IDENTITY:  # r changes this vector: the pending factor first
                    vals[k], pending[k] = _scaled(pending[k], vals[k]), IDENTITY
            vals = list(r.invert(*vals))
        return _scaled(pending[0], vals[0]), _scaled(pending[1], vals[1])


class FreeScaling(Reduction):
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
    y_scale = IDENTITY  # x = S x' (``x_scale``, set per program); y is unchanged

    def __init__(self, program: ConicProgram):
        f = program.cones.free
        A = program.A.tocsc()
        norms = np.sqrt(np.asarray(A[:, :f].multiply(A[:, :f]).sum(axis=0)).ravel())
        self.program = program
        self.s = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
        S = np.ones(A.shape[1])
        S[:f] = self.s
        self._S = S
        self.x_scale = S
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
    ``program`` (x, y, both objectives recomputed on ``program``; a new result, the back-end's
    is not changed); the reduction's sizes go in ``info``."""
    res = run(reduction.reduced, settings, verbose)
    changes = {}
    if res.x is not None:
        x, y = reduction.invert(res.x, res.y)
        changes = {"x": x, "y": y}
        if res.status.has_iterate:
            changes["primal_objective"] = float(program.c @ x)
            changes["dual_objective"] = float(program.b @ y) if y is not None else float("nan")
    meta = reduction.reduced.meta["reduction"]
    info = {**res.info, "free_variables": "eliminated", "pivots": meta["rank"],
            "reduced_rows": meta["rows"][1], "reduced_nonzeros": meta["nonzeros"][1]}
    return dataclasses.replace(res, **changes, info=info)


__all__ = ["Reduction", "FreeElimination", "RowScaling", "FreeSplit", "ObjectiveScaling", "SvecToFull",
           "SlackForm", "MomentDualisation", "Chain", "FreeScaling", "FullProgram", "ClarabelProgram",
           "row_norm_scale", "svec_to_full_map", "full_to_svec", "solve_reduced"]
