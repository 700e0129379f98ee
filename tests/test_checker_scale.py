"""Speed at the issue's scale: one 252 x 252 Gram block (all monomials of degree <= 5
in 5 states), solver-like hex-float entries, through the exact identity, absorption,
level A (ball LDL^T) and level B (Rump) - together well under the 10 s budget."""

from __future__ import annotations

import itertools
import time
from fractions import Fraction

import numpy as np

from sosvv import format as fmt
from sosvv.checker import poly as P
from sosvv.checker.loader import Multiplier, Obligation
from sosvv.checker.obligations import DerivedObligation
from sosvv.checker.verify import level_a_obligation, level_b_obligation, residual


def test_252_block_levels_a_and_b_within_budget():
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
    t0 = time.perf_counter()
    target = P.gram_form(basis, gram)
    # a solver-sized identity error on every coefficient: absorbed by Peyrl-Parrilo
    for k, e in enumerate(sorted(target)):
        target[e] += Fraction((-1) ** k, 2**60)
    t_identity = time.perf_counter() - t0
    box = ({(0,) * 6: Fraction(1), tuple(2 if i == 1 else 0 for i in range(6)): Fraction(-1)},)
    d = DerivedObligation("initial", None, "initial", target, {}, box, True, 6)
    o = Obligation("initial", "initial", None, (Multiplier(None, tuple(basis), gram, text),))
    res = residual(d, o)
    assert res.charge == 0 and len(res.absorbed) == len(target)
    names = ("t",) + tuple(f"x{i}" for i in range(nst))
    t1 = time.perf_counter()
    a = level_a_obligation(d, o, res, names)
    t2 = time.perf_counter()
    b = level_b_obligation(d, o, res, names)
    t3 = time.perf_counter()
    assert a.status == "proved", a.reason
    assert b.status == "proved", b.reason
    total = t3 - t0
    print(
        f"identity {t_identity:.2f} s, residual {t1 - t0 - t_identity:.2f} s, "
        f"A {t2 - t1:.2f} s, B {t3 - t2:.2f} s, total {total:.2f} s"
    )
    assert total < 10.0
