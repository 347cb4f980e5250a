"""The ``/game`` layout: the game between the policy and a strategic jammer
(:class:`~securetrack_cli.data.game.GameData`). Datasets ``wait`` (n_D,) and, one entry
per D, ``V_lead``, ``V_follow``, ``saddle`` (bool), ``policy`` (p, q) of the leader,
``alpha_best``, ``correlation_best`` (the jammer's best response to it), ``derivative``
(its exact dJ/dalpha, dJ/dcorrelation there), ``certified``, ``follower_policy``,
``follower_alpha``, ``follower_correlation``, ``iid_policy``, ``J_iid_policy``, ``map_J``
(J of the leader policy over ``map_alpha`` x ``map_correlation``); with a budget sweep
every one of them has the leading axis ``budget``, else ``budget`` is one number.
Writer and reader."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..data.game import GameData
from ..data.provenance import ResultFile
from ..errors import UserError
from .common import GAME_GROUP, as_text, read_checked, require_group, require_members, \
    write_dataset

GROUP = GAME_GROUP
WHAT = "a game file"
DATA = GameData
_LONG = {
    "V_lead": "min over (p, q) of max over the jammer's law of J_est - cost alpha",
    "V_follow": "max over the jammer's law of min over (p, q) of J_est - cost alpha",
    "saddle": "V_lead = V_follow within the solver's tolerance",
    "policy": "the leader policy (p, q)",
    "alpha_best": "the jammer's best response to the leader policy: jam rate",
    "correlation_best": "the jammer's best response to the leader policy: burst correlation",
    "derivative": "dJ/dalpha, dJ/dcorrelation of the payoff at the best response",
    "certified": "the best response's first- and second-order certificate holds",
    "follower_policy": "the UAV's best response (p, q) to the jammer as leader",
    "follower_alpha": "the jammer as leader: jam rate",
    "follower_correlation": "the jammer as leader: burst correlation",
    "iid_policy": "the policy (p, q) optimal for i.i.d. jamming at alpha = budget",
    "J_iid_policy": "payoff of iid_policy under the jammer's best response to it",
    "map_J": "J_est of the leader policy over map_alpha x map_correlation",
}
_BOOL = ("saddle", "certified")


def write(f: h5py.File, data: GameData) -> None:
    """Write ``/game`` (shapes checked: a mismatch is a ValueError)."""
    nb, nd = len(data.budget), len(data.wait)
    if np.shape(data.V_lead) != (nb, nd):
        raise ValueError(f"game: V_lead {np.shape(data.V_lead)}, expected {(nb, nd)}")
    if not data.budget_sweep and nb != 1:
        raise ValueError("game: several budgets need budget_sweep")
    g = f.create_group(GROUP, track_order=True)
    for key, val in data.attrs.items():
        g.attrs[key] = val
    g.attrs["budget_sweep"] = bool(data.budget_sweep)
    g.attrs["family"] = data.family
    g.attrs["correlation"] = np.asarray(data.correlation, float)
    g.attrs["cost"] = float(data.cost)
    lead = (lambda x: x) if data.budget_sweep else (lambda x: x[0])
    wait = write_dataset(g, "wait", np.asarray(data.wait, np.int64), long_name="D [samples]")
    wait.make_scale("wait")
    budget = write_dataset(g, "budget", lead(np.asarray(data.budget, float)),
                           long_name="the jammer's budget: largest jam rate")
    if data.budget_sweep:
        budget.make_scale("budget")
    for name in GameData.PER_GAME:
        value = np.asarray(getattr(data, name), bool if name in _BOOL else float)
        ds = write_dataset(g, name, lead(value), long_name=_LONG[name])
        if data.budget_sweep:
            ds.dims[0].attach_scale(budget)
        ds.dims[1 if data.budget_sweep else 0].attach_scale(wait)
    write_dataset(g, "map_alpha", lead(np.asarray(data.map_alpha, float)),
                  long_name="the jammer's rates of map_J")
    write_dataset(g, "map_correlation", np.asarray(data.map_correlation, float),
                  long_name="the jammer's correlations of map_J")


def read(f: h5py.File, info: ResultFile) -> GameData:
    """``/game`` of an open file, every dataset verified."""
    path = Path(info.path)
    g = require_group(f, path, GROUP, WHAT)
    require_members(g, path, datasets=("wait", "budget", "map_alpha", "map_correlation")
                    + GameData.PER_GAME)
    sweep = bool(g.attrs.get("budget_sweep", False))
    lead = (lambda x: x) if sweep else (lambda x: x[None])
    wait = read_checked(g["wait"], path).astype(np.int64)
    budget = np.atleast_1d(read_checked(g["budget"], path)).astype(float)
    fields = {name: lead(read_checked(g[name], path)) for name in GameData.PER_GAME}
    for name in _BOOL:
        fields[name] = fields[name].astype(bool)
    if fields["V_lead"].shape != (budget.size, wait.size):
        raise UserError(f"{path}: /game/V_lead has shape {fields['V_lead'].shape}, expected "
                        f"{budget.size} budgets x {wait.size} D")
    skip = {"budget_sweep", "family", "correlation", "cost"}
    attrs = {k: (as_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()
             if k not in skip}
    return GameData(info=info, wait=wait, budget=budget, budget_sweep=sweep,
                    family=as_text(g.attrs["family"]),
                    correlation=np.asarray(g.attrs["correlation"], float),
                    cost=float(g.attrs["cost"]),
                    map_alpha=lead(read_checked(g["map_alpha"], path)),
                    map_correlation=read_checked(g["map_correlation"], path),
                    attrs=attrs, **fields)
