"""The p-q sweep: split into (D, alpha) slices, served from cache or computed in parallel.

The unit of work and of caching is one slice: J over the whole p x q grid for one
(physics, D, alpha, p-grid, q-grid, solver). Its key is a sha256 of exactly those inputs
(and the solver's algorithm version), so overlapping configs share slices. Slices run on
joblib workers and come back as they finish; only this (parent) process writes the cache,
one entry per finished slice, so an interrupted sweep loses only the slices in flight.
"""
from __future__ import annotations

import itertools
import threading
import warnings
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np

from ..bound.solve import j_est_slice, optimum, prepare
from ..scenario.scenario import Scenario
from ..model.system import System
from .parallel import WorkerDied, death_detail, is_worker_death
from ..store.cache import SliceCache
from ..store.common import require_physics
from ..store.sweep import SweepData
from .keys import sweep_slice_key, sweep_slice_keys

#: A sweep stops (one line, exit 3) at this many worker deaths, or at two in a row with no
#: slice finished between them; before that, the lost slices are resubmitted.
MAX_WORKER_DEATHS = 3


@dataclass(frozen=True)
class SweepResult:
    """J (n_D, n_alpha, n_p, n_q) and its optima (n_D, n_alpha), plus where slices came from."""

    wait: np.ndarray
    alpha: np.ndarray
    p: np.ndarray
    q: np.ndarray
    J: np.ndarray
    p_star: np.ndarray
    q_star: np.ndarray
    J_star: np.ndarray
    n_cached: int
    n_computed: int
    #: worker processes that died during the sweep (their slices were resubmitted)
    worker_deaths: int = 0


#: A sweep with more points than this left to compute is not started silently (--yes).
LARGE_SWEEP_POINTS = 10**8
#: A point slower than this is said up front; a sweep estimated longer than
#: LONG_SWEEP_SECONDS is not started silently either.
SLOW_POINT_SECONDS = 1.0
LONG_SWEEP_SECONDS = 4 * 3600.0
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
                   calibration: int = 16) -> SweepEstimate:
    """Measure the seconds per point of this scenario on this machine: one cold point,
    and, when that is quick, a ``calibration`` x ``calibration`` window in the middle of the
    p-q grid (neighbouring points: warm starts, as in a real slice) at the first (D, alpha)."""
    import time

    from ..bound.solve import j_est_points

    system = prepare(scenario.system())  # compiles/loads the kernel first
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


def _tasks(scenario: Scenario) -> list[tuple[int, int]]:
    """(D index, alpha index) pairs, one per slice."""
    return [(i, k) for i in range(len(scenario.wait)) for k in range(len(scenario.alpha))]


def check_sweep(scenario: Scenario) -> None:
    """Refuse, before any computing, a scenario the p-q sweep has no meaning for: it needs
    exactly two selectable sensors (UserError)."""
    system = scenario.system()
    n = system.n_selectable
    if n != 2:
        from ..errors import UserError

        names = ", ".join(system.sensors[i].name for i in system.selectable)
        raise UserError(f"{scenario.name}: sensors: the p-q sweep needs exactly two selectable "
                        f"sensors (p = P(S1 -> S2), q = P(S2 -> S1)); this scenario has {n} "
                        f"({names}): use `securetrack optimize`, which optimises the whole "
                        "switching matrix")


def sweep_data(scenario: Scenario, result: "SweepResult") -> SweepData:
    """The :class:`~securetrack_cli.store.sweep.SweepData` of a result (what ``/sweep``
    holds), with the provenance of a file not yet written."""
    from ..store.common import result_info

    return SweepData(info=result_info(scenario, "sweep"), alpha=result.alpha, wait=result.wait,
                     p=result.p, q=result.q, J=result.J, p_star=result.p_star,
                     q_star=result.q_star, J_star=result.J_star, tol=float(scenario.tol),
                     max_iter=int(scenario.max_iter))


def run_sweep(scenario: Scenario, cache: SliceCache | None = None, n_jobs: int = -1,
              force: bool = False, progress: Callable[[int, int], None] | None = None,
              backend: str | None = None, log: Callable[[str], None] | None = None,
              notice: Callable[[str], None] | None = None) -> SweepResult:
    """Evaluate J over the whole grid for every (D, alpha) and the optimum of each slice.

    ``cache``: read finished slices from it (unless ``force``) and write every computed one
    to it as soon as it arrives. A slice is computed only under its cache lock
    (:meth:`SliceCache.try_lock`): a slice another process is computing is waited for and
    then read from the cache, so concurrent sweeps of one config share the work instead of
    doing it twice. ``progress(done, total)`` is called in this process; ``log`` gets the
    one "waiting for another run" line; ``notice(message)`` is called once before the
    solver is compiled, if it must be (the first run after an install).
    """
    check_sweep(scenario)
    wait = np.asarray(scenario.wait, dtype=np.int64)
    alpha = np.asarray(scenario.alpha, dtype=float)
    p = np.asarray(scenario.p, dtype=float)
    q = np.asarray(scenario.q, dtype=float)
    shape = (len(p), len(q))
    j = np.full((len(wait), len(alpha), len(p), len(q)), np.nan)
    todo: list[tuple[int, int, str]] = []
    tasks = _tasks(scenario)
    keys = sweep_slice_keys(scenario, [(wait[i], alpha[k]) for i, k in tasks])
    for (i, k), key in zip(tasks, keys):
        hit = None if (cache is None or force) else _cached(cache, key, shape)
        if hit is not None:
            j[i, k] = hit
        else:
            todo.append((i, k, key))
    total = len(wait) * len(alpha)
    done = total - len(todo)
    deaths = computed = 0
    if progress:
        progress(done, total)
    if todo:
        system = prepare(scenario.system(), notice)
        remaining, stalled, waited = todo, 0, False
        while remaining:  # more rounds only for slices of other runs or a dead worker
            finished: set[str] = set()
            claim = _Claim(cache, remaining, shape, force)
            results = _run_parallel(system, scenario, claim, len(remaining), n_jobs, backend)
            try:
                for item in itertools.chain(results, [None]):  # None: the last hits
                    for (ti, tk, tkey), hit in claim.drain_hits():  # another run's slices
                        j[ti, tk] = hit
                        finished.add(tkey)
                        done += 1
                    if item is not None:
                        (i, k, key), value = item
                        j[i, k] = value
                        if cache is not None:
                            _put_uninterrupted(cache, key, value)
                        claim.release(key)
                        finished.add(key)
                        done += 1
                        computed += 1
                    if progress:
                        progress(done, total)
                remaining = claim.busy
            except Exception as exc:
                if not is_worker_death(exc):
                    raise
                # a worker was killed (OOM killer) or crashed: resubmit what was lost,
                # unless it keeps happening (a slice that crashes its worker every time)
                deaths += 1
                stalled = 0 if finished else stalled + 1
                remaining = [t for t in remaining if t[2] not in finished]
                if deaths >= MAX_WORKER_DEATHS or stalled >= 2:
                    kept = ("finished and kept in the cache: rerun to resume"
                            if cache is not None else "finished, not kept (--no-cache)")
                    raise WorkerDied(f"a worker process died {deaths} times "
                                     f"({death_detail(exc)}: killed, e.g. by the "
                                     f"out-of-memory killer, or crashed); {done} of "
                                     f"{total} slices are {kept}") from None
                continue
            finally:
                _close_quietly(results)
                claim.release_all()
            if remaining:  # all left are being computed by another run: wait for one
                if log is not None and not waited:
                    log(f"waiting for another securetrack run that is computing "
                        f"{len(remaining)} slices of this sweep (they will be read from "
                        "the cache)")
                waited = True
                cache.wait_unlocked(remaining[0][2])
    p_star = np.full((len(wait), len(alpha)), np.nan)
    q_star = np.full_like(p_star, np.nan)
    j_star = np.full_like(p_star, np.inf)
    for i in range(len(wait)):
        for k in range(len(alpha)):
            p_star[i, k], q_star[i, k], j_star[i, k] = optimum(j[i, k], p, q)
    return SweepResult(wait, alpha, p, q, j, p_star, q_star, j_star,
                       n_cached=total - computed, n_computed=computed,
                       worker_deaths=deaths)


def _cached(cache: SliceCache, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    hit = cache.get(key)
    return hit if hit is not None and hit.shape == shape else None


class _Claim:
    """The tasks of one round, handed out lazily (as joblib pulls them, possibly from its
    dispatch thread): each under its cache lock, taken without waiting. A slice whose lock
    another process holds goes to ``busy``; one that the cache holds by the time its lock
    is ours (another run finished it) goes to the hits, not to a worker."""

    def __init__(self, cache: SliceCache | None, tasks, shape, force: bool):
        self.cache, self.tasks, self.shape, self.force = cache, tasks, shape, force
        self.busy: list[tuple[int, int, str]] = []
        self._hits: list = []
        self._locks: dict = {}
        self._mutex = threading.Lock()

    def __iter__(self):
        for task in self.tasks:
            if self.cache is None:
                yield task
                continue
            key = task[2]
            lock = self.cache.try_lock(key)
            if lock is None:
                self.busy.append(task)
                continue
            hit = None if self.force else _cached(self.cache, key, self.shape)
            if hit is not None:
                lock.release()
                with self._mutex:
                    self._hits.append((task, hit))
                continue
            with self._mutex:
                self._locks[key] = lock
            yield task

    def drain_hits(self) -> list:
        with self._mutex:
            hits, self._hits = self._hits, []
        return hits

    def release(self, key: str) -> None:
        with self._mutex:
            lock = self._locks.pop(key, None)
        if lock is not None:
            lock.release()

    def release_all(self) -> None:
        with self._mutex:
            locks, self._locks = list(self._locks.values()), {}
        for lock in locks:
            lock.release()


def _put_uninterrupted(cache: SliceCache, key: str, value: np.ndarray) -> None:
    """cache.put with SIGINT held back until the entry is complete: a Ctrl-C in the middle
    of the write would leave its temporary file behind. The KeyboardInterrupt arrives as
    soon as the entry is in place (slices now finish every ~0.1 s, so the parent spends
    a good part of its time writing entries)."""
    import signal
    import threading

    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        cache.put(key, value)
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        cache.put(key, value)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _run_parallel(system: System, scenario: Scenario,
                  todo: Iterable[tuple[int, int, str]], n_tasks: int, n_jobs: int,
                  backend: str | None) -> Iterator[tuple[tuple[int, int, str], np.ndarray]]:
    """Yield (task, J slice) as slices finish, in any order (``todo`` is read lazily)."""
    p = np.asarray(scenario.p, dtype=float)
    q = np.asarray(scenario.q, dtype=float)
    calls = ((system, task, int(scenario.wait[task[0]]), float(scenario.alpha[task[1]]), p, q,
              scenario.tol, scenario.max_iter) for task in todo)
    from .parallel import as_finished

    yield from as_finished(_slice_task, calls, n_jobs, n_tasks, backend)


def _close_quietly(results) -> None:
    """Stop the parallel run (on error or Ctrl-C) without joblib's "N tasks ... have been
    cancelled" UserWarning: the error itself is the one line the user sees."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results.close()


def _slice_task(system, task, wait, alpha, p, q, tol, max_iter):
    return task, compute_slice(system, wait, alpha, p, q, tol, max_iter)


def slice_optimum(scenario: Scenario, wait: int, alpha: float,
                  cache: SliceCache | None = None) -> tuple[float, float, float]:
    """(p*, q*, J*) for one (D, alpha) on the scenario's p-q grid, through the cache."""
    key = sweep_slice_key(scenario, wait, alpha)
    shape = (len(scenario.p), len(scenario.q))
    value = _cached(cache, key, shape) if cache is not None else None
    if value is None:
        lock = None
        if cache is not None:  # a sweep may be computing it right now: wait, then read it
            cache.wait_unlocked(key)
            lock = cache.try_lock(key)
            value = _cached(cache, key, shape)
        try:
            if value is None:
                value = compute_slice(prepare(scenario.system()), int(wait),
                                      float(alpha), np.asarray(scenario.p),
                                      np.asarray(scenario.q), scenario.tol, scenario.max_iter)
                if cache is not None:
                    cache.put(key, value)
        finally:
            if lock is not None:
                lock.release()
    return optimum(value, np.asarray(scenario.p), np.asarray(scenario.q))


def optimum_from_sweep(data: SweepData, scenario: Scenario, wait: int,
                       alpha: float) -> tuple[float, float, float]:
    """(p*, q*, J*) for (D, alpha) read from a sweep file made with the same physics."""
    from ..errors import UserError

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
