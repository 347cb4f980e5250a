"""The ``/optimize/robust`` layout: for an attack probability known only to lie in
[low, high], the minimax-regret policy per D and the worst-case policy, with the J-over-alpha
curves of both for the plot."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError
from .common import OPTIMIZE_GROUP, ResultFile, open_result, read_checked, write_dataset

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
