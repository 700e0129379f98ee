"""Hostile input (issue 11, items 4 and 5): every limit is a typed error (exit 2)
naming the field and the limit, refused before the work it bounds; no input
reaches an internal error; names never become paths.

Subprocess timeouts below are hang guards (300 s, tests/test_no_timing.py), not speed
assertions.
"""

from __future__ import annotations

import dataclasses
import json
import os
import stat
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import sympy as sp

from sosvv import format as fmt
from sosvv.checker import limits as checker_limits
from sosvv.checker import load_bytes, verify_bytes, verify_file
from sosvv.errors import ProblemFileError
from sosvv.problemfile import ProblemLimits, load_problem

ROOT = Path(__file__).resolve().parents[1]
GOOD = (ROOT / "examples" / "cubic1d.toml").read_text(encoding="utf-8")
VALID = ROOT / "certificates" / "valid"


def run(*args, env=None):
    e = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "sosvv.cli", *args], capture_output=True,
                          text=True, timeout=300, env=e, cwd=ROOT)


def _sub(old, new, text=GOOD):
    assert old in text, old
    return text.replace(old, new)


T = 'terminal = "x**2"'
DYN = 'dynamics = ["-x**3"]'

# (mutated file, field named in the message, limit named in the message or None)
HOSTILE = {
    "huge-power": (_sub(T, 'terminal = "x**100000000"'), "cost.terminal", "max_degree"),
    "power-tower": (_sub(T, 'terminal = "x**2**2**2**2**2"'), "cost.terminal", "max_degree"),
    "constant-tower": (_sub(T, 'terminal = "2**2**2**2**2**2**2*x"'), "cost.terminal",
                       "max_degree"),
    "binomial-power": (_sub(T, 'terminal = "binomial(x, 40)**1000"'), "cost.terminal", None),
    "expanded-degree": (_sub(T, 'terminal = "(x + 1)**20 * (x - 1)**20"'), "cost.terminal",
                        "max_degree"),
    "tiny-float": (_sub(T, 'terminal = "1e-99999999*x**2"'), "cost.terminal",
                   "max_literal_exponent"),
    "huge-float-dynamics": (_sub(DYN, 'dynamics = ["-x**3 + 1e99999999"]'),
                            "cells[0].dynamics[0]", "max_literal_exponent"),
    "huge-float-region": (_sub(DYN, DYN + '\nregion = ["1e-99999999 - x"]'),
                          "cells[0].region[0]", "max_literal_exponent"),
    "huge-float-X": (_sub("box = { x = [-1.5, 1.5] }",
                          'box = { x = [-1.5, 1.5] }\nconstraints = ["2.25e99999999 - x**2"]'),
                     "X.constraints[0]", "max_literal_exponent"),
    "huge-float-X0": (_sub("box = { x = [-1, 1] }", 'constraints = ["1e-99999999 - x**2"]'),
                      "X0.constraints[0]", "max_literal_exponent"),
    "huge-float-XT": (_sub("[cost]", '[XT]\nconstraints = ["1e99999999 - x**2"]\n\n[cost]'),
                      "XT.constraints[0]", "max_literal_exponent"),
    "huge-float-running": (_sub(T, T + '\nrunning = "1e-99999999"'), "cost.running",
                           "max_literal_exponent"),
    "1e5-terms": (_sub(T, 'terminal = "' + " + ".join(f"x**{k % 3}" for k in range(100_000)) + '"'),
                  "cost.terminal", "max_expression_chars"),
    "long-integer": (_sub(T, 'terminal = "' + "9" * 5000 + '*x"'), "cost.terminal",
                     "max_literal_digits"),
    "deep-parentheses": (_sub(T, 'terminal = "' + "(" * 5000 + "x" + ")" * 5000 + '"'),
                         "cost.terminal", "max_nesting"),
    "many-signs": (_sub(T, 'terminal = "' + "-" * 5000 + 'x"'), "cost.terminal", "max_nesting"),
    "huge-horizon": (_sub("horizon = 1.0", "horizon = 1e308"), "time.horizon", "max_magnitude"),
    "tiny-horizon": (_sub("horizon = 1.0", "horizon = 1e-300"), "time.horizon", "min_horizon"),
    "huge-box": (_sub("box = { x = [-1.5, 1.5] }", "box = { x = [-1.5, 1.7e308] }"),
                 "X.box.x[1]", "max_magnitude"),
    "huge-number-cost": (_sub(T, "terminal = 1e308"), "cost.terminal", "max_magnitude"),
    "string-setting": (_sub('solver = "clarabel"',
                            'solver = "clarabel"\nsettings = { max_iter = "abc" }'),
                       "relaxation.settings.max_iter", None),
    "string-orders": (_sub("orders = [2, 3, 4, 5]", 'orders = ["two"]'), "relaxation.orders", None),
    "nan-margin": (_sub('solver = "clarabel"', 'solver = "clarabel"\nmargin = nan'),
                   "relaxation.margin", None),
    "huge-margin": (_sub('solver = "clarabel"', 'solver = "clarabel"\nmargin = 1e300'),
                    "relaxation.margin", None),  # made Clarabel panic (a BaseException)
    "negative-setting": (_sub('solver = "clarabel"',
                              'solver = "clarabel"\nsettings = { max_iter = -5 }'),
                         "relaxation.settings.max_iter", None),
    "non-constant-exponent": (_sub(T, 'terminal = "2**x"'), "cost.terminal", None),
    "rational-function": (_sub(T, 'terminal = "1/x"'), "cost.terminal", None),
    "bad-time-symbol": (_sub("[time]", '[time]\nsymbol = "t t"'), "time.symbol", None),
    "folded-names": (_sub('[[states]]\nname = "x"', '[[states]]\nname = "xx"\n\n[[states]]\n'
                          'name = "x\uff58"'), "states[1].name", None),
    "too-many-states": (_sub('[[states]]\nname = "x"\nunit = "m"',
                             "\n".join(f'[[states]]\nname = "s{i}"' for i in range(40))
                             + '\n[[states]]\nname = "x"'), "states", "max_states"),
}


_DRIVER = """
import contextlib, io, json, sys
from sosvv.cli import main
out = {}
for f in sys.argv[1:]:
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = main(["bound", f, "--order", "2", "--no-margin", "--quiet"])
    out[f] = [rc, o.getvalue(), e.getvalue()]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def hostile_cli(tmp_path_factory):
    """Every hostile file through ``sosvv bound`` (the real CLI entry point,
    one interpreter for all of them): {case: (exit code, stdout, stderr)}."""
    d = tmp_path_factory.mktemp("hostile")
    files = {}
    for case, (text, _, _) in HOSTILE.items():
        files[case] = d / f"{case}.toml"
        files[case].write_text(text, encoding="utf-8")
    e = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _DRIVER, *map(str, files.values())],
                       capture_output=True, text=True, timeout=300, env=e, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout)
    return {case: (files[case], *res[str(f)]) for case, f in files.items()}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_problem_file_is_a_typed_error(hostile_cli, case):
    text, field, limit = HOSTILE[case]
    f, rc, out, err = hostile_cli[case]
    with pytest.raises(ProblemFileError) as exc:
        load_problem(f)
    msg = str(exc.value)
    assert str(f) in msg and f"'{field}'" in msg, msg
    if limit:
        assert f"limit {limit} = " in msg and f"--limit {limit}=" in msg, msg
    assert rc == 2, (rc, err[-500:])
    assert field in err and "Traceback" not in err and "internal error" not in err
    assert "maximise" not in out  # refused before any work started


def test_full_width_state_name_is_folded_once(tmp_path):
    """A state named with a full-width letter used to end in NameError: the
    parser now folds every identifier (NFKC) before anything else sees it."""
    fw = "x\uff58"  # x + FULLWIDTH LATIN SMALL LETTER X -> "xx"
    text = (GOOD.replace('name = "x"', f'name = "{fw}"').replace('"-x**3"', f'"-{fw}**3"')
            .replace('"x**2"', f'"{fw}**2"').replace("{ x = [", f'{{ "{fw}" = ['))
    f = tmp_path / "fw.toml"
    f.write_text(text, encoding="utf-8")
    p, _ = load_problem(f)
    xx = sp.Symbol("xx")
    assert [s.symbol for s in p.states] == [xx]
    assert p.cells[0].dynamics == [-(xx**3)] and p.terminal_cost == xx**2
    r = run("bound", str(f), "--order", "2", "--no-margin", "--quiet")
    assert r.returncode == 0, r.stderr


def test_parser_builds_what_sympify_built():
    """The whitelisting parser builds the sympy expression itself; on the
    committed examples and typical forms it gives exactly what sympify gave
    (so every committed problem hash is unchanged)."""
    names = {n: sp.Symbol(n) for n in ("x", "x1", "x2", "t")}
    from sosvv.problemfile import _Ctx, _expr

    ctx = _Ctx("t.toml")
    for e in ["x**2", "-x**3", "0.25 - (x1 - 1.5)**2 - x2**2", "-x1 + x1**3/3 - x2",
              "-x1 + x2 - x1**2*x2", "2^3*x", "1/3*x", "-x**2", "2**-1", "1e-3*x", "3.",
              "(x+1)**3", "x - -x", "10**2*x", "x*(1-x)*t", "0.1234567890123456789*x", "2**0.5"]:
        new = _expr(ctx, "f", e, names)
        old = sp.sympify(e.replace("^", "**"), locals=names, rational=False)
        assert sp.srepr(new) == sp.srepr(old), e


def test_limits_can_be_raised(tmp_path):
    f = tmp_path / "deg.toml"
    f.write_text(_sub(T, 'terminal = "x**30"'), encoding="utf-8")
    with pytest.raises(ProblemFileError, match="max_degree"):
        load_problem(f)
    p, _ = load_problem(f, ProblemLimits(max_degree=30))
    assert p.terminal_cost == sp.Symbol("x") ** 30
    r = run("bound", str(f), "--order", "1", "--no-margin", "--quiet", "--limit", "max_degree=30")
    assert r.returncode == 1 and "too low for a terminal cost of degree 30" in r.stdout
    r = run("bound", str(f), "--limit", "no_such_limit=3")
    assert r.returncode == 2 and "unknown limit 'no_such_limit'" in r.stderr


def test_problem_file_size_limit_and_fifo(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(GOOD.replace('description = "', 'description = "' + "a" * (1 << 20)))
    r = run("bound", str(big), "--order", "2")
    assert r.returncode == 2 and "max_file_bytes" in r.stderr
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    r = run("bound", str(fifo), "--order", "2")  # used to block forever
    assert r.returncode == 2 and "not a regular file" in r.stderr


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/sosvv-abs-escaped", "a/../../b", "..",
                                  "evil\x1b[2Jname"])
def test_problem_name_never_becomes_a_path(tmp_path, name):
    f = tmp_path / "p.toml"
    f.write_text(_sub('name = "cubic1d"', f"name = {json.dumps(name)}"), encoding="utf-8")
    out = tmp_path / "a" / "b" / "certs"
    r = run("bound", str(f), "--order", "2", "--certificate-dir", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    written = [p for p in tmp_path.rglob("*.json")]
    assert len(written) == 1 and written[0].parent == out, written
    assert "/" not in written[0].name and not written[0].name.startswith(".")
    assert not Path("/tmp/sosvv-abs-escaped-d2.json").exists()


def test_certificate_dir_that_is_a_file_fails_before_the_solve(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("")
    f = ROOT / "examples" / "cubic1d.toml"
    for cmd in ("bound", "barrier", "lyapunov", "validate"):
        r = run(cmd, str(f), "--order", "1", "--certificate-dir", str(afile))
        assert r.returncode == 2, (cmd, r.stderr)
        assert "--certificate-dir" in r.stderr and "not a directory" in r.stderr
        assert "Traceback" not in r.stderr and "order" not in r.stdout  # no solve ran


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_read_only_certificate_dir_fails_before_the_solve(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        r = run("bound", str(ROOT / "examples" / "cubic1d.toml"), "--order", "2",
                "--certificate-dir", str(ro))
    finally:
        ro.chmod(stat.S_IRWXU)
    assert r.returncode == 2 and "cannot write there" in r.stderr and "order" not in r.stdout


def test_read_only_dir_check_is_typed(tmp_path, monkeypatch):
    """The same check without relying on file permissions (tests may run as root)."""
    import tempfile

    from sosvv.atomic import check_output_dir
    from sosvv.errors import OutputError

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match="cannot write there: Permission denied"):
        check_output_dir(tmp_path)


# ------------------------------------------------------------------ certificates


def _doc(name="handmade-decay.json"):
    return json.loads((VALID / name).read_text(encoding="utf-8"))


def _rehash(d):
    d["hashes"] = {"problem": fmt.sha256_of(d["problem"]),
                   "certificate": fmt.sha256_of(d["certificate"])}
    return json.dumps(d).encode()


def verify_cli(*args, env=None):
    e = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "sosvv.checker.cli", *args], capture_output=True,
                          text=True, timeout=300, env=e, cwd=ROOT)


def test_default_limits_fit_every_committed_certificate():
    lim = checker_limits.CheckerLimits()
    for f in sorted(VALID.glob("*.json")):
        d = json.loads(f.read_text(encoding="utf-8"))
        assert f.stat().st_size <= lim.max_file_bytes
        assert len(d["problem"]["variables"]) - 1 <= lim.max_states
        blocks = [m for o in d["certificate"]["obligations"] for m in o["multipliers"]]
        assert max(len(m["basis"]) for m in blocks) <= lim.max_gram_block
        assert sum(len(m["gram"]) for m in blocks) <= lim.max_gram_entries
        assert max(2 * sum(e) for m in blocks for e in m["basis"]) <= lim.max_degree


@pytest.mark.parametrize("limit,path", [
    ("max_gram_block=5", "certificate.obligations[0].multipliers[0].basis"),
    ("max_gram_entries=100", "certificate.obligations["),
    ("max_degree=3", ".exponents["),
    ("max_terms=2", ".exponents"),
    ("max_states=1", "problem.variables"),
    ("max_cells=0.5", None),  # a positive limit below 1: every file has a cell
    ("max_file_bytes=1000", None),
])
def test_checker_limit_is_a_typed_error(limit, path):
    name = limit.split("=")[0]
    r = verify_cli(str(VALID / "vdp2-d4.json"), "--limit", limit)
    if name == "max_cells":  # int(0.5) = 0 is refused as not positive
        assert r.returncode == 2 and "must be positive" in r.stderr
        return
    assert r.returncode == 2, r.stdout
    assert f"limit {name} = " in r.stdout and f"--limit {name}=" in r.stdout
    if path:
        assert path in r.stdout
    assert "internal error" not in r.stdout


def test_oversized_gram_block_is_refused_before_any_arithmetic():
    """One n x n Gram block took 54 s at n = 400 and > 600 s at n = 3000 (where
    the file alone now exceeds max_file_bytes); it is refused while loading,
    from the length of its basis list."""
    d = _doc("cubic1d-d3.json")
    m = d["certificate"]["obligations"][0]["multipliers"][0]
    nv = len(d["problem"]["variables"])
    n = 600
    m["basis"] = [[k] + [0] * (nv - 1) for k in range(n)]
    m["gram"] = ["0"] * (n * (n + 1) // 2)
    r = verify_bytes(_rehash(d))
    assert r.category == "malformed" and r.exit_code == 2
    assert "max_gram_block" in r.message and r.malformed_path.endswith(".basis")


def test_time_budget(monkeypatch):
    r = verify_cli(str(VALID / "f16-case2-lqr-d4.json"), env={"SOSVV_LIMITS": "check_seconds=0.05"})
    assert r.returncode == 2 and "limit check_seconds = 0.05" in r.stdout, r.stdout


def test_memory_budget():
    r = verify_cli(str(VALID / "f16-case2-lqr-d4.json"), "--limit", "max_memory_mb=4")
    assert r.returncode == 2 and "limit max_memory_mb = 4" in r.stdout, r.stdout + r.stderr
    r = verify_cli(str(VALID / "f16-case2-lqr-d4.json"))  # the default budget fits
    assert r.returncode == 0, r.stdout


def test_fifo_certificate_does_not_block(tmp_path):
    fifo = tmp_path / "c.json"
    os.mkfifo(fifo)
    r = verify_cli(str(fifo))
    assert r.returncode == 2 and "not a regular file" in r.stdout
    assert verify_file(fifo).category == "malformed"


@pytest.mark.parametrize("digits", [4301, 6000, 9990])
def test_numbers_of_any_legal_length(digits):
    """4 301 - 10 000 digit numbers are legal in the format; they used to end as
    'internal error' with no field path (and verify_bytes raised)."""
    d = _doc()
    g = d["certificate"]["obligations"][0]["multipliers"][0]["gram"]
    p, q = g[0].split("/")
    pad = (digits - len(p) - len(q) - 1) // 2
    g[0] = p + "0" * pad + "/" + q + "0" * pad  # the same value, written long
    assert len(g[0]) <= fmt.MAX_NUMBER_CHARS
    r = verify_bytes(_rehash(d))
    assert r.category == "proved", r.message
    d = _doc()
    d["problem"]["claim"]["bound"] = "1" + "0" * (digits - 3) + "/1"  # a huge, true bound
    r = verify_bytes(_rehash(d))
    assert r.category == "proved" and r.to_json()
    d = _doc()
    d["problem"]["claim"]["bound"] = "1/1" + "0" * (digits - 3)  # a false, tiny bound
    r = verify_bytes(_rehash(d))
    assert r.category == "rejected" and r.exit_code == 1


def test_long_json_integer_names_its_field():
    d = _doc()
    text = _rehash(d).decode()
    e0 = json.dumps(d["problem"]["terminal_cost"]["exponents"][0])
    bad = e0.replace("2", "2" + "0" * 5000, 1) if "2" in e0 else None
    assert bad is not None
    text = text.replace(f'"exponents": [{e0}', f'"exponents": [{bad}', 1)
    with pytest.raises(checker_limits.MalformedCertificate) as exc:
        load_bytes(text.encode())
    assert "problem.terminal_cost.exponents[0]" in exc.value.path
    assert "4300" not in str(exc.value)


def test_a_solver_panic_is_a_solver_error(monkeypatch):
    """pyo3's PanicException (a BaseException) from a Rust solver is a failed
    solve (SolverError), not a traceback."""
    from sosvv.errors import SolverError
    from sosvv.solvers import base

    class PanicException(BaseException):
        pass

    def run(program, settings, verbose):
        raise PanicException("Eigval error: Eigen(1)")

    base._register_all()
    be = base.SOLVERS["clarabel"]
    monkeypatch.setitem(base.SOLVERS, "clarabel", dataclasses.replace(be, run=run))
    import numpy as np

    prog = SimpleNamespace(shape=(1, 1), A=np.ones((1, 1)), b=np.zeros(1))  # no empty row
    with pytest.raises(SolverError, match="failed internally.*Eigval error"):
        base.solve(prog, "clarabel")


def test_fifo_lock_file_and_manifest_do_not_block(tmp_path):
    lock = tmp_path / "lock.json"
    os.mkfifo(lock)
    r = verify_cli(str(VALID / "cubic1d-d3.json"), "--lock", str(lock))
    assert r.returncode == 2 and "not a regular file" in r.stderr
    manifest = tmp_path / "sources.toml"
    os.mkfifo(manifest)
    r = run("regenerate", "--manifest", str(manifest), "--check")
    assert r.returncode == 2 and "not a regular file" in r.stderr


@pytest.mark.parametrize("dest", ["../outside.json", "/tmp/sosvv-abs.json", "a/../../b.json",
                                  "valid/c.toml"])
def test_manifest_output_stays_inside_its_folder(tmp_path, dest):
    from sosvv.regenerate import _entries

    m = tmp_path / "sources.toml"
    m.write_text(f'[[certificate]]\noutput = "{dest}"\nsource = "x.toml"\norder = 1\n')
    with pytest.raises(ProblemFileError, match="output must be a relative path"):
        _entries(m)
    m.write_text('[[certificate]]\noutput = "valid/c.json"\nsource = "x.toml"\norder = 1\n')
    assert [e["output"] for e in _entries(m)] == ["valid/c.json"]
