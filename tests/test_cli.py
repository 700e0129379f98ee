"""CLI and problem files: bounds per order, written+verified certificates, clear errors."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sosvv.cli import main, parse_orders
from sosvv.errors import ProblemFileError
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"

GOOD = """
name = "p"
[time]
horizon = 1.0
[[states]]
name = "x"
[X]
box = { x = [-1.5, 1.5] }
[X0]
box = { x = [-1, 1] }
[cost]
terminal = "x**2"
[[cells]]
dynamics = ["-x**3"]
"""


def run_subprocess(*args):
    return subprocess.run([sys.executable, "-m", "sosvv.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def run(*args):
    """``sosvv ARGS`` in this process (the entry point's own main(), output captured): the
    same code path as the console script without a Python start-up per call."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess(["sosvv", *args], code, out.getvalue(), err.getvalue())


def test_bound_prints_bounds_per_order_and_proves_certificates(tmp_path):
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "2..3", "--certificate-dir",
            str(tmp_path), "--verify", "--quiet")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]
    assert [int(ln.split()[0]) for ln in lines] == [2, 3]
    assert "0.333333" in lines[1] and "proved" in lines[1]
    assert (tmp_path / "cubic1d-d3.json").exists()


def test_bound_json_output():
    r = run("bound", str(EX / "piecewise2.toml"), "--order", "2", "--json", "--quiet", "--no-margin")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    (row,) = doc["orders"]
    assert row["order"] == 2 and abs(row["dual_bound"] - row["primal_bound"]) < 1e-6


def test_every_command_has_help():
    r = run_subprocess("--help")  # the module entry point itself, in a fresh interpreter
    assert r.returncode == 0 and "usage" in r.stdout.lower()
    for cmd in (["bound"], ["verify"], ["regenerate"], ["f16-refit"]):
        r = run(*cmd, "--help")
        assert r.returncode == 0 and "usage" in r.stdout.lower()


@pytest.mark.parametrize("mutation,field", [
    (lambda s: s.replace('terminal = "x**2"', 'terminal = "sin(x)"'), "cost.terminal"),
    (lambda s: s.replace('terminal = "x**2"', 'terminal = "__import__(1)"'), "cost.terminal"),
    (lambda s: s.replace('dynamics = ["-x**3"]', 'dynamics = ["-x**3", "x"]'), "cells[0].dynamics"),
    (lambda s: s.replace('box = { x = [-1.5, 1.5] }', 'box = { y = [-1.5, 1.5] }'), "X.box.y"),
    (lambda s: s.replace('horizon = 1.0', 'horizon = "soon"'), "time.horizon"),
    (lambda s: s.replace('[cost]', '[cost]\nbogus = 1'), "cost"),
    (lambda s: s.replace('box = { x = [-1, 1] }', 'box = { x = [1, -1] }'), "X0.box.x"),
    (lambda s: s + "\n[[[", "not valid TOML"),
])
def test_malformed_problem_file_names_the_field(tmp_path, mutation, field):
    f = tmp_path / "bad.toml"
    f.write_text(mutation(GOOD))
    with pytest.raises(ProblemFileError) as exc:
        load_problem(f)
    assert field in str(exc.value) and str(f) in str(exc.value)
    r = run("bound", str(f), "--order", "2")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and field in r.stderr


def test_model_errors_in_files_are_reported_not_raised(tmp_path):
    f = tmp_path / "unbounded.toml"
    f.write_text(GOOD.replace('box = { x = [-1.5, 1.5] }', 'constraints = ["x + 1"]'))
    r = run("bound", str(f))
    assert r.returncode == 2 and "not bounded" in r.stderr and "Traceback" not in r.stderr


def test_missing_file_and_bad_orders():
    assert main(["bound", "no/such/file.toml"]) == 2
    with pytest.raises(Exception):
        parse_orders("0..2")
    assert parse_orders("1..3,5") == [1, 2, 3, 5]


def test_order_too_low_is_an_error_row_not_a_crash(tmp_path):
    f = tmp_path / "quintic.toml"
    f.write_text(GOOD.replace('"-x**3"', '"-x**5"'))
    r = run("bound", str(f), "--order", "1", "--quiet", "--no-margin")
    assert r.returncode == 1 and "too low" in r.stdout


def test_bundled_examples_load():
    for f in EX.glob("*.toml"):
        p, relax = load_problem(f)
        assert p.normalized.nstates >= 1


def test_regenerate_pins_are_read_modify_write(tmp_path):
    """Two regenerate runs at once must not undo each other's pins: each pin is
    written into the lock file as it is on disk now, not as it was at the start."""
    import json

    from sosvv.regenerate import _read_lock, _write_pin

    manifest = tmp_path / "sources.toml"
    (tmp_path / "lock.json").write_text(json.dumps({"certificates": {"a.json": "old"}}))
    stale_view = _read_lock(manifest)  # what a long run read when it started
    _write_pin(manifest, "b.json", "from another run")
    _write_pin(manifest, "a.json", "new")  # the long run finishes afterwards
    assert stale_view == {"a.json": "old"}
    assert _read_lock(manifest) == {"a.json": "new", "b.json": "from another run"}
    assert not list(tmp_path.glob("*.tmp"))


def test_bound_reports_a_proved_empty_set(tmp_path):
    # x' = 1 for T = 3 from |x0| <= 1 in X = [-1.5, 1.5]: every trajectory leaves X
    f = tmp_path / "drift.toml"
    f.write_text(GOOD.replace('["-x**3"]', '["1"]').replace("horizon = 1.0", "horizon = 3.0"))
    r = run("bound", str(f), "--order", "2", "--certificate-dir", str(tmp_path), "--verify",
            "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    (row,) = json.loads(r.stdout)["orders"]
    assert row["status"] == "dual_infeasible" and row["checker"] == "proved"
    assert row["certified_bound"] < -2.25  # below the checker's floor of x^2 on the box
    assert "no trajectory from X0 stays in X" in row["conclusions"][0]
    text = run("verify", str(tmp_path / "p-d2.json"))
    assert text.returncode == 0 and "=> no trajectory from X0 stays in X" in text.stdout


# ------------------------------------------------ issue 17 item 5: errors that help
def test_descending_order_range_says_it_is_empty():
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "3..1")
    assert r.returncode == 2
    assert "empty order range '3..1'" in r.stderr and "1..3" in r.stderr
    with pytest.raises(Exception, match="empty order range"):
        parse_orders("5..2")


@pytest.mark.parametrize("row,expect", [
    ("-sinn(x)", "unknown name 'sinn' in '-sinn(x)': did you mean 'sin'?"),
    ("-x**3 + foo(x)", "unknown name 'foo' in '-x**3 + foo(x)': not a supported function"),
    ("-xx**3", "unknown name 'xx' in '-xx**3': did you mean 'x'?"),
])
def test_unknown_names_get_a_hint(tmp_path, row, expect):
    f = tmp_path / "typo.toml"
    f.write_text(GOOD.replace('"-x**3"', f'"{row}"'))
    r = run("bound", str(f), "--order", "2", "--quiet")
    assert r.returncode == 2 and "field 'cells[0].dynamics[0]'" in r.stderr
    assert expect in r.stderr, r.stderr


def test_a_function_in_a_cost_is_said_to_belong_to_dynamics(tmp_path):
    f = tmp_path / "cost.toml"
    f.write_text(GOOD.replace('terminal = "x**2"', 'terminal = "sinn(x)"'))
    r = run("bound", str(f), "--order", "2")
    assert r.returncode == 2 and "'sin' is a function, allowed in cells' dynamics only" in r.stderr


def test_division_by_zero_quotes_the_row_as_written(tmp_path):
    # 1/x2 with x2 = 0 inside X: the message names the field, quotes the user's text and
    # says where (in user units) -- not the normalised expression 4/(9*z2) or a box of 1e-301
    f = tmp_path / "div.toml"
    f.write_text(GOOD.replace('name = "x"', 'name = "x2"').replace("{ x =", "{ x2 =")
                 .replace('"x**2"', '"x2**2"').replace('["-x**3"]', '["-x2**3 + 1/x2"]'))
    r = run("bound", str(f), "--order", "2", "--quiet")
    assert r.returncode == 2, r.stderr
    assert "field 'cells[0].dynamics[0]': '-x2**3 + 1/x2'" in r.stderr
    assert "not finite near x2 = 0" in r.stderr
    assert "z1" not in r.stderr and "e-30" not in r.stderr and "Traceback" not in r.stderr
