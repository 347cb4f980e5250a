"""``securetrack study``: the optimum at every (D, alpha) of every point of a scenario's
``study`` section, the regime boundaries in alpha per point, the break-even value of each
parameter (where the regime changes between two of its values, by root finding on the
exact derivatives) and, on demand, the Monte Carlo of the optimal policy per point, as
the :class:`~securetrack_cli.data.study.StudyData` ``/study`` holds.

:func:`plan_study` builds and checks every study point (a whole scenario, checked like a
file) and plans ``optimize`` for each, before any work; :func:`run_study` runs
``optimize``'s own phases (:mod:`.optimize`: the same task functions and cache keys, so a
point a plain ``optimize`` of the same physics computed is read, not recomputed), each
phase one run of the engine over every point's tasks (parallel over points and slices),
then one break-even task per regime change between neighbouring values of a parameter.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..data.provenance import result_info
from ..data.study import BREAK_EVEN_FIELDS, StudyData
from ..errors import UserError
from ..policy.breakeven import CERT_STEP, METHODS, ROOT_XTOL
from ..scenario.load import study_points, with_options
from .keys import study_break_even_key
from .optimize import (OptimizePlan, evaluator_for, optimize_data, plan_optimize,
                       regime_boundaries, sensor_waits, slice_optima)
from .options import spelled
from .tasks import Progress, Task, as_progress, run_tasks

#: The Monte Carlo's summary per point (the keys of ``policy_summaries``' rows).
SIMULATION_KEYS = ("rms_error", "rms_error_settled", "trace_cov_ss", "trace_cov_ss_se",
                   "J_bound")
#: The stored code of a break-even between two integer values (no root between them).
GRID_METHOD = "grid"


@dataclass(frozen=True, eq=False)
class StudyPlan:
    """One study, checked: the scenario with its ``study`` section, every point ((values,
    scenario), the product of the parameters' values or, ``paired``, their i-th values
    together), ``optimize``'s plan per point, and the Monte Carlo's plan per point (or
    None)."""

    scenario: object
    points: tuple
    plans: tuple[OptimizePlan, ...]
    paired: bool
    simulations: tuple | None = None
    sweep: bool = False

    @property
    def shape(self) -> tuple[int, ...]:
        if self.paired:
            return (len(self.points),)
        return tuple(len(p.values) for p in self.scenario.study)


def plan_study(scenario, paired: bool = False, search: str = "auto",
               boundaries: str = "exact", simulate: int | None = None, flags: bool = False,
               source: str | None = None, sweep: bool = False) -> StudyPlan:
    """Every study point built and checked (:func:`~securetrack_cli.scenario.load.
    study_points`: a bad point is one UserError line naming its paths and values),
    ``optimize`` planned for each (:func:`~.optimize.plan_optimize`, refusing what it
    cannot mean), and with ``simulate`` (runs) the Monte Carlo of the optimal policy per
    point at its ``simulation.alpha`` and ``simulation.wait`` (same seeds at every point):
    all before any work."""
    points = tuple(study_points(scenario, paired, source))
    plans = tuple(plan_optimize(sc, search=search, boundaries=boundaries, gradient=False,
                                flags=flags) for _, sc in points)
    if len({p.n for p in plans}) != 1:
        raise UserError(f"{source or 'study'}: the study points differ in their number of "
                        "selectable sensors")
    if sweep:
        from .sweep import check_sweep

        for _, sc in points:
            check_sweep(sc)
    sims = None
    if simulate is not None:
        from .simulate import plan_simulation

        name = spelled("simulate", flags)
        sims = tuple(plan_simulation(with_options(sc, source="", names={"runs": name},
                                                  runs=simulate), ["optimal"], flags=flags)
                     for _, sc in points)
    return StudyPlan(scenario, points, plans, bool(paired), sims, bool(sweep))


# --------------------------------------------------------------------------- the phases


class _Recorded(Exception):
    """A phase's call of the engine, recorded instead of run."""


def on_point(evaluators: tuple, point: int, func: Callable, *args) -> np.ndarray:
    """An ``optimize`` task of one study point: ``func(its evaluator, *args)``."""
    return func(evaluators[point], *args)


def over_points(phase: Callable, plans, run, extra) -> list:
    """``phase(plan, run, *extra[j])`` for every point j, with the tasks of all points in
    one run of the engine (each key once: points of equal physics share their tasks):
    each phase first records its call, then is replayed on the values found."""
    calls = []
    for j, plan in enumerate(plans):
        box: dict = {}

        def record(func, tasks, box=box, **kw):
            box.update(func=func, tasks=list(tasks), kw=kw)
            raise _Recorded

        try:
            phase(plan, record, *extra[j])
        except _Recorded:
            pass
        calls.append(box)
    unique: dict[str, Task] = {}
    for j, c in enumerate(calls):
        for t in c["tasks"]:
            func = t.func or c["func"]  # a task of its own kind keeps its function
            unique.setdefault(t.key, Task(t.key, t.key, (j, func) + tuple(t.args), valid=t.valid))
    found = run(on_point, list(unique.values()), **calls[0]["kw"])
    return [phase(plan, lambda func, tasks, **kw: {t.tag: found[t.key] for t in tasks},
                  *extra[j]) for j, plan in enumerate(plans)]


def break_even_task(_evaluators, base, index: int, values: tuple, search: str, wait: int,
                    alpha: float, lo: float, hi: float, regime_lo: int,
                    regime_hi: int) -> np.ndarray:
    """The break-even value of parameter ``index`` in [lo, hi] at (D, alpha), the other
    parameters at ``values``: [value, value_lo, value_hi, regime below, regime above,
    method index] (:func:`~securetrack_cli.policy.breakeven.break_even`)."""
    from ..policy.breakeven import break_even
    from ..scenario.load import study_point

    @functools.lru_cache(maxsize=None)
    def at(theta: float):
        v = list(values)
        v[index] = float(theta)
        sc = study_point(base, tuple(v))
        return evaluator_for(sc, search=search), sensor_waits(sc, wait)

    value, v_lo, v_hi, r_lo, r_hi, method = break_even(at, wait, alpha, lo, hi, regime_lo,
                                                       regime_hi)
    return np.array([value, v_lo, v_hi, r_lo, r_hi, METHODS.index(method)], float)


def break_even_tasks(plan: StudyPlan, regime: np.ndarray) -> tuple[list[Task], list]:
    """One task per change of regime between neighbouring values of a parameter at one
    (D, alpha), the other parameters fixed (a product study, or a paired study of one
    parameter); between two integer values, a row of the bracket alone. Returns (tasks,
    bracket rows)."""
    study, shape = plan.scenario.study, plan.shape
    if plan.paired and len(study) > 1:
        return [], []
    tasks, rows = [], []
    n_d, n_a = regime.shape[-2:]
    for j, param in enumerate(study):
        for idx in np.ndindex(*shape):
            if idx[j] + 1 >= shape[j]:
                continue
            nxt = idx[:j] + (idx[j] + 1,) + idx[j + 1:]
            lo_point = int(np.ravel_multi_index(idx, shape))
            hi_point = int(np.ravel_multi_index(nxt, shape))
            values = plan.points[lo_point][0]
            lo, hi = param.values[idx[j]], param.values[idx[j] + 1]
            for i in range(n_d):
                for k in range(n_a):
                    r_lo, r_hi = int(regime[idx + (i, k)]), int(regime[nxt + (i, k)])
                    if r_lo == r_hi or 0 in (r_lo, r_hi):
                        continue
                    wait = int(plan.plans[lo_point].scenario.wait[i])
                    alpha = float(plan.plans[lo_point].scenario.alpha[k])
                    head = (j, lo_point, wait, alpha)
                    if param.integer:
                        rows.append(head + (np.nan, lo, hi, r_lo, r_hi, GRID_METHOD))
                        continue
                    key = study_break_even_key(plan.points[lo_point][1],
                                               plan.points[hi_point][1], param, lo, hi,
                                               wait, alpha, plan.plans[lo_point].search)
                    tasks.append(Task(head, key, (plan.scenario, j, values,
                                                  plan.plans[lo_point].search, wait, alpha,
                                                  lo, hi, r_lo, r_hi)))
    return tasks, rows


# --------------------------------------------------------------------------- the run


def run_study(plan: StudyPlan, cache=None, n_jobs: int = -1,
              progress: "Progress | Callable[[int, int], None] | None" = None,
              backend: str | None = None, notice: Callable[[str], None] | None = None
              ) -> StudyData:
    """The :class:`StudyData` of ``plan`` (:func:`plan_study`). ``cache``: a
    ``store.SliceCache`` (every finished task is put there at once: an interrupted study
    resumes, a second run computes nothing); ``progress`` counts tasks over all phases;
    ``notice(line)`` is told before a kernel is compiled."""
    progress = as_progress(progress)
    plans = plan.plans
    evaluators = functools.cache(lambda: tuple(
        evaluator_for(p.scenario, search=p.search, notice=notice) for p in plans))
    run = functools.partial(run_tasks, cache=cache, n_jobs=n_jobs, backend=backend,
                            setup=evaluators, progress=progress, whose="this study")
    cube = None
    if plan.sweep:
        cube, datas = sweep_points(plan, cache, n_jobs, backend, progress, notice)
    else:
        opts = over_points(slice_optima, plans, run, [()] * len(plans))
        waits = [[sensor_waits(p.scenario, int(dd)) for dd in p.scenario.wait]
                 for p in plans]
        from ..policy.regimes import regime_of

        regimes = [np.array([[regime_of(o, waits[j][i]) for o in row]
                             for i, row in enumerate(opts[j])], dtype=np.int64)
                   for j in range(len(plans))]
        found = over_points(regime_boundaries, plans, run,
                            [(opts[j], regimes[j], waits[j]) for j in range(len(plans))])
        datas = [optimize_data(p, opts[j], regimes[j], found[j][0], found[j][1], None, None)
                 for j, p in enumerate(plans)]
    shape = plan.shape
    n_d, n_a = len(plans[0].scenario.wait), len(plans[0].scenario.alpha)
    regime = np.stack([d.regime for d in datas]).reshape(shape + (n_d, n_a))
    tasks, rows = break_even_tasks(plan, regime)
    values = run(break_even_task, tasks, valid=lambda v: v.shape == (6,), what="break-evens")
    for tag, v in values.items():
        rows.append(tuple(tag) + (float(v[0]), float(v[1]), float(v[2]), int(v[3]),
                                  int(v[4]), METHODS[int(v[5])]))
    simulation = simulate_points(plan, datas, cache, n_jobs) if plan.simulations else None
    return study_data(plan, datas, sorted(rows, key=lambda r: (r[0], r[2], r[3], r[1])),
                      simulation, cube)


@dataclass(frozen=True, eq=False)
class GridOptima:
    """The grid optima (eq. 24) of one point's sweep, in the fields the study reads of an
    optimize result (no boundaries: the sweep locates none)."""

    wait: np.ndarray
    alpha: np.ndarray
    J_star: np.ndarray
    policy: np.ndarray
    regime: np.ndarray
    regime_names: dict
    boundaries: dict

    @property
    def n_sensors(self) -> int:
        return 2


def on_system(systems: tuple, point: int, *args) -> np.ndarray:
    """A sweep slice of one study point (:func:`~.sweep.slice_task`)."""
    from .sweep import slice_task

    return slice_task(systems[point], *args)


def sweep_points(plan: StudyPlan, cache, n_jobs: int, backend, progress, notice):
    """The p-q sweep of every point (the sweep's own slice tasks and keys, one run of the
    engine) and its grid optima: (J (*shape, n_D, n_alpha, n_p, n_q), [GridOptima])."""
    from ..bound.solve import grid_optimum, ready
    from ..policy.box import policy_from_box
    from ..policy.regimes import regime_names, sweep_regimes
    from .keys import sweep_slice_keys

    first = plan.plans[0].scenario
    wait, alpha = np.asarray(first.wait, np.int64), np.asarray(first.alpha, float)
    p, q = np.asarray(first.p, float), np.asarray(first.q, float)
    cube = np.full((len(plan.points), len(wait), len(alpha), len(p), len(q)), np.nan)
    tasks, seen = [], {}
    for j, (_, sc) in enumerate(plan.points):
        pairs = [(i, k) for i in range(len(wait)) for k in range(len(alpha))]
        keys = sweep_slice_keys(sc, [(wait[i], alpha[k]) for i, k in pairs])
        for (i, k), key in zip(pairs, keys):
            seen.setdefault(key, []).append((j, i, k))
            if len(seen[key]) == 1:
                tasks.append(Task(key, key, (j, int(wait[i]), float(alpha[k]), p, q, sc.tol,
                                             sc.max_iter)))

    def keep(key, value):
        for j, i, k in seen[key]:
            cube[j, i, k] = value

    run_tasks(on_system, tasks, cache=cache, n_jobs=n_jobs, backend=backend,
              setup=lambda: tuple(ready(sc.system(), notice) for _, sc in plan.points),
              valid=lambda v: v.shape == (len(p), len(q)), progress=progress,
              what="slices", whose="this study", keep=keep)
    datas = []
    names = regime_names(2, first.names())
    for j in range(len(plan.points)):
        opt = np.array([[grid_optimum(cube[j, i, k], p, q) for k in range(len(alpha))]
                        for i in range(len(wait))]).reshape(len(wait), len(alpha), 3)
        datas.append(GridOptima(
            wait, alpha, opt[..., 2], policy_from_box(opt[..., :2], 2),
            sweep_regimes(opt[..., 0], opt[..., 1]), names,
            {k: np.zeros(0) for k in ("wait", "alpha", "regime_below", "regime_above",
                                      "method")}))
    return cube.reshape(plan.shape + cube.shape[1:]), datas


def simulate_points(plan: StudyPlan, datas, cache, n_jobs: int) -> dict:
    """The Monte Carlo of the optimal policy at every point (its P* from the point's
    optimum where the study holds (simulation.wait, simulation.alpha)), summarised
    (:data:`SIMULATION_KEYS`, each of shape ``plan.shape``)."""
    from ..simulation.montecarlo import policy_summaries
    from .simulate import run_simulation

    out = {k: np.full(len(plan.points), np.nan) for k in SIMULATION_KEYS}
    for j, (sp, data) in enumerate(zip(plan.simulations, datas)):
        sim = sp.scenario.simulation
        held = (np.any(data.wait == sim.wait) and
                np.any(np.abs(data.alpha - sim.alpha) <= 1e-9))
        if held:
            sp = replace(sp, optimize=data)
        row = policy_summaries(*_flown(run_simulation(sp, cache=cache, n_jobs=n_jobs)))[0]
        for k in SIMULATION_KEYS:
            out[k][j] = row[k]
    sim = plan.simulations[0].scenario.simulation
    shaped = {k: v.reshape(plan.shape) for k, v in out.items()}
    return {"runs": int(sim.runs), "seed": int(sim.seed), "alpha": float(sim.alpha),
            "wait": int(sim.wait), **shaped}


def _flown(data):
    return data.time, data.policies


def study_data(plan: StudyPlan, datas, rows: list, simulation: dict | None,
               cube: np.ndarray | None = None) -> StudyData:
    """The :class:`StudyData` of the points' optima, the break-even rows, the Monte Carlo
    and (``sweep``) the p-q cube of every point, with the provenance of a result not yet
    written."""
    shape, study = plan.shape, plan.scenario.study
    n = datas[0].n_sensors
    n_d, n_a = len(datas[0].wait), len(datas[0].alpha)
    if plan.paired:
        values = {p.path: np.array([v[j] for v, _ in plan.points], float)
                  for j, p in enumerate(study)}
    else:
        values = {p.path: np.array(p.values, float) for p in study}
    bounds = [(j, int(w), float(a), int(rb), int(ra), str(m)) for j, d in enumerate(datas)
              for w, a, rb, ra, m in zip(d.boundaries["wait"], d.boundaries["alpha"],
                                         d.boundaries["regime_below"],
                                         d.boundaries["regime_above"],
                                         d.boundaries["method"])]
    first = plans_attrs(plan)
    return StudyData(
        info=result_info(plan.scenario, "study"), parameters=tuple(p.path for p in study),
        values=values, scale={p.path: bool(p.scale) for p in study}, paired=plan.paired,
        wait=np.asarray(datas[0].wait, np.int64), alpha=np.asarray(datas[0].alpha, float),
        J_star=np.stack([d.J_star for d in datas]).reshape(shape + (n_d, n_a)),
        policy=np.stack([d.policy for d in datas]).reshape(shape + (n_d, n_a, n, n)),
        regime=np.stack([d.regime for d in datas]).reshape(shape + (n_d, n_a)),
        boundaries=_columns(bounds, ("point", "wait", "alpha", "regime_below",
                                     "regime_above", "method")),
        break_even=_columns(rows, BREAK_EVEN_FIELDS),
        regime_names=dict(datas[0].regime_names), attrs=first, simulation=simulation,
        J=cube, p=None if cube is None else np.asarray(plan.plans[0].scenario.p, float),
        q=None if cube is None else np.asarray(plan.plans[0].scenario.q, float))


def _columns(rows: list, fields: tuple[str, ...]) -> dict:
    cols = list(zip(*rows)) if rows else [()] * len(fields)
    out = {}
    for name, col in zip(fields, cols):
        if name == "method":
            out[name] = np.array(col, dtype=str)
        elif name in ("point", "parameter", "wait", "regime_below", "regime_above"):
            out[name] = np.array(col, dtype=np.int64)
        else:
            out[name] = np.array(col, dtype=float)
    return out


def plans_attrs(plan: StudyPlan) -> dict:
    """Attributes of ``/study``: how the optima and the break-even values were found."""
    from .optimize import optimize_attrs

    attrs = {k: v for k, v in optimize_attrs(plan.plans[0]).items()
             if k not in ("description", "coordinates")}
    attrs.update(
        description=("a design study: the optimal switching policy P* minimising J_est "
                     "(eq. 22) at every (D, alpha) of every study point (optimize's "
                     "search), its regime, the regime boundaries in alpha per point, and "
                     "per parameter the break-even value where the regime changes between "
                     "two of its values"),
        break_even_rule=("S1 only <-> mixed (mixed <-> S2 only, mixed <-> periodic): the "
                         "root in the parameter of the KKT multiplier, e.g. min_q "
                         "dJ/dp(0+, q) (exact derivatives, Brent's method to "
                         f"{ROOT_XTOL:g}; method derivative); a jump between two fixed "
                         "policies (all-S1, all-S2, periodic): the root of the gap of their "
                         "J (method crossing); each certified by the regime at value -+ "
                         f"{CERT_STEP:g}; any other change, or an "
                         "uncertified root: bisection on the regime to "
                         f"{CERT_STEP:g} (method bisection); between two integer values: "
                         "the bracket (method grid, value NaN)"),
        cert_step=CERT_STEP, points=int(math.prod(plan.shape)),
        optimum=("the p-q grid's (eq. 24) of every point's sweep" if plan.sweep else
                 "optimize's search"))
    return attrs
