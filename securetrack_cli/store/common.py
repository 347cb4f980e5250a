"""Storage: the HDF5 result layout, provenance, checksums, atomic writes and the slice cache.

Every result file carries root attributes ``securetrack_version``, ``created`` (ISO 8601),
``config`` (the full resolved config as YAML), ``config_sha256`` and ``physics_sha256``.
Every dataset carries a ``sha256`` attribute over its bytes (and chunked ones HDF5's
fletcher32 filter), so a damaged file is detected, not just "opened".
Files are written to a temporary name beside the target and renamed into place only when
complete: a good file is never replaced by a half-written one.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import io
import os
import re
import stat
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from .. import __version__
from ..errors import UserError

SWEEP_GROUP = "sweep"
SIMULATE_GROUP = "simulate"
OPTIMIZE_GROUP = "optimize"
DEFAULT_CACHE_DIR = Path("results") / ".cache"
CACHE_ENV = "SECURETRACK_CACHE_DIR"


# --------------------------------------------------------------------------- writing


@dataclass(frozen=True)
class Provenance:
    """What every result file records about how it was made."""

    config_yaml: str
    config_sha256: str
    physics_sha256: str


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
def atomic_h5(path: str | os.PathLike, provenance: Provenance) -> Iterator[h5py.File]:
    """Build a new HDF5 file in memory, write its bytes to a temporary name beside ``path``
    and rename it into place on success; delete the temporary on any error. Root
    provenance attributes are written first. Temporary files of this path left by a
    killed run are removed first (:func:`remove_leftovers`).

    The file is built with h5py's in-memory ``core`` driver: libhdf5 itself never writes
    to disk, so a full disk or a file-size limit is an ordinary OSError of our own write
    (reported as one "no space" line, the old file untouched), never a libhdf5 write
    failure, which leaves its file object unclosable and has crashed the process.
    """
    path = Path(path)
    directory = prepare_output(path)
    remove_leftovers(directory, f".{path.name}.")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # ours until renamed: no other run removes it
        with h5py.File(f"{tmp}.mem", "w", driver="core", backing_store=False) as f:
            f.attrs["securetrack_version"] = __version__
            f.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
            f.attrs["config"] = provenance.config_yaml
            f.attrs["config_sha256"] = provenance.config_sha256
            f.attrs["physics_sha256"] = provenance.physics_sha256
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


def write_sweep(f: h5py.File, alpha: np.ndarray, wait: np.ndarray, p: np.ndarray,
                q: np.ndarray, j: np.ndarray, p_star: np.ndarray, q_star: np.ndarray,
                j_star: np.ndarray, tol: float, max_iter: int) -> None:
    """The ``/sweep`` layout: axes as dimension scales of J (n_D, n_alpha, n_p, n_q)."""
    g = f.create_group(SWEEP_GROUP)
    g.attrs["tol"] = tol
    g.attrs["max_iter"] = max_iter
    g.attrs["description"] = ("J = tr(Pibar(p, q)), eq. (22); +inf where the bound diverges, "
                              "NaN at p = q = 0; optima per eq. (24)")
    axes = {
        "wait": write_dataset(g, "wait", np.asarray(wait, dtype=np.int64),
                              long_name="camera wait D [steps]"),
        "alpha": write_dataset(g, "alpha", np.asarray(alpha, float),
                               long_name="attack probability alpha"),
        "p": write_dataset(g, "p", np.asarray(p, float), long_name="P(GPS -> camera) p"),
        "q": write_dataset(g, "q", np.asarray(q, float), long_name="P(camera -> GPS) q"),
    }
    for ax in axes.values():
        ax.make_scale(ax.name.rsplit("/", 1)[-1])
    n_p, n_q = len(p), len(q)
    # J is not compressed: float64 mantissas of a smooth function gain only about 25 %
    # from shuffle + gzip (25 -> 18 MB for Fig. 2), which cost 10x the write time (0.37 s
    # of a 2 s cached re-run). Chunks of one slice and fletcher32 stay.
    jd = write_dataset(g, "J", np.asarray(j, float), chunks=(1, 1, n_p, n_q), compress=False,
                       long_name="J_est = tr(Pibar(p, q))")
    for dim, name in enumerate(("wait", "alpha", "p", "q")):
        jd.dims[dim].attach_scale(axes[name])
    for name, arr in (("p_star", p_star), ("q_star", q_star), ("J_star", j_star)):
        ds = write_dataset(g, name, np.asarray(arr, float), long_name=f"optimal {name}, eq. (24)")
        ds.dims[0].attach_scale(axes["wait"])
        ds.dims[1].attach_scale(axes["alpha"])


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class ResultFile:
    """Root attributes of a securetrack file and the groups it holds."""

    path: Path
    version: str
    created: str
    config_yaml: str
    config_sha256: str
    physics_sha256: str
    groups: tuple[str, ...]


def require_physics(info: ResultFile, physics_sha256: str, remedy: str) -> None:
    """UserError unless the file was made with this physics (the config's hash); a file
    without a recorded hash passes. ``remedy``: what to rerun ("rerun the sweep")."""
    if info.physics_sha256 and info.physics_sha256 != physics_sha256:
        raise UserError(f"{info.path}: made with another model or noise than the config "
                        f"(physics hashes differ); {remedy} or pass the matching config")


@dataclass(frozen=True)
class SweepData:
    """The arrays of ``/sweep``."""

    info: ResultFile
    alpha: np.ndarray
    wait: np.ndarray
    p: np.ndarray
    q: np.ndarray
    J: np.ndarray
    p_star: np.ndarray
    q_star: np.ndarray
    J_star: np.ndarray
    tol: float
    max_iter: int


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
        groups = tuple(k for k in (SWEEP_GROUP, SIMULATE_GROUP, OPTIMIZE_GROUP) if k in f)
        if missing or not groups:
            raise UserError(f"{path}: not a securetrack file (no securetrack provenance or "
                            "/sweep, /simulate or /optimize group)")
        info = ResultFile(path, _text(attrs["securetrack_version"]), _text(attrs["created"]),
                          _text(attrs["config"]), _text(attrs["config_sha256"]),
                          _text(attrs.get("physics_sha256", "")), groups)
        yield f, info
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:  # h5py: damaged
        raise UserError(f"{path}: damaged securetrack file ({exc})") from None
    finally:
        f.close()


#: Seconds a child that reads a file first may take before it is given up on (then the
#: file is read in this process as before).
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


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def read_checked(ds: h5py.Dataset, path: Path) -> np.ndarray:
    """Read a dataset and verify its sha256 attribute (and fletcher32 via HDF5)."""
    try:
        data = ds[()]
    except (OSError, RuntimeError) as exc:
        raise UserError(f"{path}: {ds.name}: damaged data ({exc})") from None
    want = ds.attrs.get("sha256")
    if want is None:
        raise UserError(f"{path}: {ds.name}: no checksum: not written by securetrack")
    if array_sha256(np.asarray(data)) != _text(want):
        raise UserError(f"{path}: {ds.name}: checksum mismatch: the file is damaged")
    return np.asarray(data)


def read_sweep(path: str | os.PathLike) -> SweepData:
    """Read and verify ``/sweep`` of a securetrack file."""
    path = Path(path)
    with open_result(path) as (f, info):
        if SWEEP_GROUP not in f:
            raise UserError(f"{path}: not a sweep file (no /sweep group)")
        g = f[SWEEP_GROUP]
        names = ("alpha", "wait", "p", "q", "J", "p_star", "q_star", "J_star")
        missing = [n for n in names if n not in g]
        if missing:
            raise UserError(f"{path}: /sweep is incomplete (missing {', '.join(missing)})")
        arrays = {n: read_checked(g[n], path) for n in names}
        shape = (len(arrays["wait"]), len(arrays["alpha"]), len(arrays["p"]), len(arrays["q"]))
        if arrays["J"].shape != shape or arrays["p_star"].shape != shape[:2]:
            raise UserError(f"{path}: /sweep/J has shape {arrays['J'].shape}, axes say {shape}")
        return SweepData(info=info, tol=float(g.attrs.get("tol", np.nan)),
                         max_iter=int(g.attrs.get("max_iter", 0)), **arrays)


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
    checked: list[str] = []
    with open_result(path) as (f, _info):
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                read_checked(obj, path)
                checked.append("/" + name)
        f.visititems(visit)
    return checked


# --------------------------------------------------------------------------- cache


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


# --------------------------------------------------------------------------- simulate

#: Root attributes of ``/simulate`` (all required).
SIMULATE_ATTRS = ("alpha", "wait", "runs", "steps", "seed", "plant", "sample_time")
#: Attributes of each policy group ``/simulate/<label>``.
POLICY_ATTRS = ("p", "q", "J_bound")
#: Datasets of each policy group: name -> (dtype, shape as a function of runs, steps).
POLICY_DATASETS = {
    "position": (np.float64, lambda r, s, k=3: (r, s + 1, k)),
    "error": (np.float64, lambda r, s, k=3: (r, s + 1)),
    "trace_cov": (np.float64, lambda r, s, k=3: (r, s + 1)),
    "sensor": (np.int8, lambda r, s, k=3: (r, s)),
    "attack": (np.bool_, lambda r, s, k=3: (r, s)),
    "cost": (np.float64, lambda r, s, k=3: (r,)),
}
_SIM_DATASETS = ("time", "reference")
#: Dimension scales of ``/simulate`` besides ``time`` (files before 0.1.1 lack them), so
#: that netCDF readers (xarray + h5netcdf) see named dimensions, in ``/simulate/<label>``
#: too (netCDF dimensions are visible in subgroups).
_SIM_SCALES = ("run", "step", "axis")
#: The dimensions of each policy dataset, in order.
POLICY_DIMS = {"position": ("run", "time", "axis"), "error": ("run", "time"),
               "trace_cov": ("run", "time"), "sensor": ("run", "step"),
               "attack": ("run", "step"), "cost": ("run",)}


@dataclass(frozen=True)
class SimulateData:
    """The arrays of ``/simulate``.

    ``policies[label]`` is a dict with floats ``p``, ``q``, ``J_bound`` and arrays
    ``position`` (runs, steps+1, 3), ``error`` and ``trace_cov`` (runs, steps+1),
    ``sensor`` (runs, steps; int8, 1-based chain state), ``attack`` (runs, steps; bool)
    and ``cost`` (runs,): the mapping :func:`securetrack_cli.plots.simulate_figures` takes.
    Policies are in the order they were written.
    """

    info: ResultFile
    alpha: float
    wait: int
    runs: int
    steps: int
    seed: int
    plant: str
    sample_time: float
    time: np.ndarray
    reference: np.ndarray
    policies: dict[str, dict[str, np.ndarray | float]]
    #: defences (issue 13): the true alpha per step of a time-varying attacker, and the
    #: adaptive policies' own arrays {label: {alpha_hat, policy}} (see read_simulate_defences)
    alpha_true: np.ndarray | None = None
    adaptive: dict = field(default_factory=dict)


def _run_chunks(shape: tuple[int, ...], itemsize: int, target: int = 1 << 18) -> tuple[int, ...]:
    """Chunks of whole runs (full time axis), about ``target`` bytes each."""
    row = int(np.prod(shape[1:], dtype=np.int64)) * itemsize or 1
    return (max(1, min(shape[0], target // row)),) + tuple(shape[1:])


def write_simulate(f: h5py.File, time: np.ndarray, reference: np.ndarray, attrs: dict,
                   policies: dict[str, dict]) -> None:
    """The ``/simulate`` layout (read back by :func:`read_simulate`).

    ``attrs`` must hold ``alpha``, ``wait``, ``runs``, ``steps``, ``seed``, ``plant`` and
    ``sample_time`` (further keys are stored as extra attributes). ``policies[label]``
    holds exactly ``p``, ``q``, ``J_bound`` (stored as attributes of ``/simulate/<label>``)
    and the arrays of :data:`POLICY_DATASETS`; the (runs, ...) arrays are chunked by run
    and compressed. Shapes are checked against ``runs`` and ``steps``: a mismatch is a
    programming error (ValueError), raised before anything is written.
    """
    missing = [k for k in SIMULATE_ATTRS if k not in attrs]
    if missing:
        raise ValueError(f"write_simulate: attrs missing {', '.join(missing)}")
    runs, steps = int(attrs["runs"]), int(attrs["steps"])
    time = np.asarray(time, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    k_ref = reference.shape[1] if reference.ndim == 2 else 0
    if time.shape != (steps + 1,) or reference.shape != (steps + 1, k_ref) or k_ref not in (2, 3):
        raise ValueError(f"write_simulate: time {time.shape} / reference {reference.shape}, "
                         f"expected ({steps + 1},) / ({steps + 1}, 2 or 3)")
    if not policies:
        raise ValueError("write_simulate: no policies")
    arrays: dict[str, dict[str, np.ndarray]] = {}
    for label, pol in policies.items():
        if (not isinstance(label, str) or not label or "/" in label or label in (".", "..")
                or label in _SIM_DATASETS or label in _SIM_SCALES):
            raise ValueError(f"write_simulate: {label!r} cannot be a policy group name")
        want = set(POLICY_ATTRS) | set(POLICY_DATASETS)
        if set(pol) - {"policy"} != want:
            raise ValueError(f"write_simulate: policy {label!r}: missing "
                             f"{sorted(want - set(pol))}, unknown {sorted(set(pol) - want)}")
        arrays[label] = {}
        for name, (dtype, shape) in POLICY_DATASETS.items():
            arr = np.asarray(pol[name])
            if arr.shape != shape(runs, steps, k_ref):
                raise ValueError(f"write_simulate: {label}/{name} has shape {arr.shape}, "
                                 f"expected {shape(runs, steps, k_ref)}")
            if name == "sensor" and arr.size and int(arr.max()) > np.iinfo(np.int8).max:
                dtype = np.int16  # more than 127 modes (long waits x jam states): no wrap
            arrays[label][name] = arr.astype(dtype, copy=False)
    g = f.create_group(SIMULATE_GROUP, track_order=True)
    for key, val in attrs.items():
        g.attrs[key] = val
    scales = {
        "time": write_dataset(g, "time", time, long_name="time [s]", units="s"),
        "run": write_dataset(g, "run", np.arange(runs, dtype=np.int64),
                             long_name="Monte Carlo run i (draws from SeedSequence(seed).spawn(runs)[i])"),
        "step": write_dataset(g, "step", np.arange(steps, dtype=np.int64),
                              long_name="time step k of the chain (r_k, a_k)"),
        # fixed-length bytes (checksummed like any array); _Encoding: xarray decodes to str
        "axis": write_dataset(g, "axis", np.array([b"x", b"y", b"z"][:k_ref], dtype="S1"),
                              long_name="position axis (the reference states, in order)",
                              _Encoding="utf-8"),
    }
    for name, ds in scales.items():
        ds.make_scale(name)
    ref = write_dataset(g, "reference", reference, long_name="reference position [m]",
                        units="m")
    ref.dims[0].attach_scale(scales["time"])
    ref.dims[1].attach_scale(scales["axis"])
    for label, pol in policies.items():
        pg = g.create_group(label)
        for key in POLICY_ATTRS:
            pg.attrs[key] = float(pol[key])
        if pol.get("policy") is not None:  # the switching matrix (any number of sensors)
            pg.attrs["policy"] = np.asarray(pol["policy"], dtype=np.float64)
        for name, arr in arrays[label].items():
            chunks = _run_chunks(arr.shape, arr.itemsize) if arr.ndim > 1 else None
            ds = write_dataset(pg, name, arr, chunks=chunks)
            for dim, scale in enumerate(POLICY_DIMS[name]):
                ds.dims[dim].attach_scale(scales[scale])


def read_simulate(path: str | os.PathLike) -> SimulateData:
    """Read and verify ``/simulate`` of a securetrack file."""
    path = Path(path)
    with open_result(path) as (f, info):
        if SIMULATE_GROUP not in f:
            raise UserError(f"{path}: not a simulate file (no /simulate group)")
        g = f[SIMULATE_GROUP]
        missing = [k for k in SIMULATE_ATTRS if k not in g.attrs]
        missing += [n for n in _SIM_DATASETS if not isinstance(g.get(n), h5py.Dataset)]
        if missing:
            raise UserError(f"{path}: /simulate is incomplete (missing {', '.join(missing)})")
        runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
        time = read_checked(g["time"], path)
        reference = read_checked(g["reference"], path)
        k_ref = reference.shape[1] if reference.ndim == 2 else 0
        if time.shape != (steps + 1,) or reference.shape != (steps + 1, k_ref) \
                or k_ref not in (2, 3):
            raise UserError(f"{path}: /simulate/time {time.shape} or reference "
                            f"{reference.shape} does not match steps = {steps}")
        policies: dict[str, dict[str, np.ndarray | float]] = {}
        for label, pg in g.items():
            if not isinstance(pg, h5py.Group):
                continue
            gone = [k for k in POLICY_ATTRS if k not in pg.attrs]
            gone += [n for n in POLICY_DATASETS if not isinstance(pg.get(n), h5py.Dataset)]
            if gone:
                raise UserError(f"{path}: /simulate/{label} is incomplete "
                                f"(missing {', '.join(gone)})")
            pol: dict[str, np.ndarray | float] = {k: float(pg.attrs[k]) for k in POLICY_ATTRS}
            if "policy" in pg.attrs:
                pol["policy"] = np.asarray(pg.attrs["policy"], dtype=float)
            for name, (_dtype, shape) in POLICY_DATASETS.items():
                arr = read_checked(pg[name], path)
                if arr.shape != shape(runs, steps, k_ref):
                    raise UserError(f"{path}: /simulate/{label}/{name} has shape {arr.shape}, "
                                    f"expected {shape(runs, steps, k_ref)} (runs = {runs}, "
                                    f"steps = {steps})")
                pol[name] = arr
            policies[label] = pol
        if not policies:
            raise UserError(f"{path}: /simulate holds no policy groups")
        return SimulateData(info=info, alpha=float(g.attrs["alpha"]), wait=int(g.attrs["wait"]),
                            runs=runs, steps=steps, seed=int(g.attrs["seed"]),
                            plant=_text(g.attrs["plant"]),
                            sample_time=float(g.attrs["sample_time"]),
                            time=time, reference=reference, policies=policies)


# --------------------------------------------------------------------------- optimize

#: Datasets of ``/optimize`` indexed (D, alpha, ...), with their trailing shape in terms of
#: N (sensors) and d = N (N - 1) (box coordinates), and dtype.
OPTIMIZE_DATASETS = {
    "policy": (lambda n, d: (n, n), np.float64,
               "optimal switching matrix P* (row i: after sensor i, the next sensor)"),
    "J_star": (lambda n, d: (), np.float64, "J* = J_est(P*), eq. (22); +inf if none is finite"),
    "usage": (lambda n, d: (n,), np.float64,
              "stationary share of time on each sensor, its waits included"),
    "regime": (lambda n, d: (), np.int64, "regime code of P* (see the group's regime_codes)"),
    "x": (lambda n, d: (d,), np.float64, "box coordinates of P* (p*, q* for N = 2)"),
    "active": (lambda n, d: (d,), np.int8,
               "0 interior, 1 on the lower bound (0), 2 on the upper bound (1)"),
    "multiplier": (lambda n, d: (d,), np.float64,
                   "KKT multiplier of an active bound: one-sided inward derivative of J "
                   "(> 0 certifies the constraint; 0: J does not depend on it; NaN interior)"),
    "J_grid": (lambda n, d: (), np.float64, "optimum of the start grid (eq. 24 on the grid)"),
    "x_grid": (lambda n, d: (d,), np.float64, "box coordinates of the start grid's optimum"),
}
BOUNDARY_DATASETS = ("wait", "alpha", "alpha_lo", "alpha_hi", "regime_below", "regime_above",
                     "x_below", "x_above", "J_below", "J_above")
SAMPLE_DATASETS = ("wait", "alpha", "J_star", "regime", "x")


@dataclass(frozen=True)
class OptimizeData:
    """The arrays of ``/optimize`` (names as in :data:`OPTIMIZE_DATASETS`), the axes, the
    boundaries (dict of 1-D arrays, :data:`BOUNDARY_DATASETS`), the regime names by code and
    the group's attributes."""

    info: ResultFile
    wait: np.ndarray
    alpha: np.ndarray
    n_sensors: int
    arrays: dict[str, np.ndarray]
    boundaries: dict[str, np.ndarray]
    regime_names: dict[int, str]
    attrs: dict
    samples: dict[str, np.ndarray]

    def __getattr__(self, name: str):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)


def write_optimize(f: h5py.File, wait: np.ndarray, alpha: np.ndarray, arrays: dict,
                   boundaries: dict, regime_names: dict[int, str], attrs: dict,
                   samples: dict | None = None) -> None:
    """The ``/optimize`` layout (read back by :func:`read_optimize`).

    ``arrays``: every name of :data:`OPTIMIZE_DATASETS`, shape (n_D, n_alpha, ...);
    ``p_star``/``q_star`` are added for N = 2 (from ``x``). ``boundaries``: the 1-D arrays
    of :data:`BOUNDARY_DATASETS` (one row per boundary). ``samples``: the optima the
    bisection computed between axis points, :data:`SAMPLE_DATASETS` (x: (n_s, d)), or
    None (none). ``regime_names``: code -> name,
    stored as the attributes ``regime_codes``/``regime_labels``. Shapes are checked before
    anything is written (ValueError).
    """
    wait = np.asarray(wait, dtype=np.int64)
    alpha = np.asarray(alpha, dtype=float)
    n = int(np.asarray(arrays["policy"]).shape[-1])
    d = n * (n - 1)
    lead = (len(wait), len(alpha))
    data = {}
    for name, (tail, dtype, _doc) in OPTIMIZE_DATASETS.items():
        arr = np.asarray(arrays[name]).astype(dtype, copy=False)
        if arr.shape != lead + tail(n, d):
            raise ValueError(f"write_optimize: {name} has shape {arr.shape}, expected "
                             f"{lead + tail(n, d)}")
        data[name] = arr
    rows = {name: np.asarray(boundaries[name]) for name in BOUNDARY_DATASETS}
    if len({len(v) for v in rows.values()}) != 1 or rows["alpha"].ndim != 1 \
            or rows["x_below"].shape != (len(rows["alpha"]), d) \
            or rows["x_above"].shape != (len(rows["alpha"]), d):
        raise ValueError("write_optimize: boundary arrays must have one row per boundary "
                         f"(x_below, x_above: (n, {d}))")
    if samples is None:
        samples = {"wait": np.zeros(0, np.int64), "alpha": np.zeros(0), "J_star": np.zeros(0),
                   "regime": np.zeros(0, np.int64), "x": np.zeros((0, d))}
    smp = {name: np.asarray(samples[name]) for name in SAMPLE_DATASETS}
    if len({len(v) for v in smp.values()}) != 1 or smp["x"].shape != (len(smp["alpha"]), d):
        raise ValueError(f"write_optimize: sample arrays must have one row per sample "
                         f"(x: (n, {d}))")
    g = f.create_group(OPTIMIZE_GROUP)
    for key, val in attrs.items():
        g.attrs[key] = val
    g.attrs["n_sensors"] = n
    codes = sorted(regime_names)
    g.attrs["regime_codes"] = np.array(codes, dtype=np.int64)
    g.attrs["regime_labels"] = [regime_names[c] for c in codes]
    axes = {
        "wait": write_dataset(g, "wait", wait, long_name="camera wait D [steps]"),
        "alpha": write_dataset(g, "alpha", alpha, long_name="attack probability alpha"),
    }
    for ax in axes.values():
        ax.make_scale(ax.name.rsplit("/", 1)[-1])
    if n == 2:
        data["p_star"] = data["x"][..., 0]
        data["q_star"] = data["x"][..., 1]
    docs = {k: v[2] for k, v in OPTIMIZE_DATASETS.items()}
    docs.update(p_star="optimal P(GPS -> camera) p*", q_star="optimal P(camera -> GPS) q*")
    for name, arr in data.items():
        ds = write_dataset(g, name, arr, long_name=docs[name])
        ds.dims[0].attach_scale(axes["wait"])
        ds.dims[1].attach_scale(axes["alpha"])
    b = g.create_group("boundaries")
    b.attrs["description"] = ("one row per change of the optimal policy's regime along alpha: "
                              "alpha = (alpha_lo + alpha_hi) / 2, the regime is regime_below "
                              "at alpha_lo and regime_above at alpha_hi (codes: the "
                              "/optimize attributes regime_codes, regime_labels); x_below, "
                              "J_below (x_above, J_above): the optimum's box coordinates "
                              "and J* at alpha_lo (alpha_hi)")
    for name, arr in rows.items():
        write_dataset(b, name, arr.astype(np.int64 if name in ("wait", "regime_below",
                                                               "regime_above") else float))
    sg = g.create_group("samples")
    sg.attrs["description"] = ("optima computed by the boundary bisection between the alpha "
                               "axis points (one row each): wait, alpha, J_star, regime, x "
                               "(box coordinates, (p*, q*) for N = 2)")
    for name, arr in smp.items():
        write_dataset(sg, name, arr.astype(np.int64 if name in ("wait", "regime") else float))


def read_optimize(path: str | os.PathLike) -> OptimizeData:
    """Read and verify ``/optimize`` of a securetrack file."""
    path = Path(path)
    with open_result(path) as (f, info):
        if OPTIMIZE_GROUP not in f:
            raise UserError(f"{path}: not an optimize file (no /optimize group)")
        g = f[OPTIMIZE_GROUP]
        names = ("wait", "alpha") + tuple(OPTIMIZE_DATASETS)
        missing = [k for k in names if not isinstance(g.get(k), h5py.Dataset)]
        bg = g.get("boundaries")
        if not isinstance(bg, h5py.Group):
            missing.append("boundaries")
        else:
            missing += [f"boundaries/{k}" for k in BOUNDARY_DATASETS
                        if not isinstance(bg.get(k), h5py.Dataset)]
        if missing or "regime_codes" not in g.attrs or "regime_labels" not in g.attrs:
            raise UserError(f"{path}: /optimize is incomplete (missing "
                            f"{', '.join(missing) or 'regime attributes'})")
        wait = read_checked(g["wait"], path)
        alpha = read_checked(g["alpha"], path)
        arrays = {k: read_checked(g[k], path) for k in OPTIMIZE_DATASETS}
        n = int(arrays["policy"].shape[-1]) if arrays["policy"].ndim == 4 else -1
        d = n * (n - 1)
        lead = (len(wait), len(alpha))
        for name, (tail, _dtype, _doc) in OPTIMIZE_DATASETS.items():
            if n < 2 or arrays[name].shape != lead + tail(n, d):
                raise UserError(f"{path}: /optimize/{name} has shape {arrays[name].shape}, "
                                f"the axes say {lead + tail(max(n, 2), max(d, 2))}")
        for name in ("p_star", "q_star"):
            if name in g:
                arrays[name] = read_checked(g[name], path)
        bounds = {k: read_checked(bg[k], path) for k in BOUNDARY_DATASETS}
        sg = g.get("samples")
        samples = ({k: read_checked(sg[k], path) for k in SAMPLE_DATASETS if k in sg}
                   if isinstance(sg, h5py.Group) else {})
        if len(samples) != len(SAMPLE_DATASETS) or len({len(v) for v in samples.values()}) != 1:
            raise UserError(f"{path}: /optimize/samples is missing or incomplete")
        if len({len(v) for v in bounds.values()}) != 1:
            raise UserError(f"{path}: /optimize/boundaries datasets differ in length")
        codes = [int(c) for c in np.asarray(g.attrs["regime_codes"]).ravel()]
        labels = [_text(v) for v in np.asarray(g.attrs["regime_labels"]).ravel()]
        if len(codes) != len(labels):
            raise UserError(f"{path}: /optimize regime_codes and regime_labels differ in length")
        attrs = {k: (_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()
                 if k not in ("regime_codes", "regime_labels")}
        return OptimizeData(info=info, wait=wait, alpha=alpha, n_sensors=n, arrays=arrays,
                            boundaries=bounds, regime_names=dict(zip(codes, labels)),
                            attrs=attrs, samples=samples)


# --------------------------------------------------------------------------- defences (issue 13)

ROBUST_GROUP = "robust"
#: Per-D datasets of ``/optimize/robust`` and of ``/optimize/robust/worst_case``.
ROBUST_DATASETS = ("p", "q", "regret", "alpha_worst")
WORST_CASE_DATASETS = ("p", "q", "J_worst")


@dataclass(frozen=True)
class RobustData:
    """``/optimize/robust``: the minimax-regret policy per D (``p``, ``q``, ``regret``,
    ``alpha_worst``, each (n_D,)) over [low, high], and the worst-case policy
    (``worst_p``, ``worst_q``, ``J_worst``)."""

    info: ResultFile
    wait: np.ndarray
    low: float
    high: float
    p: np.ndarray
    q: np.ndarray
    regret: np.ndarray
    alpha_worst: np.ndarray
    worst_p: np.ndarray
    worst_q: np.ndarray
    J_worst: np.ndarray
    curves: dict | None = None


#: Optional ``/optimize/robust/curves`` datasets, each (n_D, n_points): J over alpha for plot.
CURVE_DATASETS = ("alpha", "J_star", "J_robust", "J_worst_case")


def write_robust(f: h5py.File, wait: np.ndarray, low: float, high: float, robust: dict,
                 worst_case: dict, curves: dict | None = None) -> None:
    """``/optimize/robust/{wait, low, high, p, q, regret, alpha_worst}`` and
    ``/optimize/robust/worst_case/{p, q, J_worst}``, every per-D dataset on the dimension
    scale ``wait``. ``robust``/``worst_case``: name -> (n_D,) arrays. Adds to an existing
    ``/optimize`` group (call after write_optimize) or creates it."""
    wait = np.asarray(wait, dtype=np.int64)
    if not 0.0 <= float(low) <= float(high) <= 1.0:
        raise ValueError(f"write_robust: need 0 <= low <= high <= 1, got {low}, {high}")
    for names, data in ((ROBUST_DATASETS, robust), (WORST_CASE_DATASETS, worst_case)):
        if set(data) != set(names):
            raise ValueError(f"write_robust: need exactly {names}, got {sorted(data)}")
        for name in names:
            if np.shape(data[name]) != wait.shape:
                raise ValueError(f"write_robust: {name} has shape {np.shape(data[name])}, "
                                 f"expected {wait.shape}")
    g = f.require_group(OPTIMIZE_GROUP).create_group(ROBUST_GROUP)
    g.attrs["description"] = ("minimax regret: the policy minimising max over alpha in "
                              "[low, high] of J(p, q, alpha) / J*(alpha) - 1 (continuous "
                              "alpha); worst_case: min over policies of max over alpha of J "
                              "(the optimum at high, J being non-decreasing in alpha)")
    scale = write_dataset(g, "wait", wait, long_name="camera wait D [steps]")
    scale.make_scale("wait")
    write_dataset(g, "low", np.float64(low), long_name="lowest alpha of the interval")
    write_dataset(g, "high", np.float64(high), long_name="highest alpha of the interval")
    longs = {"p": "P(GPS -> camera) p", "q": "P(camera -> GPS) q",
             "regret": "max over alpha of J / J* - 1", "alpha_worst": "alpha of that max",
             "J_worst": "max over alpha in [low, high] of J (= J*(high))"}
    wg = g.create_group("worst_case")
    for grp, names, data in ((g, ROBUST_DATASETS, robust), (wg, WORST_CASE_DATASETS, worst_case)):
        for name in names:
            ds = write_dataset(grp, name, np.asarray(data[name], dtype=float),
                               long_name=longs[name])
            ds.dims[0].attach_scale(scale)
    if curves is not None:
        if set(curves) != set(CURVE_DATASETS):
            raise ValueError(f"write_robust: curves need exactly {CURVE_DATASETS}")
        shape = np.shape(curves["alpha"])
        if len(shape) != 2 or shape[0] != wait.size or any(np.shape(curves[k]) != shape
                                                           for k in CURVE_DATASETS):
            raise ValueError(f"write_robust: curves must all be ({wait.size}, n)")
        cg = g.create_group("curves")
        cg.attrs["description"] = ("J over alpha in [low, high] for the plot: J*(alpha), the "
                                   "minimax-regret and the worst-case policy's J")
        for name in CURVE_DATASETS:
            ds = write_dataset(cg, name, np.asarray(curves[name], dtype=float))
            ds.dims[0].attach_scale(scale)


def read_robust(path: str | os.PathLike) -> RobustData:
    """Read and verify ``/optimize/robust`` of a securetrack file."""
    path = Path(path)
    with open_result(path) as (f, info):
        g = f.get(f"{OPTIMIZE_GROUP}/{ROBUST_GROUP}")
        if not isinstance(g, h5py.Group):
            raise UserError(f"{path}: holds no robust policies (no /optimize/robust group)")
        need = ("wait", "low", "high") + ROBUST_DATASETS
        gone = [n for n in need if not isinstance(g.get(n), h5py.Dataset)]
        gone += [f"worst_case/{n}" for n in WORST_CASE_DATASETS
                 if not isinstance(g.get(f"worst_case/{n}"), h5py.Dataset)]
        if gone:
            raise UserError(f"{path}: /optimize/robust is incomplete (missing {', '.join(gone)})")
        a = {n: read_checked(g[n], path) for n in need}
        w = {n: read_checked(g[f"worst_case/{n}"], path) for n in WORST_CASE_DATASETS}
        n_d = a["wait"].shape
        bad = [n for n in ROBUST_DATASETS if a[n].shape != n_d]
        bad += [f"worst_case/{n}" for n in WORST_CASE_DATASETS if w[n].shape != n_d]
        if bad or a["low"].shape != () or a["high"].shape != ():
            raise UserError(f"{path}: /optimize/robust: {', '.join(bad) or 'low/high'} do not "
                            f"match wait {n_d}")
        curves = None
        if isinstance(g.get("curves"), h5py.Group):
            cg = g["curves"]
            gone = [n for n in CURVE_DATASETS if not isinstance(cg.get(n), h5py.Dataset)]
            if gone:
                raise UserError(f"{path}: /optimize/robust/curves is incomplete (missing "
                                f"{', '.join(gone)})")
            curves = {n: read_checked(cg[n], path) for n in CURVE_DATASETS}
            shapes = {c.shape for c in curves.values()}
            if len(shapes) != 1 or len(next(iter(shapes))) != 2 or \
                    next(iter(shapes))[0] != n_d[0]:
                raise UserError(f"{path}: /optimize/robust/curves shapes {sorted(shapes)} do not "
                                f"match wait {n_d}")
        return RobustData(info=info, wait=a["wait"], low=float(a["low"]), high=float(a["high"]),
                          p=a["p"], q=a["q"], regret=a["regret"], alpha_worst=a["alpha_worst"],
                          worst_p=w["p"], worst_q=w["q"], J_worst=w["J_worst"], curves=curves)


@dataclass(frozen=True)
class DefenceData:
    """The defence datasets of ``/simulate``: ``alpha_true`` (steps,) or None, and per
    adaptive policy label ``adaptive[label] = {"alpha_hat": (runs, steps),
    "policy": (runs, steps, 2)}``."""

    alpha_true: np.ndarray | None
    adaptive: dict[str, dict[str, np.ndarray]]


def write_simulate_defences(f: h5py.File, alpha_true: np.ndarray | None,
                            adaptive: dict[str, dict[str, np.ndarray]]) -> None:
    """After :func:`write_simulate`: ``/simulate/alpha_true`` (steps,) and, inside each
    adaptive policy's group (``/simulate/adaptive``), ``alpha_hat`` (runs, steps) and
    ``policy`` (runs, steps, 2) (p_k, q_k)."""
    g = f[SIMULATE_GROUP]
    runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
    if alpha_true is not None:
        at = np.asarray(alpha_true, dtype=float)
        if at.shape != (steps,):
            raise ValueError(f"write_simulate_defences: alpha_true {at.shape}, expected ({steps},)")
        write_dataset(g, "alpha_true", at, long_name="true attack rate alpha_k")
    for label, data in adaptive.items():
        if label not in g or set(data) != {"alpha_hat", "policy"}:
            raise ValueError(f"write_simulate_defences: {label!r}: need an existing policy "
                             "group and exactly alpha_hat, policy")
        ah, pol = np.asarray(data["alpha_hat"], float), np.asarray(data["policy"], float)
        if ah.shape != (runs, steps) or pol.shape != (runs, steps, 2):
            raise ValueError(f"write_simulate_defences: {label}: alpha_hat {ah.shape}, policy "
                             f"{pol.shape}, expected ({runs}, {steps}) and ({runs}, {steps}, 2)")
        write_dataset(g[label], "alpha_hat", ah, chunks=_run_chunks(ah.shape, 8),
                      long_name="estimated alpha after observing r_k")
        write_dataset(g[label], "policy", pol, chunks=_run_chunks(pol.shape, 8),
                      long_name="(p_k, q_k) flown at step k")


def read_simulate_defences(path: str | os.PathLike) -> DefenceData:
    """Read and verify the defence datasets of ``/simulate`` (None / {} if absent)."""
    path = Path(path)
    with open_result(path) as (f, info):
        if SIMULATE_GROUP not in f:
            raise UserError(f"{path}: not a simulate file (no /simulate group)")
        g = f[SIMULATE_GROUP]
        runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
        at = None
        if isinstance(g.get("alpha_true"), h5py.Dataset):
            at = read_checked(g["alpha_true"], path)
            if at.shape != (steps,):
                raise UserError(f"{path}: /simulate/alpha_true has shape {at.shape}, "
                                f"expected ({steps},)")
        out: dict[str, dict[str, np.ndarray]] = {}
        for label, pg in g.items():
            if not isinstance(pg, h5py.Group) or "alpha_hat" not in pg:
                continue
            if not isinstance(pg.get("policy"), h5py.Dataset):
                raise UserError(f"{path}: /simulate/{label} has alpha_hat but no policy")
            ah, pol = read_checked(pg["alpha_hat"], path), read_checked(pg["policy"], path)
            if ah.shape != (runs, steps) or pol.shape != (runs, steps, 2):
                raise UserError(f"{path}: /simulate/{label}: alpha_hat {ah.shape} or policy "
                                f"{pol.shape} does not match runs = {runs}, steps = {steps}")
            out[label] = {"alpha_hat": ah, "policy": pol}
        return DefenceData(at, out)
