"""CSDP and DSDP back-ends (subprocesses on SDPA sparse files) and ``solver="auto"``.

- gamma* of CSDP (c'x) and DSDP (its moment bound b'y) equal Clarabel's at tight
  tolerances to 1e-6 relative on cubic1d (known answer 1/3 at order 3) and vdp2;
- a certificate written from CSDP's solution is proved by the independent checker;
- statuses on a planted infeasible SOS program and on an unbounded one (x' = 1
  leaves X: the moment side is infeasible);
- a missing binary gives the one-line SolverNotInstalledError naming the package,
  and auto falls back to what is installed;
- auto picks Clarabel for small programs, CSDP above the documented size;
- the SDPA file round trip (written program, read-back solution) is exact.

The binaries are installed by ``.ci/run`` (``apt-get install coinor-csdp dsdp``);
on a developer machine without them this module is skipped with that reason.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps
import sympy as sp

from sosvv.conic import Cones, ConicProgram, svec
from sosvv.errors import SolverError, SolverNotInstalledError
from sosvv.model import Box, Cell, Problem, State
from sosvv.problemfile import load_problem
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.solvers import solve
from sosvv.solvers import csdp_backend, dsdp_backend
from sosvv.solvers.base import AUTO_SMALL_GRAM, choose_solver
from sosvv.solvers.reductions import FreeElimination, FreeSplit
from sosvv.solvers.sdpafile import read_blocks, write_sdpa, x_from_blocks

if shutil.which("csdp") is None or shutil.which("dsdp5") is None:
    pytest.skip("csdp/dsdp5 not on PATH: apt-get install coinor-csdp dsdp (.ci/run does)",
                allow_module_level=True)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def program(name: str, order: int) -> ConicProgram:
    prob, _ = load_problem(EXAMPLES / f"{name}.toml")
    return SOSRelaxation(prob.normalized, order).program


CASES = [("cubic1d", 2), ("cubic1d", 3), ("vdp2", 2), ("vdp2", 3)]


@pytest.fixture(scope="module")
def reference():
    return {c: solve(program(*c), "clarabel", settings=TIGHT).primal_objective for c in CASES}


@pytest.mark.parametrize("case", CASES)
def test_csdp_matches_clarabel(case, reference):
    P = program(*case)
    r = solve(P, "csdp")
    g = reference[case]
    assert r.status.converged, r.raw_status
    assert r.solver == "csdp" and r.iterations > 0
    assert abs(r.primal_objective - g) <= 1e-6 * abs(g)
    assert abs(r.dual_objective - g) <= 1e-6 * abs(g)  # the moment bound of the same solve
    # the solution satisfies the identities to solver accuracy (full precision read back)
    assert np.abs(P.A @ r.x - P.b).max() <= 1e-7
    # the child's own CPU and memory are reported
    assert r.info["child_cpu_seconds"] >= 0 and r.info["child_peak_rss_mb"] > 0
    assert r.peak_rss_mb >= r.info["child_peak_rss_mb"]


@pytest.mark.parametrize("scale", [10.0, 1e3])
def test_cost_scale_solves_the_same_program(scale, reference):
    # the file holds S c: x is the same program's, the moments are divided back by S
    case = ("vdp2", 3)
    P = program(*case)
    r = solve(P, "csdp", settings={"cost_scale": scale})
    g = reference[case]
    assert r.status.converged, r.raw_status
    assert r.info["cost_scale"] == scale
    assert abs(r.primal_objective - g) <= 1e-6 * abs(g)
    assert abs(r.dual_objective - g) <= 1e-6 * abs(g)
    assert np.abs(P.A @ r.x - P.b).max() <= 1e-7
    assert float(P.c @ r.x) == r.primal_objective and float(P.b @ r.y) == r.dual_objective


@pytest.mark.parametrize("case", CASES)
def test_dsdp_moment_bound_matches_clarabel(case, reference):
    P = program(*case)
    r = solve(P, "dsdp")
    g = reference[case]
    assert r.status.has_iterate, r.raw_status
    assert r.info["free_variables"] == "eliminated"
    assert abs(r.dual_objective - g) <= 1e-6 * abs(g)
    # the eliminated moments satisfy the free columns' equalities exactly (A_f' y = c_f)
    f = P.cones.free
    assert np.abs(P.A[:, :f].T @ r.y - P.c[:f]).max() <= 1e-9


def test_cubic1d_order3_is_near_the_known_answer():
    r = solve(program("cubic1d", 3), "csdp")
    assert 1 / 3 <= r.primal_objective <= 1 / 3 + 1e-6


def test_csdp_certificate_is_proved_end_to_end(tmp_path):
    from sosvv.bound import bound, write_order_certificate
    from sosvv.checker import verify_file

    prob, _ = load_problem(EXAMPLES / "vdp2.toml")
    r = bound(prob, 2, solver="csdp", margin=(1e-6,))
    # CSDP's own Gram matrices are strictly inside the cone: the first solve is the certificate
    assert r.result.solver == "csdp" and r.certified == "proved" and r.attempt == "first-solve"
    assert r.backoff is None
    path = write_order_certificate(r, tmp_path / "vdp2_d2_csdp.json")
    rep = verify_file(path)
    assert rep.category == "proved"
    lv = rep.level("A")
    assert lv.gamma_proved_float >= r.dual_bound  # never below the solver's gamma*
    assert lv.gamma_proved_float <= r.dual_bound * (1 + 1e-9)


# ----------------------------------------------------------------- statuses
def infeasible_program() -> ConicProgram:
    # free g, 2x2 Gram Q: Q00 = -1 is impossible; min g s.t. g - Q11 = 0
    A = sps.csr_matrix(np.array([[0, 1.0, 0, 0], [1.0, 0, 0, -1.0]]))
    return ConicProgram(A, np.array([-1.0, 0.0]), np.array([1.0, 0, 0, 0]), Cones(1, 0, (2,)))


def leaving_problem() -> Problem:
    t, x = sp.symbols("t x")
    # x' = 1 from |x0| <= 0.1 leaves X = [-1, 1] before T = 1.5: no occupation measure
    return Problem(states=[State(x)], time=t, horizon=1.5, cells=[Cell([sp.Float(1.0)])],
                   X=Box({x: (-1, 1)}), X0=Box({x: (-0.1, 0.1)}), terminal_cost=x**2, name="drift")




@pytest.mark.parametrize("solver", ["csdp", "dsdp"])
def test_infeasible_and_unbounded_statuses(solver):
    from sosvv.solvers import Status

    r = solve(infeasible_program(), solver)
    assert r.status is Status.PRIMAL_INFEASIBLE, r.raw_status
    unb = SOSRelaxation(leaving_problem().normalized, 2).program
    r = solve(unb, solver)
    assert r.status is Status.DUAL_INFEASIBLE, r.raw_status


def test_bound_turns_csdp_unbounded_into_a_proved_empty_set():
    from sosvv.bound import bound
    from sosvv.solvers import Status

    r = bound(leaving_problem(), 2, solver="csdp")
    assert r.status is Status.DUAL_INFEASIBLE and r.empty
    assert r.certified == "proved" and r.certified_bound < -1


def test_status_tables():
    from sosvv.solvers import Status

    assert csdp_backend.map_status(0) is Status.OPTIMAL
    assert csdp_backend.map_status(3) is Status.ALMOST_OPTIMAL
    assert csdp_backend.map_status(4) is Status.ITERATION_LIMIT
    assert csdp_backend.map_status(7) is Status.NUMERICAL_ERROR
    assert csdp_backend.map_status(9) is Status.FAILED
    assert csdp_backend.map_status(137) is Status.FAILED
    m = dsdp_backend.map_status
    assert m("DSDP Converged.", 1e-9, 1e-9) is Status.OPTIMAL
    assert m("DSDP Converged.", 1e-5, 1e-9) is Status.ALMOST_OPTIMAL
    assert m("DSDP Converged.", 1e-2, 1e-9) is Status.NUMERICAL_ERROR
    assert m("DSDP Converged. DSDP Dual Unbounded, Primal Infeasible", 0, 0) is Status.PRIMAL_INFEASIBLE
    assert m("DSDP Converged. DSDP Primal Unbounded, Dual Infeasible", 0, 0) is Status.DUAL_INFEASIBLE
    assert m("DSDP Terminated Due Maximum Number of Iterations", 0, 0) is Status.ITERATION_LIMIT
    assert m("", 0, 0) is Status.FAILED


def test_bad_settings_are_typed_errors():
    P = infeasible_program()
    with pytest.raises(SolverError, match="maxiter"):
        solve(P, "csdp", settings={"maxiter": "many"})
    with pytest.raises(SolverError, match="gaptol"):
        solve(P, "dsdp", settings={"gaptol": float("nan")})
    with pytest.raises(SolverError, match="free"):
        solve(P, "dsdp", settings={"free": "ignore"})
    with pytest.raises(SolverError, match="free"):
        solve(P, "csdp", settings={"free": "split"})
    for bad in (0, -1.0, float("inf"), "big", True):
        with pytest.raises(SolverError, match="cost_scale"):
            solve(P, "csdp", settings={"cost_scale": bad})


def test_log_streams_the_iterations(capsys):
    solve(program("cubic1d", 2), "csdp", verbose=True)
    out = capsys.readouterr().out
    assert "Iter:" in out and "Success" in out
    solve(program("cubic1d", 2), "dsdp", verbose=True)
    out = capsys.readouterr().out
    assert "DSDP Converged" in out


# ------------------------------------------------------- missing binaries, auto
def test_missing_binary_is_one_typed_line(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no csdp, no dsdp5
    for name, pkg in (("csdp", "coinor-csdp"), ("dsdp", "apt-get install dsdp")):
        with pytest.raises(SolverNotInstalledError) as e:
            solve(infeasible_program(), name)
        msg = str(e.value)
        assert "\n" not in msg and pkg in msg and f"solver {name!r} is not installed" in msg


def big_program(n: int = AUTO_SMALL_GRAM + 5) -> ConicProgram:
    # one n x n Gram block, trace = 1, minimise Q00 (a tiny program of a large size class)
    L = n * (n + 1) // 2
    tr = svec(np.eye(n))
    c = np.zeros(L)
    c[0] = 1.0
    return ConicProgram(sps.csr_matrix(tr.reshape(1, -1)), np.array([1.0]), c, Cones(0, 0, (n,)))


def test_auto_picks_by_size():
    assert choose_solver(program("cubic1d", 2))[0] == "clarabel"
    name, why = choose_solver(big_program())
    assert name == "csdp" and why == f"largest Gram {AUTO_SMALL_GRAM + 5}, m 1"
    # a Clarabel-only setting keeps Clarabel whatever the size
    assert choose_solver(big_program(), {"form": "moment"})[0] == "clarabel"
    r = solve(big_program(), "auto")
    assert r.solver == "csdp" and r.info["auto"].startswith(f"auto -> csdp (largest Gram {AUTO_SMALL_GRAM + 5}")
    assert abs(r.primal_objective) <= 1e-7  # min Q00 over trace-1 PSD matrices is 0


def test_auto_mid_range_is_csdp_and_clarabel_without_it(monkeypatch, tmp_path):
    from sosvv.solvers.base import AUTO_CLARABEL_GRAM

    assert choose_solver(big_program(AUTO_CLARABEL_GRAM))[0] == "clarabel"
    assert choose_solver(program("vdp2", 3))[0] == "csdp"  # Gram 20: CSDP first
    assert choose_solver(big_program(AUTO_SMALL_GRAM))[0] == "csdp"
    monkeypatch.setenv("PATH", str(tmp_path))  # no csdp binary: Clarabel, not SDPA
    name, why = choose_solver(program("vdp2", 3))
    assert name == "clarabel" and "csdp is not installed: apt-get install coinor-csdp" in why


def _many_blocks(k: int, n: int) -> ConicProgram:
    # k separate n x n blocks, one trace row each: m = k
    L = n * (n + 1) // 2
    tr = svec(np.eye(n))
    A = sps.kron(sps.eye(k), sps.csr_matrix(tr.reshape(1, -1))).tocsr()
    c = np.zeros(k * L)
    c[::L] = 1.0
    return ConicProgram(A, np.ones(k), c, Cones(0, 0, (n,) * k))


def test_auto_takes_clarabel_for_many_moments_in_small_blocks():
    from sosvv.solvers.base import AUTO_DENSE_M, AUTO_SPARSE_GRAM

    name, why = choose_solver(_many_blocks(AUTO_DENSE_M + 1, AUTO_SPARSE_GRAM))
    assert name == "clarabel" and f"m > {AUTO_DENSE_M}" in why and "dense" in why
    assert choose_solver(_many_blocks(AUTO_DENSE_M, AUTO_SPARSE_GRAM))[0] == "csdp"
    assert choose_solver(_many_blocks(AUTO_DENSE_M + 1, AUTO_SPARSE_GRAM + 1))[0] == "csdp"


def test_auto_without_csdp_falls_back_and_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    name, why = choose_solver(big_program())
    assert name in ("sdpa", "clarabel")
    assert "csdp is not installed: apt-get install coinor-csdp" in why and "\n" not in why


def test_bound_announces_the_auto_choice():
    from sosvv.bound import bound

    said = []
    prob, _ = load_problem(EXAMPLES / "cubic1d.toml")
    r = bound(prob, 2, margin=None, certify=False, progress=said.append)
    assert r.result.solver == "clarabel"
    assert "solver: auto -> clarabel (largest Gram 6, m 25)" in said


# ------------------------------------------------------------- file layout
def test_sdpa_file_round_trip(tmp_path):
    """A planted x written as the file's matrix Y reads back as the same x (the free
    variables split by FreeSplit, as the adapters do; the file format has none)."""
    P = program("vdp2", 2)
    with pytest.raises(ValueError, match="free variables"):
        write_sdpa(P, tmp_path / "p.dat-s")
    split = FreeSplit(P)
    lay = write_sdpa(split.reduced, tmp_path / "p.dat-s")
    rng = np.random.default_rng(0)
    x = rng.standard_normal(P.cones.dim)
    blocks = []
    for o, n in zip(P.cones.psd_offsets(), P.cones.psd):
        from sosvv.conic import smat

        blocks.append(smat(x[o : o + n * (n + 1) // 2]))
    f = P.cones.free
    lp = np.concatenate([np.maximum(x[:f], 0), np.maximum(-x[:f], 0)])
    blocks.append(lp)
    lines = []
    for b, B in enumerate(blocks, start=1):
        if B.ndim == 2:
            i, j = np.triu_indices(B.shape[0])
            lines += [f"2 {b} {p + 1} {q + 1} {float(B[p, q])!r}" for p, q in zip(i, j)]
        else:
            lines += [f"2 {b} {k + 1} {k + 1} {float(v)!r}" for k, v in enumerate(B)]
    back, _ = split.invert(x_from_blocks(split.reduced, read_blocks(lines, lay["structs"])[2]))
    assert np.allclose(back, x, rtol=0, atol=1e-15)
    # and the file's constraint i applied to Y is row i of A x: check through CSDP's solve
    r = solve(P, "csdp")
    assert np.abs(P.A @ r.x - P.b).max() <= 1e-7


def test_elimination_is_exact_algebra():
    P = program("vdp2", 3)
    E = FreeElimination(P)
    assert E.r == P.cones.free and E.reduced.cones.free == 0
    assert E.reduced.A.shape[0] == P.A.shape[0] - E.r
    rng = np.random.default_rng(1)
    xK = rng.standard_normal(P.cones.dim - P.cones.free)
    x, _ = E.invert(xK)
    # least squares against the Gram part: the residual is orthogonal to A_f's columns,
    # and its component along the reduced rows is the reduced residual
    r_full = P.A @ x - P.b
    r_red = E.reduced.A @ xK - E.reduced.b
    Af = P.A[:, : P.cones.free]
    assert np.abs(Af.T @ r_full).max() <= 1e-9 * (1 + np.abs(r_full).max())
    assert np.allclose(r_full[E.N] - E.G @ r_full[E.B], r_red, atol=1e-9)
    z = rng.standard_normal(E.reduced.A.shape[0])
    _, y = E.invert(xK, z)
    assert np.allclose(P.A[:, : P.cones.free].T @ y, P.c[: P.cones.free], atol=1e-9)
    assert np.allclose((P.c - P.A.T @ y)[P.cones.free :], E.reduced.c - E.reduced.A.T @ z, atol=1e-9)
    assert np.isclose(P.b @ y, E.reduced.b @ z + E.offset, atol=1e-9)


def test_sdpa_presets():
    pytest.importorskip("sdpap")
    from sosvv.solvers.sdpa_backend import _options

    o = _options({"preset": "stable"})
    assert o["lambdaStar"] == 1e4 and o["betaBar"] == 0.3 and o["gammaStar"] == 0.8
    assert o["maxIteration"] == 1000
    o = _options({"preset": "accurate", "epsilonStar": 1e-8})
    assert o["epsilonStar"] == 1e-8 and o["epsilonDash"] == 1e-9
    with pytest.raises(SolverError, match="preset"):
        _options({"preset": "fastest"})


def test_elimination_with_a_dependent_free_column_solves_the_same_program():
    """A duplicated free column (rank A_f < f): it is fixed at 0 and DSDP's moment bound
    is unchanged."""
    P = program("cubic1d", 2)
    f = P.cones.free
    A = P.A.tocsc()
    A2 = sps.hstack([A[:, :f], A[:, [1]], A[:, f:]]).tocsr()
    c2 = np.concatenate([P.c[:f], [P.c[1]], P.c[f:]])
    P2 = ConicProgram(A2, P.b, c2, Cones(f + 1, P.cones.nonneg, P.cones.psd))
    E = FreeElimination(P2)
    assert E.r == f and len(E.cols) == f
    r1, r2 = solve(P, "dsdp"), solve(P2, "dsdp")
    assert abs(r1.dual_objective - r2.dual_objective) <= 1e-7
    assert np.abs(P2.A[:, : f + 1].T @ r2.y - c2[: f + 1]).max() <= 1e-9


# ------------------------------------------------- badly scaled free columns
def badly_scaled(P: ConicProgram, spread: float, seed: int = 0):
    """``P`` with free column j multiplied by 10^u_j, u_j uniform in [-spread, spread]: the
    same program in the variables x_f / s (its optimum, moments and Gram part unchanged)."""
    f = P.cones.free
    s = np.ones(P.A.shape[1])
    s[:f] = 10.0 ** np.random.default_rng(seed).uniform(-spread, spread, f)
    return ConicProgram(P.A @ sps.diags(s), P.b, s * P.c, P.cones), s


def test_free_scaling_is_exact_algebra():
    from sosvv.solvers.reductions import FreeScaling

    P, s = badly_scaled(program("vdp2", 3), 6.0)
    E = FreeScaling(P)
    f = P.cones.free
    R = E.reduced
    A = R.A.tocsc()
    # every free column of the reduced program has unit norm; the Gram columns are untouched
    assert np.allclose(np.sqrt(np.asarray(A[:, :f].multiply(A[:, :f]).sum(axis=0)).ravel()), 1.0)
    assert (abs(R.A[:, f:] - P.A[:, f:]).max() == 0) and np.array_equal(R.b, P.b)
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal(P.cones.dim), rng.standard_normal(P.A.shape[0])
    x2, y2 = E.apply(x, y)
    assert np.allclose(E.invert(x2, y2)[0], x) and y2 is y
    # the same residual, objective and dual slack (up to the column scale) at mapped points
    assert np.allclose(R.A @ x2 - R.b, P.A @ x - P.b)
    assert np.isclose(R.c @ x2, P.c @ x) and E.offset == 0.0
    assert np.allclose((R.c - R.A.T @ y)[f:], (P.c - P.A.T @ y)[f:])


def test_csdp_solves_badly_scaled_free_columns(reference):
    """Free columns spread over 1e-4 .. 1e4 (F-16 MRAC: 1 .. 6e7): CSDP on the split stops
    short without the free-column scaling (lack of progress, gamma 0.4 % high) and solves the
    program to the unscaled optimum with it."""
    from sosvv.solvers import Status

    P, s = badly_scaled(program("vdp2", 3), 4.0)
    g = reference[("vdp2", 3)]
    raw = solve(P, "csdp", settings={"free_scaling": False})
    assert raw.status is not Status.OPTIMAL or abs(raw.primal_objective - g) > 1e-4 * g
    r = solve(P, "csdp")
    assert r.status is Status.OPTIMAL and r.info["free_scaling"], r.raw_status
    assert abs(r.primal_objective - g) <= 1e-6 * g and abs(r.dual_objective - g) <= 1e-6 * g
    # x is the badly scaled program's own (mapped back): its identities hold
    assert np.abs(P.A @ r.x - P.b).max() <= 1e-7


# ----------------------------------------------------------------- empty rows
def _with_empty_rows(P: ConicProgram, rhs: float = 0.0) -> ConicProgram:
    """P with an all-zero identity inserted first and last (0 = rhs)."""
    m, n = P.A.shape
    z = sps.csr_matrix((1, n))
    return ConicProgram(sps.vstack([z, P.A, z]).tocsr(), np.r_[rhs, P.b, rhs], P.c, P.cones)


@pytest.mark.parametrize("solver", ["csdp", "dsdp", "clarabel"])
def test_empty_rows_are_dropped_and_their_moments_returned_as_zero(solver):
    # CSDP and DSDP refuse a file with an empty constraint ("Constraint 1 is empty"); a
    # Lyapunov program's constant row is one. 0 = 0 says nothing: the same solution
    P = program("vdp2", 2)
    ref = solve(P, solver)
    r = solve(_with_empty_rows(P), solver)
    assert r.status == ref.status and r.info["empty_rows"] == 2
    assert abs(r.primal_objective - ref.primal_objective) <= 1e-9 * (1 + abs(ref.primal_objective))
    assert len(r.y) == P.A.shape[0] + 2 and r.y[0] == 0 and r.y[-1] == 0
    np.testing.assert_allclose(r.y[1:-1], ref.y, rtol=1e-6, atol=1e-9)
    # 0 = 1 cannot hold: infeasible, without a solve
    bad = solve(_with_empty_rows(P, 1.0), solver)
    assert bad.status.value == "primal_infeasible" and bad.x is None
    assert "0 = 1.0" in bad.raw_status


def test_a_solver_binary_on_the_reference_blas_is_named_with_the_package(monkeypatch):
    """Debian's csdp/dsdp resolve libblas.so.3 to the reference BLAS unless OpenBLAS is
    installed (cubic4 d=3: 13.5 CPU s against 4.1 s): auto's reason says so, with the package."""
    from types import SimpleNamespace

    from sosvv.solvers import base

    ldd = {"ref": "\tlibblas.so.3 => /usr/lib/x86_64-linux-gnu/blas/libblas.so.3 (0x7f)\n",
           "open": "\tlibblas.so.3 => /usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3 "
                   "(0x7f)\n",
           "none": "\tlibc.so.6 => /lib/x86_64-linux-gnu/libc.so.6 (0x7f)\n"}
    which = {"ldd": "/usr/bin/ldd", "csdp": "/usr/bin/csdp"}
    monkeypatch.setattr(base.shutil, "which", lambda n: which.get(n))
    for key, expect in (("ref", True), ("open", False), ("none", False)):
        monkeypatch.setattr(base.subprocess, "run",
                            lambda *a, _k=key, **kw: SimpleNamespace(stdout=ldd[_k]))
        base.reference_blas_hint.cache_clear()
        hint = base.reference_blas_hint("csdp")
        assert (hint is not None) == expect, (key, hint)
        if expect:
            assert "reference BLAS" in hint and "apt-get install libopenblas0-pthread" in hint
    which.pop("ldd")  # no ldd: nothing can be told, nothing is said
    base.reference_blas_hint.cache_clear()
    assert base.reference_blas_hint("csdp") is None
    base.reference_blas_hint.cache_clear()
