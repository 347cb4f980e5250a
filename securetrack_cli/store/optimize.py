"""The ``/optimize`` layout: the optimal switching matrix P* per (D, alpha) (eq. (24) for any
number of sensors), its J*, regime, box coordinates and KKT multipliers, the regime
boundaries along alpha and the optima the boundary bisection computed."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError
from .common import OPTIMIZE_GROUP, ResultFile, _text, open_result, read_checked, write_dataset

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
    "gradient": (lambda n, d: (d + 1,), np.float64,
                 "exact derivatives of J at the optimum: dJ/dx for each box coordinate "
                 "(one-sided into the box on a bound), then dJ/dalpha; NaN if J* = +inf "
                 "(written with --boundaries exact or --gradient)"),
}
#: Datasets written only when computed (not all NaN); a file without them reads as NaN.
OPTIONAL_DATASETS = ("gradient",)
BOUNDARY_DATASETS = ("wait", "alpha", "alpha_lo", "alpha_hi", "regime_below", "regime_above",
                     "x_below", "x_above", "J_below", "J_above", "method")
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
        if name in OPTIONAL_DATASETS and (name not in arrays
                                          or np.all(np.isnan(np.asarray(arrays[name])))):
            continue  # not computed: not written (read back as NaN)
        arr = np.asarray(arrays[name]).astype(dtype, copy=False)
        if arr.shape != lead + tail(n, d):
            raise ValueError(f"write_optimize: {name} has shape {arr.shape}, expected "
                             f"{lead + tail(n, d)}")
        data[name] = arr
    if "method" not in boundaries:
        boundaries = {**boundaries, "method": ["bisection"] * len(boundaries["alpha"])}
    rows = {name: np.asarray(boundaries[name]) for name in BOUNDARY_DATASETS}
    rows["method"] = np.array([str(m).encode("ascii") for m in rows["method"]], dtype="S12")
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
                              "the regime is regime_below at alpha_lo and regime_above at "
                              "alpha_hi (codes: the /optimize attributes regime_codes, "
                              "regime_labels); x_below, J_below (x_above, J_above): the "
                              "optimum's box coordinates and J* at alpha_lo (alpha_hi); "
                              "method: 'bisection' (alpha = (alpha_lo + alpha_hi) / 2), "
                              "'derivative' (alpha is the root of the derivative condition) "
                              "or 'crossing' (alpha is where two local minima's J cross)")
    for name, arr in rows.items():
        if name == "method":
            write_dataset(b, name, arr)
            continue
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
        names = ("wait", "alpha") + tuple(k for k in OPTIMIZE_DATASETS
                                          if k not in OPTIONAL_DATASETS)
        missing = [k for k in names if not isinstance(g.get(k), h5py.Dataset)]
        bg = g.get("boundaries")
        if not isinstance(bg, h5py.Group):
            missing.append("boundaries")
        else:
            missing += [f"boundaries/{k}" for k in BOUNDARY_DATASETS
                        if k != "method" and not isinstance(bg.get(k), h5py.Dataset)]
        if missing or "regime_codes" not in g.attrs or "regime_labels" not in g.attrs:
            raise UserError(f"{path}: /optimize is incomplete (missing "
                            f"{', '.join(missing) or 'regime attributes'})")
        wait = read_checked(g["wait"], path)
        alpha = read_checked(g["alpha"], path)
        arrays = {k: read_checked(g[k], path) for k in OPTIMIZE_DATASETS if k in g}
        n = int(arrays["policy"].shape[-1]) if arrays["policy"].ndim == 4 else -1
        d = n * (n - 1)
        lead = (len(wait), len(alpha))
        if "gradient" not in arrays and n >= 2:
            arrays["gradient"] = np.full(lead + (d + 1,), np.nan)
        for name, (tail, _dtype, _doc) in OPTIMIZE_DATASETS.items():
            if n < 2 or arrays[name].shape != lead + tail(n, d):
                raise UserError(f"{path}: /optimize/{name} has shape {arrays[name].shape}, "
                                f"the axes say {lead + tail(max(n, 2), max(d, 2))}")
        for name in ("p_star", "q_star"):
            if name in g:
                arrays[name] = read_checked(g[name], path)
        bounds = {k: read_checked(bg[k], path) for k in BOUNDARY_DATASETS if k in bg}
        bounds["method"] = (np.array([_text(m) for m in bounds["method"]], dtype=str)
                            if "method" in bounds else
                            np.array(["bisection"] * len(bounds["alpha"]), dtype=str))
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
