"""Defences for an unknown or changing alpha, from a scenario: the robust policies (worst
case, minimax regret) and the adaptive policy's table and sampler.

The numerics live in :mod:`securetrack_cli.policy.robust` and
:mod:`securetrack_cli.policy.adaptive` (no I/O); this module reads scenarios and sweep
files and calls them, like :mod:`securetrack_cli.workflows.sweep` does for the bound.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..data.optimize import RobustData
from ..errors import UserError
from ..model.chain import free_coordinates
from ..policy import adaptive, robust


#: Tags of the packed value of :func:`regret_task` (then the curves).
PACKED = ("p", "q", "regret", "alpha_worst", "worst_p", "worst_q", "J_worst",
          "monotone_violation")


class NoRegret(ValueError):
    """Some alpha of the interval has no policy of finite J at one D: no regret exists."""


def no_regret_error(exc: NoRegret, low: float, high: float) -> UserError:
    """The one line a :class:`NoRegret` of :func:`regret_task` becomes for the user."""
    return UserError(f"robust policy for alpha in [{low:g}, {high:g}], {exc}")


def regret_task(ev, wait: int, low: float, high: float) -> np.ndarray:
    """One D's robust policies over [low, high] by the evaluator ``ev`` (J*(alpha) by its
    optimizer, the descents on its exact gradient), packed: :data:`PACKED`, then the
    curves alpha, J*, J_robust, J_worst_case over the alphas searched. A
    :class:`NoRegret` (no regret exists) names D and is left to the caller."""
    bound = robust.RegretBound(ev, int(wait))
    try:
        res = robust.minimax_regret(bound, float(low), float(high))
    except ValueError as exc:
        raise NoRegret(f"D = {wait}: {exc}") from None
    w = robust.worst_case(bound, float(low), float(high), res.alphas)
    al = res.alphas
    j_robust = [float(bound.values(a, [[res.p, res.q]])[0]) for a in al]
    return np.concatenate([[res.p, res.q, res.regret, res.alpha_worst, w.p, w.q, w.J_worst,
                            w.monotone_violation], al, res.J_star, j_robust, w.J])


def valid_regret(value: np.ndarray) -> bool:
    """A usable cache entry of :func:`regret_task`."""
    n = len(PACKED)
    return value.ndim == 1 and value.size >= n and (value.size - n) % 4 == 0


def regret_tasks(scenario, waits, low: float, high: float, search: str) -> list:
    """The :func:`regret_task` of each D (tag: its index), keyed on the physics, the
    interval and the resolved ``search`` of the evaluator that runs them (each task names
    its function and check, so another phase's run can take them along)."""
    from .keys import robust_key
    from .tasks import Task

    return [Task(i, robust_key(scenario, int(d), low, high, f"optimize {search}"),
                 (int(d), float(low), float(high)), func=regret_task, valid=valid_regret)
            for i, d in enumerate(waits)]


def stored_robust(optimize, scenario, wait: int, low: float, high: float
                  ) -> tuple[float, float, float, float] | None:
    """(p, q, regret, alpha_worst) of the minimax-regret policy an optimize file holds
    (``optimize``: its OptimizeData, or None) for this interval, physics and D, or None."""
    rob = optimize.robust if optimize is not None else None
    if rob is None or (float(rob.low), float(rob.high)) != (float(low), float(high)):
        return None
    if optimize.info.physics_sha256 != scenario.physics_sha256():
        return None
    di = np.flatnonzero(np.asarray(rob.wait) == int(wait))
    if not di.size:
        return None
    i = int(di[0])
    return (float(rob.p[i]), float(rob.q[i]), float(rob.regret[i]),
            float(rob.alpha_worst[i]))


def policy_words(p: float, q: float) -> str:
    """'p = 0.3604, q = 1 (free)': a (p, q) policy with its free coordinate named (q on
    p = 0, p on q = 0, set by the tie rule of :mod:`~securetrack_cli.policy.robust`)."""
    fp, fq = free_coordinates(p, q)
    pw = f"p = {p:.4g} (free)" if fp else f"p = {p:.4f}"
    qw = f"q = {q:.4g} (free)" if fq else f"q = {q:.4f}"
    return f"{pw}, {qw}"


def adaptive_table(scenario, wait: int, sweep=None,
                   grid_optimum_at: Callable | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The adaptive policy's table alpha -> (p*, q*) at D = wait: from a sweep file's
    optimum along its alpha axis (``sweep``: store.SweepData of the same physics), else
    ``grid_optimum_at(alpha) -> (p*, q*, J*)`` on the scenario's alpha axis (the CLI passes
    the cached sweep slice). Alphas without an optimum (J infinite everywhere) are left
    out; none left is a UserError."""
    if sweep is not None:
        from ..store.common import require_physics

        path = sweep.info.path
        require_physics(sweep.info, scenario.physics_sha256(), "rerun the sweep")
        di = np.flatnonzero(sweep.wait == int(wait))
        if not di.size:
            raise UserError(f"{path}: holds no slice for D = {wait} (it has D "
                            f"{list(map(int, sweep.wait))})")
        alpha = np.asarray(sweep.alpha, float)
        p, q = sweep.p_star[di[0]], sweep.q_star[di[0]]
    else:
        alpha = np.asarray(scenario.alpha, float)
        rows = np.array([grid_optimum_at(float(a))[:2] for a in alpha], dtype=float).reshape(-1, 2)
        p, q = rows[:, 0], rows[:, 1]
    ok = np.isfinite(p) & np.isfinite(q)
    if not ok.any():
        raise UserError(f"D = {wait}: no alpha of the table has an optimal policy")
    return alpha[ok], np.asarray(p, float)[ok], np.asarray(q, float)[ok]


def make_adaptive(scenario, table: tuple[np.ndarray, np.ndarray, np.ndarray],
                  design_alpha: float) -> adaptive.AdaptivePolicy:
    """The adaptive mode sampler with the scenario's window and probe and a prior of
    min(DEFAULT_PRIOR_COUNT, window) pseudo-attempts at the design alpha."""
    sim = scenario.simulation
    window = int(sim.adaptive_window)
    prior = adaptive.Prior(float(design_alpha), min(adaptive.DEFAULT_PRIOR_COUNT, window))
    return adaptive.AdaptivePolicy(*table, window=window, probe=float(sim.adaptive_probe),
                                   prior=prior)


# --------------------------------------------------------------------------- robust file


def robust_from_sweep(sweep, wait_index: int, low: float, high: float):
    """Minimax regret and worst case on a sweep's grid only (its policies and its alphas
    in [low, high], J* = the sweep's J_star): (p, q, regret, alpha_worst), (p, q, J_worst);
    the minimax regret's free coordinate (p on q = 0, q on p = 0) is the largest of the
    grid's that tie, the worst case's ties go to the largest p + q, then q, as the sweep's
    optima."""
    from ..bound.solve import grid_optimum
    alpha = np.asarray(sweep.alpha, float)
    sel = np.flatnonzero((alpha >= low - 1e-12) & (alpha <= high + 1e-12))
    if not sel.size:
        raise UserError(f"{sweep.info.path}: no alpha of the sweep lies in [{low:g}, {high:g}]")
    jj = np.asarray(sweep.J[wait_index][sel], float)          # (n_a, n_p, n_q)
    js = np.asarray(sweep.J_star[wait_index][sel], float)
    if not np.all(np.isfinite(js)):
        raise UserError(f"{sweep.info.path}: some alpha in [{low:g}, {high:g}] has no finite "
                        "optimum: no regret exists")
    jj = np.where(np.isnan(jj), np.inf, jj)
    ratio = jj / js[:, None, None] - 1.0
    reg = ratio.max(axis=0)
    ip, iq = np.unravel_index(int(np.argmin(reg)), reg.shape)
    # the tie rule of policy.robust: on q = 0 the regret does not depend on p (take the
    # largest p of the tie), on p = 0 not on q (the largest q)
    tie = reg[ip, iq] + robust.TIE_RTOL * (1.0 + abs(reg[ip, iq]))
    if sweep.q[iq] == 0.0 and sweep.p[ip] > 0.0:
        ip = int(np.flatnonzero((reg[:, iq] <= tie) & (np.asarray(sweep.p) > 0))[-1])
    elif sweep.p[ip] == 0.0:
        iq = int(np.flatnonzero((reg[ip, :] <= tie) & (np.asarray(sweep.q) > 0))[-1])
    ka = int(np.argmax(ratio[:, ip, iq]))
    worst = jj.max(axis=0)
    # the sweep's tie rule (bound.solve.grid_optimum): J(p, 0) does not depend on p, nor
    # J(0, q) on q, so a grid's rounding must not pick the policy among them
    wp, wq, wj = grid_optimum(np.where(np.isinf(worst), np.inf, worst), sweep.p, sweep.q)
    return ((float(sweep.p[ip]), float(sweep.q[iq]), float(reg[ip, iq]), float(alpha[sel][ka])),
            (float(wp), float(wq), float(wj)))


def robust_policies(scenario, low: float, high: float, sweep=None, run=None,
                    search: str = "auto", log: Callable[[str], None] | None = None,
                    found: dict | None = None) -> RobustData:
    """For every D of the scenario (of the sweep with ``sweep``), the minimax-regret and
    the worst-case policy over [low, high] with their curves (``optimize --robust``). With
    a sweep the answer is the grid's (its policies and alphas); without, continuous: one
    :func:`regret_task` per D through ``run`` (a :func:`~.tasks.run_tasks` with its cache,
    workers and evaluator; J*(alpha) by that evaluator's optimizer, whose resolved
    ``search`` is part of the key), or their values ``found`` ({tag: value}) where another
    phase's run took the tasks of :func:`regret_tasks` along."""
    waits = np.asarray(sweep.wait if sweep is not None else scenario.wait, dtype=np.int64)
    if sweep is not None:
        rows, curves = [], []
        alpha = np.asarray(sweep.alpha, float)
        sel = (alpha >= low - 1e-12) & (alpha <= high + 1e-12)
        for i in range(len(waits)):
            (rp, rq, rr, ra), (wp, wq, wj) = robust_from_sweep(sweep, i, low, high)
            ip, iq = np.argmin(np.abs(sweep.p - rp)), np.argmin(np.abs(sweep.q - rq))
            jp, jq = np.argmin(np.abs(sweep.p - wp)), np.argmin(np.abs(sweep.q - wq))
            rows.append((rp, rq, rr, ra, wp, wq, wj))
            curves.append((alpha[sel], np.asarray(sweep.J_star[i], float)[sel],
                           np.asarray(sweep.J[i][:, ip, iq], float)[sel],
                           np.asarray(sweep.J[i][:, jp, jq], float)[sel]))
    else:
        if found is None:
            try:
                found = run(regret_task, regret_tasks(scenario, waits, low, high, search),
                            valid=valid_regret)
            except NoRegret as exc:
                raise no_regret_error(exc, low, high) from None
        rows, curves = [], []
        for i, d in enumerate(waits):
            v = found[i]
            if v[7] > 1e-8 and log is not None:
                log(f"warning: D = {d}: J decreases in alpha by {v[7]:.1e} (relative) "
                    "somewhere in the interval; J_worst is the largest J found")
            rows.append(tuple(v[:7]))
            curves.append(tuple(np.split(v[len(PACKED):], 4)))
    n = max(len(c[0]) for c in curves)
    pad = [np.concatenate([np.asarray(x, float), np.full(n - len(x), np.nan)])
           for c in curves for x in c]   # per D: alpha, J*, J_robust, J_worst (NaN-padded)
    cv = {name: np.stack(pad[k::4]) for k, name in
          enumerate(("alpha", "J_star", "J_robust", "J_worst_case"))}
    col = np.array(rows, dtype=float).reshape(len(waits), 7)
    return RobustData(wait=waits, low=float(low), high=float(high), p=col[:, 0], q=col[:, 1],
                      regret=col[:, 2], alpha_worst=col[:, 3], worst_p=col[:, 4],
                      worst_q=col[:, 5], J_worst=col[:, 6], curves=cv)


def segment_means(time: np.ndarray, trace_cov: np.ndarray, schedule, settle: float = 10.0
                  ) -> list[tuple[float, float, float, float]]:
    """Mean tr(Pi_k) over runs and the steps of each schedule segment after ``settle``
    seconds into it: [(from, to, alpha, mean), ...] (the table of docs/defences.md)."""
    ends = [s for s, _ in schedule[1:]] + [float(time[-1]) + 1e-9]
    out = []
    for (start, a), end in zip(schedule, ends):
        sel = (time >= start + settle - 1e-9) & (time < end - 1e-9)
        if not sel.any():
            sel = (time >= start - 1e-9) & (time < end - 1e-9)
        out.append((float(start), float(min(end, time[-1])), float(a),
                    float(np.mean(trace_cov[:, sel]))))
    return out
