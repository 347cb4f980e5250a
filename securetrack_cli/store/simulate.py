"""The ``/simulate`` layout: Monte Carlo runs of the LQG tracker (eqs. 15, 17-19), one group
``/simulate/<label>`` per policy, on the dimension scales time, run, step and axis (so
netCDF readers, xarray + h5netcdf, see named dimensions, in the policy groups too); in a
policy group, an adaptive policy's estimate and (p_k, q_k) and the detector's statistic,
alarms and per-run figures, the deviation a spoof causes (``spoof_effect``); beside them the true attack rate of a time-varying attacker
and the spoof's offset. Its writer and its reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.provenance import ResultFile
from ..data.simulate import Adaptation, Detection, PolicyRun, SimulateData
from ..errors import UserError
from .common import SIMULATE_GROUP, as_text, file_words, read_all, read_checked, require_group, require_members, \
    write_dataset

GROUP = SIMULATE_GROUP
WHAT = "a simulate file"
DATA = SimulateData

#: Attributes of ``/simulate`` (all required), each a SimulateData field, and its type.
ATTRS = {"alpha": float, "wait": int, "runs": int, "steps": int, "seed": int, "plant": str,
         "sample_time": float}
#: Attributes of each policy group.
POLICY_ATTRS = ("p", "q", "J_bound")
#: Datasets of each policy group: name -> (dtype, shape for runs r, steps s, n_ref k).
POLICY_DATASETS = {
    "position": (np.float64, lambda r, s, k: (r, s + 1, k)),
    "error": (np.float64, lambda r, s, k: (r, s + 1)),
    "trace_cov": (np.float64, lambda r, s, k: (r, s + 1)),
    "sensor": (np.int8, lambda r, s, k: (r, s)),
    "attack": (np.bool_, lambda r, s, k: (r, s)),
    "cost": (np.float64, lambda r, s, k: (r,)),
}
#: The dimensions of each policy dataset, in order.
POLICY_DIMS = {"position": ("run", "time", "axis"), "error": ("run", "time"),
               "trace_cov": ("run", "time"), "sensor": ("run", "step"),
               "attack": ("run", "step"), "cost": ("run",)}
_SCALES = ("time", "run", "step", "axis")
#: The scales of the short last axes: an adaptive policy's (p_k, q_k) (in its group), the
#: spoof's corrupted rows (in /simulate).
COORDINATE_SCALE, ROW_SCALE = "coordinate", "corrupted_row"
#: An adaptive policy's datasets in its group: name -> (Adaptation field, long name).
ADAPTIVE_DATASETS = {"alpha_hat": ("alpha_hat", "estimated alpha after observing r_k"),
                     "policy": ("policy", "(p_k, q_k) flown at step k")}
#: The detector's per-step datasets and per-run figures in a policy group.
STEP_DATASETS = {
    "statistic": "the detector's statistic g_k (NaN: no tested sensor measured)",
    "alarm": "the detector alarmed at step k",
}
#: A spoofed flight's deviation in a policy group (runs, steps+1, axis).
SPOOF_EFFECT = "spoof_effect"
RUN_FIGURES = {
    "detection_time": ("seconds from the spoof's start to the first alarm at or after it "
                       "(NaN: none)", "s"),
    "deviation_at_detection": ("position error at that alarm", "m"),
    "max_deviation": ("largest position error from the spoof's start to the end", "m"),
}


def run_chunks(shape: tuple[int, ...], itemsize: int, target: int = 1 << 18) -> tuple[int, ...]:
    """Chunks of whole runs (full time axis), about ``target`` bytes each."""
    row = int(np.prod(shape[1:], dtype=np.int64)) * itemsize or 1
    return (max(1, min(shape[0], target // row)),) + tuple(shape[1:])


def _checked(data: SimulateData) -> dict[str, dict[str, np.ndarray]]:
    """Every policy's arrays as stored, shapes checked against runs and steps before
    anything is written (ValueError: a programming error)."""
    runs, steps = int(data.runs), int(data.steps)
    reference = np.asarray(data.reference, dtype=np.float64)
    k_ref = reference.shape[1] if reference.ndim == 2 else 0
    if np.shape(data.time) != (steps + 1,) or reference.shape != (steps + 1, k_ref) \
            or k_ref not in (2, 3):
        raise ValueError(f"simulate: time {np.shape(data.time)} / reference "
                         f"{reference.shape}, expected ({steps + 1},) / ({steps + 1}, 2 or 3)")
    if not data.policies:
        raise ValueError("simulate: no policies")
    out = {}
    for label, run in data.policies.items():
        if (not isinstance(label, str) or not label or "/" in label or label in (".", "..")
                or label in _SCALES or label in ("reference", "alpha_true", "spoof_offset",
                                                  ROW_SCALE)):
            raise ValueError(f"simulate: {label!r} cannot be a policy group name")
        arrays = {}
        for name, (dtype, shape) in POLICY_DATASETS.items():
            arr = np.asarray(getattr(run, name))
            if arr.shape != shape(runs, steps, k_ref):
                raise ValueError(f"simulate: {label}/{name} has shape {arr.shape}, "
                                 f"expected {shape(runs, steps, k_ref)}")
            if name == "sensor" and arr.size and int(arr.max()) > np.iinfo(np.int8).max:
                dtype = np.int16  # more than 127 modes (long waits x jam states): no wrap
            arrays[name] = arr.astype(dtype, copy=False)
        if run.adaptive is not None:
            ah, pol = np.asarray(run.adaptive.alpha_hat), np.asarray(run.adaptive.policy)
            if ah.shape != (runs, steps) or pol.shape != (runs, steps, 2):
                raise ValueError(f"simulate: {label}: alpha_hat {ah.shape}, policy "
                                 f"{pol.shape}, expected ({runs}, {steps}) and "
                                 f"({runs}, {steps}, 2)")
        det = run.detection
        if det is not None and (np.shape(det.statistic) != (runs, steps)
                                or np.shape(det.alarm) != (runs, steps)
                                or any(np.shape(getattr(det, n)) != (runs,)
                                       for n in RUN_FIGURES)):
            raise ValueError(f"simulate: {label}: detection arrays do not match "
                             f"({runs}, {steps})")
        if run.spoof_effect is not None and \
                np.shape(run.spoof_effect) != (runs, steps + 1, k_ref):
            raise ValueError(f"simulate: {label}: spoof_effect {np.shape(run.spoof_effect)}, "
                             f"expected ({runs}, {steps + 1}, {k_ref})")
        out[label] = arrays
    if data.alpha_true is not None and np.shape(data.alpha_true) != (steps,):
        raise ValueError(f"simulate: alpha_true {np.shape(data.alpha_true)}, "
                         f"expected ({steps},)")
    if data.spoof_offset is not None and (np.ndim(data.spoof_offset) != 2
                                          or np.shape(data.spoof_offset)[0] != steps):
        raise ValueError(f"simulate: spoof_offset {np.shape(data.spoof_offset)}, "
                         f"expected ({steps}, rows)")
    return out


def write(f: h5py.File, data: SimulateData) -> None:
    """``/simulate`` of the module docstring (the policy groups in ``data.policies``'
    order)."""
    arrays = _checked(data)
    runs, steps = int(data.runs), int(data.steps)
    g = f.create_group(GROUP, track_order=True)
    for key, kind in ATTRS.items():
        g.attrs[key] = kind(getattr(data, key))
    k_ref = np.shape(data.reference)[1]
    words = file_words(data.info)
    axis = list(words.states) if len(words.states) == k_ref else ["x", "y", "z"][:k_ref]
    unit = words.position_unit() if len(words.states) == k_ref else ""
    width = max(len(a.encode()) for a in axis)
    scales = {
        "time": write_dataset(g, "time", np.asarray(data.time, np.float64),
                              long_name="time [s]", units="s"),
        "run": write_dataset(g, "run", np.arange(runs, dtype=np.int64),
                             long_name="Monte Carlo run i (draws from SeedSequence(seed).spawn(runs)[i])"),
        "step": write_dataset(g, "step", np.arange(steps, dtype=np.int64),
                              long_name="time step k of the chain (r_k, a_k)"),
        # fixed-length bytes (checksummed like any array); _Encoding: xarray decodes to str
        "axis": write_dataset(g, "axis", np.array([a.encode() for a in axis], dtype=f"S{width}"),
                              long_name="position axis (the reference states, in order)",
                              _Encoding="utf-8"),
    }
    for name, ds in scales.items():
        ds.make_scale(name)
    ref = write_dataset(g, "reference", np.asarray(data.reference, np.float64),
                        long_name="reference position" + (f" [{unit}]" if unit else ""),
                        **({"units": unit} if unit else {}))
    ref.dims[0].attach_scale(scales["time"])
    ref.dims[1].attach_scale(scales["axis"])
    for label, run in data.policies.items():
        pg = g.create_group(label)
        for key in POLICY_ATTRS:
            pg.attrs[key] = float(getattr(run, key))
        if run.policy is not None:  # the switching matrix (any number of sensors)
            pg.attrs["policy"] = np.asarray(run.policy, dtype=np.float64)
        for name, arr in arrays[label].items():
            chunks = run_chunks(arr.shape, arr.itemsize) if arr.ndim > 1 else None
            ds = write_dataset(pg, name, arr, chunks=chunks)
            for dim, scale in enumerate(POLICY_DIMS[name]):
                ds.dims[dim].attach_scale(scales[scale])
    if data.alpha_true is not None:
        ds = write_dataset(g, "alpha_true", np.asarray(data.alpha_true, dtype=float),
                           long_name="true attack rate alpha_k")
        ds.dims[0].attach_scale(scales["step"])
    for label, run in data.policies.items():
        if run.adaptive is not None:
            coordinate = write_dataset(g[label], COORDINATE_SCALE, np.array([b"p", b"q"]),
                                       long_name="policy coordinate", _Encoding="utf-8")
            coordinate.make_scale(COORDINATE_SCALE)
            for name, (field, long_name) in ADAPTIVE_DATASETS.items():
                arr = np.asarray(getattr(run.adaptive, field), float)
                ds = write_dataset(g[label], name, arr, chunks=run_chunks(arr.shape, 8),
                                   long_name=long_name)
                for dim, scale in enumerate((scales["run"], scales["step"], coordinate)[
                        :arr.ndim]):
                    ds.dims[dim].attach_scale(scale)
    if data.spoof_offset is not None:
        arr = np.asarray(data.spoof_offset, dtype=float)
        rows = write_dataset(g, ROW_SCALE, np.arange(arr.shape[1], dtype=np.int64),
                             long_name="corrupted row j (in the order of simulation.spoof's "
                             "states)")
        rows.make_scale(ROW_SCALE)
        ds = write_dataset(g, "spoof_offset", arr,
                           long_name="the spoof's offset on the corrupted rows (NaN: replay, flip)")
        ds.dims[0].attach_scale(scales["step"])
        ds.dims[1].attach_scale(rows)
    for label, run in data.policies.items():
        if run.detection is not None:
            _write_detection(g, g[label], run.detection, unit)
        if run.spoof_effect is not None:
            arr = np.asarray(run.spoof_effect, np.float64)
            ds = write_dataset(g[label], SPOOF_EFFECT, arr, chunks=run_chunks(arr.shape, 8),
                               long_name="position spoofed minus the same run unspoofed"
                               + (f" [{unit}]" if unit else ""),
                               **({"units": unit} if unit else {}))
            for dim, scale in enumerate(POLICY_DIMS["position"]):
                ds.dims[dim].attach_scale(scales[scale])


def _write_detection(g: h5py.Group, pg: h5py.Group, det: Detection, unit: str) -> None:
    for name, long_name in STEP_DATASETS.items():
        arr = np.asarray(getattr(det, name), dtype=bool if name == "alarm" else float)
        ds = write_dataset(pg, name, arr, chunks=run_chunks(arr.shape, arr.itemsize),
                           long_name=long_name)
        ds.dims[0].attach_scale(g["run"])   # the dimensions netCDF readers see
        ds.dims[1].attach_scale(g["step"])
    for name, (long_name, units) in RUN_FIGURES.items():
        units = unit if units == "m" else units  # a position error: the reference's unit
        ds = write_dataset(pg, name, np.asarray(getattr(det, name), dtype=float),
                           long_name=long_name, **({"units": units} if units else {}))
        ds.dims[0].attach_scale(g["run"])
    pg.attrs["false_alarm_rate"] = float(det.false_alarm_rate)


def read(f: h5py.File, info: ResultFile) -> SimulateData:
    """``/simulate`` of an open file, everything it holds, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=("time", "reference"), attrs=ATTRS)
    runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
    time, reference = read_checked(g["time"], path), read_checked(g["reference"], path)
    k_ref = reference.shape[1] if reference.ndim == 2 else 0
    if time.shape != (steps + 1,) or reference.shape != (steps + 1, k_ref) \
            or k_ref not in (2, 3):
        raise UserError(f"{path}: /simulate/time {time.shape} or reference "
                        f"{reference.shape} does not match steps = {steps}")
    policies = {label: _read_policy(pg, path, runs, steps, k_ref)
                for label, pg in g.items() if isinstance(pg, h5py.Group)}
    if not policies:
        raise UserError(f"{path}: /simulate holds no policy groups")
    extra = {}
    for name, want in (("alpha_true", (steps,)), ("spoof_offset", None)):
        if isinstance(g.get(name), h5py.Dataset):
            arr = read_checked(g[name], path)
            if (want is not None and arr.shape != want) or \
                    (want is None and (arr.ndim != 2 or arr.shape[0] != steps)):
                raise UserError(f"{path}: /simulate/{name} has shape {arr.shape}, which "
                                f"does not match steps = {steps}")
            extra[name] = arr
    attrs = {key: (as_text if kind is str else kind)(g.attrs[key])
             for key, kind in ATTRS.items()}
    return SimulateData(info=info, time=time, reference=reference, policies=policies,
                        **attrs, **extra)


def _read_policy(pg: h5py.Group, path: Path, runs: int, steps: int, k_ref: int) -> PolicyRun:
    label = pg.name
    require_members(pg, path, datasets=POLICY_DATASETS, attrs=POLICY_ATTRS)
    arrays = read_all(pg, POLICY_DATASETS, path)
    for name, (_dtype, shape) in POLICY_DATASETS.items():
        if arrays[name].shape != shape(runs, steps, k_ref):
            raise UserError(f"{path}: {label}/{name} has shape {arrays[name].shape}, "
                            f"expected {shape(runs, steps, k_ref)} (runs = {runs}, "
                            f"steps = {steps})")
    adaptive = detection = None
    if "alpha_hat" in pg:
        require_members(pg, path, datasets=ADAPTIVE_DATASETS)
        a = read_all(pg, ADAPTIVE_DATASETS, path)
        if a["alpha_hat"].shape != (runs, steps) or a["policy"].shape != (runs, steps, 2):
            raise UserError(f"{path}: {label}: alpha_hat {a['alpha_hat'].shape} or policy "
                            f"{a['policy'].shape} does not match runs = {runs}, "
                            f"steps = {steps}")
        adaptive = Adaptation(alpha_hat=a["alpha_hat"], policy=a["policy"])
    if "statistic" in pg:
        names = list(STEP_DATASETS) + list(RUN_FIGURES)
        require_members(pg, path, datasets=names)
        d = read_all(pg, names, path)
        for name, arr in d.items():
            want = (runs, steps) if name in STEP_DATASETS else (runs,)
            if arr.shape != want:
                raise UserError(f"{path}: {label}/{name} has shape {arr.shape}, "
                                f"expected {want}")
        detection = Detection(false_alarm_rate=float(pg.attrs.get("false_alarm_rate",
                                                                  np.nan)), **d)
    effect = None
    if SPOOF_EFFECT in pg:
        effect = read_checked(pg[SPOOF_EFFECT], path)
        if effect.shape != (runs, steps + 1, k_ref):
            raise UserError(f"{path}: {label}/{SPOOF_EFFECT} has shape {effect.shape}, "
                            f"expected {(runs, steps + 1, k_ref)}")
    matrix = np.asarray(pg.attrs["policy"], dtype=float) if "policy" in pg.attrs else None
    return PolicyRun(**{k: float(pg.attrs[k]) for k in POLICY_ATTRS}, policy=matrix,
                     adaptive=adaptive, detection=detection, spoof_effect=effect, **arrays)
