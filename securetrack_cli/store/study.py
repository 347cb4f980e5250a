"""The ``/study`` layout: the optimum of every (D, alpha) of every study point, with one
dimension per study parameter (its values a dimension scale named by its key path, so
xarray opens it under that name), then ``wait`` and ``alpha``; the regime boundaries in
alpha per point, the break-even values and, with ``--simulate``, the Monte Carlo per
point. Writer and reader."""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from ..data.provenance import ResultFile
from ..data.study import BOUNDARY_FIELDS, BREAK_EVEN_FIELDS, SIMULATION_FIELDS, StudyData
from ..errors import UserError
from .common import (STUDY_GROUP, as_text, read_all, read_checked, require_group,
                     require_members, write_dataset)

GROUP = STUDY_GROUP
WHAT = "a study file"
DATA = StudyData
#: The dimension of the points of a paired (``--zip``) study.
POINT_DIM = "point"
_TEXT = ("method",)
_INTEGER = ("point", "parameter", "wait", "regime_below", "regime_above")
_DOCS = {
    "J_star": "J* = J_est(P*), eq. (22), at every study point and (D, alpha)",
    "p_star": "optimal P(S1 -> S2) p*",
    "q_star": "optimal P(S2 -> S1) q*",
    "policy": "optimal switching matrix P* (row i: after sensor i, the next sensor)",
    "regime": "regime code of P* (see the group's regime_codes, regime_labels)",
}


def write(f: h5py.File, data: StudyData) -> None:
    """``/study``; shapes are checked first (ValueError: a programming error)."""
    shape, n = data.shape, data.n_sensors
    lead = shape + (len(data.wait), len(data.alpha))
    for name, tail in (("J_star", ()), ("regime", ()), ("policy", (n, n))):
        if np.shape(getattr(data, name)) != lead + tail:
            raise ValueError(f"study: {name} has shape {np.shape(getattr(data, name))}, "
                             f"expected {lead + tail}")
    g = f.create_group(GROUP)
    for key, val in data.attrs.items():
        g.attrs[key] = val
    g.attrs["parameters"] = json.dumps(list(data.parameters))
    g.attrs["scale"] = json.dumps([bool(data.scale[p]) for p in data.parameters])
    g.attrs["paired"] = bool(data.paired)
    g.attrs["n_sensors"] = n
    codes = sorted(data.regime_names)
    g.attrs["regime_codes"] = np.array(codes, dtype=np.int64)
    g.attrs["regime_labels"] = [data.regime_names[c] for c in codes]
    dims = []
    if data.paired:
        ax = write_dataset(g, POINT_DIM, np.arange(shape[0], dtype=np.int64),
                           long_name="study point")
        ax.make_scale(POINT_DIM)
        dims.append(ax)
        for p in data.parameters:
            ds = write_dataset(g, p, np.asarray(data.values[p], float), long_name=p)
            ds.dims[0].attach_scale(ax)
    else:
        for p in data.parameters:
            ax = write_dataset(g, p, np.asarray(data.values[p], float),
                               long_name=p + (" (factor)" if data.scale[p] else ""))
            ax.make_scale(p)
            dims.append(ax)
    for name, values, long in (("wait", np.asarray(data.wait, np.int64), "S2's wait D [steps]"),
                               ("alpha", np.asarray(data.alpha, float),
                                "attack probability alpha")):
        ax = write_dataset(g, name, values, long_name=long)
        ax.make_scale(name)
        dims.append(ax)
    arrays = {"J_star": np.asarray(data.J_star, float),
              "regime": np.asarray(data.regime, np.int64),
              "policy": np.asarray(data.policy, float)}
    if n == 2:
        arrays["p_star"], arrays["q_star"] = data.p_star, data.q_star
    rows_of = []
    for name in ("from_sensor", "to_sensor"):  # the switching matrix's row and column
        ax = write_dataset(g, name, np.arange(n, dtype=np.int64),
                           long_name=f"{name.split('_')[0]} selectable sensor (from 0)")
        ax.make_scale(name)
        rows_of.append(ax)
    for name, arr in arrays.items():
        ds = write_dataset(g, name, arr, long_name=_DOCS[name])
        for k, ax in enumerate(dims + (rows_of if name == "policy" else [])):
            ds.dims[k].attach_scale(ax)
    if data.J is not None:
        grid = []
        for name in ("p", "q"):
            ax = write_dataset(g, name, np.asarray(getattr(data, name), float),
                               long_name=f"policy grid {name}")
            ax.make_scale(name)
            grid.append(ax)
        cube = np.asarray(data.J, float)
        ds = write_dataset(g, "J", cube, chunks=(1,) * (cube.ndim - 2) + cube.shape[-2:],
                           compress=False, long_name="J_est = tr(Pibar(p, q)) per point")
        for k, ax in enumerate(dims + grid):
            ds.dims[k].attach_scale(ax)
    for sub, table, fields in (("boundaries", data.boundaries, BOUNDARY_FIELDS),
                               ("break_even", data.break_even, BREAK_EVEN_FIELDS)):
        _write_table(g.create_group(sub), table, fields)
    if data.simulation is not None:
        sg = g.create_group("simulation")
        sim = data.simulation
        for key in ("runs", "seed", "wait"):
            sg.attrs[key] = int(sim[key])
        sg.attrs["alpha"] = float(sim["alpha"])
        for name in SIMULATION_FIELDS:
            ds = write_dataset(sg, name, np.asarray(sim[name], float))
            for k, ax in enumerate(dims[:len(shape)]):
                ds.dims[k].attach_scale(ax)


def _write_table(g: h5py.Group, table: dict, fields: tuple[str, ...]) -> None:
    lengths = {len(np.asarray(table[k])) for k in fields}
    if len(lengths) != 1:
        raise ValueError(f"study: the {g.name} arrays differ in length")
    row = write_dataset(g, "row", np.arange(lengths.pop(), dtype=np.int64))
    row.make_scale("row")
    for name in fields:
        arr = np.asarray(table[name])
        if name in _TEXT:
            arr = np.array([str(m).encode("ascii") for m in arr], dtype="S12")
        else:
            arr = arr.astype(np.int64 if name in _INTEGER else float)
        write_dataset(g, name, arr).dims[0].attach_scale(row)


def read(f: h5py.File, info: ResultFile) -> StudyData:
    """``/study`` of an open file, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=("wait", "alpha", "J_star", "regime", "policy"),
                    attrs=("parameters", "scale", "paired", "regime_codes", "regime_labels"),
                    groups=("boundaries", "break_even"))
    try:
        params = tuple(str(p) for p in json.loads(as_text(g.attrs["parameters"])))
        scale = [bool(s) for s in json.loads(as_text(g.attrs["scale"]))]
    except (ValueError, TypeError):
        raise UserError(f"{path}: /study: damaged parameters attribute") from None
    require_members(g, path, datasets=params)
    values = read_all(g, params, path)
    arrays = read_all(g, ("wait", "alpha", "J_star", "regime", "policy"), path)
    paired = bool(g.attrs["paired"])
    shape = ((len(values[params[0]]),) if paired else
             tuple(len(values[p]) for p in params))
    lead = shape + (len(arrays["wait"]), len(arrays["alpha"]))
    if arrays["J_star"].shape != lead or arrays["regime"].shape != lead:
        raise UserError(f"{path}: /study/J_star has shape {arrays['J_star'].shape}, the "
                        f"dimensions say {lead}")
    tables = {}
    for sub, fields in (("boundaries", BOUNDARY_FIELDS), ("break_even", BREAK_EVEN_FIELDS)):
        require_members(g[sub], path, datasets=fields)
        t = read_all(g[sub], fields, path)
        for name in _TEXT:
            t[name] = np.array([as_text(m) for m in t[name]], dtype=str)
        if len({len(v) for v in t.values()}) != 1:
            raise UserError(f"{path}: /study/{sub} datasets differ in length")
        tables[sub] = t
    simulation = None
    if isinstance(g.get("simulation"), h5py.Group):
        sg = g["simulation"]
        require_members(sg, path, datasets=SIMULATION_FIELDS,
                        attrs=("runs", "seed", "wait", "alpha"))
        simulation = {k: int(sg.attrs[k]) for k in ("runs", "seed", "wait")}
        simulation["alpha"] = float(sg.attrs["alpha"])
        simulation.update({k: read_checked(sg[k], path) for k in SIMULATION_FIELDS})
    cube = {}
    if isinstance(g.get("J"), h5py.Dataset):
        require_members(g, path, datasets=("p", "q"))
        cube = read_all(g, ("J", "p", "q"), path)
        if cube["J"].shape != lead + (len(cube["p"]), len(cube["q"])):
            raise UserError(f"{path}: /study/J has shape {cube['J'].shape}, the dimensions "
                            f"say {lead + (len(cube['p']), len(cube['q']))}")
    codes = [int(c) for c in np.asarray(g.attrs["regime_codes"]).ravel()]
    labels = [as_text(v) for v in np.asarray(g.attrs["regime_labels"]).ravel()]
    skip = ("parameters", "scale", "paired", "n_sensors", "regime_codes", "regime_labels")
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()
             if k not in skip}
    return StudyData(info=info, parameters=params, values=values,
                     scale=dict(zip(params, scale)), paired=paired,
                     boundaries=tables["boundaries"], break_even=tables["break_even"],
                     regime_names=dict(zip(codes, labels)), attrs=attrs,
                     simulation=simulation, **arrays, **cube)
