"""Derive the proof obligations from the file's *problem* data.

The checker never reads a constraint polynomial from the certificate part of
the file: it recomputes every identity from the problem (sets, dynamics, costs)
and the certified function.  With z the states, tau in [0, 1] normalized time,
f_j the dynamics and h_j the running cost of cell j and phi the terminal cost:

terminal_cost_bound (v, gamma):

* initial:  ``gamma - v(0, z) = s0 + sum_k s_k g_k``, g_k in X0;
* terminal: ``v(1, z) - phi(z) = s0 + sum_k s_k g_k``, g_k in XT (X when XT is null);
* cell j:   ``-(dv/dtau + grad_z v . f_j) - h_j = s0 + s_t tau (1 - tau) + sum_k s_k g_k``,
  g_k over X and over cell j's region.

Integrating the cell inequality along a trajectory that stays in X gives
``phi(z(1)) + int_0^1 h dtau <= v(0, z(0)) <= gamma`` - the claim.

barrier_safety (B, epsilon, decay kappa; docs/certificate-kinds.md): initial
``-B(0, z)`` on X0; cell j ``-(dB/dtau + grad B . f_j) - kappa B`` on X and the
region (times tau(1 - tau) when finite; one per vertex of W for a non-polynomial
cell, as for the terminal-cost bound); face (i, side) ``B|_{z_i+1 = side} - eps``
on the face of the box X; unsafe ``B - eps`` on XU.  A state whose dynamics row is
identically zero in every cell (an uncertain parameter) and whose X0 interval lies in
[-1, 1] is constant along every trajectory and never reaches its own faces: those
two faces are optional (:func:`constant_states`, docs/certificate-kinds.md).

lyapunov (V, epsilon, level): positive ``V - eps |z|^2`` on X; cell j
``-grad V . f_j - eps |z|^2`` on X and the region; face (i, side)
``V|_{z_i+1 = side} - level`` on the face of the box X.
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


def derive_terminal(cert: Certificate) -> list[DerivedObligation]:
    """terminal_cost_bound obligations: ``gamma - v(0, z)`` on X0 (initial),
    ``v(1, z) - phi(z)`` on X (XT) (terminal), and per cell
    ``-(dv/dtau + grad v . f_j) - h_j`` on [0, 1] x X_j (cell j); a split
    certificate (``pieces``) has its own per-piece obligations and gluing
    (:func:`sosvv.checker.gluing.derive_split`)."""
    if cert.pieces:
        from .gluing import derive_split

        return derive_split(cert)
    prob = cert.problem
    n = prob.nvars
    v = cert.value_function
    out = []
    init = P.sub(P.constant(cert.gamma, n), P.substitute_value(v, 0, 0))
    out.append(
        DerivedObligation(
            "initial", None, "initial", init,
            {("X0", k): g for k, g in enumerate(prob.X0)}, prob.X0, True, n,
            fixed=((0, 0.0),),
        )
    )  # fmt: skip
    tset_name, tset = ("XT", prob.XT) if prob.XT is not None else ("X", prob.X)
    term = P.sub(P.substitute_value(v, 0, 1), prob.terminal_cost)
    out.append(
        DerivedObligation(
            "terminal", None, "terminal", term,
            {(tset_name, k): g for k, g in enumerate(tset)}, tset, True, n,
            fixed=((0, 1.0),),
        )
    )  # fmt: skip
    tc = time_constraint(n)
    for j, cell in enumerate(prob.cells):
        for vx, field in robust_fields(cell, n):
            lie = P.lie_derivative(v, field)
            target = P.sub(P.scale(lie, -1), cell.running_cost)
            label = f"cell {j}" if vx is None else f"cell {j} vertex {list(vx)}"
            out.append(
                DerivedObligation(
                    "cell", j, label, target, _cell_constraints(prob, j, tc),
                    ((tc,) if tc else ()) + prob.X + cell.region, False, n, vertex=vx,
                )
            )  # fmt: skip
    return out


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


def derive_barrier(cert: Certificate) -> list[DerivedObligation]:
    """barrier_safety obligations: ``-B(0, z)`` on X0, ``-(dB/dtau + grad B . f_j) -
    kappa B`` per cell, and ``B - eps`` on each face (stay_in_X) or on XU (avoid_XU)."""
    prob = cert.problem
    n = prob.nvars
    B = cert.value_function
    eps = cert.params["epsilon"]
    kappa = cert.params["decay"]
    finite = prob.horizon_kind == "finite"
    tc = time_constraint(n) if finite else None
    no_tau = () if finite else (0,)
    out = [
        DerivedObligation(
            "initial", None, "initial", P.scale(P.substitute_value(B, 0, 0), -1),
            {("X0", k): g for k, g in enumerate(prob.X0)}, prob.X0, not finite, n,
            fixed=((0, 0.0),),
        )
    ]  # fmt: skip
    for j, cell in enumerate(prob.cells):
        for vx, field in robust_fields(cell, n):
            lie = P.lie_derivative(B, field)
            target = P.scale(P.add(lie, P.scale(B, kappa)), -1)
            label = f"cell {j}" if vx is None else f"cell {j} vertex {list(vx)}"
            out.append(
                DerivedObligation(
                    "cell", j, label, target, _cell_constraints(prob, j, tc),
                    ((tc,) if tc else ()) + prob.X + cell.region, not finite, n, vertex=vx,
                )
            )  # fmt: skip
    minus_eps = P.constant(-eps, n)
    if prob.form == "stay_in_X":
        out += _faces(
            prob, lambda var, side: P.add(P.substitute_value(B, var, side), minus_eps), tc, no_tau,
            constant_states(prob),
        )
    else:
        out.append(
            DerivedObligation(
                "unsafe", None, "unsafe", P.add(B, minus_eps),
                ({(fmt.TIME_SET, None): tc} if tc else {})
                | {("XU", k): g for k, g in enumerate(prob.XU or ())},
                ((tc,) if tc else ()) + (prob.XU or ()), not finite, n,
            )
        )  # fmt: skip
    return out


def derive_lyapunov(cert: Certificate) -> list[DerivedObligation]:
    """lyapunov obligations: ``V - eps |z|^2`` on X (positive), ``-grad V . f_j -
    eps |z|^2`` per cell, and ``V|face - level`` on each face."""
    prob = cert.problem
    n = prob.nvars
    V = cert.value_function
    eps = cert.params["epsilon"]
    level = cert.params["level"]
    eps_norm = P.scale(squared_norm(n), eps)
    out = [
        DerivedObligation(
            "positive", None, "positive", P.sub(V, eps_norm),
            {("X", k): g for k, g in enumerate(prob.X)}, prob.X, True, n,
            no_constant_basis=True, charge=QUADRATIC_CHARGE,
        )
    ]  # fmt: skip
    for j, cell in enumerate(prob.cells):
        grad = P.lie_derivative(V, cell.dynamics)  # V has no tau: dV/dtau = 0
        out.append(
            DerivedObligation(
                "cell", j, f"cell {j}", P.sub(P.scale(grad, -1), eps_norm),
                _cell_constraints(prob, j, None), prob.X + cell.region, True, n,
                no_constant_basis=True, charge=QUADRATIC_CHARGE,
            )
        )  # fmt: skip
    minus_level = P.constant(-level, n)
    out += _faces(
        prob, lambda var, side: P.add(P.substitute_value(V, var, side), minus_level), None, (0,)
    )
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


def problem_level_problems(cert: Certificate) -> list[str]:
    """Conditions of the claim that concern the whole problem: the ``checks`` of its
    kind's entry in :data:`sosvv.checker.kinds.KINDS` (none for a cost bound)."""
    from .kinds import KINDS  # the registry imports this module

    return KINDS[cert.problem.kind].checks(cert)


def _feasibility_checks(cert: Certificate, what: str) -> list[str]:
    """What the barrier and Lyapunov kinds share: epsilon > 0, and nothing depends on
    time when the claim is for all time (``what`` names why, in the messages)."""
    from .kinds import KINDS

    prob = cert.problem
    out = []
    if cert.params["epsilon"] <= 0:
        out.append("epsilon must be positive")
    if KINDS[prob.kind].timeless(prob):
        if _involves_time(cert.value_function):
            out.append(f"the certified function involves time ({what})")
        for j, c in enumerate(prob.cells):
            if any(_involves_time(p) for p in c.dynamics + c.region):
                out.append(f"cell {j}: dynamics or region involve time ({what})")
    return out


def barrier_checks(cert: Certificate) -> list[str]:
    """A barrier's problem-level conditions: epsilon > 0; decay kappa >= 0 (> 0 for an
    infinite horizon, which must not involve time); the stay_in_X form needs X to be
    exactly the box ``1 - z_i^2 >= 0`` and X0 shown inside it."""
    prob = cert.problem
    n = prob.nvars
    out = _feasibility_checks(cert, "an infinite horizon")
    kappa = cert.params["decay"]
    if kappa < 0 or (prob.horizon_kind == "infinite" and kappa <= 0):
        out.append("decay must be >= 0 (> 0 for an infinite horizon)")
    if prob.form == "stay_in_X":
        if not _is_box(prob.X, n):
            out.append("the stay_in_X form needs X to be exactly the box 1 - z_i^2 >= 0")
        box = derive_box(prob.X0, n)
        if not all(b is not None and -1 <= b[0] and b[1] <= 1 for b in box[1:]):
            out.append("X0 is not shown to lie inside X (its inequalities imply no such box)")
    return out


def lyapunov_checks(cert: Certificate) -> list[str]:
    """A Lyapunov file's problem-level conditions: epsilon > 0; nothing depends on time;
    X is exactly the box ``1 - z_i^2 >= 0``; every monomial of V has degree >= 2
    (``V(0) = 0`` and ``V >= eps |z|^2``)."""
    prob = cert.problem
    out = _feasibility_checks(cert, "the Lyapunov kind")
    if not _is_box(prob.X, prob.nvars):
        out.append("the Lyapunov kind needs X to be exactly the box 1 - z_i^2 >= 0 "
                   "(the faces bound only the box's boundary)")  # fmt: skip
    if any(sum(e) < 2 for e in cert.value_function):
        out.append("V has a monomial of degree < 2 (V(0) = 0 and V >= eps |z|^2 need >= 2)")
    return out
