"""The ``/optimize`` layout: the optimal switching matrix P* per (D, alpha) (eq. (24) for any
number of sensors), its J*, regime, box coordinates and KKT multipliers, the regime
boundaries along alpha and the optima the boundary search computed; and
``/optimize/robust``: the robust policies for an interval of alpha; ``/optimize/reach_limited``:
the least-J policy within a stealthy-reach limit. Writer and reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.optimize import (BOUNDARY_FIELDS, SAMPLE_FIELDS, OptimizeData, ReachLimited,
                             RobustData)
from ..data.provenance import ResultFile
from ..errors import UserError
from ..model.chain import free_coordinates
from .common import (OPTIMIZE_GROUP, as_text, file_words, read_all, read_checked, require_group,
                     require_members, transition_name, write_dataset)

GROUP = OPTIMIZE_GROUP
WHAT = "an optimize file"
DATA = OptimizeData

#: Datasets of ``/optimize`` indexed (D, alpha, ...), with their trailing shape in terms of
#: N (sensors) and d = N (N - 1) (box coordinates), dtype and long name.
DATASETS = {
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
#: Written only when computed (not all NaN); a file without it reads as NaN.
OPTIONAL = ("gradient",)
_INTEGER = ("wait", "regime_below", "regime_above", "regime")
_BOUNDARIES_DOC = (
    "one row per change of the optimal policy's regime along alpha: the regime is "
    "regime_below at alpha_lo and regime_above at alpha_hi (codes: the /optimize "
    "attributes regime_codes, regime_labels); x_below, J_below (x_above, J_above): the "
    "optimum's box coordinates and J* at alpha_lo (alpha_hi); method: 'bisection' (alpha = "
    "(alpha_lo + alpha_hi) / 2), 'derivative' (alpha is the root of the derivative "
    "condition) or 'crossing' (alpha is where two local minima's J cross)")
_SAMPLES_DOC = ("optima computed by the boundary bisection between the alpha axis points "
                "(one row each): wait, alpha, J_star, regime, x (box coordinates, (p*, q*) "
                "for N = 2)")


def write(f: h5py.File, data: OptimizeData) -> None:
    """``/optimize`` (and ``/optimize/robust`` when ``data.robust``); shapes are checked
    before anything is written (ValueError: a programming error)."""
    n, lead = data.n_sensors, (len(data.wait), len(data.alpha))
    d = n * (n - 1)
    arrays = {}
    for name, (tail, dtype, _doc) in DATASETS.items():
        arr = np.asarray(getattr(data, name)).astype(dtype, copy=False)
        if name in OPTIONAL and np.all(np.isnan(arr)):
            continue  # not computed: not written (read back as NaN)
        if arr.shape != lead + tail(n, d):
            raise ValueError(f"optimize: {name} has shape {arr.shape}, expected "
                             f"{lead + tail(n, d)}")
        arrays[name] = arr
    rows = {name: np.asarray(data.boundaries[name]) for name in BOUNDARY_FIELDS}
    rows["method"] = np.array([str(m).encode("ascii") for m in rows["method"]], dtype="S12")
    smp = {name: np.asarray(data.samples[name]) for name in SAMPLE_FIELDS}
    for label, table, wide in (("boundary", rows, ("x_below", "x_above")),
                               ("sample", smp, ("x",))):
        count = len(table["alpha"])
        if len({len(v) for v in table.values()}) != 1 or \
                any(table[k].shape != (count, d) for k in wide):
            raise ValueError(f"optimize: {label} arrays must have one row each ({wide}: "
                             f"(n, {d}))")
    g = f.create_group(GROUP)
    for key, val in data.attrs.items():
        g.attrs[key] = val
    g.attrs["n_sensors"] = n
    codes = sorted(data.regime_names)
    g.attrs["regime_codes"] = np.array(codes, dtype=np.int64)
    g.attrs["regime_labels"] = [data.regime_names[c] for c in codes]
    words = file_words(data.info)
    axes = {
        "wait": write_dataset(g, "wait", np.asarray(data.wait, np.int64),
                              long_name=f"{words.sensor_word(1)} wait D [steps]"),
        "alpha": write_dataset(g, "alpha", np.asarray(data.alpha, float),
                               long_name="attack probability alpha"),
    }
    for ax in axes.values():
        ax.make_scale(ax.name.rsplit("/", 1)[-1])
    docs = {k: v[2] for k, v in DATASETS.items()}
    if n == 2:
        arrays["p_star"], arrays["q_star"] = arrays["x"][..., 0], arrays["x"][..., 1]
        docs.update(p_star=f"optimal {transition_name(words, 0, 1)} p*",
                    q_star=f"optimal {transition_name(words, 1, 0)} q*")
    for name, arr in arrays.items():
        ds = write_dataset(g, name, arr, long_name=docs[name])
        ds.dims[0].attach_scale(axes["wait"])
        ds.dims[1].attach_scale(axes["alpha"])
    for sub, table, doc in (("boundaries", rows, _BOUNDARIES_DOC),
                            ("samples", smp, _SAMPLES_DOC)):
        sg = g.create_group(sub)
        sg.attrs["description"] = doc
        for name, arr in table.items():
            if name != "method":
                arr = arr.astype(np.int64 if name in _INTEGER else float)
            write_dataset(sg, name, arr)
    if data.robust is not None:
        write_robust(g, data.robust, words)
    if data.reach_limited is not None:
        write_reach_limited(g, data.reach_limited, axes)


def read(f: h5py.File, info: ResultFile) -> OptimizeData:
    """``/optimize`` of an open file (with ``/optimize/robust`` if it holds one), every
    dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=("wait", "alpha") + tuple(
        k for k in DATASETS if k not in OPTIONAL), attrs=("regime_codes", "regime_labels"),
        groups=("boundaries", "samples"))
    require_members(g["boundaries"], path, datasets=[k for k in BOUNDARY_FIELDS
                                                     if k != "method"])
    require_members(g["samples"], path, datasets=SAMPLE_FIELDS)
    wait, alpha = read_checked(g["wait"], path), read_checked(g["alpha"], path)
    arrays = read_all(g, [k for k in DATASETS if k in g], path)
    n = int(arrays["policy"].shape[-1]) if arrays["policy"].ndim == 4 else -1
    d, lead = n * (n - 1), (len(wait), len(alpha))
    if "gradient" not in arrays and n >= 2:
        arrays["gradient"] = np.full(lead + (d + 1,), np.nan)
    for name, (tail, _dtype, _doc) in DATASETS.items():
        if n < 2 or arrays[name].shape != lead + tail(n, d):
            raise UserError(f"{path}: /optimize/{name} has shape {arrays[name].shape}, "
                            f"the axes say {lead + tail(max(n, 2), max(d, 2))}")
    bg = g["boundaries"]
    bounds = read_all(bg, [k for k in BOUNDARY_FIELDS if k in bg], path)
    bounds["method"] = (np.array([as_text(m) for m in bounds["method"]], dtype=str)
                        if "method" in bounds else
                        np.array(["bisection"] * len(bounds["alpha"]), dtype=str))
    samples = read_all(g["samples"], SAMPLE_FIELDS, path)
    for sub, table in (("boundaries", bounds), ("samples", samples)):
        if len({len(v) for v in table.values()}) != 1:
            raise UserError(f"{path}: /optimize/{sub} datasets differ in length")
    codes = [int(c) for c in np.asarray(g.attrs["regime_codes"]).ravel()]
    labels = [as_text(v) for v in np.asarray(g.attrs["regime_labels"]).ravel()]
    if len(codes) != len(labels):
        raise UserError(f"{path}: /optimize regime_codes and regime_labels differ in length")
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()
             if k not in ("regime_codes", "regime_labels", "n_sensors")}
    robust = read_robust(g[ROBUST], path) if isinstance(g.get(ROBUST), h5py.Group) else None
    limited = (read_reach_limited(g[REACH_LIMITED], path, lead)
               if isinstance(g.get(REACH_LIMITED), h5py.Group) else None)
    return OptimizeData(info=info, wait=wait, alpha=alpha, boundaries=bounds,
                        samples=samples, regime_names=dict(zip(codes, labels)), attrs=attrs,
                        robust=robust, reach_limited=limited, **arrays)


# --------------------------------------------------------------------------- /optimize/robust

ROBUST = "robust"
#: Per-D datasets of ``/optimize/robust``, of ``/optimize/robust/worst_case`` (the
#: RobustData field each holds) and of the optional ``/optimize/robust/curves``.
ROBUST_DATASETS = {"p": "p", "q": "q", "regret": "regret", "alpha_worst": "alpha_worst"}
WORST_CASE_DATASETS = {"p": "worst_p", "q": "worst_q", "J_worst": "J_worst"}
CURVE_DATASETS = ("alpha", "J_star", "J_robust", "J_worst_case")
_ROBUST_LONG = {"regret": "max over alpha of J / J* - 1", "alpha_worst": "alpha of that max",
                "J_worst": "max over alpha in [low, high] of J (= J*(high))"}


def write_robust(g: h5py.Group, rob: RobustData, words=None) -> None:
    """``robust/{wait, low, high, p, q, regret, alpha_worst}``, ``robust/worst_case/{p, q,
    J_worst}`` and ``robust/curves`` inside the group ``g`` (``/optimize``), every per-D
    dataset on the dimension scale ``wait``; shapes checked first (ValueError). ``words``:
    the scenario's :class:`~securetrack_cli.model.naming.Names` for the attributes."""
    wait = np.asarray(rob.wait, dtype=np.int64)
    if not 0.0 <= float(rob.low) <= float(rob.high) <= 1.0:
        raise ValueError(f"robust: need 0 <= low <= high <= 1, got {rob.low}, {rob.high}")
    for field in list(ROBUST_DATASETS.values()) + list(WORST_CASE_DATASETS.values()):
        if np.shape(getattr(rob, field)) != wait.shape:
            raise ValueError(f"robust: {field} has shape {np.shape(getattr(rob, field))}, "
                             f"expected {wait.shape}")
    if rob.curves is not None:
        shape = np.shape(rob.curves["alpha"])
        if set(rob.curves) != set(CURVE_DATASETS) or len(shape) != 2 or \
                shape[0] != wait.size or any(np.shape(rob.curves[k]) != shape
                                             for k in CURVE_DATASETS):
            raise ValueError(f"robust: curves need exactly {CURVE_DATASETS}, all "
                             f"({wait.size}, n)")
    rg = g.create_group(ROBUST)
    rg.attrs["description"] = ("minimax regret: the policy minimising max over alpha in "
                               "[low, high] of J(p, q, alpha) / J*(alpha) - 1 (continuous "
                               "alpha); worst_case: min over policies of max over alpha of J "
                               "(the optimum at high, J being non-decreasing in alpha); "
                               "the attribute free of p and q: 1 where J does not depend on "
                               "it (p on q = 0, q on p = 0), set to 1 by the tie rule")
    words = file_words(None) if words is None else words
    long = dict(_ROBUST_LONG, p=f"{transition_name(words, 0, 1)} p",
                q=f"{transition_name(words, 1, 0)} q")
    scale = write_dataset(rg, "wait", wait, long_name=f"{words.sensor_word(1)} wait D [steps]")
    scale.make_scale("wait")
    write_dataset(rg, "low", np.float64(rob.low), long_name="lowest alpha of the interval")
    write_dataset(rg, "high", np.float64(rob.high), long_name="highest alpha of the interval")
    wg = rg.create_group("worst_case")
    free = {rg.name: dict(zip("pq", free_coordinates(rob.p, rob.q))),
            wg.name: dict(zip("pq", free_coordinates(rob.worst_p, rob.worst_q)))}
    for grp, names in ((rg, ROBUST_DATASETS), (wg, WORST_CASE_DATASETS)):
        for name, field in names.items():
            ds = write_dataset(grp, name, np.asarray(getattr(rob, field), dtype=float),
                               long_name=long[name])
            ds.dims[0].attach_scale(scale)
            if name in free[grp.name]:  # per D: 1 where J does not depend on it
                ds.attrs["free"] = free[grp.name][name].astype(np.int8)
    if rob.curves is not None:
        cg = rg.create_group("curves")
        cg.attrs["description"] = ("J over alpha in [low, high] for the plot: J*(alpha), the "
                                   "minimax-regret and the worst-case policy's J")
        for name in CURVE_DATASETS:
            ds = write_dataset(cg, name, np.asarray(rob.curves[name], dtype=float))
            ds.dims[0].attach_scale(scale)


def read_robust(rg: h5py.Group, path: Path) -> RobustData:
    """The :class:`RobustData` of an ``/optimize/robust`` group, every dataset verified."""
    require_members(rg, path, datasets=("wait", "low", "high") + tuple(ROBUST_DATASETS),
                    groups=("worst_case",))
    require_members(rg["worst_case"], path, datasets=WORST_CASE_DATASETS)
    a = read_all(rg, ("wait", "low", "high") + tuple(ROBUST_DATASETS), path)
    w = read_all(rg["worst_case"], WORST_CASE_DATASETS, path)
    n_d = a["wait"].shape
    bad = [n for n in ROBUST_DATASETS if a[n].shape != n_d]
    bad += [f"worst_case/{n}" for n in WORST_CASE_DATASETS if w[n].shape != n_d]
    if bad or a["low"].shape != () or a["high"].shape != ():
        raise UserError(f"{path}: /optimize/robust: {', '.join(bad) or 'low/high'} do not "
                        f"match wait {n_d}")
    curves = None
    if isinstance(rg.get("curves"), h5py.Group):
        require_members(rg["curves"], path, datasets=CURVE_DATASETS)
        curves = read_all(rg["curves"], CURVE_DATASETS, path)
        shapes = {c.shape for c in curves.values()}
        if len(shapes) != 1 or len(next(iter(shapes))) != 2 or \
                next(iter(shapes))[0] != n_d[0]:
            raise UserError(f"{path}: /optimize/robust/curves shapes {sorted(shapes)} do not "
                            f"match wait {n_d}")
    return RobustData(wait=a["wait"], low=float(a["low"]), high=float(a["high"]),
                      curves=curves, **{f: a[n] for n, f in ROBUST_DATASETS.items()},
                      **{f: w[n] for n, f in WORST_CASE_DATASETS.items()})


# --------------------------------------------------------------------------- /optimize/reach_limited

REACH_LIMITED = "reach_limited"
#: Datasets of ``/optimize/reach_limited``, each (D, alpha, ...), with their long names
#: (``policy`` (N, N); for two sensors ``p`` and ``q`` are written beside it).
REACH_DATASETS = {
    "policy": "switching matrix of the least-J policy within the reach limit (else of the "
              "least reach)",
    "J": "its J_est (eq. 22)",
    "reach": "its clairvoyant stealthy steady reach [m] (mean over the runs at the end)",
    "reach_star": "the steady reach of the optimum P* [m]",
    "evaluated": "policies whose reach was computed (in increasing J, P* first)",
}
#: Scalar attributes of the group (the ReachLimited field each holds).
REACH_ATTRS = {"reach_limit": "limit", "level": "level", "step": "step"}


def write_reach_limited(g: h5py.Group, rl: ReachLimited, axes: dict) -> None:
    """``reach_limited/{policy, J, reach, reach_star, evaluated}`` (D, alpha, ...) inside
    ``g`` (``/optimize``) on its dimension scales ``axes`` (and ``p``, ``q`` for two
    sensors), the limit, level, step and the flight as attributes; shapes checked first
    (ValueError)."""
    lead = (axes["wait"].shape[0], axes["alpha"].shape[0])
    n = np.shape(rl.policy)[-1]
    for name in REACH_DATASETS:
        want = lead + ((n, n) if name == "policy" else ())
        if np.shape(getattr(rl, name)) != want:
            raise ValueError(f"reach_limited: {name} has shape {np.shape(getattr(rl, name))}, "
                             f"expected {want}")
    rg = g.create_group(REACH_LIMITED)
    rg.attrs["description"] = (
        "at every (D, alpha): the policy with the least J_est whose clairvoyant stealthy "
        "steady reach is at most reach_limit, among P* and, for two sensors, the (p, q) "
        "grid of step `step` (p = q = 0 left out), for more, P* moved toward each sensor "
        "alone by step, 2 step, ..., 1; where none is, the least reach (reach > "
        "reach_limit); the spoofer accepts the per-step alarm probability level")
    for attr, field in REACH_ATTRS.items():
        rg.attrs[attr] = float(getattr(rl, field))
    for key, val in rl.attrs.items():
        rg.attrs[key] = val
    arrays = {name: np.asarray(getattr(rl, name), np.int64 if name == "evaluated" else float)
              for name in REACH_DATASETS}
    long = dict(REACH_DATASETS)
    if n == 2:
        arrays.update(p=arrays["policy"][..., 0, 1], q=arrays["policy"][..., 1, 0])
        long.update(p="p of that policy", q="q of that policy")
    for name, arr in arrays.items():
        ds = write_dataset(rg, name, arr, long_name=long[name])
        ds.dims[0].attach_scale(axes["wait"])
        ds.dims[1].attach_scale(axes["alpha"])


def read_reach_limited(rg: h5py.Group, path: Path, lead: tuple[int, int]) -> ReachLimited:
    """The :class:`ReachLimited` of an ``/optimize/reach_limited`` group, every dataset
    verified against the axes (``lead``: (n_D, n_alpha))."""
    require_members(rg, path, datasets=tuple(REACH_DATASETS), attrs=tuple(REACH_ATTRS))
    a = read_all(rg, tuple(REACH_DATASETS), path)
    n = a["policy"].shape[-1] if a["policy"].ndim == 4 else -1
    bad = [k for k in REACH_DATASETS
           if a[k].shape != lead + ((n, n) if k == "policy" else ())]
    if bad:
        raise UserError(f"{path}: /optimize/reach_limited: {', '.join(bad)} do not match the "
                        f"axes {lead}")
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in rg.attrs.items()
             if k not in REACH_ATTRS and k != "description"}
    return ReachLimited(attrs=attrs, **{f: float(rg.attrs[k]) for k, f in REACH_ATTRS.items()},
                        **a)
