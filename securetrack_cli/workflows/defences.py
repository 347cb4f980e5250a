"""Defences for an unknown or changing alpha, from a scenario: the robust policies (worst
case, minimax regret) and the adaptive policy's table and sampler.

The numerics live in :mod:`securetrack_cli.policy.robust` and
:mod:`securetrack_cli.policy.adaptive` (no I/O); this module reads scenarios and sweep
files and calls them, like :mod:`securetrack_cli.workflows.sweep` does for the bound.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..errors import UserError
from ..policy import adaptive, robust


def parse_interval(text: str, option: str = "--robust") -> tuple[float, float]:
    """'LOW:HIGH' -> (LOW, HIGH) with 0 <= LOW <= HIGH <= 1 (UserError otherwise)."""
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserError(f"{option} {text!r}: expected LOW:HIGH, e.g. 0.1:0.85") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high <= 1.0):
        raise UserError(f"{option} {text!r}: need 0 <= LOW <= HIGH <= 1")
    return low, high


def scenario_interval(scenario, option: str | None) -> tuple[float, float] | None:
    """The robust interval: ``--robust`` if given, else ``simulation.robust`` (or None)."""
    if option is not None:
        return parse_interval(option)
    return scenario.simulation.robust


def j_function(scenario, wait: int) -> robust.JFunction:
    """J(p, q, alpha) of the scenario at D = wait (eq. 22, the scenario's solver settings,
    tolerance at most 1e-10 for the refinements)."""
    return robust.two_sensor_j(scenario.system(), int(wait), min(float(scenario.tol), 1e-10),
                               int(scenario.max_iter))


def robust_policy(scenario, wait: int, low: float, high: float,
                  optimum: robust.Optimum | None = None) -> robust.RobustPolicy:
    """The minimax-regret policy of the scenario over [low, high] at D = wait."""
    j = j_function(scenario, wait)
    try:
        return robust.minimax_regret(j, low, high, optimum=optimum or robust.OptimalCost(j))
    except ValueError as exc:
        raise UserError(f"robust policy for alpha in [{low:g}, {high:g}], D = {wait}: {exc}") from None


def adaptive_table(scenario, wait: int, sweep=None,
                   slice_optimum: Callable | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The adaptive policy's table alpha -> (p*, q*) at D = wait: from a sweep file's
    optimum along its alpha axis (``sweep``: store.SweepData of the same physics), else
    ``slice_optimum(alpha) -> (p*, q*, J*)`` on the scenario's alpha axis (the CLI passes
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
        rows = np.array([slice_optimum(float(a))[:2] for a in alpha], dtype=float).reshape(-1, 2)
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
    the worst case's ties go to the largest p + q, then q, as the sweep's optima."""
    from ..bound.solve import optimum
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
    ka = int(np.argmax(ratio[:, ip, iq]))
    worst = jj.max(axis=0)
    # the sweep's tie rule (bound.solve.optimum): J(p, 0) does not depend on p, nor
    # J(0, q) on q, so a grid's rounding must not pick the policy among them
    wp, wq, wj = optimum(np.where(np.isinf(worst), np.inf, worst), sweep.p, sweep.q)
    return ((float(sweep.p[ip]), float(sweep.q[iq]), float(reg[ip, iq]), float(alpha[sel][ka])),
            (float(wp), float(wq), float(wj)))


def compute_robust(scenario, low: float, high: float, sweep=None,
                   log: Callable[[str], None] = print,
                   optimum_for: Callable | None = None) -> dict:
    """For every D of the scenario (of the sweep with ``sweep``), the minimax-regret and the
    worst-case policy over [low, high]: dict(wait, robust, worst_case, curves), the
    arguments of store.write_robust. With a sweep the answer is the grid's (its policies
    and alphas); without, continuous (robust.minimax_regret). ``optimum_for(wait, j)``:
    J*(alpha) provider per D (default robust.OptimalCost(j); optimize.py's can go here)."""
    waits = np.asarray(sweep.wait if sweep is not None else scenario.wait, dtype=np.int64)
    rob = {k: np.empty(len(waits)) for k in ("p", "q", "regret", "alpha_worst")}
    wc = {k: np.empty(len(waits)) for k in ("p", "q", "J_worst")}
    curves = []
    for i, d in enumerate(waits):
        if sweep is not None:
            (rp, rq, rr, ra), (wp, wq, wj) = robust_from_sweep(sweep, i, low, high)
            alpha = np.asarray(sweep.alpha, float)
            sel = (alpha >= low - 1e-12) & (alpha <= high + 1e-12)
            ip, iq = np.argmin(np.abs(sweep.p - rp)), np.argmin(np.abs(sweep.q - rq))
            jp, jq = np.argmin(np.abs(sweep.p - wp)), np.argmin(np.abs(sweep.q - wq))
            curves.append((alpha[sel], np.asarray(sweep.J_star[i], float)[sel],
                           np.asarray(sweep.J[i][:, ip, iq], float)[sel],
                           np.asarray(sweep.J[i][:, jp, jq], float)[sel]))
        else:
            j = j_function(scenario, int(d))
            opt = optimum_for(int(d), j) if optimum_for is not None else robust.OptimalCost(j)
            res = robust_policy(scenario, int(d), low, high, optimum=opt)
            w = robust.worst_case(j, low, high, optimum=opt)
            if w.monotone_violation > 1e-8:
                log(f"warning: D = {d}: J decreases in alpha by {w.monotone_violation:.1e} "
                    "(relative) somewhere in the interval; J_worst is the largest J found")
            rp, rq, rr, ra = res.p, res.q, res.regret, res.alpha_worst
            wp, wq, wj = w.p, w.q, w.J_worst
            order = np.argsort(res.alphas)
            al = res.alphas[order]
            curves.append((al, res.J_star[order],
                           np.array([float(j(np.array([rp]), np.array([rq]), a)[0]) for a in al]),
                           np.array([float(j(np.array([wp]), np.array([wq]), a)[0]) for a in al])))
        for k, v in zip(("p", "q", "regret", "alpha_worst"), (rp, rq, rr, ra)):
            rob[k][i] = v
        for k, v in zip(("p", "q", "J_worst"), (wp, wq, wj)):
            wc[k][i] = v
    n = max(len(c[0]) for c in curves)
    pad = [np.concatenate([np.asarray(x, float), np.full(n - len(x), np.nan)])
           for c in curves for x in c]   # per D: alpha, J*, J_robust, J_worst (NaN-padded)
    cv = {name: np.stack(pad[k::4]) for k, name in
          enumerate(("alpha", "J_star", "J_robust", "J_worst_case"))}
    return dict(wait=waits, robust=rob, worst_case=wc, curves=cv)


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


def robust_data(scenario, low: float, high: float, sweep=None,
                log: Callable[[str], None] | None = None):
    """``optimize --robust LOW:HIGH``: :func:`compute_robust` as a
    :class:`~securetrack_cli.store.robust.RobustData`. Without a sweep, J*(alpha) at any
    alpha of the interval comes from the optimiser (eq. 24 past the grid); with one, the
    answer is the sweep grid's."""
    from ..store.common import result_info
    from ..store.robust import RobustData
    from .optimize import evaluator_for

    optimum_for = None
    if sweep is None:
        ev = evaluator_for(scenario)

        def optimum_for(d, j):
            def at(a):
                o = ev.optimum(d, a)
                return float(o.x[0]), float(o.x[1]), float(o.J)
            return at

    res = compute_robust(scenario, low, high, sweep, log=log or (lambda line: None),
                         optimum_for=optimum_for)
    rob, wc = res["robust"], res["worst_case"]
    return RobustData(info=result_info(scenario, "optimize"), wait=res["wait"], low=float(low),
                      high=float(high), p=rob["p"], q=rob["q"], regret=rob["regret"],
                      alpha_worst=rob["alpha_worst"], worst_p=wc["p"], worst_q=wc["q"],
                      J_worst=wc["J_worst"], curves=res["curves"])
