"""Cache keys: one recipe for every cached result.

A key is the sha256 of a JSON payload (sorted keys) of exactly what determines the
numbers: the physics hash of the scenario, the grids, the solver settings and the
algorithms' versions, never names or file paths. The sweep caches one (D, alpha) slice of
J per key; ``optimize`` one slice optimum, one boundary search, one slice's derivatives
and one D's robust policies per key, the key ``simulate --policy robust`` reads too;
``study`` the keys of ``optimize`` for its points and one break-even search per key.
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
ROBUST_VERSION = "2"
#: Bumped whenever the general kernel's compiled derivatives could change; recorded, in
#: the keys of what they compute (the descent, the exact boundaries, the stored
#: derivatives), for the scenarios of that kernel only. "2": a search's calls at one
#: (D, alpha) warm-start from its last solutions (numbers move at the solver's noise),
#: and the exact boundaries bisect from the ends' optima, confirmed by the full search.
GENERAL_ADJOINT_VERSION = "2"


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


def _derivatives(scenario) -> dict:
    """The derivatives' part of a key: the general kernel's compiled adjoint version for
    the two-sensor scenarios it serves, nothing for the paper's (their keys unchanged)."""
    from ..bound.solve import capabilities

    can = capabilities(scenario.system())
    if can.kernel == "general" and can.compiled_derivatives:
        return {"derivatives": f"general-adjoint {GENERAL_ADJOINT_VERSION}"}
    return {}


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
        base.update(_derivatives(scenario))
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
                   "version": EXACT_VERSION, **_derivatives(scenario)})


def optimize_gradient_key(slice_key: str, scenario=None) -> str:
    """The key of the exact derivatives at the optimum stored under ``slice_key`` (of
    ``scenario``: the version of its derivatives, :func:`_derivatives`)."""
    return digest({"what": "optimize-gradient", "slice": slice_key,
                   "version": GRADIENT_VERSION,
                   **({} if scenario is None else _derivatives(scenario))})


def start_grid_key(p, q, tol) -> str:
    """The ``start`` of the optimize keys when a sweep's p-q slices start the search."""
    return digest({"p": [repr(float(v)) for v in p], "q": [repr(float(v)) for v in q],
                   "tol": repr(float(tol))})


def robust_key(scenario, wait: int, low: float, high: float, optimum: str) -> str:
    """The key of one D's robust policies over [low, high]: the physics, the solver, the
    interval and the evaluator whose optimizer gives J*(alpha) and whose gradient the
    descents follow (``optimum``: 'optimize <search>', the resolved search)."""
    return digest({"what": "robust", "physics": scenario.physics_sha256(),
                   "wait": int(wait), "low": repr(float(low)), "high": repr(float(high)),
                   "tol": repr(min(float(scenario.tol), REFINE_TOL)),
                   "max_iter": int(scenario.max_iter), "solver": solver_version(scenario),
                   "optimum": optimum, "optimizer": f"{OPTIMIZER_VERSION} {DESCENT_VERSION}",
                   "version": ROBUST_VERSION,
                   **(_derivatives(scenario) if "gradient" in optimum else {})})


#: Bumped whenever a study's break-even values could change.
BREAK_EVEN_VERSION = "1"


def study_break_even_key(lo_scenario, hi_scenario, param, lo: float, hi: float, wait: int,
                         alpha: float, search: str) -> str:
    """The key of one break-even search of a study parameter between two of its values at
    (D, alpha): the physics at both ends, the parameter's path and whether it is a scale
    factor, the two values, the optimizer's settings (as the optimize keys of the lower
    end) and the version."""
    return digest({"what": "study-break-even",
                   "optimize": _optimize_base(lo_scenario, "coarse", search),
                   "physics_hi": hi_scenario.physics_sha256(), "path": param.path,
                   "scale": bool(param.scale), "lo": repr(float(lo)), "hi": repr(float(hi)),
                   "wait": int(wait), "alpha": repr(float(alpha)),
                   "version": BREAK_EVEN_VERSION})


def game_key(scenario, wait: int, budget: float, family: str, correlation, cost: float) -> str:
    """The key of the game at one (budget, D): the physics (the attacker's law is the
    jammer's choice, its inflation and the sensors it jams stay the scenario's), the
    solver, the jammer's family, the game's version and the derivatives it follows."""
    from ..policy.game import GAME_VERSION

    return digest({"what": "game", "physics": scenario.physics_sha256(),
                   "wait": int(wait), "budget": repr(float(budget)), "family": family,
                   "correlation": [repr(float(c)) for c in correlation],
                   "cost": repr(float(cost)), "tol": repr(min(float(scenario.tol), REFINE_TOL)),
                   "max_iter": int(scenario.max_iter), "solver": solver_version(scenario),
                   "optimizer": f"{OPTIMIZER_VERSION} {DESCENT_VERSION}",
                   "version": GAME_VERSION, **_derivatives(scenario)})


#: Bumped whenever the clairvoyant stealthy reach could change for the same inputs.
REACH_VERSION = "2"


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
