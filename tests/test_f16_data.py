"""The F-16 models are data: the same problems, bit for bit, under every BLAS kernel."""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sosvv.format import sha256_of
from sosvv.f16 import data as D
from sosvv.f16.cases import build_case
from sosvv.problemfile import load_problem

ROOT = Path(__file__).resolve().parents[1]

HASHES = r"""
import json, tomllib
from pathlib import Path
from sosvv.regenerate import load_source, _problem_hash_from_source
from sosvv.provenance import machine
root = Path("certificates")
cache, out = {}, {}
for e in tomllib.loads((root / "sources.toml").read_text())["certificate"]:
    if e["source"] not in cache:
        cache[e["source"]] = load_source(e["source"], Path("."))
    p = cache[e["source"]]
    committed = json.loads((root / e["output"]).read_text())
    out[e["output"]] = _problem_hash_from_source(e, p, committed)
print(json.dumps({"hashes": out, "machine": machine()}))
"""


def _hashes_under(env_extra: dict) -> dict:
    env = {**os.environ, **env_extra, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", HASHES], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_problem_hashes_do_not_depend_on_the_blas_kernel_or_threads():
    """Every committed certificate's problem, rebuilt from its source under four OpenBLAS
    kernels and one or two threads, has one hash: the pin."""
    from concurrent.futures import ThreadPoolExecutor

    pins = json.loads((ROOT / "certificates/lock.json").read_text())["certificates"]
    settings = [(core, "1") for core in ("Prescott", "Sandybridge", "Haswell", "Zen")]
    settings += [("Sandybridge", "2"), ("Haswell", "2")]
    with ThreadPoolExecutor(2) as ex:
        results = list(ex.map(lambda s: _hashes_under({"OPENBLAS_CORETYPE": s[0],
                                                        "OPENBLAS_NUM_THREADS": s[1]}), settings))
    seen = {}
    for (core, threads), got in zip(settings, results):
        seen[core, threads] = got["machine"]["blas"]
        assert len(got["hashes"]) >= 37  # every manifest entry (handmade files have no source)
        assert got["hashes"] == {k: pins[k] for k in got["hashes"]}, (core, threads,
                                                                      got["machine"])
    # the settings really select different kernels (else this test proves nothing)
    kernels = {v for v in seen.values()}
    assert len(kernels) >= 2, seen


def test_every_f16_source_of_the_manifest_has_committed_data():
    m = tomllib.loads((ROOT / "certificates/sources.toml").read_text())["certificate"]
    sources = {e["source"] for e in m if e["source"].startswith("f16")}
    named = set()
    for name, v in D.VARIANTS.items():
        assert D.has_data(name), name
        named.add(f"f16-interval:{v[1][0]:g}:{v[1][1]:g}" if v[0] == "interval"
                  else ":".join(["f16", str(v[0]), v[1], *v[2]]))
    assert sources <= named, sources - named


@pytest.mark.parametrize("name", sorted(D.VARIANTS))
def test_data_file_is_exact_and_round_trips(name, tmp_path):
    """A data file is an ordinary problem file with exact coefficients; writing what it
    holds and reading it back gives the same normalised problem (hash)."""
    from sosvv.certificate import problem_block

    d = D.load(name)
    assert d.problem.name == name and d.model["format"] == D.FORMAT
    text = D.data_path(name).read_text()
    polys = text.split("\n[cost]\n")[1].split("\n[model]\n")[0]
    assert "." not in polys  # rational coefficients only: no float literal in any polynomial
    out = D.write(d.problem, d.model, tmp_path / f"{name}.toml")
    again, _ = load_problem(out)
    assert sha256_of(problem_block(again.normalized, 0.0)) == \
        sha256_of(problem_block(d.problem.normalized, 0.0))
    assert out.read_text() == text  # the writer reproduces the committed file exactly


def test_build_case_reads_the_data_and_other_options_fit_live():
    cs = build_case(1, "lqr")
    assert cs.model_source.startswith("data sosvv/f16/data/f16-case1-lqr.toml")
    assert cs.fit_error["alpha"] > 0 and cs.cells[0].plant_fit.n_fit_points == 729
    live = build_case(1, "lqr", fit_degree=2, check_points=500)
    assert live.model_source == "fitted on this machine"
    # the committed model and a refit agree to floating-point noise, not bitwise
    assert D.coefficient_distance(cs.problem, build_case(1, "lqr", refit=True,
                                                         check_points=500).problem) < 1e-9


@pytest.mark.slow
def test_refit_of_every_model_is_within_1e_9_of_the_committed_data():
    dist = D.refit(progress=None)
    assert set(dist) == set(D.VARIANTS)
    assert max(dist.values()) <= 1e-9, dist


def test_refit_command_reports_and_fails_beyond_tolerance(capsys):
    from sosvv.cli import main

    assert main(["f16-refit", "--only", "f16-case1-lqr"]) == 0
    assert "f16-case1-lqr: max relative coefficient change" in capsys.readouterr().out
    assert main(["f16-refit", "--only", "f16-case1-lqr", "--tolerance", "0"]) == 1


def test_certificates_record_the_machine_but_hash_does_not_depend_on_it(tmp_path):
    from sosvv.bound import bound, write_order_certificate
    from sosvv.checker import verify_file

    p, _ = load_problem(ROOT / "examples/cubic1d.toml")
    out = write_order_certificate(bound(p, 2), tmp_path / "c.json")
    doc = json.loads(Path(out).read_text())
    mach = doc["provenance"]["machine"]
    assert set(mach) == {"python", "numpy", "blas", "cpu"}
    assert verify_file(out, levels=("A", "B")).category == "proved"
    doc["provenance"]["machine"]["cpu"] = "another CPU"
    (tmp_path / "d.json").write_text(json.dumps(doc))
    assert verify_file(tmp_path / "d.json", levels=("A",)).category == "proved"
    doc["provenance"]["machine"] = "not an object"
    (tmp_path / "e.json").write_text(json.dumps(doc))
    assert verify_file(tmp_path / "e.json", levels=("A",)).category == "malformed"
