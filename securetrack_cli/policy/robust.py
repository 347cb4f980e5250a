"""Robust policies when alpha is only known to lie in an interval [LOW, HIGH].

Two answers, both for one camera wait D and the two-sensor chain of eq. (5):

* Worst case: min over (p, q) of max over alpha in [LOW, HIGH] of J(p, q, alpha). For a
  fixed policy J_est is non-decreasing in alpha (more jamming never helps the filter:
  a jammed GPS is a GPS measurement replaced by none, and eq. (22)'s map is monotone), so
  the inner max is at HIGH and the worst-case policy is the optimum at HIGH.
  :func:`worst_case` relies on that and checks it on an alpha grid over the interval.
* Minimax regret: the policy minimising
      R(p, q) = max over alpha in [LOW, HIGH] of J(p, q, alpha) / J*(alpha) - 1,
  over continuous alpha, with J*(alpha) the optimal cost at that alpha (eq. 24 without the
  grid). Solved as a semi-infinite programme by the exchange method: minimise the regret
  over a finite alpha set S (start: an alpha grid; a coarse policy grid, then Nelder-Mead
  and SLSQP on the epigraph form), find the continuous inner max of the answer (grid plus
  bounded scalar maximisation around the best grid alphas), add that alpha to S, repeat
  until the continuous regret exceeds the one over S by less than ``gap_rtol``.

Inputs are callables, so the module has no idea of the scenario (pure numerics, no I/O):
``J(p, q, alpha) -> array`` vectorised over arrays p, q (+inf where the bound diverges, NaN
at p = q = 0), e.g. :func:`two_sensor_j`; ``optimum(alpha) -> (p*, q*, J*)``, by default
:class:`OptimalCost` (a coarse grid plus bounded Nelder-Mead, to ~1e-9 relative), which
optimize.py's optimizer can replace (any callable with that signature).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy import optimize as _opt

JFunction = Callable[[np.ndarray, np.ndarray, float], np.ndarray]
Optimum = Callable[[float], tuple[float, float, float]]

#: Points per coordinate of the coarse policy grids.
POLICY_GRID_POINTS = 21
#: Alphas of the starting set S over [LOW, HIGH].
ALPHA_POINTS = 21
#: Relative accuracy asked of J* (and of the regret's local refinements).
RTOL = 1e-9
#: Stop the exchange method when continuous regret - regret over S < GAP_RTOL (1 + regret).
GAP_RTOL = 1e-7
#: At most this many alphas are added by the exchange method.
MAX_EXCHANGES = 8
#: Stand-in for +inf / NaN inside the local optimizers (they need finite values).
_BIG = 1e30


def two_sensor_j(problem, wait: int, tol: float = 1e-10, max_iter: int = 100_000) -> JFunction:
    """J(p, q, alpha) = J_est of eq. (22) for the paper's two-sensor chain at wait D
    (:func:`securetrack_cli.bound.solve.j_est_points`; ``problem``: a two-sensor System)."""
    from ..bound import solve as bound

    def j(p, q, alpha):
        p = np.asarray(p, dtype=float)
        q = np.asarray(q, dtype=float)
        return bound.j_est_points(problem, int(wait), float(alpha), p, q, tol, max_iter)

    return j


def _finite(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, _BIG)


def policy_grid(n: int = POLICY_GRID_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """The n x n policy grid on [0, 1]^2 without p = q = 0, flattened: (p, q) each (n^2 - 1,)."""
    ax = np.linspace(0.0, 1.0, n)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    keep = (pp + qq) > 0
    return pp[keep], qq[keep]


# --------------------------------------------------------------------------- J*(alpha)


@dataclass
class OptimalCost:
    """J*(alpha) = min over (p, q) of J(p, q, alpha) at any alpha, memoised.

    A coarse ``points`` x ``points`` grid, then bounded Nelder-Mead from its best
    ``starts`` points (x and f tolerances ~ ``rtol``); the best of all. Calling it returns
    (p*, q*, J*). :meth:`improve` lowers a stored J* when some other search found a lower J
    at the same alpha (so J / J* - 1 >= 0 holds for every policy ever evaluated).
    """

    j: JFunction
    points: int = POLICY_GRID_POINTS
    starts: int = 3
    rtol: float = RTOL
    memo: dict = field(default_factory=dict)

    def __call__(self, alpha: float) -> tuple[float, float, float]:
        alpha = float(alpha)
        if alpha in self.memo:
            return self.memo[alpha]
        pg, qg = policy_grid(self.points)
        jg = _finite(self.j(pg, qg, alpha))
        best = (float(pg[np.argmin(jg)]), float(qg[np.argmin(jg)]), float(np.min(jg)))
        order = np.argsort(jg, kind="stable")[:self.starts]

        def f(x):
            return float(_finite(self.j(np.array([x[0]]), np.array([x[1]]), alpha))[0])

        for i in order:
            if jg[i] >= _BIG:
                continue
            res = _opt.minimize(f, np.array([pg[i], qg[i]]), method="Nelder-Mead",
                                bounds=[(0.0, 1.0), (0.0, 1.0)],
                                options=dict(xatol=1e-10, fatol=self.rtol * 0.1 * jg[i],
                                             maxfev=600, initial_simplex=_simplex(pg[i], qg[i],
                                                                                   0.5 / (self.points - 1))))
            if res.fun < best[2]:
                best = (float(np.clip(res.x[0], 0, 1)), float(np.clip(res.x[1], 0, 1)),
                        float(res.fun))
        if best[2] >= _BIG:
            best = (float("nan"), float("nan"), float("inf"))
        else:
            best = self._tie_rule(best, alpha)
        self.memo[alpha] = best
        return best

    def _tie_rule(self, best, alpha):
        """bound.optimum's tie rule: on p = 0 J does not depend on q (take q = 1), on q = 0
        not on p (take p = 1); kept only if J does not grow by more than rtol."""
        p, q, jb = best
        alt = (0.0, 1.0) if p <= 1e-9 else (1.0, 0.0) if q <= 1e-9 else None
        if alt is not None and alt != (p, q):
            ja = float(self.j(np.array([alt[0]]), np.array([alt[1]]), alpha)[0])
            if np.isfinite(ja) and ja <= jb * (1.0 + self.rtol):
                return (alt[0], alt[1], min(ja, jb))
        return best

    def improve(self, alpha: float, p: float, q: float, j: float) -> None:
        alpha = float(alpha)
        if alpha in self.memo and np.isfinite(j) and j < self.memo[alpha][2]:
            self.memo[alpha] = (float(p), float(q), float(j))


def _simplex(p: float, q: float, h: float) -> np.ndarray:
    """A small simplex around (p, q) kept inside the box."""
    pts = np.array([[p, q], [p + h, q], [p, q + h]])
    pts[1, 0] = p - h if p + h > 1 else p + h
    pts[2, 1] = q - h if q + h > 1 else q + h
    return np.clip(pts, 0.0, 1.0)


# --------------------------------------------------------------------------- worst case


@dataclass(frozen=True)
class WorstCase:
    """The worst-case policy over [low, high]: (p, q) = optimum at high, J_worst its worst
    J; ``alphas`` / ``J`` its J over the check grid; ``monotone_violation``: the largest
    relative decrease of J between consecutive grid alphas (0 if J is non-decreasing)."""

    p: float
    q: float
    J_worst: float
    alphas: np.ndarray
    J: np.ndarray
    monotone_violation: float


def worst_case(j: JFunction, low: float, high: float, optimum: Optimum | None = None,
               n_alpha: int = ALPHA_POINTS) -> WorstCase:
    """min over policies of max over alpha in [low, high] of J: the optimum at ``high``,
    since J is non-decreasing in alpha; the property is checked on ``n_alpha`` alphas and
    the check's worst J is returned as J_worst (= J*(high) when it holds)."""
    _check_interval(low, high)
    optimum = optimum or OptimalCost(j)
    p, q, jh = optimum(high)
    alphas = np.linspace(low, high, n_alpha if high > low else 1)
    if not np.isfinite(jh):
        return WorstCase(p, q, float("inf"), alphas, np.full(alphas.size, np.inf), 0.0)
    jj = np.array([float(j(np.array([p]), np.array([q]), a)[0]) for a in alphas])
    with np.errstate(invalid="ignore"):
        drops = (jj[:-1] - jj[1:]) / np.abs(jj[:-1])
    violation = float(max(0.0, np.nanmax(drops))) if drops.size else 0.0
    return WorstCase(p, q, float(max(jh, np.max(jj))), alphas, jj, violation)


# --------------------------------------------------------------------------- minimax regret


@dataclass(frozen=True)
class RobustPolicy:
    """The minimax-regret policy over [low, high]: (p, q); ``regret`` = max over alpha of
    J(p, q, alpha) / J*(alpha) - 1 (continuous alpha); ``alpha_worst`` where that max is;
    ``alphas`` the final exchange set S with ``J_star`` there; ``regret_set`` the regret
    over S; ``evaluations`` the J points evaluated."""

    p: float
    q: float
    regret: float
    alpha_worst: float
    alphas: np.ndarray
    J_star: np.ndarray
    regret_set: float
    evaluations: int


class _Counted:
    def __init__(self, j: JFunction):
        self.j, self.n = j, 0

    def __call__(self, p, q, alpha):
        p = np.asarray(p, dtype=float)
        self.n += p.size
        return self.j(p, q, alpha)


def regret_curve(j: JFunction, optimum: Optimum, p: float, q: float,
                 alphas: np.ndarray) -> np.ndarray:
    """J(p, q, alpha) / J*(alpha) - 1 at each alpha (+inf where J diverges)."""
    out = np.empty(len(alphas))
    for i, a in enumerate(alphas):
        js = optimum(a)[2]
        ja = float(j(np.array([p]), np.array([q]), a)[0])
        out[i] = ja / js - 1.0 if np.isfinite(ja) and np.isfinite(js) else np.inf
    return out


def max_regret(j: JFunction, optimum: Optimum, p: float, q: float, low: float, high: float,
               n_alpha: int = ALPHA_POINTS, refine: int = 3) -> tuple[float, float]:
    """max over continuous alpha in [low, high] of J(p, q, alpha) / J*(alpha) - 1 and its
    arg max: an alpha grid, then bounded scalar maximisation (xatol 1e-7) between the grid
    neighbours of the ``refine`` best grid alphas that are local maxima."""
    _check_interval(low, high)
    if high == low:
        return float(regret_curve(j, optimum, p, q, np.array([low]))[0]), float(low)
    grid = np.linspace(low, high, n_alpha)
    r = regret_curve(j, optimum, p, q, grid)
    best_i = int(np.argmax(r))
    best = (float(r[best_i]), float(grid[best_i]))
    if not np.isfinite(best[0]):
        return best
    peaks = [i for i in range(n_alpha)
             if (i == 0 or r[i] >= r[i - 1]) and (i == n_alpha - 1 or r[i] >= r[i + 1])]
    peaks = sorted(peaks, key=lambda i: -r[i])[:refine]
    for i in peaks:
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, n_alpha - 1)]
        res = _opt.minimize_scalar(
            lambda a: -float(regret_curve(j, optimum, p, q, np.array([a]))[0]),
            bounds=(lo, hi), method="bounded", options=dict(xatol=1e-7))
        if -res.fun > best[0]:
            best = (float(-res.fun), float(res.x))
    return best


def _minimise_over_set(j: JFunction, alphas: np.ndarray, jstar: np.ndarray,
                       starts: list[tuple[float, float]]) -> tuple[float, float, float]:
    """min over (p, q) of max over the alpha set of J / J* - 1: Nelder-Mead on the max
    from each start, then SLSQP on the epigraph form (min t s.t. J_a / J*_a - 1 <= t)."""
    def ratios(x):
        x = np.clip(x, 0.0, 1.0)
        return np.array([float(_finite(j(np.array([x[0]]), np.array([x[1]]), a))[0]) / js - 1.0
                         for a, js in zip(alphas, jstar)])

    def obj(x):
        return float(np.max(ratios(x)))

    best_x, best_f = None, np.inf
    for p0, q0 in starts:
        res = _opt.minimize(obj, np.array([p0, q0]), method="Nelder-Mead",
                            bounds=[(0.0, 1.0), (0.0, 1.0)],
                            options=dict(xatol=1e-9, fatol=1e-12, maxfev=500,
                                         initial_simplex=_simplex(p0, q0, 0.05)))
        if res.fun < best_f:
            best_x, best_f = np.clip(res.x, 0, 1), float(res.fun)
    if best_x is None or best_f >= _BIG / 2:
        return float("nan"), float("nan"), float("inf")
    z0 = np.array([best_x[0], best_x[1], best_f])
    try:
        res = _opt.minimize(lambda z: z[2], z0, method="SLSQP",
                            bounds=[(0.0, 1.0), (0.0, 1.0), (None, None)],
                            constraints=[dict(type="ineq", fun=lambda z: z[2] - ratios(z[:2]))],
                            options=dict(ftol=1e-13, maxiter=100))
        x = np.clip(res.x[:2], 0, 1)
        f = obj(x)
        if f < best_f:
            best_x, best_f = x, f
    except (ValueError, FloatingPointError):
        pass
    return float(best_x[0]), float(best_x[1]), best_f


def minimax_regret(j: JFunction, low: float, high: float, optimum: OptimalCost | Optimum | None = None,
                   n_alpha: int = ALPHA_POINTS, points: int = POLICY_GRID_POINTS,
                   starts: int = 4, gap_rtol: float = GAP_RTOL,
                   max_exchanges: int = MAX_EXCHANGES) -> RobustPolicy:
    """The minimax-regret policy over [low, high] (see the module docstring)."""
    _check_interval(low, high)
    jc = _Counted(j)
    optimum = optimum or OptimalCost(jc)
    alphas = np.linspace(low, high, n_alpha if high > low else 1)
    jstar = np.array([optimum(a)[2] for a in alphas])
    if not np.all(np.isfinite(jstar)):
        bad = alphas[~np.isfinite(jstar)][0]
        raise ValueError(f"no policy has a finite J at alpha = {bad:g}: no regret exists")
    pg, qg = policy_grid(points)
    table = np.stack([_finite(jc(pg, qg, a)) for a in alphas], axis=1)   # (policies, alphas)
    # lower J* where the grid found better (the optimizer's answer is then not the optimum)
    for k, a in enumerate(alphas):
        i = int(np.argmin(table[:, k]))
        if table[i, k] < jstar[k]:
            jstar[k] = table[i, k]
            if isinstance(optimum, OptimalCost):
                optimum.improve(a, pg[i], qg[i], table[i, k])
    grid_regret = np.max(table / jstar - 1.0, axis=1)
    order = np.argsort(grid_regret, kind="stable")[:starts]
    start_pts = [(float(pg[i]), float(qg[i])) for i in order]
    p = q = float("nan")
    r_set = r_cont = alpha_worst = float("inf")
    for _ in range(max_exchanges + 1):
        p, q, r_set = _minimise_over_set(jc, alphas, jstar, start_pts)
        if not np.isfinite(r_set):
            break
        r_cont, alpha_worst = max_regret(jc, optimum, p, q, low, high, max(n_alpha, 2))
        if r_cont - r_set <= gap_rtol * (1.0 + r_set) or alpha_worst in alphas:
            break
        alphas = np.append(alphas, alpha_worst)
        jstar = np.append(jstar, optimum(alpha_worst)[2])
        start_pts = [(p, q)] + start_pts[:starts - 1]
    return RobustPolicy(p=p, q=q, regret=float(max(r_cont, r_set)), alpha_worst=float(alpha_worst),
                        alphas=alphas, J_star=jstar, regret_set=float(r_set), evaluations=jc.n)


def _check_interval(low: float, high: float) -> None:
    if not (0.0 <= low <= high <= 1.0):
        raise ValueError(f"need 0 <= LOW <= HIGH <= 1, got [{low:g}, {high:g}]")
