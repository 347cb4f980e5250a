"""``securetrack simulate``: which policies a scenario can fly, their (p, q) or switching
matrix, and the Monte Carlo of all of them on the same runs, as :class:`SimulateData`.

Every policy is checked against the scenario before anything is computed
(:func:`check_simulation`): a combination without meaning (a (p, q) pair for three
selectable sensors, the adaptive policy without a jammable S1, a robust policy without an
interval) is refused in one line naming the option or key. Then the policies that need
computing are resolved (:func:`resolve_policies`): ``optimal`` from a sweep file, an
optimize file or this one slice through the cache; ``robust`` (minimax regret over an
interval of alpha) from the sweep's grid or by the exchange method; ``adaptive`` as an
in-flight estimator with its table alpha -> (p*, q*).
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import UserError
from ..scenario.load import with_options
from ..store.common import require_physics, result_info
from ..store.optimize import OptimizeData, read_optimize
from ..store.simulate import SimulateData
from ..store.sweep import SweepData, read_sweep
from . import defences
from .integrity import integrity_for, policy_figures

#: Policies by name: (p, q) of eq. (5); ``gps`` / ``camera`` are S1 / S2 alone in any
#: scenario (the paper's spellings), as are the names of the scenario's S1 and S2
#: (:func:`sensor_policy`), which then label them.
NAMED_POLICIES = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "periodic": (1.0, 1.0)}
#: The policies computed from the scenario (and their options), not given by numbers.
COMPUTED_POLICIES = ("optimal", "adaptive", "robust")
#: The policies ``securetrack simulate`` runs when none are given.
DEFAULT_POLICIES = ("optimal", "gps", "camera")


@dataclass(frozen=True)
class PolicyRequest:
    """One policy asked for: its ``label`` and its value: a (p, q) pair, an N x N matrix,
    the name of one of :data:`COMPUTED_POLICIES`, or None (the label is that name)."""

    label: str
    value: object = None


# --------------------------------------------------------------------------- parsing


def parse_policy(text: str) -> tuple[str, object]:
    """'optimal' | 'adaptive' | 'robust' -> (name, None); 'gps' | 'camera' | 'periodic' |
    'p=0.3,q=0.7' -> (label, (p, q)); 'P=[[...], ...]' -> (label, the N x N switching
    matrix). Raises UserError."""
    t = str(text).strip().lower().replace(" ", "")
    if t.startswith("p=[["):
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
        from ..model.chain import unique_stationary

        if not unique_stationary(mat):
            raise UserError(f"policy {text!r}: the chain has no unique stationary distribution "
                            "(P has more than one closed class)")
        label = "P=" + json.dumps(mat.tolist(), separators=(",", ":"))
        return label, mat
    if t in COMPUTED_POLICIES:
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
    return f"p={p:g},q={q:g}", check_pair(text, p, q)


def check_pair(label, p: float, q: float) -> tuple[float, float]:
    """A (p, q) policy of eq. (5): both in [0, 1], not both 0 (UserError otherwise)."""
    if not (0 <= p <= 1 and 0 <= q <= 1):
        raise UserError(f"policy {label!r}: p and q must be in [0, 1]")
    if p + q == 0:
        raise UserError(f"policy {label!r}: p = q = 0 has no unique stationary distribution")
    return float(p), float(q)


def sensor_policy(text: str, sensors: tuple[str, ...]) -> PolicyRequest | None:
    """The request 'S1 alone' or 'S2 alone' that ``text`` names, labelled with the sensor's
    own name: the name of the scenario's S1 or S2 (any case), or the paper's spelling
    ``gps`` (S1) / ``camera`` (S2) where no other sensor of the scenario has that name;
    None for any other text."""
    t = str(text).strip().lower()
    lower = [s.lower() for s in sensors]
    for i, value in ((0, NAMED_POLICIES["gps"]), (1, NAMED_POLICIES["camera"])):
        if i < len(sensors) and t == lower[i]:
            return PolicyRequest(sensors[i], value)
    for i, spelling in ((0, "gps"), (1, "camera")):
        if t == spelling and spelling not in lower and i < len(sensors):
            return PolicyRequest(sensors[i], NAMED_POLICIES[spelling])
    return None


def alone_index(req: PolicyRequest, sensors: tuple[str, ...]) -> int | None:
    """0 or 1 if ``req`` is S1 or S2 alone by name (:func:`sensor_policy`), else None."""
    if _kind(req) != "pair" or req.label not in sensors[:2]:
        return None
    i = sensors.index(req.label)
    return i if tuple(req.value) == NAMED_POLICIES[("gps", "camera")[i]] else None


def policy_requests(policies, sensors: tuple[str, ...] = ("gps", "camera")
                    ) -> list[PolicyRequest]:
    """The requests of ``policies``: names (``parse_policy``'s forms, or the names of the
    selectable ``sensors`` S1, S2: :func:`sensor_policy`), one name, or a mapping
    {label: (p, q), an N x N matrix, or 'optimal'}."""
    if isinstance(policies, str):
        policies = [policies]
    if isinstance(policies, Mapping):
        out = []
        for k, v in policies.items():
            if isinstance(v, str):
                if v not in COMPUTED_POLICIES:
                    raise UserError(f"policy {k!r}: {v!r} is not one of "
                                    f"{', '.join(COMPUTED_POLICIES)}")
                out.append(PolicyRequest(str(k), None) if v == str(k) else
                           PolicyRequest(str(k), v))
            elif np.ndim(v) == 2:
                out.append(PolicyRequest(str(k), np.asarray(v, float)))
            else:
                out.append(PolicyRequest(str(k), check_pair(k, *map(float, v))))
        requests = out
    else:
        requests = [sensor_policy(t, sensors) or PolicyRequest(*parse_policy(t))
                    for t in policies]
    if not requests:
        raise UserError("policies: none given")
    return requests


def _kind(req: PolicyRequest) -> str:
    """'optimal', 'adaptive', 'robust' (computed), 'pair' or 'matrix'."""
    if isinstance(req.value, str):
        return req.value
    if req.value is None:
        return req.label
    return "matrix" if np.ndim(req.value) == 2 else "pair"


# --------------------------------------------------------------------------- checks


def _sensor_names(system) -> str:
    return ", ".join(selectable_names(system))


def selectable_names(system) -> tuple[str, ...]:
    """The names of the selectable sensors S1, S2, ..., in order."""
    return tuple(system.sensors[i].name for i in system.selectable)


def check_stabilisable(scenario) -> None:
    """UserError naming the states of a mode of (A, B) that no input reaches and that does
    not decay by itself: the LQR of eq. (9) would not exist."""
    from ..model.linalg import unstabilisable_states

    plant = scenario.plant()
    stuck = unstabilisable_states(plant.a, plant.b, plant.states)
    if stuck:
        key = "model" if scenario.is_quadrotor else "plant.B"
        raise UserError(f"{scenario.name}: {key}: (A, B) is not stabilisable: no input "
                        f"reaches the mode in {', '.join(stuck)}, which does not decay by "
                        "itself, so the tracker (the LQR of eq. 9) does not exist; give B "
                        "a column that drives it")


def check_simulable(scenario, plant: str | None = None) -> None:
    """One-line errors a scenario can meet in simulate before any work: (A, B) not
    stabilisable (naming the states), no reference states for a `plant`, no LQR for
    (A, B, Q, R), --plant nonlinear on a plant that is not the quadrotor. (The filter's
    side, (A, every sensor's rows) observable, and Q, R positive definite, hence (A, Q^1/2)
    observable, are checked when the scenario is read.)"""
    from ..simulation.inputs import SimulationInputs
    from ..simulation.tracker import Tracker

    check_stabilisable(scenario)
    try:
        inputs = SimulationInputs.from_scenario(scenario)
        Tracker.build(inputs)   # the LQR of eq. (9) must exist
    except ValueError as exc:   # (numpy's LinAlgError is a ValueError)
        raise UserError(f"{scenario.name}: cannot simulate this scenario: {exc}") from None
    if (plant or scenario.simulation.plant) == "nonlinear" and inputs.params is None:
        raise UserError("--plant nonlinear: the nonlinear dynamics (eqs. 25-26) exist only for "
                        "the quadrotor; this scenario's `plant` is a linear model "
                        "(use --plant linear)")


def check_policies(scenario, requests: list[PolicyRequest], *, wait: int,
                   robust: tuple[float, float] | None = None, sweep: SweepData | None = None,
                   optimize=None) -> None:
    """Refuse, before any computing, every requested policy that has no meaning on this
    scenario, in one line naming the policy and the reason (UserError)."""
    system = scenario.system()
    n = system.n_selectable
    names = _sensor_names(system)
    sensors = selectable_names(system)
    s1 = system.sensors[system.selectable[0]]
    for req in requests:
        kind = _kind(req)
        what = f"--policy {req.label}"
        if kind == "matrix" and np.shape(req.value) != (n, n):
            raise UserError(f"{what}: a {np.shape(req.value)[0]} x {np.shape(req.value)[1]} "
                            f"matrix for {n} selectable sensors ({names})")
        if kind == "pair" and n != 2 and alone_index(req, sensors) is None:
            raise UserError(f"{what}: (p, q) policies are for two selectable sensors; this "
                            f"scenario has {n} ({names}): use optimal, {sensors[0]} (S1 "
                            f"only), {sensors[1]} (S2 only) or P=[[...], ...]")
        if kind in ("adaptive", "robust") and n != 2:
            raise UserError(f"{what}: the {kind} policy flies (p, q) of two selectable "
                            f"sensors; this scenario has {n} ({names}): use optimal or "
                            "P=[[...], ...]")
        if kind == "adaptive" and s1.jam == "none":
            raise UserError(f"{what}: the adaptive policy estimates alpha from the jammed "
                            f"attempts of S1 ('{s1.name}'), which is never jammed (jam: none)")
        if kind == "robust" and robust is None:
            raise UserError(f"{what}: needs an interval of alpha: --robust LOW:HIGH or "
                            "simulation.robust: [LOW, HIGH]")
        if kind == "optimal" and sweep is not None and n != 2 and optimize is None:
            raise UserError(f"--sweep {sweep.info.path}: a p-q sweep holds no optimum for {n} "
                            f"selectable sensors ({names}): use --optimize OPT.h5, or neither")
        if kind in ("adaptive", "robust") and sweep is not None:
            require_physics(sweep.info, scenario.physics_sha256(), "rerun the sweep")
            if not np.any(sweep.wait == int(wait)):
                raise UserError(f"{sweep.info.path}: holds no slice for D = {wait} (it has D "
                                f"{list(map(int, sweep.wait))})")


# --------------------------------------------------------------------------- resolving


def _optimal_matrix(scenario, alpha: float, wait: int, optimize) -> np.ndarray:
    """P* for (alpha, D): from an optimize file (same physics, this slice held), else the
    optimiser on this one slice."""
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
    from .optimize import evaluator_for

    ev = evaluator_for(scenario)
    opt = ev.optimum(int(wait), float(alpha))
    if not np.isfinite(opt.J):
        raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists (the bound "
                        "is infinite for every policy)")
    return np.asarray(opt.policy, float)


def resolve_policies(scenario, requests: list[PolicyRequest], alpha: float, wait: int, *,
                     sweep: SweepData | None = None, cache=None,
                     robust: tuple[float, float] | None = None,
                     log: Callable[[str], None] | None = None,
                     optimize=None) -> dict[str, object]:
    """{label: (p, q), an N x N matrix, or a mode sampler} for the checked ``requests``:
    'optimal' from ``sweep``, ``optimize`` or the one slice through ``cache``; 'robust' the
    minimax-regret (p, q) over ``robust`` (the sweep grid's with a sweep); 'adaptive' an
    :class:`~securetrack_cli.policy.adaptive.AdaptivePolicy`."""
    from .sweep import optimum_from_sweep, slice_optimum

    n = scenario.system().n_selectable
    sensors = selectable_names(scenario.system())
    out: dict[str, object] = {}
    for req in requests:
        kind = _kind(req)
        if kind == "matrix":
            out[req.label] = np.asarray(req.value, float)
        elif kind == "pair" and n != 2:  # S1 / S2 by name: always S1 / always S2
            mat = np.zeros((n, n))
            mat[:, alone_index(req, sensors)] = 1.0
            out[req.label] = mat
        elif kind == "pair":
            out[req.label] = req.value
        elif kind == "optimal" and (optimize is not None or n != 2):
            out[req.label] = _optimal_matrix(scenario, alpha, wait, optimize)
        elif kind == "optimal":
            if sweep is not None:
                ps, qs, js = optimum_from_sweep(sweep, scenario, wait, alpha)
            else:
                ps, qs, js = slice_optimum(scenario, wait, alpha, cache)
            if not np.isfinite(js) or np.isnan(ps):
                raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists "
                                "(the bound is infinite for every (p, q) of the grid)")
            out[req.label] = (ps, qs)
        elif kind == "adaptive":
            table = defences.adaptive_table(
                scenario, wait, sweep, lambda a: slice_optimum(scenario, wait, a, cache))
            out[req.label] = defences.make_adaptive(scenario, table, alpha)
        elif kind == "robust":
            low, high = robust
            if sweep is not None:
                index = int(np.flatnonzero(sweep.wait == int(wait))[0])
                (p, q, regret, worst), _ = defences.robust_from_sweep(sweep, index, low, high)
            else:
                res = defences.robust_policy(scenario, wait, low, high)
                p, q, regret, worst = res.p, res.q, res.regret, res.alpha_worst
            if log is not None:
                log(f"robust for alpha in [{low:g}, {high:g}], D = {wait}: p = {p:.4f}, "
                    f"q = {q:.4f}, regret {regret:.2%} at alpha {worst:.4f}")
            out[req.label] = (p, q)
    return out


# --------------------------------------------------------------------------- the run


def _as_sweep(sweep) -> SweepData | None:
    if sweep is None:
        return None
    data = sweep if isinstance(sweep, SweepData) else read_sweep(sweep)
    if data.info.path is None:  # a result in memory: name it in messages
        data = dataclasses.replace(data, info=dataclasses.replace(data.info,
                                                                  path="<run_sweep result>"))
    return data


def settings(scenario, *, alpha=None, wait=None, runs=None, seed=None, plant=None,
             controller=None, estimator=None):
    """The scenario with simulate's options applied to its ``simulation`` keys (None: the
    key's value; with an attack schedule, alpha defaults to its time average)."""
    from ..policy.adaptive import time_average

    sim = scenario.simulation
    check_flight(scenario, plant=plant, controller=controller, estimator=estimator)
    if alpha is None and sim.attack_schedule:
        alpha = time_average(sim.attack_schedule, sim.duration)
    if alpha is not None:
        _check_alpha(alpha)
    if wait is not None:
        _check_wait(wait)
    changes = {k: v for k, v in (("alpha", None if alpha is None else float(alpha)),
                                 ("wait", None if wait is None else int(wait)), ("runs", runs),
                                 ("seed", seed), ("plant", plant),
                                 ("controller", controller), ("estimator", estimator))
               if v is not None}
    if not changes:
        return scenario
    return with_options(scenario, **changes)


def check_flight(scenario, *, plant=None, controller=None, estimator=None) -> None:
    """Refuse in one line, naming the option (or the key), a controller or estimator that
    has no meaning for the plant flown: ``trajectory`` and ``ekf`` linearise the
    quadrotor's rigid body and need the nonlinear plant (None: the scenario's key)."""
    from ..model.system import CONTROLLERS, ESTIMATORS, PLANTS

    sim = scenario.simulation
    for option, value, allowed in (("--plant", plant, PLANTS),
                                   ("--controller", controller, CONTROLLERS),
                                   ("--estimator", estimator, ESTIMATORS)):
        if value is not None and value not in allowed:
            raise UserError(f"{option} {value!r}: must be {' or '.join(allowed)}")
    flown = plant or sim.plant
    for option, value, default in (("controller", controller, "hover"),
                                   ("estimator", estimator, "kf")):
        given = value is not None
        value = value if given else getattr(sim, option)
        if value == default or flown == "nonlinear":
            continue
        where = f"--{option} {value}" if given else f"simulation.{option}: {value}"
        how = "--plant linear" if plant is not None else "simulation.plant: linear"
        raise UserError(f"{where}: linearises the quadrotor's rigid body (eqs. 25-26) and "
                        f"needs the nonlinear plant ({how} here; a linear plant gains "
                        "nothing from it): use --plant nonlinear")
    if (controller or sim.controller) == "trajectory" and scenario.is_quadrotor \
            and not set(sim.states) <= {"x", "y", "z"}:
        raise UserError("--controller trajectory: flies the flatness nominal of a circle of "
                        f"positions x, y, z; the reference states are {', '.join(sim.states)}")


def _check_alpha(alpha) -> None:
    import numbers

    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) \
            or not 0.0 <= float(alpha) <= 1.0:
        raise UserError(f"alpha = {alpha!r}: must be a number in [0, 1]")


def _check_wait(wait) -> None:
    import numbers

    if isinstance(wait, bool) or not isinstance(wait, numbers.Real) \
            or not float(wait).is_integer() or wait < 0:
        raise UserError(f"wait = {wait!r}: the camera wait D must be an integer >= 0")


def prepare_simulation(scenario, policies=DEFAULT_POLICIES, *, robust: str | None = None,
                       sweep=None, optimize=None, plant: str | None = None):
    """Everything ``run_simulation`` checks before computing, for a scenario whose
    simulate options are applied (:func:`settings`): (requests, interval, sweep data)."""
    check_simulable(scenario, plant)
    requests = policy_requests(policies, selectable_names(scenario.system()))
    interval = defences.scenario_interval(scenario, robust)
    sweep_data = _as_sweep(sweep)
    check_policies(scenario, requests, wait=scenario.simulation.wait, robust=interval,
                   sweep=sweep_data, optimize=optimize)
    return requests, interval, sweep_data


def run_simulation(scenario, policies=DEFAULT_POLICIES, *, cache=None, n_jobs: int = 1,
                   progress: Callable[[int, int], None] | None = None, robust: str | None = None,
                   sweep=None, optimize=None, log: Callable[[str], None] | None = None
                   ) -> SimulateData:
    """Monte Carlo closed-loop tracking of every policy on the same runs (common random
    numbers) at the scenario's ``simulation.alpha`` and ``simulation.wait`` (apply options
    with :func:`settings`), as :class:`SimulateData`. ``robust``: "LOW:HIGH", else
    simulation.robust; ``sweep``/``optimize``: where 'optimal' (and with a sweep 'robust'
    and the adaptive table) come from; ``cache``: the slice cache for the rest;
    ``progress(done, total)`` counts runs."""
    from ..policy.adaptive import alpha_schedule
    from ..simulation.inputs import SimulationInputs
    from ..simulation.montecarlo import run_policies
    from .parallel import chunk_mapper

    sim = scenario.simulation
    requests, interval, sweep_data = prepare_simulation(
        scenario, policies, robust=robust, sweep=sweep, optimize=optimize, plant=sim.plant)
    pq = resolve_policies(scenario, requests, sim.alpha, sim.wait, sweep=sweep_data,
                          cache=cache, robust=interval, log=log, optimize=optimize)
    inputs = SimulationInputs.from_scenario(scenario)
    alpha_true = None
    if sim.attack_schedule:
        alpha_true = alpha_schedule(sim.attack_schedule, inputs.steps, inputs.sample_time)
    done = [0]

    def step(k: int) -> None:
        done[0] += k
        if progress is not None:
            progress(done[0], sim.runs)

    if progress is not None:
        progress(0, sim.runs)
    integrity = integrity_for(scenario, inputs)
    r = run_policies(inputs, pq, sim.alpha, sim.wait, sim.runs, sim.seed, sim.plant,
                     progress=step, alpha_true=alpha_true, map_chunks=chunk_mapper(n_jobs),
                     integrity=integrity, controller=sim.controller,
                     estimator=sim.estimator)
    detection, offset = {}, None
    if integrity is not None:
        detection = {label: policy_figures(r.time, pr.error, pr.extra, integrity)
                     for label, pr in r.policies.items()}
        if integrity.spoof is not None:
            offset = integrity.spoof.offset(inputs.steps, inputs.sample_time)
    pols = {label: dict(p=pr.p, q=pr.q, J_bound=pr.J_bound, position=pr.position,
                        error=pr.error, trace_cov=pr.trace_cov, sensor=pr.sensor,
                        attack=pr.attack, cost=pr.cost,
                        **({"policy": pr.policy} if pr.policy is not None else {}))
            for label, pr in r.policies.items()}
    return SimulateData(info=result_info(scenario, "simulate"), alpha=float(sim.alpha),
                        wait=int(sim.wait), runs=int(sim.runs), steps=int(inputs.steps),
                        seed=int(sim.seed), plant=str(sim.plant),
                        sample_time=float(inputs.sample_time), time=r.time,
                        reference=r.reference, policies=pols, alpha_true=alpha_true,
                        adaptive={k: own for k, pr in r.policies.items()
                                  if (own := {n: v for n, v in pr.extra.items()
                                              if n not in ("statistic", "alarm")})},
                        detection=detection, spoof_offset=offset)


