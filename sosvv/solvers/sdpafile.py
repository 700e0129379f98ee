"""SDPA sparse files (``.dat-s``) for the subprocess back-ends (CSDP, DSDP).

The file format (SDPA manual, section "sparse format"; CSDP and DSDP read it as is)
describes the pair

    (file primal)  minimise   sum_i c_i x_i   s.t.  F(x) = sum_i x_i F_i - F_0  PSD, x free
    (file dual)    maximise   F_0 . Y         s.t.  F_i . Y = c_i,  Y PSD

CSDP names the file dual its *primal* (``max tr(C X), tr(A_i X) = a_i, X PSD``
with C = F_0, A_i = F_i, a = c) and the file primal its *dual* (``min a'y,
sum y_i A_i - C = Z PSD``); DSDP names the file primal its dual (``max b'y,
C - sum A_i y_i = S PSD``, with b = -c, C = -F_0, A_i = -F_i).

How sosvv's program goes in (:class:`sosvv.conic.ConicProgram`, SeDuMi layout
``min c'x, A x = b, x in R^f x R_+^l x S_+...``, dual ``max b'y, c - A'y in K``):

- the Gram blocks are the file's Y (CSDP's X): one constraint per moment, so the
  Schur complement is m x m, as for SDPA and SeDuMi (never the number of Gram
  entries: that is the image/kernel form that made YALMIP 50x slower);
- ``F_i`` = row i of A written as a block-diagonal symmetric matrix (svec
  coefficient ``a`` off the diagonal -> ``a / sqrt 2`` at (p, q), stored once:
  the format lists the upper triangle of a symmetric matrix), ``c_i = b_i``,
  ``F_0 = -c`` (so CSDP maximises ``-c'x``);
- the file's x is then **minus the moments**: ``sum_i x_i F_i - F_0 = c + A'x``,
  so ``y = -x`` satisfies ``c - A'y in K`` and ``b'y = -c_file'x``.

Free variables. Neither CSDP nor DSDP has free *cone* variables: their free
vectors are the file's x (here: the moments). The SOS program has free variables
(gamma and v's coefficients), and its moment side correspondingly has equalities
``A_f'y = c_f`` (the Liouville identities tested on v's monomials). No SDPA-file
layout removes both without changing m: putting the free variables among the
file's x instead would need the Gram matrices to be affine in free parameters,
i.e. one free variable per Gram entry beyond the identities (the image form,
m in the thousands). So each free variable is **split** into ``x_+ - x_-`` in
a diagonal (LP) block of the file's Y; the equalities on the moments become the
LP pair ``c_f - A_f'y >= 0``, ``-(c_f - A_f'y) >= 0``. That makes the primal
optimal set unbounded along ``x_+ = x_- -> oo``; CSDP's default ``perturbobj=1``
exists for exactly this, and DSDP's dual-scaling iterates keep both LP slacks
positive by construction. The split is recovered exactly (``x_f = x_+ - x_-``).
The alternative, eliminating the free columns by an LU of ``A_f`` (m shrinks by
f, :class:`Elimination`), fills in the Gram columns: measured for CSDP on cubic4
d=3 (m = 882, 127 free, nonzeros 8.3e3 -> 2.8e5) 24.2 CPU s and 47 iterations
against 11.1 s and 49 with the split, the same bound to 1e-7 (and 2-4x slower
for SDPA, ``sdpa_backend``). So CSDP gets the split; DSDP, which cannot work
with it, gets the elimination (``dsdp_backend``).

Nonnegative variables go into the same LP block unchanged.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..conic import SQRT2, ConicProgram, svec_indices, svec_len


def _entry_coords(program: ConicProgram):
    """For every column q of A (svec / free / nonneg layout) its file coordinates.

    Returns arrays (block, row, col, weight, col2, w2) where block/row/col are
    1-based file coordinates of the (first) entry and weight the factor applied to
    the svec coefficient; free columns have a second entry (the x_- copy) given
    by col2 (>= 0) with weight w2 = -1 in the same LP block. Non-free columns
    have col2 = -1.
    """
    k = program.cones
    nf, nl = k.free, k.nonneg
    N = k.dim
    blk = np.zeros(N, dtype=np.int64)
    row = np.zeros(N, dtype=np.int64)
    col = np.zeros(N, dtype=np.int64)
    wt = np.ones(N)
    col2 = np.full(N, -1, dtype=np.int64)
    lp_block = len(k.psd) + 1  # PSD blocks first, the LP block last
    has_lp = nf + nl > 0
    if has_lp:
        # LP block: [x_+ (nf), x_- (nf), nonneg (nl)], diagonal entries
        blk[: nf + nl] = lp_block
        row[:nf] = col[:nf] = np.arange(1, nf + 1)
        col2[:nf] = np.arange(nf + 1, 2 * nf + 1)
        row[nf : nf + nl] = col[nf : nf + nl] = np.arange(2 * nf + 1, 2 * nf + nl + 1)
    for b, (o, n) in enumerate(zip(k.psd_offsets(), k.psd), start=1):
        i, j = svec_indices(n)
        L = svec_len(n)
        sl = slice(o, o + L)
        blk[sl] = b
        row[sl] = i + 1
        col[sl] = j + 1
        wt[sl] = np.where(i == j, 1.0, 1.0 / SQRT2)
    return blk, row, col, wt, col2


def block_struct(program: ConicProgram) -> list[int]:
    k = program.cones
    out = [int(n) for n in k.psd]
    if k.free + k.nonneg:
        out.append(-(2 * k.free + k.nonneg))
    return out


def _fmt_rows(mat, blk, row, col, val) -> list[str]:
    order = np.lexsort((col, row, blk, mat))
    mat, blk, row, col, val = mat[order], blk[order], row[order], col[order], val[order]
    return [f"{a} {b} {c} {d} {v!r}" for a, b, c, d, v in
            zip(mat.tolist(), blk.tolist(), row.tolist(), col.tolist(), val.tolist())]


def write_sdpa(program: ConicProgram, path, *, row_scale: np.ndarray | None = None) -> dict:
    """Write ``program`` (optionally with row i of A, b scaled by ``row_scale[i]``)
    as an SDPA sparse file; return the layout needed to read a solution back."""
    A = program.A.tocoo()
    m, N = A.shape
    D = np.ones(m) if row_scale is None else np.asarray(row_scale, dtype=float)
    b = D * program.b
    blk, row, col, wt, col2 = _entry_coords(program)
    # F_i entries (i = 1..m): A's nonzeros
    q = A.col
    vals = A.data * D[A.row] * wt[q]
    mats = [A.row + 1]
    blks, rows, cols, vs = [blk[q]], [row[q]], [col[q]], [vals]
    free = col2[q] >= 0
    if free.any():  # the x_- copy of a free column
        mats.append(A.row[free] + 1)
        blks.append(blk[q[free]])
        rows.append(col2[q[free]])
        cols.append(col2[q[free]])
        vs.append(-vals[free])
    # F_0 = -c
    cq = np.flatnonzero(program.c)
    cv = -program.c[cq] * wt[cq]
    mats.append(np.zeros(len(cq), dtype=np.int64))
    blks.append(blk[cq]); rows.append(row[cq]); cols.append(col[cq]); vs.append(cv)
    cfree = cq[col2[cq] >= 0]
    if len(cfree):
        mats.append(np.zeros(len(cfree), dtype=np.int64))
        blks.append(blk[cfree]); rows.append(col2[cfree]); cols.append(col2[cfree])
        vs.append(program.c[cfree])
    mat = np.concatenate(mats)
    bl = np.concatenate(blks)
    rw = np.concatenate(rows)
    cl = np.concatenate(cols)
    val = np.concatenate(vs)
    # merge duplicates (none expected, but the format forbids them)
    key = np.stack([mat, bl, rw, cl])
    uniq, inv = np.unique(key, axis=1, return_inverse=True)
    inv = np.asarray(inv).ravel()
    merged = np.zeros(uniq.shape[1])
    np.add.at(merged, inv, val)
    keep = merged != 0.0
    structs = block_struct(program)
    lines = [
        '"sosvv ConicProgram (SeDuMi layout), see sosvv/solvers/sdpafile.py"',
        str(m),
        str(len(structs)),
        " ".join(str(s) for s in structs),
        " ".join(repr(float(v)) for v in b) if m else "",
    ]
    lines += _fmt_rows(uniq[0][keep], uniq[1][keep], uniq[2][keep], uniq[3][keep], merged[keep])
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return {"m": m, "structs": structs, "D": D}


def read_blocks(lines, structs) -> dict:
    """Parse ``matno blk i j value`` lines into {matno: [dense block arrays]}."""
    out: dict = {}
    for ln in lines:
        parts = ln.replace(",", " ").split()
        if len(parts) != 5:
            continue
        mno, b, i, j = (int(p) for p in parts[:4])
        v = float(parts[4])
        blocks = out.setdefault(mno, [np.zeros((abs(s), abs(s))) if s > 0 else np.zeros(abs(s))
                                     for s in structs])
        B = blocks[b - 1]
        if structs[b - 1] > 0:
            B[i - 1, j - 1] = v
            B[j - 1, i - 1] = v
        else:
            B[i - 1] = v
    return out


def x_from_blocks(program: ConicProgram, blocks: list) -> np.ndarray:
    """The file's Y (block list, PSD blocks then the LP block) -> sosvv's x (svec)."""
    k = program.cones
    nf, nl = k.free, k.nonneg
    parts = []
    if nf + nl:
        lp = blocks[-1]
        parts.append(lp[:nf] - lp[nf : 2 * nf])
        parts.append(lp[2 * nf : 2 * nf + nl])
    for B, n in zip(blocks, k.psd):
        i, j = svec_indices(n)
        S = 0.5 * (B + B.T)
        parts.append(S[i, j] * np.where(i == j, 1.0, SQRT2))
    return np.concatenate(parts) if parts else np.zeros(0)


def lp_split_size(program: ConicProgram) -> int:
    return 2 * program.cones.free + program.cones.nonneg


# ------------------------------------------------------------- elimination
class Elimination:
    """Remove the free variables by substitution (used for DSDP, see its adapter).

    ``A_f x_f + A_K x_K = b``: r = rank(A_f) pivot rows B are chosen by LU with
    partial pivoting of the independent free columns (QR with column pivoting picks
    them; dependent free columns are fixed at 0, which leaves the feasible set of
    x_K unchanged). Then ``x_f = A_fB^{-1} (b_B - A_KB x_K)`` and the remaining rows
    give the reduced program without free variables::

        min c2'x_K + const  s.t.  (A_KN - G A_KB) x_K = b_N - G b_B,  x_K in K

    with ``G = A_fN A_fB^{-1}``, ``w = A_fB^{-T} c_f``, ``c2 = c_K - A_KB' w``,
    ``const = w' b_B``. Its dual variable z gives the moments ``y_N = z``,
    ``y_B = w - G' z`` (so ``A_f' y = c_f`` holds exactly and
    ``c_K - A_K' y = c2 - A2' z``). The substitution fills in (measured: cubic4 d=3
    7.2e3 -> 2.8e5 nonzeros), which is the price of a program with no free variables.
    """

    def __init__(self, program: ConicProgram):
        import scipy.linalg as sl

        k = program.cones
        f = k.free
        A = program.A.tocsc()
        m = A.shape[0]
        self.program = program
        Af = A[:, :f].toarray()
        if f:
            _, R, piv = sl.qr(Af, pivoting=True, mode="economic")
            d = np.abs(np.diag(R))
            r = int((d > 1e-12 * max(d.max(initial=0.0), 1e-300)).sum())
        else:
            r, piv = 0, np.zeros(0, dtype=np.int64)
        cols = np.sort(piv[:r])
        Afc = Af[:, cols]
        if r:
            P, _, _ = sl.lu(Afc, p_indices=True)  # Afc = (L U)[P]
            rows = np.argsort(P)  # (L U)[k] = Afc[rows[k]]: the first r are the pivots
            B, N = rows[:r], np.sort(rows[r:])
        else:
            B, N = np.zeros(0, dtype=np.int64), np.arange(m)
        self.cols, self.B, self.N, self.r = cols, B, N, r
        AfB = Afc[B]
        self._lu = sl.lu_factor(AfB) if r else None
        G = sl.lu_solve(self._lu, Afc[N].T, trans=1).T if r else np.zeros((len(N), 0))
        G[np.abs(G) < 1e-15 * max(np.abs(G).max(initial=0.0), 1e-300)] = 0.0
        self.G = sps.csr_matrix(G)
        AK = A[:, f:].tocsr()
        self.AKB = AK[B]
        A2 = (AK[N] - self.G @ self.AKB).tocsr()
        A2.eliminate_zeros()
        cf = program.c[:f][cols]
        self.w = sl.lu_solve(self._lu, cf, trans=1) if r else np.zeros(0)
        b = program.b
        self.const = float(self.w @ b[B]) if r else 0.0
        c2 = program.c[f:] - self.AKB.T @ self.w if r else program.c[f:].copy()
        b2 = b[N] - self.G @ b[B] if r else b.copy()
        from ..conic import Cones

        self.reduced = ConicProgram(A2, b2, c2, Cones(0, k.nonneg, k.psd))

    def x_full(self, xK: np.ndarray) -> np.ndarray:
        import scipy.linalg as sl

        f = self.program.cones.free
        xf = np.zeros(f)
        if self.r:
            rhs = self.program.b[self.B] - self.AKB @ xK
            xf[self.cols] = sl.lu_solve(self._lu, rhs)
        return np.concatenate([xf, xK])

    def y_full(self, z: np.ndarray) -> np.ndarray:
        y = np.zeros(self.program.A.shape[0])
        y[self.N] = z
        if self.r:
            y[self.B] = self.w - self.G.T @ z
        return y


# ------------------------------------------------------------------ runner
def _die_with_parent() -> None:
    """In the solver child (Linux): SIGKILL it when sosvv's process dies, so a
    killed or out-of-memory sosvv leaves no solver running."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def run_binary(cmd: list, cwd, verbose: bool, env_extra: dict | None = None):
    """Run a solver binary; stream its output (echoed live when ``verbose``).

    Returns (exit code, log text, child CPU seconds, child peak RSS MB), the last
    two from the child's own rusage (``os.wait4``)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    env.update(env_extra or {})
    sys.stdout.flush()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, env=env, preexec_fn=_die_with_parent)
    chunks = []
    try:
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode(errors="replace")
            chunks.append(line)
            if verbose:
                sys.stdout.write(line)
                sys.stdout.flush()
    except BaseException:  # interrupted (Ctrl-C, a timeout in the caller): do not leave it running
        proc.kill()
        raise
    finally:
        proc.stdout.close()
        _, status, ru = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    return (proc.returncode, "".join(chunks), ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0)


def read_solution(path, m: int, structs) -> tuple[np.ndarray, dict]:
    """A CSDP-style solution file (CSDP's ``finalsolution``, DSDP's ``-save``):
    line 1 the file's x (m numbers), then ``1 blk i j v`` (the slack
    ``sum x_i F_i - F_0``) and ``2 blk i j v`` (the matrix Y)."""
    with open(path) as fh:
        first = fh.readline().split()
        rest = fh.readlines()
    xfile = np.array([float(t) for t in first], dtype=float)
    if xfile.shape != (m,):
        raise ValueError(f"solution file {path}: first line has {xfile.size} numbers, expected {m}")
    return xfile, read_blocks(rest, structs)


__all__ = ["write_sdpa", "read_blocks", "x_from_blocks", "block_struct", "Elimination",
           "run_binary", "read_solution"]
