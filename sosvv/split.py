"""Spatio-temporal splitting: one value function per piece of [0, 1] x [-1, 1]^n.

A :class:`Split` cuts normalised time tau in [0, 1] at break points
``0 < t_1 < ... < t_{K-1} < 1`` and chosen states z_i at break points in (-1, 1).
The pieces are the boxes of that tensor grid (on top of the problem's own cells,
which stay as they are: every (piece, cell) pair gets its own Liouville identity).
Piece p carries its own polynomial v_p of the relaxation's degree.  The SOS
program (:class:`SplitRelaxation`) imposes, for every piece p with box B_p:

    initial    gamma - v_p(0, z) >= 0        on X0 n B_p      (pieces at tau = 0)
    terminal   v_p(1, z) - phi(z) >= 0       on XT n B_p      (X when XT is absent; tau = 1)
    cell j     -(dv_p/dtau + grad v_p . f_j) - h_j >= 0
                                             on X n region_j n B_p
    time_glue  v_p(t_k, z) - v_q(t_k, z) >= 0 on X n S_p      (q: the piece after p in time)

and across a shared state face z_i = c of two pieces of one time slab the value
functions *agree*: v_p(tau, z)|_{z_i = c} = v_q(tau, z)|_{z_i = c} identically.
That identity is built into the parametrisation instead of being imposed: in slab
k the value function on the piece with grid index (m_1, ..., m_s) is

    v = sum over subsets S of the split states and break choices b_i < m_i (i in S)
        of  prod_{i in S} (z_i - c_{i, b_i}) * w_{k, S, b}(tau, z),

so two pieces adjacent across z_i = c differ by a multiple of (z_i - c), which
vanishes on the face (every continuous piecewise polynomial on the grid has this
form).  The file's v_p are expanded from the solver's w in exact rationals, so
the face identity holds exactly and the checker (:mod:`sosvv.checker.gluing`)
verifies it, with every other obligation, from the pieces it reads.  Why the
obligations prove ``phi(z(1)) + int h <= gamma``: docs/splitting.md.

An obligation whose set is provably empty (the box its constraints imply misses
B_p, e.g. X0 far from the piece or a time cell outside the slab) is not built:
it holds vacuously, and the checker derives the same emptiness itself.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sps

from .errors import ModelError
from .nonpoly import vertex_label, vertices
from .poly import ExactPoly, Poly, monomials, tau_window
from .relaxation.degrees import Degrees
from .relaxation.generic import (GenericSOS, Identity, Mapped, Unknown, field_at_vertex,
                                 image_fix, image_identity, image_lie, multipliers_for)
from .relaxation.terms import row_positions

MAX_PIECES = 256


class SplitError(ModelError):
    """A split specification is invalid (names the entry and the piece)."""


# ------------------------------------------------------------------- the split
@dataclass(frozen=True)
class Piece:
    """One piece of the tensor grid: its time slab, grid index along the split states and its normalised box."""
    index: int
    slab: int
    grid: tuple[int, ...]  # index along each split state, in Split.states order
    box: tuple[tuple[Fraction, Fraction], ...]  # per variable (tau, z1, ..., zn), normalised
    name: str


@dataclass(frozen=True)
class Split:
    """Break points in normalised coordinates: ``time`` in (0, 1), ``states`` as
    ``((state index, (breaks in (-1, 1), increasing)), ...)`` (0-based state index)."""

    time: tuple[Fraction, ...] = ()
    states: tuple[tuple[int, tuple[Fraction, ...]], ...] = ()

    @property
    def npieces(self) -> int:
        """(time breaks + 1) x prod over split states of (breaks + 1)."""
        return (len(self.time) + 1) * math.prod(len(b) + 1 for _, b in self.states)

    @property
    def slabs(self) -> list[tuple[Fraction, Fraction]]:
        """The time slabs [tau_k, tau_{k+1}] in normalised time."""
        e = [Fraction(0), *self.time, Fraction(1)]
        return list(zip(e[:-1], e[1:]))

    def is_trivial(self) -> bool:
        """One piece only: the split changes nothing."""
        return self.npieces == 1

    def pieces(self, nvars: int, state_names=None) -> list[Piece]:
        """Every piece of the grid, slab-major."""
        ranges = [list(zip([Fraction(-1), *b], [*b, Fraction(1)])) for _, b in self.states]
        out = []
        for k, tr in enumerate(self.slabs):
            for grid in itertools.product(*[range(len(r)) for r in ranges]):
                box = [tr] + [(Fraction(-1), Fraction(1))] * (nvars - 1)
                for (i, _), r, m in zip(self.states, ranges, grid):
                    box[i + 1] = r[m]
                name = f"piece {len(out)}"
                out.append(Piece(len(out), k, tuple(grid), tuple(box), name))
        return out

    def describe(self, prob) -> str:
        """Break points in the problem's own units."""
        parts = []
        if self.time:
            T = prob.horizon
            parts.append("t at " + ", ".join(f"{float(t * T):g}" for t in self.time)
                         + f" {prob.time_unit}")
        for i, b in self.states:
            o, s = prob.offsets[i], prob.scales[i]
            parts.append(f"{prob.state_names[i]} at " + ", ".join(f"{float(o + s * c):g}" for c in b))
        return f"{self.npieces} piece{'s' if self.npieces > 1 else ''}" + (" (" + "; ".join(parts) + ")" if parts else "")

    def to_spec(self, prob) -> dict:
        """The split in user units, as accepted by :func:`make_split` (JSON-friendly)."""
        T = prob.horizon
        return {"time": [float(t * T) for t in self.time],
                "states": {prob.state_names[i]: [float(prob.offsets[i] + prob.scales[i] * c)
                                                 for c in b] for i, b in self.states}}


def _as_fraction(v, what: str) -> Fraction:
    if isinstance(v, bool) or not isinstance(v, (int, float, Fraction)):
        raise SplitError(f"{what}: break point {v!r} is not a number")
    if isinstance(v, float) and not math.isfinite(v):
        raise SplitError(f"{what}: break point {v!r} is not finite")
    return Fraction(v)


def _breaks(spec, lo: Fraction, hi: Fraction, to_norm, what: str, unit: str,
            user_range=None) -> tuple:
    """An int K (K equal pieces of the range) or a list of break points (user units)."""
    if isinstance(spec, bool):
        raise SplitError(f"{what}: expected a number of pieces or a list of break points, "
                         f"got {spec!r}")
    if isinstance(spec, int):
        if spec < 1:
            raise SplitError(f"{what}: the number of pieces must be >= 1, got {spec}")
        return tuple(lo + (hi - lo) * Fraction(k, spec) for k in range(1, spec))
    if isinstance(spec, (str, bytes)) or not hasattr(spec, "__iter__"):
        raise SplitError(f"{what}: expected a number of pieces or a list of break points, "
                         f"got {spec!r}")
    vals = [_as_fraction(v, what) for v in spec]
    out = [to_norm(v) for v in vals]
    for v, z in zip(vals, out):
        if not lo < z < hi:
            rng = "" if user_range is None else (
                f" ({float(user_range[0]):g}, {float(user_range[1]):g})")
            raise SplitError(f"{what}: break point {float(v):g}{' ' + unit if unit else ''} "
                             f"lies outside the open range{rng} of the split variable; a piece "
                             "would be empty or leave a gap")
    for k in range(1, len(out)):
        if not out[k - 1] < out[k]:
            raise SplitError(
                f"{what}: break points must increase strictly: {float(vals[k - 1]):g} then "
                f"{float(vals[k]):g} (piece {k} would be empty or overlap piece {k - 1}); "
                "sort them and drop repeats")
    return tuple(out)


def make_split(problem, time=None, states=None) -> Split:
    """A :class:`Split` from user units.

    ``time``: an int K (K equal pieces of [0, T]) or break points in the problem's time
    unit, strictly inside (0, T).  ``states``: ``{state name: K or [break points]}`` in
    the state's unit, strictly inside X's range of that state.
    """
    prob = problem.normalized if hasattr(problem, "normalized") else problem
    T = prob.horizon
    tb = () if time is None else _breaks(
        time, Fraction(0), Fraction(1), lambda v: v / T, "split time", prob.time_unit,
        (0, T))
    sb = []
    for name, spec in (states or {}).items():
        if name not in prob.state_names:
            raise SplitError(f"split states: {name!r} is not a state of {prob.name} "
                             f"(states: {', '.join(prob.state_names)})")
        i = prob.state_names.index(name)
        o, s = prob.offsets[i], prob.scales[i]
        b = _breaks(spec, Fraction(-1), Fraction(1), lambda v, o=o, s=s: (v - o) / s,
                    f"split states.{name}", prob.state_units[i] or "", (o - s, o + s))
        if b:
            sb.append((i, b))
    sp_ = Split(tb, tuple(sorted(sb)))
    if sp_.npieces > MAX_PIECES:
        raise SplitError(f"split: {sp_.npieces} pieces is more than {MAX_PIECES}; "
                         "use fewer break points")
    return sp_


def parse_split_text(text: str, problem) -> Split | str:
    """``time=4,x1=0,x2=-0.5:0.5`` -> Split; ``auto`` -> "auto".

    ``NAME=K`` (an integer, no decimal point) is K equal pieces; ``NAME=a:b:...``
    (or a single number with a decimal point) are break points in the user's units.
    ``time`` (or ``t``) splits the horizon."""
    text = text.strip()
    if text == "auto":
        return "auto"
    time, states = None, {}
    if not text:
        raise SplitError("--split: empty; give e.g. time=4 or time=4,x1=0.0 or auto")
    for part in text.split(","):
        name, eq, val = part.partition("=")
        name, val = name.strip(), val.strip()
        if not eq or not name or not val:
            raise SplitError(f"--split: {part!r} is not NAME=VALUE (e.g. time=4, x1=0.0, "
                             "x1=-0.5:0.5)")
        try:
            if ":" in val or any(c in val for c in ".eE") or val.startswith("-"):
                spec = [float(v) for v in val.split(":")]
            else:
                spec = int(val)
        except ValueError:
            raise SplitError(f"--split: {name}={val!r}: expected an integer number of pieces "
                             "or break points a:b:c") from None
        if name in ("time", "t"):
            if time is not None:
                raise SplitError("--split: time given twice")
            time = spec
        else:
            if name in states:
                raise SplitError(f"--split: {name} given twice")
            states[name] = spec
    return make_split(problem, time, states)


# ----------------------------------------------------------- exact helpers
def _box_constraint(nv: int, var: int, lo: Fraction, hi: Fraction) -> ExactPoly:
    """(x_var - lo)(hi - x_var) = -x^2 + (lo + hi) x - lo hi."""
    terms = {}
    z = [0] * nv
    terms[tuple(z)] = -lo * hi
    e1 = list(z)
    e1[var] = 1
    terms[tuple(e1)] = lo + hi
    e2 = list(z)
    e2[var] = 2
    terms[tuple(e2)] = Fraction(-1)
    ex = tuple(sorted(k for k, c in terms.items() if c != 0))
    return ExactPoly(ex, tuple(terms[k] for k in ex), nv)


def _exact_mul_linear(p: dict, var: int, c: Fraction) -> dict:
    """p * (x_var - c), p a dict exps -> Fraction."""
    out: dict = {}
    for e, a in p.items():
        e1 = list(e)
        e1[var] += 1
        e1 = tuple(e1)
        out[e1] = out.get(e1, Fraction(0)) + a
        out[e] = out.get(e, Fraction(0)) - c * a
    return {e: a for e, a in out.items() if a != 0}


def _intersects(box_a, box_b, vars_) -> bool:
    """Closed boxes (None = unbounded) intersect in the given variables."""
    for i in vars_:
        a = box_a[i]
        if a is None:
            continue
        lo, hi = box_b[i]
        if a[1] < lo or hi < a[0]:
            return False
    return True


# ------------------------------------------------------------- the relaxation
@dataclass(frozen=True, eq=False)
class Term:
    """One unknown polynomial w of slab ``slab``, multiplied by prod (z_var - c)."""

    slab: int
    factors: tuple[tuple[int, int, int], ...]  # (split position s, break index b, variable)
    basis: np.ndarray
    col: int


class SplitObligation(Identity):
    """One Putinar obligation of the split program, an identity of the one assembler (kind
    "initial" | "terminal" | "cell" | "time_glue"); ``meta`` holds its ``cell``,
    ``vertex``, ``piece`` and, for a time_glue, the piece ``after`` it."""

    @property
    def piece(self) -> int:
        """The piece whose value function the obligation constrains."""
        return self.meta["piece"]

    @property
    def after(self) -> int | None:
        """time_glue: the piece after ``piece`` (None otherwise)."""
        return self.meta.get("after")


@dataclass(frozen=True, eq=False)
class SplitSolution:
    """A recovered split solution: gamma, each piece's value function (float and exact) and Gram blocks."""
    gamma: float
    value_functions: list  # float Poly per piece
    exact_value_functions: list  # dict exps -> Fraction per piece (written to the file)
    grams: list
    obligations: tuple
    x: np.ndarray

    @property
    def value_function(self) -> Poly:  # the first piece's (for code that wants one)
        """The first piece's value function (for code that wants one)."""
        return self.value_functions[0]


class SplitRelaxation(GenericSOS):
    """The order-``order`` SOS program of a split problem (module docstring).

    Same interface as :class:`sosvv.relaxation.sos.SOSRelaxation` where
    :func:`sosvv.bound.bound` uses it: ``program``, ``degrees``, ``problem``,
    ``obligations``, :meth:`recover`, :meth:`residuals`, plus ``split``,
    ``pieces``, :meth:`allowance` and :meth:`certificate_block`. The unknowns are
    gamma and the w polynomials; each piece's v_p is their image under the piece's
    map (a :class:`~sosvv.relaxation.generic.Mapped` polynomial "v piece p"), and
    :class:`~sosvv.relaxation.generic.GenericSOS` assembles the obligations.
    """

    GAMMA = 0

    def __init__(self, prob, order: int, split: Split):
        from .checker import implied_box  # the checker's own emptiness test (shared rule)

        if not isinstance(split, Split):
            raise SplitError(f"split must be a sosvv.split.Split, got {type(split).__name__}")
        for i, b in split.states:
            if not 0 <= i < prob.nstates:
                raise SplitError(f"split: state index {i} out of range for {prob.nstates} states")
        self.problem, self.split = prob, split
        self.degrees = deg = Degrees.for_problem(prob, order)
        nv = prob.nvars
        self.pieces = split.pieces(nv)
        dv = deg.value_function
        self.v_basis = V = monomials(nv, dv)
        d2 = deg.identity
        self.radix = max(d2, dv) + 2
        state_vars = list(range(1, nv))
        x_rows = monomials(nv, d2, active=state_vars)
        tx_rows = monomials(nv, d2)

        # unknowns: gamma, then the w polynomials of every slab
        terms, col = [], 1
        for k in range(len(split.slabs)):
            for r in range(len(split.states) + 1):
                if dv - r < 0:
                    continue
                for S in itertools.combinations(range(len(split.states)), r):
                    for bs in itertools.product(*[range(len(split.states[s][1])) for s in S]):
                        basis = monomials(nv, dv - r)
                        fac = tuple((s, b, split.states[s][0] + 1) for s, b in zip(S, bs))
                        terms.append(Term(k, fac, basis, col))
                        col += len(basis)
        self.terms = terms
        self.nfree = col
        self._maps = [self._piece_map(p) for p in self.pieces]

        def exact_box(polys):
            return implied_box([zip(g.exps, g.coefs) for g in polys], nv)

        gamma = Unknown("gamma", np.zeros((1, nv), dtype=np.int64))
        ws = [Unknown(f"w {i}", t.basis) for i, t in enumerate(terms)]  # columns t.col on
        vs = [Mapped(f"v {p.name}", V, M) for p, M in zip(self.pieces, self._maps)]
        obligations: list[SplitObligation] = []

        def add(name, kind, cell, p, rows, gs, labels, active, images, constant=None,
                vertex=None, after=None):
            grams = tuple(multipliers_for(list(zip(labels, gs)), deg.order, nv, active))
            obligations.append(SplitObligation(name, kind, rows, images, constant, grams,
                                               {"cell": cell, "vertex": vertex,
                                                "piece": p.index, "after": after}))

        box0 = exact_box(prob.X0)
        tset, tname = (prob.XT, "XT") if prob.XT is not None else (prob.X, "X")
        boxT = exact_box(tset)
        time_g = tau_window(nv)
        phi = prob.terminal_cost.to_float()
        zt = (0,) * (nv - 1)
        time_x = ExactPoly(((1,) + zt, (2,) + zt), (Fraction(1), Fraction(-1)), nv)
        by_pos = {(p.slab, p.grid): p for p in self.pieces}
        for p in self.pieces:
            narrowed = self.narrowed(p)
            pc = {v: _box_constraint(nv, v, *p.box[v]).to_float() for v in narrowed}
            sv = [v for v in narrowed if v > 0]
            pg = [pc[v] for v in sv]
            pl = [{"set": "piece", "index": v} for v in sv]
            lo_t, hi_t = p.box[0]
            if lo_t == 0 and _intersects(box0, p.box, state_vars):
                add(f"initial {p.name}", "initial", None, p, x_rows,
                    [None] + [g.to_float() for g in prob.X0] + pg,
                    [None] + [{"set": "X0", "index": k} for k in range(len(prob.X0))] + pl,
                    state_vars, [image_identity(gamma), image_fix(vs[p.index], 0, 0.0, -1.0)])
            if hi_t == 1 and _intersects(boxT, p.box, state_vars):
                add(f"terminal {p.name}", "terminal", None, p, x_rows,
                    [None] + [g.to_float() for g in tset] + pg,
                    [None] + [{"set": tname, "index": k} for k in range(len(tset))] + pl,
                    state_vars, [image_fix(vs[p.index], 0, 1.0)], -phi)
            if hi_t < 1:
                q = by_pos[(p.slab + 1, p.grid)]
                tk = float(hi_t)  # v_p(t_k, z) - v_q(t_k, z)
                add(f"time_glue {p.name}", "time_glue", None, p, x_rows,
                    [None] + [g.to_float() for g in prob.X] + pg,
                    [None] + [{"set": "X", "index": k} for k in range(len(prob.X))] + pl,
                    state_vars,
                    [image_fix(vs[p.index], 0, tk), image_fix(vs[q.index], 0, tk, -1.0)],
                    after=q.index)
            tg, tl = (pc[0], {"set": "piece", "index": 0}) if 0 in pc else (time_g, {"set": "time"})
            for j, cell in enumerate(prob.cells):
                # tau (1 - tau) >= 0 joins: a one-sided time region (t >= t1) then has a box
                if not _intersects(exact_box([time_x] + list(prob.X) + list(cell.region)), p.box,
                                   range(nv)):
                    continue
                for vx in vertices(cell.model_error):
                    name = f"cell {j} {p.name}" + ("" if vx is None else f" w{vertex_label(vx)}")
                    gs = ([None, tg] + [g.to_float() for g in prob.X]
                          + [g.to_float() for g in cell.region] + pg)
                    labels = ([None, tl] + [{"set": "X", "index": k} for k in range(len(prob.X))]
                              + [{"set": "region", "index": k} for k in range(len(cell.region))]
                              + pl)
                    # -(dv_p/dtau + grad v_p . f_j) - h_j  (h moves to b)
                    h = cell.running_cost.to_float()
                    add(name, "cell", j, p, tx_rows, gs, labels, None,
                        [image_lie(vs[p.index], field_at_vertex(cell, vx), 0, -1.0)],
                        None if h.is_zero() else -h, vx)
        meta = {"kind": "sos-split", "problem": prob.name, "order": deg.order,
                "pieces": len(self.pieces)}
        super().__init__(nv, [gamma, *ws], obligations, {("gamma", 0): 1.0}, self.radix, meta,
                         mapped=vs)
        self.obligations = self.identities

    # ------------------------------------------------------------------
    @staticmethod
    def narrowed(p: Piece) -> list[int]:
        """The variables on which piece ``p`` is narrower than the whole range."""
        full = [(Fraction(0), Fraction(1))] + [(Fraction(-1), Fraction(1))] * (len(p.box) - 1)
        return [v for v in range(len(p.box)) if p.box[v] != full[v]]

    def _active(self, p: Piece):
        for t in self.terms:
            if t.slab == p.slab and all(p.grid[s] > b for s, b, _ in t.factors):
                yield t

    def _factor(self, t: Term) -> Poly:
        nv = self.problem.nvars
        out = Poly.constant(1.0, nv)
        for s, b, var in t.factors:
            c = float(self.split.states[s][1][b])
            out = out * (Poly.variable(var, nv) - c)
        return out

    def _piece_map(self, p: Piece) -> sps.csr_matrix:
        """(len(V) x nfree): v_p's coefficients over the v basis from the unknowns."""
        V = self.v_basis
        ri, ci, vals = [], [], []
        for t in self._active(p):
            F = self._factor(t)
            for b, e in enumerate(t.basis):
                E = F.exps + e[None, :]
                ri.append(row_positions(V, E, self.radix, f"{p.name}: value function"))
                ci.append(np.full(len(E), t.col + b))
                vals.append(F.coefs)
        return sps.coo_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))),
                              shape=(len(V), self.nfree)).tocsr()

    # ------------------------------------------------------------------
    def exact_value_function(self, p: Piece, x: np.ndarray) -> dict:
        """v_p expanded in exact rationals from the (binary64) unknowns."""
        out: dict = {}
        for t in self._active(p):
            w = {tuple(int(k) for k in e): Fraction(float(x[t.col + i]))
                 for i, e in enumerate(t.basis) if x[t.col + i] != 0.0}
            for s, bi, var in t.factors:
                w = _exact_mul_linear(w, var, self.split.states[s][1][bi])
            for e, a in w.items():
                out[e] = out.get(e, Fraction(0)) + a
        return {e: a for e, a in out.items() if a != 0}

    def recover(self, x: np.ndarray) -> SplitSolution:
        """The SplitSolution of a solver vector ``x``."""
        x = np.asarray(x, dtype=float)
        vs = [self.unknown_poly(x, f"v {p.name}") for p in self.pieces]
        exact = [self.exact_value_function(p, x) for p in self.pieces]
        return SplitSolution(float(x[self.GAMMA]), vs, exact, self.grams(x), self.obligations, x)

    def allowance(self, x: np.ndarray) -> float:
        """Float estimate of the checker's residual charge (gluing.gamma_proved_split)."""
        norms = self.residual_norms(x)
        per = {ob: norms[ob.name] for ob in self.obligations}
        slabs = self.split.slabs
        init = max((v for o, v in per.items() if o.kind == "initial"), default=0.0)
        term = max((v for o, v in per.items() if o.kind == "terminal"), default=0.0)
        cells = sum(float(b - a) * max((v for o, v in per.items() if o.kind == "cell"
                                        and self.pieces[o.piece].slab == k), default=0.0)
                    for k, (a, b) in enumerate(slabs))
        glue = sum(max((v for o, v in per.items() if o.kind == "time_glue"
                        and self.pieces[o.piece].slab == k), default=0.0)
                   for k in range(len(slabs) - 1))
        return init + term + cells + glue

    def certificate_block(self, sol: SplitSolution) -> dict:
        """The file's ``certificate`` object: gamma, an empty top-level value function,
        the obligations (each naming its piece) and the pieces with their exact v_p."""
        from .certificate import _packed_upper
        from .format import encode_number

        obligations = []
        for ob, grams in zip(sol.obligations, sol.grams):
            mults = [{"constraint": mu.constraint,
                      "basis": [list(map(int, e)) for e in mu.basis],
                      "gram": _packed_upper(0.5 * (Q + Q.T))} for mu, Q in grams]
            entry = {"name": ob.name, "kind": ob.kind, "cell": ob.cell, "multipliers": mults,
                     "piece": int(ob.piece)}
            if ob.vertex is not None:
                entry["vertex"] = [int(s) for s in ob.vertex]
            obligations.append(entry)
        pieces = []
        for p, v in zip(self.pieces, sol.exact_value_functions):
            terms = sorted(v.items())
            pieces.append({
                "name": p.name,
                "box": [[encode_number(lo), encode_number(hi)] for lo, hi in p.box],
                "value_function": {"exponents": [list(e) for e, _ in terms],
                                   "coefficients": [encode_number(c) for _, c in terms]},
            })
        return {"gamma": encode_number(float(sol.gamma)),
                "value_function": {"exponents": [], "coefficients": []},
                "obligations": obligations, "pieces": pieces}


__all__ = ["Split", "SplitError", "SplitRelaxation", "SplitSolution", "Piece", "make_split",
           "parse_split_text", "MAX_PIECES"]
