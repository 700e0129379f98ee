"""Atomic, interruptible, transactional writes (issue 11, item 6).

* certificate and lock files are written to a unique temporary file in the
  same folder, fsynced and renamed: concurrent writers never fail, readers
  never see a torn file, a writer killed with SIGINT/SIGTERM at any moment
  leaves the old or the new file;
* ``regenerate`` replaces a certificate and its pin together, and only when
  the re-solved certificate is proved.

Subprocess timeouts (300 s) are hang guards, not speed assertions.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from sosvv import atomic
from sosvv import format as fmt
from sosvv import regenerate as regen
from sosvv.certificate import write_certificate
from sosvv.errors import OutputError

ROOT = Path(__file__).resolve().parents[1]
VALID = ROOT / "certificates" / "valid"
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")


def _doc(tag: str, size: int) -> dict:
    return {"tag": tag, "payload": [tag * 50] * (size // 50)}


_WRITER = """
import sys
from sosvv.certificate import write_certificate
path, tag, n, size = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
doc = {"tag": tag, "payload": [tag * 50] * (size // 50)}
print("ready", flush=True)
for _ in range(n):
    write_certificate(doc, path)
"""


def test_concurrent_writers_and_a_reader(tmp_path):
    """Two processes write one certificate path many times while this process
    reads it: no writer fails (the fixed '<target>.tmp' made 4 of 300 fail in
    os.replace) and no read is torn (1 286 of 1 424 were)."""
    target = tmp_path / "c.json"
    size = 200_000
    write_certificate(_doc("0", size), target)
    docs = {t: _doc(t, size) for t in "0AB"}
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(target), t, "150", str(size)],
                              env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for t in "AB"]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    reads, seen = 0, set()
    while any(p.poll() is None for p in procs) or reads < 50:
        d = json.loads(target.read_text(encoding="utf-8"))  # never torn
        assert d == docs[d["tag"]]
        seen.add(d["tag"])
        reads += 1
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    assert reads >= 50 and seen & {"A", "B"}
    assert [f.name for f in tmp_path.iterdir()] == ["c.json"]  # no temporary file left


# The interrupted children take SIGINT as an interactive run does (KeyboardInterrupt), even
# when this test runs in a background job that inherited SIGINT ignored (a shell without job
# control starts `cmd &` so, and Python keeps an ignored SIGINT ignored): else they never stop.
_DEFAULT_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"

_LOOP = _DEFAULT_SIGINT + """
import sys
from sosvv.certificate import write_certificate
path, size = sys.argv[1], int(sys.argv[2])
docs = [{"tag": t, "payload": [t * 50] * (size // 50)} for t in "AB"]
print("ready", flush=True)
i = 0
while True:
    write_certificate(docs[i % 2], path)
    i += 1
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_writer_leaves_a_whole_file(tmp_path, sig):
    """A writer interrupted at random points leaves the old or the new file."""
    target = tmp_path / "c.json"
    size = 500_000
    docs = {t: _doc(t, size) for t in "AB"}
    rng = random.Random(11 + int(sig))
    for _ in range(10):
        p = subprocess.Popen([sys.executable, "-c", _LOOP, str(target), str(size)], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert p.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.3))
        p.send_signal(sig)
        p.wait(timeout=300)
        if target.exists():
            d = json.loads(target.read_text(encoding="utf-8"))
            assert d == docs[d["tag"]]
    if sig == signal.SIGINT:  # KeyboardInterrupt runs the clean-up
        assert [f.name for f in tmp_path.iterdir()] == ["c.json"]


def test_write_bytes_atomic_cleans_up_after_a_failure(tmp_path, monkeypatch):
    target = tmp_path / "f.json"
    target.write_text("old")

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        atomic.write_text_atomic(target, "new")
    assert target.read_text() == "old" and [f.name for f in tmp_path.iterdir()] == ["f.json"]


# ------------------------------------------------------------------ regenerate


def _certificate(bound: str | None = None) -> dict:
    d = json.loads((VALID / "handmade-decay.json").read_text(encoding="utf-8"))
    if bound is not None:  # a different problem (claim): new problem hash
        d["problem"]["claim"]["bound"] = bound
    d["hashes"] = {"problem": fmt.sha256_of(d["problem"]),
                   "certificate": fmt.sha256_of(d["certificate"])}
    return d


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """A manifest with one entry whose committed certificate and pin exist."""
    (tmp_path / "valid").mkdir()
    manifest = tmp_path / "sources.toml"
    manifest.write_text('[[certificate]]\noutput = "valid/c.json"\nsource = "x.toml"\norder = 2\n')
    old = _certificate("1/10")  # true (worst cost 0.0338), proved
    (tmp_path / "valid" / "c.json").write_text(json.dumps(old))
    (tmp_path / "lock.json").write_text(json.dumps(
        {"certificates": {"valid/c.json": old["hashes"]["problem"]}}))
    monkeypatch.setattr(regen, "load_source", lambda source, root: None)
    return SimpleNamespace(root=tmp_path, manifest=manifest, old=old,
                           cert=tmp_path / "valid" / "c.json")


def _solving(doc):
    def solve(entry, problem, out, command):
        write_certificate(doc, out)
        return SimpleNamespace(empty=False, dual_bound=0.03)
    return solve


def _state(repo):
    return (json.loads(repo.cert.read_text()),
            json.loads((repo.root / "lock.json").read_text())["certificates"])


def test_regenerate_keeps_the_committed_pair_when_the_resolve_is_rejected(repo, monkeypatch,
                                                                         capsys):
    bad = _certificate("1/1000")  # false: the true worst cost is 0.0338 -> REJECTED
    monkeypatch.setattr(regen, "_solve_entry", _solving(bad))
    assert regen.regenerate(repo.manifest, quiet=True) == 1
    cert, pins = _state(repo)
    assert cert == repo.old and pins == {"valid/c.json": repo.old["hashes"]["problem"]}
    assert "left unchanged" in capsys.readouterr().err
    assert sorted(f.name for f in (repo.root / "valid").iterdir()) == ["c.json"]


def test_regenerate_installs_a_proved_certificate_and_its_pin(repo, monkeypatch):
    new = _certificate("1/20")
    monkeypatch.setattr(regen, "_solve_entry", _solving(new))
    assert regen.regenerate(repo.manifest, quiet=True) == 0
    cert, pins = _state(repo)
    assert cert == new and pins == {"valid/c.json": new["hashes"]["problem"]}
    assert sorted(f.name for f in (repo.root / "valid").iterdir()) == ["c.json"]


def test_regenerate_rolls_back_when_the_pin_cannot_be_written(repo, monkeypatch):
    """Failure injected between the certificate rename and the lock rename."""
    new = _certificate("1/20")
    monkeypatch.setattr(regen, "_solve_entry", _solving(new))
    real = atomic.replace_into

    def replace_into(tmp, path):
        if Path(path).name == "lock.json":
            raise OSError(28, "No space left on device")
        return real(tmp, path)

    monkeypatch.setattr(atomic, "replace_into", replace_into)
    with pytest.raises(OutputError, match="cannot write the lock file"):
        regen.regenerate(repo.manifest, quiet=True)
    cert, pins = _state(repo)
    assert cert == repo.old and pins == {"valid/c.json": repo.old["hashes"]["problem"]}
    assert sorted(f.name for f in repo.root.iterdir()) == ["lock.json", "lock.json.lock",
                                                           "sources.toml", "valid"]
    assert sorted(f.name for f in (repo.root / "valid").iterdir()) == ["c.json"]


def test_regenerate_solver_failure_leaves_no_temporary_file(repo, monkeypatch):
    def fail(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(regen, "_solve_entry", fail)
    with pytest.raises(KeyboardInterrupt):
        regen.regenerate(repo.manifest, quiet=True)
    assert _state(repo)[0] == repo.old
    assert sorted(f.name for f in (repo.root / "valid").iterdir()) == ["c.json"]


_INSTALLER = _DEFAULT_SIGINT + """
import json, sys
from pathlib import Path
from sosvv.regenerate import _install
from sosvv.atomic import temp_path_for
root = Path(sys.argv[1])
manifest, out = root / "sources.toml", root / "valid" / "c.json"
print("ready", flush=True)
i = 0
while True:
    doc = {"hashes": {"problem": f"sha256:{i}"}, "payload": ["x" * 100] * 20000}
    cand = temp_path_for(out)
    cand.write_text(json.dumps(doc))
    _install(manifest, cand, out, "valid/c.json", f"sha256:{i}")
    i += 1
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_certificate_and_pin_survive_signals_together(repo, sig):
    """SIGINT/SIGTERM at random points of a loop of installs: afterwards the
    certificate's problem hash always equals its pin (today a SIGINT between
    the certificate write and the pin update left a stale pin)."""
    rng = random.Random(7 + int(sig))
    for _ in range(15):
        p = subprocess.Popen([sys.executable, "-c", _INSTALLER, str(repo.root)], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert p.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.25))
        p.send_signal(sig)
        p.wait(timeout=300)
        cert, pins = _state(repo)
        assert cert["hashes"]["problem"] == pins["valid/c.json"]


_PINNER = """
import sys
from pathlib import Path
from sosvv.regenerate import _write_pin
manifest, tag, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
for i in range(n):
    _write_pin(manifest, f"{tag}{i}.json", f"sha256:{tag}{i}")
"""


def test_concurrent_pin_writers_lose_no_pin(repo):
    procs = [subprocess.Popen([sys.executable, "-c", _PINNER, str(repo.manifest), t, "60"],
                              env=ENV, stderr=subprocess.PIPE, text=True) for t in "ab"]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    pins = _state(repo)[1]
    assert {f"{t}{i}.json" for t in "ab" for i in range(60)} <= set(pins)
    assert pins["valid/c.json"] == repo.old["hashes"]["problem"]
