"""The p-q sweep: split into (D, alpha) slices, served from cache or computed in parallel.

The unit of work and of caching is one slice: J over the whole p x q grid for one
(physics, D, alpha, p-grid, q-grid, solver). Its key is a sha256 of exactly those inputs
(and the solver's algorithm version), so overlapping configs share slices. Slices run on
joblib workers and come back as they finish; only this (parent) process writes the cache,
one entry per finished slice, so an interrupted sweep loses only the slices in flight.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from .bound import EstimationProblem, j_est_grid, optimum
from .config import Scenario
from .store import SliceCache, SweepData

#: Bumped whenever the solver could give different numbers for the same inputs.
SOLVER_VERSION = "2"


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


def slice_key(scenario: Scenario, wait: int, alpha: float) -> str:
    """sha256 of what determines one slice's numbers (not the name, the other D/alphas...)."""
    return _slice_keys(scenario, [(wait, alpha)])[0]


def _slice_keys(scenario: Scenario, slices: list[tuple[int, float]]) -> list[str]:
    """slice_key for many (D, alpha) of one scenario: the shared part (physics hash, grids)
    is computed once (303 times over was 0.1 s of a cached Fig. 2 re-run)."""
    base = {
        "physics": scenario.physics_sha256(),
        "p": [repr(float(v)) for v in scenario.p],
        "q": [repr(float(v)) for v in scenario.q],
        "tol": repr(float(scenario.tol)),
        "max_iter": int(scenario.max_iter),
        "solver": SOLVER_VERSION,
    }
    keys = []
    for wait, alpha in slices:
        payload = dict(base, wait=int(wait), alpha=repr(float(alpha)))
        keys.append(hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest())
    return keys


def compute_slice(problem: EstimationProblem, wait: int, alpha: float, p: np.ndarray,
                  q: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
    """J over the p x q grid for one (D, alpha): the worker's job, (n_p, n_q)."""
    return j_est_grid(problem, wait, alpha, p, q, tol, max_iter)


def _tasks(scenario: Scenario) -> list[tuple[int, int]]:
    """(D index, alpha index) pairs, one per slice."""
    return [(i, k) for i in range(len(scenario.wait)) for k in range(len(scenario.alpha))]


def run_sweep(scenario: Scenario, cache: SliceCache | None = None, n_jobs: int = -1,
              force: bool = False, progress: Callable[[int, int], None] | None = None,
              backend: str | None = None,
              notice: Callable[[str], None] | None = None) -> SweepResult:
    """Evaluate J over the whole grid for every (D, alpha) and the optimum of each slice.

    ``cache``: read finished slices from it (unless ``force``) and write every computed one
    to it as soon as it arrives. ``progress(done, total)`` is called in this process;
    ``notice(message)`` once before the solver is compiled, if it must be (first run).
    """
    wait = np.asarray(scenario.wait, dtype=np.int64)
    alpha = np.asarray(scenario.alpha, dtype=float)
    p = np.asarray(scenario.p, dtype=float)
    q = np.asarray(scenario.q, dtype=float)
    j = np.full((len(wait), len(alpha), len(p), len(q)), np.nan)
    todo: list[tuple[int, int, str]] = []
    tasks = _tasks(scenario)
    keys = _slice_keys(scenario, [(wait[i], alpha[k]) for i, k in tasks])
    for (i, k), key in zip(tasks, keys):
        hit = None if (cache is None or force) else cache.get(key)
        if hit is not None and hit.shape == (len(p), len(q)):
            j[i, k] = hit
        else:
            todo.append((i, k, key))
    total = len(wait) * len(alpha)
    done = total - len(todo)
    if progress:
        progress(done, total)
    if todo:
        from . import kernel

        kernel.ensure_compiled(notice)  # compile/load here once: workers load the cache
        problem = scenario.problem()
        _ = problem.blocks  # decouple once here, not in every worker task
        for (i, k, key), value in _run_parallel(problem, scenario, todo, n_jobs, backend):
            j[i, k] = value
            if cache is not None:
                _put_uninterrupted(cache, key, value)
            done += 1
            if progress:
                progress(done, total)
    p_star = np.full((len(wait), len(alpha)), np.nan)
    q_star = np.full_like(p_star, np.nan)
    j_star = np.full_like(p_star, np.inf)
    for i in range(len(wait)):
        for k in range(len(alpha)):
            p_star[i, k], q_star[i, k], j_star[i, k] = optimum(j[i, k], p, q)
    return SweepResult(wait, alpha, p, q, j, p_star, q_star, j_star,
                       n_cached=total - len(todo), n_computed=len(todo))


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


def _run_parallel(problem: EstimationProblem, scenario: Scenario,
                  todo: list[tuple[int, int, str]], n_jobs: int,
                  backend: str | None) -> Iterable[tuple[tuple[int, int, str], np.ndarray]]:
    """Yield (task, J slice) as slices finish, in any order."""
    p = np.asarray(scenario.p, dtype=float)
    q = np.asarray(scenario.q, dtype=float)
    calls = ((problem, task, int(scenario.wait[task[0]]), float(scenario.alpha[task[1]]), p, q,
              scenario.tol, scenario.max_iter) for task in todo)
    from .parallel import run_in_process

    if run_in_process(n_jobs, len(todo)):
        for args in calls:
            yield _slice_task(*args)
        return
    from joblib import Parallel, delayed  # not on the all-from-cache path (0.2 s import)

    parallel = Parallel(n_jobs=n_jobs, backend=backend, return_as="generator_unordered",
                        batch_size=1, pre_dispatch="2*n_jobs")
    parent = os.getpid()
    yield from parallel(delayed(_slice_task)(*args, parent_pid=parent) for args in calls)


def _slice_task(problem, task, wait, alpha, p, q, tol, max_iter, parent_pid=None):
    if parent_pid is not None:
        from .parallel import quiet_worker

        quiet_worker(parent_pid)
    return task, compute_slice(problem, wait, alpha, p, q, tol, max_iter)


def slice_optimum(scenario: Scenario, wait: int, alpha: float,
                  cache: SliceCache | None = None) -> tuple[float, float, float]:
    """(p*, q*, J*) for one (D, alpha) on the scenario's p-q grid, through the cache."""
    key = slice_key(scenario, wait, alpha)
    value = cache.get(key) if cache is not None else None
    if value is None or value.shape != (len(scenario.p), len(scenario.q)):
        value = compute_slice(scenario.problem(), int(wait), float(alpha),
                              np.asarray(scenario.p), np.asarray(scenario.q),
                              scenario.tol, scenario.max_iter)
        if cache is not None:
            cache.put(key, value)
    return optimum(value, np.asarray(scenario.p), np.asarray(scenario.q))


def optimum_from_sweep(data: SweepData, scenario: Scenario, wait: int,
                       alpha: float) -> tuple[float, float, float]:
    """(p*, q*, J*) for (D, alpha) read from a sweep file made with the same physics."""
    from .errors import UserError

    path = data.info.path
    if data.info.physics_sha256 and data.info.physics_sha256 != scenario.physics_sha256():
        raise UserError(f"{path}: made with another model or noise than the config "
                        "(physics hashes differ); rerun the sweep or pass the matching config")
    di = np.flatnonzero(data.wait == int(wait))
    ai = np.flatnonzero(np.abs(data.alpha - float(alpha)) <= 1e-9)
    if not di.size or not ai.size:
        raise UserError(f"{path}: holds no slice for alpha = {alpha:g}, D = {wait} "
                        f"(it has D {list(map(int, data.wait))} and {len(data.alpha)} alphas in "
                        f"[{data.alpha.min():g}, {data.alpha.max():g}])")
    i, k = int(di[0]), int(ai[0])
    return float(data.p_star[i, k]), float(data.q_star[i, k]), float(data.J_star[i, k])
