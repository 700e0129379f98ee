"""The pipeline build -> solve -> certificate -> verify with fake back-ends (tests/fakes.py).

A replayed Clarabel solve must give a certificate the independent checker proves; a
back-end that says "optimal" with wrong vectors must give certificates the checker
rejects, and nothing may report them as proved (bound(), the written file, `sosvv bound
--verify`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import fakes
from sosvv.bound import DEFAULT_BACKOFFS, SHRINK_FRACTIONS, bound, write_order_certificate
from sosvv.checker import verify_file
from sosvv.checker.cli import main as verify_main
from sosvv.cli import main
from sosvv.errors import SolverError
from sosvv.problemfile import load_problem
from sosvv.solvers import Status, base

ROOT = Path(__file__).resolve().parent.parent
CUBIC = ROOT / "examples" / "cubic1d.toml"  # max x(1)^2 = 1/3
ORDER = 3  # the recorded order
LIARS = ["test-lie-zero", "test-lie-low-gamma", "test-lie-flip"]
# test-lie-low-gamma claims 0.4 gamma*: back-offs below 1.5 keep every candidate's gamma
# below max x(1)^2 = 1/3, so each one is an unsound claim (at back-off 3 it would not be)
LOW_BACKOFFS = tuple(mg for mg in DEFAULT_BACKOFFS if mg < 1.5)


def _backoffs(liar):
    return LOW_BACKOFFS if liar == "test-lie-low-gamma" else DEFAULT_BACKOFFS


@pytest.fixture(scope="module")
def cubic():
    return load_problem(CUBIC)[0]


def test_fakes_are_not_selectable_without_the_fixture(capsys):
    base._register_all()
    assert not [n for n in base.SOLVERS if n.startswith("test-")]
    rc = main(["bound", str(CUBIC), "--order", "3", "--solver", "test-replay"])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown solver 'test-replay'" in err  # a usage error, before any work


def test_replay_is_proved_by_the_checker(fake_solvers, cubic, tmp_path):
    rec = fakes.load_recording()
    r = bound(cubic, ORDER, solver="test-replay")
    # the fake answered every call bound() made: the main solve and one margin re-solve
    # (Clarabel's optimum is on the cone's boundary: its own Gram matrices are rejected)
    assert [c["gamma_fixed"] is None for c in fake_solvers.calls] == [True, False]
    assert r.status is Status.OPTIMAL and r.dual_bound == rec["gamma_star"]
    assert r.certified == "proved" and r.backoff == DEFAULT_BACKOFFS[0]
    assert r.attempt == f"back-off {DEFAULT_BACKOFFS[0]:g}"
    assert r.certified_bound == rec["certified_bound"]
    assert 1 / 3 <= r.certified_bound <= (1 / 3) * (1 + 1e-6)  # sound and tight (rung 1e-7)
    path = write_order_certificate(r, tmp_path / "cubic1d-d3.json")
    rep = verify_file(str(path), levels=("A", "B"))
    assert rep.category == "proved", rep.to_text()
    assert rep.level("A").gamma_proved_float == r.certified_bound
    assert json.loads(path.read_text("utf-8"))["provenance"]["solver"] == "test-replay"


def test_first_solve_is_kept_when_the_checker_proves_it(fake_solvers, cubic, tmp_path):
    # a first solve strictly inside the cone (the recorded margin solution, gamma fixed at
    # the first rung): its own Gram matrices are the certificate, no margin re-solve is made
    rec = fakes.load_recording()
    gfix = next(s["margin_gamma"] for s in rec["solves"] if s["margin_gamma"] is not None)
    r = bound(cubic, ORDER, solver="test-interior")
    assert [c["gamma_fixed"] for c in fake_solvers.calls] == [None]
    assert r.dual_bound == gfix and r.certified == "proved" and r.attempt == "first-solve"
    assert r.backoff is None and r.floor is None
    # the claim is the checker's own gamma_proved rounded up by a few ulps, not gamma + 4 x
    # the float residual estimate
    assert 1 / 3 <= r.certified_bound <= gfix * (1 + 1e-12)
    path = write_order_certificate(r, tmp_path / "first.json")
    doc = json.loads(path.read_text("utf-8"))
    assert doc["solver"]["attempt"] == "first-solve" and doc["solver"]["backoff"] == "None"
    rep = verify_file(str(path), levels=("A", "B"))
    assert rep.category == "proved", rep.to_text()
    claim = float.fromhex(doc["problem"]["claim"]["bound"])
    assert rep.level("A").gamma_proved_float <= claim <= r.certified_bound * (1 + 1e-15)


def test_a_wrong_first_solve_falls_through_to_the_ladder(fake_solvers, cubic, tmp_path):
    # the first solve says optimal at the right gamma* with negated Gram blocks: the
    # checker rejects them, and the first rung's (true) margin solution is what is proved
    r = bound(cubic, ORDER, solver="test-lie-first")
    assert [c["gamma_fixed"] is None for c in fake_solvers.calls] == [True, False]
    assert r.certified == "proved" and r.attempt == f"back-off {DEFAULT_BACKOFFS[0]:g}"
    assert r.margin.solution.gamma > r.dual_bound  # the back-off's gamma, not the first's
    assert 1 / 3 <= r.certified_bound <= (1 / 3) * (1 + 1e-6)
    path = write_order_certificate(r, tmp_path / "ladder.json")
    assert json.loads(path.read_text("utf-8"))["solver"]["attempt"] == r.attempt
    assert verify_file(str(path), levels=("A", "B")).category == "proved"


def test_the_margin_re_solves_get_their_own_settings(fake_solvers, cubic):
    # the first solve is wrong (negated Gram blocks), so a back-off re-solve is made: it
    # gets settings over margin_settings, the first solve settings alone
    r = bound(cubic, ORDER, solver="test-lie-first", settings={"tag": "first", "note": 1},
              margin_settings={"tag": "margin"})
    assert r.certified == "proved" and r.attempt == f"back-off {DEFAULT_BACKOFFS[0]:g}"
    first, *rest = fake_solvers.calls
    assert first["gamma_fixed"] is None and first["settings"] == {"tag": "first", "note": 1}
    assert rest and all(c["gamma_fixed"] is not None for c in rest)
    assert all(c["settings"] == {"tag": "margin", "note": 1} for c in rest)


def test_without_margin_settings_every_solve_gets_settings(fake_solvers, cubic):
    bound(cubic, ORDER, solver="test-lie-first", settings={"tag": "x"})
    assert len(fake_solvers.calls) == 2
    assert [c["settings"] for c in fake_solvers.calls] == [{"tag": "x"}, {"tag": "x"}]


def test_an_unknown_margin_setting_is_a_usage_error_before_any_solve(fake_solvers, cubic):
    from sosvv.errors import UnknownOptionError

    with pytest.raises(UnknownOptionError, match="objtol"):
        bound(cubic, ORDER, solver="test-lie-first", margin_settings={"objtol": 1e-12})
    with pytest.raises(UnknownOptionError, match="margin_settings must be a dict"):
        bound(cubic, ORDER, solver="test-lie-first", margin_settings=[("tag", 1)])
    assert fake_solvers.calls == []


def test_cli_margin_setting_reaches_the_re_solves_only(fake_solvers, capsys):
    rc = main(["bound", str(CUBIC), "--order", str(ORDER), "--solver", "test-lie-first",
               "--quiet", "--setting", "tag=first", "--margin-setting", "tag=margin"])
    assert rc == 0, capsys.readouterr().out
    assert [c["settings"]["tag"] for c in fake_solvers.calls] == ["first", "margin"]
    rc = main(["bound", str(CUBIC), "--order", str(ORDER), "--solver", "test-lie-first",
               "--quiet", "--margin-setting", "objtol=1e-12"])
    assert rc == 2 and "objtol" in capsys.readouterr().err
    assert len(fake_solvers.calls) == 2  # the usage error came before any solve


def test_a_manifest_entry_s_margin_settings_reach_the_re_solves(fake_solvers, tmp_path):
    from sosvv.errors import ProblemFileError
    from sosvv.regenerate import _entries, _kind_and_options

    m = tmp_path / "sources.toml"
    head = '[[certificate]]\noutput = "valid/c.json"\nsource = "x.toml"\norder = 3\n'
    m.write_text(head + 'settings = { tag = "first" }\nmargin_settings = { tag = "margin" }\n')
    (entry,) = _entries(m)
    kind, options = _kind_and_options(dict(entry, solver="test-lie-first"))
    assert options.margin_settings == {"tag": "margin"}
    kind.solve(load_problem(CUBIC)[0], ORDER, options)
    assert [c["settings"] for c in fake_solvers.calls] == [{"tag": "first"}, {"tag": "margin"}]
    for bad in ('margin_settings = 1e-12\n',
                'kind = "lyapunov"\nmargin_settings = { objtol = 1e-12 }\n'):
        m.write_text(head + bad)
        with pytest.raises(ProblemFileError, match="margin_settings"):
            _entries(m)


def test_replay_refuses_a_program_it_did_not_record(fake_solvers, cubic):
    with pytest.raises(SolverError, match="make_replay.py"):
        bound(cubic, 2, solver="test-replay")


@pytest.mark.parametrize("liar", LIARS)
def test_optimal_with_wrong_vectors_is_never_proved(fake_solvers, cubic, tmp_path, liar):
    r = bound(cubic, ORDER, solver=liar, margin=_backoffs(liar))
    assert r.status is Status.OPTIMAL  # the back-end lied ...
    # ... so bound() tried every back-off (and the absolute floors, when the lie made
    # gamma* tiny beside the cost), and the checker refused each candidate
    from sosvv.bound import DEFAULT_FLOORS, TINY_GAMMA, _cost_scale

    tiny = abs(r.dual_bound) <= TINY_GAMMA * _cost_scale(cubic.normalized)
    floors = len(DEFAULT_FLOORS) if tiny else 0
    # plus, once, the interior re-solves (every Gram block >= delta I; no fixed gamma) after
    # the first rung whose margin lambda was not positive: the liars answer those too
    shrink = sum(c["gamma_fixed"] is None for c in fake_solvers.calls[1:])
    assert shrink in (0, len(SHRINK_FRACTIONS))
    assert len(fake_solvers.calls) == 1 + len(_backoffs(liar)) + floors + shrink
    assert r.certified == "rejected" and r.certified_bound is None and not r.conclusions
    if liar == "test-lie-low-gamma":
        # the lie reached the certificate: every margin solve fixed gamma below max x(1)^2
        assert r.dual_bound < 0.2
        assert all(c["gamma_fixed"] < 1 / 3 for c in fake_solvers.calls[1:]
                   if c["gamma_fixed"] is not None)
    path = tmp_path / f"{liar}.json"
    write_order_certificate(r, path)
    rep = verify_file(str(path), levels=("A", "B"))
    assert rep.category == "rejected", rep.to_text()
    assert all(lv.status != "proved" for lv in (rep.level("A"), rep.level("B")) if lv is not None)
    assert verify_main([str(path)]) == 1  # `sosvv verify FILE`: rejected


def _cli_bound(tmp_path, solver, capsys):
    margin = ["--margin", "1"] if solver == "test-lie-low-gamma" else []
    rc = main(["bound", str(CUBIC), "--order", str(ORDER), "--solver", solver, "--quiet",
               "--certificate-dir", str(tmp_path), "--verify", *margin])
    return rc, capsys.readouterr().out


def test_cli_bound_verify_with_the_replay_proves(fake_solvers, tmp_path, capsys):
    rc, out = _cli_bound(tmp_path, "test-replay", capsys)
    assert rc == 0, out
    assert "[proved <= 0.333333]" in out  # the first rung, gamma*(1 + 1e-7)
    assert verify_file(str(tmp_path / "cubic1d-d3.json"), levels=("A", "B")).category == "proved"


@pytest.mark.parametrize("liar", LIARS)
def test_cli_bound_verify_with_a_liar_reports_rejected(fake_solvers, tmp_path, capsys, liar):
    rc, out = _cli_bound(tmp_path, liar, capsys)
    row = next(line for line in out.splitlines() if line.split()[:1] == ["3"])
    assert "[rejected]" in row and "proved" not in out, out
    assert verify_file(str(tmp_path / "cubic1d-d3.json"), levels=("A", "B")).category == "rejected"


@pytest.mark.parametrize("liar", LIARS[:1])
def test_cli_bound_verify_exits_1_on_a_rejected_certificate(fake_solvers, tmp_path, capsys, liar):
    rc, out = _cli_bound(tmp_path, liar, capsys)
    assert rc == 1, out
