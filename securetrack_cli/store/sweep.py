"""The ``/sweep`` layout: J = tr(Pibar(p, q)) of eq. (22) over (D, alpha, p, q), the axes as
dimension scales, and the optima (p*, q*, J*) of eq. (24) per (D, alpha); its writer and
its reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.provenance import ResultFile
from ..data.sweep import SweepData
from ..errors import UserError
from .common import (SWEEP_GROUP, file_words, read_all, require_group, require_members,
                     transition_name, write_dataset)

GROUP = SWEEP_GROUP
WHAT = "a sweep file"
DATA = SweepData
_ARRAYS = ("alpha", "wait", "p", "q", "J", "p_star", "q_star", "J_star")


def write(f: h5py.File, data: SweepData) -> None:
    """``/sweep``: the axes as dimension scales of J (n_D, n_alpha, n_p, n_q)."""
    words = file_words(data.info)
    g = f.create_group(GROUP)
    g.attrs["tol"] = float(data.tol)
    g.attrs["max_iter"] = int(data.max_iter)
    g.attrs["description"] = ("J = tr(Pibar(p, q)), eq. (22); +inf where the bound diverges, "
                              "NaN at p = q = 0; optima per eq. (24)")
    axes = {
        "wait": write_dataset(g, "wait", np.asarray(data.wait, dtype=np.int64),
                              long_name=f"{words.sensor_word(1)} wait D [steps]"),
        "alpha": write_dataset(g, "alpha", np.asarray(data.alpha, float),
                               long_name="attack probability alpha"),
        "p": write_dataset(g, "p", np.asarray(data.p, float), long_name=f"{transition_name(words, 0, 1)} p"),
        "q": write_dataset(g, "q", np.asarray(data.q, float), long_name=f"{transition_name(words, 1, 0)} q"),
    }
    for ax in axes.values():
        ax.make_scale(ax.name.rsplit("/", 1)[-1])
    n_p, n_q = len(data.p), len(data.q)
    # J is not compressed: float64 mantissas of a smooth function gain only about 25 %
    # from shuffle + gzip (25 -> 18 MB for Fig. 2), which cost 10x the write time (0.37 s
    # of a 2 s cached re-run). Chunks of one slice and fletcher32 stay.
    jd = write_dataset(g, "J", np.asarray(data.J, float), chunks=(1, 1, n_p, n_q),
                       compress=False, long_name="J_est = tr(Pibar(p, q))")
    for dim, name in enumerate(("wait", "alpha", "p", "q")):
        jd.dims[dim].attach_scale(axes[name])
    for name in ("p_star", "q_star", "J_star"):
        ds = write_dataset(g, name, np.asarray(getattr(data, name), float),
                           long_name=f"optimal {name}, eq. (24)")
        ds.dims[0].attach_scale(axes["wait"])
        ds.dims[1].attach_scale(axes["alpha"])


def read(f: h5py.File, info: ResultFile) -> SweepData:
    """``/sweep`` of an open file, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=_ARRAYS)
    arrays = read_all(g, _ARRAYS, path)
    shape = (len(arrays["wait"]), len(arrays["alpha"]), len(arrays["p"]), len(arrays["q"]))
    if arrays["J"].shape != shape or arrays["p_star"].shape != shape[:2]:
        raise UserError(f"{path}: /sweep/J has shape {arrays['J'].shape}, axes say {shape}")
    return SweepData(info=info, tol=float(g.attrs.get("tol", np.nan)),
                     max_iter=int(g.attrs.get("max_iter", 0)), **arrays)
