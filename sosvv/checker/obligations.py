"""Derive the proof obligations from the file's *problem* data: the shared machinery.

The checker never reads a constraint polynomial from the certificate part of
the file: it recomputes every identity from the problem (sets, dynamics, costs)
and the certified function.  With z the states, tau in [0, 1] normalized time
and f_j the dynamics of cell j, every obligation has the Putinar form
``target = s0 + sum_k s_k g_k`` on a set ``{g_k >= 0}`` (a
:class:`DerivedObligation`).  Each kind derives its own in its module
(``derive``: :mod:`.kind_bound`, :mod:`.kind_barrier`, :mod:`.kind_lyapunov`,
:mod:`.kind_peak`, whose docstrings state the identities) from the pieces here:
tau (1 - tau) (:func:`time_constraint`), a cell's constraints, a robust cell's
vertex fields (:func:`robust_fields`), the faces of the box X (:func:`_faces`) and
the states no trajectory moves (:func:`constant_states`).  :func:`match` pairs the
derived obligations with the file's and :func:`structural_problems` checks their
multipliers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .box import derive_box
from .loader import Certificate, Obligation
from .poly import Poly

Key = tuple[str, int | None] | None  # None = the free SOS term s0

BOX_CHARGE = "box"  # sup of the unabsorbed residual on the set's box
QUADRATIC_CHARGE = "quadratic"  # 1-norm against eps |z|^2; degree <= 1 must vanish


@dataclass(frozen=True)
class DerivedObligation:
    """One obligation derived from the problem data: ``target = s0 + sum_k s_k g_k``
    must hold on the set ``{g_k >= 0}`` (``constraints``), charged as ``charge`` says."""
    kind: str
    cell: int | None
    label: str
    target: Poly
    constraints: dict  # Key -> Poly, the constraints a multiplier may use
    set_polys: tuple[Poly, ...]  # the set's own inequalities (for the box)
    time_free_basis: bool  # bases may not involve tau
    nvars: int
    face: tuple[int, int] | None = None
    forbidden_vars: tuple[int, ...] = ()  # further variables the bases may not involve
    no_constant_basis: bool = False
    charge: str = BOX_CHARGE
    fixed: tuple[tuple[int, float], ...] = ()  # coordinates fixed on this set (sampling)
    optional: bool = False  # may be absent from the file (checked when present)
    vertex: tuple[int, ...] | None = None  # robust cell: the vertex of W (field p + vertex eps)
    piece: int | None = None  # split certificates: the piece (sosvv.checker.gluing)

    @property
    def key(self):
        """The key that pairs it with the file's obligation: (kind, cell, face or vertex[, piece])."""
        slot = self.face if self.vertex is None else ("vertex",) + self.vertex
        return (self.kind, self.cell, slot) if self.piece is None else (
            self.kind, self.cell, slot, self.piece)


def time_constraint(nvars: int) -> Poly:
    """tau (1 - tau) = tau - tau^2."""
    z = (0,) * (nvars - 1)
    return {(1,) + z: Fraction(1), (2,) + z: Fraction(-1)}


def _unit(nvars: int, var: int, power: int) -> tuple[int, ...]:
    return tuple(power if i == var else 0 for i in range(nvars))


def box_poly(nvars: int, var: int) -> Poly:
    """1 - x_var^2."""
    return {(0,) * nvars: Fraction(1), _unit(nvars, var, 2): Fraction(-1)}


def squared_norm(nvars: int) -> Poly:
    """sum_i z_i^2 over the states."""
    return {_unit(nvars, i, 2): Fraction(1) for i in range(1, nvars)}


def robust_fields(cell, n: int):
    """(vertex, field) pairs of a cell: [(None, dynamics)] for a polynomial cell (or every
    eps 0); else one per vertex sigma of W = prod [-eps_i, eps_i] (sigma_i = +-1 where
    eps_i > 0, 0 elsewhere) with field dynamics_i + sigma_i eps_i.  The Liouville inequality
    is affine in the disturbance w, so holding at these vertices it holds on all of W."""
    eps = cell.model_eps
    if eps is None or not any(e > 0 for e in eps):
        return [(None, cell.dynamics)]
    out = []
    for vx in itertools.product(*[(-1, 1) if e > 0 else (0,) for e in eps]):
        field = tuple(
            P.add(f, P.constant(s * e, n)) if s else f for f, s, e in zip(cell.dynamics, vx, eps)
        )
        out.append((tuple(vx), field))
    return out


def robust_label(j: int, vertex) -> str:
    """The label of cell j's obligation at a vertex of W (None: the plain cell obligation)."""
    return f"cell {j}" if vertex is None else f"cell {j} vertex {list(vertex)}"


def _cell_constraints(prob, j: int, tc: Poly | None) -> dict:
    cons = {(fmt.TIME_SET, None): tc} if tc else {}
    cons.update({("X", k): g for k, g in enumerate(prob.X)})
    cons.update({("region", k): g for k, g in enumerate(prob.cells[j].region)})
    return cons


def constant_states(prob) -> frozenset[int]:
    """States i (0-based) that no trajectory from X0 can move out of [-1, 1].

    Derived from the problem alone: the dynamics row of z_{i+1} is identically
    zero in every cell (so z_{i+1}(tau) = z_{i+1}(0) along every trajectory) and
    X0's own inequalities put z_{i+1}(0) in [-1, 1].  Such a coordinate never
    leaves X's box, so a trajectory can leave X only through another face.
    """
    n = prob.nvars
    box = derive_box(prob.X0, n)
    out = set()
    for i in range(n - 1):
        if not prob.cells or any(any(c.dynamics[i].values()) for c in prob.cells):
            continue
        b = box[i + 1]
        if b is not None and -1 <= b[0] and b[1] <= 1:
            out.add(i)
    return frozenset(out)


def _faces(prob, target_of, tc: Poly | None, extra_forbidden: tuple[int, ...],
           optional_states: frozenset[int] = frozenset()):
    """Face obligations (i, side) of the box X: X's polynomials with z_{i+1} := side,
    X[i] itself (zero there) excluded.  Faces of ``optional_states`` are optional."""
    n = prob.nvars
    out = []
    for i in range(n - 1):
        for side in (-1, 1):
            var = i + 1
            cons = {(fmt.TIME_SET, None): tc} if tc else {}
            subs = {}
            for k, g in enumerate(prob.X):
                if k != i:
                    subs[("X", k)] = P.substitute_value(g, var, side)
            cons.update(subs)
            label = f"face {i + 1}{'+' if side > 0 else '-'}"
            out.append(
                DerivedObligation(
                    "face", None, label, target_of(var, side), cons,
                    ((tc,) if tc else ()) + tuple(subs.values()), False, n,
                    face=(i, side), forbidden_vars=(var,) + extra_forbidden,
                    fixed=((var, float(side)),), optional=i in optional_states,
                )
            )  # fmt: skip
    return out


def match(cert: Certificate, derived: list[DerivedObligation]):
    """Pair derived obligations with the file's; list missing/extra ones.

    Returns ``(pairs, problems)`` with ``pairs`` a list of
    ``(DerivedObligation, Obligation | None)``.
    """
    by_key: dict[tuple, list[tuple[int, Obligation]]] = {}
    for i, o in enumerate(cert.obligations):
        slot = o.face if o.vertex is None else ("vertex",) + o.vertex
        key = (o.kind, o.cell, slot) if o.piece is None else (o.kind, o.cell, slot, o.piece)
        by_key.setdefault(key, []).append((i, o))
    problems = []
    pairs = []
    for d in derived:
        found = by_key.pop(d.key, [])
        if not found and d.optional:
            continue
        if not found:
            problems.append(f"missing obligation: {d.label}")
            pairs.append((d, None))
            continue
        if len(found) > 1:
            idx = ", ".join(str(i) for i, _ in found)
            problems.append(f"duplicate obligation {d.label} at certificate.obligations[{idx}]")
        pairs.append((d, found[0][1]))
    for (kind, cell, face, *piece), lst in by_key.items():
        for i, _ in lst:
            shown = f" vertex {list(face[1:])}" if face and face[0] == "vertex" else (f" {face}" if face else "")
            what = kind + (f" {cell}" if cell is not None else "") + shown
            what += f" piece {piece[0]}" if piece else ""
            problems.append(f"extra obligation certificate.obligations[{i}] ({what})")
    return pairs, problems


def structural_problems(d: DerivedObligation, o: Obligation, variables=None) -> list[str]:
    """Multipliers that refer to constraints this obligation may not use, repeat, or
    have a basis involving a variable the obligation excludes (time for
    initial/terminal, the fixed coordinate of a face) or the constant monomial."""
    out = []
    seen = set()
    forbidden = set(d.forbidden_vars) | ({0} if d.time_free_basis else set())
    for k, m in enumerate(o.multipliers):
        key = m.constraint
        where = f"multiplier {k}"
        if key is not None and key not in d.constraints:
            out.append(
                f"{where}: constraint {key[0]}{'' if key[1] is None else f'[{key[1]}]'}"
                f" is not allowed in the {d.label} obligation"
            )
        if key in seen:
            out.append(f"{where}: a second multiplier for the same constraint")
        seen.add(key)
        bad = sorted({i for e in m.basis for i in forbidden if e[i]})
        if bad:
            names = ", ".join(
                "time" if i == 0 else (variables[i] if variables else f"x{i}") for i in bad
            )
            out.append(f"{where}: basis involves {names} in the {d.label} obligation")
        if d.no_constant_basis and any(not any(e) for e in m.basis):
            out.append(f"{where}: basis contains the constant monomial in the {d.label} obligation")
    return out


def _is_box(X, nvars: int) -> bool:
    return len(X) == nvars - 1 and all(X[i] == box_poly(nvars, i + 1) for i in range(nvars - 1))


def _involves_time(p: Poly) -> bool:
    return any(e[0] for e in p)


def _feasibility_checks(cert: Certificate, what: str, timeless: bool) -> list[str]:
    """What the barrier and Lyapunov kinds share: epsilon > 0, and nothing depends on
    time when the claim is for all time (``timeless``, the kind's entry says; ``what``
    names why, in the messages)."""
    prob = cert.problem
    out = []
    if cert.params["epsilon"] <= 0:
        out.append("epsilon must be positive")
    if timeless:
        if _involves_time(cert.value_function):
            out.append(f"the certified function involves time ({what})")
        for j, c in enumerate(prob.cells):
            if any(_involves_time(p) for p in c.dynamics + c.region):
                out.append(f"cell {j}: dynamics or region involve time ({what})")
    return out


