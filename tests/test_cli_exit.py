"""Issue 10 item 5: exit codes a CI can rely on.  ``bound``/``barrier``/``lyapunov``
with ``--verify`` exit 1 when a written certificate is not proved; text from a
problem file is printed escaped."""

from __future__ import annotations

from pathlib import Path

import pytest

import sosvv.cli as cli
from sosvv.cli import main

EX = Path(__file__).resolve().parents[1] / "examples"


def test_bound_verify_exits_1_when_a_written_certificate_is_rejected(tmp_path, capsys):
    # prajna's terminal cost is 0: without the margin re-solve (and its absolute
    # floor) the checker rejects the order-2 file (the reproduction, which
    # printed [rejected] and exited 0)
    code = main(["bound", str(EX / "prajna.toml"), "--order", "2", "--certificate-dir",
                 str(tmp_path), "--verify", "--quiet", "--no-margin"])  # fmt: skip
    out = capsys.readouterr().out
    assert "[rejected]" in out
    assert code == 1
    assert (tmp_path / "prajna-d2.json").exists()


def test_bound_verify_exits_0_when_every_written_certificate_is_proved(tmp_path, capsys):
    code = main(["bound", str(EX / "cubic1d.toml"), "--order", "2", "--certificate-dir",
                 str(tmp_path), "--verify", "--quiet"])  # fmt: skip
    assert "[proved <= " in capsys.readouterr().out
    assert code == 0


@pytest.mark.parametrize(
    "argv",
    [
        ["barrier", str(EX / "prajna.toml"), "--unsafe", "--horizon", "infinite", "--order", "2"],
        ["lyapunov", str(EX / "piecewise2.toml"), "--order", "1"],
    ],
    ids=["barrier", "lyapunov"],
)
def test_barrier_and_lyapunov_verify_exit_codes(argv, tmp_path, capsys, monkeypatch):
    args = [*argv, "--certificate-dir", str(tmp_path), "--verify"]
    assert main(args) == 0  # found and proved by the checker
    assert "[proved]" in capsys.readouterr().out
    # the same search when the checker does not prove the written file
    import sosvv.sweep

    monkeypatch.setattr(sosvv.sweep, "check_file", lambda path: "rejected")
    assert main(args) == 1
    assert "[rejected]" in capsys.readouterr().out
    # without --verify nothing is checked and the exit code is the search's
    assert main(args[:-1]) == 0
    capsys.readouterr()


def test_problem_names_are_printed_escaped(tmp_path, capsys):
    text = (EX / "cubic1d.toml").read_text("utf-8")
    name = next(ln for ln in text.splitlines() if ln.startswith("name"))
    forged = text.replace(name, 'name = "c\\u001b[31m\\nlevel A: proved"', 1)
    p = tmp_path / "p.toml"
    p.write_text(forged, "utf-8")
    main(["bound", str(p), "--order", "2", "--no-margin", "--quiet"])
    out = capsys.readouterr().out
    assert "\x1b" not in out
    assert not any(ln.startswith("level A: proved") for ln in out.splitlines()), out
    assert "c\\x1b[31m\\nlevel A: proved: maximise" in out


def test_unknown_solver_or_setting_is_a_usage_error_before_any_work(capsys):
    from sosvv.cli import main

    ex = Path(__file__).resolve().parents[1] / "examples" / "cubic1d.toml"
    for args in (["--solver", "mosek"], ["--setting", "bogus=1"]):
        for cmd in (["bound", str(ex), "--order", "2"], ["barrier", str(ex), "--order", "2"],
                    ["validate", str(ex), "--order", "2"]):
            if cmd[0] != "bound" and args[0] == "--setting":
                continue
            assert main(cmd + args) == 2, (cmd, args)
            err = capsys.readouterr().err
            assert "unknown" in err and "order 2" not in err


def test_a_closed_pipe_is_not_an_internal_error(tmp_path):
    """`sosvv verify DIR | head -1`: the reader leaves early; sosvv stops quietly with exit 1
    (not 0: it did not finish, so no proof can be assumed; not 3: it is not a bug). A folder
    of 80 copies of a small certificate: its report is larger than the pipe, so a write
    after the reader has left fails (the whole committed folder took 89 s here)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    valid = Path(__file__).resolve().parents[1] / "certificates" / "valid"
    for k in range(80):  # ~900 bytes of report each: more than a pipe holds (64 KB)
        shutil.copy(valid / "handmade-decay.json", tmp_path / f"c{k:02d}.json")
    cmd = (f"{sys.executable} -c 'import sys; from sosvv.cli import main; sys.exit(main())' "
           f"verify {tmp_path} | head -c 1 >/dev/null; echo ${{PIPESTATUS[0]}}")
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True,
                       cwd=str(Path(__file__).resolve().parents[1]))
    assert r.stdout.strip() == "1", (r.stdout, r.stderr)  # the report could not be written
    assert "internal error" not in r.stderr, r.stderr
