"""``optimize --reach-limit R``: at every (D, alpha) of an optimize result, the policy with
the least J_est (eq. 22) whose clairvoyant stealthy steady reach (``stealth``'s: the mean
over simulate's runs of the reach at the end of the flight) is at most R, among the slice's
optimum P* and, for two selectable sensors, the (p, q) grid of ``stealth --frontier``, for
more, P* moved toward each sensor alone (:func:`toward_each_sensor`); where every one's
reach is above R, the one with the least reach.

A slice's candidates are tried in increasing J, P* first: the first whose reach is at most
R is the answer over all of them, so a slice costs one reach per candidate cheaper than its
answer, plus its own. Each round computes the next candidate of every open slice as cached
tasks through the engine (key :func:`keys.reach_key`, the same as ``stealth --frontier``'s
at that alpha and D, in the same chunks of runs); the answer depends only on the
candidates' J and reach, so it is the same for any number of jobs.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..data.optimize import OptimizeData, ReachLimited
from ..errors import UserError
from .options import spelled


@dataclass(frozen=True, eq=False)
class ReachLimitPlan:
    """A checked reach limit: the stealth plan of the scenario (no policies: its inputs,
    tracker, level and integrity attack) and the limit R [m]."""

    stealth: object
    limit: float


def plan_reach_limit(scenario, limit, *, flags: bool = False) -> ReachLimitPlan:
    """Everything ``optimize --reach-limit`` checks before computing: a positive limit and
    what ``stealth`` checks of the spoof, the detector and the flight
    (:func:`stealth.plan_stealth`); UserError in one line otherwise."""
    from .simulate import selectable_names, settings
    from .stealth import plan_stealth

    name = spelled("reach_limit", flags)
    try:
        value = float(limit)
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise UserError(f"{name}: must be a positive distance [m], got {limit!r}")
    system = scenario.system()
    flight = settings(scenario)
    some = selectable_names(system)[:1]     # the plan's inputs need a policy; none is flown
    return ReachLimitPlan(plan_stealth(flight, some, flags=flags, what=name), value)


def toward_each_sensor(policy: np.ndarray, step: float) -> np.ndarray:
    """(N * m, N, N) the switching matrix ``policy`` moved toward each sensor j alone (every
    row e_j): (1 - t) P + t 1 e_j' for t = step, 2 step, ..., 1 (m values), sensor by
    sensor: a sample of each row's simplex around P, from P to every corner."""
    n = policy.shape[0]
    ts = np.arange(1, int(round(1 / step)) + 1) * step
    return np.array([(1 - t) * policy + t * np.outer(np.ones(n), np.eye(n)[j])
                     for j in range(n) for t in ts])


def candidates(data: OptimizeData, inputs, i: int, k: int) -> list[tuple[float, np.ndarray]]:
    """The policies weighed at slice (i, k): [(J, P)], P* first, then the (p, q) grid's
    (two sensors) or :func:`toward_each_sensor`'s (more) by increasing J (ties: their
    order; a J that is not finite last)."""
    from ..simulation.inputs import as_policy
    from ..simulation.montecarlo import policy_bounds
    from .stealth import FRONTIER_STEP, frontier_grid

    star = np.asarray(data.policy[i, k], float)
    if data.n_sensors == 2:
        mats = np.stack([as_policy(pq, 2) for pq in frontier_grid()])
    else:
        mats = toward_each_sensor(star, FRONTIER_STEP)
    j = policy_bounds(inputs, mats, float(data.alpha[k]), int(data.wait[i]))
    order = sorted(range(len(mats)), key=lambda g: (not np.isfinite(j[g]), j[g], g))
    return [(float(data.J_star[i, k]), star)] + [(float(j[g]), mats[g]) for g in order]


def with_reach_limit(data: OptimizeData, plan: ReachLimitPlan, *, cache=None, n_jobs: int = 1,
                     backend: str | None = None, progress=None,
                     log: Callable[[str], None] | None = None) -> OptimizeData:
    """``data`` with its ``reach_limited``: the least-J policy within the reach limit at
    every (D, alpha) (module docstring)."""
    from .keys import reach_key
    from .stealth import FRONTIER_STEP, flight_attrs, reach_task, run_chunks
    from .tasks import Task, as_progress, run_tasks

    progress = as_progress(progress)
    sp = plan.stealth.simulation
    scenario, inputs = sp.scenario, sp.inputs
    sim = scenario.simulation
    level, limit = plan.stealth.level, plan.limit
    slices = [(i, k) for i in range(len(data.wait)) for k in range(len(data.alpha))]
    cands = {s: candidates(data, inputs, *s) for s in slices}
    flights = {s: dataclasses.replace(scenario, simulation=dataclasses.replace(
        sim, alpha=float(data.alpha[s[1]]), wait=int(data.wait[s[0]]))) for s in slices}
    bounds = run_chunks(sim.runs)
    last = np.array([inputs.steps])
    shared = (inputs, sp.tracker, plan.stealth.integrity, int(sim.seed), int(sim.runs))
    n_runs = int(sim.runs)

    def batch(requests) -> dict[tuple, np.ndarray]:
        """{(slice, candidate, lo): the reach at the end of runs lo..hi-1} of [(slice,
        candidate, lo, hi)], one engine run."""
        tasks, wanted = {}, {}
        for s, c, lo, hi in requests:
            mat = cands[s][c][1]
            key = reach_key(flights[s], level, mat, lo, hi, last)
            wanted[s, c, lo] = key
            tasks.setdefault(key, Task(key, key, (mat, float(data.alpha[s[1]]),
                                                  int(data.wait[s[0]]), lo, hi, last)))
        found = run_tasks(reach_task, list(tasks.values()), cache=cache, n_jobs=n_jobs,
                          backend=backend, setup=lambda: shared, progress=progress, log=log,
                          valid=lambda v: v.ndim == 2 and v.shape[1] == 1,
                          what="reach tasks", whose="this optimize")
        return {r: found[key][:, -1] for r, key in wanted.items()}

    total: dict[tuple, float] = {}      # (slice, candidate) -> sum of the runs' reach so far
    chunks: dict[tuple, int] = {}       # (slice, candidate) -> chunks of runs computed
    open_at = {s: 0 for s in slices}    # slice -> the candidate it tries
    chosen: dict[tuple, int] = {}
    fallback = []                       # slices where every candidate is above the limit

    def add(values) -> None:
        for (s, c, _lo), v in values.items():
            total[s, c] = total.get((s, c), 0.0) + float(np.sum(v))
            chunks[s, c] = chunks.get((s, c), 0) + 1

    best: dict[tuple, int] = {}         # slice -> the best candidate within the limit so far

    def tied(s, c) -> bool:             # the next candidate has the same J as the best
        return (s in best and c + 1 < len(cands[s])
                and cands[s][c + 1][0] == cands[s][best[s]][0])

    while open_at:     # one chunk of runs of every open slice's candidate per round
        add(batch([(s, c) + bounds[chunks.get((s, c), 0)] for s, c in open_at.items()]))
        for s, c in list(open_at.items()):
            done = chunks[s, c] == len(bounds)
            mean = total[s, c] / n_runs         # a reach is >= 0: the mean is at least this
            if done and mean <= limit:
                if s not in best or mean < total[s, best[s]] / n_runs:   # ties: the smaller
                    best[s] = c                                           # reach, then order
            elif not (done or (c > 0 and mean > limit)):
                continue                         # its next chunk of runs
            if tied(s, c) or (s not in best and c + 1 < len(cands[s])):
                open_at[s] = c + 1
                continue
            if s in best:
                chosen[s] = best[s]
            else:
                fallback.append(s)
            del open_at[s]
    # every candidate above the limit: the least reach needs all the runs of each
    add(batch([(s, c) + bounds[h] for s in fallback for c in range(len(cands[s]))
               for h in range(chunks.get((s, c), 0), len(bounds))]))
    for s in fallback:
        chosen[s] = min(range(len(cands[s])), key=lambda e: (total[s, e], cands[s][e][0], e))
    tried = {s: 1 + max(c for (t, c) in chunks if t == s) for s in slices}
    reach = {sc: v / n_runs for sc, v in total.items()}
    shape = (len(data.wait), len(data.alpha))

    def table(f, dtype=float):
        return np.array([f(s) for s in slices], dtype=dtype).reshape(shape)

    attrs = dict(flight_attrs(plan.stealth.integrity, inputs.system, sim, level,
                              plan.stealth.unbounded), duration=float(sim.duration))
    return dataclasses.replace(data, reach_limited=ReachLimited(
        limit=float(limit), level=float(level), step=float(FRONTIER_STEP),
        policy=np.array([cands[s][chosen[s]][1] for s in slices]).reshape(
            shape + (data.n_sensors, data.n_sensors)),
        J=table(lambda s: cands[s][chosen[s]][0]), reach=table(lambda s: reach[s, chosen[s]]),
        reach_star=table(lambda s: reach[s, 0]),
        evaluated=table(lambda s: tried[s], np.int64),
        attrs=attrs))
