"""The p-q sweep: split into (D, alpha) slices, served from cache or computed in parallel.

The unit of work and of caching is one slice: J over the whole p x q grid for one
(physics, D, alpha, p-grid, q-grid, solver). Its key is a sha256 of exactly those inputs
(and the solver's algorithm version), so overlapping configs share slices. Slices run on
joblib workers and come back as they finish; only this (parent) process writes the cache,
one entry per finished slice, so an interrupted sweep loses only the slices in flight.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..bound.solve import j_est_slice, grid_optimum, ready
from ..errors import UserError
from ..model.system import System
from ..scenario.scenario import Scenario
from ..data.provenance import result_info
from ..data.sweep import SweepData
from ..store.cache import SliceCache
from ..store.common import require_physics
from .keys import sweep_slice_key, sweep_slice_keys
from .tasks import Progress, Task, as_progress, run_tasks


#: A sweep with more points than this left to compute is not started silently (--yes).
LARGE_SWEEP_POINTS = 10**8
#: A point slower than this is said up front; a sweep estimated longer than
#: LONG_SWEEP_SECONDS is not started silently either.
SLOW_POINT_SECONDS = 1.0
LONG_SWEEP_SECONDS = 4 * 3600.0
#: A sweep of at most this many points begins in this process, and starts its workers
#: only once they are worth their start (:func:`~.parallel.as_finished`): at about 15 us a
#: point on the paper's kernel its work is then at most ~1.5 s, which the workers' start
#: (~1 s) would not shorten; a larger one (the paper's Fig. 2, 3.1 million points) needs
#: them and starts them at once (a first slice computed here would only delay them).
SMALL_SWEEP_POINTS = 100_000
#: Independent blocks of this many states or more are measured before a sweep (a point
#: costs about states^6: 12 coupled states 40 ms, 16 about 0.2 s, 21 about 1 s).
SLOW_BLOCK_STATES = 12


@dataclass(frozen=True)
class SweepEstimate:
    """How long the slices left to compute would take at the measured speed."""

    points: int  # points still to compute (not in the cache)
    seconds_per_point: float  # measured on this machine, this scenario
    workers: int

    @property
    def seconds(self) -> float:
        return self.points * self.seconds_per_point / max(1, self.workers)

    @property
    def large(self) -> bool:
        """Too big to start without asking: more than LARGE_SWEEP_POINTS points, or
        hours of work."""
        return self.points > LARGE_SWEEP_POINTS or self.seconds > LONG_SWEEP_SECONDS

    @property
    def slow_points(self) -> bool:
        return self.seconds_per_point >= SLOW_POINT_SECONDS

    def describe(self) -> str:
        per = self.seconds_per_point
        speed = f"{per:.2g} s" if per >= 0.1 else f"{per * 1e6:.3g} us"
        return (f"{self.points:.3g} points to compute: about {duration(self.seconds)} at the "
                f"measured {speed} per point on {self.workers} "
                f"worker{'s' if self.workers != 1 else ''}")


def duration(seconds: float) -> str:
    """'42 s', '17 min', '3.2 h', '4.1 days'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def points_to_compute(scenario: Scenario, cache: SliceCache | None, force: bool) -> int:
    """Points of the slices that are not in the cache (an entry's presence, not read)."""
    n_slice = len(scenario.p) * len(scenario.q)
    if cache is None or force:
        return n_slice * len(scenario.wait) * len(scenario.alpha)
    missing = sum(not cache.has(sweep_slice_key(scenario, scenario.wait[i], scenario.alpha[k]))
                  for i, k in _tasks(scenario))
    return n_slice * missing


def needs_estimate(scenario: Scenario, points: int) -> bool:
    """Whether the sweep is big enough, or its blocks large enough (SLOW_BLOCK_STATES),
    to measure its speed first (a few milliseconds for the paper's blocks)."""
    from ..bound.decouple import decouple

    largest = max((len(b.states) for b in decouple(scenario.system())), default=0)
    return points > LARGE_SWEEP_POINTS // 100 or largest >= SLOW_BLOCK_STATES


def estimate_sweep(scenario: Scenario, points: int, workers: int,
                   calibration: int = 16,
                   notice: Callable[[str], None] | None = None) -> SweepEstimate:
    """Measure the seconds per point of this scenario on this machine: one cold point,
    and, when that is quick, a ``calibration`` x ``calibration`` window in the middle of the
    p-q grid (neighbouring points: warm starts, as in a real slice) at the first (D, alpha).
    ``notice(line)`` is told first if the kernel must be compiled (the sweep itself then
    finds it compiled)."""
    import time

    from ..bound.solve import j_est_points

    system = ready(scenario.system(), notice)  # compiles/loads the kernel first
    wait, alpha = int(scenario.wait[0]), float(scenario.alpha[0])
    p, q = np.asarray(scenario.p, float), np.asarray(scenario.q, float)
    start = time.perf_counter()
    j_est_points(system, wait, alpha, np.array([max(p[len(p) // 2], 0.5)]),
                 np.array([max(q[len(q) // 2], 0.5)]), scenario.tol, scenario.max_iter)
    per_point = time.perf_counter() - start
    if per_point < 0.05:  # neighbouring points at the grid's own spacing (warm starts)
        def window(axis: np.ndarray) -> np.ndarray:
            lo = max(0, len(axis) // 2 - calibration // 2)
            return axis[lo:lo + calibration]

        sub_p, sub_q = window(p), window(q)
        start = time.perf_counter()
        compute_slice(system, wait, alpha, sub_p, sub_q, scenario.tol, scenario.max_iter)
        per_point = (time.perf_counter() - start) / (len(sub_p) * len(sub_q))
    return SweepEstimate(int(points), per_point, int(workers))


def compute_slice(system: System, wait: int, alpha: float, p: np.ndarray,
                  q: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
    """J over the p x q grid for one (D, alpha): the worker's job, (n_p, n_q)."""
    return j_est_slice(system, wait, alpha, p, q, tol, max_iter)


def slice_task(system: System, *args) -> np.ndarray:
    """:func:`compute_slice` as the sweep's task, looked up where it runs (a worker
    process, or a Dask worker on another machine, unpickles this module's function)."""
    return compute_slice(system, *args)


def _tasks(scenario: Scenario) -> list[tuple[int, int]]:
    """(D index, alpha index) pairs, one per slice."""
    return [(i, k) for i in range(len(scenario.wait)) for k in range(len(scenario.alpha))]


def check_sweep(scenario: Scenario) -> None:
    """Refuse, before any computing, a scenario the p-q sweep has no meaning for: it needs
    exactly two selectable sensors (UserError)."""
    system = scenario.system()
    n = system.n_selectable
    if n != 2:
        names = ", ".join(system.sensors[i].name for i in system.selectable)
        raise UserError(f"{scenario.name}: sensors: the p-q sweep needs exactly two selectable "
                        f"sensors (p = P(S1 -> S2), q = P(S2 -> S1)); this scenario has {n} "
                        f"({names}): use `securetrack optimize`, which optimizes the whole "
                        "switching matrix")


def run_sweep(scenario: Scenario, cache: SliceCache | None = None, n_jobs: int = -1,
              force: bool = False, progress: "Progress | Callable[[int, int], None] | None" = None,
              backend: str | None = None, log: Callable[[str], None] | None = None,
              notice: Callable[[str], None] | None = None) -> SweepData:
    """J over the whole grid for every (D, alpha) and the optimum of each slice (eq. 24),
    as the :class:`~securetrack_cli.store.sweep.SweepData` ``/sweep`` holds.

    One task per slice (:func:`~securetrack_cli.workflows.tasks.run_tasks`): read from
    ``cache`` (unless ``force``) or computed once across concurrent runs, each finished
    slice cached at once (an interrupted sweep resumes). ``progress`` (a
    :class:`~securetrack_cli.workflows.tasks.Progress` or ``callback(done, total)``)
    counts slices; ``log`` gets the one "waiting for another run" line; ``notice(line)``
    is told before the solver is compiled (the first run after an install).
    """
    check_sweep(scenario)
    wait = np.asarray(scenario.wait, dtype=np.int64)
    alpha = np.asarray(scenario.alpha, dtype=float)
    p = np.asarray(scenario.p, dtype=float)
    q = np.asarray(scenario.q, dtype=float)
    pairs = _tasks(scenario)
    keys = sweep_slice_keys(scenario, [(wait[i], alpha[k]) for i, k in pairs])
    tasks = [Task((i, k), key, (int(wait[i]), float(alpha[k]), p, q, scenario.tol,
                                scenario.max_iter))
             for (i, k), key in zip(pairs, keys)]
    j = np.full((len(wait), len(alpha), len(p), len(q)), np.nan)
    run_tasks(slice_task, tasks, cache=cache, n_jobs=n_jobs, backend=backend,
              setup=lambda: ready(scenario.system(), notice),
              valid=_slice_shape(len(p), len(q)), force=force, progress=as_progress(progress),
              log=log, what="slices", whose="this sweep", keep=j.__setitem__,
              start_here=j.size <= SMALL_SWEEP_POINTS)  # ready() loads the kernel here
    p_star = np.full((len(wait), len(alpha)), np.nan)
    q_star = np.full_like(p_star, np.nan)
    j_star = np.full_like(p_star, np.inf)
    for i in range(len(wait)):
        for k in range(len(alpha)):
            p_star[i, k], q_star[i, k], j_star[i, k] = grid_optimum(j[i, k], p, q)
    return SweepData(info=result_info(scenario, "sweep"), alpha=alpha, wait=wait, p=p, q=q,
                     J=j, p_star=p_star, q_star=q_star, J_star=j_star,
                     tol=float(scenario.tol), max_iter=int(scenario.max_iter))


def _slice_shape(n_p: int, n_q: int) -> Callable[[np.ndarray], bool]:
    """Whether a cache entry is a slice of J over this p-q grid."""
    return lambda value: value.shape == (n_p, n_q)


def grid_optimum_at(scenario: Scenario, wait: int, alpha: float,
                  cache: SliceCache | None = None) -> tuple[float, float, float]:
    """(p*, q*, J*) for one (D, alpha) on the scenario's p-q grid: the sweep's slice task,
    through the cache (a sweep computing it right now is waited for, then read)."""
    p, q = np.asarray(scenario.p, dtype=float), np.asarray(scenario.q, dtype=float)
    task = Task(0, sweep_slice_key(scenario, wait, alpha),
                (int(wait), float(alpha), p, q, scenario.tol, scenario.max_iter))
    value = run_tasks(slice_task, [task], cache=cache,
                      setup=lambda: ready(scenario.system()),
                      valid=_slice_shape(len(p), len(q)))[0]
    return grid_optimum(value, p, q)


def grid_optimum_from_sweep(data: SweepData, scenario: Scenario, wait: int,
                       alpha: float) -> tuple[float, float, float]:
    """(p*, q*, J*) for (D, alpha) read from a sweep file made with the same physics."""
    path = data.info.path
    require_physics(data.info, scenario.physics_sha256(), "rerun the sweep")
    di = np.flatnonzero(data.wait == int(wait))
    ai = np.flatnonzero(np.abs(data.alpha - float(alpha)) <= 1e-9)
    if not di.size or not ai.size:
        raise UserError(f"{path}: holds no slice for alpha = {alpha:g}, D = {wait} "
                        f"(it has D {list(map(int, data.wait))} and {len(data.alpha)} alphas in "
                        f"[{data.alpha.min():g}, {data.alpha.max():g}])")
    i, k = int(di[0]), int(ai[0])
    return float(data.p_star[i, k]), float(data.q_star[i, k]), float(data.J_star[i, k])
