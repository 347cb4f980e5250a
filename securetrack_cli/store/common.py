"""The ground every securetrack result file stands on: provenance, atomic writes, checksums.

Every result file carries root attributes ``securetrack_version``, ``created`` (ISO 8601),
``config`` (the full resolved config as YAML), ``config_sha256`` and ``physics_sha256``.
Every dataset carries a ``sha256`` attribute over its bytes (and chunked ones HDF5's
fletcher32 filter), so a damaged file is detected, not just "opened".
Files are written to a temporary name beside the target and renamed into place only when
complete: a good file is never replaced by a half-written one.

This module writes that frame (:func:`atomic_h5`, :func:`write_dataset`) and opens and
checks it (:func:`open_result`, :func:`read_checked`, :func:`require_group`,
:func:`verify_file`); the layout of each group lives beside it, its writer and its reader
side by side: ``/sweep`` in :mod:`.sweep`, ``/optimize`` (with ``/optimize/robust``) in
:mod:`.optimize`, ``/simulate`` in :mod:`.simulate`, ``/detect`` in :mod:`.detect`;
:mod:`.files` saves and reads whole files. The slice cache is :mod:`.cache`.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import stat
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from ..data.provenance import ResultFile
from ..errors import UserError

SWEEP_GROUP = "sweep"
SIMULATE_GROUP = "simulate"
OPTIMIZE_GROUP = "optimize"
DETECT_GROUP = "detect"
STUDY_GROUP = "study"
GAME_GROUP = "game"
STEALTH_GROUP = "stealth"


# --------------------------------------------------------------------------- writing


def prepare_directory(directory: str | os.PathLike) -> Path:
    """Create an output directory and prove it writable by creating a file in it (raises
    UserError): os.access says yes to root even where nothing can be created (/proc,
    read-only mounts, chattr +i). Cheap: call it before long work."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise UserError(f"{directory}: exists and is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{directory}: cannot create output directory "
                        f"({exc.strerror or exc})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".securetrack-probe.", suffix=".tmp", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"{directory}: output directory is not writable "
                        f"({exc.strerror or exc})") from None
    return directory


def prepare_output(path: str | os.PathLike) -> Path:
    """Check that the output file ``path`` can be written (see :func:`prepare_directory`);
    returns its directory."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not an output file")
    return prepare_directory(path.parent if str(path.parent) else Path("."))


#: errno values that mean "the disk (or this process's file-size limit or quota) is full".
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)})


def is_no_space(exc: BaseException) -> bool:
    """Whether an OSError says the disk, the quota or the file-size limit is full."""
    return isinstance(exc, OSError) and exc.errno in NO_SPACE_ERRNOS


def no_space_message(path: str | os.PathLike, exc: OSError, kept: str = "") -> str:
    """The one line for a full disk / quota / file-size limit while writing ``path``."""
    return (f"{path}: no space left to write it ({exc.strerror or exc}: disk full, quota or "
            f"file-size limit reached){kept}; free some space and rerun")


def user_mode() -> int:
    """The mode a file created now gets from the process's umask (0o666 & ~umask): what
    ``open()`` would give it. Read from /proc on Linux (threads may be writing: the umask is
    never changed); elsewhere the umask is set and restored once."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def as_umask_says(fd: int) -> None:
    """Give a temporary file made by ``tempfile.mkstemp`` (mode 0600) the mode the umask
    gives an ordinary new file, before it is renamed into place."""
    os.fchmod(fd, user_mode())


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


#: When this run started (see :func:`begin_run`): temporary files of our own naming older
#: than this, and not locked by a live writer, are leftovers of a killed run.
RUN_STARTED = time.time()


def begin_run() -> None:
    """Mark the start of a run (a command that writes results) in this process."""
    global RUN_STARTED
    RUN_STARTED = time.time()
_TMP_RANDOM = r"[a-z0-9_]{8}"  # tempfile.mkstemp's random part


def remove_leftovers(directory: Path, prefix: str) -> list[Path]:
    """Delete ``<prefix><8 random chars>.tmp`` files in ``directory`` (this tool's temporary
    names) that are older than this run and not locked by a live writer (writers hold an
    flock on theirs, released by the kernel when they die); returns what was removed."""
    pattern = re.compile(re.escape(prefix) + _TMP_RANDOM + r"\.tmp")
    removed = []
    try:
        names = [n for n in os.listdir(directory) if pattern.fullmatch(n)]
    except OSError:
        return removed
    for name in names:
        leftover = directory / name
        try:
            fd = os.open(leftover, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_mtime >= RUN_STARTED:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # a live writer holds it
            with contextlib.suppress(OSError):
                os.unlink(leftover)
                removed.append(leftover)
        finally:
            os.close(fd)
    return removed


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike, info: ResultFile) -> Iterator[h5py.File]:
    """Build a new HDF5 file in memory, write its bytes to a temporary name beside ``path``
    and rename it into place on success; delete the temporary on any error. The root
    provenance attributes are ``info``'s (version, created, config and its hashes),
    written first. Temporary files of this path left by a
    killed run are removed first (:func:`remove_leftovers`).

    The file is built with h5py's in-memory ``core`` driver: libhdf5 itself never writes
    to disk, so a full disk or a file-size limit is an ordinary OSError of our own write
    (reported as one "no space" line, a file already at ``path`` untouched), never a
    libhdf5 write failure, which leaves its file object unclosable and has crashed the
    process.
    """
    path = Path(path)
    directory = prepare_output(path)
    remove_leftovers(directory, f".{path.name}.")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # ours until renamed: no other run removes it
        as_umask_says(fd)
        with h5py.File(f"{tmp}.mem", "w", driver="core", backing_store=False) as f:
            f.attrs["securetrack_version"] = info.version
            f.attrs["created"] = info.created
            f.attrs["config"] = info.config_yaml
            f.attrs["config_sha256"] = info.config_sha256
            f.attrs["physics_sha256"] = info.physics_sha256
            yield f
            f.flush()
            image = f.id.get_file_image()
        try:
            _write_all(fd, image)
            os.fsync(fd)
        except OSError as exc:
            if is_no_space(exc):
                raise UserError(no_space_message(path, exc)) from None
            raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None
        finally:
            os.close(fd)
            fd = -1
        os.replace(tmp, path)
    except BaseException:
        if fd >= 0:
            with contextlib.suppress(OSError):
                os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def file_words(info: ResultFile | None):
    """The :class:`~securetrack_cli.model.naming.Names` a file's attributes and coordinates
    are written in: the scenario's (``info.names``), or neutral words (S1, S2, axes x, y,
    z, no unit) for a result whose scenario's words are not known."""
    from ..model.naming import Names

    if info is not None and info.names is not None:
        return info.names
    return Names(sensors=("S1", "S2"), states=("x", "y", "z"), units=("", "", ""),
                 vehicle="", paper=False)


def transition_name(words, i: int, j: int) -> str:
    """'P(GPS -> camera)': the switch from selectable sensor i to j, in plain ASCII."""
    return f"P({words.sensor_word(i)} -> {words.sensor_word(j)})"


def array_sha256(arr: np.ndarray) -> str:
    """sha256 over dtype, shape and C-order bytes."""
    arr = np.ascontiguousarray(arr)
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def write_dataset(group: h5py.Group, name: str, data: np.ndarray, *,
                  chunks: tuple[int, ...] | bool | None = None, compress: bool = True,
                  **attrs) -> h5py.Dataset:
    """Create a dataset with a sha256 attribute; chunked ones get fletcher32 and, unless
    ``compress`` is False, gzip + shuffle."""
    data = np.asarray(data)
    kw = {}
    if chunks is not None and data.size > 0:
        kw = dict(chunks=chunks, fletcher32=True)
        if compress:
            kw.update(compression="gzip", compression_opts=4, shuffle=True)
    ds = group.create_dataset(name, data=data, **kw)
    ds.attrs["sha256"] = array_sha256(data)
    for key, val in attrs.items():
        ds.attrs[key] = val
    return ds


# --------------------------------------------------------------------------- reading


def require_physics(info: ResultFile, physics_sha256: str, remedy: str) -> None:
    """UserError unless the file was made with this physics (the config's hash); a file
    without a recorded hash passes. ``remedy``: what to rerun ("rerun the sweep")."""
    if info.physics_sha256 and info.physics_sha256 != physics_sha256:
        raise UserError(f"{info.path}: made with another model or noise than the config "
                        f"(physics hashes differ); {remedy} or pass the matching config")


@contextlib.contextmanager
def open_result(path: str | os.PathLike) -> Iterator[tuple[h5py.File, ResultFile]]:
    """Open a securetrack file for reading, with clear errors for anything else."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not an HDF5 file")
    try:
        is_h5 = h5py.is_hdf5(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    if not is_h5:
        raise UserError(f"{path}: not an HDF5 file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: damaged HDF5 file ({exc})") from None
    try:
        attrs = f.attrs
        needed = ("securetrack_version", "created", "config", "config_sha256")
        missing = [k for k in needed if k not in attrs]
        groups = tuple(k for k in (SWEEP_GROUP, SIMULATE_GROUP, OPTIMIZE_GROUP, DETECT_GROUP,
                                   STUDY_GROUP, GAME_GROUP,
                                   STEALTH_GROUP) if k in f)
        if missing or not groups:
            raise UserError(f"{path}: not a securetrack file (no securetrack provenance or "
                            "/sweep, /simulate, /optimize, /detect, /study, /game or "
                            "/stealth group)")
        info = ResultFile(path, as_text(attrs["securetrack_version"]),
                          as_text(attrs["created"]), as_text(attrs["config"]),
                          as_text(attrs["config_sha256"]),
                          as_text(attrs.get("physics_sha256", "")), groups)
        yield f, info
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:  # h5py: damaged
        raise UserError(f"{path}: damaged securetrack file ({exc})") from None
    finally:
        f.close()


#: Seconds a child that reads a file first may take before it is given up on (then the
#: file is read in this process without that check).
PROBE_TIMEOUT = 120.0


def probe_readable(path: str | os.PathLike) -> None:
    """Read all of ``path`` (every attribute and dataset) in a forked child process first,
    and raise UserError if that crashes: some damaged metadata bytes make libhdf5 itself
    segfault, which no Python code can catch in the process it happens in. Python errors in
    the child are ignored (this process then reports them as usual); only a child killed by
    a signal counts. A no-op where os.fork is missing or the file does not exist.
    """
    path = Path(path)
    if not hasattr(os, "fork") or not path.is_file():
        return
    pid = os.fork()
    if pid == 0:  # the child: read everything, report nothing, never return
        try:
            import faulthandler

            faulthandler.disable()  # its crash is reported by the parent, in one line
            _read_everything(path)
        finally:
            os._exit(0)
    deadline = time.monotonic() + PROBE_TIMEOUT
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            with contextlib.suppress(OSError):
                os.kill(pid, 9)
            os.waitpid(pid, 0)
            return
        time.sleep(0.002)
    if os.WIFSIGNALED(status):
        import signal

        sig = signal.Signals(os.WTERMSIG(status)).name
        raise UserError(f"{path}: damaged HDF5 file (reading it crashed the HDF5 library "
                        f"with {sig}); it cannot be used: recreate it")


def _read_everything(path: Path) -> None:
    try:
        with h5py.File(path, "r") as f:
            dict(f.attrs)

            def visit(_name, obj):
                dict(obj.attrs)
                if isinstance(obj, h5py.Dataset):
                    obj[()]

            f.visititems(visit)
    except Exception:  # noqa: BLE001 - the parent reports Python-level damage itself
        pass


def as_text(value) -> str:
    """An HDF5 string attribute or element as str (h5py may give bytes)."""
    return value.decode() if isinstance(value, bytes) else str(value)


def require_group(f: h5py.File, path: Path, name: str, what: str) -> h5py.Group:
    """The group ``name`` of a result file, or one UserError: not a ``what`` file."""
    g = f.get(name)
    if not isinstance(g, h5py.Group):
        raise UserError(f"{path}: not {what} (no /{name} group)")
    return g


def require_members(g: h5py.Group, path: Path, datasets=(), attrs=(), groups=()) -> None:
    """One UserError naming what ``g`` lacks of its datasets, attributes and subgroups."""
    missing = [n for n in datasets if not isinstance(g.get(n), h5py.Dataset)]
    missing += [n for n in groups if not isinstance(g.get(n), h5py.Group)]
    missing += [n for n in attrs if n not in g.attrs]
    if missing:
        raise UserError(f"{path}: {g.name} is incomplete (missing {', '.join(missing)})")


def read_all(g: h5py.Group, names, path: Path) -> dict[str, np.ndarray]:
    """The named datasets of ``g``, each read and verified (:func:`read_checked`)."""
    return {n: read_checked(g[n], path) for n in names}


def read_checked(ds: h5py.Dataset, path: Path) -> np.ndarray:
    """Read a dataset and verify its sha256 attribute (and fletcher32 via HDF5)."""
    try:
        data = ds[()]
    except (OSError, RuntimeError) as exc:
        raise UserError(f"{path}: {ds.name}: damaged data ({exc})") from None
    want = ds.attrs.get("sha256")
    if want is None:
        raise UserError(f"{path}: {ds.name}: no checksum: not written by securetrack")
    if array_sha256(np.asarray(data)) != as_text(want):
        raise UserError(f"{path}: {ds.name}: checksum mismatch: the file is damaged")
    return np.asarray(data)


def verify_provenance(info: ResultFile) -> None:
    """Check the root provenance attributes that need no config parsing: a version, an
    ISO 8601 ``created``, sha256-shaped ``config_sha256`` and ``physics_sha256``."""
    path = info.path
    if not info.version.strip():
        raise UserError(f"{path}: the 'securetrack_version' attribute is empty: the file is "
                        "damaged")
    try:
        datetime.fromisoformat(info.created)
    except ValueError:
        raise UserError(f"{path}: the 'created' attribute {info.created[:40]!r} is not an "
                        "ISO 8601 time: the file is damaged") from None
    for name, value in (("config_sha256", info.config_sha256),
                        ("physics_sha256", info.physics_sha256)):
        if len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
            raise UserError(f"{path}: the '{name}' attribute is missing or not a sha256 "
                            "digest: the file is damaged")


def verify_file(path: str | os.PathLike) -> list[str]:
    """Check every dataset's checksum; returns the names checked (raises UserError)."""
    path = Path(path)
    with open_result(path) as (f, _info):
        return verify_datasets(f, path)


def verify_datasets(f: h5py.File, path: Path) -> list[str]:
    """Check the checksum of every dataset of an open file; returns their names."""
    checked: list[str] = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            read_checked(obj, path)
            checked.append("/" + name)

    f.visititems(visit)
    return checked
