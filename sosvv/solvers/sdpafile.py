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
``A_f'y = c_f`` (the Liouville identities tested on v's monomials). Two ways in,
chosen by the ``free`` setting (:func:`sosvv.solvers.base.solve`):

- ``free="eliminate"``: :class:`sosvv.solvers.reductions.FreeElimination`
  removes them before the file is written (a sparse Markowitz elimination:
  m shrinks by rank A_f, the Gram columns fill in by 1.5-3x), so the file has
  only the Gram blocks and the moments ``y = y0 + Z z`` satisfy the equalities
  by construction;
- ``free="native"``: :class:`sosvv.solvers.reductions.FreeSplit` **splits** each
  free variable into ``x_+ - x_-`` (two nonnegative variables, in the diagonal LP
  block of the file's Y) before the file is written; the equalities on the
  moments become the LP pair ``c_f - A_f'y >= 0``, ``-(c_f - A_f'y) >= 0``.
  That makes the primal optimal set unbounded along ``x_+ = x_- -> oo`` (CSDP's
  default ``perturbobj=1`` exists for exactly this; DSDP cannot work with it).
  The split is recovered exactly (``x_f = x_+ - x_-``).

benchmarks/solvers_forms.py measures both per back-end.

Nonnegative variables go into the same LP block unchanged. Row scaling is not
this module's: the adapters write the scaled program of
:class:`sosvv.solvers.reductions.RowScaling`. The solver binaries run through
:func:`sosvv.solvers.log.run_binary`.
"""

from __future__ import annotations

import numpy as np

from ..conic import SQRT2, ConicProgram, svec_indices, svec_len


def _entry_coords(program: ConicProgram):
    """For every column q of A (nonneg / svec layout) its file coordinates.

    Returns arrays (block, row, col, weight): 1-based file coordinates of the entry and
    the factor applied to the svec coefficient (1/sqrt 2 off the diagonal, else 1); the
    nonnegative variables are the diagonal of the LP block (the last block).
    """
    k = program.cones
    nl = k.nonneg
    N = k.dim
    blk = np.zeros(N, dtype=np.int64)
    row = np.zeros(N, dtype=np.int64)
    col = np.zeros(N, dtype=np.int64)
    wt = np.ones(N)
    if nl:  # LP block: PSD blocks first, the LP block last
        blk[:nl] = len(k.psd) + 1
        row[:nl] = col[:nl] = np.arange(1, nl + 1)
    for b, (o, n) in enumerate(zip(k.psd_offsets(), k.psd), start=1):
        i, j = svec_indices(n)
        L = svec_len(n)
        sl = slice(o, o + L)
        blk[sl] = b
        row[sl] = i + 1
        col[sl] = j + 1
        wt[sl] = np.where(i == j, 1.0, 1.0 / SQRT2)
    return blk, row, col, wt


def _no_free(program: ConicProgram) -> None:
    if program.cones.free:
        raise ValueError(f"sdpafile: the program has {program.cones.free} free variables; the "
                         "format has none: split (reductions.FreeSplit) or eliminate them first")


def block_struct(program: ConicProgram) -> list[int]:
    """The file's block structure: each Gram block's size n, then (if there are
    nonnegative variables) ``-l`` for the diagonal LP block."""
    _no_free(program)
    k = program.cones
    out = [int(n) for n in k.psd]
    if k.nonneg:
        out.append(-k.nonneg)
    return out


def _fmt_rows(mat, blk, row, col, val) -> list[str]:
    order = np.lexsort((col, row, blk, mat))
    mat, blk, row, col, val = mat[order], blk[order], row[order], col[order], val[order]
    return [f"{a} {b} {c} {d} {v!r}" for a, b, c, d, v in
            zip(mat.tolist(), blk.tolist(), row.tolist(), col.tolist(), val.tolist())]


def write_sdpa(program: ConicProgram, path) -> dict:
    """Write ``program`` (no free variables) as an SDPA sparse file (the layout of the
    module docstring: F_i = row i of A as block matrices, c_file = b, F_0 = -c); return
    the layout needed to read a solution back (``m``, ``structs``). The adapters write the
    reduced program of ``Chain(RowScaling, FreeSplit)`` (:mod:`sosvv.solvers.reductions`)."""
    _no_free(program)
    A = program.A.tocoo()
    m, N = A.shape
    b = program.b
    blk, row, col, wt = _entry_coords(program)
    # F_i entries (i = 1..m): A's nonzeros
    q = A.col
    vals = A.data * wt[q]
    mats = [A.row + 1]
    blks, rows, cols, vs = [blk[q]], [row[q]], [col[q]], [vals]
    # F_0 = -c
    cq = np.flatnonzero(program.c)
    cv = -program.c[cq] * wt[cq]
    mats.append(np.zeros(len(cq), dtype=np.int64))
    blks.append(blk[cq]); rows.append(row[cq]); cols.append(col[cq]); vs.append(cv)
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
    return {"m": m, "structs": structs}


def read_blocks(lines, structs) -> dict:
    """Parse ``matno blk i j value`` lines into {matno: [dense block arrays]}."""
    out: dict = {}
    for ln in lines:
        parts = ln.replace(",", " ").split()
        if len(parts) != 5:
            continue
        mno, b, i, j = (int(p) for p in parts[:4])
        v = float(parts[4])
        blocks = out.get(mno)
        if blocks is None:  # allocated once per matrix (not once per line: setdefault's
            # argument is evaluated every time, 0.9 M arrays for cubic4 d=4)
            blocks = out[mno] = [np.zeros((abs(s), abs(s))) if s > 0 else np.zeros(abs(s))
                                 for s in structs]
        B = blocks[b - 1]
        if structs[b - 1] > 0:
            B[i - 1, j - 1] = v
            B[j - 1, i - 1] = v
        else:
            B[i - 1] = v
    return out


def x_from_blocks(program: ConicProgram, blocks: list) -> np.ndarray:
    """The file's Y (block list, PSD blocks then the LP block) -> sosvv's x (svec):
    ``x_l = diag(Y_lp)`` and ``svec((B + B')/2)`` for each Gram block B."""
    _no_free(program)
    k = program.cones
    nl = k.nonneg
    parts = []
    if nl:
        parts.append(blocks[-1][:nl])
    for B, n in zip(blocks, k.psd):
        i, j = svec_indices(n)
        S = 0.5 * (B + B.T)
        parts.append(S[i, j] * np.where(i == j, 1.0, SQRT2))
    return np.concatenate(parts) if parts else np.zeros(0)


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


__all__ = ["write_sdpa", "read_blocks", "x_from_blocks", "block_struct", "read_solution"]
