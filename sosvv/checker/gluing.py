"""Split certificates: pieces, their obligations and their gluing, derived by the checker.

A split certificate (``certificate.pieces``, docs/splitting.md) gives one value
function v_p per piece B_p, a box of normalised [0, 1] x [-1, 1]^n.  From the
pieces alone (never from a list written by the builder) the checker decides:

1. **Tiling** (:func:`grid_problems`): the boxes are exactly the cells of one
   tensor grid of [0, 1] x [-1, 1]^n, each cell once.  Per variable the break
   points are the union of the pieces' interval ends; they must run from 0 (time)
   or -1 (states) to 1, every piece's interval must join two consecutive break
   points, and every grid cell must be one piece.  A gap (a missing piece) or an
   overlap (a repeated piece, or an interval spanning another piece's break point)
   rejects the file and names the piece or the uncovered box.
2. **Face identities**: two pieces adjacent across z_i = c (same boxes in every
   other variable) must have equal value functions on the face:
   ``v_p|_{z_i = c} = v_q|_{z_i = c}`` as polynomials, decided exactly.
3. **Obligations** (:func:`derive_split`), with P(B) the box constraints
   ``(x - lo)(hi - x) >= 0`` of the variables in which B is narrower than the range:

   * initial p (B_p starts at tau = 0): ``gamma - v_p(0, z)`` on X0, P(B_p);
   * terminal p (B_p ends at tau = 1): ``v_p(1, z) - phi`` on XT (X when null), P(B_p);
   * cell (j, p): ``-(dv_p/dtau + grad v_p . f_j) - h_j`` on tau(1 - tau), X, region_j,
     P(B_p) (one per vertex of W for a non-polynomial cell);
   * time_glue p (B_p ends at t_k < 1, q the piece above it in time):
     ``v_p(t_k, z) - v_q(t_k, z)`` on X, P(B_p) (the state part).

   An obligation whose set's own box (:func:`sosvv.checker.box.derive_box`, an
   outer bound; for a cell, with tau (1 - tau) >= 0 among the inequalities) misses B_p
   holds vacuously and may be absent (checked when present).
4. **The bound** (:func:`gamma_proved_split`): with e the residual charges,
   ``gamma_proved = gamma + max_p e_init + max_p e_term + sum_slabs (t_{k+1} - t_k)
   max_{p in slab, j} e_cell + sum_{k} max_{p ending at t_k} e_glue``.

Why these imply ``phi(z(1)) + int_0^1 h <= gamma_proved`` for every trajectory
from X0 that stays in X: docs/splitting.md.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .box import derive_box
from .loader import Certificate
from .obligations import DerivedObligation, robust_fields, time_constraint

FULL_TIME = (Fraction(0), Fraction(1))
FULL_STATE = (Fraction(-1), Fraction(1))


def _full(var: int):
    return FULL_TIME if var == 0 else FULL_STATE


def narrowed(box) -> list[int]:
    """The variables on which ``box`` is narrower than the full normalised range."""
    return [v for v, iv in enumerate(box) if iv != _full(v)]


def box_poly(nvars: int, var: int, lo: Fraction, hi: Fraction) -> P.Poly:
    """(x_var - lo)(hi - x_var) = -x^2 + (lo + hi) x - lo hi."""
    z = (0,) * nvars
    e1 = tuple(1 if i == var else 0 for i in range(nvars))
    e2 = tuple(2 if i == var else 0 for i in range(nvars))
    return P.from_terms([(z, -lo * hi), (e1, lo + hi), (e2, Fraction(-1))])


def _user(prob, var: int, value: Fraction) -> tuple[str, float]:
    """(the user's name, the user-unit value) of normalised ``value`` of variable ``var``."""
    from .loader import parse_number

    sc = prob.scaling["time"] if var == 0 else prob.scaling["states"][var - 1]
    o, k = parse_number(sc["offset"], "offset"), parse_number(sc["scale"], "scale")
    return sc["name"], P.to_float(o + k * value)


def _show(prob, box) -> str:
    """A box in the user's names and units."""
    out = []
    for v, (lo, hi) in enumerate(box):
        name, a = _user(prob, v, lo)
        out.append(f"{name} in [{a:.6g}, {_user(prob, v, hi)[1]:.6g}]")
    return ", ".join(out)


def grid_layout(cert: Certificate):
    """(problems, breaks per variable, grid index per piece or None)."""
    prob = cert.problem
    n = prob.nvars
    pieces = cert.pieces
    problems: list[str] = []
    breaks = []
    for v in range(n):
        ends = sorted({e for p in pieces for e in p.box[v]})
        lo, hi = _full(v)
        what = "time" if v == 0 else prob.variables[v]
        if ends[0] > lo or ends[-1] < hi:
            problems.append(f"pieces do not cover {what} in [{P.to_float(lo):g}, "
                            f"{P.to_float(hi):g}]: their intervals span only "
                            f"[{P.to_float(ends[0]):.6g}, {P.to_float(ends[-1]):.6g}] (a gap)")
        if ends[0] < lo or ends[-1] > hi:
            problems.append(f"pieces extend outside the normalised range of {what}")
        breaks.append(ends)
    index: list[tuple | None] = []
    for p in pieces:
        idx = []
        for v in range(n):
            lo, hi = p.box[v]
            k = breaks[v].index(lo)
            if breaks[v][k + 1] != hi:
                problems.append(f"{p.name}: its interval of "
                                f"{'time' if v == 0 else prob.variables[v]} "
                                f"[{P.to_float(lo):.6g}, {P.to_float(hi):.6g}] contains another "
                                "piece's break point (pieces overlap; they must form a grid)")
                idx = None
                break
            idx.append(k)
        index.append(None if idx is None else tuple(idx))
    seen: dict[tuple, int] = {}
    for i, idx in enumerate(index):
        if idx is None:
            continue
        if idx in seen:
            problems.append(f"{pieces[i].name} and {pieces[seen[idx]].name} are the same box "
                            "(pieces overlap)")
        else:
            seen[idx] = i
    if not problems:
        for idx in itertools.product(*[range(len(b) - 1) for b in breaks]):
            if idx not in seen:
                box = [(breaks[v][k], breaks[v][k + 1]) for v, k in enumerate(idx)]
                problems.append(f"no piece covers {_show(prob, box)} (a piece is missing: "
                                "the pieces leave a gap)")
                break
    return problems, breaks, index


def grid_problems(cert: Certificate) -> list[str]:
    """Tiling and face identities (module docstring, items 1 and 2)."""
    problems, breaks, index = grid_layout(cert)
    if problems:
        return problems
    at = {idx: i for i, idx in enumerate(index)}
    prob = cert.problem
    for i, idx in enumerate(index):
        for v in range(1, prob.nvars):
            up = idx[:v] + (idx[v] + 1,) + idx[v + 1:]
            if up not in at:
                continue
            j = at[up]
            c = breaks[v][idx[v] + 1]
            a = P.substitute_value(cert.pieces[i].value_function, v, c)
            b = P.substitute_value(cert.pieces[j].value_function, v, c)
            if P.sub(a, b):
                problems.append(
                    f"{cert.pieces[i].name} and {cert.pieces[j].name} disagree on their shared "
                    f"face {prob.variables[v]} = {P.to_float(c):.6g} "
                    f"({'%s = %.6g' % _user(prob, v, c)}): their value functions "
                    "must be equal there (v_p - v_q restricted to the face is not 0)")
    return problems


def _disjoint(polys, box, vars_, nvars) -> bool:
    """The box the polys imply (an outer bound of their set) misses ``box``."""
    b = derive_box(polys, nvars)
    for v in vars_:
        if b[v] is not None and (b[v][1] < box[v][0] or box[v][1] < b[v][0]):
            return True
    return False


def derive_split(cert: Certificate) -> list[DerivedObligation]:
    """The obligations of a split certificate, derived from its pieces: per piece the initial, terminal and cell obligations on the piece's box, and ``time_glue`` ``v_before(t_k) - v_after(t_k) >= 0`` at each break time (docs/splitting.md)."""
    prob = cert.problem
    n = prob.nvars
    states = tuple(range(1, n))
    tc = time_constraint(n)
    _, _, index = grid_layout(cert)
    at = {idx: i for i, idx in enumerate(index) if idx is not None}
    tset_name, tset = ("XT", prob.XT) if prob.XT is not None else ("X", prob.X)
    out = []
    for p, piece in enumerate(cert.pieces):
        v = piece.value_function
        box = piece.box
        nar = narrowed(box)
        pc = {var: box_poly(n, var, *box[var]) for var in nar}
        scons = {(fmt.PIECE_SET, var): pc[var] for var in nar if var > 0}
        spolys = tuple(scons.values())
        lo_t, hi_t = box[0]
        if lo_t == 0:
            out.append(DerivedObligation(
                "initial", None, f"initial {piece.name}",
                P.sub(P.constant(cert.gamma, n), P.substitute_value(v, 0, 0)),
                {("X0", k): g for k, g in enumerate(prob.X0)} | scons, prob.X0 + spolys, True,
                n, fixed=((0, 0.0),), optional=_disjoint(prob.X0, box, states, n), piece=p))
        if hi_t == 1:
            out.append(DerivedObligation(
                "terminal", None, f"terminal {piece.name}",
                P.sub(P.substitute_value(v, 0, 1), prob.terminal_cost),
                {(tset_name, k): g for k, g in enumerate(tset)} | scons, tset + spolys, True, n,
                fixed=((0, 1.0),), optional=_disjoint(tset, box, states, n), piece=p))
        else:
            idx = index[p]
            q = None if idx is None else at.get((idx[0] + 1,) + idx[1:])
            if q is not None:  # else grid_problems has rejected the file
                vq = cert.pieces[q].value_function
                target = P.sub(P.substitute_value(v, 0, hi_t), P.substitute_value(vq, 0, hi_t))
                out.append(DerivedObligation(
                    "time_glue", None, f"time_glue {piece.name} -> {cert.pieces[q].name}",
                    target, {("X", k): g for k, g in enumerate(prob.X)} | scons,
                    prob.X + spolys, True, n, fixed=((0, P.to_float(hi_t)),), piece=p))
        cons_all = {(fmt.TIME_SET, None): tc} | {(fmt.PIECE_SET, var): pc[var] for var in nar}
        for j, cell in enumerate(prob.cells):
            vacuous = _disjoint((tc,) + prob.X + cell.region, box, range(n), n)
            cons = dict(cons_all)
            cons.update({("X", k): g for k, g in enumerate(prob.X)})
            cons.update({("region", k): g for k, g in enumerate(cell.region)})
            for vx, field in robust_fields(cell, n):
                target = P.sub(P.scale(P.lie_derivative(v, field), -1), cell.running_cost)
                label = f"cell {j} {piece.name}" + ("" if vx is None else f" vertex {list(vx)}")
                out.append(DerivedObligation(
                    "cell", j, label, target, cons,
                    (tc,) + prob.X + cell.region + tuple(pc.values()), False, n, vertex=vx,
                    optional=vacuous, piece=p))
    return out


def gamma_proved_split(cert: Certificate, charges: dict) -> Fraction | None:
    """Module docstring, item 4; None if a charge is missing."""
    if any(c is None for c in charges.values()):
        return None
    init, term = Fraction(0), Fraction(0)
    cells: dict = {}
    glue: dict = {}
    for key, c in charges.items():
        kind, piece = key[0], key[-1]
        lo, hi = cert.pieces[piece].box[0]
        if kind == "initial":
            init = max(init, c)
        elif kind == "terminal":
            term = max(term, c)
        elif kind == "cell":
            cells[(lo, hi)] = max(cells.get((lo, hi), Fraction(0)), c)
        elif kind == "time_glue":
            glue[hi] = max(glue.get(hi, Fraction(0)), c)
    return (cert.gamma + init + term + sum(((hi - lo) * c for (lo, hi), c in cells.items()),
                                           Fraction(0))
            + sum(glue.values(), Fraction(0)))


def piece_at(cert: Certificate, point) -> int | None:
    """Index of a piece whose closed box holds the normalised ``point`` (floats)."""
    for i, p in enumerate(cert.pieces):
        if all(float(lo) <= x <= float(hi) for (lo, hi), x in zip(p.box, point)):
            return i
    return None
