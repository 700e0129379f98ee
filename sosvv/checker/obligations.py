"""Derive the proof obligations from the file's *problem* data.

The checker never reads a constraint polynomial from the certificate part of
the file: it recomputes every identity from the problem (sets, dynamics, costs)
and the value function v.  With z the states, tau in [0, 1] normalized time,
f_j the dynamics and h_j the running cost of cell j and phi the terminal cost:

* initial:  ``gamma - v(0, z) = s0 + sum_k s_k g_k``, g_k in X0;
* terminal: ``v(1, z) - phi(z) = s0 + sum_k s_k g_k``, g_k in XT (X when XT is null);
* cell j:   ``-(dv/dtau + grad_z v . f_j) - h_j = s0 + s_t tau (1 - tau) + sum_k s_k g_k``,
  g_k over X and over cell j's region.

Integrating the cell inequality along a trajectory that stays in X gives
``phi(z(1)) + int_0^1 h dtau <= v(0, z(0)) <= gamma`` - the claim.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from sosvv import format as fmt

from . import poly as P
from .loader import Certificate, Obligation
from .poly import Poly

Key = tuple[str, int | None] | None  # None = the free SOS term s0


@dataclass(frozen=True)
class DerivedObligation:
    kind: str
    cell: int | None
    label: str
    target: Poly
    constraints: dict  # Key -> Poly, the constraints a multiplier may use
    set_polys: tuple[Poly, ...]  # the set's own inequalities (for the box)
    time_free_basis: bool
    nvars: int


def time_constraint(nvars: int) -> Poly:
    """tau (1 - tau) = tau - tau^2."""
    z = (0,) * (nvars - 1)
    return {(1,) + z: Fraction(1), (2,) + z: Fraction(-1)}


def derive(cert: Certificate) -> list[DerivedObligation]:
    prob = cert.problem
    n = prob.nvars
    v = cert.value_function
    out = []
    init = P.sub(P.constant(cert.gamma, n), P.substitute_value(v, 0, 0))
    out.append(
        DerivedObligation(
            "initial",
            None,
            "initial",
            init,
            {("X0", k): g for k, g in enumerate(prob.X0)},
            prob.X0,
            True,
            n,
        )
    )
    tset_name, tset = ("XT", prob.XT) if prob.XT is not None else ("X", prob.X)
    term = P.sub(P.substitute_value(v, 0, 1), prob.terminal_cost)
    out.append(
        DerivedObligation(
            "terminal",
            None,
            "terminal",
            term,
            {(tset_name, k): g for k, g in enumerate(tset)},
            tset,
            True,
            n,
        )
    )
    tc = time_constraint(n)
    for j, cell in enumerate(prob.cells):
        lie = P.lie_derivative(v, cell.dynamics)
        target = P.sub(P.scale(lie, -1), cell.running_cost)
        cons = {(fmt.TIME_SET, None): tc}
        cons.update({("X", k): g for k, g in enumerate(prob.X)})
        cons.update({("region", k): g for k, g in enumerate(cell.region)})
        out.append(
            DerivedObligation(
                "cell",
                j,
                f"cell {j}",
                target,
                cons,
                (tc,) + prob.X + cell.region,
                False,
                n,
            )
        )
    return out


def match(cert: Certificate, derived: list[DerivedObligation]):
    """Pair derived obligations with the file's; list missing/extra ones.

    Returns ``(pairs, problems)`` with ``pairs`` a list of
    ``(DerivedObligation, Obligation | None)``.
    """
    by_key: dict[tuple[str, int | None], list[tuple[int, Obligation]]] = {}
    for i, o in enumerate(cert.obligations):
        by_key.setdefault((o.kind, o.cell), []).append((i, o))
    problems = []
    pairs = []
    for d in derived:
        found = by_key.pop((d.kind, d.cell), [])
        if not found:
            problems.append(f"missing obligation: {d.label}")
            pairs.append((d, None))
            continue
        if len(found) > 1:
            idx = ", ".join(str(i) for i, _ in found)
            problems.append(f"duplicate obligation {d.label} at certificate.obligations[{idx}]")
        pairs.append((d, found[0][1]))
    for (kind, cell), lst in by_key.items():
        for i, _ in lst:
            problems.append(f"extra obligation certificate.obligations[{i}] ({kind} {cell})")
    return pairs, problems


def structural_problems(d: DerivedObligation, o: Obligation) -> list[str]:
    """Multipliers that refer to constraints this obligation may not use, repeat, or
    (initial/terminal) have a basis involving time."""
    out = []
    seen = set()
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
        if d.time_free_basis and any(e[0] for e in m.basis):
            out.append(f"{where}: basis involves time in the {d.label} obligation")
    return out
