"""The Python API: what a notebook needs, in one shape.

Conventions, the same in every function:

* the policy point, grid or matrices come first and positionally; everything else is
  keyword-only, in the order ``alpha, wait, scenario, <options>``;
* ``alpha`` is the attack probability, ``wait`` the camera wait D (eqs. 4-5);
* ``scenario`` is ``None`` (the built-in paper scenario), a :class:`Scenario`, a mapping
  in the scenario-file schema, a path to a scenario YAML file, or (for the bound) a
  :class:`~securetrack_cli.model.system.System` of bare matrices such as
  :class:`EstimationProblem`; see :func:`load_scenario`;
* :func:`run_sweep`, :func:`run_optimize`, :func:`run_simulation`, :func:`run_detect` and
  :func:`run_study` return the very objects :func:`read_sweep`, :func:`read_optimize`,
  :func:`read_simulate`, :func:`read_detect` and :func:`read_study` return for the files the CLI writes (``securetrack_cli.data``);
  :func:`save` writes them exactly as the commands do, and reading back gives them again,
  field by field.

Every function takes every scenario it has a meaning for; anything else (a (p, q) policy
for three selectable sensors, the adaptive policy without a jammable S1, ...) raises
:class:`securetrack_cli.errors.UserError` with the one-line message the CLI prints, before
anything is computed.
"""
from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Callable, Union

import numpy as np

from .bound.gradient import Gradient, PolicyGradient
from .bound.solve import j_est_points, grid_optimum
from .data.detect import DetectData
from .data.game import GameData
from .data.optimize import OptimizeData
from .data.study import StudyData
from .data.simulate import SimulateData
from .data.sweep import SweepData
from .errors import UserError
from .model.system import EstimationProblem, System
from .scenario.load import default_scenario, load_config, parse_config
from .scenario.scenario import Scenario
from .data.stealth import StealthData
from .store.files import (read_detect, read_game, read_optimize, read_simulate, read_stealth,
                          read_study, read_sweep)
from .workflows.options import check_alpha, check_jobs, check_wait, parse_interval
from .workflows.simulate import DEFAULT_POLICIES, NAMED_POLICIES, parse_policy

ScenarioLike = Union[None, Scenario, Mapping, str, os.PathLike]

__all__ = ["ScenarioLike", "load_scenario", "j_est", "j_est_grid", "j_est_policies",
           "grid_optimum", "optimum",
           "gradient", "gradient_policy", "Gradient", "PolicyGradient",
           "run_sweep", "run_optimize", "run_simulation", "run_detect", "save", "read_sweep",
           "read_simulate", "read_optimize", "read_detect", "summarize", "parse_policy",
           "NAMED_POLICIES", "DEFAULT_POLICIES", "EstimationProblem", "run_study",
           "read_study", "run_game", "read_game", "GameData",
           "stealthy_reach", "read_stealth"]


# --------------------------------------------------------------------------- scenarios


def load_scenario(scenario: ScenarioLike = None) -> Scenario:
    """A validated :class:`Scenario` from ``None`` (the built-in paper scenario, equal to
    ``configs/paper-fig2.yaml``), a Scenario (returned as is), a mapping in the
    scenario-file schema (``{"name": "x", "noise": {"camera": 9.0}}``: missing keys take
    their defaults) or a path to a YAML scenario file. Raises UserError on bad input."""
    if scenario is None:
        return default_scenario()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Mapping):
        return parse_config(dict(scenario), source="<scenario>")
    if isinstance(scenario, (str, os.PathLike)):
        return load_config(scenario)
    raise UserError(f"scenario: expected None, a Scenario, a mapping or a file path, got "
                    f"{type(scenario).__name__}")


def _system(scenario) -> tuple[System, float, int]:
    """(system, default tol, default max_iter) of a scenario-like or a bare System."""
    if isinstance(scenario, System):
        return scenario, 1e-9, 100_000
    s = load_scenario(scenario)
    return s.system(), s.tol, s.max_iter


# --------------------------------------------------------------------------- the bound


_MISSING = object()
_LEGACY_POINT = ("alpha", "wait", "problem", "tol", "max_iter")


def j_est(p: float, q: float, *args, alpha: float = _MISSING, wait: int = _MISSING,
          scenario: ScenarioLike | System = None, tol: float | None = None,
          max_iter: int | None = None, problem: System = _MISSING) -> float:
    """The bound J_est(p, q) = tr(Pibar(p, q)) of eq. (22) at one policy: a float, +inf
    where the bound diverges, NaN at p = q = 0.

    ``tol`` and ``max_iter`` default to the scenario's ``solver.tol`` / ``solver.max_iter``.
    The positional form ``j_est(p, q, alpha, wait, problem)`` of version 0.1 still works,
    with a DeprecationWarning.
    """
    if args or problem is not _MISSING:
        warnings.warn("j_est(p, q, alpha, wait, problem): pass alpha=, wait=, scenario= as "
                      "keywords; this form will be removed", DeprecationWarning,
                      stacklevel=2)
        if len(args) > len(_LEGACY_POINT):
            raise TypeError(f"j_est() takes at most {2 + len(_LEGACY_POINT)} positional "
                            "arguments")
        given = dict(alpha=alpha, wait=wait, problem=problem, tol=tol, max_iter=max_iter)
        for name, value in zip(_LEGACY_POINT, args):
            if given[name] not in (_MISSING, None):
                raise TypeError(f"j_est() got multiple values for argument {name!r}")
            given[name] = value
        alpha, wait, tol, max_iter = given["alpha"], given["wait"], given["tol"], given["max_iter"]
        if given["problem"] not in (_MISSING, None):
            scenario = given["problem"]
    out = j_est_grid(np.array([p], float), np.array([q], float), alpha=alpha, wait=wait,
                     scenario=scenario, tol=tol, max_iter=max_iter)
    return float(out[0, 0])


def j_est_grid(p, q, *args, alpha: float = _MISSING, wait: int = _MISSING,
               scenario: ScenarioLike | System = None, tol: float | None = None,
               max_iter: int | None = None) -> np.ndarray:
    """J_est over the grid p x q: array (len(p), len(q)), ``J[i, k] = J_est(p[i], q[k])``
    (one (D, alpha) slice of a sweep; +inf where divergent, NaN at p = q = 0).

    ``p``, ``q``: 1-D arrays of probabilities in [0, 1] (a scenario's grid is
    ``scenario.p``, ``scenario.q``).
    """
    if isinstance(p, System):  # version 0.1's j_est_grid(problem, wait, alpha, p, q)
        warnings.warn("j_est_grid(problem, wait, alpha, p, q): use j_est_grid(p, q, alpha=, "
                      "wait=, scenario=); this form will be removed", DeprecationWarning,
                      stacklevel=2)
        old = (q,) + args
        if len(old) < 4 or len(old) > 6:
            raise TypeError("j_est_grid(problem, wait, alpha, p, q[, tol, max_iter])")
        scenario, wait, alpha, p, q = p, old[0], old[1], old[2], old[3]
        tol = old[4] if len(old) > 4 else tol
        max_iter = old[5] if len(old) > 5 else max_iter
    elif args:
        raise TypeError("j_est_grid(p, q, *, alpha, wait, scenario=None, tol=None, "
                        "max_iter=None): alpha, wait, ... are keyword-only")
    if alpha is _MISSING or wait is _MISSING:
        raise TypeError("alpha= and wait= are required (keyword-only)")
    alpha, wait = _check_alpha_wait(alpha, wait)
    p = _probabilities(p, "p")
    q = _probabilities(q, "q")
    system, tol0, iter0 = _system(scenario)
    _require_two_sensors(system, "j_est(p, q) and j_est_grid(p, q)")
    pp, qq = np.meshgrid(p, q, indexing="ij")
    return j_est_points(system, wait, alpha, pp, qq, tol0 if tol is None else float(tol),
                        iter0 if max_iter is None else int(max_iter))


def j_est_policies(policies, *args, alpha: float = _MISSING, wait: int = _MISSING,
                   scenario: ScenarioLike | System = None, tol: float | None = None,
                   max_iter: int | None = None) -> np.ndarray:
    """J_est = tr(Pibar) of eq. (22) for switching matrices ``policies`` (..., N, N) of any
    number N of selectable sensors (row i: after sensor i measures or is tried and jammed,
    the next sensor is j with probability P[i, j]); shape (...). +inf where the bound
    diverges, NaN where the chain has no unique stationary distribution. For two sensors
    [[1 - p, p], [q, 1 - q]] is eq. (5)'s (p, q).

    The form ``j_est_policies(system, policies, alpha=, wait=)`` with a System first still
    works, with a DeprecationWarning.
    """
    from .bound.solve import j_est_matrices

    if isinstance(policies, System):
        warnings.warn("j_est_policies(system, policies, ...): use j_est_policies(policies, "
                      "alpha=, wait=, scenario=system); this form will be removed",
                      DeprecationWarning, stacklevel=2)
        if len(args) != 1:
            raise TypeError("j_est_policies(system, policies, *, alpha, wait)")
        scenario, policies = policies, args[0]
    elif args:
        raise TypeError("j_est_policies(policies, *, alpha, wait, scenario=None, tol=None, "
                        "max_iter=None): alpha, wait, ... are keyword-only")
    if alpha is _MISSING or wait is _MISSING:
        raise TypeError("alpha= and wait= are required (keyword-only)")
    alpha, wait = _check_alpha_wait(alpha, wait)
    system, tol0, iter0 = _system(scenario)
    pol = np.asarray(policies, dtype=float)
    n = system.n_selectable
    if pol.ndim < 2 or pol.shape[-2:] != (n, n):
        raise UserError(f"policies: must be switching matrices (..., {n}, {n}) for the {n} "
                        f"selectable sensors ({_names(system)}), got shape {pol.shape}")
    if not np.all(np.isfinite(pol)) or np.any(pol < 0) \
            or np.any(np.abs(pol.sum(axis=-1) - 1.0) > 1e-9):
        raise UserError("policies: every row must be probabilities summing to 1")
    return j_est_matrices(system, pol, alpha=alpha, wait=wait,
                          tol=tol0 if tol is None else float(tol),
                          max_iter=iter0 if max_iter is None else int(max_iter))


def gradient(p: float, q: float, *, alpha: float, wait: int,
             scenario: ScenarioLike | System = None) -> Gradient:
    """J_est(p, q) of eq. (22) and its exact derivatives: ``Gradient(J, dp, dq, dalpha)``
    (a named tuple of floats), from the envelope theorem and one adjoint solve of the
    coupled Stein system at the fixed point (:mod:`securetrack_cli.bound.gradient`).
    One-sided (into the box) where p, q or alpha is 0 or 1; J = +inf with NaN derivatives
    where the bound diverges, all NaN at p = q = 0. Solver tolerance 1e-12."""
    from .bound.gradient import gradient_points

    alpha, wait = _check_alpha_wait(alpha, wait)
    p0 = float(_probabilities(p, "p")[0])
    q0 = float(_probabilities(q, "q")[0])
    system, _, iter0 = _system(scenario)
    _require_two_sensors(system, "gradient(p, q)")
    return gradient_points(system, p0, q0, alpha=alpha, wait=wait, max_iter=iter0)


def gradient_policy(policy, *, alpha: float, wait: int,
                    scenario: ScenarioLike | System = None) -> PolicyGradient:
    """J_est of a switching matrix ``policy`` (N, N) and its exact derivatives:
    ``PolicyGradient(J, dP, dalpha)``; ``dP`` (N, N) has zero row sums (each row's
    simplex), so ``sum(dP * E)`` is the derivative along a change E of the policy whose
    rows sum to 0."""
    from .bound.gradient import gradient_policy as _gradient_policy

    alpha, wait = _check_alpha_wait(alpha, wait)
    system, _, iter0 = _system(scenario)
    pol = np.asarray(policy, dtype=float)
    n = system.n_selectable
    if pol.shape != (n, n):
        raise UserError(f"policy: must be a switching matrix ({n}, {n}) for the {n} "
                        f"selectable sensors ({_names(system)}), got shape {pol.shape}")
    if not np.all(np.isfinite(pol)) or np.any(pol < 0) \
            or np.any(np.abs(pol.sum(axis=-1) - 1.0) > 1e-9):
        raise UserError("policy: every row must be probabilities summing to 1")
    return _gradient_policy(system, pol, alpha=alpha, wait=wait, max_iter=iter0)


def _names(system) -> str:
    return ", ".join(system.sensors[i].name for i in system.selectable)


def _require_two_sensors(system, what: str) -> None:
    n = system.n_selectable
    if n != 2:
        raise UserError(f"{what}: (p, q) is a policy of two selectable sensors (p = P(S1 -> "
                        f"S2), q = P(S2 -> S1)); this scenario has {n} ({_names(system)}): "
                        "use j_est_policies(P, ...) with N x N switching matrices")


def _check_alpha_wait(alpha, wait) -> tuple[float, int]:
    return check_alpha(alpha), check_wait(wait)


def _probabilities(x, name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(x, dtype=float))
    if arr.ndim != 1:
        raise UserError(f"{name}: must be a 1-D array of probabilities, got shape {arr.shape}")
    if not np.all((arr >= 0) & (arr <= 1)):
        raise UserError(f"{name}: every value must be in [0, 1]")
    return arr


def optimum(j, p, q, rtol: float = 1e-7) -> tuple[float, float, float]:
    """The earlier name of :func:`grid_optimum` (eq. 24 on a grid), with a
    DeprecationWarning."""
    warnings.warn("optimum(j, p, q): use grid_optimum(j, p, q); this name will be removed",
                  DeprecationWarning, stacklevel=2)
    return grid_optimum(j, p, q, rtol)


# --------------------------------------------------------------------------- workflows


def _cache(cache):
    """None/False: no cache; True: the CLI's default location; else a directory."""
    from .store.cache import SliceCache, resolve_cache_dir

    if cache is None or cache is False:
        return None
    if cache is True:
        return SliceCache(resolve_cache_dir(None))
    if isinstance(cache, SliceCache):
        return cache
    return SliceCache(resolve_cache_dir(cache))


def run_sweep(scenario: ScenarioLike = None, *, cache=None, n_jobs: int = 1,
              force: bool = False,
              progress: Callable[[int, int], None] | None = None) -> SweepData:
    """``securetrack sweep``: J over the scenario's p x q grid for every (D, alpha) and the
    optimum of each slice (eq. 24), as :class:`SweepData` (``J`` (n_D, n_alpha, n_p, n_q),
    ``p_star``, ``q_star``, ``J_star`` (n_D, n_alpha), axes ``wait``, ``alpha``, ``p``,
    ``q``, provenance in ``info``; ``info.path`` is None until :func:`save`). Two
    selectable sensors.

    ``cache``: None (default: none), True (the CLI's location), or a directory: finished
    slices are read from and written to it. ``n_jobs``: joblib workers (results do not
    depend on it). ``progress(done, total)`` counts slices.
    """
    from .workflows.sweep import run_sweep as _run

    return _run(load_scenario(scenario), cache=_cache(cache), n_jobs=check_jobs(n_jobs),
                force=force, progress=progress)


def run_optimize(scenario: ScenarioLike = None, *, sweep=None, robust: str | None = None,
                 cache=None, n_jobs: int = 1,
                 progress: Callable[[int, int], None] | None = None,
                 boundaries: str = "exact", gradient: bool | None = None,
                 search: str = "auto", reach_limit: float | None = None) -> OptimizeData:
    """``securetrack optimize``: the optimal switching policy at every (D, alpha) past the
    grid (any number of selectable sensors), its KKT certificate and the regime boundaries,
    as :class:`OptimizeData` (``policy`` (n_D, n_alpha, N, N), ``J_star``, ``regime``,
    ``p_star``/``q_star`` for two sensors, ..., ``boundaries``). ``sweep``: a SweepData or
    sweep file of the same physics whose slices start the search. ``robust``: "LOW:HIGH"
    also computes the robust policies over that interval of alpha (two sensors), as the
    result's ``robust``. ``search``: "auto", "gradient" or "pattern" (``optimize
    --search``); ``boundaries``: "exact" or "bisection" (``optimize --boundaries``);
    ``gradient``: also the exact derivatives at every optimum (``optimize --gradient``;
    default: with the gradient search or exact boundaries). ``reach_limit`` [m]: also the
    least-J policy whose stealthy steady reach is at most it, per (D, alpha), among P* and
    the (p, q) grid (three or more sensors: P* moved toward each sensor alone), as the
    result's ``reach_limited`` (``optimize --reach-limit``; the reach is
    :func:`stealthy_reach`'s, on the scenario's ``simulation`` section)."""
    from .workflows.optimize import plan_optimize, run_optimize as _run
    from .workflows.reach_limit import plan_reach_limit, with_reach_limit
    from .workflows.tasks import Progress

    s = load_scenario(scenario)
    sweep_data = sweep if (sweep is None or isinstance(sweep, SweepData)) else read_sweep(sweep)
    interval = parse_interval(robust, flags=False) if robust is not None else None
    plan = plan_optimize(s, sweep_data, interval, search, boundaries, gradient)
    limit = None if reach_limit is None else plan_reach_limit(s, reach_limit)
    jobs, tally, kept = check_jobs(n_jobs), Progress(progress), _cache(cache)
    data = _run(plan, cache=kept, n_jobs=jobs, progress=tally)
    return data if limit is None else with_reach_limit(data, limit, cache=kept, n_jobs=jobs,
                                                       progress=tally)


def run_study(scenario: ScenarioLike = None, *, paired: bool = False,
              simulate: int | None = None, cache=None, n_jobs: int = 1,
              progress: Callable[[int, int], None] | None = None, boundaries: str = "exact",
              search: str = "auto", sweep: bool = False) -> StudyData:
    """``securetrack study``: the optimum at every (D, alpha) of every point of the
    scenario's ``study`` section (the product of its parameters' values; ``paired``: their
    i-th values together, ``study --zip``), as :class:`StudyData` (``J_star``, ``regime``,
    ``policy``, ``p_star``/``q_star`` for two sensors, each (*shape, n_D, n_alpha[, ...])
    with one dimension per parameter; ``values`` {path: values}; ``boundaries`` the regime
    changes in alpha per point; ``break_even`` the parameter values where the regime
    changes at each (D, alpha)). ``simulate``: also the Monte Carlo of the optimal policy
    with that many runs per point (``study --simulate``); ``cache``, ``n_jobs``,
    ``progress``, ``search`` and ``boundaries`` as :func:`run_optimize`; ``sweep``: the
    whole p-q sweep of every point instead (``study --sweep``: ``J``, the grid optima)."""
    from .workflows.study import plan_study, run_study as _run

    plan = plan_study(load_scenario(scenario), paired, search, boundaries, simulate,
                      sweep=sweep)
    return _run(plan, cache=_cache(cache), n_jobs=check_jobs(n_jobs), progress=progress)


def run_simulation(scenario: ScenarioLike = None, *, policies=DEFAULT_POLICIES,
                   alpha: float | None = None, wait: int | None = None,
                   runs: int | None = None, seed: int | None = None, plant: str | None = None,
                   controller: str | None = None, estimator: str | None = None,
                   sweep=None, cache=None, n_jobs: int = 1,
                   progress: Callable[[int, int], None] | None = None,
                   robust: str | None = None,
                   log: Callable[[str], None] | None = None,
                   optimize=None) -> SimulateData:
    """``securetrack simulate``: Monte Carlo closed-loop tracking of every policy on the
    same runs (common random numbers), as :class:`SimulateData` (``time``, ``reference``,
    ``policies[label]``: a :class:`~securetrack_cli.data.simulate.PolicyRun` with ``p``,
    ``q``, ``J_bound`` and arrays ``position`` (runs, steps+1, n_ref), ``error``,
    ``trace_cov`` (runs, steps+1), ``sensor``, ``attack`` (runs, steps), ``cost``
    (runs,), and an adaptive policy's ``adaptive``, a detector's ``detection``).

    ``policies``: names ('optimal', 'gps', 'camera', 'periodic', 'p=0.3,q=0.7',
    'P=[[...]]', 'adaptive', 'robust', 'game') or a mapping {label: (p, q), a matrix, or
    'optimal'}; 'game' flies the leader policy of the scenario's attack.strategic (one
    budget) and every policy flies against the jammer's best response to it (then
    ``alpha`` is the jammer's, not an argument).
    ``alpha``, ``wait``, ``runs``, ``seed``, ``plant``, ``controller`` ('hover' |
    'trajectory'), ``estimator`` ('kf' | 'ekf') default to the scenario's
    ``simulation.*`` keys (the recorded config holds the values used); with
    ``simulation.attack_schedule`` the true alpha varies over time and ``alpha`` defaults
    to its time average. 'optimal' takes its policy from ``sweep`` (a SweepData or a file
    with the same physics) or ``optimize`` (an OptimizeData or file), else computes the one
    slice (through ``cache``, as in :func:`run_sweep`); 'robust' needs ``robust``
    ("LOW:HIGH") or simulation.robust. ``progress(done, total)`` counts runs.
    """
    from .workflows.simulate import plan_simulation, run_simulation as _run, settings

    s = settings(load_scenario(scenario), alpha=alpha, wait=wait, runs=runs, seed=seed,
                 plant=plant, controller=controller, estimator=estimator)
    plan = plan_simulation(s, policies, robust=robust, sweep=sweep, optimize=optimize,
                           alpha_given=alpha is not None)
    return _run(plan, cache=_cache(cache), n_jobs=check_jobs(n_jobs), progress=progress,
                log=log)


def run_detect(scenario: ScenarioLike = None, *, policies=DEFAULT_POLICIES,
               alpha: float | None = None, wait: int | None = None, sweep=None, cache=None,
               log: Callable[[str], None] | None = None, optimize=None) -> DetectData:
    """``securetrack detect``: the exact detection figures of the scenario's spoof and
    detector on the linear plant, as :class:`~securetrack_cli.data.detect.DetectData`
    (``time``, ``policy``, ``p_detect``, ``arl0``, ``deviation``, ``roc``); ``policies``
    and the rest as :func:`run_simulation`."""
    from .workflows.detect import plan_detect, run_detect as _run
    from .workflows.simulate import settings

    s = settings(load_scenario(scenario), alpha=alpha, wait=wait, plant="linear")
    return _run(plan_detect(s, policies, sweep=sweep, optimize=optimize),
                cache=_cache(cache), log=log)


def run_game(scenario: ScenarioLike = None, *, budget=None, cache=None, n_jobs: int = 1,
             progress: Callable[[int, int], None] | None = None) -> GameData:
    """``securetrack game``: the game between the (p, q) policy and the strategic jammer
    of the scenario's ``attack.strategic`` (or of ``budget``: a number, a list of numbers
    for a budget sweep, or "LOW:HIGH:STEP"), per D and budget, as
    :class:`~securetrack_cli.data.game.GameData` (``V_lead``, ``V_follow``, ``saddle``,
    ``policy``, ``alpha_best``, ``correlation_best``, ``follower_policy``,
    ``J_iid_policy``, ... (n_budget, n_D)), what :func:`read_game` reads back."""
    from .workflows.game import plan_game, run_game as _run

    plan = plan_game(load_scenario(scenario), budget)
    return _run(plan, cache=_cache(cache), n_jobs=check_jobs(n_jobs), progress=progress)


def stealthy_reach(scenario: ScenarioLike = None, *, policies=DEFAULT_POLICIES,
                   level: float | None = None, alpha: float | None = None,
                   wait: int | None = None, runs: int | None = None, seed: int | None = None,
                   frontier: bool = False, reach_limit: float | None = None, cache=None,
                   n_jobs: int = 1, progress: Callable[[int, int], None] | None = None,
                   log: Callable[[str], None] | None = None) -> StealthData:
    """``securetrack stealth``: the clairvoyant stealthy reach of every policy against the
    scenario's spoof (``simulation.spoof``: sensor, rows) and chi2 detector
    (``simulation.detector``) at alarm probability ``level`` per step (default
    ``simulation.spoof.level``), run i on simulate's mode path i, as
    :class:`~securetrack_cli.data.stealth.StealthData` (``time``, ``policy``, ``reach``
    (policies, runs, times), ``reach_mean``, ``reach_p95``, ``reach_steady``, ``J``,
    ``attrs``; with ``frontier`` the (p, q) grid's trade-off and, with ``reach_limit``
    [m], the policy chosen). ``policies`` and the rest as :func:`run_simulation`."""
    from .workflows.simulate import settings
    from .workflows.stealth import plan_stealth, run_stealth

    s = settings(load_scenario(scenario), alpha=alpha, wait=wait, runs=runs, seed=seed)
    plan = plan_stealth(s, policies, level=level, frontier=frontier, reach_limit=reach_limit)
    return run_stealth(plan, cache=_cache(cache), n_jobs=check_jobs(n_jobs),
                       progress=progress, log=log)


def summarize(data: SimulateData, settle: float | None = None) -> list[dict]:
    """Per policy, what ``securetrack simulate`` prints: RMS position error (whole run and
    from ``settle`` seconds on), mean cost with a 95 % interval, the steady mean tr(Pi_k)
    over t >= settle with its standard error and whether it had settled, J_bound, diverged
    runs (see :func:`securetrack_cli.simulation.montecarlo.policy_summaries`). ``settle``:
    default the recorded scenario's ``simulation.settle`` (10 s)."""
    from .scenario.load import recorded_settle
    from .simulation.montecarlo import policy_summaries

    if settle is None:
        settle = recorded_settle("" if data.info is None else data.info.config_yaml)
    return policy_summaries(data.time, data.policies, settle)


# --------------------------------------------------------------------------- files


def save(data, path: str | os.PathLike) -> Path:
    """Write a result as the CLI does (HDF5 with provenance and checksums, atomically:
    a good file at ``path`` is never replaced by a half-written one); returns the path.
    ``data``: a SweepData, OptimizeData (with its robust policies, if any), SimulateData,
    DetectData, StudyData, GameData or StealthData. Read it back with :func:`read_sweep`,
    :func:`read_optimize`, :func:`read_simulate`, :func:`read_detect`, :func:`read_study`,
    :func:`read_game` or :func:`read_stealth`."""
    from .store.files import save as _save

    return _save(data, path)
