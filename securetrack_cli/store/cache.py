"""The slice cache: one file per sweep slice, named by its key, and per-slice locks.

A sweep (or an optimization's start grid) computes J over (p, q) one slice per (D, alpha);
each slice is stored under its key (``workflows.keys``) so a rerun, or another process
running at the same time, reads it instead of computing it again. Entries are checksummed
and written atomically; a per-slice flock makes one process compute a slice while the
others wait for it.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import UserError
from .common import as_umask_says, is_no_space, no_space_message, remove_leftovers

DEFAULT_CACHE_DIR = Path("results") / ".cache"
CACHE_ENV = "SECURETRACK_CACHE_DIR"


def resolve_cache_dir(option: str | os.PathLike | None) -> Path:
    """--cache-dir, else $SECURETRACK_CACHE_DIR, else results/.cache."""
    if option:
        directory = Path(option)
    else:
        env = os.environ.get(CACHE_ENV)
        directory = Path(env) if env else DEFAULT_CACHE_DIR
    # refuse a cache that can never be created before any work (not after the first slice)
    existing = directory
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise UserError(f"{directory}: cannot be the cache directory ({existing} is not a "
                        "directory); use --cache-dir or --no-cache")
    return directory


class SliceCache:
    """One file per sweep slice, named by the slice key; content = sha256 digest + .npy.

    Entries are written atomically (temporary name + rename), so concurrent writers of
    the same key and a kill at any moment leave either no entry or a whole one. A damaged
    entry (bad digest or unreadable) is reported through ``on_damaged`` and treated as a miss.
    """

    def __init__(self, directory: str | os.PathLike, on_damaged=None):
        self.directory = Path(directory)
        self.on_damaged = on_damaged

    def _path(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.npy"

    def has(self, key: str) -> bool:
        """Whether an entry exists (not read, not verified)."""
        return self._path(key).is_file()

    def get(self, key: str) -> np.ndarray | None:
        path = self._path(key)
        try:
            blob = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            self._damaged(path, f"unreadable ({exc.strerror})")
            return None
        digest, body = blob[:32], blob[32:]
        if len(blob) < 32 or hashlib.sha256(body).digest() != digest:
            self._damaged(path, "checksum mismatch")
            return None
        try:
            return np.load(io.BytesIO(body), allow_pickle=False)
        except (ValueError, OSError) as exc:
            self._damaged(path, f"unreadable ({exc})")
            return None

    def put(self, key: str, value: np.ndarray) -> None:
        """Store one slice atomically (temporary name + rename); a failed write leaves no
        entry and no temporary file behind (raises UserError, "no space" for a full disk)."""
        path = self._path(key)
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            remove_leftovers(path.parent, f".{key[:12]}.")  # of a run killed mid-put
            buf = io.BytesIO()
            np.save(buf, np.ascontiguousarray(value), allow_pickle=False)
            body = buf.getvalue()
            fd, tmp = tempfile.mkstemp(prefix=f".{key[:12]}.", suffix=".tmp", dir=path.parent)
            as_umask_says(fd)
            with os.fdopen(fd, "wb") as fh:
                fh.write(hashlib.sha256(body).digest())
                fh.write(body)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
            tmp = None
        except OSError as exc:
            if is_no_space(exc):
                raise UserError(no_space_message(path, exc, "; finished slices are kept in "
                                                 "the cache")) from None
            raise UserError(f"{self.directory}: cannot write the cache ({exc.strerror}); "
                            "use --cache-dir or --no-cache") from None
        finally:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)

    # ---- per-slice locks: one process computes a slice, others wait and read it

    def _lock_path(self, key: str) -> Path:
        return self.directory / key[:2] / f".{key}.lock"

    def try_lock(self, key: str) -> "SliceLock | None":
        """Take the advisory lock (fcntl.flock) of one slice without waiting: a SliceLock,
        or None when another live process holds it. The kernel drops a lock when its
        process dies, so a killed run never blocks another. Where no lock file can be made
        (read-only cache), a no-op lock: the put then reports the cache error."""
        return self._lock(key, blocking=False)

    def wait_unlocked(self, key: str) -> None:
        """Wait until no process holds the lock of this slice (then its entry is written,
        or its holder died)."""
        lock = self._lock(key, blocking=True)
        if lock is not None:
            lock.release()

    def _lock(self, key: str, blocking: bool) -> "SliceLock | None":
        path = self._lock_path(key)
        while True:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError:
                return SliceLock(None, -1)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
            except BlockingIOError:
                os.close(fd)
                return None
            except BaseException:
                os.close(fd)
                raise
            # the holder we waited for may have removed the file: lock the current one
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return SliceLock(path, fd)
            os.close(fd)

    def _damaged(self, path: Path, why: str) -> None:
        with contextlib.suppress(OSError):
            path.unlink()
        if self.on_damaged is not None:
            self.on_damaged(f"{path}: damaged cache entry ({why}); recomputing")


class SliceLock:
    """A held slice lock; :meth:`release` removes its file, then unlocks (in this order,
    so a waiter that wakes on the removed file sees it is stale and locks afresh)."""

    def __init__(self, path: Path | None, fd: int):
        self.path, self.fd = path, fd

    def release(self) -> None:
        if self.fd < 0:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self.fd)  # closing the last descriptor drops the flock
        self.fd = -1
