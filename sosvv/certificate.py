"""The builder's side of the certificate file: serialise a problem and an SOS solution.

Problem data are written exactly (the normalised problem is exact rational,
see :mod:`sosvv.model`); solver floats are written as ``float.hex`` strings,
so the file states exactly what was computed. The writer does no projection
or rounding of its own: the checker does the exact arithmetic.

The claim's bound is the margin solution's gamma plus a safety allowance for
the identity residuals (their float 1-norms, charged on the normalised box,
times ``safety``), rounded up. Whether the claim holds is for the checker.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np

from . import __version__
from .format import FORMAT_NAME, FORMAT_VERSION, PROBLEM_KIND, encode_number, sha256_of
from .model import NormalizedProblem
from .poly import ExactPoly, Poly
from .provenance import machine
from .relaxation.sos import SOSRelaxation, SOSSolution


def _exact_poly(p: ExactPoly) -> dict:
    terms = sorted(zip(p.exps, p.coefs))
    return {
        "exponents": [list(map(int, e)) for e, _ in terms],
        "coefficients": [encode_number(c) for _, c in terms],
    }


def _float_poly(p: Poly) -> dict:
    order = np.lexsort(p.exps.T[::-1]) if len(p.coefs) else np.arange(0)
    return {
        "exponents": [list(map(int, p.exps[k])) for k in order],
        "coefficients": [encode_number(float(p.coefs[k])) for k in order],
    }


def _cell_block(c) -> dict:
    out = {"name": c.name, "region": [_exact_poly(g) for g in c.region],
           "dynamics": [_exact_poly(f) for f in c.dynamics],
           "running_cost": _exact_poly(c.running_cost)}
    if c.model_error is not None:
        out["nonpolynomial"] = {"expressions": list(c.expressions),
                                "eps": [encode_number(e) for e in c.model_error]}
    return out


def problem_block(prob: NormalizedProblem, bound: float, statement: str | None = None) -> dict:
    """The file's ``problem`` object (exact), with the claim ``... <= bound``."""
    n = prob.nstates
    robust = any(c.model_error is not None for c in prob.cells)
    of = (" of the non-polynomial system (its true dynamics, given by the cells' "
          "'nonpolynomial' expressions)") if robust else ""
    stmt = statement or (
        f"Every trajectory{of} of '{prob.name}' that starts in X0 and stays in X on [0, T] "
        f"(T = {float(prob.horizon):g} {prob.time_unit}) satisfies "
        f"phi(x(T)) + int_0^T h dt <= bound (bound in the cost's own units)."
    )
    return {
        "kind": PROBLEM_KIND,
        "name": prob.name,
        "variables": list(prob.variables),
        "scaling": {
            "time": {"name": "t", "unit": prob.time_unit, "offset": "0",
                     "scale": encode_number(prob.horizon)},
            "states": [
                {"name": prob.state_names[i], "unit": prob.state_units[i],
                 "offset": encode_number(prob.offsets[i]), "scale": encode_number(prob.scales[i])}
                for i in range(n)
            ],
        },
        "horizon": encode_number(prob.horizon),
        "sets": {
            "X": [_exact_poly(g) for g in prob.X],
            "X0": [_exact_poly(g) for g in prob.X0],
            "XT": None if prob.XT is None else [_exact_poly(g) for g in prob.XT],
        },
        "cells": [_cell_block(c) for c in prob.cells],
        "terminal_cost": _exact_poly(prob.terminal_cost),
        "claim": {"statement": stmt, "bound": encode_number(float(bound))},
    }


def _packed_upper(Q: np.ndarray) -> list[str]:
    n = Q.shape[0]
    out = []
    for j in range(n):
        for i in range(j + 1):
            out.append(encode_number(float(Q[i, j])))
    return out


def certificate_block(sol: SOSSolution) -> dict:
    """The file's ``certificate`` object: gamma, the value function v and, per
    obligation, each multiplier's basis and Gram matrix packed as its upper
    triangle column by column (float.hex strings, no sqrt 2 scaling)."""
    obligations = []
    for ob, grams in zip(sol.obligations, sol.grams):
        mults = []
        for mu, Q in grams:
            Qs = 0.5 * (Q + Q.T)
            mults.append({
                "constraint": mu.constraint,
                "basis": [list(map(int, e)) for e in mu.basis],
                "gram": _packed_upper(Qs),
            })
        entry = {"name": ob.name, "kind": ob.kind, "cell": ob.cell, "multipliers": mults}
        if getattr(ob, "vertex", None) is not None:
            entry["vertex"] = [int(s) for s in ob.vertex]
        obligations.append(entry)
    return {
        "gamma": encode_number(float(sol.gamma)),
        "value_function": _float_poly(sol.value_function),
        "obligations": obligations,
    }


def residual_allowance(relax: SOSRelaxation, x: np.ndarray) -> float:
    """Float estimate of the residual charge: 1-norms per obligation (init + term + max cell)."""
    if getattr(relax, "split", None) is not None:  # sosvv.split: its own charge rule
        return relax.allowance(x)
    per = relax.residual_norms(x)
    cells = [v for k, v in per.items() if k.startswith("cell")]
    return per["initial"] + per["terminal"] + (max(cells) if cells else 0.0)


def claim_bound(gamma: float, allowance: float, safety: float = 4.0) -> float:
    """gamma + safety * allowance + 1e-12 max(1, |gamma|), rounded up to the next float."""
    val = gamma + safety * allowance + 1e-12 * max(1.0, abs(gamma))
    return math.nextafter(val, math.inf)


def build_certificate(relax: SOSRelaxation, sol: SOSSolution, *, bound: float, solver: str,
                      solver_version: str, solver_info: dict | None = None,
                      command: str | None = None) -> dict:
    """The whole ``terminal_cost_bound`` document of an SOS solution: problem block
    (with the claim ``<= bound``), certificate block, solver info, provenance and
    the two hashes."""
    prob = relax.problem
    problem = problem_block(prob, bound)
    cert = relax.certificate_block(sol) if hasattr(relax, "certificate_block") else certificate_block(sol)
    info = {k: str(v) for k, v in (solver_info or {}).items()}
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "problem": problem,
        "certificate": cert,
        "solver": info,
        "provenance": {
            "sosvv_version": __version__,
            "solver": solver,
            "solver_version": solver_version,
            "order": int(relax.degrees.order),
            "created": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "command": command if command is not None else " ".join([os.path.basename(sys.argv[0])] + sys.argv[1:]),
            "machine": machine(),
        },
        "hashes": {"problem": sha256_of(problem), "certificate": sha256_of(cert)},
    }


def write_certificate(doc: dict, path) -> Path:
    """Write atomically: a unique temporary file in the same folder, fsynced, then
    renamed onto ``path`` (:mod:`sosvv.atomic`), so readers never see a torn
    file and concurrent writers of one path do not collide."""
    from .atomic import write_text_atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False) + "\n"
    return write_text_atomic(path, text)


__all__ = ["build_certificate", "write_certificate", "problem_block", "certificate_block",
           "claim_bound", "residual_allowance", "Fraction"]


# ---------------------------------------------------------------- other kinds
def _scaling_block(prob: NormalizedProblem) -> dict:
    return problem_block(prob, 0.0)["scaling"]


def _generic_obligations(cs, x) -> list:
    obligations = []
    for ident, grams in zip(cs.identities, cs.grams(x)):
        mults = [{"constraint": gt.constraint, "basis": [list(map(int, e)) for e in gt.basis],
                  "gram": _packed_upper(0.5 * (Q + Q.T))} for gt, Q in grams]
        face = None
        if ident.kind == "face":
            face = {"state": int(ident.meta["state"]), "side": int(ident.meta["side"])}
        entry = {"name": ident.name, "kind": ident.kind,
                 "cell": ident.meta.get("cell") if ident.kind == "cell" else None,
                 "face": face, "multipliers": mults}
        if ident.meta.get("vertex") is not None:
            entry["vertex"] = [int(s) for s in ident.meta["vertex"]]
        obligations.append(entry)
    return obligations


def _envelope(kind_problem: dict, cert: dict, solver: str, solver_version: str, order: int,
              info: dict | None, command: str | None) -> dict:
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "problem": kind_problem,
        "certificate": cert,
        "solver": {k: str(v) for k, v in (info or {}).items()},
        "provenance": {
            "sosvv_version": __version__, "solver": solver, "solver_version": solver_version,
            "order": int(order),
            "created": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "command": command if command is not None else " ".join([os.path.basename(sys.argv[0])] + sys.argv[1:]),
            "machine": machine(),
        },
        "hashes": {"problem": sha256_of(kind_problem), "certificate": sha256_of(cert)},
    }


def __getattr__(name: str):
    """The barrier and Lyapunov blocks live in their kind modules (sosvv.kinds)."""
    if name in ("barrier_problem_block", "build_barrier_certificate"):
        from .kinds import barrier

        return getattr(barrier, name)
    if name in ("lyapunov_problem_block", "build_lyapunov_certificate"):
        from .kinds import lyapunov

        return getattr(lyapunov, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
