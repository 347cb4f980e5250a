"""The Python API: what a notebook needs, in one shape.

Conventions, the same in every function:

* the policy point or grid ``(p, q)`` comes first and positionally; everything else is
  keyword-only, in the order ``alpha, wait, scenario, <options>``;
* ``alpha`` is the attack probability, ``wait`` the camera wait D (eqs. 4-5);
* ``scenario`` is ``None`` (the built-in paper scenario), a :class:`Scenario`, a mapping
  in the scenario-file schema, a path to a scenario YAML file, or (for the bound only) an
  :class:`EstimationProblem` of bare matrices; see :func:`load_scenario`;
* :func:`run_sweep` and :func:`run_simulation` return the objects :func:`read_sweep` and
  :func:`read_simulate` return for the files the CLI writes (:class:`SweepData`,
  :class:`SimulateData`); :func:`save` writes them exactly as ``securetrack sweep`` and
  ``securetrack simulate`` do.

Bad input raises :class:`securetrack_cli.errors.UserError` with the one-line message the
CLI prints.
"""
from __future__ import annotations

import dataclasses
import numbers
import os
import warnings
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Union

import numpy as np

from . import __version__
from .bound.solve import j_est_points, optimum
from .scenario.load import default_scenario, load_config, parse_config
from .scenario.scenario import Scenario
from .errors import UserError
from .model.system import EstimationProblem, System
from .store.common import ResultFile, require_physics
from .store.optimize import OptimizeData, read_optimize
from .store.simulate import SimulateData, read_simulate
from .store.sweep import SweepData, read_sweep

ScenarioLike = Union[None, Scenario, Mapping, str, os.PathLike]

__all__ = ["ScenarioLike", "load_scenario", "j_est", "j_est_grid", "optimum", "run_sweep",
           "run_simulation", "save", "read_sweep", "read_simulate", "read_optimize", "summarize",
           "parse_policy", "NAMED_POLICIES"]

#: Policies by name: (p, q) of eq. (5).
NAMED_POLICIES = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "periodic": (1.0, 1.0)}
#: The policies ``securetrack simulate`` runs when none are given.
DEFAULT_POLICIES = ("optimal", "gps", "camera")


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


def _problem(scenario) -> tuple[EstimationProblem | System, float, int]:
    """(problem, default tol, default max_iter) of a scenario-like or bare problem (the
    paper's EstimationProblem or any two-sensor scenario.System)."""
    if isinstance(scenario, (EstimationProblem, System)):
        return scenario, 1e-9, 100_000
    s = load_scenario(scenario)
    return s.system(), s.tol, s.max_iter


# --------------------------------------------------------------------------- the bound


_MISSING = object()
_LEGACY_POINT = ("alpha", "wait", "problem", "tol", "max_iter")


def j_est(p: float, q: float, *args, alpha: float = _MISSING, wait: int = _MISSING,
          scenario: ScenarioLike | EstimationProblem = None, tol: float | None = None,
          max_iter: int | None = None, problem: EstimationProblem = _MISSING) -> float:
    """The bound J_est(p, q) = tr(Pibar(p, q)) of eq. (22) at one policy: a float, +inf
    where the bound diverges, NaN at p = q = 0.

    ``tol`` and ``max_iter`` default to the scenario's ``solver.tol`` / ``solver.max_iter``.
    The 0.1 form ``j_est(p, q, alpha, wait, problem)`` still works, with a
    DeprecationWarning.
    """
    if args or problem is not _MISSING:
        warnings.warn("j_est(p, q, alpha, wait, problem): pass alpha=, wait=, scenario= as "
                      "keywords; the old form will be removed", DeprecationWarning,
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
               scenario: ScenarioLike | EstimationProblem = None, tol: float | None = None,
               max_iter: int | None = None) -> np.ndarray:
    """J_est over the grid p x q: array (len(p), len(q)), ``J[i, k] = J_est(p[i], q[k])``
    (one (D, alpha) slice of a sweep; +inf where divergent, NaN at p = q = 0).

    ``p``, ``q``: 1-D arrays of probabilities in [0, 1] (a scenario's grid is
    ``scenario.p``, ``scenario.q``).
    """
    if isinstance(p, System):  # the 0.1 form j_est_grid(problem, wait, alpha, p, q)
        warnings.warn("j_est_grid(problem, wait, alpha, p, q): use j_est_grid(p, q, alpha=, "
                      "wait=, scenario=); the old form will be removed", DeprecationWarning,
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
    problem, tol0, iter0 = _problem(scenario)
    pp, qq = np.meshgrid(p, q, indexing="ij")
    return j_est_points(problem, wait, alpha, pp, qq, tol0 if tol is None else float(tol),
                        iter0 if max_iter is None else int(max_iter))


def _check_alpha_wait(alpha, wait) -> tuple[float, int]:
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) \
            or not 0.0 <= float(alpha) <= 1.0:
        raise UserError(f"alpha = {alpha!r}: must be a number in [0, 1]")
    if isinstance(wait, bool) or not isinstance(wait, numbers.Real) \
            or not float(wait).is_integer() or wait < 0:
        raise UserError(f"wait = {wait!r}: the camera wait D must be an integer >= 0")
    return float(alpha), int(wait)


def _probabilities(x, name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(x, dtype=float))
    if arr.ndim != 1:
        raise UserError(f"{name}: must be a 1-D array of probabilities, got shape {arr.shape}")
    if not np.all((arr >= 0) & (arr <= 1)):
        raise UserError(f"{name}: every value must be in [0, 1]")
    return arr


# --------------------------------------------------------------------------- sweep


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


def _info(scenario: Scenario, group: str) -> ResultFile:
    """Provenance of an in-memory result, as a file of it would record it (path None)."""
    return ResultFile(path=None, version=__version__,
                      created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                      config_yaml=scenario.to_yaml(), config_sha256=scenario.config_sha256(),
                      physics_sha256=scenario.physics_sha256(), groups=(group,))


def run_sweep(scenario: ScenarioLike = None, *, cache=None, n_jobs: int = 1,
              force: bool = False,
              progress: Callable[[int, int], None] | None = None) -> SweepData:
    """``securetrack sweep``: J over the scenario's p x q grid for every (D, alpha) and the
    optimum of each slice (eq. 24), as :class:`SweepData` (``J`` (n_D, n_alpha, n_p, n_q),
    ``p_star``, ``q_star``, ``J_star`` (n_D, n_alpha), axes ``wait``, ``alpha``, ``p``,
    ``q``, provenance in ``info``; ``info.path`` is None until :func:`save`).

    ``cache``: None (default: none), True (the CLI's location), or a directory: finished
    slices are read from and written to it. ``n_jobs``: joblib workers (results do not
    depend on it). ``progress(done, total)`` counts slices.
    """
    from .workflows.sweep import run_sweep as _run

    s = load_scenario(scenario)
    r = _run(s, cache=_cache(cache), n_jobs=n_jobs, force=force, progress=progress)
    return SweepData(info=_info(s, "sweep"), alpha=r.alpha, wait=r.wait, p=r.p, q=r.q, J=r.J,
                     p_star=r.p_star, q_star=r.q_star, J_star=r.J_star, tol=float(s.tol),
                     max_iter=int(s.max_iter))


# --------------------------------------------------------------------------- simulation


def parse_policy(text: str) -> tuple[str, object]:
    """'optimal' -> ('optimal', None); 'gps' | 'camera' | 'periodic' | 'p=0.3,q=0.7' ->
    (label, (p, q)); 'P=[[...], ...]' -> (label, the N x N switching matrix). Raises
    UserError."""
    t = str(text).strip().lower().replace(" ", "")
    if t.startswith("p=[["):
        import json

        try:
            mat = np.array(json.loads(t[2:]), dtype=float)
        except (ValueError, TypeError):
            raise UserError(f"policy {text!r}: P must be a matrix of numbers, e.g. "
                            "P=[[0.5,0.5,0],[1,0,0],[0,0.5,0.5]]") from None
        n = mat.shape[0] if mat.ndim == 2 else 0
        if mat.ndim != 2 or mat.shape != (n, n) or n < 2 or not np.all(np.isfinite(mat)):
            raise UserError(f"policy {text!r}: P must be a square N x N matrix (N >= 2)")
        if np.any(mat < 0) or np.any(np.abs(mat.sum(axis=1) - 1) > 1e-9):
            raise UserError(f"policy {text!r}: every row of P must be probabilities summing "
                            "to 1")
        from .model.chain import unique_stationary

        if not unique_stationary(mat):
            raise UserError(f"policy {text!r}: the chain has no unique stationary distribution "
                            "(P has more than one closed class)")
        label = "P=" + json.dumps(mat.tolist(), separators=(",", ":"))
        return label, mat
    if t in ("optimal", "adaptive", "robust"):  # computed from the scenario (issue 13: the last two)
        return t, None
    if t in NAMED_POLICIES:
        return t, NAMED_POLICIES[t]
    parts = dict(kv.split("=", 1) for kv in t.split(",") if "=" in kv)
    if set(parts) != {"p", "q"} or t.count(",") != 1:
        raise UserError(f"policy {text!r}: unknown policy; use optimal, gps, camera, "
                        "periodic, adaptive, robust or p=<0..1>,q=<0..1>")
    try:
        p, q = float(parts["p"]), float(parts["q"])
    except ValueError:
        raise UserError(f"policy {text!r}: p and q must be numbers") from None
    return f"p={p:g},q={q:g}", _check_pq(text, p, q)


def _check_pq(label, p: float, q: float) -> tuple[float, float]:
    if not (0 <= p <= 1 and 0 <= q <= 1):
        raise UserError(f"policy {label!r}: p and q must be in [0, 1]")
    if p + q == 0:
        raise UserError(f"policy {label!r}: p = q = 0 has no unique stationary distribution")
    return float(p), float(q)


def _optimal_matrix(scenario: Scenario, alpha: float, wait: int, optimize) -> np.ndarray:
    """P* for (alpha, D): from an optimize file (same physics, this slice held), else the
    optimiser on this one slice (optimize.optimise_slice)."""
    if optimize is not None:
        data = optimize if isinstance(optimize, OptimizeData) else read_optimize(optimize)
        path = data.info.path
        require_physics(data.info, scenario.physics_sha256(), "rerun optimize")
        di = np.flatnonzero(data.wait == int(wait))
        ai = np.flatnonzero(np.abs(data.alpha - float(alpha)) <= 1e-9)
        if not di.size or not ai.size:
            raise UserError(f"{path}: holds no optimum for alpha = {alpha:g}, D = {wait}")
        P = np.asarray(data.policy[di[0], ai[0]], float)
        if not np.all(np.isfinite(P)):
            raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists")
        return P
    from .policy.search import optimise_slice
    from .workflows.optimize import evaluator_for

    ev = evaluator_for(scenario)
    opt = optimise_slice(ev.at(int(wait), float(alpha)), ev.n_sensors)
    if not np.isfinite(opt.J):
        raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists (the bound "
                        "is infinite for every policy)")
    return np.asarray(opt.policy, float)


def _policies(policies, scenario: Scenario, alpha: float, wait: int, sweep,
              cache, robust=None, log=None, optimize=None) -> dict[str, object]:
    """{label: (p, q)} with 'optimal' resolved from ``sweep`` or the one slice; the
    defences (issue 13): 'robust' -> the minimax-regret (p, q) of the interval ``robust``
    (or simulation.robust), 'adaptive' -> a mode sampler (adaptive.AdaptivePolicy)."""
    from .workflows import defences
    from .workflows.sweep import optimum_from_sweep, slice_optimum

    if isinstance(policies, str):
        policies = [policies]
    if isinstance(policies, Mapping):
        specs = [(str(k), None if (isinstance(v, str) and v == "optimal")
                  else (np.asarray(v, float) if np.ndim(v) == 2 else _check_pq(k, *map(float, v))))
                 for k, v in policies.items()]
    else:
        specs = [parse_policy(t) for t in policies]
    if not specs:
        raise UserError("policies: none given")
    out: dict[str, object] = {}
    sweep_data = None
    if sweep is not None:
        sweep_data = sweep if isinstance(sweep, SweepData) else read_sweep(sweep)
        if sweep_data.info.path is None:  # a run_sweep result: name it in messages
            sweep_data = dataclasses.replace(
                sweep_data, info=dataclasses.replace(sweep_data.info, path="<run_sweep result>"))
    n_sel = scenario.system().n_selectable
    for label, pq in specs:
        if pq is not None and np.ndim(pq) == 2:
            if np.shape(pq) != (n_sel, n_sel):
                raise UserError(f"policy {label!r}: a {np.shape(pq)[0]} x {np.shape(pq)[1]} "
                                f"matrix for {n_sel} selectable sensors")
            out[label] = np.asarray(pq, float)
            continue
        if label == "optimal" and (optimize is not None or n_sel != 2):
            out[label] = _optimal_matrix(scenario, alpha, wait, optimize)
            continue
        if n_sel != 2 and label in ("gps", "camera"):  # always S1 / always S2
            mat = np.zeros((n_sel, n_sel))
            mat[:, 0 if label == "gps" else 1] = 1.0
            out[label] = mat
            continue
        if n_sel != 2 and pq is not None:
            raise UserError(f"policy {label!r}: (p, q) policies are for two selectable sensors; "
                            f"this scenario has {n_sel}: use optimal, gps (S1 only), camera (S2 "
                            "only) or P=[[...], ...]")
        if label == "adaptive" and pq is None:
            table = defences.adaptive_table(
                scenario, wait, sweep_data,
                lambda a: slice_optimum(scenario, wait, a, _cache(cache)))
            out[label] = defences.make_adaptive(scenario, table, alpha)
            continue
        if label == "robust" and pq is None:
            interval = defences.scenario_interval(scenario, robust)
            if interval is None:
                raise UserError("policy 'robust': needs an interval of alpha: --robust "
                                "LOW:HIGH or simulation.robust: [LOW, HIGH]")
            res = defences.robust_policy(scenario, wait, *interval)
            if log is not None:
                log(f"robust for alpha in [{interval[0]:g}, {interval[1]:g}], D = {wait}: "
                    f"p = {res.p:.4f}, q = {res.q:.4f}, regret {res.regret:.2%} at alpha "
                    f"{res.alpha_worst:.4f}")
            pq = (res.p, res.q)
        if pq is None:
            if sweep is not None:
                ps, qs, js = optimum_from_sweep(sweep_data, scenario, wait, alpha)
            else:
                ps, qs, js = slice_optimum(scenario, wait, alpha, _cache(cache))
            if not np.isfinite(js) or np.isnan(ps):
                raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists "
                                "(the bound is infinite for every (p, q) of the grid)")
            pq = (ps, qs)
        out[label] = pq
    return out


def run_simulation(scenario: ScenarioLike = None, *, policies=DEFAULT_POLICIES,
                   alpha: float | None = None, wait: int | None = None,
                   runs: int | None = None, seed: int | None = None, plant: str | None = None,
                   sweep=None, cache=None, n_jobs: int = 1,
                   progress: Callable[[int, int], None] | None = None,
                   robust: str | None = None,
                   log: Callable[[str], None] | None = None,
                   optimize=None) -> SimulateData:
    """``securetrack simulate``: Monte Carlo closed-loop tracking of every policy on the
    same runs (common random numbers), as :class:`SimulateData` (``time``, ``reference``,
    ``policies[label]`` with ``p``, ``q``, ``J_bound`` and arrays ``position`` (runs,
    steps+1, 3), ``error``, ``trace_cov`` (runs, steps+1), ``sensor``, ``attack`` (runs,
    steps), ``cost`` (runs,)).

    ``policies``: names ('optimal', 'gps', 'camera', 'periodic', 'p=0.3,q=0.7') or a mapping
    {label: (p, q) or 'optimal'}. ``alpha``, ``wait``, ``runs``, ``seed``, ``plant``
    default to the scenario's ``simulation.*`` keys (the recorded config holds the values
    used). 'optimal' takes (p*, q*) from ``sweep`` (a SweepData or a file with the same
    physics), else computes the one slice (through ``cache``, as in :func:`run_sweep`).
    ``progress(done, total)`` counts runs.

    Defences (issue 13): the policies 'adaptive' and 'robust' (``robust``: "LOW:HIGH",
    else simulation.robust); with simulation.attack_schedule the true alpha varies over
    time (``alpha_true`` of the result) and ``alpha`` defaults to its time average.
    """
    from .simulation.inputs import SimulationInputs
    from .simulation.montecarlo import run_policies

    s = load_scenario(scenario)
    if alpha is None and s.simulation.attack_schedule:
        from .policy.adaptive import time_average

        alpha = time_average(s.simulation.attack_schedule, s.simulation.duration)
    if alpha is not None or wait is not None:
        alpha_c, wait_c = _check_alpha_wait(s.simulation.alpha if alpha is None else alpha,
                                            s.simulation.wait if wait is None else wait)
        alpha, wait = alpha_c, wait_c
    changes = {k: v for k, v in (("alpha", alpha), ("wait", wait), ("runs", runs),
                                 ("seed", seed), ("plant", plant)) if v is not None}
    if changes:
        s = s.with_updates(simulation=dataclasses.replace(s.simulation, **changes))
    sim = s.simulation
    pq = _policies(policies, s, sim.alpha, sim.wait, sweep, cache, robust, log, optimize)
    inputs = SimulationInputs.from_scenario(s)
    alpha_true = None
    if sim.attack_schedule:
        from .policy.adaptive import alpha_schedule

        alpha_true = alpha_schedule(sim.attack_schedule, inputs.steps, inputs.sample_time)
    done = [0]

    def step(k: int) -> None:
        done[0] += k
        if progress is not None:
            progress(done[0], sim.runs)

    if progress is not None:
        progress(0, sim.runs)
    r = run_policies(inputs, pq, sim.alpha, sim.wait, sim.runs, sim.seed, sim.plant,
                     n_jobs=n_jobs, progress=step, alpha_true=alpha_true)
    pols = {label: dict(p=pr.p, q=pr.q, J_bound=pr.J_bound, position=pr.position,
                        error=pr.error, trace_cov=pr.trace_cov, sensor=pr.sensor,
                        attack=pr.attack, cost=pr.cost,
                        **({"policy": pr.policy} if pr.policy is not None else {}))
            for label, pr in r.policies.items()}
    return SimulateData(info=_info(s, "simulate"), alpha=float(sim.alpha), wait=int(sim.wait),
                        runs=int(sim.runs), steps=int(inputs.steps), seed=int(sim.seed),
                        plant=str(sim.plant), sample_time=float(inputs.sample_time),
                        time=r.time, reference=r.reference, policies=pols,
                        alpha_true=alpha_true,
                        adaptive={k: pr.extra for k, pr in r.policies.items() if pr.extra})


def summarize(data: SimulateData) -> list[dict]:
    """Per policy, what ``securetrack simulate`` prints: RMS position error (whole run and
    after 10 s), mean cost with a 95 % interval, steady-state mean tr(Pi_k) with its
    standard error, J_bound, diverged runs (see
    :func:`securetrack_cli.simulation.montecarlo.policy_summaries`)."""
    from types import SimpleNamespace

    from .simulation.montecarlo import policy_summaries

    pols = {label: SimpleNamespace(**{k: pol[k] for k in ("p", "q", "J_bound", "error",
                                                           "trace_cov", "cost")})
            for label, pol in data.policies.items()}
    return policy_summaries(data.time, pols)


# --------------------------------------------------------------------------- files


def save(data: SweepData | SimulateData, path: str | os.PathLike) -> Path:
    """Write a result as the CLI does (HDF5 with provenance and checksums, atomically:
    a good file at ``path`` is never replaced by a half-written one); returns the path.
    Read it back with :func:`read_sweep` / :func:`read_simulate`."""
    from .store.common import Provenance, atomic_h5
    from .store.simulate import write_simulate, write_simulate_defences
    from .store.sweep import write_sweep

    if not isinstance(data, (SweepData, SimulateData)):
        raise TypeError(f"save: expected SweepData or SimulateData, got {type(data).__name__}")
    path = Path(path)
    info = data.info
    prov = Provenance(info.config_yaml, info.config_sha256, info.physics_sha256)
    if isinstance(data, SweepData):
        with atomic_h5(path, prov) as f:
            write_sweep(f, data.alpha, data.wait, data.p, data.q, data.J, data.p_star,
                        data.q_star, data.J_star, data.tol, data.max_iter)
    else:
        attrs = dict(alpha=float(data.alpha), wait=int(data.wait), runs=int(data.runs),
                     steps=int(data.steps), seed=int(data.seed), plant=data.plant,
                     sample_time=float(data.sample_time))
        with atomic_h5(path, prov) as f:
            write_simulate(f, data.time, data.reference, attrs, data.policies)
            if data.alpha_true is not None or data.adaptive:
                write_simulate_defences(f, data.alpha_true, data.adaptive)
    return path

