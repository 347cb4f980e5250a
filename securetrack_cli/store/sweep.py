"""The ``/sweep`` layout: J = tr(Pibar(p, q)) of eq. (22) over (D, alpha, p, q), and the
optima (p*, q*, J*) of eq. (24) per (D, alpha)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError
from .common import SWEEP_GROUP, ResultFile, open_result, read_checked, write_dataset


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
