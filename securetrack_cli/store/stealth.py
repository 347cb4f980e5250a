"""The ``/stealth`` layout: the clairvoyant stealthy reach of ``securetrack stealth``
(:class:`~securetrack_cli.data.stealth.StealthData`): ``policy`` (labels), ``time`` (T,)
[s], ``reach`` (policy, run, time), ``reach_mean`` and ``reach_p95`` (policy, time),
``reach_steady`` and ``J`` (policy,), the attributes (``level`` and the rest); with a
frontier, ``/stealth/frontier``: the grid's ``p``, ``q``, ``J``, ``reach_steady``, the
frontier's indices ``pareto`` and the attributes ``chosen``, ``reach_limit``. Writer and
reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.provenance import ResultFile
from ..data.stealth import Frontier, StealthData
from ..errors import UserError
from .common import STEALTH_GROUP, as_text, read_all, read_checked, require_group, \
    require_members, write_dataset

GROUP = STEALTH_GROUP
WHAT = "a stealth file"
DATA = StealthData
#: The per-policy datasets: name -> long name.
PER_POLICY = {"reach_steady": "mean reach over runs at the last time [m]",
              "J": "J_est of eq. (22), the bound under jamming"}
PER_TIME = {"reach_mean": "mean reach over runs [m]",
            "reach_p95": "95th percentile of the reach over runs [m]"}
GRID = {"p": "p of the grid policy", "q": "q of the grid policy",
        "J": "J_est of eq. (22)", "reach_steady": "mean reach at the last time [m]"}


def write(f: h5py.File, data: StealthData) -> None:
    """Write ``/stealth`` (shapes checked: a mismatch is a ValueError)."""
    n_pol, n_t = len(data.policy), np.size(data.time)
    reach = np.asarray(data.reach, float)
    if reach.ndim != 3 or reach.shape[0] != n_pol or reach.shape[2] != n_t:
        raise ValueError(f"stealth: reach {reach.shape}, expected ({n_pol}, runs, {n_t})")
    for name in PER_TIME:
        if np.shape(getattr(data, name)) != (n_pol, n_t):
            raise ValueError(f"stealth: {name} {np.shape(getattr(data, name))}")
    for name in PER_POLICY:
        if np.shape(getattr(data, name)) != (n_pol,):
            raise ValueError(f"stealth: {name} {np.shape(getattr(data, name))}")
    g = f.create_group(GROUP, track_order=True)
    for key, val in data.attrs.items():
        g.attrs[key] = val
    scales = {
        "time": write_dataset(g, "time", np.asarray(data.time, float), long_name="time [s]",
                              units="s"),
        "policy": write_dataset(g, "policy", np.array([s.encode() for s in data.policy],
                                                      dtype="S"),
                                long_name="policy label", _Encoding="utf-8"),
        "run": write_dataset(g, "run", np.arange(reach.shape[1], dtype=np.int64),
                             long_name="run i: simulate's run i (its mode path)"),
    }
    for name, ds in scales.items():
        ds.make_scale(name)
    ds = write_dataset(g, "reach", reach, long_name="clairvoyant stealthy reach [m]",
                       units="m")
    for dim, name in enumerate(("policy", "run", "time")):
        ds.dims[dim].attach_scale(scales[name])
    for name, long_name in PER_TIME.items():
        ds = write_dataset(g, name, np.asarray(getattr(data, name), float),
                           long_name=long_name, units="m")
        ds.dims[0].attach_scale(scales["policy"])
        ds.dims[1].attach_scale(scales["time"])
    for name, long_name in PER_POLICY.items():
        ds = write_dataset(g, name, np.asarray(getattr(data, name), float),
                           long_name=long_name)
        ds.dims[0].attach_scale(scales["policy"])
    fr = data.frontier
    if fr is not None:
        fg = g.create_group("frontier", track_order=True)
        for name, long_name in GRID.items():
            write_dataset(fg, name, np.asarray(getattr(fr, name), float), long_name=long_name)
        write_dataset(fg, "pareto", np.asarray(fr.pareto, np.int64),
                      long_name="indices of the Pareto frontier, by increasing J")
        fg.attrs["chosen"] = int(fr.chosen)
        fg.attrs["reach_limit"] = float(fr.reach_limit)


def read(f: h5py.File, info: ResultFile) -> StealthData:
    """``/stealth`` of an open file, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    names = ("time", "policy", "reach") + tuple(PER_TIME) + tuple(PER_POLICY)
    require_members(g, path, datasets=names)
    arrays = read_all(g, names, path)
    labels = tuple(as_text(s) for s in arrays.pop("policy"))
    n_pol, n_t = len(labels), arrays["time"].shape[0]
    reach = arrays["reach"]
    if reach.ndim != 3 or reach.shape[0] != n_pol or reach.shape[2] != n_t or any(
            arrays[n].shape != (n_pol, n_t) for n in PER_TIME) or any(
            arrays[n].shape != (n_pol,) for n in PER_POLICY):
        raise UserError(f"{path}: /stealth datasets do not match {n_pol} policies x "
                        f"{n_t} times")
    frontier = None
    if isinstance(g.get("frontier"), h5py.Group):
        fg = g["frontier"]
        require_members(fg, path, datasets=tuple(GRID) + ("pareto",),
                        attrs=("chosen", "reach_limit"))
        grid = read_all(fg, GRID, path)
        if len({a.shape for a in grid.values()}) != 1:
            raise UserError(f"{path}: /stealth/frontier datasets differ in length")
        frontier = Frontier(**grid, pareto=read_checked(fg["pareto"], path),
                            chosen=int(fg.attrs["chosen"]),
                            reach_limit=float(fg.attrs["reach_limit"]))
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()}
    return StealthData(info, labels, attrs=attrs, frontier=frontier, **arrays)
