"""The integrity-attack datasets of ``/simulate`` (beside the policy datasets of
:mod:`store.simulate`): per policy group ``statistic`` and ``alarm`` (runs, steps),
``detection_time``, ``deviation_at_detection`` and ``max_deviation`` (runs,), the attribute
``false_alarm_rate``; ``/simulate/spoof_offset`` (steps, corrupted rows)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError
from .common import SIMULATE_GROUP, open_result, read_checked, write_dataset

#: Per-run datasets of each policy group: name -> (long name, units).
RUN_FIGURES = {
    "detection_time": ("seconds from the spoof's start to the first alarm at or after it "
                       "(NaN: none)", "s"),
    "deviation_at_detection": ("position error at that alarm", "m"),
    "max_deviation": ("largest position error from the spoof's start to the end", "m"),
}
#: Per-step datasets of each policy group.
STEP_DATASETS = {
    "statistic": "the detector's statistic g_k (NaN: no tested sensor measured)",
    "alarm": "the detector alarmed at step k",
}


@dataclass(frozen=True)
class DetectionData:
    """``detection[label]`` = {statistic, alarm (runs, steps), detection_time,
    deviation_at_detection, max_deviation (runs,), false_alarm_rate (float)};
    ``spoof_offset`` (steps, rows) or None."""

    detection: dict
    spoof_offset: np.ndarray | None


def write_simulate_integrity(f: h5py.File, spoof_offset: np.ndarray | None,
                             detection: dict) -> None:
    """After :func:`store.simulate.write_simulate`: the datasets of the module docstring
    (shapes checked against the group's runs and steps: a mismatch is a ValueError)."""
    from .simulate import _run_chunks

    g = f[SIMULATE_GROUP]
    runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
    if spoof_offset is not None:
        off = np.asarray(spoof_offset, dtype=float)
        if off.ndim != 2 or off.shape[0] != steps:
            raise ValueError(f"spoof_offset {off.shape}, expected ({steps}, rows)")
        write_dataset(g, "spoof_offset", off, long_name="the spoof's offset on the corrupted "
                                                       "rows (NaN: replay, flip)")
    for label, data in detection.items():
        if label not in g:
            raise ValueError(f"write_simulate_integrity: no policy group {label!r}")
        pg = g[label]
        for name, long_name in STEP_DATASETS.items():
            arr = np.asarray(data[name], dtype=bool if name == "alarm" else float)
            if arr.shape != (runs, steps):
                raise ValueError(f"{label}/{name} {arr.shape}, expected ({runs}, {steps})")
            ds = write_dataset(pg, name, arr, chunks=_run_chunks(arr.shape, arr.itemsize),
                               long_name=long_name)
            ds.dims[0].attach_scale(g["run"])   # the dimensions netCDF readers see
            ds.dims[1].attach_scale(g["step"])
        for name, (long_name, units) in RUN_FIGURES.items():
            arr = np.asarray(data[name], dtype=float)
            if arr.shape != (runs,):
                raise ValueError(f"{label}/{name} {arr.shape}, expected ({runs},)")
            write_dataset(pg, name, arr, long_name=long_name, units=units).dims[0].attach_scale(
                g["run"])
        pg.attrs["false_alarm_rate"] = float(data["false_alarm_rate"])


def read_simulate_integrity(path: str | os.PathLike) -> DetectionData:
    """Read and verify the integrity datasets of ``/simulate`` ({} / None if absent)."""
    path = Path(path)
    with open_result(path) as (f, _info):
        if SIMULATE_GROUP not in f:
            raise UserError(f"{path}: not a simulate file (no /simulate group)")
        g = f[SIMULATE_GROUP]
        runs, steps = int(g.attrs["runs"]), int(g.attrs["steps"])
        offset = read_checked(g["spoof_offset"], path) if isinstance(
            g.get("spoof_offset"), h5py.Dataset) else None
        out = {}
        for label, pg in g.items():
            if not isinstance(pg, h5py.Group) or "statistic" not in pg:
                continue
            data: dict = {}
            for name in list(STEP_DATASETS) + list(RUN_FIGURES):
                if not isinstance(pg.get(name), h5py.Dataset):
                    raise UserError(f"{path}: /simulate/{label} has statistic but no {name}")
                arr = read_checked(pg[name], path)
                want = (runs, steps) if name in STEP_DATASETS else (runs,)
                if arr.shape != want:
                    raise UserError(f"{path}: /simulate/{label}/{name} has shape {arr.shape}, "
                                    f"expected {want}")
                data[name] = arr
            data["false_alarm_rate"] = float(pg.attrs.get("false_alarm_rate", np.nan))
            out[label] = data
        return DetectionData(out, offset)
