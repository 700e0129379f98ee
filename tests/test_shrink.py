"""The interior re-solve (bound(shrink=True), ConicProgram.shrunk): every Gram block >= delta I.

When a margin re-solve finds no interior point (its common Gram margin lambda is not positive
although gamma is above gamma*, as Clarabel's did on the F-16 plant's robust order 3), bound()
solves once more with every PSD cone shrunk by delta and gamma minimised; the checker decides,
and the segment from the first solve to that interior point is then bisected as usual."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sosvv.bound import DEFAULT_BACKOFFS, SHRINK_FRACTIONS, bound, write_order_certificate
from sosvv.checker import verify_file
from sosvv.conic import ShrinkReduction, svec_indices
from sosvv.problemfile import load_problem
from sosvv.relaxation.sos import SOSRelaxation, gram_min_eigenvalues
from sosvv.solvers import base, solve
from sosvv.solvers.base import Backend

ROOT = Path(__file__).resolve().parent.parent
CUBIC = ROOT / "examples" / "cubic1d.toml"  # x' = -x^3 ... max x(1)^2 = 1/3 (examples/)
TRUTH = 1.0 / 3.0


@pytest.fixture(scope="module")
def cubic():
    return load_problem(CUBIC)[0]


def test_psd_identity_and_the_round_trip(cubic):
    P = SOSRelaxation(cubic.normalized, 2).program
    e = P.psd_identity()
    assert not e[: P.cones.free + P.cones.nonneg].any()
    for o, n in zip(P.cones.psd_offsets(), P.cones.psd):
        i, j = svec_indices(n)
        assert np.array_equal(e[o: o + len(i)], (i == j).astype(float))
    S = P.shrunk(0.25)
    assert S.meta["shrink"] == 0.25 and (S.A != P.A).nnz == 0 and np.array_equal(S.c, P.c)
    # any x' with A x' = b' maps to an x with A x = b, each block raised by delta I
    rng = np.random.default_rng(0)
    x2 = rng.normal(size=P.cones.dim)
    x = S.unshrink(x2)
    assert np.allclose(P.A @ x - P.b, S.A @ x2 - S.b, atol=1e-12)
    assert np.allclose(x - x2, 0.25 * e, rtol=0, atol=1e-15)
    assert np.array_equal(ShrinkReduction.invert(x2, S), x)


def test_a_shrunk_solve_is_an_interior_point_above_gamma_star(cubic):
    relax = SOSRelaxation(cubic.normalized, 3)
    first = solve(relax.program, "clarabel")
    delta = 1e-4
    S = relax.program.shrunk(delta)
    res = solve(S, "clarabel")
    x = S.unshrink(res.x)
    sol = relax.recover(x)
    assert min(gram_min_eigenvalues(sol)) >= delta * (1 - 1e-6)
    assert np.abs(relax.program.A @ x - relax.program.b).max() < 1e-7
    assert first.primal_objective <= sol.gamma <= first.primal_objective + 1.0  # a bound above


@pytest.fixture
def bad_margin(monkeypatch):
    """``test-bad-margin``: Clarabel, except that a margin program's answer is returned with
    its margin lambda lowered by 10 (every Gram block 10 I below what Clarabel found):
    "optimal" with no interior point, as Clarabel stopped on the F-16 plant. Logs the kind of
    every call."""
    def answer(clarabel, kind, program, settings, verbose):
        res = clarabel.run(program, settings, verbose)
        if kind == "margin" and res.x is not None:
            x = np.array(res.x)
            x[0] -= 10.0  # lambda: the unmargined blocks are Q' + (lambda - 10) I
            res = replace(res, x=x)
        return res

    return _clarabel_but(monkeypatch, "test-bad-margin", answer)


def _clarabel_but(monkeypatch, name, answer):
    """Register the test back-end ``name``: ``answer(clarabel, kind, program, settings,
    verbose)`` with kind "main", "margin" or "shrink"; returns the list of kinds called."""
    base._register_all()
    clarabel = base.SOLVERS["clarabel"]
    calls = []

    def run(program, settings, verbose):
        kind = "margin" if "margin" in program.meta else "shrink" if "shrink" in program.meta else "main"
        calls.append(kind)
        return answer(clarabel, kind, program, settings, verbose)

    monkeypatch.setitem(base.SOLVERS, name,
                        Backend(name=name, module="clarabel", install_hint="(test)",
                                run=run, settings=clarabel.settings, description="test"))
    return calls


def test_a_failed_margin_solve_is_rescued_by_the_interior_re_solve(bad_margin, cubic, tmp_path):
    r = bound(cubic, 3, solver="test-bad-margin")
    # main solve (its own Gram matrices rejected: on the boundary), one margin rung whose
    # lambda is negative, then one interior re-solve; it is proved above gamma* (1 + 1e-6),
    # so the ladder goes on (every rung fails here) and the interior point is kept
    assert bad_margin == ["main", "margin", "shrink"] + ["margin"] * (len(DEFAULT_BACKOFFS) - 1)
    assert r.certified == "proved", r.notes
    assert "interior point (Gram blocks >= " in r.attempt
    delta = SHRINK_FRACTIONS[0] * abs(r.dual_bound)
    assert r.attempt.endswith(f"(interior point (Gram blocks >= {delta:.3g} I))") or \
        r.attempt == f"interior point (Gram blocks >= {delta:.3g} I)"
    # sound and near gamma*: the segment to the first solve brings it down
    assert TRUTH <= r.certified_bound <= TRUTH * (1 + 1e-4)
    assert r.certified_excess is not None and r.certified_excess < 1e-4
    path = write_order_certificate(r, tmp_path / "shrink.json")
    assert verify_file(str(path), levels=("A", "B")).category == "proved"


def test_without_shrink_the_failed_margin_solves_prove_nothing(bad_margin, cubic):
    r = bound(cubic, 3, solver="test-bad-margin", shrink=False, margin=(1e-7, 1e-6))
    assert "shrink" not in bad_margin and bad_margin.count("margin") == 2
    assert r.certified != "proved"


@pytest.fixture
def stuck_first(monkeypatch):
    """``test-stuck-first``: Clarabel, except that the first solve answers ``numerical_error``
    with an interior point at gamma = 0.9 (Clarabel's solution of the margin program there):
    a last iterate that the checker proves, far above the optimum 1/3, as CSDP's stuck first
    solve of the F-16 case-1 MRAC order 5 was (13 x gamma*). Logs the kind of every call."""
    def answer(clarabel, kind, program, settings, verbose):
        if kind != "main":
            return clarabel.run(program, settings, verbose)
        mprog = program.with_margin(SOSRelaxation.GAMMA, 0.9)
        res = clarabel.run(mprog, settings, verbose)
        x, _ = mprog.unmargin(res.x)
        return replace(res, status=base.Status.NUMERICAL_ERROR, x=x,
                       primal_objective=float(program.c @ x), y=np.zeros(program.A.shape[0]),
                       dual_objective=0.0)

    return _clarabel_but(monkeypatch, "test-stuck-first", answer)


def test_a_proved_first_solve_that_stopped_short_gets_the_interior_re_solve(stuck_first, cubic,
                                                                            tmp_path):
    r = bound(cubic, 3, solver="test-stuck-first")
    assert stuck_first == ["main", "shrink"]
    assert r.status is base.Status.NUMERICAL_ERROR and r.dual_bound == pytest.approx(0.9)
    assert r.certified == "proved" and "interior point (Gram blocks >= " in r.attempt
    # was 0.9 (the stuck iterate's); now within 1 % of the truth (delta = 1e-4 x 0.9 costs)
    assert TRUTH <= r.certified_bound <= TRUTH * (1 + 1e-2)
    assert any("stopped short" in n and "0.9" in n for n in r.notes), r.notes
    path = write_order_certificate(r, tmp_path / "stuck.json")
    assert verify_file(str(path), levels=("A", "B")).category == "proved"


def test_without_shrink_the_stuck_first_solve_is_what_is_proved(stuck_first, cubic):
    r = bound(cubic, 3, solver="test-stuck-first", shrink=False)
    assert stuck_first == ["main"]
    assert r.certified == "proved" and r.attempt == "first-solve"
    assert r.certified_bound == pytest.approx(0.9, rel=1e-6)
