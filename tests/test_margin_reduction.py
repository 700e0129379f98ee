"""The margin re-solve as a reduction: apply gives the reduced program and the data to
invert its solutions; invert(lift(x, lam)) == (x, lam), and the reduced program's
residual at lift(x, lam) is the original's at x."""

import numpy as np
import pytest
import scipy.sparse as sps

from sosvv.conic import Cones, ConicProgram, MarginInverse, MarginReduction, smat, svec


def _program(seed=0, free=3, nonneg=2, psd=(2, 3)):
    rng = np.random.default_rng(seed)
    cones = Cones(free, nonneg, psd)
    m = 7
    A = sps.random(m, cones.dim, density=0.6, random_state=seed, format="csr")
    return ConicProgram(A, rng.normal(size=m), rng.normal(size=cones.dim), cones), rng


def _point(prog, rng, gamma_index, gamma):
    x = rng.normal(size=prog.cones.dim)
    x[gamma_index] = gamma
    for o, n in zip(prog.cones.psd_offsets(), prog.cones.psd):
        B = rng.normal(size=(n, n))
        x[o:o + len(svec(B @ B.T))] = svec(B @ B.T + np.eye(n))
    return x


@pytest.mark.parametrize("gamma_index", [0, 1, 2])
def test_round_trip_and_residuals(gamma_index):
    prog, rng = _program(gamma_index)
    red = MarginReduction(gamma_index, 0.75, lam_cap=1.0)
    reduced, inverse = red.apply(prog)
    assert isinstance(inverse, MarginInverse) and inverse.cones == prog.cones
    assert reduced.cones == Cones(prog.cones.free, 1 + prog.cones.nonneg, prog.cones.psd)
    x = _point(prog, rng, gamma_index, 0.75)
    lam = 0.3
    x2 = red.lift(x, lam, inverse)
    back, lam_back = red.invert(x2, inverse)
    assert lam_back == lam and np.allclose(back, x, rtol=0, atol=1e-14)
    # the reduced identities at the lifted point are the original ones at x, plus lam + s = cap
    r = reduced.A @ x2 - reduced.b
    assert np.allclose(r[:-1], prog.A @ x - prog.b, atol=1e-12) and abs(r[-1]) < 1e-15
    assert reduced.c @ x2 == -lam  # maximising lam
    # each Gram block of the inverted point is the reduced block plus lam I
    for (o, n), o2 in zip(zip(prog.cones.psd_offsets(), prog.cones.psd), reduced.cones.psd_offsets()):
        k = len(svec(np.eye(n)))
        assert np.allclose(smat(back[o:o + k]) - smat(x2[o2:o2 + k]), lam * np.eye(n))


def test_with_margin_and_unmargin_are_the_pair():
    prog, rng = _program(5)
    mprog = prog.with_margin(1, -2.0)
    assert mprog.meta["margin"].gamma == -2.0 and "margin" not in prog.meta
    x = _point(prog, rng, 1, -2.0)
    x2 = MarginReduction(1, -2.0).lift(x, -0.1, mprog.meta["margin"])
    back, lam = mprog.unmargin(x2)
    assert lam == -0.1 and np.allclose(back, x, atol=1e-14)
