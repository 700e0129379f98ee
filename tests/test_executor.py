"""Batches of solves on an executor (sosvv.executor): a Dask LocalCluster of two
workers and the local process pool, on small problems solved for real (Clarabel).

Between two runs of one solve only ``provenance.created`` differs, so the
comparisons are of ``hashes.problem`` (what the lock file pins), of
``hashes.certificate`` (the certificate block: every Gram matrix) and of the
whole document without that timestamp.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from batch_faults import always_kill, hog, kill_worker_once
from sosvv import regenerate as regen
from sosvv.checker import verify_file
from sosvv.errors import UsageError
from sosvv.executor import (Batch, ExecutorSpec, Pool, Task, default_workers, parse_executor,
                            parse_size)

distributed = pytest.importorskip("distributed")

EX = Path(__file__).resolve().parent.parent / "examples"
ENTRIES = [  # (output, source, order, kind)
    ("valid/cubic1d-d2.json", "cubic1d.toml", 2, "bound"),
    ("valid/cubic1d-d3.json", "cubic1d.toml", 3, "bound"),
    ("valid/piecewise2-d3.json", "piecewise2.toml", 3, "bound"),
    ("valid/piecewise2-barrier-d2.json", "piecewise2.toml", 2, "barrier"),
    ("valid/piecewise2-lyapunov-d1.json", "piecewise2.toml", 1, "lyapunov"),
]


def _repo(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = "".join(f'[[certificate]]\noutput = "{out}"\nsource = "{EX / src}"\norder = {d}\n'
                   f'kind = "{kind}"\nsolver = "clarabel"\nsmall = true\nseconds = 1\n\n'
                   for out, src, d, kind in ENTRIES)
    (folder / "sources.toml").write_text(text)
    return folder / "sources.toml"


def _docs(manifest: Path) -> dict:
    return {out: json.loads((manifest.parent / out).read_text()) for out, *_ in ENTRIES}


def _pins(manifest: Path) -> dict:
    return json.loads((manifest.parent / "lock.json").read_text())["certificates"]


def _no_debris(manifest: Path) -> None:
    """No staging folder, no temporary file: nothing half-written is left behind."""
    left = [p.relative_to(manifest.parent) for p in manifest.parent.rglob("*")
            if p.name.startswith(".") or p.suffix == ".tmp"]
    assert left == []


def _without_timestamp(doc: dict) -> dict:
    doc = json.loads(json.dumps(doc))
    del doc["provenance"]["created"]
    return doc


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The reference: the batch on the local process pool of two workers."""
    manifest = _repo(tmp_path_factory.mktemp("local"))
    assert regen.regenerate(manifest, executor="local:2", quiet=True) == 0
    return manifest


def test_specs_and_sizes():
    assert parse_executor(None) == ExecutorSpec("local")
    assert parse_executor("local:3") == ExecutorSpec("local", 3)
    assert parse_executor("dask://node7:9000").address == "tcp://node7:9000"
    assert parse_executor("dask://node7").address == "tcp://node7:8786"
    assert parse_executor("dask-local:2") == ExecutorSpec("dask-local", 2)
    for bad in ("local:0", "slurm", "dask://", "local:x"):
        with pytest.raises(UsageError):
            parse_executor(bad)
    assert parse_size("8G") == parse_size("8GiB") == 8 << 30
    assert parse_size("8GB") == 8 * 10**9 and parse_size("512M") == 512 << 20
    for bad in ("8X", "", "-1G", "10"):
        with pytest.raises(UsageError):
            parse_size(bad)
    assert 1 <= default_workers(tasks=1) == 1
    assert default_workers(task_memory=1 << 60) == 1  # one worker if memory allows no more


def test_local_pool_batch_is_proved_and_pinned(local_run):
    docs, pins = _docs(local_run), _pins(local_run)
    for out, doc in docs.items():
        assert verify_file(local_run.parent / out).category == "proved"
        assert pins[out] == doc["hashes"]["problem"]
    _no_debris(local_run)


def test_dask_cluster_results_equal_the_local_pool_bit_for_bit(cluster, local_run, tmp_path,
                                                              capsys):
    manifest = _repo(tmp_path)
    address = cluster.scheduler_address.replace("tcp://", "dask://")
    assert regen.regenerate(manifest, executor=address) == 0
    err = capsys.readouterr().err
    assert "5/5 finished (5 done, 0 failed, 0 skipped)" in err and "2 workers" in err
    assert _pins(manifest) == _pins(local_run)
    mine, ref = _docs(manifest), _docs(local_run)
    for out in ref:
        assert mine[out]["hashes"] == ref[out]["hashes"]
        assert _without_timestamp(mine[out]) == _without_timestamp(ref[out])
    _no_debris(manifest)


@pytest.mark.parametrize("where", ["dask", "local"])
def test_worker_killed_mid_batch_the_task_is_retried(where, request, local_run, tmp_path,
                                                     capsys):
    """Dask reschedules the task of the dead worker; the local pool breaks and is
    replaced, the task resubmitted. Every entry ends proved and installed."""
    manifest = _repo(tmp_path / "repo")
    marker = tmp_path / "killed"
    victim = ENTRIES[1 if where == "dask" else 2][0]
    runner = functools.partial(kill_worker_once, str(marker), victim)
    executor = (request.getfixturevalue("cluster").scheduler_address if where == "dask"
                else "local:2")
    assert regen.regenerate(manifest, executor=executor, runner=runner, quiet=True) == 0
    assert marker.exists()  # a worker really died running the victim
    if where == "local":
        assert (f"{victim}: a worker process died while it ran; resubmitted on a fresh pool"
                in capsys.readouterr().err)
    assert _pins(manifest) == _pins(local_run)  # and every entry, the victim too, is installed
    assert all(verify_file(manifest.parent / out).category == "proved" for out, *_ in ENTRIES)
    _no_debris(manifest)


def test_a_task_whose_worker_always_dies_fails_alone(local_run, tmp_path, capsys):
    """Retries exhausted: that entry fails with a message naming it; the others are kept."""
    manifest = _repo(tmp_path / "repo")
    victim = ENTRIES[0][0]
    runner = functools.partial(always_kill, victim)
    assert regen.regenerate(manifest, executor="local:2", runner=runner, quiet=True,
                            retries=1) == 1
    err = capsys.readouterr().err
    assert f"{victim}: the worker process running it died 2 times" in err
    assert "left unchanged" in err
    pins = _pins(manifest)
    assert victim not in pins and not (manifest.parent / victim).exists()
    assert {out for out, *_ in ENTRIES[1:]} == set(pins)
    _no_debris(manifest)


def test_resumed_batch_skips_the_proved_and_pinned_entries(local_run, tmp_path, capsys):
    manifest = _repo(tmp_path)
    first = [out for out, *_ in ENTRIES[:3]]
    # the interrupted batch: only its first three entries were installed
    assert regen.regenerate(manifest, only=first, executor="local:2", quiet=True) == 0
    before = {out: (manifest.parent / out).read_bytes() for out in first}
    capsys.readouterr()
    assert regen.regenerate(manifest, executor="local:2", resume=True) == 0
    out_text = capsys.readouterr().out
    for out in first:
        assert f"{out}: already proved and pinned with this source's problem hash: " \
               "skipped (--resume)" in out_text
        assert (manifest.parent / out).read_bytes() == before[out]  # not re-solved
    assert "2 re-solved, 0 re-verified, 3 skipped, 0 failed" in out_text
    assert _pins(manifest) == _pins(local_run)
    # a pin that no longer matches is not skipped
    lock = json.loads((manifest.parent / "lock.json").read_text())
    lock["certificates"][first[0]] = "sha256:" + "0" * 64
    (manifest.parent / "lock.json").write_text(json.dumps(lock))
    # mark the file (provenance is in no hash), so that a re-solve shows even when it falls
    # in the same second as the first solve (provenance.created has 1 s resolution)
    f = manifest.parent / first[0]
    doc = json.loads(f.read_text())
    doc["provenance"]["created"] = "1970-01-01T00:00:00+00:00"
    f.write_text(json.dumps(doc))
    assert regen.regenerate(manifest, executor="local:1", resume=True, quiet=True) == 0
    assert _pins(manifest) == _pins(local_run)
    assert json.loads(f.read_text())["provenance"]["created"] != "1970-01-01T00:00:00+00:00"


def test_per_task_memory_limit_fails_that_task_alone(cluster, tmp_path):
    """On a Dask worker: the task in the forked child with RLIMIT_AS of 256M
    that needs 2G fails with a message naming the limit; the solve beside it
    (same limit) is proved."""
    problem = regen.load_source(str(EX / "cubic1d.toml"), Path("/"))
    entry = {"output": "x.json", "source": "cubic1d.toml", "order": 2}
    starved, fed = str(tmp_path / "starved.json"), str(tmp_path / "fed.json")
    tasks = [Task("starved", hog, (starved, 2 << 30), out=starved, memory_limit=256 << 20),
             Task("fed", regen._solve_task, (entry, problem, fed, "test"), out=fed)]
    with Pool(parse_executor(cluster.scheduler_address)) as pool:
        batch = Batch(pool, progress=False)
        for t in tasks:
            batch.submit(t)
        recs = {t.key: r for t, r in batch.results()}
    assert recs["starved"].status == "failed" and not Path(starved).exists()
    assert "ran out of memory under the per-task limit of 256M" in recs["starved"].error
    assert recs["fed"].status == "written" and recs["fed"].peak_mb > 10
    assert verify_file(fed).category == "proved"
    assert recs["fed"].problem_hash == json.loads(Path(fed).read_text())["hashes"]["problem"]


def test_cli_memory_limit_names_the_entry_and_the_limit(tmp_path, capsys):
    from sosvv.cli import main

    manifest = tmp_path / "sources.toml"  # vdp2 order 4: a Gram matrix of a few MB
    manifest.write_text(f'[[certificate]]\noutput = "valid/vdp2-d4.json"\n'
                        f'source = "{EX / "vdp2.toml"}"\norder = 4\n')
    rc = main(["regenerate", "--manifest", str(manifest), "--executor", "local:1",
               "--task-memory", "1M", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "valid/vdp2-d4.json: the solve ran out of memory under the per-task limit of 1M" \
        in err and "left unchanged" in err
    assert not (tmp_path / "valid" / "vdp2-d4.json").exists()
    _no_debris(manifest)
    assert main(["regenerate", "--manifest", str(manifest), "--executor", "inline",
                 "--task-memory", "1G"]) == 2
    assert main(["regenerate", "--manifest", str(manifest), "--executor", "bogus"]) == 2
    assert "--executor 'bogus'" in capsys.readouterr().err


def test_reproduce_on_the_cluster_checks_and_names_each_certificate(cluster, tmp_path):
    from sosvv.f16.reproduce import reproduce

    (row,) = reproduce([1], ["lqr"], [1], certificate_dir=tmp_path, monte_carlo_grid=2,
                       monte_carlo_step=5e-3, full_model_monte_carlo=False,
                       executor=cluster.scheduler_address)
    assert row.category == "proved" and row.certificate == str(tmp_path / "f16-case1-lqr-d1.json")
    assert row.peak_rss_mb > 10 and row.base_rss_mb > 10  # the forked child's own, on a worker
    assert verify_file(row.certificate).category == "proved"
    assert [p.name for p in tmp_path.iterdir()] == ["f16-case1-lqr-d1.json"]  # no staging left


def test_reproduce_resume_keeps_the_proved_certificate(tmp_path):
    from sosvv.f16.reproduce import reproduce

    kw = dict(certificate_dir=tmp_path, monte_carlo_grid=2, monte_carlo_step=5e-3,
              full_model_monte_carlo=False)
    (first,) = reproduce([1], ["lqr"], [1], **kw)
    cert = Path(first.certificate)
    before = cert.read_bytes()
    msgs = []
    (again,) = reproduce([1], ["lqr"], [1], resume=True, progress=msgs.append, **kw)
    assert any("already proved for this problem: skipped (--resume)" in m for m in msgs)
    assert cert.read_bytes() == before  # not solved again
    assert again.category == "proved" and again.certified_bound == first.certified_bound
    assert again.dual_bound == first.dual_bound and again.cpu_seconds is None
    assert "resumed" in again.note
    cert.write_text(before.decode().replace('"bound"', '"bound "', 1))  # no longer this problem
    (third,) = reproduce([1], ["lqr"], [1], resume=True, **kw)
    assert third.cpu_seconds is not None and "resumed" not in third.note


def test_a_pool_that_breaks_while_a_worker_starts_reruns_the_task(tmp_path):
    """Submitting to a local pool that broke underneath (its wake-up pipe already closed:
    OSError "handle is closed", seen when a worker died just before) counts as a broken
    pool: the pool is rebuilt and the task runs, uncharged, instead of the batch crashing."""
    from batch_faults import touch

    out = tmp_path / "a.txt"
    with Pool(parse_executor("local:1")) as pool:
        batch = Batch(pool, progress=False)
        real = pool.executor.submit
        calls = []

        def flaky(*a, **k):
            calls.append(1)
            if len(calls) == 1:
                raise OSError("handle is closed")
            return real(*a, **k)

        pool.executor.submit = flaky
        batch.submit(Task("a", touch, (str(out),), out=str(out)))
        recs = {t.key: r for t, r in batch.results()}
    assert recs["a"].status == "written" and recs["a"].attempts == 1, recs["a"]
    assert out.read_text() == "done" and len(calls) == 1  # the rerun went to the new pool
