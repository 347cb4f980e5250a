"""``securetrack optimize``: the optimum at every (D, alpha) of a scenario and the regime
boundaries per D, computed like the sweep: one task per (D, alpha) slice on joblib
workers, every finished slice cached at once by this (parent) process (interruptible,
resumable), then one task per class change found on the alpha axis (bisection).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from ..policy.box import box_dim, coordinate_names
from ..policy.regimes import (ALPHA_XTOL, USAGE_ATOL, Boundary, bisect_boundary, class_changes,
                              classify, sensor_usage)
from ..policy.descent import DESCENT_POINTS
from ..policy.evaluator import PolicyEvaluator
from ..policy.search import (COARSE_POINTS, H_MIN, OPTIMIZER_VERSION, REFINE_TOL, START_SEED,
                             SliceOptimum, random_starts)
from .keys import digest, optimize_boundary_key, optimize_slice_key

#: Bumped whenever the exact boundaries or the stored derivatives could change.
EXACT_VERSION = "1"
GRADIENT_VERSION = "1"
#: Slices per derivative task (a task per slice would cost more in overhead than work).
GRADIENT_CHUNK = 16
#: Most slice optima per worker call (one takes 5-15 ms on Fig. 2 with the descent).
SLICE_CHUNK = 16


def n_sensors(scenario) -> int:
    """Number of selectable sensors of a scenario (always-on sensors are not chosen)."""
    return scenario.system().n_selectable


def sensor_waits(scenario, wait: int) -> np.ndarray:
    """Wait (samples without a measurement after each selection) of every selectable
    sensor, (N,): S2's is the ``wait`` axis, the others' their fixed wait."""
    return np.array(scenario.system().waits(int(wait)), dtype=np.int64)


def evaluator_for(scenario, tol: float | None = None, search: str = "auto",
                  notice: Callable[[str], None] | None = None) -> PolicyEvaluator:
    """The :class:`PolicyEvaluator` of a scenario (refinement tolerance by default) searching
    by ``search`` (:func:`resolve_search`); the kernels its system needs (the derivatives'
    too, for two sensors) are compiled here, once, before any worker starts, if numba's
    cache does not hold them (``notice(line)`` first); a cached one is loaded where it is
    first called."""
    from ..bound.solve import prepare

    system = prepare(scenario.system(), notice, derivatives=n_sensors(scenario) == 2,
                     load=False)
    tol = min(float(scenario.tol), REFINE_TOL) if tol is None else float(tol)
    return PolicyEvaluator(system, system.n_selectable, tol, int(scenario.max_iter),
                           resolve_search(scenario, search))


#: How ``optimize`` refines each optimum (``--search``) and locates the regime boundaries
#: (``--boundaries``); the default first.
SEARCH_METHODS = ("auto", "gradient", "pattern")
BOUNDARY_METHODS = ("exact", "bisection")


def compiled_derivatives(scenario) -> bool:
    """Whether the bound's exact derivatives are compiled for this scenario: two selectable
    sensors and the paper's structure (:func:`securetrack_cli.bound.solve.uses_paper_kernel`)."""
    from ..bound.solve import uses_paper_kernel

    system = scenario.system()
    return system.n_selectable == 2 and uses_paper_kernel(system)


def resolve_search(scenario, search: str) -> str:
    """'gradient' (descent on the exact gradient, two sensors) or 'pattern' (the pattern
    search, any number); 'auto' is 'gradient' where the derivatives are compiled."""
    from ..errors import UserError

    if search not in SEARCH_METHODS:
        raise UserError(f"--search {search}: must be one of {', '.join(SEARCH_METHODS)}")
    if search == "auto":
        return "gradient" if compiled_derivatives(scenario) else "pattern"
    n = scenario.system().n_selectable
    if search == "gradient" and n != 2:
        raise UserError(f"--search gradient: the descent is over (p, q) of two selectable "
                        f"sensors; this scenario has {n}; use --search pattern")
    return search


def resolve_boundaries(method: str) -> str:
    """'exact' (roots of the derivative conditions, :mod:`securetrack_cli.policy.exact`; for
    N >= 3 it bisects) or 'bisection'."""
    from ..errors import UserError

    if method not in BOUNDARY_METHODS:
        raise UserError(f"--boundaries {method}: must be one of {', '.join(BOUNDARY_METHODS)}")
    return method


@dataclass(frozen=True)
class OptimizeResult:
    """Everything ``/optimize`` holds; arrays indexed (D, alpha, ...)."""

    wait: np.ndarray
    alpha: np.ndarray
    n_sensors: int
    policy: np.ndarray        # (n_D, n_alpha, N, N)
    x: np.ndarray             # (n_D, n_alpha, d)
    J_star: np.ndarray        # (n_D, n_alpha)
    usage: np.ndarray         # (n_D, n_alpha, N)
    regime: np.ndarray        # (n_D, n_alpha) int
    active: np.ndarray        # (n_D, n_alpha, d) int8
    multiplier: np.ndarray    # (n_D, n_alpha, d)
    J_grid: np.ndarray        # (n_D, n_alpha)
    x_grid: np.ndarray        # (n_D, n_alpha, d)
    boundaries: list[Boundary]
    samples: list             # [(wait, alpha, J*, class, x*)]: the bisection's optima
    start_grid: str
    n_cached: int
    n_computed: int
    gradient: np.ndarray | None  # (n_D, n_alpha, d + 1): dJ/dx at x*, then dJ/dalpha
    boundary_method: str = "bisection"
    search: str = "pattern"


def _optimum_task(ev: PolicyEvaluator, task, wait, alpha, j_grid, p, q):
    opt = ev.optimum(wait, alpha, j_grid, p, q)
    return task, opt.pack()


def _boundary_task(ev, task, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi):
    samples: list = []
    rows = bisect_boundary(ev, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi,
                           samples)
    return task, pack_boundaries(rows, samples, ev.n_sensors)


def _exact_task(ev, task, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi):
    from ..policy.exact import exact_boundaries

    samples: list = []
    rows = exact_boundaries(ev, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi,
                            samples)
    return task, pack_boundaries(rows, samples, ev.n_sensors, exact=True)


def _gradient_task(ev, task, wait, alphas, xs):
    """The derivatives at the optima of some slices of one D (GRADIENT_CHUNK per task)."""
    return task, np.array([slice_gradient(ev, wait, a, x) for a, x in zip(alphas, xs)])


def slice_gradient(ev: PolicyEvaluator, wait: int, alpha: float, x: np.ndarray) -> np.ndarray:
    """The exact derivatives of J at the optimum x (box coordinates) of one (D, alpha):
    (dJ/dx_1, ..., dJ/dx_d, dJ/dalpha), one-sided into the box on its bounds (for N = 2
    (dJ/dp, dJ/dq, dJ/dalpha)); NaN where J* is not finite."""
    from ..bound.gradient import gradient_points, gradient_policy
    from ..policy.box import policy_from_box, policy_jacobian

    n, d = ev.n_sensors, box_dim(ev.n_sensors)
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        return np.full(d + 1, np.nan)
    if n == 2:
        g = gradient_points(ev.system, x[0], x[1], alpha=alpha, wait=wait,
                            max_iter=ev.max_iter)
        return np.array([g.dp, g.dq, g.dalpha])
    g = gradient_policy(ev.system, policy_from_box(x, n), alpha=alpha, wait=wait,
                        max_iter=ev.max_iter)
    dx = np.einsum("kij,ij->k", policy_jacobian(x, n), g.dP)
    return np.concatenate([dx, [g.dalpha]])


#: Boundary methods as stored in the cache entries of ``--boundaries exact``.
METHODS = ("bisection", "derivative", "crossing")


def pack_boundaries(rows: list[Boundary], samples: list, n: int,
                    exact: bool = False) -> np.ndarray:
    """One 2-D float array (the cache entry of a bisection task): boundary rows
    [0, *Boundary.pack()] and sample rows [1, alpha, J, class, *x, NaN padding]; with
    ``exact``, two more columns: each boundary's root and method (index in METHODS)."""
    d = box_dim(n)
    width = 1 + 7 + 2 * d + (2 if exact else 0)
    out = np.full((len(rows) + len(samples), width), np.nan)
    for r, b in enumerate(rows):
        out[r, 0] = 0.0
        out[r, 1:8 + 2 * d] = b.pack()
        if exact:
            out[r, 8 + 2 * d:] = (b.root, METHODS.index(b.method))
    for r, (a, j, c, x) in enumerate(samples, start=len(rows)):
        out[r, 0] = 1.0
        out[r, 1:4] = (a, j, c)
        out[r, 4:4 + d] = x
    return out


def unpack_boundaries(v: np.ndarray, n: int, wait: int) -> tuple[list[Boundary], list]:
    """Inverse of :func:`pack_boundaries`: (boundaries, [(wait, alpha, J, class, x)])."""
    from dataclasses import replace

    d = box_dim(n)
    v = np.asarray(v, float)
    rows = [Boundary.unpack(r[1:8 + 2 * d], d) for r in v if r[0] == 0.0]
    if v.ndim == 2 and v.shape[1] == 10 + 2 * d:  # exact: root and method
        extra = [r[8 + 2 * d:] for r in v if r[0] == 0.0]
        rows = [replace(b, root=float(e[0]), method=METHODS[int(e[1])])
                for b, e in zip(rows, extra)]
    samples = [(int(wait), float(r[1]), float(r[2]), int(r[3]), r[4:4 + d]) for r in v
               if r[0] == 1.0]
    return rows, samples


def _run(func, calls: list[tuple], n_jobs: int, backend: str | None) -> Iterable:
    """Yield func(*args) results as they finish (in this process for one job or task)."""
    from .parallel import as_finished

    return as_finished(func, calls, n_jobs, len(calls), backend)


def _boundary_entry(v: np.ndarray, width: int) -> bool:
    """Whether a cache entry is a boundary task's (:func:`pack_boundaries`, rows of
    ``width`` numbers, one row at least)."""
    return v.ndim == 2 and v.shape[1] == width and bool(np.any(v[:, 0] == 0.0))


def _chunked(func, calls: list) -> list:
    """func(*call) for every call of one chunk, in one worker task."""
    return [func(*call) for call in calls]


def chunk_size(n_tasks: int, n_jobs: int, most: int) -> int:
    """Tasks per worker call: about four calls per worker, at most ``most`` tasks each (a
    task of a few milliseconds costs less than its own dispatch to a worker)."""
    import os

    workers = (os.cpu_count() or 1) if n_jobs < 0 else max(1, n_jobs)
    return max(1, min(most, -(-n_tasks // (4 * workers))))


def _compute_once(func, make_call, todo: list[tuple], cache, valid, done, n_jobs: int,
                  backend: str | None, chunk: int = 1) -> None:
    """func(*make_call(task)) for every (i, k, key) task, each computed only under its cache
    lock (:meth:`SliceCache.try_lock`), so concurrent runs of one config compute each task
    once: a task whose lock another run holds is waited for and read from the cache (or
    computed here, if that run died first). ``done(task, value, from_cache)`` gets every
    result in this process, after a computed one is in the cache; ``valid(value)`` tells
    a usable entry. ``chunk`` > 1: up to that many tasks go to a worker in one call
    (:func:`chunk_size`); each is still cached as soon as its call returns."""
    pending = list(todo)
    while pending:
        mine, theirs, locks = [], [], {}
        try:
            for task in pending:
                key = task[2]
                if cache is None:
                    mine.append(task)
                    continue
                lock = cache.try_lock(key)
                if lock is None:
                    theirs.append(task)
                    continue
                hit = cache.get(key)  # written by another run since it was looked up
                if hit is not None and valid(hit):
                    lock.release()
                    done(task, hit, True)
                    continue
                locks[key] = lock
                mine.append(task)
            if mine:
                calls = [make_call(t) for t in mine]
                size = chunk_size(len(calls), n_jobs, chunk) if n_jobs != 1 else 1
                if size > 1:
                    groups = [(func, calls[c:c + size]) for c in range(0, len(calls), size)]
                    results = (r for batch in _run(_chunked, groups, n_jobs, backend)
                               for r in batch)
                else:
                    results = _run(func, calls, n_jobs, backend)
                for task, value in results:
                    if cache is not None:
                        cache.put(task[2], value)
                    lock = locks.pop(task[2], None)
                    if lock is not None:
                        lock.release()
                    done(task, value, False)
        finally:
            for lock in locks.values():
                lock.release()
        for task in theirs:
            cache.wait_unlocked(task[2])
        pending = theirs


def check_optimize(scenario, sweep=None, robust: tuple[float, float] | None = None) -> None:
    """Refuse, before any computing, what ``optimize`` cannot mean for this scenario: a p-q
    sweep as the start of more than two sensors, robust policies of more than two, a sweep
    of other physics or without every (D, alpha) of the scenario (UserError)."""
    from ..errors import UserError
    from .sweep import optimum_from_sweep

    system = scenario.system()
    n = system.n_selectable
    names = ", ".join(system.sensors[i].name for i in system.selectable)
    if sweep is not None and n != 2:
        raise UserError(f"--sweep {sweep.info.path}: a p-q sweep cannot start the optimisation "
                        f"of {n} selectable sensors ({names}); run optimize without --sweep")
    if robust is not None and n != 2:
        raise UserError(f"--robust: robust policies are (p, q) policies of two selectable "
                        f"sensors; this scenario has {n} ({names})")
    if sweep is not None:
        for dd in scenario.wait:
            for a in scenario.alpha:
                optimum_from_sweep(sweep, scenario, int(dd), float(a))  # physics, presence


def optimize_data(scenario, result: OptimizeResult):
    """The :class:`~securetrack_cli.store.optimize.OptimizeData` of a result (what
    ``/optimize`` holds), with the provenance of a file not yet written."""
    from ..policy.regimes import regime_names
    from ..store.common import result_info
    from ..store.optimize import OptimizeData

    arrays, boundaries, samples = result_arrays(result)
    return OptimizeData(info=result_info(scenario, "optimize"), wait=result.wait,
                        alpha=result.alpha, n_sensors=result.n_sensors, arrays=arrays,
                        boundaries=boundaries, regime_names=regime_names(result.n_sensors, scenario.names()),
                        attrs=result_attrs(result, scenario), samples=samples)


def check_methods(scenario, search: str, boundaries: str) -> tuple[str, str]:
    """(search, boundaries) resolved (:func:`resolve_search`, :func:`resolve_boundaries`);
    refuses an unknown or impossible one (UserError)."""
    return resolve_search(scenario, search), resolve_boundaries(boundaries)


def run_optimize(scenario, sweep=None, cache=None, n_jobs: int = -1,
                 progress: Callable[[int, int], None] | None = None,
                 backend: str | None = None, boundaries: str = "exact",
                 gradient: bool | None = None, search: str = "auto",
                 notice: Callable[[str], None] | None = None) -> OptimizeResult:
    """The optimum at every (D, alpha) of the scenario and the regime boundaries per D.

    ``sweep``: a ``store.SweepData`` made with the same physics (checked) holding every
    (D, alpha) of the scenario; its p-q slices are the start grids. Without it, N = 2
    starts from the own COARSE_POINTS^2 grid (DESCENT_POINTS^2 for the gradient
    search). ``cache``: a ``store.SliceCache``; every
    finished slice and boundary is put there at once (so an interrupted run resumes).
    ``progress(done, total)`` runs in this process. ``search``: 'gradient' (descent on
    the exact gradient, :mod:`securetrack_cli.policy.descent`), 'pattern'
    (:mod:`securetrack_cli.policy.search`) or 'auto' (:func:`resolve_search`).
    ``boundaries``: 'exact' (roots of the derivative conditions or crossings, each
    certified, :mod:`securetrack_cli.policy.exact`) or 'bisection' (to ALPHA_XTOL).
    ``gradient``: also the exact derivatives at every optimum (default: with the gradient
    search, which has them, or exact boundaries of two sensors, which use them).
    ``notice(line)``: told before a kernel is compiled (the first run after an install).
    """
    search, boundaries = check_methods(scenario, search, boundaries)
    check_optimize(scenario, sweep)
    n = n_sensors(scenario)
    d = box_dim(n)
    wait = np.asarray(scenario.wait, dtype=np.int64)
    alpha = np.asarray(scenario.alpha, dtype=float)
    n_d, n_a = len(wait), len(alpha)
    index = None
    if sweep is not None:
        from .sweep import optimum_from_sweep

        index = {}
        for i, dd in enumerate(wait):
            for k, a in enumerate(alpha):
                optimum_from_sweep(sweep, scenario, int(dd), float(a))  # physics, presence
                index[i, k] = (int(np.flatnonzero(sweep.wait == dd)[0]),
                               int(np.flatnonzero(np.abs(sweep.alpha - a) <= 1e-9)[0]))
        start = digest({"p": [repr(float(v)) for v in sweep.p],
                         "q": [repr(float(v)) for v in sweep.q],
                         "tol": repr(float(sweep.tol))})
        start_grid = (f"sweep p-q grid {len(sweep.p)} x {len(sweep.q)} "
                      f"({sweep.info.path.name if sweep.info.path else 'in memory'})")
    else:
        points = DESCENT_POINTS if search == "gradient" else COARSE_POINTS
        start = f"coarse {points}" if n == 2 else f"random seed {START_SEED}"
        start_grid = (f"own {points} x {points} p-q grid" if n == 2 else
                      f"{len(random_starts(n))} starts (seed {START_SEED})")
    # the descent's optimum carries its exact gradient (SliceOptimum.gradient)
    packed_size = SliceOptimum.packed_sizes(n)[1 if search == "gradient" else 0]
    packed = np.full((n_d, n_a), None, dtype=object)
    todo = []
    for i in range(n_d):
        for k in range(n_a):
            key = optimize_slice_key(scenario, wait[i], alpha[k], start, search)
            hit = cache.get(key) if cache is not None else None
            if hit is not None and hit.shape == (packed_size,):
                packed[i, k] = hit
            else:
                todo.append((i, k, key))
    total = n_d * n_a
    done = total - len(todo)
    n_cached = done
    if progress:
        progress(done, total)
    ev = None
    if todo:
        ev = evaluator_for(scenario, search=search, notice=notice)  # compiles, once

        def slice_call(task):
            i, k, _key = task
            if index is not None:
                si, sk = index[i, k]
                grid = (np.asarray(sweep.J[si, sk]), np.asarray(sweep.p), np.asarray(sweep.q))
            else:
                grid = (None, None, None)
            return (ev, task, int(wait[i]), float(alpha[k])) + grid

        def slice_done(task, value, from_cache):
            nonlocal done, n_cached
            packed[task[0], task[1]] = value
            done += 1
            n_cached += from_cache
            if progress:
                progress(done, total)

        _compute_once(_optimum_task, slice_call, todo, cache,
                      lambda v: v.shape == (packed_size,), slice_done, n_jobs, backend,
                      chunk=SLICE_CHUNK)
    opts = [[SliceOptimum.unpack(packed[i, k], n) for k in range(n_a)] for i in range(n_d)]
    waits = [sensor_waits(scenario, int(dd)) for dd in wait]
    regime = np.array([[classify(o, waits[i]) for o in row] for i, row in enumerate(opts)],
                      dtype=np.int64).reshape(n_d, n_a)
    # boundaries: one task per class change on the alpha axis
    b_todo, b_found = [], {}
    width = 8 + 2 * d + (2 if boundaries == "exact" else 0)  # a boundary row's numbers
    for i in range(n_d):
        for k in class_changes(regime[i]):
            o_lo, o_hi = opts[i][k], opts[i][k + 1]
            key = optimize_boundary_key(scenario, wait[i], alpha[k], alpha[k + 1], o_lo.x,
                                        o_hi.x, search)
            if boundaries == "exact":
                key = digest({"what": "optimize-boundary-exact", "bisection": key,
                              "version": EXACT_VERSION})
            hit = cache.get(key) if cache is not None else None
            if hit is not None and _boundary_entry(hit, width):
                b_found[i, k] = hit
            else:
                b_todo.append((i, k, key))
    total += len(b_found) + len(b_todo)
    done += len(b_found)
    n_cached += len(b_found)
    if progress:
        progress(done, total)
    if b_todo:
        if ev is None:
            ev = evaluator_for(scenario, search=search, notice=notice)

        def boundary_call(task):
            i, k, _key = task
            return (ev, task, waits[i], int(wait[i]), float(alpha[k]), float(alpha[k + 1]),
                    opts[i][k].x, opts[i][k + 1].x, int(regime[i, k]), int(regime[i, k + 1]),
                    opts[i][k].J, opts[i][k + 1].J)

        def boundary_done(task, value, from_cache):
            nonlocal done, n_cached
            b_found[task[0], task[1]] = value
            done += 1
            n_cached += from_cache
            if progress:
                progress(done, total)

        _compute_once(_exact_task if boundaries == "exact" else _boundary_task,
                      boundary_call, b_todo, cache, lambda v: _boundary_entry(v, width),
                      boundary_done, n_jobs, backend)
    rows_found, samples = [], []
    for (i, k), value in sorted(b_found.items()):
        rows, smp = unpack_boundaries(value, n, int(wait[i]))
        rows_found.extend(rows)
        samples.extend(smp)
    # the exact derivatives at every optimum: the descent's own, else one task per chunk
    want_gradient = ((search == "gradient" or (boundaries == "exact" and n == 2))
                     if gradient is None else bool(gradient))
    gradient = np.full((n_d, n_a, d + 1), np.nan) if want_gradient else None
    g_todo = []
    for i in range(n_d if want_gradient else 0):
        for k in range(n_a):
            if opts[i][k].gradient is not None:
                gradient[i, k] = opts[i][k].gradient
                continue
            key = digest({"what": "optimize-gradient", "slice": optimize_slice_key(
                scenario, wait[i], alpha[k], start, search), "version": GRADIENT_VERSION})
            hit = cache.get(key) if cache is not None else None
            if hit is not None and hit.shape == (d + 1,):
                gradient[i, k] = hit
            elif np.all(np.isfinite(opts[i][k].x)):
                g_todo.append((i, k, key))
    if g_todo:
        if ev is None:
            ev = evaluator_for(scenario, search=search, notice=notice)
        by_wait: dict[int, list] = {}
        for i, k, key in g_todo:
            by_wait.setdefault(i, []).append((k, key))
        chunks = [(i, rows[c:c + GRADIENT_CHUNK]) for i, rows in by_wait.items()
                  for c in range(0, len(rows), GRADIENT_CHUNK)]
        calls = [(ev, (i, rows), int(wait[i]), [float(alpha[k]) for k, _ in rows],
                  [opts[i][k].x for k, _ in rows]) for i, rows in chunks]
        for (i, rows), values in _run(_gradient_task, calls, n_jobs, backend):
            for (k, key), value in zip(rows, values):
                gradient[i, k] = value
                if cache is not None:
                    cache.put(key, value)

    def stack(attr):
        return np.array([[getattr(o, attr) for o in row] for row in opts])

    policy = stack("policy").reshape(n_d, n_a, n, n)
    usage = np.stack([sensor_usage(policy[i], waits[i]) for i in range(n_d)])
    return OptimizeResult(
        wait=wait, alpha=alpha, n_sensors=n, policy=policy,
        x=stack("x").reshape(n_d, n_a, d), J_star=stack("J").reshape(n_d, n_a),
        usage=usage.reshape(n_d, n_a, n), regime=regime,
        active=stack("active").astype(np.int8).reshape(n_d, n_a, d),
        multiplier=stack("multiplier").reshape(n_d, n_a, d),
        J_grid=stack("J_grid").reshape(n_d, n_a), x_grid=stack("x_grid").reshape(n_d, n_a, d),
        boundaries=rows_found, samples=samples, start_grid=start_grid,
        n_cached=n_cached, n_computed=total - n_cached, gradient=gradient,
        boundary_method=boundaries, search=search)


def result_arrays(result: OptimizeResult) -> tuple[dict, dict, dict]:
    """(arrays, boundaries, samples) of a result in the layout of ``store.write_optimize``."""
    arrays = {name: getattr(result, name) for name in
              ("policy", "J_star", "usage", "regime", "x", "active", "multiplier", "J_grid",
               "x_grid")}
    d = box_dim(result.n_sensors)
    arrays["gradient"] = (result.gradient if result.gradient is not None else
                          np.full(result.J_star.shape + (d + 1,), np.nan))
    b = result.boundaries
    d = box_dim(result.n_sensors)
    boundaries = {
        "wait": np.array([x.wait for x in b], dtype=np.int64),
        "alpha": np.array([x.alpha for x in b], dtype=float),
        "alpha_lo": np.array([x.alpha_lo for x in b], dtype=float),
        "alpha_hi": np.array([x.alpha_hi for x in b], dtype=float),
        "regime_below": np.array([x.code_lo for x in b], dtype=np.int64),
        "regime_above": np.array([x.code_hi for x in b], dtype=np.int64),
        "x_below": np.array([x.x_lo for x in b], dtype=float).reshape(len(b), d),
        "x_above": np.array([x.x_hi for x in b], dtype=float).reshape(len(b), d),
        "J_below": np.array([x.J_lo for x in b], dtype=float),
        "J_above": np.array([x.J_hi for x in b], dtype=float),
        "method": np.array([x.method for x in b], dtype=str),
    }
    smp = sorted(result.samples, key=lambda t: (t[0], t[1]))
    samples = {
        "wait": np.array([t[0] for t in smp], dtype=np.int64),
        "alpha": np.array([t[1] for t in smp], dtype=float),
        "J_star": np.array([t[2] for t in smp], dtype=float),
        "regime": np.array([t[3] for t in smp], dtype=np.int64),
        "x": np.array([t[4] for t in smp], dtype=float).reshape(len(smp), d),
    }
    return arrays, boundaries, samples


def result_attrs(result: OptimizeResult, scenario) -> dict:
    """Attributes of ``/optimize``: how the optimum was found (settings, start grid)."""
    n = result.n_sensors
    return {
        "description": ("optimal switching policy P* minimising J_est (eq. 22) at every "
                        "(D, alpha): the start grid's optimum and other starts refined in "
                        "the box of free probabilities (search: descent on the exact "
                        "gradient or pattern search), KKT certificate of the active bounds, "
                        "regime boundaries (boundaries: exact roots or bisection in alpha)"),
        "optimizer_version": OPTIMIZER_VERSION,
        "start_grid": result.start_grid,
        "start_seed": START_SEED,
        "tol": min(float(scenario.tol), REFINE_TOL),
        "max_iter": int(scenario.max_iter),
        "h_min": H_MIN,
        "alpha_xtol": ALPHA_XTOL,
        "boundaries": result.boundary_method,
        "search": result.search,
        "usage_atol": USAGE_ATOL,
        "coordinates": coordinate_names(n),
        "regime_rule": ("code = sum of 2**i over the sensors i used (share of time > "
                        "usage_atol, sensors numbered from 0), + 2**N if P* is a deterministic "
                        "cycle over >= 2 sensors; 0 = no finite J"),
    }


def grid_gap(j_star: np.ndarray, j_grid: np.ndarray, x: np.ndarray,
             x_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far the grid optimum was from the refined one, per D: (max over alpha of
    J_grid / J* - 1, max over alpha of max_k |x_grid - x*|), (n_D,) each (finite J* only)."""
    fin = np.isfinite(j_star) & np.isfinite(j_grid)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(fin, j_grid / np.where(fin, j_star, 1.0) - 1.0, np.nan)
        dx = np.where(fin, np.max(np.abs(x_grid - x), axis=-1), np.nan)
    allnan = ~fin.any(axis=1)
    return (np.where(allnan, np.nan, np.nanmax(np.where(fin, rel, -np.inf), axis=1)),
            np.where(allnan, np.nan, np.nanmax(np.where(fin, dx, -np.inf), axis=1)))
