"""Cache keys: one recipe for every cached result.

A key is the sha256 of a JSON payload (sorted keys) of exactly what determines the
numbers: the physics hash of the scenario, the grids, the solver settings and the
algorithms' versions, never names or file paths. The sweep caches one (D, alpha) slice of
J per key; ``optimize`` one slice optimum, one boundary search, one slice's derivatives
and one D's robust policies per key; ``simulate`` one D's robust policy per key.
"""
from __future__ import annotations

import hashlib
import json

from ..policy.descent import DESCENT_VERSION
from ..policy.regimes import ALPHA_XTOL
from ..policy.search import OPTIMIZER_VERSION, REFINE_TOL

#: Bumped whenever the paper-structure solver could give different numbers for the same inputs.
SOLVER_VERSION = "2"
#: The same for the general-scenario kernel, recorded in the keys of the scenarios it solves
#: only: "3" moved its numbers at the 1e-15 level.
GENERAL_SOLVER_VERSION = "3"
#: Bumped whenever the exact boundaries, the stored derivatives or the robust policies
#: could change.
EXACT_VERSION = "1"
GRADIENT_VERSION = "1"
ROBUST_VERSION = "1"


def digest(payload: dict) -> str:
    """The key of a payload: sha256 of its JSON with sorted keys."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def solver_version(scenario) -> str:
    """The solver version in a scenario's keys: the paper kernel's where the bound solves
    the system with it, plus the general kernel's for every other scenario."""
    from ..bound.solve import capabilities

    if capabilities(scenario.system()).kernel == "paper":
        return SOLVER_VERSION
    return f"{SOLVER_VERSION}+general{GENERAL_SOLVER_VERSION}"


def sweep_slice_keys(scenario, slices: list[tuple[int, float]]) -> list[str]:
    """The key of each (D, alpha) slice of J over the scenario's p-q grid; the part shared
    by all slices (physics hash, grids) is computed once."""
    base = {
        "physics": scenario.physics_sha256(),
        "p": [repr(float(v)) for v in scenario.p],
        "q": [repr(float(v)) for v in scenario.q],
        "tol": repr(float(scenario.tol)),
        "max_iter": int(scenario.max_iter),
        "solver": solver_version(scenario),
    }
    return [digest(dict(base, wait=int(wait), alpha=repr(float(alpha))))
            for wait, alpha in slices]


def sweep_slice_key(scenario, wait: int, alpha: float) -> str:
    """The key of one (D, alpha) slice of J (see :func:`sweep_slice_keys`)."""
    return sweep_slice_keys(scenario, [(wait, alpha)])[0]


def _optimize_base(scenario, start: str, search: str = "pattern") -> dict:
    base = {"what": "optimize", "physics": scenario.physics_sha256(),
            "n_sensors": scenario.system().n_selectable, "start": start,
            "tol": repr(min(float(scenario.tol), REFINE_TOL)),
            "max_iter": int(scenario.max_iter), "optimizer": OPTIMIZER_VERSION,
            "solver": solver_version(scenario)}
    if search != "pattern":  # the pattern search's keys are what they always were
        base["search"] = f"{search} {DESCENT_VERSION}"
    return base


def optimize_slice_key(scenario, wait: int, alpha: float, start: str,
                       search: str = "pattern") -> str:
    """The key of one (D, alpha) optimum: physics, D, alpha, the start grid, the search
    ('pattern' or 'gradient'), solver and optimizer versions."""
    return digest({**_optimize_base(scenario, start, search), "wait": int(wait),
                   "alpha": repr(float(alpha))})


def optimize_boundary_key(scenario, wait: int, lo: float, hi: float, x_lo, x_hi,
                          search: str = "pattern", exact: bool = False) -> str:
    """The key of the boundary search between two slice optima (value: rows of (alpha_lo,
    alpha_hi, class below, class above), ``exact``: with each root and its method)."""
    key = digest({**_optimize_base(scenario, "coarse", search), "what": "optimize-boundary",
                  "wait": int(wait), "lo": repr(float(lo)), "hi": repr(float(hi)),
                  "x_lo": [repr(float(v)) for v in x_lo],
                  "x_hi": [repr(float(v)) for v in x_hi], "xtol": repr(ALPHA_XTOL)})
    if not exact:
        return key
    return digest({"what": "optimize-boundary-exact", "bisection": key,
                   "version": EXACT_VERSION})


def optimize_gradient_key(slice_key: str) -> str:
    """The key of the exact derivatives at the optimum stored under ``slice_key``."""
    return digest({"what": "optimize-gradient", "slice": slice_key,
                   "version": GRADIENT_VERSION})


def start_grid_key(p, q, tol) -> str:
    """The ``start`` of the optimize keys when a sweep's p-q slices start the search."""
    return digest({"p": [repr(float(v)) for v in p], "q": [repr(float(v)) for v in q],
                   "tol": repr(float(tol))})


def robust_key(scenario, wait: int, low: float, high: float, optimum: str) -> str:
    """The key of one D's robust policies over [low, high]: the physics, the solver, the
    interval and where J*(alpha) comes from (``optimum``: 'optimize <search>' for the
    optimizer, 'grid' for the robust module's own search)."""
    return digest({"what": "robust", "physics": scenario.physics_sha256(),
                   "wait": int(wait), "low": repr(float(low)), "high": repr(float(high)),
                   "tol": repr(min(float(scenario.tol), 1e-10)),
                   "max_iter": int(scenario.max_iter), "solver": solver_version(scenario),
                   "optimum": optimum, "optimizer": f"{OPTIMIZER_VERSION} {DESCENT_VERSION}",
                   "version": ROBUST_VERSION})


#: Bumped whenever the clairvoyant stealthy reach could change for the same inputs.
REACH_VERSION = "1"


def reach_key(scenario, level: float, policy, lo: int, hi: int, times) -> str:
    """The key of the reach of runs lo..hi-1 of one policy (its switching matrix) at
    ``times`` (steps): the physics, the flight (the scenario's ``simulation`` keys: alpha,
    D, seed, the reference, the weights, the spoof and the detector) and ``level``."""
    import numpy as np

    return digest({"what": "stealth-reach", "physics": scenario.physics_sha256(),
                   "simulation": scenario.to_dict().get("simulation"),
                   "level": repr(float(level)),
                   "policy": [repr(float(v)) for v in np.asarray(policy, float).ravel()],
                   "runs": [int(lo), int(hi)], "times": [int(t) for t in times],
                   "version": REACH_VERSION})
