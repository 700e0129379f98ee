"""sosvv verify in a user's CI: JUnit output, the GitHub Action's steps, the pre-commit hook
and the documented install lines, each run here as the CI system would run it."""

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
VALID = ROOT / "certificates" / "valid"
INVALID = ROOT / "certificates" / "invalid"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}


def _pinned_folder(tmp_path, names=("cubic1d-d3.json", "handmade-decay.json")):
    d = tmp_path / "certs"
    d.mkdir()
    pins = {}
    for n in names:
        shutil.copy(VALID / n, d / n)
        pins[n] = json.loads((d / n).read_text())["hashes"]["problem"]
    (tmp_path / "lock.json").write_text(json.dumps({"certificates": {f"certs/{k}": v
                                                                     for k, v in pins.items()}}))
    return d, tmp_path / "lock.json"


def test_junit_report_has_one_case_per_file_with_failures_and_errors(tmp_path):
    from sosvv.checker.cli import main

    out = tmp_path / "report.xml"
    files = [VALID / "cubic1d-d3.json", INVALID / "rejected--coverage-vdp2-region-typo.json",
             INVALID / "malformed--nan.json"]
    assert main([*map(str, files), "--junit", str(out)]) == 2
    suite = ET.parse(out).getroot().find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("3", "1", "1")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert set(cases) == {str(f) for f in files}
    assert cases[str(files[0])].find("failure") is None
    fail = cases[str(files[1])].find("failure")
    assert fail.get("type") == "rejected" and "coverage" in fail.get("message")
    assert cases[str(files[2])].find("error").get("type") == "malformed"


def test_junit_escapes_control_characters_from_files(tmp_path):
    from sosvv.checker.cli import main

    bad = INVALID / "rejected--forged-level-line-in-names.json"
    out = tmp_path / "r.xml"
    main([str(bad), "--junit", str(out)])
    text = out.read_text()
    assert "\x1b" not in text
    ET.parse(out)  # well-formed XML 1.0


def test_ci_script_passes_on_a_pinned_folder_and_fails_on_a_bad_file(tmp_path):
    d, lock = _pinned_folder(tmp_path)
    env = {**ENV, "SOSVV_PATHS": str(d), "SOSVV_LOCK": str(lock),
           "SOSVV_JUNIT": str(tmp_path / "j.xml"), "PATH": os.environ["PATH"]}
    script = ROOT / "ci" / "sosvv-verify.sh"
    r = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert ET.parse(tmp_path / "j.xml").getroot().find("testsuite").get("failures") == "0"
    shutil.copy(INVALID / "rejected--gamma-lowered.json", d / "new.json")
    r = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "new.json" in r.stdout


def test_github_action_steps_run_as_documented(tmp_path):
    """The composite action's own steps: its install line (dry run: nothing is replaced in
    this environment) and its verify step with the action's default inputs."""
    act = yaml.safe_load((ROOT / "action.yml").read_text())
    assert act["runs"]["using"] == "composite"
    steps = act["runs"]["steps"]
    runs = [s for s in steps if "run" in s]
    assert len(runs) == 2 and all(s["shell"] == "bash" for s in runs)
    install = runs[0]["run"].replace("${{ github.action_path }}", str(ROOT))
    install = install.replace("pip install", "pip install --dry-run --no-deps --no-build-isolation")
    r = subprocess.run(["bash", "-c", install], env=ENV, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    d, lock = _pinned_folder(tmp_path)
    inputs = {k: v.get("default", "") for k, v in act["inputs"].items()}
    inputs.update(paths=str(d), lock=str(lock))
    env = dict(ENV)
    for k, v in runs[1]["env"].items():
        key = re.fullmatch(r"\$\{\{ inputs\.([\w-]+) \}\}", v).group(1)
        env[k] = inputs[key]
    cmd = runs[1]["run"].replace("${{ github.action_path }}", str(ROOT))
    r = subprocess.run(["bash", "-c", cmd], env=env, capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / inputs["junit"]).exists()


def test_pre_commit_hook_checks_the_files_a_commit_touches(tmp_path):
    (hook,) = yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())
    assert hook["id"] == "sosvv-verify" and hook["language"] == "python"
    inc, exc = re.compile(hook["files"]), re.compile(hook["exclude"])
    tracked = subprocess.run(["git", "ls-files", "certificates"], cwd=ROOT, capture_output=True,
                             text=True).stdout.split()
    chosen = [f for f in tracked if inc.search(f) and not exc.search(f)]
    assert "certificates/lock.json" not in chosen and chosen
    assert not any(f.startswith("certificates/invalid/") for f in chosen)
    entry = shlex.split(hook["entry"])
    assert entry[0] == "sosvv"
    run = [sys.executable, "-c", "import sys; from sosvv.cli import main; sys.exit(main())"]
    small = [f for f in chosen if (ROOT / f).stat().st_size < 12_000][:3]
    r = subprocess.run(run + entry[1:] + small, cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(run + entry[1:] + ["certificates/invalid/rejected--gamma-lowered.json"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1


@pytest.mark.slow
def test_install_from_a_git_url_resolves(tmp_path):
    """The README's install-from-git line, with this checkout as the git URL."""
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run", "--no-deps",
                        "--quiet", f"sosvv @ git+file://localhost{ROOT}"], env=ENV, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
