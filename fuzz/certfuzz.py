"""A seeded mutator for certificate files and an independent judge of what the checker accepts.

Every mutant of a committed certificate is rehashed (so that it reaches the checker's real
checks instead of dying on a stale hash) and verified at levels A and B separately. A mutant
the checker PROVES is judged:

* ``weakens``: the mutation provably weakens or keeps the claim (a claim bound raised, terms
  of a polynomial listed in another order, ...): an accepted mutant is still true;
* otherwise the judge simulates the mutant's *own* normalised ODE from points of its own X0
  (fixed-step RK4, the cell whose region holds the current point, trajectories that leave X
  dropped): a staying trajectory whose cost exceeds the claimed bound — or, for a barrier,
  a trajectory that leaves X or enters XU — is a **false accept**, the one result that must
  never happen. Simulation can only refute, so "accepted and not refuted" is what the
  figures count as still true; mutations whose truth a simulation cannot decide
  (Lyapunov claims) are counted apart as "accepted, unjudged".

Levels A (exact) and B (rigorous float) must agree: B never proves what A rejects, and A
never rejects what B proves. This module imports nothing from the builder; the judge does
not use the checker's level C either.
"""

from __future__ import annotations

import copy
import json
import math
import random
import re
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from sosvv.checker import verify_bytes
from sosvv.format import sha256_of

ROOT = Path(__file__).resolve().parents[1]
VALID = ROOT / "certificates" / "valid"
NUM_RE = re.compile(r"-?(?:0x[01]\.[0-9a-f]+p[+-][0-9]+|[0-9]+(?:/[0-9]+)?)\Z")


# --------------------------------------------------------------------------- numbers
def to_fraction(s: str) -> Fraction:
    """A certificate number (``p/q`` or binary64 hex ``0x1.8p+1``) as an exact Fraction."""
    if "0x" in s:
        return Fraction(float.fromhex(s))
    return Fraction(s)


def encode(x: Fraction) -> str:
    """A Fraction in the certificate grammar: ``p`` or ``p/q``."""
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


def rehash(doc: dict) -> dict:
    """Recompute the document's problem and certificate hashes (so a mutant is not
    rejected for its stale hash alone); returns ``doc``."""
    if isinstance(doc.get("hashes"), dict):
        if "problem" in doc:
            doc["hashes"]["problem"] = sha256_of(doc["problem"])
        if "certificate" in doc:
            doc["hashes"]["certificate"] = sha256_of(doc["certificate"])
    return doc


# --------------------------------------------------------------------------- mutators
def _paths(obj, path=()):
    """Every (path, value) in a JSON tree."""
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, path + (i,))


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


def _set(doc, path, value):
    _get(doc, path[:-1])[path[-1]] = value


@dataclass
class Mutant:
    """One mutated certificate: its source file, what was changed, the document (or
    raw bytes) and whether the change only weakens the claim (a proof of it is no false accept)."""
    source: str
    what: str
    doc: dict | None  # None: the mutant is raw bytes
    raw: bytes | None = None
    weakens: bool = False

    def data(self) -> bytes:
        """The bytes handed to the checker."""
        return self.raw if self.raw is not None else json.dumps(self.doc).encode()


def _numbers(doc):
    return [(p, v) for p, v in _paths(doc) if isinstance(v, str) and NUM_RE.match(v)
            and p and p[0] in ("problem", "certificate")]


def m_number(rng, doc):
    """Change one number of the problem or certificate (negate, zero, perturb by
    1e-k or 2^-k, rescale by 2^k, replace, add 1); weakening when the claim's bound grows."""
    nums = _numbers(doc)
    path, v = rng.choice(nums)
    x = to_fraction(v)
    choice = rng.randrange(7)
    if choice == 0:
        y = -x
    elif choice == 1:
        y = Fraction(0)
    elif choice == 2:
        y = x * (1 + Fraction(rng.choice([1, -1]), 10 ** rng.randint(1, 15)))
    elif choice == 3:
        y = x + rng.choice([1, -1]) * Fraction(1, 2 ** rng.randint(0, 60))
    elif choice == 4:
        y = x * Fraction(2) ** rng.randint(-40, 40)
    elif choice == 5:
        y = Fraction(rng.randint(-10, 10), rng.randint(1, 10))
    else:
        y = x + 1
    _set(doc, path, encode(y))
    weak = path[:3] == ("problem", "claim", "bound") and y >= x
    return f"number {'.'.join(map(str, path))}: {v[:20]} -> {encode(y)[:20]}", weak


def m_exponent(rng, doc):
    """Change one exponent of a polynomial or a Gram basis by +1, -1 or +2 (>= 0)."""
    cands = [(p, v) for p, v in _paths(doc) if isinstance(v, int) and not isinstance(v, bool)
             and "exponents" in p or ("basis" in p and isinstance(v, int))]
    if not cands:
        return None
    path, v = rng.choice(cands)
    y = max(0, v + rng.choice([1, -1, 2]))
    _set(doc, path, y)
    return f"exponent {'.'.join(map(str, path))}: {v} -> {y}", False


def m_key(rng, doc):
    """Drop, rename or add a key of one JSON object."""
    dicts = [(p, v) for p, v in _paths(doc) if isinstance(v, dict) and v]
    path, d = rng.choice(dicts)
    k = rng.choice(list(d))
    op = rng.randrange(3)
    if op == 0:
        del d[k]
        return f"drop key {'.'.join(map(str, path + (k,)))}", False
    if op == 1:
        d[k + "_"] = d.pop(k)
        return f"rename key {'.'.join(map(str, path + (k,)))}", False
    d["extra"] = 0
    return f"add key extra under {'.'.join(map(str, path))}", False


def m_reorder(rng, doc):
    """Permute a polynomial's terms consistently (the same polynomial: weakening)
    or shuffle any other list."""
    lists = [(p, v) for p, v in _paths(doc) if isinstance(v, list) and len(v) >= 2
             and p and p[0] in ("problem", "certificate")]
    if not lists:
        return None
    path, lst = rng.choice(lists)
    if path and path[-1] in ("exponents", "coefficients"):
        # permute the terms of a polynomial consistently: the same polynomial
        parent = _get(doc, path[:-1])
        perm = list(range(len(parent["exponents"])))
        rng.shuffle(perm)
        parent["exponents"] = [parent["exponents"][i] for i in perm]
        parent["coefficients"] = [parent["coefficients"][i] for i in perm]
        return f"permute terms of {'.'.join(map(str, path[:-1]))}", True
    perm = lst[:]
    rng.shuffle(perm)
    _set(doc, path, perm)
    return f"shuffle list {'.'.join(map(str, path))}", False


def m_structure(rng, doc):
    """Drop or duplicate a cell, an obligation, a multiplier, a region constraint or a set."""
    cands = []
    for p, v in _paths(doc):
        if isinstance(v, list) and v and p and p[-1] in ("cells", "obligations", "multipliers",
                                                          "region", "X", "X0", "XT", "XU"):
            cands.append((p, v))
    if not cands:
        return None
    path, lst = rng.choice(cands)
    i = rng.randrange(len(lst))
    if rng.random() < 0.6:
        lst.pop(i)
        return f"drop {'.'.join(map(str, path))}[{i}]", False
    lst.insert(i, copy.deepcopy(lst[i]))
    return f"duplicate {'.'.join(map(str, path))}[{i}]", False


def m_scaling(rng, doc):
    """Change the horizon, or a time or state scale or offset (``x -> 2x + 1`` etc.)."""
    prob = doc.get("problem", {})
    opts = []
    if "horizon" in prob:
        opts.append(("problem", "horizon"))
    sc = prob.get("scaling", {})
    if "time" in sc:
        opts += [("problem", "scaling", "time", "scale"), ("problem", "scaling", "time", "offset")]
    for i, _ in enumerate(sc.get("states", [])):
        opts += [("problem", "scaling", "states", i, "scale"),
                 ("problem", "scaling", "states", i, "offset")]
    if not opts:
        return None
    path = rng.choice(opts)
    v = _get(doc, path)
    y = to_fraction(v) * rng.choice([2, Fraction(1, 2), 3]) + rng.choice([0, 1])
    _set(doc, path, encode(y))
    return f"scaling {'.'.join(map(str, path))}: {v} -> {encode(y)}", False


def m_region_typo(rng, doc):
    """The issue-11 typo: one cell's region becomes a constraint that misses X."""
    cells = doc.get("problem", {}).get("cells")
    if not cells:
        return None
    j = rng.randrange(len(cells))
    nv = len(doc["problem"]["variables"])
    k = rng.randrange(1, nv)
    e0, e1 = [0] * nv, [0] * nv
    e1[k] = 1
    g = rng.choice([{"exponents": [e0, e1], "coefficients": ["-2", "1"]},  # z_k >= 2
                    {"exponents": [e0], "coefficients": ["-1"]}])  # empty
    cells[j]["region"] = [g]
    return f"cell {j} region -> {g}", False


MUTATORS = [m_number, m_number, m_number, m_exponent, m_key, m_reorder, m_structure,
            m_scaling, m_region_typo]


def m_bytes(rng, data: bytes) -> tuple[bytes, str]:
    """A byte-level mutant: a flipped byte, a truncation, a number of thousands of
    digits or a UTF-8 BOM prefix; (bytes, what)."""
    b = bytearray(data)
    op = rng.randrange(4)
    if op == 0 and b:
        i = rng.randrange(len(b))
        b[i] = rng.randrange(256)
        return bytes(b), f"byte {i} flipped"
    if op == 1:
        n = rng.randrange(len(b) + 1)
        return bytes(b[:n]), f"truncated at {n}"
    if op == 2:
        return data.replace(b'"1"', b'"' + b"9" * rng.choice([4301, 5000, 12000]) + b'"', 1), \
            "a number of thousands of digits"
    return b"\xef\xbb\xbf" + data, "UTF-8 BOM prefix"


def mutants(name: str, doc: dict, n: int, seed: int):
    """``n`` mutants of ``doc`` (8 % byte-level, the rest by :data:`MUTATORS`),
    deterministic in (``name``, ``seed``), each rehashed."""
    rng = random.Random(f"{name}:{seed}")
    out = []
    while len(out) < n:
        if rng.random() < 0.08:
            raw, what = m_bytes(rng, json.dumps(doc).encode())
            out.append(Mutant(name, what, None, raw=raw))
            continue
        d = copy.deepcopy(doc)
        mut = rng.choice(MUTATORS)
        r = mut(rng, d)
        if r is None:
            continue
        what, weak = r
        out.append(Mutant(name, what, rehash(d), weakens=weak))
    return out


# --------------------------------------------------------------------------- judge
class _Poly:
    def __init__(self, p, nvars):
        self.E = np.array(p["exponents"], dtype=float).reshape(-1, nvars)
        self.c = np.array([float(to_fraction(c)) for c in p["coefficients"]])

    def __call__(self, X):
        if not len(self.c):
            return np.zeros(len(X))
        with np.errstate(all="ignore"):
            return np.prod(X[:, None, :] ** self.E[None], axis=2) @ self.c


def _polys(lst, nv):
    return [_Poly(p, nv) for p in (lst or [])]


def _inside(polys, X, tol=1e-9):
    ok = np.ones(len(X), bool)
    for g in polys:
        ok &= g(X) >= -tol
    return ok


def judge(doc: dict, *, samples: int = 300, steps: int = 400, seed: int = 0) -> str:
    """'refuted: ...' if a simulation of the mutant's own problem contradicts its claim,
    'not refuted' otherwise, 'unjudged' for claims a simulation does not test."""
    prob = doc["problem"]
    kind = prob["kind"]
    if kind == "lyapunov":
        return "unjudged"
    nv = len(prob["variables"])
    n = nv - 1
    X = _polys(prob["sets"]["X"], nv)
    X0 = _polys(prob["sets"]["X0"], nv)
    XT = _polys(prob["sets"].get("XT"), nv) if prob["sets"].get("XT") else None
    XU = _polys(prob["sets"].get("XU"), nv) if prob["sets"].get("XU") else None
    cells = [(_polys(c["region"], nv), _polys(c["dynamics"], nv),
              _Poly(c["running_cost"], nv) if c.get("running_cost") else None)
             for c in prob["cells"]]
    if not cells or any(len(dyn) != n for _, dyn, _ in cells):
        return "unjudged"
    rng = np.random.default_rng(seed)
    # the claim is about the ODE defined cell by cell on X x [0, 1]: a point of X in no cell
    # leaves the dynamics undefined there, and the claim rests on nothing
    Q = np.column_stack([rng.uniform(0, 1, 4000), rng.uniform(-1, 1, (4000, n))])
    Q = Q[_inside(X, Q)]
    covered = np.zeros(len(Q), bool)
    for reg, _, _ in cells:
        covered |= _inside(reg, Q, 1e-9)
    if len(Q) and not covered.all():
        return f"refuted: the cells leave (t, z) = {np.round(Q[~covered][0], 4).tolist()} uncovered"
    # starts: uniform in [-1, 1]^n at tau = 0, kept in X0 and X (a generous oversample)
    Z = rng.uniform(-1, 1, (samples * 20, n))
    Z = np.vstack([Z, np.zeros((1, n)), np.eye(n), -np.eye(n)])
    P0 = np.column_stack([np.zeros(len(Z)), Z])
    keep = _inside(X0, P0) & _inside(X, P0)
    Z = Z[keep][:samples]
    if not len(Z):
        return "not refuted (no start found)"

    def field(tau, Z):
        P = np.column_stack([np.full(len(Z), tau), Z])
        out = np.full(Z.shape, np.nan)
        free = np.ones(len(Z), bool)
        run = np.zeros(len(Z))
        for reg, dyn, h in cells:
            m = free & _inside(reg, P, 1e-12)
            if m.any():
                out[m] = np.column_stack([f(P[m]) for f in dyn])
                if h is not None:
                    run[m] = h(P[m])
                free &= ~m
        return out, run

    dt = 1.0 / steps
    alive = np.ones(len(Z), bool)
    J = np.zeros(len(Z))
    tau = 0.0
    with np.errstate(all="ignore"):
        for _ in range(steps):
            k1, r1 = field(tau, Z)
            k2, r2 = field(tau + dt / 2, Z + dt / 2 * k1)
            k3, r3 = field(tau + dt / 2, Z + dt / 2 * k2)
            k4, r4 = field(tau + dt, Z + dt * k3)
            Z = Z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            J = J + dt / 6 * (r1 + 2 * r2 + 2 * r3 + r4)
            tau += dt
            P = np.column_stack([np.full(len(Z), tau), Z])
            ok = np.all(np.isfinite(Z), axis=1) & _inside(X, P, 1e-7)
            if kind == "barrier_safety":
                if (alive & ~ok).any() and prob["claim"].get("form") == "stay_in_X":
                    return "refuted: a trajectory from X0 leaves X"
                if XU is not None and (alive & ok & _inside(XU, P, -1e-7)).any():
                    return "refuted: a trajectory enters XU"
            alive &= ok
    if kind == "barrier_safety":
        return "not refuted"
    P = np.column_stack([np.ones(len(Z)), Z])
    if XT is not None:
        alive &= _inside(XT, P, -1e-7)
    if not alive.any():
        return "not refuted (no trajectory stays in X)"
    phi = _Poly(prob["terminal_cost"], nv)
    cost = phi(P[alive]) + J[alive]
    b = float(to_fraction(prob["claim"]["bound"]))
    worst = float(np.max(cost))
    if worst > b + 1e-6 * max(1.0, abs(b)):
        return f"refuted: simulated cost {worst:.6g} > claimed bound {b:.6g}"
    return "not refuted"


# --------------------------------------------------------------------------- campaign
@dataclass
class Tally:
    """Counts of one campaign: tried, rejected, malformed, accepted (weakening, not
    refuted, unjudged) and the lists of false accepts, A/B disagreements and internal errors."""
    tried: int = 0
    rejected: int = 0
    malformed: int = 0
    accepted_weakening: int = 0
    accepted_not_refuted: int = 0
    accepted_unjudged: int = 0
    false_accepts: list = field(default_factory=list)
    ab_disagreements: list = field(default_factory=list)
    internal_errors: list = field(default_factory=list)
    worst_seconds: float = 0.0  # the slowest mutant (levels A and B together)
    worst_mutant: str = ""

    def as_dict(self):
        """The tally as JSON-able counts (lists as their lengths)."""
        return {k: (len(v) if isinstance(v, list) else v) for k, v in self.__dict__.items()}


def run(corpus, per_file: int, seed: int = 0, progress=None) -> Tally:
    """Check ``per_file`` mutants of every file of ``corpus`` at levels A and B
    separately; an accepted mutant that does not only weaken the claim is judged by
    simulation (:func:`judge`): refuted is a false accept."""
    t = Tally()
    for path in corpus:
        doc = json.loads(Path(path).read_text())
        name = Path(path).stem
        for m in mutants(name, doc, per_file, seed):
            t.tried += 1
            data = m.data()
            t0 = time.perf_counter()
            try:
                ra = verify_bytes(data, levels=("A",))
                rb = verify_bytes(data, levels=("B",))
            except Exception as exc:  # noqa: BLE001 - counted, never hidden
                t.internal_errors.append((name, m.what, repr(exc)))
                continue
            dt = time.perf_counter() - t0
            if dt > t.worst_seconds:
                t.worst_seconds, t.worst_mutant = round(dt, 2), f"{name}: {m.what[:120]}"
            if "internal error" in (ra.message or "") + (rb.message or ""):
                t.internal_errors.append((name, m.what, ra.message))
            if rb.category == "proved" and ra.category != "proved":
                # level B (rigorous float) proving what level A (exact) does not
                t.ab_disagreements.append((name, m.what, ra.category, rb.category))
            if ra.category == "malformed":
                t.malformed += 1
                continue
            if ra.category != "proved" or rb.category != "proved":
                t.rejected += 1
                continue
            if m.weakens:
                t.accepted_weakening += 1
                continue
            verdict = judge(m.doc) if m.doc is not None else "unjudged"
            if verdict.startswith("refuted"):
                t.false_accepts.append((name, m.what, verdict))
            elif verdict == "unjudged":
                t.accepted_unjudged += 1
            else:
                t.accepted_not_refuted += 1
        if progress:
            progress(f"{name}: {t.as_dict()}")
    return t


def small_corpus(max_bytes: int = 12_000):
    """The committed valid certificates of at most ``max_bytes`` bytes, sorted."""
    return sorted(p for p in VALID.glob("*.json") if p.stat().st_size <= max_bytes)
