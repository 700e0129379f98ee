"""The reductions of sosvv/solvers/reductions.py as apply/invert pairs, and the solver layer.

- each reduction (RowScaling, ObjectiveScaling, SvecToFull, SlackForm, MomentDualisation,
  FreeElimination, FreeSplit, the SDPA and CSDP chains): invert(apply(x, y)) == (x, y) to rounding on a planted
  primal-dual feasible point of a program with free, nonnegative and PSD blocks; the
  point maps to a feasible point of the reduced program; both objectives carry over
  (``c'x = scale c''x' + offset``, swapped for the dualisation);
- a planted SDP with a known optimum (min <C, X>, trace X = 1: lambda_min(C), plus a free
  and a nonnegative variable) solved through each reduction gives that optimum;
- the Chain fuses consecutive scalings (``y = (kappa d) y'`` exactly, as SDPA's adapter
  always computed it);
- results are frozen; solve() builds a new SolverResult and leaves the back-end's alone;
- the log helpers capture (and, asked to, echo) what a solver prints.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys

import numpy as np
import pytest
import scipy.sparse as sps

from sosvv.conic import Cones, ConicProgram, smat, svec
from sosvv.solvers import BackendResult, SolverResult, Status, solve
from sosvv.solvers import base
from sosvv.solvers.log import capture_fd1, run_binary, tee_fd1
from sosvv.solvers.reductions import (IDENTITY, Chain, FreeElimination, FreeSplit,
                                      MomentDualisation, ObjectiveScaling, RowScaling, SlackForm,
                                      SvecToFull)

TIGHT = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11}


def _psd(rng, n):
    B = rng.normal(size=(n, n))
    return B @ B.T + np.eye(n)


def planted(seed: int = 0):
    """(P, x0, y0): A random, b = A x0 and c = A'y0 + s0 with x0, s0 interior (s0_free = 0),
    so x0 and y0 are primal and dual feasible; rows of very different norms."""
    rng = np.random.default_rng(seed)
    cones = Cones(2, 2, (3, 2))
    m = 6
    A = sps.hstack([sps.csr_matrix(rng.normal(size=(m, 2))),
                    sps.random(m, cones.dim - 2, density=0.7, random_state=seed)]).tocsr()
    A = (sps.diags(10.0 ** rng.integers(-3, 4, size=m)) @ A).tocsr()
    x0 = np.concatenate([rng.normal(size=2), rng.uniform(1, 2, 2), svec(_psd(rng, 3)), svec(_psd(rng, 2))])
    s0 = np.concatenate([np.zeros(2), rng.uniform(1, 2, 2), svec(_psd(rng, 3)), svec(_psd(rng, 2))])
    y0 = rng.normal(size=m)
    return ConicProgram(A, A @ x0, A.T @ y0 + s0, cones), x0, y0


def known_optimum():
    """min <C, X> + 2 t + u  s.t. trace X + t - u = 1, t = 0.25 (as x_f = 0.25), u >= 0, X PSD:
    optimum lambda_min(C) (1 - 0.25 + 0) + 0.5 with u = 0 (u costs 1 + lambda_min(C) > 0)."""
    rng = np.random.default_rng(7)
    C = rng.normal(size=(3, 3))
    C = C + C.T
    lam = np.linalg.eigvalsh(C)[0]
    C = C - (lam + 0.5) * np.eye(3)  # lambda_min(C) = -0.5
    cones = Cones(1, 1, (3,))
    A = sps.csr_matrix(np.array([np.concatenate([[1.0, -1.0], svec(np.eye(3))]),
                                 np.concatenate([[1.0, 0.0], np.zeros(6)])]))
    b = np.array([1.0, 0.25])
    c = np.concatenate([[2.0, 1.0], svec(C)])
    return ConicProgram(A, b, c, cones), -0.5 * 0.75 + 0.5


def rel(a, b):
    return abs(a - b) / max(1.0, abs(a), abs(b))


def reductions(P):
    """Every reduction of P (a fresh object each)."""
    rows = RowScaling(P, rhs_scaling=True)
    full = SvecToFull(rows.reduced)
    return {
        "RowScaling": RowScaling(P, rhs_scaling=True),
        "RowScaling(d=1)": RowScaling(P, np.ones(P.A.shape[0])),
        "ObjectiveScaling": ObjectiveScaling(P),
        "SvecToFull": SvecToFull(P),
        "SlackForm": SlackForm(P),
        "MomentDualisation": MomentDualisation(P),
        "FreeElimination": FreeElimination(P),
        "FreeSplit": FreeSplit(P),
        "Chain(SDPA)": Chain(rows, full, ObjectiveScaling(full.reduced)),
        "Chain(CSDP)": Chain(RowScaling(P), FreeSplit(RowScaling(P).reduced)),
    }


def _reduced_objectives(red, x2, y2):
    """(primal, dual) objective of the reduced program at (x2, y2), in its own form."""
    R = red.reduced
    if hasattr(R, "G"):  # Clarabel's form: q'u and -h'z
        return float(R.q @ x2), float(-R.h @ y2)
    return float(R.c @ x2), float(R.b @ y2)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", list(reductions(planted()[0])))
def test_round_trip_feasibility_and_objectives(name, seed):
    P, x0, y0 = planted(seed)
    red = reductions(P)[name]
    assert red.program is P
    x2, y2 = red.apply(x0, y0)
    x, y = red.invert(x2, y2)
    assert np.allclose(x, x0, rtol=1e-12, atol=1e-12 * np.abs(x0).max())
    assert np.allclose(y, y0, rtol=1e-12, atol=1e-12 * np.abs(y0).max())
    # the image is feasible for the reduced program (its identities, to rounding)
    R = red.reduced
    if hasattr(R, "G"):
        s = R.h - R.G @ x2
        assert np.abs(s[:R.zero]).max() <= 1e-9 * (1 + np.abs(R.h).max())
        assert np.abs(R.G.T @ y2 + R.q).max() <= 1e-9 * (1 + np.abs(R.q).max())
    else:
        assert np.abs(R.A @ x2 - R.b).max() <= 1e-9 * (1 + np.abs(R.b).max())
    # both objectives carry over
    p2, d2 = _reduced_objectives(red, x2, y2)
    p, d = float(P.c @ x0), float(P.b @ y0)
    if isinstance(red, MomentDualisation):  # the roles swap: b'y = -q'u, c'x = -(-h'z)
        assert red.scale == -1.0 and rel(d, red.scale * p2) < 1e-12 and rel(p, red.scale * d2) < 1e-12
    else:
        assert rel(p, red.scale * p2 + red.offset) < 1e-11
        assert rel(d, red.scale * d2 + red.offset) < 1e-11


def test_scalings_are_what_they_say():
    P, x0, y0 = planted(3)
    rows = RowScaling(P, rhs_scaling=True)
    norms = np.sqrt(np.asarray(rows.reduced.A.multiply(rows.reduced.A).sum(axis=1)).ravel())
    assert np.allclose(norms, 1.0)  # every row of D A has norm 1
    assert np.abs(rows.reduced.b).max() == 1.0 and rows.scale == rows.beta > 1.0
    obj = ObjectiveScaling(P)
    assert np.abs(obj.reduced.c).max() == 1.0 and obj.scale == obj.kappa
    assert ObjectiveScaling(P, enabled=False).kappa == 1.0
    # the full map: (A M) vec(X) = A svec(X) and <M'c, vec X> = c'svec(X)
    full = SvecToFull(P)
    X, _ = full.apply(x0)
    assert len(X) == 4 + 9 + 4
    assert np.allclose(full.reduced.A @ X, P.A @ x0) and np.isclose(full.reduced.c @ X, P.c @ x0)
    assert np.allclose(smat(x0[4:10]), X[4:13].reshape(3, 3, order="F"))


def test_chain_fuses_consecutive_scalings():
    """y = (kappa d) y' and x = beta svec(sym X), each one rounding: the exact expressions of
    the SDPA adapter before the reductions existed (its outputs stayed bit-identical)."""
    P, x0, y0 = planted(4)
    rows = RowScaling(P, rhs_scaling=True)
    full = SvecToFull(rows.reduced)
    obj = ObjectiveScaling(full.reduced)
    assert obj.kappa != 1.0 and rows.beta != 1.0
    chain = Chain(rows, full, obj)
    X, Y = chain.apply(x0, y0)
    x, y = chain.invert(X, Y)
    assert np.array_equal(y, obj.kappa * rows.d * Y)
    assert np.array_equal(x, rows.beta * full.invert(X)[0])
    # the same as inverting one by one, to rounding
    xs, ys = rows.invert(*full.invert(*obj.invert(X, Y)))
    assert np.allclose(x, xs, rtol=1e-15, atol=0) and np.allclose(y, ys, rtol=1e-15, atol=0)
    assert chain.scale == rows.beta * obj.kappa and chain.offset == 0.0
    assert (rows.x_scale, full.y_scale, obj.x_scale) == (rows.beta, IDENTITY, IDENTITY)


def test_chain_composes_offsets():
    """An offset of an inner reduction is scaled by the outer reductions' scale."""
    P, x0, y0 = planted(5)
    rows = RowScaling(P, rhs_scaling=True)
    elim = FreeElimination(rows.reduced)
    chain = Chain(rows, elim)
    assert elim.offset != 0.0 and chain.offset == rows.scale * elim.offset
    x2, y2 = chain.apply(x0, y0)
    assert rel(P.c @ x0, chain.scale * (elim.reduced.c @ x2) + chain.offset) < 1e-11
    assert rel(P.b @ y0, chain.scale * (elim.reduced.b @ y2) + chain.offset) < 1e-11


def _check_optimum(P, x, y, opt, tol=1e-7):
    assert rel(P.c @ x, opt) < tol and rel(P.b @ y, opt) < tol
    assert np.abs(P.A @ x - P.b).max() < 1e-7
    assert np.linalg.eigvalsh(smat(x[2:]))[0] > -1e-7 and x[1] > -1e-7


@pytest.mark.parametrize("name", ["RowScaling", "ObjectiveScaling", "FreeElimination",
                                  "FreeSplit"])
def test_planted_sdp_through_a_program_valued_reduction(name):
    """Solve the reduced ConicProgram (Clarabel), invert: the known optimum."""
    P, opt = known_optimum()
    red = {"RowScaling": RowScaling(P, rhs_scaling=True), "ObjectiveScaling": ObjectiveScaling(P),
           "FreeElimination": FreeElimination(P), "FreeSplit": FreeSplit(P)}[name]
    r = solve(red.reduced, "clarabel", settings=dict(TIGHT))
    assert r.status is Status.OPTIMAL
    x, y = red.invert(r.x, r.y)
    _check_optimum(P, x, y, opt)
    assert rel(P.c @ x, red.scale * r.primal_objective + red.offset) < 1e-12


@pytest.mark.parametrize("form", ["sos", "moment"])
def test_planted_sdp_through_clarabels_forms(form):
    """SlackForm (form=sos) and MomentDualisation (form=moment) inside the adapter."""
    P, opt = known_optimum()
    r = solve(P, "clarabel", settings={"form": form, **TIGHT})
    assert r.status is Status.OPTIMAL and r.info["form"] == form
    _check_optimum(P, r.x, r.y, opt)


@pytest.mark.skipif(shutil.which("csdp") is None, reason="csdp not on PATH")
def test_planted_sdp_through_row_scaling_in_csdp():
    P, opt = known_optimum()
    _check_optimum(P, *(lambda r: (r.x, r.y))(solve(P, "csdp")), opt)


def test_planted_sdp_through_the_sdpa_chain():
    """SvecToFull alone (no scaling) and the whole chain, through SDPA."""
    pytest.importorskip("sdpap")
    P, opt = known_optimum()
    for settings in ({"row_scaling": False, "rhs_scaling": False}, {}):
        r = solve(P, "sdpa", settings={**settings, "epsilonStar": 1e-9, "epsilonDash": 1e-9})
        assert r.status.converged, r.raw_status
        _check_optimum(P, r.x, r.y, opt, tol=1e-6)


# ------------------------------------------------------------------ frozen results
def test_results_are_frozen_and_solve_builds_a_new_one():
    P, opt = known_optimum()
    seen = {}

    def run(program, settings, verbose):
        out = BackendResult(status=Status.OPTIMAL, x=np.zeros(P.cones.dim), y=np.zeros(2),
                            primal_objective=0.0, dual_objective=0.0, solver="t", solver_version="0",
                            info={"child_cpu_seconds": 0.0})
        seen["res"] = out
        return out

    base.register(base.Backend(name="test-frozen", module="numpy", install_hint="", run=run,
                               settings=frozenset()))
    try:
        r = solve(P, "test-frozen")
    finally:
        del base.SOLVERS["test-frozen"]
    assert isinstance(r, SolverResult) and r is not seen["res"]
    assert r.solve_seconds >= 0.0 and r.peak_rss_mb > 0.0
    assert r.info["free_variables"] == "native"
    assert seen["res"].info == {"child_cpu_seconds": 0.0}  # the back-end's result is untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.solve_seconds = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        seen["res"].x = None


def test_eliminated_solve_maps_back_into_a_new_result():
    P, opt = known_optimum()
    r = solve(P, "clarabel", settings={"free": "eliminate", **TIGHT})
    assert r.info["free_variables"] == "eliminated" and r.info["pivots"] == 1
    _check_optimum(P, r.x, r.y, opt)


# ------------------------------------------------------------------ log capture
def test_run_binary_streams_and_captures(capsys, tmp_path):
    code, log, cpu, peak = run_binary([sys.executable, "-c",
                                       "import sys; print('it 1'); print('oops', file=sys.stderr); "
                                       "sys.exit(3)"], tmp_path, True)
    assert code == 3 and log == "it 1\noops\n" and cpu >= 0 and peak > 0
    assert capsys.readouterr().out == "it 1\noops\n"
    code, log, _, _ = run_binary([sys.executable, "-c", "print('quiet')"], tmp_path, False)
    assert code == 0 and log == "quiet\n" and capsys.readouterr().out == ""


@pytest.mark.parametrize("echo", [False, True])
def test_tee_fd1_captures_descriptor_1_and_sys_stdout(capfd, echo):
    with tee_fd1(echo) as log:
        os.write(1, b"from C\n")
        print("from python")
    assert "from C" in log.getvalue() and "from python" in log.getvalue()
    out = capfd.readouterr().out
    assert ("from C" in out) is echo


def test_capture_fd1_captures_without_echo(capfd):
    with capture_fd1() as log:
        os.write(1, b"fd one\n")
        print("py out")
    assert log.getvalue() == "fd one\npy out\n"
    assert capfd.readouterr().out == ""
