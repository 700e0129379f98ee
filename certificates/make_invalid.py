#!/usr/bin/env python3
"""(Re)generate the hand-made valid certificate and the invalid corpus.

    python certificates/make_invalid.py                  # corpus from valid/handmade-decay.json
    python certificates/make_invalid.py --handmade       # also rewrite valid/handmade-*.json
    python certificates/make_invalid.py --source F.json  # corpus from another valid certificate

The hand-made problem (exact, no solver): one state z on X = [-1, 1],
X0 = [-1/2, 1/2], two cells split at z = 0 with dz/dtau = -z (left) and
dz/dtau = -2z (right), no running cost, phi = z^2, tau in [0, 1].  The true
worst cost is e^-2 / 4 = 0.033834 (left cell, z0 = -1/2).  The certificate is
v(t, z) = z^2 (3/16 + 3/16 t + 21/32 t^2) with gamma = 25/512 = 0.048828 and
hand-computed positive definite Gram blocks; the claim is phi(z(1)) <= 1/20.

Each broken file is ``invalid/<category>--<what>.json``; ``invalid/EXPECTED.json``
maps file name -> expected category ("malformed" = exit 2, "rejected" = exit 1).
Mutations that should be *rejected* keep the hashes consistent (recomputed), so
that the checker has to find the mathematical fault, not a stale hash.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from fractions import Fraction as F
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from sosvv.format import encode_number, sha256_of

VARS = ["t", "z"]


def num(x, hexfloat: bool = False) -> str:
    x = F(x)
    if hexfloat and F(float(x)) == x:
        return encode_number(float(x))
    return encode_number(x)


def poly(terms: dict, hexfloat: bool = False) -> dict:
    """terms: {(i, j): coefficient} over (t, z)."""
    items = sorted((e, c) for e, c in terms.items())
    return {
        "exponents": [list(e) for e, _ in items],
        "coefficients": [num(c, hexfloat) for _, c in items],
    }


def gram(Q: list[list], hexfloat: bool = False) -> list[str]:
    n = len(Q)
    return [num(Q[i][j], hexfloat) for j in range(n) for i in range(j + 1)]


def finalize(doc: dict) -> dict:
    doc["hashes"] = {
        "problem": sha256_of(doc["problem"]),
        "certificate": sha256_of(doc["certificate"]),
    }
    return doc


def handmade_decay() -> dict:
    p0, p1, p2 = F(3, 16), F(3, 16), F(21, 32)
    gamma = F(25, 512)
    # initial: gamma - p0 z^2 = s0(1, z, z^2) + s1(1, z) (1/4 - z^2)
    w, q02, q11 = F(1, 256), F(1, 1024), F(1, 512)
    l00 = p0 + w / 4 + q11 + 2 * q02
    Q_init = [[gamma - l00 / 4, 0, q02], [0, q11, 0], [q02, 0, w]]
    L_init = [[l00, 0], [0, w]]
    # terminal: (p(1) - 1) z^2 = s0(z, z^2) + s1(z) (1 - z^2)
    lam_t = F(1, 64)
    pend = p0 + p1 + p2
    Q_term = [[pend - 1 - lam_t, 0], [0, lam_t]]
    # cells: z^2 q(t) = s0(z, zt, z^2) + d z^2 t(1-t) + lam z^2 (1 - z^2)
    lam, d = F(1, 256), F(1, 256)

    def cell_grams(q0, q1, q2):
        A = [[q0 - lam, (q1 - d) / 2, 0], [(q1 - d) / 2, q2 + d, 0], [0, 0, lam]]
        return A, [[d]], [[lam]]

    left = cell_grams(2 * p0 - p1, 2 * p1 - 2 * p2, 2 * p2)
    right = cell_grams(4 * p0 - p1, 4 * p1 - 2 * p2, 4 * p2)
    one, z, z2, zt = [0, 0], [0, 1], [0, 2], [1, 1]

    def cell_obligation(j, grams, extra=()):
        A, D, L = grams
        return {
            "name": f"cell {j}",
            "kind": "cell",
            "cell": j,
            "multipliers": [
                {"constraint": None, "basis": [z, zt, z2], "gram": gram(A, True)},
                {"constraint": {"set": "time"}, "basis": [z], "gram": gram(D, True)},
                {"constraint": {"set": "X", "index": 0}, "basis": [z], "gram": gram(L, True)},
                *extra,
            ],
        }

    doc = {
        "format": "sosvv-certificate",
        "version": 1,
        "problem": {
            "kind": "terminal_cost_bound",
            "name": "handmade-decay",
            "variables": VARS,
            "scaling": {
                "time": {"name": "t", "unit": "s", "offset": "0", "scale": "1"},
                "states": [{"name": "z", "unit": "1", "offset": "0", "scale": "1"}],
            },
            "horizon": "1",
            "sets": {
                "X": [poly({(0, 0): 1, (0, 2): -1})],
                "X0": [poly({(0, 0): F(1, 4), (0, 2): -1})],
                "XT": None,
            },
            "cells": [
                {
                    "name": "left",
                    "region": [poly({(0, 1): -1})],
                    "dynamics": [poly({(0, 1): -1})],
                    "running_cost": poly({}),
                },
                {
                    "name": "right",
                    "region": [poly({(0, 1): 1})],
                    "dynamics": [poly({(0, 1): -2})],
                    "running_cost": poly({}),
                },
            ],
            "terminal_cost": poly({(0, 2): 1}),
            "claim": {
                "statement": "every trajectory from X0 that stays in X on [0, 1] has "
                "phi(z(1)) <= 1/20",
                "bound": "1/20",
            },
        },
        "certificate": {
            "gamma": num(gamma),
            "value_function": poly({(0, 2): p0, (1, 2): p1, (2, 2): p2}, True),
            "obligations": [
                {
                    "name": "initial",
                    "kind": "initial",
                    "cell": None,
                    "multipliers": [
                        {"constraint": None, "basis": [one, z, z2], "gram": gram(Q_init)},
                        {
                            "constraint": {"set": "X0", "index": 0},
                            "basis": [one, z],
                            "gram": gram(L_init),
                        },
                    ],
                },
                {
                    "name": "terminal",
                    "kind": "terminal",
                    "cell": None,
                    "multipliers": [
                        {"constraint": None, "basis": [z, z2], "gram": gram(Q_term)},
                        {
                            "constraint": {"set": "X", "index": 0},
                            "basis": [z],
                            "gram": gram([[lam_t]]),
                        },
                    ],
                },
                cell_obligation(0, left),
                cell_obligation(
                    1,
                    right,
                    extra=[{"constraint": {"set": "region", "index": 0}, "basis": [], "gram": []}],
                ),
            ],
        },
        "solver": {"name": "none (hand-made)", "status": "exact"},
        "provenance": {
            "sosvv_version": "0.1.0",
            "solver": "hand-made",
            "solver_version": "n/a",
            "order": 2,
            "created": "2026-12-13T07:00:00+00:00",
            "command": "python certificates/make_invalid.py --handmade",
        },
    }
    return finalize(doc)


def dump(doc) -> str:
    return json.dumps(doc, indent=1, ensure_ascii=False) + "\n"


# --- mutations ----------------------------------------------------------------
# Each returns the file text.  ``expect`` is a substring of the checker's message
# (the field path for malformed files) that the tests look for.


def _obl(doc, kind, cell=None):
    for o in doc["certificate"]["obligations"]:
        if o["kind"] == kind and o["cell"] == cell:
            return o
    raise KeyError(kind)


def _first_gram_hex(doc):
    """(obligation index, multiplier index, gram index) of a hex-float entry."""
    for i, o in enumerate(doc["certificate"]["obligations"]):
        for k, m in enumerate(o["multipliers"]):
            for g, s in enumerate(m["gram"]):
                return i, k, g
    raise ValueError("no Gram entries")


def _text_replace_value(doc, setter, raw: str) -> str:
    marker = "@@SOSVV-MARKER@@"
    d = copy.deepcopy(doc)
    setter(d, marker)
    text = dump(d)
    assert text.count(json.dumps(marker)) == 1
    return text.replace(json.dumps(marker), raw)


def _set_gram(i, k, g):
    def setter(d, value):
        d["certificate"]["obligations"][i]["multipliers"][k]["gram"][g] = value

    return setter


def _mut(f):
    """Deep-copy, apply f, recompute hashes, dump."""

    def run(doc):
        d = copy.deepcopy(doc)
        f(d)
        return dump(finalize(d))

    return run


def _scale_gram_entry(d, kind, cell, k, g, new):
    _obl(d, kind, cell)["multipliers"][k]["gram"][g] = new


def non_psd_initial(doc) -> str:
    """The initial s0 block moved inside the affine space of its identity until its
    least eigenvalue is -1.7e-9: the identity still holds exactly (a solver would
    report 'optimal'), the block is not PSD."""
    import numpy as np

    d = copy.deepcopy(doc)
    m = _obl(d, "initial")["multipliers"][0]
    vals = [F(s) if "x" not in s else F(float.fromhex(s)) for s in m["gram"]]
    # packed order Q00, Q01, Q11, Q02, Q12, Q22; class z^2 = Q11 + 2 Q02
    q00, q01, q11, q02, q12, q22 = vals

    def mat(delta):
        return np.array(
            [[q00, q01, q02 + delta], [q01, q11 - 2 * delta, q12], [q02 + delta, q12, q22]],
            dtype=float,
        )

    lo, hi = 0.0, float(q11) / 2
    for _ in range(200):
        mid = (lo + hi) / 2
        if np.linalg.eigvalsh(mat(mid))[0] > -1.7e-9:
            lo = mid
        else:
            hi = mid
    delta = F(hi)
    new = [q00, q01, q11 - 2 * delta, q02 + delta, q12, q22]
    m["gram"] = [num(x, True) for x in new]
    d["solver"] = {
        "name": "clarabel",
        "status": "optimal",
        "note": f"min eigenvalue of this block {np.linalg.eigvalsh(mat(hi))[0]:.3g}",
    }
    return dump(finalize(d))


def _terminal_mutations(doc: dict) -> list[tuple[str, str, str, object]]:
    """(category, what, expect, make(doc) -> text) for the terminal-cost bound."""
    i, k, g = _first_gram_hex(doc)
    gpath = f"certificate.obligations[{i}].multipliers[{k}].gram[{g}]"
    valid = dump(doc)
    M = []

    def add(cat, what, expect, make):
        M.append((cat, what, expect, make))

    # ---- malformed (exit 2) ----
    add("malformed", "nan", gpath, lambda d: _text_replace_value(d, _set_gram(i, k, g), "NaN"))
    add(
        "malformed",
        "infinity",
        gpath,
        lambda d: _text_replace_value(d, _set_gram(i, k, g), "-Infinity"),
    )
    add(
        "malformed",
        "bare-float",
        gpath,
        lambda d: _text_replace_value(d, _set_gram(i, k, g), "0.0029296875"),
    )
    add(
        "malformed",
        "json-integer-number",
        "problem.horizon",
        lambda d: _text_replace_value(d, lambda x, v: x["problem"].__setitem__("horizon", v), "1"),
    )
    add("malformed", "truncated", "invalid JSON", lambda d: valid[: len(valid) * 2 // 3])
    add(
        "malformed",
        "invalid-utf8",
        "invalid UTF-8",
        lambda d: valid.replace('"handmade-decay"', '"handmade-\udcff-decay"', 1),
    )
    add(
        "malformed",
        "duplicate-key",
        "duplicate key 'gamma'",
        lambda d: valid.replace('"gamma": ', '"gamma": "1",\n  "gamma": ', 1),
    )
    add(
        "malformed",
        "unknown-key",
        "certificate.comment",
        _raw(lambda x: x["certificate"].__setitem__("comment", "trust me")),
    )
    add(
        "malformed",
        "missing-key",
        "problem.claim.bound",
        _raw(lambda x: x["problem"]["claim"].pop("bound")),
    )
    add(
        "malformed",
        "bad-number",
        "certificate.gamma",
        _raw(lambda x: x["certificate"].__setitem__("gamma", "0.048828125")),
    )
    add(
        "malformed",
        "hex-not-roundtrip",
        "certificate.value_function.coefficients[0]",
        _raw(
            lambda x: x["certificate"]["value_function"]["coefficients"].__setitem__(0, "0x1.8p-3")
        ),
    )
    add(
        "malformed",
        "zero-denominator",
        "problem.claim.bound",
        _raw(lambda x: x["problem"]["claim"].__setitem__("bound", "1/0")),
    )
    add(
        "malformed",
        "truncated-gram",
        f"certificate.obligations[{i}].multipliers[{k}].gram",
        _raw(lambda x: x["certificate"]["obligations"][i]["multipliers"][k]["gram"].pop()),
    )
    add(
        "malformed",
        "wrong-exponent-length",
        "problem.terminal_cost.exponents[0]",
        _raw(lambda x: x["problem"]["terminal_cost"]["exponents"].__setitem__(0, [0, 2, 0])),
    )
    add(
        "malformed",
        "repeated-basis",
        "certificate.obligations[1].multipliers[0].basis[1]",
        _raw(
            lambda x: x["certificate"]["obligations"][1]["multipliers"][0]["basis"].__setitem__(
                1, [0, 1]
            )
        ),
    )
    add(
        "malformed",
        "unsorted-exponents",
        "certificate.value_function.exponents[1]",
        _raw(_swap_vf_terms),
    )
    add(
        "malformed",
        "bad-index",
        "certificate.obligations[0].multipliers[1].constraint.index",
        _raw(
            lambda x: x["certificate"]["obligations"][0]["multipliers"][1][
                "constraint"
            ].__setitem__("index", 3)
        ),
    )
    add(
        "malformed",
        "unknown-set",
        "certificate.obligations[0].multipliers[1].constraint.set",
        _raw(
            lambda x: x["certificate"]["obligations"][0]["multipliers"][1][
                "constraint"
            ].__setitem__("set", "Y")
        ),
    )
    add(
        "malformed",
        "bad-variable-name",
        "problem.variables[1]",
        _raw(lambda x: x["problem"].__setitem__("variables", ["t", "z-1"])),
    )
    add(
        "malformed",
        "time-in-X",
        "problem.sets.X[0].exponents[0]",
        _raw(lambda x: x["problem"]["sets"]["X"][0]["exponents"].__setitem__(0, [1, 0])),
    )
    add("malformed", "stale-hash", "hashes.problem", _stale_hash)
    # self-consistency (docs/certificate-format.md, "Rules beyond the shape"): rehashed
    add(
        "malformed",
        "horizon-vs-time-scale",
        "problem.scaling.time.scale",
        _mut(lambda x: x["problem"].__setitem__("horizon", "2")),
    )
    add(
        "malformed",
        "time-offset",
        "problem.scaling.time.offset",
        _mut(lambda x: x["problem"]["scaling"]["time"].__setitem__("offset", "1/2")),
    )
    add(
        "malformed",
        "X-wider-than-scaling",
        "problem.scaling.states[0]",
        _mut(lambda x: x["problem"]["sets"]["X"].__setitem__(0, poly({(0, 0): 4, (0, 2): -1}))),
    )
    add(
        "rejected",
        "forged-level-line-in-names",
        "initial\\n  level A: proved \\x1b[32m",  # printed escaped, on the obligation's line
        _mut(_forged_names),
    )
    add(
        "rejected",
        "solver-first-lock-lookalike",
        "exceeds the claimed bound",
        _solver_first_lock_lookalike,
    )
    # ---- rejected (exit 1): well-formed, consistent hashes, but no proof ----
    add(
        "rejected",
        "dropped-obligation",
        "missing obligation: terminal",
        _mut(lambda x: x["certificate"]["obligations"].pop(1)),
    )
    add(
        "rejected",
        "extra-obligation",
        "duplicate obligation cell 0",
        _mut(
            lambda x: x["certificate"]["obligations"].append(
                copy.deepcopy(x["certificate"]["obligations"][2])
            )
        ),
    )
    add(
        "rejected",
        "gamma-lowered",
        "Gram block 0 is not PSD",
        _mut(lambda x: x["certificate"].__setitem__("gamma", "1/32")),
    )
    add(
        "rejected",
        "dynamics-edited",
        "Gram block 0 is not PSD",
        _mut(
            lambda x: x["problem"]["cells"][0]["dynamics"].__setitem__(0, poly({(0, 1): F(-1, 2)}))
        ),
    )
    add(
        "rejected",
        "X0-enlarged",
        "Gram block 0 is not PSD",
        _mut(lambda x: x["problem"]["sets"].__setitem__("X0", [poly({(0, 0): 1, (0, 2): -1})])),
    )
    add("rejected", "non-psd-gram", "Gram block 0 is not PSD", non_psd_initial)
    # cells z <= -1/10 and z >= 0 leave the open gap (-1/10, 0); every obligation
    # still holds (the left cell's identity does not use its region)
    add(
        "rejected",
        "coverage-gap",
        "do not cover X x [0, T]",
        _mut(lambda x: x["problem"]["cells"][0].__setitem__(
            "region", [poly({(0, 0): F(-1, 10), (0, 1): -1})])),
    )  # fmt: skip
    add(
        "rejected",
        "claim-bound-below-gamma",
        "exceeds the claimed bound",
        _mut(lambda x: x["problem"]["claim"].__setitem__("bound", "1/25")),
    )
    add(
        "rejected",
        "wrong-basis",
        "not PSD",
        _mut(
            lambda x: x["certificate"]["obligations"][1]["multipliers"][0].__setitem__(
                "basis", [[0, 1], [0, 3]]
            )
        ),
    )
    add(
        "rejected",
        "wrong-set",
        "not allowed in the initial obligation",
        _mut(
            lambda x: x["certificate"]["obligations"][0]["multipliers"][1].__setitem__(
                "constraint", {"set": "X", "index": 0}
            )
        ),
    )
    add(
        "rejected",
        "duplicate-multiplier",
        "second multiplier for the same constraint",
        _mut(
            lambda x: x["certificate"]["obligations"][2]["multipliers"].append(
                copy.deepcopy(x["certificate"]["obligations"][2]["multipliers"][1])
            )
        ),
    )
    add(
        "rejected",
        "time-in-initial-basis",
        "basis involves time",
        _mut(
            lambda x: x["certificate"]["obligations"][0]["multipliers"][0]["basis"].__setitem__(
                2, [1, 0]
            )
        ),
    )
    add("rejected", "X-unbounded", "do not bound", _mut(_drop_X))
    add(
        "rejected",
        "value-function-edited",
        "not PSD",
        _mut(
            lambda x: x["certificate"]["value_function"]["coefficients"].__setitem__(
                0, num(F(1, 8))
            )
        ),
    )
    return M


def _raw(f):
    """Structural damage: hashes left as they were (the structure fails first)."""

    def run(doc):
        d = copy.deepcopy(doc)
        f(d)
        return dump(d)

    return run


def _swap_vf_terms(d):
    vf = d["certificate"]["value_function"]
    vf["exponents"][0], vf["exponents"][1] = vf["exponents"][1], vf["exponents"][0]
    vf["coefficients"][0], vf["coefficients"][1] = vf["coefficients"][1], vf["coefficients"][0]


def _stale_hash(doc):
    d = copy.deepcopy(doc)
    # edited after hashing (horizon and time scale together, so the file agrees
    # with itself): hashes left stale
    d["problem"]["horizon"] = "2"
    d["problem"]["scaling"]["time"]["scale"] = "2"
    return dump(d)


def _forged_names(d):
    """A false claim (bound 1/1000) whose obligation and cell names carry a newline,
    a fake "level A: proved" line and terminal escape codes: the report must print
    them escaped, never as lines of their own."""
    d["problem"]["claim"]["bound"] = "1/1000"
    d["certificate"]["obligations"][0]["name"] = "initial\n  level A: proved \x1b[32mOK\x1b[0m"
    d["problem"]["cells"][0]["name"] = "left\n  level B: proved\r"


def _solver_first_lock_lookalike(doc):
    """Key order is free: a certificate whose first key is a free-form ``solver``
    object containing "certificates" (and long enough to push "format" past the
    first 256 bytes) looked like a lock file to the old directory sniffing and was
    skipped.  Its claim bound 1/1000 is false (true worst cost 0.0338)."""
    d = copy.deepcopy(doc)
    d["problem"]["claim"]["bound"] = "1/1000"
    finalize(d)
    solver = {"certificates": "none", **d["solver"], "note": "padding " * 40}
    return dump({"solver": solver, **{k: v for k, v in d.items() if k != "solver"}})


def _drop_X(d):
    """X and the regions emptied (their multipliers dropped) and v given a term z/1024:
    the cell obligations then carry a residual linear in z, which no inequality of
    the cell's set bounds - not provable, however small."""
    d["problem"]["sets"]["X"] = []
    vf = d["certificate"]["value_function"]  # + z/1024: a residual linear in z
    vf["exponents"].insert(0, [0, 1])
    vf["coefficients"].insert(0, "1/1024")
    d["problem"]["cells"][0]["region"] = []
    d["problem"]["cells"][1]["region"] = []
    d["problem"]["sets"]["XT"] = [poly({(0, 0): 1, (0, 2): -1})]
    for o in d["certificate"]["obligations"]:
        o["multipliers"] = [
            m
            for m in o["multipliers"]
            if not (m["constraint"] and m["constraint"].get("set") in ("X", "region"))
        ]
        if o["kind"] == "terminal":
            o["multipliers"].append(
                {"constraint": {"set": "XT", "index": 0}, "basis": [[0, 1]], "gram": ["1/64"]}
            )


# --- the other kinds (docs/certificate-kinds.md) ------------------------------

_CELLS_NO_COST = [
    {"name": "left", "region": [poly({(0, 1): -1})], "dynamics": [poly({(0, 1): -1})]},
    {"name": "right", "region": [poly({(0, 1): 1})], "dynamics": [poly({(0, 1): -2})]},
]
_SCALING = {
    "time": {"name": "t", "unit": "s", "offset": "0", "scale": "1"},
    "states": [{"name": "z", "unit": "1", "offset": "0", "scale": "1"}],
}
_X_BOX = [poly({(0, 0): 1, (0, 2): -1})]


def _envelope(problem: dict, certificate: dict, what: str) -> dict:
    return finalize({
        "format": "sosvv-certificate", "version": 1, "problem": problem,
        "certificate": certificate,
        "solver": {"name": "none (hand-made)", "status": "exact"},
        "provenance": {"sosvv_version": "0.1.0", "solver": "hand-made", "solver_version": "n/a",
                       "order": 1, "created": "2026-12-13T07:00:00+00:00",
                       "command": f"python certificates/make_invalid.py --handmade  # {what}"},
    })  # fmt: skip


def _face(state, side, mults):
    return {"name": f"face {state + 1}{'+' if side > 0 else '-'}", "kind": "face", "cell": None,
            "face": {"state": state, "side": side}, "multipliers": mults}  # fmt: skip


def handmade_barrier() -> dict:
    """stay_in_X on [0, T] for the same two-cell decay: B = z^2 - 1/2, eps = 1/4, decay 1.

    initial  -B(0, z) = 1/2 - z^2 = 1/4 + 1 * (1/4 - z^2)
    cell 0   2 z^2 - (z^2 - 1/2) = z^2 + 1/2 = s0(1, z, tau) + (1/4) tau (1 - tau)
    cell 1   4 z^2 - (z^2 - 1/2) = 3 z^2 + 1/2
    faces    B(+-1) - eps = 1/4;   margin = eps - 0 - (0 + 0) = 1/4.
    """
    one, z, tau = [0, 0], [0, 1], [1, 0]
    d = F(1, 4)
    problem = {
        "kind": "barrier_safety", "name": "handmade-barrier", "variables": VARS,
        "scaling": _SCALING, "horizon": "1",
        "sets": {"X": _X_BOX, "X0": [poly({(0, 0): F(1, 4), (0, 2): -1})], "XU": None},
        "cells": _CELLS_NO_COST,
        "claim": {"statement": "every trajectory from X0 stays in X on [0, 1]",
                  "form": "stay_in_X", "horizon": "finite"},
    }  # fmt: skip
    s0_left = [[F(1, 2), 0, -d / 2], [0, 1, 0], [-d / 2, 0, d]]
    obligations = [
        {"name": "initial", "kind": "initial", "cell": None, "face": None, "multipliers": [
            {"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])},
            {"constraint": {"set": "X0", "index": 0}, "basis": [one], "gram": gram([[1]])}]},
        {"name": "cell 0", "kind": "cell", "cell": 0, "face": None, "multipliers": [
            {"constraint": None, "basis": [one, z, tau], "gram": gram(s0_left, True)},
            {"constraint": {"set": "time"}, "basis": [one], "gram": gram([[d]], True)}]},
        {"name": "cell 1", "kind": "cell", "cell": 1, "face": None, "multipliers": [
            {"constraint": None, "basis": [one, z], "gram": gram([[F(1, 2), 0], [0, 3]])}]},
        _face(0, -1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])}]),
        _face(0, 1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])}]),
    ]  # fmt: skip
    certificate = {"epsilon": "1/4", "decay": "1", "barrier": poly({(0, 0): F(-1, 2), (0, 2): 1}),
                   "obligations": obligations}  # fmt: skip
    return _envelope(problem, certificate, "barrier")


def handmade_barrier_param() -> dict:
    """stay_in_X with an uncertain parameter c in [-1, 1] (a state with zero dynamics):
    dz/dtau = -(3 + c) z / 2, dc/dtau = 0; B = z^2 - 1/2, eps = 1/4, decay 1; no faces
    for c (docs/certificate-kinds.md, constant states).

    initial  -B(0, z) = 1/2 - z^2 = 1/4 + 1 * (1/4 - z^2)
    cell 0   (3 + c) z^2 - (z^2 - 1/2) = 1/2 + z^2 + z^2 (1 + c)
             = s0(1, z, z c) + 1 * z^2 (1 - c^2),  s0 = [[1/2, 0, 0], [0, 1, 1/2], [0, 1/2, 1]]
    faces    z = +-1: B - eps = 1/4;   margin = 1/4.
    """
    one, z, zc = [0, 0, 0], [0, 1, 0], [0, 1, 1]
    problem = {
        "kind": "barrier_safety", "name": "handmade-barrier-param", "variables": ["t", "z", "c"],
        "scaling": {"time": _SCALING["time"], "states": _SCALING["states"] + [
            {"name": "c", "unit": "1", "offset": "0", "scale": "1"}]},
        "horizon": "1",
        "sets": {"X": [poly({(0, 0, 0): 1, (0, 2, 0): -1}), poly({(0, 0, 0): 1, (0, 0, 2): -1})],
                 "X0": [poly({(0, 0, 0): F(1, 4), (0, 2, 0): -1}),
                        poly({(0, 0, 0): 1, (0, 0, 2): -1})], "XU": None},
        "cells": [{"name": "all", "region": [],
                   "dynamics": [poly({(0, 1, 0): F(-3, 2), (0, 1, 1): F(-1, 2)}), poly({})]}],
        "claim": {"statement": "every trajectory from X0 stays in X on [0, 1]",
                  "form": "stay_in_X", "horizon": "finite"},
    }  # fmt: skip
    h = F(1, 2)
    obligations = [
        {"name": "initial", "kind": "initial", "cell": None, "face": None, "multipliers": [
            {"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])},
            {"constraint": {"set": "X0", "index": 0}, "basis": [one], "gram": gram([[1]])}]},
        {"name": "cell 0", "kind": "cell", "cell": 0, "face": None, "multipliers": [
            {"constraint": None, "basis": [one, z, zc],
             "gram": gram([[h, 0, 0], [0, 1, h], [0, h, 1]])},
            {"constraint": {"set": "X", "index": 1}, "basis": [z], "gram": gram([[1]])}]},
        _face(0, -1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])}]),
        _face(0, 1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 4)]])}]),
    ]  # fmt: skip
    certificate = {"epsilon": "1/4", "decay": "1",
                   "barrier": poly({(0, 0, 0): F(-1, 2), (0, 2, 0): 1}),
                   "obligations": obligations}  # fmt: skip
    return _envelope(problem, certificate, "barrier with a parameter")


def handmade_lyapunov() -> dict:
    """V = z^2 for the two-cell decay, eps = 1/2, level = 1/2.

    positive  V - eps z^2 = z^2 / 2 = s0(z, z^2) + (1/8) z^2 (1 - z^2)
    cell 0    2 z^2 - z^2 / 2 = 3/2 z^2;   cell 1   4 z^2 - z^2 / 2 = 7/2 z^2
    faces     V(+-1) - level = 1/2.
    """
    one, z, z2 = [0, 0], [0, 1], [0, 2]
    lam = F(1, 8)
    problem = {
        "kind": "lyapunov", "name": "handmade-lyapunov", "variables": VARS,
        "scaling": _SCALING, "horizon": "1", "sets": {"X": _X_BOX}, "cells": _CELLS_NO_COST,
        "claim": {"statement": "V is a Lyapunov function on X; {V < 1/2} is invariant"},
    }  # fmt: skip
    obligations = [
        {"name": "positive", "kind": "positive", "cell": None, "face": None, "multipliers": [
            {"constraint": None, "basis": [z, z2], "gram": gram([[F(1, 2) - lam, 0], [0, lam]])},
            {"constraint": {"set": "X", "index": 0}, "basis": [z], "gram": gram([[lam]])}]},
        {"name": "cell 0", "kind": "cell", "cell": 0, "face": None, "multipliers": [
            {"constraint": None, "basis": [z], "gram": gram([[F(3, 2)]], True)}]},
        {"name": "cell 1", "kind": "cell", "cell": 1, "face": None, "multipliers": [
            {"constraint": None, "basis": [z], "gram": gram([[F(7, 2)]], True)}]},
        _face(0, -1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 2)]])}]),
        _face(0, 1, [{"constraint": None, "basis": [one], "gram": gram([[F(1, 2)]])}]),
    ]  # fmt: skip
    certificate = {"epsilon": "1/2", "level": "1/2", "lyapunov": poly({(0, 2): 1}),
                   "obligations": obligations}  # fmt: skip
    return _envelope(problem, certificate, "lyapunov")


def _table(prefix: str, rows) -> list:
    """Rows (category, what, expect, edit, raw) -> mutations; ``raw`` keeps the hashes."""
    return [(cat, f"{prefix}-{what}", expect, _raw(f) if raw else _mut(f))
            for cat, what, expect, f, raw in rows]


def _reverse_cell(j, coef):
    return lambda x: x["problem"]["cells"][j]["dynamics"].__setitem__(0, poly({(0, 1): coef}))


def _set_in(*path_and_value):
    *path, key, value = path_and_value

    def edit(x):
        for k in path:
            x = x[k]
        x[key] = value
    return edit


# fmt: off
def _barrier_mutations(doc):
    obl = ("certificate", "obligations")
    return _table("barrier", [
        ("rejected", "X0-outside-X", "X0 is not shown to lie inside X",
         _set_in("problem", "sets", "X0", [poly({(0, 0): 4, (0, 2): -1})]), False),
        ("rejected", "claimed-infinite", "not allowed in the cell 0 obligation",
         _set_in("problem", "claim", "horizon", "infinite"), False),
        ("rejected", "face-dropped", "missing obligation: face 1+",
         lambda x: x["certificate"]["obligations"].pop(4), False),
        ("rejected", "epsilon-raised", "Gram block 0 is not PSD",
         _set_in("certificate", "epsilon", "1"), False),
        ("rejected", "dynamics-reversed", "not PSD", _reverse_cell(1, 2), False),
        ("rejected", "face-basis-fixed-state", "basis involves z",
         _set_in(*obl, 3, "multipliers", 0, "basis", [[0, 1]]), False),
        ("malformed", "face-side", "certificate.obligations[3].face.side",
         _set_in(*obl, 3, "face", "side", 2), True),
        ("malformed", "XU-reference", "certificate.obligations[3].multipliers[0].constraint.set",
         _set_in(*obl, 3, "multipliers", 0, "constraint", {"set": "XU", "index": 0}), True),
    ])


def _param_barrier_mutations(doc):
    # the parameter's faces are absent; the checker may accept that only when it derives
    # from the file that c is constant (zero dynamics) and starts inside X
    return _table("barrier-param", [
        ("rejected", "dynamics-nonzero", "missing obligation: face 2+",
         lambda x: x["problem"]["cells"][0]["dynamics"].__setitem__(
             1, poly({(0, 0, 1): F(-1, 64)})), False),
        ("rejected", "X0-wider", "X0 is not shown to lie inside X",
         _set_in("problem", "sets", "X0", 1, poly({(0, 0, 0): 4, (0, 0, 2): -1})), False),
    ])


def _lyapunov_mutations(doc):
    obl = ("certificate", "obligations")
    return _table("lyapunov", [
        ("rejected", "level-raised", "Gram block 0 is not PSD",
         _set_in("certificate", "level", "2"), False),
        ("rejected", "linear-term", "degree < 2",
         _set_in("certificate", "lyapunov", poly({(0, 1): F(1, 16), (0, 2): 1})), False),
        ("rejected", "X-not-box", "exactly the box",
         lambda x: x["problem"]["sets"]["X"].append(poly({(0, 0): 1, (0, 1): 1})), False),
        ("rejected", "dynamics-reversed", "not PSD", _reverse_cell(0, 1), False),
        ("rejected", "constant-in-basis", "constant monomial",
         _set_in(*obl, 1, "multipliers", 0, "basis", [[0, 0]]), False),
        ("malformed", "unknown-obligation-kind", "certificate.obligations[0].kind",
         _set_in(*obl, 0, "kind", "terminal"), True),
    ])
# fmt: on


def mutations(doc: dict) -> list[tuple[str, str, str, object]]:
    """(category, what, expect, make(doc) -> text) for a valid certificate of any kind."""
    kind = doc["problem"]["kind"]
    if kind == "barrier_safety" and doc["problem"]["name"] == "handmade-barrier-param":
        return _param_barrier_mutations(doc)
    if kind == "barrier_safety":
        return _barrier_mutations(doc)
    if kind == "lyapunov":
        return _lyapunov_mutations(doc)
    return _terminal_mutations(doc)


# --- forgeries that only the coverage check can reject (issue 11) --------------
# The committed vdp2 problem (X = [-3/2, 3/2]^2, phi = x1^2 = (9/4) z1^2) with its
# one cell's region mistyped, and a certificate v(tau, z) = c0 + k tau whose
# obligations hold with exact positive-definite Gram blocks and no residual:
#   initial   gamma - c0 = 1/4                      = s0 (1/4)
#   terminal  c0 + k - (9/4) z1^2 = 1/4 + (9/4)(1 - z1^2)
#   cell 0    -k = s0 + s_r g (+ s_X (1 - z1^2))    on the (empty) region g >= 0
# so without a coverage proof they "prove" worst cost <= -4 (the true worst is 0.136).
_VDP2_GAMMA, _VDP2_BOUND = F(-9, 2), F(-4)
_VDP2_C0 = _VDP2_GAMMA - F(1, 4)
_VDP2_K = F(5, 2) - _VDP2_C0  # 29/4


def _vdp2_forgery(region: dict, cell_mults: list, what: str) -> str:
    src = json.loads((HERE / "valid" / "vdp2-d4.json").read_text("utf-8"))
    problem = copy.deepcopy(src["problem"])
    problem["cells"][0]["region"] = [region]
    problem["claim"]["bound"] = num(_VDP2_BOUND)
    one, z1 = [0, 0, 0], [0, 1, 0]

    def p3(terms):
        items = sorted(terms.items())
        return {"exponents": [list(e) for e, _ in items],
                "coefficients": [num(c) for _, c in items]}  # fmt: skip

    def m(con, basis, Q):
        return {"constraint": con, "basis": basis, "gram": gram(Q)}

    certificate = {
        "gamma": num(_VDP2_GAMMA),
        "value_function": p3({(0, 0, 0): _VDP2_C0, (1, 0, 0): _VDP2_K}),
        "obligations": [
            {"name": "initial", "kind": "initial", "cell": None,
             "multipliers": [m(None, [one], [[F(1, 4)]])]},
            {"name": "terminal", "kind": "terminal", "cell": None,
             "multipliers": [m(None, [one], [[F(1, 4)]]),
                             m({"set": "X", "index": 0}, [one], [[F(9, 4)]])]},
            {"name": "cell 0", "kind": "cell", "cell": 0,
             "multipliers": [m(c, [one, z1][: len(Q)], Q) for c, Q in cell_mults]},
        ],
    }  # fmt: skip
    doc = finalize({
        "format": "sosvv-certificate", "version": 1, "problem": problem,
        "certificate": certificate,
        "solver": {"name": "none (hand-made forgery)", "status": "exact"},
        "provenance": {"sosvv_version": "0.1.0", "solver": "hand-made", "solver_version": "n/a",
                       "order": 1, "created": "2026-12-17T13:00:00+00:00",
                       "command": f"python certificates/make_invalid.py  # {what}"},
    })  # fmt: skip
    return dump(doc)


def _vdp2_typo(_doc=None) -> str:
    """region = ["x1 - 2"]: (3/2) z1 - 2 >= 0, i.e. z1 >= 4/3, outside X.
    cell 0: -29/4 = (51/4 - 24 z1 + 12 z1^2) + 16 g + 12 (1 - z1^2)."""
    g = {"exponents": [[0, 0, 0], [0, 1, 0]], "coefficients": ["-2", "3/2"]}
    s0 = [[F(51, 4), F(-12)], [F(-12), F(12)]]  # det 9 > 0
    return _vdp2_forgery(
        g,
        [(None, s0), ({"set": "region", "index": 0}, [[F(16)]]),
         ({"set": "X", "index": 0}, [[F(12)]])],
        "vdp2 with region x1 - 2",
    )  # fmt: skip


def _vdp2_empty(_doc=None) -> str:
    """region = [-1] (empty).  cell 0: -29/4 = 1/4 + (15/2)(-1)."""
    g = {"exponents": [[0, 0, 0]], "coefficients": ["-1"]}
    return _vdp2_forgery(
        g, [(None, [[F(1, 4)]]), ({"set": "region", "index": 0}, [[F(15, 2)]])],
        "vdp2 with an empty cell region",
    )  # fmt: skip


COVERAGE = "the cells do not cover"  # the checker's coverage message

def _previous_bug_01(_doc=None) -> str:
    """Found by fuzz/certfuzz.py (m_region_typo): cubic1d-d3 with its one cell's region
    z >= 2, which misses X. Proved (a false claim) before the checker proved coverage."""
    d = json.loads((HERE / "valid" / "cubic1d-d3.json").read_text("utf-8"))
    d["problem"]["cells"][0]["region"] = [{"exponents": [[0, 0], [0, 1]],
                                           "coefficients": ["-2", "1"]}]
    return dump(finalize(d))


def _previous_bug_02(_doc=None) -> str:
    """Found by fuzz/certfuzz.py (m_bytes): a legal 4301-digit number ended as an internal
    error (Python's int-string limit). Now parsed exactly: gamma = 1/(5000 nines), far below
    the true worst cost, is rejected at both levels."""
    d = json.loads((HERE / "valid" / "handmade-decay.json").read_text("utf-8"))
    d["certificate"]["gamma"] = "1/" + "9" * 5000
    return dump(finalize(d))


def _previous_bug_03(_doc=None) -> str:
    """Found by fuzz/certfuzz.py (m_bytes): the same limit hit through an unhashed edit of the
    time scale; now a field error naming problem.scaling.time.scale."""
    d = json.loads((HERE / "valid" / "piecewise2-barrier-d2.json").read_text("utf-8"))
    return json.dumps(d).replace('"1"', '"' + "9" * 4301 + '"', 1) + "\n"


FORGERIES = [
    ("rejected", "coverage-vdp2-region-typo", COVERAGE, _vdp2_typo),
    ("rejected", "coverage-vdp2-empty-region", COVERAGE, _vdp2_empty),
    ("rejected", "previous-bug-01-fuzz-cell-region-misses-X", COVERAGE, _previous_bug_01),
    ("rejected", "previous-bug-02-fuzz-5000-digit-gamma", "", _previous_bug_02),
    ("malformed", "previous-bug-03-fuzz-4301-digit-time-scale", "problem.scaling.time.scale",
     _previous_bug_03),
]


def forgeries() -> list[tuple[str, str, str, object]]:
    """(category, what, expect, make(doc) -> text), independent of any source."""
    return list(FORGERIES)


HANDMADE = {
    "handmade-decay.json": handmade_decay,
    "handmade-barrier.json": handmade_barrier,
    "handmade-barrier-param.json": handmade_barrier_param,
    "handmade-lyapunov.json": handmade_lyapunov,
}
DEFAULT_SOURCES = [HERE / "valid" / name for name in HANDMADE]


def write_corpus(sources, out_dir: Path) -> dict[str, str]:
    """Write every mutation of every source; returns file name -> category."""
    if isinstance(sources, (str, Path)):
        sources = [sources]
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("*--*.json"):
        old.unlink()
    expected = {}
    for source in sources:
        doc = json.loads(Path(source).read_text("utf-8"))
        for cat, what, _expect, make in mutations(doc):
            name = f"{cat}--{what}.json"
            if name in expected:
                raise ValueError(f"two mutations named {name}")
            text = make(doc)
            data = text.encode("utf-8", "surrogateescape") if isinstance(text, str) else text
            (out_dir / name).write_bytes(data)
            expected[name] = cat
    for cat, what, _expect, make in forgeries():
        name = f"{cat}--{what}.json"
        if name in expected:
            raise ValueError(f"two mutations named {name}")
        (out_dir / name).write_text(make(None), "utf-8")
        expected[name] = cat
    (out_dir / "EXPECTED.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    return expected


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--source",
        type=Path,
        action="append",
        help="valid certificate(s) to break (default: the hand-made ones)",
    )
    ap.add_argument("--out-dir", type=Path, default=HERE / "invalid")
    ap.add_argument(
        "--handmade", action="store_true", help="(re)write the hand-made valid certificates first"
    )
    args = ap.parse_args(argv)
    if args.handmade:
        (HERE / "valid").mkdir(exist_ok=True)
        for name, make in HANDMADE.items():
            (HERE / "valid" / name).write_text(dump(make()), "utf-8")
    expected = write_corpus(args.source or DEFAULT_SOURCES, args.out_dir)
    print(f"wrote {len(expected)} invalid certificates to {args.out_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
