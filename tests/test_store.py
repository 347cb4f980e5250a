"""Unit tests of securetrack_cli.store: atomic HDF5 writes, checksums, the slice cache."""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from securetrack_cli.errors import UserError
from securetrack_cli.store.cache import CACHE_ENV, SliceCache, resolve_cache_dir
from securetrack_cli.data.provenance import ResultFile
from securetrack_cli.store.common import (array_sha256, atomic_h5, open_result, read_checked,
                                          verify_file, write_dataset)

PROV = ResultFile(None, "0.2.0", "2026-01-01T00:00:00+00:00", "name: t\n", "c" * 64,
                  "p" * 64, ())
KEY = "ab" + "0" * 62


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


# --------------------------------------------------------------------------- atomic_h5


def test_atomic_h5_writes_provenance_and_leaves_no_temp(tmp_path):
    target = tmp_path / "out.h5"
    with atomic_h5(target, PROV) as f:
        write_dataset(f, "x", np.arange(3.0))
    assert leftovers(tmp_path) == []
    with h5py.File(target, "r") as f:
        assert f.attrs["config"] == "name: t\n"
        assert f.attrs["config_sha256"] == "c" * 64
        assert f.attrs["physics_sha256"] == "p" * 64
        assert f.attrs["securetrack_version"] == "0.2.0"
        assert f.attrs["created"] == "2026-01-01T00:00:00+00:00"
        np.testing.assert_array_equal(f["x"][()], np.arange(3.0))


def test_atomic_h5_error_keeps_old_file_and_removes_temp(tmp_path):
    target = tmp_path / "out.h5"
    target.write_bytes(b"the old, good file")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_h5(target, PROV) as f:
            write_dataset(f, "x", np.arange(3.0))
            assert leftovers(tmp_path), "expected the data to go to a temporary file"
            raise RuntimeError("boom")
    assert target.read_bytes() == b"the old, good file"
    assert leftovers(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


def test_atomic_h5_keyboard_interrupt_removes_temp(tmp_path):
    target = tmp_path / "out.h5"
    with pytest.raises(KeyboardInterrupt):
        with atomic_h5(target, PROV):
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_atomic_h5_creates_directories(tmp_path):
    target = tmp_path / "a" / "b" / "out.h5"
    with atomic_h5(target, PROV) as f:
        write_dataset(f, "x", np.zeros(2))
    assert target.is_file()


def test_atomic_h5_refuses_directory_target(tmp_path):
    (tmp_path / "out.h5").mkdir()
    with pytest.raises(UserError, match="is a directory"):
        with atomic_h5(tmp_path / "out.h5", PROV):
            pytest.fail("must not get here")
    assert leftovers(tmp_path) == []


def test_atomic_h5_directory_under_regular_file(tmp_path):
    (tmp_path / "plain").write_text("x")
    with pytest.raises(UserError, match="cannot create output directory"):
        with atomic_h5(tmp_path / "plain" / "sub" / "out.h5", PROV):
            pytest.fail("must not get here")


# --------------------------------------------------------------------------- checksums


def test_array_sha256_covers_dtype_shape_and_bytes():
    a = np.arange(6.0)
    assert array_sha256(a) == array_sha256(a.copy())
    assert array_sha256(a) != array_sha256(a.reshape(2, 3))
    assert array_sha256(a) != array_sha256(a.astype(np.float32))
    b = a.copy()
    b[3] = np.nextafter(b[3], 10)
    assert array_sha256(a) != array_sha256(b)


def test_read_checked_detects_changed_values(tmp_path):
    path = tmp_path / "f.h5"
    with h5py.File(path, "w") as f:
        write_dataset(f, "x", np.arange(4.0))
        write_dataset(f, "y", np.arange(4.0))
        f["y"][1] = 99.0  # data changed behind the checksum's back
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(read_checked(f["x"], path), np.arange(4.0))
        with pytest.raises(UserError, match="/y: checksum mismatch"):
            read_checked(f["y"], path)


def test_open_result_rejects_foreign_hdf5(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(UserError, match="not a securetrack file"):
        with open_result(path):
            pass


def test_verify_file_lists_datasets(tmp_path):
    path = tmp_path / "f.h5"
    with atomic_h5(path, PROV) as f:
        g = f.create_group("sweep")
        write_dataset(g, "a", np.arange(3.0))
        write_dataset(g, "b", np.ones((2, 2)), chunks=(1, 2))
    assert sorted(verify_file(path)) == ["/sweep/a", "/sweep/b"]


# --------------------------------------------------------------------------- SliceCache


def test_slice_cache_round_trip(tmp_path):
    cache = SliceCache(tmp_path / "cache")
    value = np.array([[np.nan, 1.5], [np.inf, 2.0]])
    assert cache.get(KEY) is None  # miss on an empty (absent) directory
    cache.put(KEY, value)
    got = cache.get(KEY)
    assert got.dtype == np.float64 and got.shape == (2, 2)
    np.testing.assert_array_equal(got, value)  # NaN == NaN here
    files = [p for p in (tmp_path / "cache").rglob("*") if p.is_file()]
    assert [p.name for p in files] == [f"{KEY}.npy"]  # no temporary left behind


def test_slice_cache_overwrite(tmp_path):
    cache = SliceCache(tmp_path)
    cache.put(KEY, np.zeros((2, 2)))
    cache.put(KEY, np.ones((2, 2)))
    np.testing.assert_array_equal(cache.get(KEY), np.ones((2, 2)))


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "flip_digest"])
def test_slice_cache_damaged_entry_is_miss_and_reported(tmp_path, damage):
    messages: list[str] = []
    cache = SliceCache(tmp_path, on_damaged=messages.append)
    cache.put(KEY, np.arange(12.0).reshape(3, 4))
    (entry,) = [p for p in tmp_path.rglob("*.npy")]
    blob = bytearray(entry.read_bytes())
    if damage == "truncate":
        blob = blob[: len(blob) // 2]
    elif damage == "flip":
        blob[-5] ^= 0x01
    elif damage == "empty":
        blob = bytearray()
    else:
        blob[0] ^= 0xFF
    entry.write_bytes(bytes(blob))
    assert cache.get(KEY) is None
    assert len(messages) == 1
    assert str(entry) in messages[0] and "damaged cache entry" in messages[0]
    assert not entry.exists()  # dropped, so the recomputed value can replace it
    cache.put(KEY, np.ones((3, 4)))
    np.testing.assert_array_equal(cache.get(KEY), np.ones((3, 4)))
    assert len(messages) == 1


def test_slice_cache_refuses_pickles(tmp_path):
    """A valid digest over a pickled object array is still refused (allow_pickle=False)."""
    import hashlib
    import io

    messages: list[str] = []
    cache = SliceCache(tmp_path, on_damaged=messages.append)
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    body = buf.getvalue()
    path = tmp_path / KEY[:2] / f"{KEY}.npy"
    path.parent.mkdir(parents=True)
    path.write_bytes(hashlib.sha256(body).digest() + body)
    assert cache.get(KEY) is None
    assert len(messages) == 1


def test_slice_cache_unwritable_is_user_error(tmp_path):
    (tmp_path / "file").write_text("x")
    cache = SliceCache(tmp_path / "file" / "cache")
    with pytest.raises(UserError, match="cannot write the cache"):
        cache.put(KEY, np.zeros(2))


def test_resolve_cache_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert resolve_cache_dir(None) == Path("results") / ".cache"
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "env"))
    assert resolve_cache_dir(None) == tmp_path / "env"
    assert resolve_cache_dir(tmp_path / "opt") == tmp_path / "opt"
    monkeypatch.setenv(CACHE_ENV, "")
    assert resolve_cache_dir(None) == Path("results") / ".cache"


def test_h5py_runtime_errors_are_user_errors(tmp_path, monkeypatch):
    """Damaged metadata can make h5py raise RuntimeError (e.g. 'bad heap free list')."""
    path = tmp_path / "f.h5"
    with atomic_h5(path, PROV) as f:
        write_dataset(f.create_group("sweep"), "a", np.arange(3.0))

    def broken(self, name):
        raise RuntimeError("Unable to synchronously check link existence (bad heap free list)")

    monkeypatch.setattr(h5py.Group, "__contains__", broken)
    with pytest.raises(UserError, match="damaged securetrack file"):
        with open_result(path):
            pass


def test_read_checked_maps_runtime_error(tmp_path):
    class Broken:
        name = "/sweep/J"
        attrs = {"sha256": "0" * 64}

        def __getitem__(self, key):
            raise RuntimeError("Can't synchronously read data")

    with pytest.raises(UserError, match="/sweep/J: damaged data"):
        read_checked(Broken(), tmp_path / "f.h5")


# --------------------------------------------------------------------------- slice locks


def test_slice_lock_excludes_other_holders_and_leaves_no_file(tmp_path):
    """flock locks belong to an open file description: a second SliceCache in this same
    process is a different holder, as another process would be."""
    a, b = SliceCache(tmp_path), SliceCache(tmp_path)
    key = "ab" + "0" * 62
    held = a.try_lock(key)
    assert held is not None
    lock_file = tmp_path / "ab" / f".{key}.lock"
    assert lock_file.exists()
    assert b.try_lock(key) is None
    assert b.try_lock("cd" + "0" * 62) is not None  # other slices are free
    held.release()
    assert not lock_file.exists()
    again = b.try_lock(key)
    assert again is not None
    again.release()


def test_a_waiter_on_a_removed_lock_file_locks_the_current_one(tmp_path):
    """The holder removes the file before unlocking; a waiter that wakes up holding the old
    inode must not believe it holds the lock (else two processes compute the slice)."""
    import threading

    a, b, c = (SliceCache(tmp_path) for _ in range(3))
    key = "ef" + "0" * 62
    first = a.try_lock(key)
    got = []

    def waiter():
        lock = b._lock(key, blocking=True)
        got.append(lock)

    t = threading.Thread(target=waiter)
    t.start()
    t.join(0.2)
    assert t.is_alive()  # waiting for the holder
    first.release()
    t.join(10)
    assert not t.is_alive() and got and got[0] is not None
    # the waiter holds the current file's lock: nobody else gets it
    assert (tmp_path / "ef" / f".{key}.lock").exists()
    assert c.try_lock(key) is None
    got[0].release()


def test_an_unwritable_cache_gives_a_no_op_lock(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    lock = SliceCache(blocker / "cache").try_lock("ab" + "0" * 62)
    assert lock is not None  # the cache write then reports the error in one line
    lock.release()
    with pytest.raises(UserError, match="cannot write the cache"):
        SliceCache(blocker / "cache").put("ab" + "0" * 62, np.zeros((2, 2)))


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_files_and_cache_entries_take_the_umask_and_a_replace_is_said(tmp_path, capsys, umask):
    from securetrack_cli.cli.console import save_result
    from securetrack_cli.data.provenance import result_info
    from securetrack_cli.data.sweep import SweepData
    from securetrack_cli.scenario.load import default_scenario

    one = np.ones((1, 1))
    data = SweepData(info=result_info(default_scenario(), "sweep"), alpha=np.array([0.5]),
                     wait=np.array([0]), p=np.array([0.5]), q=np.array([0.5]),
                     J=np.ones((1, 1, 1, 1)), p_star=0.5 * one, q_star=0.5 * one,
                     J_star=one, tol=1e-9, max_iter=10)
    old = os.umask(umask)
    try:
        save_result(data, tmp_path / "s.h5")
        assert capsys.readouterr().err == ""
        save_result(data, tmp_path / "s.h5")
        assert capsys.readouterr().err.strip() == f"{tmp_path / 's.h5'}: replaced the file that was there"
        cache = SliceCache(tmp_path / "cache")
        cache.put("ab" * 32, np.arange(3.0))
        entries = [p for p in (tmp_path / "cache").rglob("*") if p.is_file()
                   and not p.name.endswith(".lock")]
    finally:
        os.umask(old)
    assert (tmp_path / "s.h5").stat().st_mode & 0o777 == 0o666 & ~umask
    assert entries and all(p.stat().st_mode & 0o777 == 0o666 & ~umask for p in entries)
