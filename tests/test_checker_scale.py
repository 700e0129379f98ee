"""The issue's scale: one 252 x 252 Gram block (all monomials of degree <= 5 in 5 states),
solver-like hex-float entries, through the exact identity, absorption, level A (ball
LDL^T) and level B (Rump): both levels prove it. How long that takes (the 10 s budget) is
measured by ``benchmarks/budgets.py``, not asserted here."""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np

from sosvv import format as fmt
from sosvv.checker import poly as P
from sosvv.checker.loader import Multiplier, Obligation
from sosvv.checker.obligations import DerivedObligation
from sosvv.checker.verify import level_a_obligation, level_b_obligation, residual


def test_252_block_levels_a_and_b():
    nst = 5
    basis = [(0,) + e for e in itertools.product(range(6), repeat=nst) if sum(e) <= 5]
    basis.sort()
    n = len(basis)
    assert n == 252
    rng = np.random.default_rng(0)
    M = rng.standard_normal((n, n)) / np.sqrt(n)
    Q = M @ M.T + 1e-3 * np.eye(n)
    packed = [Q[i, j] for j in range(n) for i in range(j + 1)]
    text = tuple(fmt.encode_number(float(q)) for q in packed)
    gram = tuple(Fraction(float.fromhex(s)) for s in text)
    target = P.gram_form(basis, gram)
    # a solver-sized identity error on every coefficient: absorbed by Peyrl-Parrilo
    for k, e in enumerate(sorted(target)):
        target[e] += Fraction((-1) ** k, 2**60)
    box = ({(0,) * 6: Fraction(1), tuple(2 if i == 1 else 0 for i in range(6)): Fraction(-1)},)
    d = DerivedObligation("initial", None, "initial", target, {}, box, True, 6)
    o = Obligation("initial", "initial", None, (Multiplier(None, tuple(basis), gram, text),))
    res = residual(d, o)
    assert res.charge == 0 and len(res.absorbed) == len(target)
    names = ("t",) + tuple(f"x{i}" for i in range(nst))
    a = level_a_obligation(d, o, res, names)
    b = level_b_obligation(d, o, res, names)
    assert a.status == "proved", a.reason
    assert b.status == "proved", b.reason
