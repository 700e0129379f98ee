"""The plain-language diagnostics of a weak order (``OrderResult.diagnostics``): a bound that
is only the trivial one (the largest cost on X, not reached from X0), and an order whose v
cannot depend on time in its top degree. Planted cases with known answers."""

import json

import sympy as sp

from sosvv.bound import bound
from sosvv.cli import main
from sosvv.model import Box, Cell, Problem, State

t, x = sp.symbols("t x")


def _problem(f, X0, running=0):
    return Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([f])], X=Box({x: (-1, 1)}),
                   X0=Box({x: X0}), terminal_cost=x**2, running_cost=running, name="planted")


def test_trivial_bound_is_named_when_X0_does_not_reach_it():
    # x' = x from |x0| <= 1/2: x(1) = e x0 reaches |x| = 1 (x0 = 1/e stays in X), so the true
    # sup is 1 = max over X of x^2, above max over X0 (1/4): the trivial bound, and the true one
    r = bound(_problem(x, (-0.5, 0.5)), 2, solver="clarabel")
    assert abs(r.dual_bound - 1.0) < 1e-5
    notes = [n for n in r.diagnostics if "trivial bound" in n]
    assert len(notes) == 1 and "on X0 0.25" in notes[0]


def test_no_trivial_note_when_the_bound_is_far_below_or_X0_reaches_the_max():
    # x' = -x from |x0| <= 1/2: sup x(1)^2 = e^-2 / 4, far below 1
    r = bound(_problem(-x, (-0.5, 0.5)), 3, solver="clarabel")
    assert r.dual_bound < 0.1 and not [n for n in r.diagnostics if "trivial" in n]
    # x' = 0 from X0 = X: the bound 1 is reached at t = 0 already: no "trivial" note
    r = bound(_problem(0 * x, (-1, 1)), 2, solver="clarabel")
    assert abs(r.dual_bound - 1.0) < 1e-5 and not [n for n in r.diagnostics if "trivial" in n]


def test_degree_note_at_order_where_deg_v_is_deg_phi_only():
    # f cubic: deg v = min(2d, 2d + 1 - 3) = 2 at order 2 (= deg phi), 4 at order 3
    p = Problem(states=[State(x)], time=t, horizon=1.0, cells=[Cell([-x**3])],
                X=Box({x: (-1, 1)}), X0=Box({x: (-0.5, 0.5)}), terminal_cost=x**2, name="cubic")
    low, high = bound(p, 2, solver="clarabel"), bound(p, 3, solver="clarabel")
    assert [n for n in low.diagnostics if n.startswith("deg v = 2 <= deg phi = 2 at order 2")]
    assert "order 3 gives deg v = 4" in low.diagnostics[-1]
    assert high.diagnostics == []
    # the planted floor of the note: at order 2 gamma >= max over X0 of x^2 (X0 symmetric, cost
    # even, 0 an equilibrium), although the true sup x(1)^2 = 1/(4 + 2) is below it
    assert low.dual_bound >= 0.25 - 1e-7 and high.dual_bound < 0.25


def test_no_notes_with_a_running_cost():
    r = bound(_problem(x, (-0.5, 0.5), running=x**2), 2, solver="clarabel")
    assert r.diagnostics == []


def test_cli_prints_and_json_carries_the_notes(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text('name = "grow"\n[time]\nhorizon = 1.0\n[[states]]\nname = "x"\n'
                 '[X]\nbox = { x = [-1, 1] }\n[X0]\nbox = { x = [-0.5, 0.5] }\n'
                 '[cost]\nterminal = "x**2"\n[[cells]]\nname = "all"\ndynamics = ["x"]\n')
    assert main(["bound", str(f), "--order", "2", "--solver", "clarabel"]) == 0
    out = capsys.readouterr().out
    assert "note: gamma* = 1" in out and "the trivial bound" in out
    assert main(["bound", str(f), "--order", "2", "--solver", "clarabel", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["orders"][0]
    assert any("trivial bound" in n for n in row["diagnostics"])
