"""The ``/detect`` layout: the exact detection figures of ``securetrack detect`` on the
linear plant (:class:`~securetrack_cli.data.detect.DetectData`): ``time`` (steps,) [s],
``policy`` (labels), ``p_detect`` and ``deviation`` (policies, steps), ``arl0``, and the ROC
over a range of detector thresholds: ``roc_threshold`` (the chi2 level or the cusum's h),
``roc_false_alarm`` (alarms per tested step in control) and ``roc_p_detect`` (policies,
thresholds) the detection probability by the attribute ``roc_time`` [s]. Writer and
reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.detect import DetectData
from ..data.provenance import ResultFile
from ..errors import UserError
from .common import DETECT_GROUP, as_text, file_words, read_all, read_checked, require_group, require_members, \
    write_dataset

GROUP = DETECT_GROUP
WHAT = "a detect file"
DATA = DetectData
_ROC = {"threshold": "detector threshold (chi2: the level; cusum: h)",
        "false_alarm": "in-control alarms per tested step",
        "p_detect": "P(detect by roc_time) per policy and threshold"}


def write(f: h5py.File, data: DetectData) -> None:
    """Write ``/detect`` (shapes checked: a mismatch is a ValueError)."""
    steps = np.asarray(data.time).shape[0]
    shape = (len(data.policy), steps)
    if np.shape(data.p_detect) != shape or np.shape(data.deviation) != shape:
        raise ValueError(f"detect: p_detect {np.shape(data.p_detect)}, deviation "
                         f"{np.shape(data.deviation)}, expected {shape}")
    m = np.size(data.roc["threshold"])
    if np.shape(data.roc["p_detect"]) != (len(data.policy), m):
        raise ValueError(f"detect: roc p_detect {np.shape(data.roc['p_detect'])}")
    g = f.create_group(GROUP, track_order=True)
    for key, val in data.attrs.items():
        g.attrs[key] = val
    scales = {
        "time": write_dataset(g, "time", np.asarray(data.time, float), long_name="time [s]",
                              units="s"),
        "policy": write_dataset(g, "policy", np.array([s.encode() for s in data.policy],
                                                      dtype="S"),
                                long_name="policy label", _Encoding="utf-8"),
    }
    for name, ds in scales.items():   # named dimensions for netCDF readers
        ds.make_scale(name)
    unit = file_words(data.info).position_unit()
    two = {"p_detect": "P(an alarm at or after the spoof's start by time t)",
           "deviation": "noise-free position deviation caused by the spoof"
                        + (f" [{unit}]" if unit else "")}
    for name, long_name in two.items():
        ds = write_dataset(g, name, np.asarray(getattr(data, name), float), long_name=long_name)
        ds.dims[0].attach_scale(scales["policy"])
        ds.dims[1].attach_scale(scales["time"])
    write_dataset(g, "arl0", np.asarray(float(data.arl0)),
                  long_name="in-control mean tested steps to a false alarm")
    roc = {name: write_dataset(g, f"roc_{name}", np.asarray(data.roc[name], float),
                               long_name=long_name) for name, long_name in _ROC.items()}
    roc["threshold"].make_scale("roc_threshold")
    roc["false_alarm"].dims[0].attach_scale(roc["threshold"])
    roc["p_detect"].dims[0].attach_scale(scales["policy"])
    roc["p_detect"].dims[1].attach_scale(roc["threshold"])


def read(f: h5py.File, info: ResultFile) -> DetectData:
    """``/detect`` of an open file, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=("time", "policy", "p_detect", "arl0", "deviation")
                    + tuple(f"roc_{name}" for name in _ROC))
    time = read_checked(g["time"], path)
    labels = tuple(as_text(s) for s in read_checked(g["policy"], path))
    p, dev = read_checked(g["p_detect"], path), read_checked(g["deviation"], path)
    shape = (len(labels), time.shape[0])
    if p.shape != shape or dev.shape != shape:
        raise UserError(f"{path}: /detect/p_detect {p.shape} or deviation {dev.shape} "
                        f"does not match {len(labels)} policies x {time.shape[0]} steps")
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()}
    roc = {name: arr for name, arr in zip(_ROC, read_all(
        g, [f"roc_{name}" for name in _ROC], path).values())}
    if roc["p_detect"].shape != (len(labels), roc["threshold"].size):
        raise UserError(f"{path}: /detect/roc_p_detect has shape {roc['p_detect'].shape}")
    return DetectData(info, time, labels, p, float(read_checked(g["arl0"], path)), dev,
                      attrs, roc)
