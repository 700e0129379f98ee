"""sosvv.plots and --plot DIR: figures written, not blank, contours where they belong."""

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest
import sympy as sp

from sosvv import plots
from sosvv.bound import bound
from sosvv.cli import main
from sosvv.errors import SosvvError
from sosvv.model import Box, Cell, Problem
from sosvv.problemfile import load_problem
from sosvv.safety import barrier, lyapunov

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
W, H = int(plots.FIGSIZE[0] * plots.DPI), int(plots.FIGSIZE[1] * plots.DPI)


def assert_png(path):
    """A non-empty PNG of the expected size with a drawing on it (not one colour)."""
    import matplotlib.image as mpimg

    path = Path(path)
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)
    assert img.shape[:2] == (H, W)
    gray = img[..., :3].mean(axis=2)
    assert gray.var() > 1e-3  # a blank (one-colour) figure has variance 0
    assert (gray < 0.5).mean() > 0.002  # some dark ink: axes, labels, curves


@pytest.fixture(scope="module")
def prajna():
    problem, defaults = load_problem(EX / "prajna.toml")
    b = barrier(problem, 2, unsafe=True, horizon="infinite")
    assert b.found
    return problem, b


def test_import_needs_no_matplotlib():
    code = ("import sys, sosvv, sosvv.plots, sosvv.cli, sosvv.bound, sosvv.safety; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported eagerly'")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_missing_matplotlib_is_a_typed_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    problem, _ = load_problem(EX / "cubic1d.toml")
    with pytest.raises(plots.PlotDependencyError, match="pip install matplotlib"):
        plots.plot_trajectories(problem, samples=2)
    assert issubclass(plots.PlotDependencyError, SosvvError)

    def no_solve(*a, **k):
        raise AssertionError("solved although --plot cannot work")

    monkeypatch.setattr("sosvv.bound.bound", no_solve)
    rc = main(["bound", str(EX / "cubic1d.toml"), "--order", "1", "--plot", str(tmp_path / "p")])
    assert rc == 2
    assert "pip install matplotlib" in capsys.readouterr().err


def test_barrier_zero_set_separates_X0_from_XU(prajna, tmp_path):
    problem, b = prajna
    out = plots.plot_barrier(problem, b, verdict="proved", path=tmp_path / "bar.png")
    assert_png(out.path)
    title = out.figure.axes[0].get_title()
    assert "proved (checker)" in title and "simulated" in title
    curve = np.vstack(out.curves["B=0"])
    assert len(curve) > 50
    # the drawn zero set meets neither disc: X0 = D((1.5, 0), 0.5), XU = D((-1, -1), 0.4)
    assert np.min(np.hypot(curve[:, 0] - 1.5, curve[:, 1])) > 0.5
    assert np.min(np.hypot(curve[:, 0] + 1, curve[:, 1] + 1)) > 0.4
    # and it is where B changes sign: B(0, .) < 0 on X0, > 0 on XU (normalised units: x / 3)
    prob = problem.normalized
    ang = np.linspace(0, 2 * np.pi, 50)
    for (cx, cy, r), sign in (((1.5, 0, 0.5), -1), ((-1, -1, 0.4), 1)):
        for rr in (0, r / 2, r):
            pts = np.column_stack([cx + rr * np.cos(ang), cy + rr * np.sin(ang)])
            z = (pts - [float(o) for o in prob.offsets]) / [float(s) for s in prob.scales]
            vals = b.polynomial(np.column_stack([np.zeros(len(z)), z]))
            assert np.all(sign * vals > 0)
    B = b.polynomial
    z = (curve - [float(o) for o in prob.offsets]) / [float(s) for s in prob.scales]
    vals = B(np.column_stack([np.zeros(len(z)), z]))
    scale = np.max(np.abs(B.coefs))
    assert np.max(np.abs(vals)) < 1e-2 * scale


def test_barrier_from_a_committed_certificate_file(tmp_path):
    problem, _ = load_problem(EX / "prajna.toml")
    path = ROOT / "certificates" / "valid" / "prajna-barrier-d2.json"
    b = plots.barrier_from_certificate(path, 2)
    assert b.info["unsafe"]  # the file's XU
    out = plots.plot_barrier(problem, b, verdict="proved", trajectories=0,
                             path=tmp_path / "b.png")
    assert_png(out.path)
    curve = np.vstack(out.curves["B=0"])
    assert np.min(np.hypot(curve[:, 0] - 1.5, curve[:, 1])) > 0.5
    assert np.min(np.hypot(curve[:, 0] + 1, curve[:, 1] + 1)) > 0.4
    assert np.vstack(out.curves["XU"])[:, 0].max() == pytest.approx(-0.6, abs=0.05)
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(SosvvError, match="not a readable barrier certificate"):
        plots.barrier_from_certificate(bad)


def test_unchecked_barrier_says_so_and_no_barrier_is_an_error(prajna, tmp_path):
    problem, b = prajna
    out = plots.plot_barrier(problem, b, trajectories=0)
    assert "not checked" in out.figure.axes[0].get_title() and out.path is None
    import dataclasses

    none = dataclasses.replace(b, margin=-1.0)
    with pytest.raises(SosvvError, match="no barrier"):
        plots.plot_barrier(problem, none)


def test_bounds_and_value_function_vdp2(tmp_path):
    from sosvv.worst import worst_initial_state

    problem, _ = load_problem(EX / "vdp2.toml")
    rs = [bound(problem, d) for d in (1, 2)]
    w = worst_initial_state(problem, rs[-1], bound=rs[-1].certified_bound)
    out = plots.plot_bounds(rs, monte_carlo=w.cost, path=tmp_path / "b.png")
    assert_png(out.path)
    cert = out.curves["certified"][0]
    assert cert[:, 0].tolist() == [1, 2]
    assert np.allclose(cert[:, 1], [r.certified_bound for r in rs])
    assert np.allclose(out.curves["dual"][0][:, 1], [r.dual_bound for r in rs])
    assert "proved <= " in out.figure.axes[0].get_title()

    out = plots.plot_value_function(problem, rs[-1], worst=w, path=tmp_path / "v.png")
    assert_png(out.path)
    # the level curves are level curves of v(0, .) (in user units: x = 1.5 z)
    v = rs[-1].margin.solution.value_function
    levels = set()
    for seg in out.curves["v"]:
        vals = v(np.column_stack([np.zeros(len(seg)), seg / 1.5]))
        assert np.ptp(vals) < 1e-2 * (1 + abs(vals.mean()))
        levels.add(round(float(vals.mean()), 2))
    assert len(levels) >= 5
    # X0's boundary: the box [0.4, 0.6] x [-0.1, 0.1] (to the grid's resolution)
    x0 = np.vstack(out.curves["X0"])
    assert np.all((x0[:, 0] > 0.38) & (x0[:, 0] < 0.62) & (np.abs(x0[:, 1]) < 0.12))
    assert x0[:, 0].max() > 0.58 and x0[:, 0].min() < 0.42
    # the worst trajectory starts at the worst initial state
    first = out.curves["trajectories"][0]
    assert np.allclose(first[0], w.x0, atol=1e-9)
    assert "simulated" in out.figure.axes[0].get_title()


def test_lyapunov_sublevel_set_touches_X_from_inside(tmp_path):
    x, y, t = sp.symbols("x y t")
    prob = Problem(states=[x, y], time=t, horizon=1.0, cells=[Cell([-x, -y])],
                   X=Box({x: (-2, 2), y: (-2, 2)}), X0=Box({x: (-1, 1), y: (-1, 1)}),
                   terminal_cost=x**2, name="decay2")
    L = lyapunov(prob, 1)
    assert L.found and L.level is not None
    out = plots.plot_lyapunov(prob, L, path=tmp_path / "ly.png")
    assert_png(out.path)
    curve = np.vstack(out.curves["V=c"])
    # {V <= c} is the largest sublevel set inside X = [-2, 2]^2: the curve stays in X
    # and (c maximised) comes to within the grid's resolution of X's boundary
    assert np.max(np.abs(curve)) <= 2.0 + 1e-9
    assert np.max(np.abs(curve)) > 1.9
    assert np.max(np.hypot(curve[:, 0], curve[:, 1])) > 1.9


def test_trajectories_slice_for_three_states(tmp_path):
    a, b, c, t = sp.symbols("a b c t")
    prob = Problem(states=[a, b, c], time=t, horizon=1.0, cells=[Cell([-a, -b, -c])],
                   X=Box({a: (-3, 3), b: (-3, 3), c: (-3, 3)}),
                   X0=Box({a: (-1, 1), b: (0.5, 0.7), c: (-2, 2)}),
                   terminal_cost=a**2, name="three")
    out = plots.plot_trajectories(prob, samples=5, path=tmp_path / "t.png")
    assert_png(out.path)
    assert out.slice["axes"] == ["a", "c"]
    assert out.slice["fixed"] == {"b": pytest.approx(0.6)}
    ax = out.figure.axes[0]
    assert "slice: b = 0.6" in ax.get_title() and "simulated" in ax.get_title()
    assert ax.get_xlabel() == "a" and ax.get_ylabel() == "c"
    # x(t) = x0 exp(-t): each projected trajectory shrinks towards 0 by e
    for tr in out.curves["trajectories"]:
        assert np.allclose(tr[-1], tr[0] * np.exp(-1), atol=1e-5)


def test_trajectories_that_leave_X_are_counted():
    x, t = sp.symbols("x t")
    growth = Problem(states=[x], time=t, horizon=1.0, cells=[Cell([x])],
                     X=Box({x: (-1.5, 1.5)}), X0=Box({x: (-1, 1)}),
                     terminal_cost=x**2, name="growth")
    out = plots.plot_trajectories(growth, starts=[[1.0], [0.1]])
    assert "2 simulated trajectories, 1 leave X" in out.figure.axes[0].get_title()
    left, stay = out.curves["trajectories"]
    assert left[-1, 1] == pytest.approx(1.5, abs=1e-6)  # stopped where it leaves X
    assert stay[-1, 1] == pytest.approx(0.1 * np.e, rel=1e-6)


def _run(argv, capsys):
    rc = main(argv)
    return rc, capsys.readouterr().out


@pytest.mark.parametrize("argv, names", [
    (["bound", "cubic1d.toml", "--order", "1..2"], ["cubic1d-bounds.png", "cubic1d-value-d2.png"]),
    (["barrier", "prajna.toml", "--unsafe", "--horizon", "infinite", "--order", "2"],
     ["prajna-barrier-d2.png"]),
    (["lyapunov", "piecewise2.toml", "--order", "1"], ["piecewise2-lyapunov-d1.png"]),
    (["validate", "cubic1d.toml", "--order", "2", "--samples", "20", "--quiet"],
     ["cubic1d-trajectories.png", "cubic1d-barrier-d2.png"]),
])
def test_cli_plot_writes_files_and_keeps_exit_code(argv, names, tmp_path, capsys):
    argv = [argv[0], str(EX / argv[1])] + argv[2:]
    rc0, out0 = _run(argv, capsys)
    d = tmp_path / "figs"
    rc, out = _run(argv + ["--plot", str(d)], capsys)
    assert rc == rc0
    for n in names:
        assert_png(d / n)
        assert f"plot: {d / n}" in out
    assert sorted(p.name for p in d.iterdir()) == sorted(names)


def test_cli_bad_plot_dir_is_a_usage_error_before_any_solve(tmp_path, monkeypatch, capsys):
    def no_solve(*a, **k):
        raise AssertionError("solved before checking --plot")

    monkeypatch.setattr("sosvv.bound.bound", no_solve)
    monkeypatch.setattr("sosvv.safety.barrier", no_solve)
    monkeypatch.setattr("sosvv.safety.lyapunov", no_solve)
    monkeypatch.setattr("sosvv.verdict.validate", no_solve)
    f = tmp_path / "file"
    f.write_text("x")
    for cmd in ("bound", "barrier", "lyapunov", "validate"):
        rc = main([cmd, str(EX / "cubic1d.toml"), "--plot", str(f)])
        assert rc == 2
        err = capsys.readouterr().err
        assert "--plot" in err and "not a directory" in err and "Traceback" not in err


def test_cli_plot_with_json_keeps_stdout_json(tmp_path, capsys):
    import json

    rc = main(["bound", str(EX / "cubic1d.toml"), "--order", "1", "--json", "--quiet",
               "--plot", str(tmp_path)])
    cap = capsys.readouterr()
    assert rc == 0
    json.loads(cap.out)
    assert "cubic1d-bounds.png" in cap.err
    assert_png(tmp_path / "cubic1d-bounds.png")


def test_cli_reproduce_plot_per_case_and_controller(tmp_path, monkeypatch, capsys):
    from sosvv.f16.reproduce import ReproRow

    def row(order, dual, cert, mc):
        return ReproRow(case=1, controller="lqr", order=order, dual_bound=dual,
                        moment_bound=dual, status="optimal", cpu_seconds=1.0, peak_rss_mb=100.0,
                        certificate=None, category="proved" if cert else None,
                        certified_bound=cert, mc_poly_max=mc, mc_poly_in_box=mc,
                        mc_poly_left_box=0, mc_full_max=mc, mc_full_left_box=0,
                        mc_trajectories=121, paper_bound=dual * 1.1, paper_cpu_seconds=1.0,
                        paper_mc_max=mc, fit_error_alpha=0.0, fit_error_q=0.0)

    rows = [row(1, 0.5, 0.51, 0.1), row(2, 0.3, None, 0.1)]
    monkeypatch.setattr("sosvv.f16.reproduce.reproduce", lambda *a, **k: rows)
    argv = ["reproduce", "--case", "1", "--controller", "lqr", "--order", "1..2"]
    rc0 = main(argv)
    capsys.readouterr()
    rc = main(argv + ["--plot", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == rc0
    p = tmp_path / "f16-case1-lqr-bounds.png"
    assert_png(p)
    assert f"plot: {p}" in out
    fig = plots.plot_bounds(rows, monte_carlo=0.1,
                            references={"paper": [(r.order, r.paper_bound) for r in rows]})
    assert np.allclose(fig.curves["certified"][0], [[1, 0.51]])  # order 2: not proved, not drawn
    assert np.allclose(fig.curves["paper"][0][:, 1], [0.55, 0.33])
