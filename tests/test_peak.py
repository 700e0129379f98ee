"""The peak kind (peak_bound files): planted answers, round trips, tampered files, bad input."""

from __future__ import annotations

import copy
import json
import math

import pytest

from sosvv import format as fmt
from sosvv.checker import verify_bytes, verify_file
from sosvv.checker.outcomes import ClaimCode
from sosvv.cli import main
from sosvv.kinds import KINDS, KindOptions
from sosvv.kinds.peak import min_order, observable, peak
from sosvv.problemfile import load_problem

DECAY = """
name = "decay1d"
[time]
horizon = 1.0
[[states]]
name = "x"
unit = "m"
[X]
box = { x = [-1, 1] }
[X0]
box = { x = [0.5, 1] }
[cost]
terminal = "0"
[[cells]]
name = "all"
dynamics = ["-x"]
"""

# x1' = x2, x2' = -x1 - x2 from x(0) = (-1, 0): x2(t) = (1/w) e^{-t/2} sin(w t), w = sqrt(3)/2,
# largest where tan(w t) = 2 w, i.e. w t = pi/3: x2 = e^{-pi / (3 sqrt 3)} at t = 1.209 (of T = 3)
OSC = """
name = "damped-osc"
[time]
horizon = 3.0
[[states]]
name = "x1"
[[states]]
name = "x2"
[X]
box = { x1 = [-1.5, 1.5], x2 = [-1.5, 1.5] }
[X0]
box = { x1 = [-1, -1], x2 = [0, 0] }
[cost]
terminal = "0"
[[cells]]
name = "all"
dynamics = ["x2", "-x1 - x2"]
"""
OSC_PEAK = math.exp(-math.pi / (3 * math.sqrt(3)))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("peak")
    (d / "decay.toml").write_text(DECAY)
    (d / "osc.toml").write_text(OSC)
    return d


@pytest.fixture(scope="module")
def osc(files):
    problem, _ = load_problem(files / "osc.toml")
    return problem, {d: peak(problem, d, "x2") for d in (1, 2)}


def _rehash(doc):
    doc["hashes"] = {k: fmt.sha256_of(doc[k]) for k in fmt.HASHES_KEYS}
    return json.dumps(doc).encode()


def test_decay_peak_is_at_t0_and_the_bound_is_tight(files):
    # x' = -x: x^2 is largest at t = 0, the largest over X0 = [0.5, 1] is 1
    problem, _ = load_problem(files / "decay.toml")
    r = peak(problem, 2, "x^2")
    assert r.found and r.status.converged
    assert abs(r.gamma_star - 1.0) < 1e-6
    assert 1.0 <= r.proved_bound <= 1.0 + 1e-5
    # the observable in the state's units is normalised by the problem's own path
    assert observable(problem, "x^2").exact.to_float().degree == 2


def test_interior_peak_bound_is_above_the_truth_and_tightens_with_order(osc):
    _, res = osc
    b1, b2 = res[1].proved_bound, res[2].proved_bound
    assert b1 is not None and b2 is not None
    assert b1 >= OSC_PEAK and b2 >= OSC_PEAK  # sound: never below the true peak
    assert b1 > OSC_PEAK + 0.05  # order 1 (v quadratic) is loose here ...
    assert b2 < b1 and b2 - OSC_PEAK < 1e-3  # ... order 2 is within 1e-3 of the truth


def test_round_trip_write_then_verify_proves(osc, tmp_path, capsys):
    problem, res = osc
    path = tmp_path / "osc-peak-d2.json"
    KINDS["peak"].write(problem, res[2], path)
    rep = verify_file(str(path), levels=("A", "B", "C"))
    assert rep.category == "proved" and rep.claim == ClaimCode.PEAK_BOUND
    assert rep.proved_bound_float == pytest.approx(res[2].proved_bound, rel=1e-12)
    c = rep.level("C")
    assert c.status == "not refuted"
    # the simulated peak is the planted answer (to the sampling of the path), below the bound
    assert c.details["worst_simulated_peak"] == pytest.approx(OSC_PEAK, abs=1e-4)
    assert main(["verify", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["problem"]["kind"] == fmt.PEAK_KIND
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(doc, fmt.schema())


def _doc(problem, result):
    from sosvv.kinds.peak import build_peak_certificate

    return build_peak_certificate(problem.normalized, result, result.x, result.claim)


def test_claim_below_the_truth_is_rejected_and_refuted_by_simulation(osc):
    problem, res = osc
    doc = _doc(problem, res[2])
    doc["problem"]["claim"]["bound"] = fmt.encode_number(0.5)  # true peak 0.5463
    data = _rehash(doc)
    rep = verify_bytes(data, levels=("A", "B"))
    assert rep.category == "rejected"
    assert "exceeds the claimed bound" in rep.level("A").details["claim"]
    # level C alone: the obligations still hold, a simulated trajectory exceeds the claim
    c = verify_bytes(data, levels=("C",)).level("C")
    assert c.status == "refuted" and "reaches p = 0.546" in c.details["refutation"]


def test_lowered_gamma_or_changed_gram_entry_is_rejected(osc):
    problem, res = osc
    base = _doc(problem, res[2])
    low = copy.deepcopy(base)
    low["certificate"]["gamma"] = fmt.encode_number(0.5)
    low["problem"]["claim"]["bound"] = fmt.encode_number(0.5)
    assert verify_bytes(_rehash(low)).category == "rejected"
    gram = copy.deepcopy(base)
    peak_obl = next(o for o in gram["certificate"]["obligations"] if o["kind"] == "peak")
    m = next(m for m in peak_obl["multipliers"] if m["constraint"] is not None)
    m["gram"][0] = fmt.encode_number(-1.0)  # a negative diagonal entry of s_t: not PSD
    rep = verify_bytes(_rehash(gram))
    assert rep.category == "rejected"
    assert any(o.status == "refuted" and o.kind == "peak" for o in rep.level("A").obligations)
    # the unchanged document proves (so the rejections above are the tampering's)
    assert verify_bytes(_rehash(copy.deepcopy(base))).category == "proved"


def test_a_missing_peak_obligation_is_rejected(osc):
    problem, res = osc
    doc = _doc(problem, res[2])
    doc["certificate"]["obligations"] = [o for o in doc["certificate"]["obligations"]
                                         if o["kind"] != "peak"]
    rep = verify_bytes(_rehash(doc))
    assert rep.category == "rejected" and any("missing obligation: peak" in p
                                              for p in rep.problems)


def test_cli_peak_writes_verified_files_and_json(files, tmp_path, capsys):
    out = tmp_path / "certs"
    code = main(["peak", str(files / "decay.toml"), "--of", "x^2", "--order", "1,2",
                 "--solver", "clarabel", "--out", str(out), "--verify", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    assert [r["order"] for r in doc["orders"]] == [1, 2]
    assert all(r["verdict"].startswith("proved <= 1") for r in doc["orders"])
    assert sorted(p.name for p in out.iterdir()) == ["decay1d-peak-d1.json", "decay1d-peak-d2.json"]
    assert 1.0 <= doc["proved_bound"] <= 1.0 + 1e-5


@pytest.mark.parametrize("expr, words", [("y^2", "unknown name 'y'"),
                                          ("t * x", "depends on time"),
                                          ("sin(x)", "functions are allowed"),
                                          ("x^", "ends too early")])
def test_cli_bad_observable_is_a_usage_error(files, capsys, expr, words):
    code = main(["peak", str(files / "decay.toml"), "--of", expr, "--solver", "clarabel"])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_order_too_low_for_the_observable_is_a_typed_error(files):
    problem, _ = load_problem(files / "decay.toml")
    assert min_order(problem.normalized, observable(problem, "x^4").poly) == 2
    r = next(iter(__import__("sosvv.sweep", fromlist=["sweep"]).sweep(
        KINDS["peak"], problem, [1], KindOptions(extra={"of": "x^4"}))))
    assert r.error is not None and "too low" in r.error and "lowest order" in r.error


@pytest.mark.parametrize("entry, ok", [('kind = "peak"\nof = "x"', True),
                                       ('kind = "peak"', False),
                                       ('of = "x"', False),
                                       ('kind = "peak"\nof = 3', False)])
def test_manifest_of_is_required_for_peak_entries_and_only_there(tmp_path, entry, ok):
    from sosvv.errors import ProblemFileError
    from sosvv.regenerate import _entries

    m = tmp_path / "sources.toml"
    m.write_text(f'[[certificate]]\noutput = "valid/a.json"\nsource = "a.toml"\norder = 2\n{entry}\n')
    if ok:
        assert _entries(m)[0]["of"] == "x"
    else:
        with pytest.raises(ProblemFileError, match="'of'"):
            _entries(m)


def test_cli_out_that_is_a_file_fails_before_the_solve(files, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    code = main(["peak", str(files / "decay.toml"), "--of", "x", "--out", str(afile)])
    out = capsys.readouterr()
    assert code == 2 and "not a directory" in out.err and "order" not in out.out
