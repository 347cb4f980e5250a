"""``securetrack optimize``: the optimum at every (D, alpha) of a scenario, the regime
boundaries per D, the exact derivatives at every optimum and (``--robust``) the robust
policies, as the :class:`~securetrack_cli.data.optimize.OptimizeData` ``/optimize`` holds.

:func:`plan_optimize` checks everything first (what has no meaning for the scenario is one
line, before any work) and resolves the methods; :func:`run_optimize` then runs four
phases of keyed, cached, parallel tasks (:func:`~securetrack_cli.workflows.tasks.run_tasks`):
the slice optima, one boundary search per regime change on the alpha axis, the derivatives
the search did not leave behind, and the robust policies per D.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..data.optimize import OptimizeData
from ..data.provenance import result_info
from ..data.sweep import SweepData
from ..errors import UserError
from ..policy.box import box_dim, coordinate_names
from ..policy.descent import DESCENT_POINTS
from ..policy.evaluator import PolicyEvaluator
from ..policy.regimes import (ALPHA_XTOL, USAGE_ATOL, Boundary, bisect_boundary, regime_changes,
                              regime_of, regime_names, sensor_usage)
from ..policy.search import (COARSE_POINTS, H_MIN, OPTIMIZER_VERSION, REFINE_TOL, START_SEED,
                             SliceOptimum, random_starts)
from .options import check_choice, spelled
from .defences import NoRegret, no_regret_error, regret_tasks, robust_policies
from .keys import (optimize_boundary_key, optimize_gradient_key, optimize_slice_key,
                   start_grid_key)
from .tasks import Progress, Task, as_progress, run_tasks

#: How ``optimize`` refines each optimum (``--search``) and locates the regime boundaries
#: (``--boundaries``); the default first.
SEARCH_METHODS = ("auto", "gradient", "pattern")
BOUNDARY_METHODS = ("exact", "bisection")
#: Most slice optima (one takes 5-15 ms on Fig. 2 with the descent) and derivative tasks
#: per worker call.
SLICE_CHUNK = 16
GRADIENT_CHUNK = 16
#: Boundary methods as stored in the cache entries of ``--boundaries exact``.
METHODS = ("bisection", "derivative", "crossing")


def n_sensors(scenario) -> int:
    """Number of selectable sensors of a scenario (always-on sensors are not chosen)."""
    return scenario.system().n_selectable


def sensor_waits(scenario, wait: int) -> np.ndarray:
    """Wait (samples without a measurement after each selection) of every selectable
    sensor, (N,): S2's is the ``wait`` axis, the others' their fixed wait."""
    return np.array(scenario.system().waits(int(wait)), dtype=np.int64)


def resolve_search(scenario, search: str, flags: bool = True) -> str:
    """'gradient' (descent on the exact gradient) or 'pattern' (the pattern search), for
    any number of sensors; 'auto' is 'gradient' where the derivatives are compiled."""
    check_choice(search, SEARCH_METHODS, flags, "search")
    if search == "auto":
        from ..bound.solve import capabilities

        return "gradient" if capabilities(scenario.system()).compiled_derivatives \
            else "pattern"
    return search


def evaluator_for(scenario, tol: float | None = None, search: str = "auto",
                  notice: Callable[[str], None] | None = None) -> PolicyEvaluator:
    """The :class:`PolicyEvaluator` of a scenario (refinement tolerance by default) searching
    by ``search`` (:func:`resolve_search`); the kernels its system needs (the derivatives'
    too) are compiled here, once, before any worker starts, if numba's
    cache does not hold them (``notice(line)`` first); a cached one is loaded where it is
    first called."""
    from ..bound.solve import ready

    system = ready(scenario.system(), notice, derivatives=True,
                     load=False)
    tol = min(float(scenario.tol), REFINE_TOL) if tol is None else float(tol)
    return PolicyEvaluator(system, system.n_selectable, tol, int(scenario.max_iter),
                           resolve_search(scenario, search))


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True, eq=False)
class OptimizePlan:
    """What one ``optimize`` computes, checked: the scenario, the resolved ``search``
    ('gradient' | 'pattern') and ``boundaries`` ('exact' | 'bisection'), whether the
    derivatives are stored (``gradient``), the robust interval (or None), the sweep whose
    slices start the searches (or None), and the start grid's key part and description."""

    scenario: object
    search: str
    boundaries: str
    gradient: bool
    robust: tuple[float, float] | None
    sweep: SweepData | None
    start: str
    start_grid: str

    @property
    def n(self) -> int:
        return n_sensors(self.scenario)


def plan_optimize(scenario, sweep: SweepData | None = None,
                  robust: tuple[float, float] | None = None, search: str = "auto",
                  boundaries: str = "exact", gradient: bool | None = None,
                  flags: bool = False) -> OptimizePlan:
    """Refuse, before any computing, what ``optimize`` cannot mean for this scenario (a
    p-q sweep as the start of more than two sensors, robust policies of more than two, a
    sweep of other physics or without every (D, alpha) of the scenario, an unknown or
    impossible method: UserError, naming the options as the command line spells them with
    ``flags``, else as the API's keywords), and resolve the rest. ``gradient`` None: the
    derivatives are stored with the gradient search (which has them) or exact boundaries
    of two sensors (which use them)."""
    from .sweep import grid_optimum_from_sweep

    system = scenario.system()
    n = system.n_selectable
    names = ", ".join(system.sensors[i].name for i in system.selectable)
    search = resolve_search(scenario, search, flags)
    check_choice(boundaries, BOUNDARY_METHODS, flags, "boundaries")
    if sweep is not None and n != 2:
        raise UserError(f"{spelled('sweep', flags)} {sweep.info.path}: a p-q sweep cannot "
                        f"start the optimization of {n} selectable sensors ({names}); run "
                        "optimize without it")
    if robust is not None and n != 2:
        raise UserError(f"{spelled('robust', flags)}: robust policies are (p, q) policies of "
                        f"two selectable sensors; this scenario has {n} ({names})")
    if sweep is not None:
        for dd in scenario.wait:
            for a in scenario.alpha:
                grid_optimum_from_sweep(sweep, scenario, int(dd), float(a))  # physics, presence
        start = start_grid_key(sweep.p, sweep.q, sweep.tol)
        start_grid = (f"sweep p-q grid {len(sweep.p)} x {len(sweep.q)} "
                      f"({sweep.info.path.name if sweep.info.path else 'in memory'})")
    else:
        points = DESCENT_POINTS if search == "gradient" else COARSE_POINTS
        start = f"coarse {points}" if n == 2 else f"random seed {START_SEED}"
        start_grid = (f"own {points} x {points} p-q grid" if n == 2 else
                      f"{len(random_starts(n))} starts (seed {START_SEED})")
    if gradient is None:
        gradient = search == "gradient" or (boundaries == "exact" and n == 2)
    return OptimizePlan(scenario, search, boundaries, bool(gradient), robust, sweep, start,
                        start_grid)


def run_optimize(plan: OptimizePlan, cache=None, n_jobs: int = -1,
                 progress: "Progress | Callable[[int, int], None] | None" = None,
                 backend: str | None = None, notice: Callable[[str], None] | None = None,
                 log: Callable[[str], None] | None = None) -> OptimizeData:
    """The optimum at every (D, alpha) of ``plan`` (:func:`plan_optimize`), its regime
    boundaries, derivatives and robust policies. ``cache``: a ``store.SliceCache``; every
    finished task is put there at once (an interrupted run resumes). ``progress`` counts
    tasks over all phases; ``notice(line)`` is told before a kernel is compiled; ``log``
    gets the robust policies' warnings."""
    progress = as_progress(progress)
    scenario = plan.scenario
    evaluator = functools.cache(lambda: evaluator_for(scenario, search=plan.search,
                                                      notice=notice))
    run = functools.partial(run_tasks, cache=cache, n_jobs=n_jobs, backend=backend,
                            setup=evaluator, progress=progress, whose="this optimize")
    opts = slice_optima(plan, run)
    waits = [sensor_waits(scenario, int(dd)) for dd in scenario.wait]
    regime = np.array([[regime_of(o, waits[i]) for o in row] for i, row in enumerate(opts)],
                      dtype=np.int64).reshape(len(opts), len(scenario.alpha))
    # the robust policies need none of the optima: their tasks run beside the boundaries'
    robust_tasks = []
    if plan.robust is not None and plan.sweep is None:
        robust_tasks = regret_tasks(scenario, scenario.wait, *plan.robust, plan.search)
    try:
        rows, samples, found = regime_boundaries(plan, run, opts, regime, waits, robust_tasks)
    except NoRegret as exc:
        raise no_regret_error(exc, *plan.robust) from None
    gradient = optimum_gradients(plan, run, opts) if plan.gradient else None
    robust = None
    if plan.robust is not None:
        robust = robust_policies(scenario, *plan.robust, sweep=plan.sweep, run=run,
                                 search=plan.search, log=log,
                                 found=found if robust_tasks else None)
    return optimize_data(plan, opts, regime, rows, samples, gradient, robust)


# --------------------------------------------------------------------------- the phases


def optimum_task(ev: PolicyEvaluator, wait: int, alpha: float, j_grid, p, q) -> np.ndarray:
    """The optimum at one (D, alpha), packed (:meth:`SliceOptimum.pack`)."""
    return ev.optimum(wait, alpha, j_grid, p, q).pack()


def slice_optima(plan: OptimizePlan, run) -> list[list[SliceOptimum]]:
    """The optimum at every (D, alpha) of the plan, [D][alpha], one task per slice (the
    sweep's p-q slice, if there is one, is its start grid)."""
    scenario, sweep, n = plan.scenario, plan.sweep, plan.n
    wait, alpha = scenario.wait, scenario.alpha
    tasks = []
    for i, dd in enumerate(wait):
        for k, a in enumerate(alpha):
            grid = (None, None, None)
            if sweep is not None:
                si = int(np.flatnonzero(sweep.wait == dd)[0])
                sk = int(np.flatnonzero(np.abs(sweep.alpha - a) <= 1e-9)[0])
                grid = (np.asarray(sweep.J[si, sk]), np.asarray(sweep.p), np.asarray(sweep.q))
            key = optimize_slice_key(scenario, dd, a, plan.start, plan.search)
            tasks.append(Task((i, k), key, (int(dd), float(a)) + grid))
    # the descent's optimum carries its exact gradient (SliceOptimum.gradient)
    size = SliceOptimum.packed_sizes(n)[1 if plan.search == "gradient" else 0]
    found = run(optimum_task, tasks, valid=lambda v: v.shape == (size,), chunk=SLICE_CHUNK)
    return [[SliceOptimum.unpack(found[i, k], n) for k in range(len(alpha))]
            for i in range(len(wait))]


def boundary_task(ev: PolicyEvaluator, exact: bool, waits, wait, lo, hi, x_lo, x_hi,
                  regime_lo, regime_hi, j_lo, j_hi) -> np.ndarray:
    """Every regime change between two slice optima (bisection, or ``exact``: roots and
    crossings, :mod:`securetrack_cli.policy.exact`), packed (:func:`pack_boundaries`)."""
    samples: list = []
    if exact:
        from ..policy.exact import exact_boundaries as locate
    else:
        locate = bisect_boundary
    rows = locate(ev, waits, wait, lo, hi, x_lo, x_hi, regime_lo, regime_hi, j_lo, j_hi, samples)
    return pack_boundaries(rows, samples, ev.n_sensors, exact=exact)


def regime_boundaries(plan: OptimizePlan, run, opts, regime, waits, first=()
                      ) -> tuple[list, list, dict]:
    """(boundary rows, the optima the searches computed, {tag: value} of ``first``) of
    every regime change on the alpha axis, one task each; ``first``: tasks of another kind
    (their own function and check) run in the same call, ahead of the boundaries."""
    scenario, n, exact = plan.scenario, plan.n, plan.boundaries == "exact"
    alpha = scenario.alpha
    tasks = []
    for i, dd in enumerate(scenario.wait):
        for k in regime_changes(regime[i]):
            lo, hi = opts[i][k], opts[i][k + 1]
            key = optimize_boundary_key(scenario, dd, alpha[k], alpha[k + 1], lo.x, hi.x,
                                        plan.search, exact=exact)
            tasks.append(Task((i, k), key, (exact, waits[i], int(dd), float(alpha[k]),
                                            float(alpha[k + 1]), lo.x, hi.x,
                                            int(regime[i, k]), int(regime[i, k + 1]),
                                            lo.J, hi.J)))
    width = 8 + 2 * box_dim(n) + (2 if exact else 0)  # a boundary row's numbers
    found = run(boundary_task, list(first) + tasks, valid=lambda v: _boundary_entry(v, width))
    others = {t.tag: found.pop(t.tag) for t in first}
    rows, samples = [], []
    for (i, _k), value in sorted(found.items()):
        r, s = unpack_boundaries(value, n, int(scenario.wait[i]))
        rows.extend(r)
        samples.extend(s)
    return rows, samples, others


def gradient_task(ev: PolicyEvaluator, wait: int, alpha: float, x: np.ndarray) -> np.ndarray:
    """:func:`slice_gradient` as a task."""
    return slice_gradient(ev, wait, alpha, x)


def optimum_gradients(plan: OptimizePlan, run, opts) -> np.ndarray:
    """The exact derivatives at every optimum, (n_D, n_alpha, d + 1): the descent's own,
    else one task per slice (NaN where J* is not finite)."""
    scenario = plan.scenario
    d = box_dim(plan.n)
    out = np.full((len(opts), len(scenario.alpha), d + 1), np.nan)
    tasks = []
    for i, dd in enumerate(scenario.wait):
        for k, a in enumerate(scenario.alpha):
            o = opts[i][k]
            if o.gradient is not None:
                out[i, k] = o.gradient
            elif np.all(np.isfinite(o.x)):
                key = optimize_gradient_key(optimize_slice_key(scenario, dd, a, plan.start,
                                                               plan.search), scenario)
                tasks.append(Task((i, k), key, (int(dd), float(a), o.x)))
    found = run(gradient_task, tasks, valid=lambda v: v.shape == (d + 1,),
                chunk=GRADIENT_CHUNK)
    for (i, k), value in found.items():
        out[i, k] = value
    return out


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


# --------------------------------------------------------------------------- cache entries


def pack_boundaries(rows: list[Boundary], samples: list, n: int,
                    exact: bool = False) -> np.ndarray:
    """One 2-D float array (the cache entry of a boundary task): boundary rows
    [0, *Boundary.pack()] and sample rows [1, alpha, J, regime, *x, NaN padding]; with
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
    """Inverse of :func:`pack_boundaries`: (boundaries, [(wait, alpha, J, regime, x)])."""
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


def _boundary_entry(v: np.ndarray, width: int) -> bool:
    """Whether a cache entry is a boundary task's (:func:`pack_boundaries`, rows of
    ``width`` numbers, one row at least)."""
    return v.ndim == 2 and v.shape[1] == width and bool(np.any(v[:, 0] == 0.0))


# --------------------------------------------------------------------------- the result


def optimize_data(plan: OptimizePlan, opts, regime, rows, samples, gradient,
                  robust) -> OptimizeData:
    """The :class:`OptimizeData` of the phases' results, with the provenance of a result
    not yet written."""
    scenario, n = plan.scenario, plan.n
    d = box_dim(n)
    n_d, n_a = len(scenario.wait), len(scenario.alpha)
    waits = [sensor_waits(scenario, int(dd)) for dd in scenario.wait]

    def stack(attr, tail):
        return np.array([[getattr(o, attr) for o in row] for row in opts]).reshape(
            (n_d, n_a) + tail)

    policy = stack("policy", (n, n))
    smp = sorted(samples, key=lambda t: (t[0], t[1]))
    return OptimizeData(
        info=result_info(scenario, "optimize"), wait=np.asarray(scenario.wait, np.int64),
        alpha=np.asarray(scenario.alpha, float), policy=policy, J_star=stack("J", ()),
        usage=np.stack([sensor_usage(policy[i], waits[i]) for i in range(n_d)]).reshape(
            n_d, n_a, n),
        regime=regime, x=stack("x", (d,)), active=stack("active", (d,)).astype(np.int8),
        multiplier=stack("multiplier", (d,)), J_grid=stack("J_grid", ()),
        x_grid=stack("x_grid", (d,)),
        gradient=gradient if gradient is not None else np.full((n_d, n_a, d + 1), np.nan),
        boundaries={
            "wait": np.array([b.wait for b in rows], dtype=np.int64),
            "alpha": np.array([b.alpha for b in rows], dtype=float),
            "alpha_lo": np.array([b.alpha_lo for b in rows], dtype=float),
            "alpha_hi": np.array([b.alpha_hi for b in rows], dtype=float),
            "regime_below": np.array([b.regime_lo for b in rows], dtype=np.int64),
            "regime_above": np.array([b.regime_hi for b in rows], dtype=np.int64),
            "x_below": np.array([b.x_lo for b in rows], dtype=float).reshape(len(rows), d),
            "x_above": np.array([b.x_hi for b in rows], dtype=float).reshape(len(rows), d),
            "J_below": np.array([b.J_lo for b in rows], dtype=float),
            "J_above": np.array([b.J_hi for b in rows], dtype=float),
            "method": np.array([b.method for b in rows], dtype=str),
        },
        samples={
            "wait": np.array([t[0] for t in smp], dtype=np.int64),
            "alpha": np.array([t[1] for t in smp], dtype=float),
            "J_star": np.array([t[2] for t in smp], dtype=float),
            "regime": np.array([t[3] for t in smp], dtype=np.int64),
            "x": np.array([t[4] for t in smp], dtype=float).reshape(len(smp), d),
        },
        regime_names=regime_names(n, scenario.names()), attrs=optimize_attrs(plan),
        robust=robust)


def optimize_attrs(plan: OptimizePlan) -> dict:
    """Attributes of ``/optimize``: how the optimum was found (settings, start grid)."""
    scenario = plan.scenario
    return {
        "description": ("optimal switching policy P* minimising J_est (eq. 22) at every "
                        "(D, alpha): the start grid's optimum and other starts refined in "
                        "the box of free probabilities (search: descent on the exact "
                        "gradient or pattern search), KKT certificate of the active bounds, "
                        "regime boundaries (boundaries: exact roots or bisection in alpha)"),
        "optimizer_version": OPTIMIZER_VERSION,
        "start_grid": plan.start_grid,
        "start_seed": START_SEED,
        "tol": min(float(scenario.tol), REFINE_TOL),
        "max_iter": int(scenario.max_iter),
        "h_min": H_MIN,
        "alpha_xtol": ALPHA_XTOL,
        "boundaries": plan.boundaries,
        "search": plan.search,
        "usage_atol": USAGE_ATOL,
        "coordinates": coordinate_names(plan.n),
        "regime_rule": ("code = sum of 2**i over the sensors i used (share of time > "
                        "usage_atol, sensors numbered from 0), + 2**N if P* is a deterministic "
                        "cycle over >= 2 sensors; 0 = no finite J"),
    }


def grid_gap(data: OptimizeData) -> tuple[np.ndarray, np.ndarray]:
    """How far the grid optimum was from the refined one, per D: (max over alpha of
    J_grid / J* - 1, max over alpha of max_k |x_grid - x*|), (n_D,) each (finite J* only)."""
    j_star, j_grid, x, x_grid = data.J_star, data.J_grid, data.x, data.x_grid
    fin = np.isfinite(j_star) & np.isfinite(j_grid)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(fin, j_grid / np.where(fin, j_star, 1.0) - 1.0, np.nan)
        dx = np.where(fin, np.max(np.abs(x_grid - x), axis=-1), np.nan)
    allnan = ~fin.any(axis=1)
    return (np.where(allnan, np.nan, np.nanmax(np.where(fin, rel, -np.inf), axis=1)),
            np.where(allnan, np.nan, np.nanmax(np.where(fin, dx, -np.inf), axis=1)))
