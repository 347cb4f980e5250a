"""``securetrack game``: the game between the UAV's (p, q) policy and the strategic
jammer of ``attack.strategic``, in both orders, at every D and budget of the scenario, as
the :class:`~securetrack_cli.data.game.GameData` ``/game`` holds.

:func:`plan_game` checks everything first (one line, before any work); :func:`run_game`
runs one keyed, cached task per (budget, D) (:func:`~.tasks.run_tasks`), each
:func:`~securetrack_cli.policy.game.solve_game` on the bound's oracle.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..data.game import GameData
from ..data.provenance import result_info
from ..errors import UserError
from ..policy.game import (GAME_VERSION, SADDLE_RTOL, BoundOracle, Family, GameResult,
                           solve_game)
from ..policy.search import REFINE_TOL
from ..scenario.reader import Reader
from ..scenario.sections import budget_axis
from .keys import game_key
from .options import spelled
from .tasks import Progress, Task, as_progress, run_tasks


@dataclass(frozen=True, eq=False)
class GamePlan:
    """What one ``game`` computes, checked: the scenario (its ``attack.strategic`` with
    the budgets to play) and whether the budgets are a sweep."""

    scenario: object
    budget_sweep: bool

    @property
    def jammer(self):
        return self.scenario.strategic


def parse_budget(text: str, flags: bool = True):
    """``--budget B`` or ``LOW:HIGH:STEP`` (a budget sweep): the budget axis, checked as
    the key attack.strategic.budget is, and whether it is a sweep."""
    name = spelled("budget", flags)
    parts = str(text).split(":")
    r = Reader("")
    if len(parts) == 1:
        return budget_axis(r, r.number(_float(parts[0], name), name), name), False
    if len(parts) != 3:
        raise UserError(f"{name}: must be B or LOW:HIGH:STEP, got {text!r}")
    lo, hi, step = (_float(p, name) for p in parts)
    return budget_axis(r, {"start": lo, "stop": hi, "step": step}, name), True


def _float(text: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UserError(f"{name}: must be B or LOW:HIGH:STEP (numbers), got "
                        f"{text!r}") from None


def plan_game(scenario, budget=None, flags: bool = False) -> GamePlan:
    """Refuse, before any computing, what ``game`` cannot mean for this scenario (no
    strategic jammer and no ``budget``, other than two selectable sensors, no sensor the
    jammer can touch): UserError naming the options as the command line spells them with
    ``flags``. ``budget``: '--budget' text (B or LOW:HIGH:STEP), a number or a list of
    numbers (a sweep), replacing the scenario's budgets."""
    from ..scenario.scenario import StrategicConfig

    system = scenario.system()
    names = ", ".join(system.sensors[i].name for i in system.selectable)
    if system.n_selectable != 2:
        raise UserError(f"game: the game's policy is a (p, q) policy of two selectable "
                        f"sensors; this scenario has {system.n_selectable} ({names})")
    if all(s.jam == "none" for s in system.sensors):
        raise UserError("game: no sensor of this scenario can be jammed (every jam is "
                        "none): the jammer has no move")
    jammer = scenario.strategic
    swept = jammer is not None and len(jammer.budget) > 1
    if budget is not None:
        if isinstance(budget, str):
            axis, swept = parse_budget(budget, flags)
        else:
            values = [budget] if np.ndim(budget) == 0 else list(budget)
            axis = budget_axis(Reader(""), [float(v) for v in values]
                               if len(values) > 1 else float(values[0]),
                               spelled("budget", flags))
            swept = np.ndim(budget) > 0
        jammer = (dataclasses.replace(jammer, budget=axis) if jammer is not None
                  else StrategicConfig(budget=axis))
    if jammer is None:
        raise UserError(f"game: the scenario has no attack.strategic; give the jammer's "
                        f"budget ({spelled('budget', flags)} B) or write the section")
    return GamePlan(dataclasses.replace(scenario, strategic=jammer), bool(swept))


def _family(jammer, budget: float) -> Family:
    corr = tuple(jammer.correlation) if jammer.correlation is not None else (0.0, 0.0)
    return Family(float(budget), jammer.family == "bursty", corr, float(jammer.cost or 0.0))


def game_task(system, wait: int, budget: float, bursty: bool, low: float, high: float,
              cost: float, tol: float, max_iter: int) -> np.ndarray:
    """The game at one (budget, D), packed (:meth:`GameResult.pack`)."""
    fam = Family(float(budget), bool(bursty), (float(low), float(high)), float(cost))
    return solve_game(BoundOracle(system, wait, bursty, tol, max_iter), fam).pack()


def _ready(scenario, bursty: bool, notice):
    """The scenario's system, with the kernels of the laws the jammer may choose compiled
    (or loaded) here, once."""
    from ..bound.solve import ready

    system = scenario.system()
    oracle = BoundOracle(system, 0, bursty, 1e-9, 1)
    for law in ((False, True) if bursty else (False,)):
        ready(oracle.at(np.array([0.5, 0.5]), bursty=law), notice, derivatives=True)
    return system


def run_game(plan: GamePlan, cache=None, n_jobs: int = 1,
             progress: "Progress | Callable[[int, int], None] | None" = None,
             backend: str | None = None,
             notice: Callable[[str], None] | None = None) -> GameData:
    """The game at every (budget, D) of ``plan`` (:func:`plan_game`), one cached task
    each, as :class:`GameData` with the provenance of a result not yet written."""
    scenario, jammer = plan.scenario, plan.jammer
    tol, max_iter = min(float(scenario.tol), REFINE_TOL), int(scenario.max_iter)
    bursty = jammer.family == "bursty"
    corr = tuple(jammer.correlation) if jammer.correlation is not None else (0.0, 0.0)
    cost = float(jammer.cost or 0.0)
    tasks = [Task((b, i), game_key(scenario, d, budget, jammer.family, corr, cost),
                  (int(d), float(budget), bursty, corr[0], corr[1], cost, tol, max_iter))
             for b, budget in enumerate(jammer.budget) for i, d in enumerate(scenario.wait)]
    found = run_tasks(game_task, tasks, cache=cache, n_jobs=n_jobs, backend=backend,
                      setup=lambda: _ready(scenario, bursty, notice),
                      valid=GameResult.valid, progress=as_progress(progress),
                      whose="this game")
    results = [[GameResult.unpack(found[b, i]) for i in range(len(scenario.wait))]
               for b in range(len(jammer.budget))]
    return game_data(plan, results)


def game_data(plan: GamePlan, results: list[list[GameResult]]) -> GameData:
    """The :class:`GameData` of the results [budget][D]."""
    scenario, jammer = plan.scenario, plan.jammer

    def stack(f, dtype=float):
        return np.array([[f(r) for r in row] for row in results], dtype=dtype)

    n_a = max(r.map_alpha.size for row in results for r in row)
    map_alpha = np.array([row[0].map_alpha for row in results]).reshape(len(results), n_a)
    corr = np.asarray(jammer.correlation if jammer.correlation is not None else (0.0, 0.0),
                      float)
    return GameData(
        info=result_info(scenario, "game"), wait=np.asarray(scenario.wait, np.int64),
        budget=np.asarray(jammer.budget, float), budget_sweep=plan.budget_sweep,
        family=jammer.family, correlation=corr, cost=float(jammer.cost or 0.0),
        V_lead=stack(lambda r: r.V_lead), V_follow=stack(lambda r: r.V_follow),
        saddle=stack(lambda r: r.saddle, bool), policy=stack(lambda r: r.policy),
        alpha_best=stack(lambda r: r.response.s[0]),
        correlation_best=stack(lambda r: r.response.s[1]),
        derivative=stack(lambda r: r.response.derivative),
        certified=stack(lambda r: r.response.certified, bool),
        follower_policy=stack(lambda r: r.follower_policy),
        follower_alpha=stack(lambda r: r.follower_law[0]),
        follower_correlation=stack(lambda r: r.follower_law[1]),
        iid_policy=stack(lambda r: r.iid_policy), J_iid_policy=stack(lambda r: r.J_iid_policy),
        map_alpha=map_alpha, map_correlation=results[0][0].map_correlation,
        map_J=stack(lambda r: r.map_J),
        attrs={"description": ("the game between the (p, q) policy and a strategic jammer "
                               "choosing its jam rate alpha <= budget (and, bursty, its "
                               "burst correlation): V_lead = min_(p,q) max_jammer, V_follow "
                               "= max_jammer min_(p,q) of J_est - cost alpha (eq. 22)"),
               "game_version": GAME_VERSION, "saddle_rtol": SADDLE_RTOL,
               "tol": min(float(scenario.tol), REFINE_TOL),
               "max_iter": int(scenario.max_iter)})
