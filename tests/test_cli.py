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


# ------------------------------------------------ issue 17 item 5: options, defaults, output
@pytest.mark.parametrize("cmd", ["bound", "barrier", "lyapunov", "validate"])
def test_unknown_solver_is_a_usage_error_before_the_file_is_read(cmd):
    # the file does not exist: the solver name is refused first, so nothing was read or built
    r = run(cmd, "no/such/file.toml", "--solver", "mosek")
    assert r.returncode == 2
    assert "unknown solver 'mosek'" in r.stderr and "no/such/file.toml" not in r.stderr


def test_unknown_setting_is_a_usage_error_before_the_file_is_read():
    r = run("bound", "no/such/file.toml", "--solver", "clarabel", "--setting", "bogus=1")
    assert r.returncode == 2 and "unknown setting(s) ['bogus']" in r.stderr


def test_every_option_of_every_command_has_help():
    from sosvv.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [f"{name} {'/'.join(a.option_strings) or a.dest}"
               for name, p in sub.choices.items() for a in p._actions
               if a.help is None or not str(a.help).strip()]
    assert not missing, missing


@pytest.mark.parametrize("cmd", ["barrier", "lyapunov"])
def test_barrier_and_lyapunov_json(cmd):
    r = run(cmd, str(EX / "piecewise2.toml"), "--order", "1", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # stdout is the JSON document only
    (row,) = doc["orders"]
    assert doc["found"] is True and row["found"] is True and row["order"] == 1
    assert isinstance(row["margin"], float) and row["status"] == "optimal"
    if cmd == "lyapunov":
        assert row["level"] > 0


def test_barrier_json_reports_error_rows(tmp_path):
    r = run("barrier", str(EX / "cubic1d.toml"), "--order", "1", "--json", "--quiet")
    assert r.returncode == 1
    (row,) = json.loads(r.stdout)["orders"]
    assert "too low" in row["error"]


def test_barrier_and_lyapunov_default_orders_suit_a_cubic_system():
    r = run("barrier", str(EX / "cubic1d.toml"), "--quiet")
    assert r.returncode == 0, r.stdout
    assert "orders 2..4 (default" in r.stdout and "error" not in r.stdout
    rows = [ln.split()[0] for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]
    assert rows == ["2"]  # found at the first order tried
    r = run("lyapunov", str(EX / "cubic1d.toml"), "--order", "2", "--quiet")
    # x' = -x^3 has no V with -dV/dt >= eps |x|^2: none found, and its level is '-', not None
    assert r.returncode == 1 and "None" not in r.stdout and "(none found" in r.stdout


def test_default_orders_follow_the_dynamics_degree(tmp_path):
    from sosvv.clitext import default_orders

    lin = tmp_path / "lin.toml"
    lin.write_text(GOOD.replace('"-x**3"', '"-x"'))
    quint = tmp_path / "quint.toml"
    quint.write_text(GOOD.replace('"-x**3"', '"-x**5"'))
    (p1, _), (p3, _), (p5, _) = (load_problem(f) for f in (lin, EX / "cubic1d.toml", quint))
    assert default_orders(p1, "barrier") == [1, 2, 3] == default_orders(p1, "lyapunov")
    assert default_orders(p3, "barrier") == [2, 3, 4] == default_orders(p3, "lyapunov")
    assert default_orders(p5, "barrier") == [3, 4, 5] == default_orders(p5, "lyapunov")


@pytest.mark.parametrize("threshold,verdict,says", [
    ("0.2", "REFUTED", "threshold 0.2 m^2: NOT MET: a simulated trajectory reaches 0.33"),
    ("0.5", "VALIDATED", "threshold 0.5 m^2: MET: proved cost <= 0.333333 m^2 <= 0.5"),
])
def test_validate_says_whether_the_threshold_is_met(threshold, verdict, says):
    import re

    r = run("validate", str(EX / "cubic1d.toml"), "--order", "2..3", "--threshold", threshold,
            "--quiet")
    assert r.returncode == (0 if verdict == "VALIDATED" else 1), r.stdout
    assert r.stdout.startswith(f"cubic1d: {verdict} - ")
    assert says in r.stdout, r.stdout
    assert not re.search(r"\d\.\d{7,}", r.stdout), r.stdout  # six digits, no full floats


def test_a_threshold_above_the_proved_bound_is_not_shown(tmp_path):
    # order 2 proves only J <= 1 while every simulated cost is below 0.5
    r = run("validate", str(EX / "cubic1d.toml"), "--order", "2", "--threshold", "0.5",
            "--quiet")
    assert r.returncode == 1
    assert "threshold 0.5 m^2: NOT SHOWN: the proved bound 1 m^2 is above it" in r.stdout


def test_bounds_carry_the_cost_unit(tmp_path):
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "3", "--worst", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "bounds in m^2" in r.stdout.splitlines()[0]
    assert "simulated cost 0.333333 m^2; bound 0.333333 m^2" in r.stdout
    doc = json.loads(run("bound", str(EX / "cubic1d.toml"), "--order", "2", "--json",
                         "--quiet").stdout)
    assert doc["cost_unit"] == "m^2"
    f = tmp_path / "nounit.toml"
    f.write_text(GOOD)
    r = run("bound", str(f), "--order", "3", "--quiet")
    assert "bounds in (cost units)" in r.stdout
    f.write_text(GOOD.replace('[cost]', '[cost]\nunit = 3'))
    r = run("bound", str(f), "--order", "3")
    assert r.returncode == 2 and "field 'cost.unit'" in r.stderr


def test_bound_table_fits_in_100_columns(tmp_path):
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "2..3", "--worst", "--quiet")
    assert r.returncode == 0 and max(len(ln) for ln in r.stdout.splitlines()) <= 100, r.stdout
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "3", "--quiet", "--certificate-dir",
            str(tmp_path), "--verify")
    (row,) = [ln for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]
    tail = "  cubic1d-d3.json [proved <= 0.333333]"  # the file's name; its folder once, above
    assert row.endswith(tail) and len(row) - len(tail) <= 75
    assert f"certificates: {tmp_path}" in r.stdout
    wide = run("bound", str(EX / "cubic1d.toml"), "--order", "3", "--quiet", "--verbose")
    assert "cert/g*-1" in wide.stdout and "build s" in wide.stdout and "cpu s" in wide.stdout
    assert "cert/g*-1" not in r.stdout


def test_heartbeat_reports_elapsed_time_and_clarabel_iterations(tmp_path):
    import io
    import os
    import tempfile

    from sosvv import progress

    out = io.StringIO()
    hb = progress.Heartbeat("order 4", enabled=False, stream=out)
    with hb:
        saved = os.dup(1)  # what a captured Clarabel log looks like: fd 1 is a file
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 1)
            try:
                os.write(1, b"iter    pcost        dcost\n"
                            b"  0  +4.9775e-01  +4.9775e-01  0.00e+00\n"
                            b" 17  +1.9098e+00  +2.0068e+00  5.08e-02\n")
                assert hb.beat()
            finally:
                os.dup2(saved, 1)
                os.close(saved)
        assert hb.beat()  # fd 1 is the original stdout again: elapsed time only
        import contextlib

        with contextlib.redirect_stdout(io.StringIO()) as log:  # Clarabel's other capture
            print("  3  +1.0000e+00  +1.0000e+00  0.00e+00")
            assert hb.beat()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("  .. order 4: ") and lines[0].endswith(
        "s elapsed, clarabel iteration 17")
    assert lines[1].endswith("s elapsed")
    assert lines[2].endswith("s elapsed, clarabel iteration 3") and log.getvalue()
    assert hb.beats == 3 and hb._thread is None  # disabled: no thread was started


def test_progress_is_on_for_terminals_or_on_request_and_off_when_quiet(monkeypatch):
    import argparse
    import io

    from sosvv.progress import wanted

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert wanted(argparse.Namespace(quiet=False, progress=True))
    assert not wanted(argparse.Namespace(quiet=True, progress=True))
    assert not wanted(argparse.Namespace(quiet=False, progress=False))  # not a terminal
    monkeypatch.setattr(sys, "stderr", Tty())
    assert wanted(argparse.Namespace(quiet=False, progress=False))
    assert not wanted(argparse.Namespace(quiet=True, progress=False))
    monkeypatch.undo()
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "2", "--progress")
    assert r.returncode == 0  # a solve this short ends before the first beat


def test_every_subcommand_has_json_and_quiet():
    """--json and --quiet on every subcommand (issue 17): regenerate, verify and f16-refit too."""
    from sosvv.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [(name, flag) for name, p in sub.choices.items() for flag in ("--json", "--quiet")
               if flag not in {s for a in p._actions for s in a.option_strings}]
    assert not missing, missing


def test_verify_quiet_prints_only_what_is_not_proved(tmp_path):
    good = ROOT / "certificates" / "valid" / "cubic1d-d3.json"
    r = run("verify", str(good), "--quiet")
    assert r.returncode == 0 and r.stdout.strip() == "summary: 1 proved", r.stdout
    bad = tmp_path / "bad.json"
    doc = json.loads(good.read_text())
    doc["problem"]["claim"]["bound"] = "0.1"  # below the truth 1/3: must be rejected
    bad.write_text(json.dumps(doc))
    r = run("verify", str(good), str(bad), "--quiet")
    assert r.returncode != 0
    assert "bad.json" in r.stdout and "cubic1d-d3.json" not in r.stdout, r.stdout


def test_regenerate_check_json_and_refit_json():
    r = run("regenerate", "--check", "--only", "cubic1d-d3", "--json", "--executor", "inline")
    doc = json.loads(r.stdout)
    assert r.returncode == doc["exit_code"] == 0, r.stderr
    (rec,) = doc["solved"]
    assert rec["key"] == "valid/cubic1d-d3.json" and rec["proved"] is True
    r = run("f16-refit", "--only", "f16-case1-lqr", "--json")
    doc = json.loads(r.stdout)
    assert r.returncode == doc["exit_code"] == 0 and doc["largest"] <= 1e-9, r.stdout
    r = run("f16-refit", "--only", "f16-case1-lqr", "--quiet")
    assert r.returncode == 0 and r.stdout == ""


def test_margin_takes_a_list_like_the_manifest():
    from sosvv.cli import parse_margins

    assert parse_margins("0.3") == [0.3] and parse_margins("0.1, 0.3,1") == [0.1, 0.3, 1.0]
    r = run("bound", str(EX / "cubic1d.toml"), "--order", "2", "--margin", "1e-3,1e-2",
            "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["orders"][0]["checker"] == "proved"
    for bad, said in (("0.1,x", "bad back-off list"), ("-1", "finite number >= 0"),
                      ("inf", "finite number >= 0")):
        r = run("bound", str(EX / "cubic1d.toml"), "--margin", bad)
        assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr
