"""book/cache_key.py: what goes into the book's execution-cache key."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _module():
    spec = importlib.util.spec_from_file_location("book_cache_key", ROOT / "book" / "cache_key.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_files_skip_flock_and_bytecode_but_keep_data(tmp_path):
    ck = _module()
    (tmp_path / "valid").mkdir()
    (tmp_path / "valid" / "a.json").write_text("{}")
    (tmp_path / "lock.json").write_text("{}")
    (tmp_path / "lock.json.lock").write_text("")  # sosvv regenerate's flock file
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "x.pyc").write_bytes(b"\0")
    names = sorted(p.relative_to(tmp_path).as_posix() for p in ck._files(tmp_path))
    assert names == ["lock.json", "valid/a.json"]


def test_key_changes_with_data_not_with_the_flock_file(tmp_path, monkeypatch):
    ck = _module()
    for d in ck.DATA:
        (tmp_path / d).mkdir()
    (tmp_path / "certificates" / "lock.json").write_text("{}")
    (tmp_path / "pyproject.toml").write_text("")
    (tmp_path / "book").mkdir()
    monkeypatch.setattr(ck, "ROOT", tmp_path)
    k0 = ck.key()
    (tmp_path / "certificates" / "lock.json.lock").write_text("")
    assert ck.key() == k0
    (tmp_path / "certificates" / "lock.json").write_text('{"a": 1}')
    assert ck.key() != k0
