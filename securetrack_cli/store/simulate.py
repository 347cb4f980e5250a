"""The ``/simulate`` layout: Monte Carlo runs of the LQG tracker (eqs. 15, 17-19) for each
sensor selection policy, one group ``/simulate/<label>`` per policy, on the dimension scales
time, run, step and axis; and the defence datasets beside them (the true attack rate of a
time-varying attacker, the adaptive policies' estimates and the (p_k, q_k) they flew)."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError
from .common import SIMULATE_GROUP, ResultFile, _text, open_result, read_checked, write_dataset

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
#: Dimension scales of ``/simulate`` besides ``time`` (optional when reading), so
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
    and ``cost`` (runs,): the mapping :func:`securetrack_cli.plots.simulate.simulate_figures`
    takes. Policies are in the order they were written.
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
    #: defences: the true alpha per step of a time-varying attacker, and the
    #: adaptive policies' own arrays {label: {alpha_hat, policy}} (see read_simulate_defences)
    alpha_true: np.ndarray | None = None
    adaptive: dict = field(default_factory=dict)
    #: integrity attacks: per policy label {statistic, alarm, detection_time,
    #: deviation_at_detection, max_deviation, false_alarm_rate}, and the spoof's offset
    #: (steps, corrupted rows) (see store.integrity)
    detection: dict = field(default_factory=dict)
    spoof_offset: np.ndarray | None = None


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
