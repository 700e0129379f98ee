"""Free variables eliminated exactly (sosvv.solvers.reductions) and the "lie" v-degree rule.

- the reduction is an apply/invert pair: on a planted feasible primal-dual point of a
  program with free variables, apply then invert gives the point back, and both
  objectives carry over through the reduced program (offset included);
- a problem with a closed-form answer (x' = 1 from [0.4, 0.6], maximise x(1)^2: 2.56,
  attained by v = (x + 1 - t)^2 at order 1) solved through the eliminated form by CSDP
  gives 2.56 to 1e-8 and a certificate the independent checker proves;
- two back-ends (CSDP and Clarabel at tight tolerances) agree to 1e-8 on it;
- v_degree="lie" gives a bound <= the uniform rule's, with a larger v, and its
  certificate is proved by the checker; the moment relaxation built with the same rule
  gives the same value (it is the same program's dual).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from sosvv.conic import ConicProgram
from sosvv.errors import UnknownOptionError
from sosvv.model import Box, Cell, Problem, State
from sosvv.problemfile import load_problem
from sosvv.relaxation.moment import MomentRelaxation
from sosvv.relaxation.sos import SOSRelaxation
from sosvv.solvers import solve
from sosvv.solvers.reductions import FreeElimination

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TIGHT = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
needs_csdp = pytest.mark.skipif(shutil.which("csdp") is None,
                                reason="csdp not on PATH: apt-get install coinor-csdp (.ci/run does)")


def drift() -> Problem:
    t, x = sp.symbols("t x")
    return Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([sp.Integer(1)])],
                   X=Box({x: (-3, 3)}), X0=Box({x: (sp.Rational(2, 5), sp.Rational(3, 5))}),
                   terminal_cost=x**2, name="drift")


def vdp2():
    return load_problem(EXAMPLES / "vdp2.toml")[0]


def planted(P: ConicProgram, seed: int):
    """A program with P's A and c whose b makes a random cone point x feasible, and a
    moment vector y with A_f' y = c_f (feasible for the equalities of the dual)."""
    rng = np.random.default_rng(seed)
    f = P.cones.free
    x = rng.standard_normal(P.cones.dim)
    for o, n in zip(P.cones.psd_offsets(), P.cones.psd):  # PSD blocks: svec of M M'
        from sosvv.conic import svec, svec_len

        M = rng.standard_normal((n, n))
        x[o:o + svec_len(n)] = svec(M @ M.T)
    Q = ConicProgram(P.A, P.A @ x, P.c, P.cones)
    Af = P.A[:, :f].toarray()
    y = rng.standard_normal(P.A.shape[0])
    y -= np.linalg.lstsq(Af.T, Af.T @ y - P.c[:f], rcond=None)[0]
    return Q, x, y


@pytest.mark.parametrize("case", [("vdp2", 3), ("drift", 2)])
def test_round_trip_of_the_free_elimination(case):
    prob = vdp2() if case[0] == "vdp2" else drift()
    P = SOSRelaxation(prob.normalized, case[1]).program
    Q, x, y = planted(P, seed=case[1])
    assert np.abs(P.A[:, :P.cones.free].T @ y - P.c[:P.cones.free]).max() <= 1e-9
    R = FreeElimination(Q)
    Pr = R.reduced
    assert Pr.cones.free == 0 and Pr.cones.psd == P.cones.psd
    assert Pr.A.shape[0] == P.A.shape[0] - P.cones.free  # full column rank: one pivot per free variable
    xK, z = R.apply(x, y)
    # the planted point is feasible for the reduced program
    assert np.abs(Pr.A @ xK - Pr.b).max() <= 1e-9 * (1 + np.abs(Pr.b).max())
    x2, y2 = R.invert(xK, z)
    assert np.allclose(x2, x, rtol=0, atol=1e-9 * (1 + np.abs(x).max()))
    assert np.allclose(y2, y, rtol=0, atol=1e-9 * (1 + np.abs(y).max()))
    # objectives preserved: the SOS side c'x and the moment side b'y
    assert np.isclose(Q.c @ x, Pr.c @ xK + R.offset, rtol=1e-12, atol=1e-9)
    assert np.isclose(Q.b @ y, Pr.b @ z + R.offset, rtol=1e-12, atol=1e-9)
    # and the dual slacks agree: the Gram side of the moments is unchanged
    assert np.allclose((Q.c - Q.A.T @ y)[P.cones.free:], Pr.c - Pr.A.T @ z, atol=1e-9)


def test_the_reduction_fills_in_little():
    """The Markowitz pivots keep the reduced program sparse (the dense LU it replaced gave
    a 38x fill on cubic4 d=3; here vdp2 d=4 must stay within 4x of the Gram columns)."""
    P = SOSRelaxation(vdp2().normalized, 4).program
    R = FreeElimination(P)
    assert R.reduced.A.nnz <= 4 * P.A[:, P.cones.free:].nnz


def test_a_bad_free_setting_is_a_usage_error():
    from sosvv.errors import SolverError

    P = SOSRelaxation(drift().normalized, 1).program
    with pytest.raises(SolverError, match="free"):
        solve(P, "clarabel", settings={"free": "split"})


@needs_csdp
def test_closed_form_through_the_eliminated_form(tmp_path):
    from sosvv.bound import bound, write_order_certificate
    from sosvv.checker import verify_file

    r = bound(drift(), 1, solver="csdp", settings={"free": "eliminate"}, margin=(1e-6, 1e-5))
    assert r.result.info["free_variables"] == "eliminated"
    assert abs(r.dual_bound - 2.56) <= 1e-8 * 2.56
    assert abs(r.moment_bound - 2.56) <= 1e-7 * 2.56  # the moment bound of the same solve (CSDP gap)
    assert r.certified == "proved"
    rep = verify_file(write_order_certificate(r, tmp_path / "drift.json"))
    assert rep.category == "proved"
    assert 2.56 <= rep.level("A").gamma_proved_float <= 2.56 * (1 + 1e-5)
    # a second back-end on the same program agrees to 1e-8
    P = SOSRelaxation(drift().normalized, 1).program
    rc = solve(P, "clarabel", settings=TIGHT)
    assert abs(rc.primal_objective - r.dual_bound) <= 1e-8 * 2.56


@needs_csdp
def test_eliminated_and_split_forms_agree_on_vdp2():
    P = SOSRelaxation(vdp2().normalized, 3).program
    a = solve(P, "csdp", settings={"free": "eliminate"})
    b = solve(P, "csdp", settings={"free": "native"})
    assert a.status.converged and b.status.converged
    assert abs(a.primal_objective - b.primal_objective) <= 1e-7 * abs(b.primal_objective)
    # the moments of the eliminated form satisfy the equalities A_f' y = c_f exactly
    f = P.cones.free
    assert np.abs(P.A[:, :f].T @ a.y - P.c[:f]).max() <= 1e-9
    assert np.abs(P.A @ a.x - P.b).max() <= 1e-7


def test_lie_basis_contains_the_uniform_one():
    prob = vdp2().normalized
    u = SOSRelaxation(prob, 3).v_basis
    lie = SOSRelaxation(prob, 3, "lie").v_basis
    assert len(lie) > len(u)
    assert {tuple(e) for e in u} <= {tuple(e) for e in lie}
    # x2' has degree 3, x1' degree 1: t^0 x1^6 (Lie derivative 6 x1^5 x2, degree 6) is in
    assert (0, 6, 0) in {tuple(e) for e in lie} and (0, 6, 0) not in {tuple(e) for e in u}
    # ... but nothing whose derivative along x2' exceeds 2d = 6: x2 x1^4 would give degree 7
    assert (0, 4, 1) not in {tuple(e) for e in lie}
    with pytest.raises(UnknownOptionError, match="v_degree"):
        SOSRelaxation(prob, 3, "full")


@needs_csdp
def test_lie_degree_bound_is_tighter_and_proved(tmp_path):
    from sosvv.bound import bound, write_order_certificate
    from sosvv.checker import verify_file

    uni = bound(vdp2(), 2, solver="csdp", margin=(1e-6, 1e-5, 1e-4))
    lie = bound(vdp2(), 2, solver="csdp", v_degree="lie", margin=(1e-6, 1e-5, 1e-4))
    assert lie.dual_bound <= uni.dual_bound
    assert len(lie.relaxation.v_basis) > len(uni.relaxation.v_basis)
    assert lie.certified == "proved"
    rep = verify_file(write_order_certificate(lie, tmp_path / "vdp2_lie.json"))
    assert rep.category == "proved"
    assert rep.level("A").gamma_proved_float >= lie.dual_bound
    # the moment relaxation with the same test functions is the same program's dual
    mom = solve(MomentRelaxation(vdp2().normalized, 2, "lie").program, "csdp")
    assert abs(mom.dual_objective - lie.dual_bound) <= 1e-6 * abs(lie.dual_bound)


def _cli(*args):
    import contextlib
    import io

    from sosvv.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def test_cli_v_degree_option_and_problem_file_key(tmp_path):
    src = (EXAMPLES / "vdp2.toml").read_text()
    code, out, _ = _cli("bound", str(EXAMPLES / "vdp2.toml"), "--order", "2", "--v-degree", "lie",
                        "--solver", "clarabel", "--json", "--quiet")
    assert code == 0
    lie = json.loads(out)["orders"][0]
    code, out, _ = _cli("bound", str(EXAMPLES / "vdp2.toml"), "--order", "2", "--solver", "clarabel",
                        "--json", "--quiet")
    uni = json.loads(out)["orders"][0]
    assert lie["dual_bound"] < uni["dual_bound"] and lie["checker"] == "proved"
    # the same rule from the file's [relaxation] table
    f = tmp_path / "vdp2_lie.toml"
    f.write_text(src.replace("[relaxation]", '[relaxation]\nv_degree = "lie"'))
    code, out, _ = _cli("bound", str(f), "--order", "2", "--solver", "clarabel", "--json", "--quiet")
    assert code == 0 and abs(json.loads(out)["orders"][0]["dual_bound"] - lie["dual_bound"]) <= 1e-9
    # a bad value is a usage error naming the field
    f.write_text(src.replace("[relaxation]", '[relaxation]\nv_degree = "full"'))
    code, _, err = _cli("bound", str(f), "--order", "2")
    assert code == 2 and "relaxation.v_degree" in err and "Traceback" not in err


def test_dependent_free_columns_with_inconsistent_costs_are_not_eliminated():
    """A duplicated free column with another cost makes the SOS side unbounded; eliminating
    it (fixing it at 0) would solve another program, so the reduction says so."""
    import scipy.sparse as sps

    from sosvv.conic import Cones

    P = SOSRelaxation(drift().normalized, 1).program
    f = P.cones.free
    A = P.A.tocsc()
    A2 = sps.hstack([A[:, :f], A[:, [1]], A[:, f:]]).tocsr()
    same = np.concatenate([P.c[:f], [P.c[1]], P.c[f:]])
    other = same.copy()
    other[f] += 1.0
    assert FreeElimination(ConicProgram(A2, P.b, same, Cones(f + 1, 0, P.cones.psd))).consistent
    assert not FreeElimination(ConicProgram(A2, P.b, other, Cones(f + 1, 0, P.cones.psd))).consistent
