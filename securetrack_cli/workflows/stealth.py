"""``securetrack stealth``: the clairvoyant stealthy reach of given policies (and, with a
frontier, of a (p, q) grid) against the scenario's spoof (``simulation.spoof``: the
sensor and rows) and chi2 detector (``simulation.detector``: the tested sensors and the
false-alarm level), as :class:`StealthData`.

:func:`plan_stealth` refuses what has no meaning before any work (no spoof, a cusum, a
nonlinear plant or the EKF, an attack schedule, a level not above the false-alarm level, a
mode sampler, a frontier for more than two selectable sensors); :func:`run_stealth` computes each policy's
reach over chunks of runs as cached tasks (:func:`reach_task`, key
:func:`keys.reach_key`), run i on simulate's mode path i (the same seed, alpha, D), and
J_est of each policy. The trade-off: J_est (jamming) against the steady reach (spoofing)
over the grid, its Pareto frontier, and the least-J policy whose reach is at most a limit
(:func:`choose`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..data.provenance import result_info
from ..data.stealth import Frontier, StealthData
from ..errors import UserError

#: Runs per cached task.
CHUNK_RUNS = 25
#: The frontier's (p, q) grid: 0, step, ..., 1 on both axes, p = q = 0 left out.
FRONTIER_STEP = 0.25
#: Times the reach over time is reported at (about this many, 0 and the end included).
TIME_POINTS = 60


@dataclass(frozen=True, eq=False)
class StealthPlan:
    """A checked stealth run: the simulation plan (scenario, policy requests, inputs,
    tracker), the level, the integrity attack it bounds (spoof with the level, detector),
    why its reach is unbounded ('' if it is not), the frontier asked for, the reach limit
    (None: none)."""

    simulation: object
    level: float
    integrity: object
    unbounded: str
    frontier: bool
    reach_limit: float | None


def plan_stealth(scenario, policies, *, level: float | None = None, frontier: bool = False,
                 reach_limit: float | None = None, flags: bool = False,
                 what: str = "stealth") -> StealthPlan:
    """Everything ``stealth`` checks before computing, for a scenario whose simulate
    options are applied (:func:`simulate.settings`); UserError in one line otherwise.
    ``what``: who asks for the reach, as the messages name it (``optimize --reach-limit``
    asks with no policies and no frontier)."""
    from ..simulation.spoof import Detector, Integrity
    from .simulate import plan_simulation

    sim = scenario.simulation
    opt = (lambda name: f"--{name.replace('_', '-')}") if flags else (lambda name: name)
    if sim.spoof is None:
        raise UserError(f"{scenario.name}: {what} needs simulation.spoof (the spoofed sensor "
                        "and its rows)")
    dc = sim.detector
    if dc is not None and dc.type == "cusum":
        raise UserError(f"{scenario.name}: simulation.detector.type cusum: the reach is "
                        "bounded by a chi2 test's noncentrality; use type chi2")
    if sim.attack_schedule:
        raise UserError(f"{scenario.name}: simulation.attack_schedule: the reach is computed "
                        "on the mode paths of a constant alpha (simulation.alpha); leave the "
                        "schedule out")
    if sim.plant != "linear" or sim.estimator != "kf":
        raise UserError(f"{scenario.name}: the reach is the linear closed loop's: it needs "
                        "simulation.plant linear and simulation.estimator kf")
    level = sim.spoof.level if level is None else level
    if level is None:
        given = f"{opt('level')} or " if what == "stealth" else ""
        raise UserError(f"{scenario.name}: {what} needs {given}simulation.spoof.level (the "
                        "per-step alarm probability the spoofer accepts)")
    false_alarm = 0.01 if dc is None else dc.false_alarm
    if not false_alarm < float(level) < 1:
        raise UserError(f"{opt('level')}: must be in ({false_alarm:g}, 1) (above the "
                        f"detector's false-alarm level), got {float(level):g}")
    if reach_limit is not None and not (frontier and float(reach_limit) > 0):
        raise UserError(f"{opt('reach_limit')}: needs {opt('frontier')} and a positive "
                        f"limit [m], got {reach_limit!r}")
    plan = plan_simulation(scenario, policies, flags=flags)
    for req in plan.requests:
        if (req.value if isinstance(req.value, str) else
                req.label if req.value is None else None) == "adaptive":
            raise UserError(f"--policy {req.label}: the adaptive policy's path depends on "
                            "its jam observations; give (p, q) or P=[[...]] policies")
    system = scenario.system()
    if frontier and system.n_selectable != 2:
        raise UserError(f"{opt('frontier')}: the (p, q) grid is for two selectable sensors; "
                        f"this scenario has {system.n_selectable} (optimize --reach-limit "
                        "weighs the optimum moved toward each sensor)")
    integ = Integrity.from_scenario(scenario, plan.inputs)
    spoof = dataclasses.replace(integ.spoof, level=float(level))
    det = integ.detector
    if dc is None or dc.type == "none":
        det = Detector("chi2", (), level=false_alarm)
    name = system.sensors[spoof.sensor].name
    unbounded = ""
    if spoof.sensor not in det.sensors:
        unbounded = (f"no detector tests '{name}': its spoofed rows move the estimate "
                     "unseen" if not det.sensors else
                     f"the detector does not test '{name}' (it tests "
                     f"{', '.join(system.sensors[i].name for i in det.sensors)}): its "
                     "spoofed rows move the estimate unseen")
    return StealthPlan(plan, float(level), Integrity(spoof, det), unbounded, bool(frontier),
                       None if reach_limit is None else float(reach_limit))


def reach_task(shared, policy: np.ndarray, alpha: float, wait: int, lo: int, hi: int,
               times) -> np.ndarray:
    """(hi - lo, len(times)) the reach of runs lo..hi-1 of ``policy`` at (alpha, D) (a
    cached task; ``shared``: inputs, tracker, integrity attack, seed, runs)."""
    from ..simulation.reach import policy_reach

    inputs, tracker, integrity, seed, runs = shared
    return policy_reach(inputs, tracker, policy, alpha, wait, seed, runs, integrity,
                        np.asarray(times, np.int64), lo, hi)


def run_chunks(runs: int) -> list[tuple[int, int]]:
    """The chunks of runs (lo, hi) a policy's reach is computed in (one task each)."""
    return [(lo, min(lo + CHUNK_RUNS, runs)) for lo in range(0, runs, CHUNK_RUNS)]


def flight_attrs(integrity, system, sim, level: float, unbounded: str) -> dict:
    """The attributes every reach result records of its flight: the spoofed sensor and
    rows, the test, its false-alarm level and the per-step noncentrality of ``level``,
    runs, seed and why the reach is unbounded ('' if it is not)."""
    from ..simulation.reach import noncentrality

    spoof, det = integrity.spoof, integrity.detector
    tested = int(sum(system.sensors[i].rows for i in det.sensors if i == spoof.sensor))
    return dict(false_alarm=float(det.level), runs=int(sim.runs), seed=int(sim.seed),
                sensor=system.sensors[spoof.sensor].name, rows=",".join(sim.spoof.states),
                tested=",".join(system.sensors[i].name for i in det.sensors),
                noncentrality=float(noncentrality(level, det.level, tested))
                if tested else float("nan"), unbounded=unbounded)


def frontier_grid() -> list[tuple[float, float]]:
    """The frontier's (p, q) grid: 0, FRONTIER_STEP, ..., 1 on both axes, p = q = 0 left
    out."""
    axis = np.round(np.arange(0.0, 1.0 + 1e-9, FRONTIER_STEP), 12)
    return [(float(p), float(q)) for p in axis for q in axis if p + q > 0]


def pareto(j: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Indices of the points no other point dominates (J and reach both no larger, one
    smaller; of equal points the first), by increasing J (then reach)."""
    j, reach = np.asarray(j, float), np.asarray(reach, float)
    out = []
    for i in range(j.size):
        dominated = (j <= j[i]) & (reach <= reach[i]) & ((j < j[i]) | (reach < reach[i]))
        equal = (j == j[i]) & (reach == reach[i]) & (np.arange(j.size) < i)
        if not (dominated.any() or equal.any()):
            out.append(i)
    return np.array(sorted(out, key=lambda i: (j[i], reach[i])), dtype=np.int64)


def choose(j: np.ndarray, reach: np.ndarray, limit: float) -> int:
    """The least-J index whose reach is at most ``limit`` (ties: the smaller reach), else
    the least reach (ties: the smaller J)."""
    j, reach = np.asarray(j, float), np.asarray(reach, float)
    ok = np.flatnonzero(reach <= limit)
    if ok.size:
        return int(min(ok, key=lambda i: (j[i], reach[i])))
    return int(min(range(j.size), key=lambda i: (reach[i], j[i])))


def run_stealth(plan: StealthPlan, *, cache=None, n_jobs: int = 1,
                progress: Callable[[int, int], None] | None = None,
                log: Callable[[str], None] | None = None) -> StealthData:
    """The reach of every policy of ``plan`` (and of the frontier's grid) at the scenario's
    simulation.alpha and .wait over simulation.runs runs, as :class:`StealthData`."""
    from ..simulation.inputs import as_policy
    from ..simulation.montecarlo import policy_bounds
    from ..simulation.reach import reach_times
    from .keys import reach_key
    from .simulate import resolve_policies
    from .tasks import Progress, Task, run_tasks

    sp = plan.simulation
    scenario, inputs = sp.scenario, sp.inputs
    sim = scenario.simulation
    system = inputs.system
    n_sel = system.n_selectable
    mats = {label: as_policy(pol, n_sel) for label, pol in
            resolve_policies(sp, cache=cache, log=log).items()}
    times = reach_times(inputs.steps, TIME_POINTS)
    last = np.array([inputs.steps])
    grid = frontier_grid() if plan.frontier else []
    grid_mats = [as_policy(pq, n_sel) for pq in grid]
    bounds = run_chunks(sim.runs)
    wanted = {}    # tag -> key; one task per key (the same policy asked twice, or on the grid)
    tasks = {}
    for tag, mat, at in ([(("policy", label), mat, times) for label, mat in mats.items()]
                         + [(("grid", g), mat, last) for g, mat in enumerate(grid_mats)]):
        for lo, hi in bounds:
            key = reach_key(scenario, plan.level, mat, lo, hi, at)
            wanted[tag + (lo,)] = key
            tasks.setdefault(key, Task(key, key, (mat, float(sim.alpha), int(sim.wait),
                                                  lo, hi, at)))
    shared = (inputs, sp.tracker, plan.integrity, int(sim.seed), int(sim.runs))
    by_key = run_tasks(reach_task, list(tasks.values()), cache=cache, n_jobs=n_jobs,
                       setup=lambda: shared, progress=Progress(progress), log=log,
                       what="reach tasks", whose="this stealth run")
    values = {tag: by_key[key] for tag, key in wanted.items()}
    reach = np.stack([np.concatenate([values[("policy", label, lo)] for lo, _ in bounds])
                      for label in mats])
    mean, p95 = _over_runs(reach)
    steady = mean[:, -1]
    j = policy_bounds(inputs, np.stack(list(mats.values())), sim.alpha, sim.wait)
    frontier = None
    if grid:
        g_reach = np.array([_over_runs(np.concatenate(
            [values[("grid", g, lo)] for lo, _ in bounds])[None])[0][0, -1]
            for g in range(len(grid))])
        g_j = policy_bounds(inputs, np.stack(grid_mats), sim.alpha, sim.wait)
        chosen = -1 if plan.reach_limit is None else choose(g_j, g_reach, plan.reach_limit)
        frontier = Frontier(p=np.array([p for p, _ in grid]), q=np.array([q for _, q in grid]),
                            J=np.asarray(g_j, float), reach_steady=g_reach,
                            pareto=pareto(g_j, g_reach), chosen=chosen,
                            reach_limit=np.nan if plan.reach_limit is None
                            else plan.reach_limit)
    attrs = dict(flight_attrs(plan.integrity, system, sim, plan.level, plan.unbounded),
                 level=float(plan.level), alpha=float(sim.alpha), wait=int(sim.wait),
                 start=float(plan.integrity.spoof.start_time))
    return StealthData(info=result_info(scenario, "stealth"), policy=tuple(mats),
                       time=times * inputs.sample_time, reach=reach, reach_mean=mean,
                       reach_p95=p95, reach_steady=steady, J=np.asarray(j, float),
                       attrs=attrs, frontier=frontier)


def _over_runs(reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, 95th percentile) over runs of reach (policies, runs, T); inf stays inf."""
    with np.errstate(invalid="ignore"):
        mean = reach.mean(axis=1)
        p95 = np.quantile(reach, 0.95, axis=1)
    p95 = np.where(np.isnan(p95) & np.isinf(reach).any(axis=1), np.inf, p95)
    return mean, p95
