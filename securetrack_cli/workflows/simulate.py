"""``securetrack simulate``: which policies a scenario can fly, their (p, q) or switching
matrix, and the Monte Carlo of all of them on the same runs, as :class:`SimulateData`.

:func:`settings` applies the options to the scenario's ``simulation`` keys; then
:func:`plan_simulation` checks every policy against the scenario before anything is
computed (a combination without meaning, such as a (p, q) pair for three selectable
sensors, the adaptive policy without a jammable S1 or a robust policy without an interval,
is refused in one line naming the option or key) and builds the run's inputs and its
tracker (the LQR of eq. 9) once. :func:`run_simulation` resolves the policies that need
computing (:func:`resolve_policies`: ``optimal`` from a sweep file, an optimize file or
this one slice through the cache; ``robust``, the minimax regret over an interval of
alpha, from the sweep's grid or by the exchange method; ``adaptive`` as an in-flight
estimator with its table alpha -> (p*, q*); ``game``, the leader policy of the game
against ``attack.strategic``, whose jammer's best response then replaces the attacker of
the whole run: :func:`against_best_jammer`) and flies them all on the same runs.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..data.optimize import OptimizeData
from ..data.provenance import result_info
from ..data.simulate import SimulateData
from ..data.sweep import SweepData
from ..errors import UserError
from ..scenario.load import with_options
from ..store.common import require_physics
from ..simulation.spoof import Integrity
from ..store.files import read_optimize, read_sweep
from . import defences
from .options import parse_interval, spellings

#: Policies by name: (p, q) of eq. (5); ``gps`` / ``camera`` are S1 / S2 alone in any
#: scenario (the paper's spellings), as are the names of the scenario's S1 and S2
#: (:func:`sensor_policy`), which then label them.
NAMED_POLICIES = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "periodic": (1.0, 1.0)}
#: The policies computed from the scenario (and their options), not given by numbers.
COMPUTED_POLICIES = ("optimal", "adaptive", "robust", "game")
#: The policies ``securetrack simulate`` runs when none are given.
DEFAULT_POLICIES = ("optimal", "gps", "camera")


@dataclass(frozen=True)
class PolicyRequest:
    """One policy asked for: its ``label`` and its value: a (p, q) pair, an N x N matrix,
    the name of one of :data:`COMPUTED_POLICIES`, or None (the label is that name)."""

    label: str
    value: object = None


# --------------------------------------------------------------------------- parsing


def parse_policy(text: str, sensors: tuple[str, ...] = ("gps", "camera")
                 ) -> tuple[str, object]:
    """'optimal' | 'adaptive' | 'robust' | 'game' -> (name, None); 'gps' | 'camera' | 'periodic' |
    'p=0.3,q=0.7' -> (label, (p, q)); 'P=[[...], ...]' -> (label, the N x N switching
    matrix). Raises UserError, listing the policies by the selectable ``sensors``' names."""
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
        raise UserError(f"policy {text!r}: unknown policy; use optimal, "
                        f"{', '.join(sensors[:2])}, "
                        "periodic, adaptive, robust, game or p=<0..1>,q=<0..1>")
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
        requests = [sensor_policy(t, sensors) or PolicyRequest(*parse_policy(t, sensors))
                    for t in policies]
    if not requests:
        raise UserError("policies: none given")
    return requests


def _kind(req: PolicyRequest) -> str:
    """'optimal', 'adaptive', 'robust', 'game' (computed), 'pair' or 'matrix'."""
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


def check_policies(scenario, requests: list[PolicyRequest], *, wait: int,
                   robust: tuple[float, float] | None = None, sweep: SweepData | None = None,
                   optimize=None, alpha_given: bool = False) -> None:
    """Refuse, before any computing, every requested policy that has no meaning on this
    scenario, in one line naming the policy and the reason (UserError); ``alpha_given``:
    the caller set alpha (which the game's jammer chooses itself)."""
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
        if kind == "game":
            check_game(scenario, what, alpha_given)
            if sweep is not None or optimize is not None:
                given = "--sweep" if sweep is not None else "--optimize"
                raise UserError(f"{what}: the jammer's best response replaces the "
                                f"scenario's attacker, which the {given} file was computed "
                                "for; leave it out")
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


def check_game(scenario, what: str, alpha_given: bool) -> None:
    """The checks of ``--policy game``: the game's own (:func:`~.game.plan_game`: two
    selectable sensors, a jammable sensor, attack.strategic), one budget, and no alpha of
    the caller's or attack schedule (the jammer chooses its law: its best response)."""
    from .game import plan_game

    if scenario.strategic is None:
        raise UserError(f"{what}: needs the strategic jammer of the scenario's "
                        "attack.strategic (its budget, at least)")
    try:
        plan_game(scenario)
    except UserError as exc:
        raise UserError(f"{what}: {str(exc).removeprefix('game: ')}") from None
    if len(scenario.strategic.budget) != 1:
        raise UserError(f"{what}: attack.strategic.budget is a sweep "
                        f"({len(scenario.strategic.budget)} budgets); simulate flies one")
    if alpha_given:
        raise UserError(f"{what}: the jammer chooses its rate (its best response to the "
                        "leader policy): leave alpha out")
    if scenario.simulation.attack_schedule:
        raise UserError(f"{what}: the jammer chooses its law (its best response to the "
                        "leader policy), so simulation.attack_schedule has no meaning here")


def against_best_jammer(plan: "SimulationPlan", cache=None,
                        log: Callable[[str], None] | None = None) -> "SimulationPlan":
    """The plan of a run with ``--policy game``: the game at the scenario's budget and
    simulation.wait (a cached task), the request 'game' as the leader policy (p, q), and
    the scenario's attacker and simulation.alpha replaced by the jammer's best response
    to it (bursty with its correlation for the bursty family), which every policy of the
    run flies against; the inputs built again for that attacker."""
    from ..scenario.scenario import AttackConfig
    from ..simulation.inputs import SimulationInputs
    from .game import plan_game, run_game

    scenario = plan.scenario
    sim = scenario.simulation
    one = dataclasses.replace(scenario, wait=(int(sim.wait),))
    game = run_game(plan_game(one), cache=cache)
    p, q = (float(v) for v in game.policy[0, 0])
    alpha, corr = float(game.alpha_best[0, 0]), float(game.correlation_best[0, 0])
    bursty = game.family == "bursty"
    attack = AttackConfig(model="bursty" if bursty else "bernoulli",
                          correlation=corr if bursty else None,
                          inflation=scenario.attack.inflation)
    written = scenario.written | ({"attack"} if attack != AttackConfig() else set())
    jammed = dataclasses.replace(scenario, attack=attack, written=frozenset(written),
                                 simulation=dataclasses.replace(sim, alpha=alpha))
    if log is not None:
        law = f"alpha = {alpha:.4f}" + (f", correlation {corr:.4f}" if bursty else "")
        log(f"game at budget {float(game.budget[0]):g}, D = {sim.wait}: leader policy "
            f"p = {p:.4f}, q = {q:.4f}, V_lead {float(game.V_lead[0, 0]):.5g}; every policy "
            f"flies against the jammer's best response ({law})")
    requests = tuple(PolicyRequest(r.label, (p, q)) if _kind(r) == "game" else r
                     for r in plan.requests)
    return dataclasses.replace(plan, scenario=jammed, requests=requests,
                               inputs=SimulationInputs.from_scenario(jammed))


# --------------------------------------------------------------------------- resolving


def _optimal_matrix(scenario, alpha: float, wait: int, optimize: OptimizeData | None
                    ) -> np.ndarray:
    """P* for (alpha, D): from an optimize file's data (same physics, this slice held),
    else the optimizer on this one slice."""
    if optimize is not None:
        path = optimize.info.path
        require_physics(optimize.info, scenario.physics_sha256(), "rerun optimize")
        di = np.flatnonzero(optimize.wait == int(wait))
        ai = np.flatnonzero(np.abs(optimize.alpha - float(alpha)) <= 1e-9)
        if not di.size or not ai.size:
            raise UserError(f"{path}: holds no optimum for alpha = {alpha:g}, D = {wait}")
        P = np.asarray(optimize.policy[di[0], ai[0]], float)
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


def _robust_task(scenario, wait: int, low: float, high: float, cache=None) -> np.ndarray:
    """The packed robust policies (:data:`~.defences.PACKED`, then the curves) over [low,
    high] at D = wait through the cache: the task ``optimize --robust`` runs for that D
    with the default search, so both commands give one answer."""
    from .optimize import evaluator_for, resolve_search
    from .tasks import run_tasks

    tasks = defences.regret_tasks(scenario, [wait], low, high, resolve_search(scenario, "auto"))
    try:
        return run_tasks(defences.regret_task, tasks, cache=cache,
                         setup=lambda: evaluator_for(scenario), valid=defences.valid_regret)[0]
    except defences.NoRegret as exc:
        raise defences.no_regret_error(exc, low, high) from None


def resolve_policies(plan: "SimulationPlan", cache=None,
                     log: Callable[[str], None] | None = None) -> dict[str, object]:
    """{label: (p, q), an N x N matrix, or a mode sampler} for the plan's checked
    requests: 'optimal' from the plan's sweep or optimize data or the one slice through
    ``cache``; 'robust' the minimax-regret (p, q) over the plan's interval (the sweep
    grid's with a sweep; the one an optimize file holds for this interval and physics;
    else the cached task ``optimize --robust`` runs); 'adaptive' an
    :class:`~securetrack_cli.policy.adaptive.AdaptivePolicy`."""
    from .sweep import grid_optimum_from_sweep, grid_optimum_at

    scenario, sweep = plan.scenario, plan.sweep
    alpha, wait = scenario.simulation.alpha, scenario.simulation.wait
    n = scenario.system().n_selectable
    sensors = selectable_names(scenario.system())
    out: dict[str, object] = {}
    for req in plan.requests:
        kind = _kind(req)
        if kind == "matrix":
            out[req.label] = np.asarray(req.value, float)
        elif kind == "pair" and n != 2:  # S1 / S2 by name: always S1 / always S2
            mat = np.zeros((n, n))
            mat[:, alone_index(req, sensors)] = 1.0
            out[req.label] = mat
        elif kind == "pair":
            out[req.label] = req.value
        elif kind == "optimal" and (plan.optimize is not None or n != 2):
            out[req.label] = _optimal_matrix(scenario, alpha, wait, plan.optimize)
        elif kind == "optimal":
            if sweep is not None:
                ps, qs, js = grid_optimum_from_sweep(sweep, scenario, wait, alpha)
            else:
                ps, qs, js = grid_optimum_at(scenario, wait, alpha, cache)
            if not np.isfinite(js) or np.isnan(ps):
                raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists "
                                "(the bound is infinite for every (p, q) of the grid)")
            out[req.label] = (ps, qs)
        elif kind == "adaptive":
            table = defences.adaptive_table(
                scenario, wait, sweep, lambda a: grid_optimum_at(scenario, wait, a, cache))
            out[req.label] = defences.make_adaptive(scenario, table, alpha)
        elif kind == "robust":
            low, high = plan.robust
            source = ""
            if sweep is not None:
                index = int(np.flatnonzero(sweep.wait == int(wait))[0])
                (p, q, regret, worst), _ = defences.robust_from_sweep(sweep, index, low, high)
            else:
                v = defences.stored_robust(plan.optimize, scenario, wait, low, high)
                if v is not None:
                    source = f" (read from {plan.optimize.info.path})"
                else:
                    v = _robust_task(scenario, wait, low, high, cache)
                p, q, regret, worst = (float(x) for x in v[:4])
            if log is not None:
                log(f"robust for alpha in [{low:g}, {high:g}], D = {wait}: "
                    f"{defences.policy_words(p, q)}, regret {regret:.2%} at alpha "
                    f"{worst:.4f}{source}")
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


def _as_optimize(optimize) -> OptimizeData | None:
    if optimize is None or isinstance(optimize, OptimizeData):
        return optimize
    return read_optimize(optimize)


def settings(scenario, *, alpha=None, wait=None, runs=None, seed=None, plant=None,
             controller=None, estimator=None, flags: bool = False):
    """The scenario with simulate's options applied to its ``simulation`` keys (None: the
    key's value; with an attack schedule, alpha defaults to its time average), each
    checked by the code that checks its key in a file, the flight as a whole too (a
    controller or estimator that needs the nonlinear plant, the nonlinear plant of a
    linear model); ``flags``: messages name the command-line flags, else the keywords."""
    from ..policy.adaptive import time_average

    sim = scenario.simulation
    if alpha is None and sim.attack_schedule:
        alpha = time_average(sim.attack_schedule, sim.duration)
    given = {k: v for k, v in (("alpha", alpha), ("wait", wait), ("runs", runs),
                                ("seed", seed), ("plant", plant), ("controller", controller),
                                ("estimator", estimator)) if v is not None}
    return with_options(scenario, source="", names=spellings(given, flags), **given)


@dataclass(frozen=True, eq=False)
class SimulationPlan:
    """One Monte Carlo, checked and prepared: the scenario (options applied), the policy
    requests, the robust interval (or None), the sweep and optimize data the policies come
    from (or None), the numeric inputs and the tracker, each built once."""

    scenario: object
    requests: tuple[PolicyRequest, ...]
    robust: tuple[float, float] | None
    sweep: SweepData | None
    optimize: OptimizeData | None
    inputs: object
    tracker: object


def plan_simulation(scenario, policies=DEFAULT_POLICIES, *, robust: str | None = None,
                    sweep=None, optimize=None, flags: bool = False,
                    alpha_given: bool = False) -> SimulationPlan:
    """Everything a Monte Carlo checks before computing, for a scenario whose simulate
    options are applied (:func:`settings`): (A, B) stabilisable (naming the states), the
    reference states of a `plant`, the LQR of eq. (9) for (A, B, Q, R), the plant flown,
    every policy against the scenario, the sweep and optimize files (read here, once).
    The filter's side, (A, every sensor's rows) observable and Q, R positive definite, is
    checked when the scenario is read."""
    from ..simulation.inputs import SimulationInputs

    sim = scenario.simulation
    check_stabilisable(scenario)
    try:
        inputs = SimulationInputs.from_scenario(scenario)
        tracker = _tracker(inputs, sim.controller)
    except ValueError as exc:   # (numpy's LinAlgError is a ValueError)
        raise UserError(f"{scenario.name}: cannot simulate this scenario: {exc}") from None
    requests = policy_requests(policies, selectable_names(scenario.system()))
    interval = None
    if robust is not None:
        interval = parse_interval(robust, flags) if isinstance(robust, str) else \
            tuple(robust)
    elif sim.robust is not None:
        interval = sim.robust
    sweep_data, optimize_data = _as_sweep(sweep), _as_optimize(optimize)
    check_policies(scenario, requests, wait=sim.wait, robust=interval, sweep=sweep_data,
                   optimize=optimize_data, alpha_given=alpha_given)
    return SimulationPlan(scenario, tuple(requests), interval, sweep_data, optimize_data,
                          inputs, tracker)


def _tracker(inputs, controller: str):
    """The tracker flown: Lemma 4.2's (hover) or the time-varying LQR along the flatness
    nominal (trajectory)."""
    if controller == "trajectory":
        from ..simulation.ltv import TrajectoryTracker

        return TrajectoryTracker.build(inputs)
    from ..simulation.tracker import Tracker

    return Tracker.build(inputs)


def run_simulation(plan: SimulationPlan, *, cache=None, n_jobs: int = 1,
                   progress: Callable[[int, int], None] | None = None,
                   log: Callable[[str], None] | None = None) -> SimulateData:
    """Monte Carlo closed-loop tracking of every policy of ``plan``
    (:func:`plan_simulation`) on the same runs (common random numbers) at the scenario's
    ``simulation.alpha`` and ``simulation.wait``, as :class:`SimulateData`. ``cache``: the
    slice cache for the policies computed here; ``progress(done, total)`` counts runs;
    ``log`` gets the robust policy's line."""
    from ..policy.adaptive import alpha_schedule
    from ..simulation.montecarlo import run_policies
    from .parallel import chunk_mapper

    if any(_kind(r) == "game" for r in plan.requests):
        plan = against_best_jammer(plan, cache, log)
    scenario, inputs = plan.scenario, plan.inputs
    sim = scenario.simulation
    pq = resolve_policies(plan, cache=cache, log=log)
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
    data = run_policies(inputs, pq, sim.alpha, sim.wait, sim.runs, sim.seed, sim.plant,
                        progress=step, alpha_true=alpha_true, map_chunks=chunk_mapper(n_jobs),
                        integrity=Integrity.from_scenario(scenario, inputs),
                        controller=sim.controller, estimator=sim.estimator,
                        tracker=plan.tracker)
    return dataclasses.replace(data, info=result_info(scenario, "simulate"))
