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
import hashlib
import io
import os
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from . import __version__
from .errors import UserError

SWEEP_GROUP = "sweep"
SIMULATE_GROUP = "simulate"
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


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike, provenance: Provenance) -> Iterator[h5py.File]:
    """Open a new HDF5 file at a temporary name beside ``path``; rename it into place on
    success, delete it on any error. Root provenance attributes are written first."""
    path = Path(path)
    directory = prepare_output(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["securetrack_version"] = __version__
            f.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
            f.attrs["config"] = provenance.config_yaml
            f.attrs["config_sha256"] = provenance.config_sha256
            f.attrs["physics_sha256"] = provenance.physics_sha256
            yield f
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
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
        groups = tuple(k for k in (SWEEP_GROUP, SIMULATE_GROUP) if k in f)
        if missing or not groups:
            raise UserError(f"{path}: not a securetrack file (no securetrack provenance or "
                            "/sweep or /simulate group)")
        info = ResultFile(path, _text(attrs["securetrack_version"]), _text(attrs["created"]),
                          _text(attrs["config"]), _text(attrs["config_sha256"]),
                          _text(attrs.get("physics_sha256", "")), groups)
        yield f, info
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:  # h5py: damaged
        raise UserError(f"{path}: damaged securetrack file ({exc})") from None
    finally:
        f.close()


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
        path = self._path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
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
        except OSError as exc:
            raise UserError(f"{self.directory}: cannot write the cache ({exc.strerror}); "
                            "use --cache-dir or --no-cache") from None

    def _damaged(self, path: Path, why: str) -> None:
        with contextlib.suppress(OSError):
            path.unlink()
        if self.on_damaged is not None:
            self.on_damaged(f"{path}: damaged cache entry ({why}); recomputing")


# --------------------------------------------------------------------------- simulate

#: Root attributes of ``/simulate`` (all required).
SIMULATE_ATTRS = ("alpha", "wait", "runs", "steps", "seed", "plant", "sample_time")
#: Attributes of each policy group ``/simulate/<label>``.
POLICY_ATTRS = ("p", "q", "J_bound")
#: Datasets of each policy group: name -> (dtype, shape as a function of runs, steps).
POLICY_DATASETS = {
    "position": (np.float64, lambda r, s: (r, s + 1, 3)),
    "error": (np.float64, lambda r, s: (r, s + 1)),
    "trace_cov": (np.float64, lambda r, s: (r, s + 1)),
    "sensor": (np.int8, lambda r, s: (r, s)),
    "attack": (np.bool_, lambda r, s: (r, s)),
    "cost": (np.float64, lambda r, s: (r,)),
}
_SIM_DATASETS = ("time", "reference")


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
    if time.shape != (steps + 1,) or reference.shape != (steps + 1, 3):
        raise ValueError(f"write_simulate: time {time.shape} / reference {reference.shape}, "
                         f"expected ({steps + 1},) / ({steps + 1}, 3)")
    if not policies:
        raise ValueError("write_simulate: no policies")
    arrays: dict[str, dict[str, np.ndarray]] = {}
    for label, pol in policies.items():
        if (not isinstance(label, str) or not label or "/" in label or label in (".", "..")
                or label in _SIM_DATASETS):
            raise ValueError(f"write_simulate: {label!r} cannot be a policy group name")
        want = set(POLICY_ATTRS) | set(POLICY_DATASETS)
        if set(pol) != want:
            raise ValueError(f"write_simulate: policy {label!r}: missing "
                             f"{sorted(want - set(pol))}, unknown {sorted(set(pol) - want)}")
        arrays[label] = {}
        for name, (dtype, shape) in POLICY_DATASETS.items():
            arr = np.asarray(pol[name])
            if arr.shape != shape(runs, steps):
                raise ValueError(f"write_simulate: {label}/{name} has shape {arr.shape}, "
                                 f"expected {shape(runs, steps)}")
            arrays[label][name] = arr.astype(dtype, copy=False)
    g = f.create_group(SIMULATE_GROUP, track_order=True)
    for key, val in attrs.items():
        g.attrs[key] = val
    write_dataset(g, "time", time, long_name="time [s]")
    write_dataset(g, "reference", reference, long_name="reference position [m]")
    for label, pol in policies.items():
        pg = g.create_group(label)
        for key in POLICY_ATTRS:
            pg.attrs[key] = float(pol[key])
        for name, arr in arrays[label].items():
            chunks = _run_chunks(arr.shape, arr.itemsize) if arr.ndim > 1 else None
            write_dataset(pg, name, arr, chunks=chunks)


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
        if time.shape != (steps + 1,) or reference.shape != (steps + 1, 3):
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
            for name, (_dtype, shape) in POLICY_DATASETS.items():
                arr = read_checked(pg[name], path)
                if arr.shape != shape(runs, steps):
                    raise UserError(f"{path}: /simulate/{label}/{name} has shape {arr.shape}, "
                                    f"expected {shape(runs, steps)} (runs = {runs}, "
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
