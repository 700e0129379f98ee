"""SDPA and cvxpy back-ends against Clarabel on known answers; statuses; settings.

Known answers:
- x' = -x^3, X0 = [-1, 1], X = [-1.5, 1.5], phi = x^2, T = 1: x(T) = x0 / sqrt(1 + 2 x0^2 T),
  so max phi(x(T)) = 1/3 (at x0 = +-1).
- x' = A x (stable), X0 = [-1, 1]^2, phi = (c'x(T))^2: c'x(T) = (e^{A'T} c)' x0, whose
  maximum over the box is ||e^{A'T} c||_1, so max phi = ||e^{A'T} c||_1^2.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sps
import sympy as sp

from sosvv.conic import Cones, ConicProgram, svec
from sosvv.errors import SolverError, SolverNotInstalledError, UnknownOptionError
from sosvv.model import Box, Cell, Problem, State
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.solvers import reductions
from sosvv.solvers.base import Status, solve

sdpa_backend = pytest.importorskip("sosvv.solvers.sdpa_backend")
cvxpy_backend = pytest.importorskip("sosvv.solvers.cvxpy_backend")
pytest.importorskip("sdpap")
pytest.importorskip("cvxpy")

A_LIN = np.array([[-1.0, 0.5], [-0.5, -1.0]])  # symmetric part -I: |x(t)|_2 decreases
C_LIN = np.array([1.0, 0.5])
T_LIN = 1.0


def cubic_problem() -> Problem:
    x, t = sp.symbols("x t")
    return Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x**3])],
                   X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=x**2,
                   name="cubic")


def linear_problem() -> Problem:
    x1, x2, t = sp.symbols("x1 x2 t")
    a = [[sp.Rational(str(v)) for v in row] for row in A_LIN]
    f = [a[0][0] * x1 + a[0][1] * x2, a[1][0] * x1 + a[1][1] * x2]
    c1, c2 = (sp.Rational(str(v)) for v in C_LIN)
    # |x(t)|_2 <= |x0|_2 <= sqrt 2 < 1.5, so trajectories stay in X
    return Problem(states=[State(x1), State(x2)], time=t, horizon=T_LIN, cells=[Cell(f)],
                   X=Box({x1: (-1.5, 1.5), x2: (-1.5, 1.5)}),
                   X0=Box({x1: (-1, 1), x2: (-1, 1)}),
                   terminal_cost=(c1 * x1 + c2 * x2) ** 2, name="linear2")


LINEAR_TRUE = float(np.abs(scipy.linalg.expm(A_LIN.T * T_LIN) @ C_LIN).sum() ** 2)
CUBIC_TRUE = 1.0 / 3.0

CASES = [("cubic", cubic_problem, CUBIC_TRUE, d) for d in (2, 3, 4)] + [
    ("linear2", linear_problem, LINEAR_TRUE, d) for d in (1, 2, 3)
]


@pytest.fixture(scope="module")
def clarabel_bounds():
    out = {}
    for name, make, _, d in CASES:
        prog = SOSRelaxation(make().normalized, d).program
        res = solve(prog, "clarabel")
        assert res.status is Status.OPTIMAL
        out[name, d] = (prog, res)
    return out


def _rel(a, b):
    return abs(a - b) / max(1.0, abs(b))


@pytest.mark.parametrize("name,make,true,d", CASES, ids=[f"{c[0]}-d{c[3]}" for c in CASES])
@pytest.mark.parametrize("solver,rtol", [("sdpa", 2e-5), ("cvxpy", 1e-5)])
def test_agrees_with_clarabel(clarabel_bounds, name, make, true, d, solver, rtol):
    prog, ref = clarabel_bounds[name, d]
    res = solve(prog, solver)
    assert res.status.converged, (res.status, res.raw_status)
    assert _rel(res.primal_objective, ref.primal_objective) < rtol
    assert _rel(res.dual_objective, ref.dual_objective) < rtol
    # y are the moments: b'y is the moment bound and matches c'x (sign of the dual)
    assert _rel(res.dual_objective, res.primal_objective) < 1e-5
    # a bound: never below the true maximum (up to solver tolerance)
    assert res.primal_objective >= true * (1 - 1e-5)
    # x is feasible for the unscaled program (row scaling undone correctly)
    assert np.abs(prog.A @ res.x - prog.b).max() < 1e-6
    s = prog.c - prog.A.T @ res.y
    assert np.abs(s[: prog.cones.free]).max() < 1e-5  # c_f - A_f'y = 0: y unscaled right
    assert min(np.linalg.eigvalsh(S)[0] for S in prog.blocks(s)) > -1e-5


def test_cubic_converges_to_known_answer(clarabel_bounds):
    prog, _ = clarabel_bounds["cubic", 4]
    res = solve(prog, "sdpa")
    assert abs(res.primal_objective - CUBIC_TRUE) < 1e-5


def test_sdpa_elimination_method_runs():
    prog = SOSRelaxation(cubic_problem().normalized, 3).program
    res = solve(prog, "sdpa", settings={"frvMethod": "elimination"})
    assert res.status.converged
    assert abs(res.primal_objective - CUBIC_TRUE) < 1e-5


def test_sdpa_without_row_scaling_same_bound():
    prog = SOSRelaxation(cubic_problem().normalized, 3).program
    a = solve(prog, "sdpa", settings={"row_scaling": False})
    b = solve(prog, "sdpa")
    assert abs(a.dual_objective - b.dual_objective) < 1e-5


@pytest.mark.parametrize("scale", [1e-6, 1e4, 1e6])
def test_sdpa_scale_invariant(scale):
    # without rhs scaling SDPA called phi = 1e4 x^2 "moments infeasible" (pFEAS_dINF)
    x, t = sp.symbols("x t")
    p = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x**3])],
                X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}), terminal_cost=scale * x**2)
    res = solve(SOSRelaxation(p.normalized, 3).program, "sdpa")
    assert res.status.converged, res.raw_status
    assert abs(res.primal_objective / scale - CUBIC_TRUE) < 1e-5
    assert abs(res.dual_objective / scale - CUBIC_TRUE) < 1e-5


@pytest.mark.parametrize("threads", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_sdpa_repeatable_after_a_solve_of_another_size(threads):
    # sdpa-python with 2 threads in one process: order 3 after order 2 came out
    # noINFO / pFEAS / pINF_dFEAS at random; the adapter isolates such solves
    st = {"numThreads": threads}
    p2 = SOSRelaxation(linear_problem().normalized, 2).program
    p3 = SOSRelaxation(linear_problem().normalized, 3).program
    first = solve(p3, "sdpa", settings=st)
    solve(p2, "sdpa", settings=st)
    again = [solve(p3, "sdpa", settings=st) for _ in range(2)]
    assert first.status.converged
    for r in again:
        assert r.status is first.status and r.iterations == first.iterations
        assert abs(r.primal_objective - first.primal_objective) < 1e-9
    assert again[0].info["isolated"] is (threads > 1)


def test_sdpa_isolated_solve_keeps_log_and_reports_child_usage(capfd):
    prog = SOSRelaxation(cubic_problem().normalized, 2).program
    res = solve(prog, "sdpa", settings={"numThreads": 2}, verbose=True)
    out = capfd.readouterr().out
    assert "phase.value" in res.log and "phase.value" in out
    assert res.info["child_peak_rss_mb"] > 0 and res.info["child_cpu_seconds"] >= 0


# ----------------------------------------------------------- packing maps
def test_svec_to_full_map_preserves_products():
    rng = np.random.default_rng(1)
    cones = Cones(free=2, nonneg=1, psd=(3, 1, 4))
    N = cones.dim
    A = sps.random(5, N, density=0.6, random_state=2, format="csr")
    prog = ConicProgram(A, np.zeros(5), rng.normal(size=N), cones)
    blocks = []
    for n in cones.psd:
        B = rng.normal(size=(n, n))
        blocks.append(B + B.T)
    head = rng.normal(size=3)
    x_svec = np.concatenate([head] + [svec(B) for B in blocks])
    x_full = np.concatenate([head] + [B.ravel(order="F") for B in blocks])
    M = reductions.svec_to_full_map(prog)
    assert np.allclose((A @ M) @ x_full, A @ x_svec)
    assert np.allclose((M.T @ prog.c) @ x_full, prog.c @ x_svec)
    assert np.allclose(reductions.full_to_svec(prog, x_full), x_svec)
    for B in blocks:
        S = cvxpy_backend.svec_selector(len(B))
        assert np.allclose(S @ B.ravel(order="F"), svec(B))


# -------------------------------------------------------------- statuses
def _infeasible():  # x1 + x2 = -1 with x1, x2 >= 0 (1 x 1 PSD blocks): no SOS certificate
    return ConicProgram(sps.csr_matrix([[1.0, 1.0]]), np.array([-1.0]), np.zeros(2), Cones(0, 0, (1, 1)))


def _unbounded():  # min -x1 with x1 = x2 >= 0: the SOS side is unbounded, moments infeasible
    return ConicProgram(sps.csr_matrix([[1.0, -1.0]]), np.array([0.0]), np.array([-1.0, 0.0]),
                        Cones(0, 0, (1, 1)))


@pytest.mark.parametrize("solver", ["clarabel", "sdpa", "cvxpy"])
def test_infeasible_and_unbounded_statuses(solver):
    assert solve(_infeasible(), solver).status is Status.PRIMAL_INFEASIBLE
    assert solve(_unbounded(), solver).status is Status.DUAL_INFEASIBLE


@pytest.mark.parametrize(
    "phase,iters,gap,expected",
    [
        ("pdOPT", 20, 1e-9, Status.OPTIMAL),
        ("pdFEAS", 20, 1e-7, Status.ALMOST_OPTIMAL),
        ("pdFEAS", 20, 1e-2, Status.NUMERICAL_ERROR),
        ("pdFEAS", 100, 1e-2, Status.ITERATION_LIMIT),
        ("pFEAS", 100, np.nan, Status.ITERATION_LIMIT),
        ("dFEAS", 30, np.nan, Status.NUMERICAL_ERROR),
        ("dUNBD", 30, np.nan, Status.PRIMAL_INFEASIBLE),
        ("pINF_dFEAS", 30, np.nan, Status.PRIMAL_INFEASIBLE),
        ("pUNBD", 30, np.nan, Status.DUAL_INFEASIBLE),
        ("pFEAS_dINF", 30, np.nan, Status.DUAL_INFEASIBLE),
        ("pdINF", 30, np.nan, Status.FAILED),
        ("noINFO", 30, np.nan, Status.FAILED),
        ("noINFO", 100, np.nan, Status.ITERATION_LIMIT),
    ],
)
def test_sdpa_status_map(phase, iters, gap, expected):
    assert sdpa_backend.map_status(phase, iters, 100, gap) is expected


def test_sdpa_iteration_limit():
    prog = SOSRelaxation(cubic_problem().normalized, 3).program
    res = solve(prog, "sdpa", settings={"maxIteration": 3})
    assert res.status is Status.ITERATION_LIMIT
    assert res.iterations == 3
    assert res.x is not None and res.y is not None


# ------------------------------------------------------------- settings
@pytest.mark.parametrize("solver,bad", [("sdpa", {"max_iter": 5}), ("sdpa", {"print": "no"}),
                                        ("cvxpy", {"solver": "SCS"})])
def test_unknown_settings_raise(solver, bad):
    with pytest.raises(UnknownOptionError, match="unknown setting"):
        solve(_infeasible(), solver, settings=bad)


@pytest.mark.parametrize("bad", [{"epsilonStar": "small"}, {"maxIteration": 2.5},
                                 {"frvMethod": "magic"}])
def test_sdpa_bad_setting_values_raise(bad):
    with pytest.raises(SolverError):
        solve(_infeasible(), "sdpa", settings=bad)


def test_cvxpy_unknown_solver_raises():
    with pytest.raises(SolverError, match="not installed for cvxpy"):
        solve(_infeasible(), "cvxpy", settings={"cvxpy_solver": "NO_SUCH_SOLVER"})


def test_cvxpy_other_solver_same_bound(clarabel_bounds):
    prog, ref = clarabel_bounds["cubic", 3]
    res = solve(prog, "cvxpy", settings={"cvxpy_solver": "SCS",
                                         "solver_options": {"eps": 1e-8, "max_iters": 20000}})
    assert res.status.converged
    assert abs(res.primal_objective - ref.primal_objective) < 1e-4


# -------------------------------------------------------- missing / logs
@pytest.mark.parametrize("solver,module,hint", [("sdpa", "sdpap", "pip install sdpa-python"),
                                                ("cvxpy", "cvxpy", "pip install cvxpy")])
def test_missing_backend_raises_not_installed(monkeypatch, solver, module, hint):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    with pytest.raises(SolverNotInstalledError, match=hint):
        solve(_infeasible(), solver)


def test_sdpa_message_names_licence_and_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "sdpap", None)
    with pytest.raises(SolverNotInstalledError) as e:
        solve(_infeasible(), "sdpa")
    assert "GPL-2.0" in str(e.value) and "sosvv[sdpa]" in str(e.value)


@pytest.mark.parametrize("solver", ["sdpa", "cvxpy"])
def test_log_captured_and_printed_only_when_verbose(capfd, solver):
    prog = SOSRelaxation(cubic_problem().normalized, 2).program
    quiet = solve(prog, solver)
    out = capfd.readouterr().out
    assert out == ""
    assert len(quiet.log) > 100
    loud = solve(prog, solver, verbose=True)
    out = capfd.readouterr().out
    assert len(out) > 100
    assert ("phase.value" in out) if solver == "sdpa" else ("CVXPY" in out)
    assert loud.log.strip() and loud.log.splitlines()[-1] in out
