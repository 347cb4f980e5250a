"""Robust policies when alpha is only known to lie in an interval [LOW, HIGH].

Two answers, both for one camera wait D and the two-sensor chain of eq. (5), both from the
one :class:`~securetrack_cli.policy.evaluator.PolicyEvaluator` (its optimizer gives
J*(alpha), its exact gradient dJ/dp, dJ/dq, dJ/dalpha the descents):

* Worst case: min over (p, q) of max over alpha in [LOW, HIGH] of J(p, q, alpha). For a
  fixed policy J_est is non-decreasing in alpha (more jamming never helps the filter:
  a jammed GPS is a GPS measurement replaced by none, and eq. (22)'s map is monotone), so
  the inner max is at HIGH and the worst-case policy is the optimum at HIGH.
  :func:`worst_case` relies on that and checks it on the alphas searched.
* Minimax regret: the policy minimising
      R(p, q) = max over alpha in [LOW, HIGH] of r(p, q, alpha) = J(p, q, alpha) / J*(alpha) - 1
  over continuous alpha, J*(alpha) the optimal cost (eq. 24 without the grid). Solved as
  a semi-infinite programme by the exchange method: minimise the regret over a finite
  alpha set S (the epigraph form min t s.t. r(x, alpha) <= t for alpha in S, by SLSQP on
  the exact dJ/dp, dJ/dq), find the continuous inner max of the answer, add its alpha to
  S, repeat until the continuous regret exceeds the one over S by less than ``gap_rtol``.
  The inner max is a boundary of the interval or a root of

      dr/dalpha = (dJ/dalpha J* - J dJ*/dalpha) / J*^2,   dJ*/dalpha = dJ/dalpha at the optimum

  (the envelope theorem), bracketed on an alpha grid and found by safeguarded secant steps.

Tie rule (as the optimum's, :func:`~securetrack_cli.policy.search.snap`): on q = 0 the
chain never leaves S2, so J does not depend on p (p is *free*, set to 1); on p = 0 J does
not depend on q (q free, set to 1). Among alphas whose regret ties with the max (to the
solver's noise) alpha_worst is the smallest.

Pure numerics (no I/O); calls are batched over points at one alpha: the policy grid, the
regret curve's gradients.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.chain import policy_matrix

#: Points per coordinate of the policy grid the searches start from.
POLICY_GRID_POINTS = 11
#: Alpha spacing of the grid on which J* is computed and the inner max bracketed
#: (at least 3, at most 21 alphas over the interval).
ALPHA_STEP = 0.04
MAX_ALPHA_POINTS = 21
#: Stop the exchange method when continuous regret - regret over S < GAP_RTOL (1 + regret).
GAP_RTOL = 1e-7
#: At most this many alphas are added by the exchange method.
MAX_EXCHANGES = 8
#: The inner max's root of dr/dalpha is located to this width in alpha.
ALPHA_XTOL = 1e-8
#: Regrets within this (times 1 + regret) are ties (the solver's noise).
TIE_RTOL = 1e-10
#: SLSQP's stopping level on the regret (absolute; far below GAP_RTOL) and its iterations.
SLSQP_FTOL = 1e-13
SLSQP_MAX_ITER = 60
#: Starts of the minimax-regret search (the best distinct grid policies).
STARTS = 3
#: Stand-in for +inf / NaN inside SLSQP (it needs finite values).
_BIG = 1e30


# --------------------------------------------------------------------------- the bound


class RegretBound:
    """J, its exact gradient and the optimum at one wait D for the robust searches, from a
    :class:`~securetrack_cli.policy.evaluator.PolicyEvaluator` (two sensors), memoised
    per alpha. Counts the points solved (``points``, ``gradient_points``)."""

    def __init__(self, evaluator, wait: int):
        self.ev, self.wait = evaluator, int(wait)
        self._grad: dict = {}
        self._opt: dict = {}
        self._slope: dict = {}
        self.points = 0
        self.gradient_points = 0

    def values(self, alpha: float, x: np.ndarray) -> np.ndarray:
        """J at policies x (K, 2) at alpha: (K,), +inf where it diverges or is NaN."""
        x = np.atleast_2d(np.asarray(x, float))
        self.points += len(x)
        j = self.ev.at(self.wait, float(alpha))(policy_matrix(x[:, 0], x[:, 1]))
        return np.where(np.isnan(j), np.inf, j)

    def gradients(self, alpha: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J (K,), dJ/dp, dJ/dq, dJ/dalpha (K, 3)) at policies x (K, 2): one batched call
        (the kernel's buffers kept per alpha)."""
        alpha = float(alpha)
        if alpha not in self._grad:
            self._grad[alpha] = self.ev.gradient_at(self.wait, alpha)
        x = np.atleast_2d(np.asarray(x, float))
        self.gradient_points += len(x)
        j, g = self._grad[alpha](x)
        return np.asarray(j, float), np.asarray(g, float)

    def optimum(self, alpha: float) -> tuple[np.ndarray, float]:
        """(x* (2,), J*) at alpha by the evaluator's optimizer; J* = +inf where no policy
        has a finite J."""
        alpha = float(alpha)
        if alpha not in self._opt:
            o = self.ev.optimum(self.wait, alpha)
            x, js = np.asarray(o.x, float), float(o.J)
            if o.gradient is not None and np.isfinite(o.gradient[-1]):
                self._slope[alpha] = float(o.gradient[-1])
            self._opt[alpha] = (x, js if np.isfinite(js) else np.inf)
        return self._opt[alpha]

    def optimum_slope(self, alpha: float) -> float:
        """dJ*/dalpha = dJ/dalpha at the optimum (the envelope theorem); the optimizer's
        own where it computed it, else one gradient call; NaN where J* = +inf."""
        alpha = float(alpha)
        x, js = self.optimum(alpha)
        if alpha not in self._slope:
            self._slope[alpha] = (float(self.gradients(alpha, x)[1][0, 2]) if np.isfinite(js)
                                  else float("nan"))
        return self._slope[alpha]

    def known(self) -> tuple[np.ndarray, np.ndarray]:
        """Every alpha whose J* was computed (sorted) and J* there."""
        al = np.array(sorted(self._opt), dtype=float)
        return al, np.array([self._opt[a][1] for a in al], dtype=float)

    def improve(self, alpha: float, x: np.ndarray, j: float) -> None:
        """Lower the stored J* at alpha to a policy found better than the optimizer's."""
        alpha = float(alpha)
        if np.isfinite(j) and j < self.optimum(alpha)[1]:
            self._opt[alpha] = (np.asarray(x, float), float(j))
            self._slope.pop(alpha, None)


def alpha_grid(low: float, high: float) -> np.ndarray:
    """The alphas over [low, high] where J* is computed first: spacing about ALPHA_STEP,
    3 to MAX_ALPHA_POINTS points ([low] for a point interval)."""
    _check_interval(low, high)
    if high == low:
        return np.array([float(low)])
    n = int(np.clip(np.ceil((high - low) / ALPHA_STEP - 1e-9) + 1, 3, MAX_ALPHA_POINTS))
    return np.linspace(float(low), float(high), n)


def policy_grid(n: int = POLICY_GRID_POINTS) -> np.ndarray:
    """The n x n policy grid on [0, 1]^2 without p = q = 0: (n^2 - 1, 2)."""
    ax = np.linspace(0.0, 1.0, n)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    keep = (pp + qq) > 0
    return np.stack([pp[keep], qq[keep]], axis=1)


def tie_rule(x: np.ndarray) -> np.ndarray:
    """The documented tie rule: q = 0 -> p = 1, p = 0 -> q = 1 (J does not depend on the
    other coordinate there)."""
    x = np.asarray(x, float).copy()
    if x[1] == 0.0:
        x[0] = 1.0
    elif x[0] == 0.0:
        x[1] = 1.0
    return x


# --------------------------------------------------------------------------- worst case


@dataclass(frozen=True)
class WorstCase:
    """The worst-case policy over [low, high]: (p, q) = optimum at high, J_worst its worst
    J; ``alphas`` / ``J`` its J over the alphas checked; ``monotone_violation``: the
    largest relative decrease of J between consecutive alphas (0 if J is non-decreasing)."""

    p: float
    q: float
    J_worst: float
    alphas: np.ndarray
    J: np.ndarray
    monotone_violation: float


def worst_case(bound: RegretBound, low: float, high: float,
               alphas: np.ndarray | None = None) -> WorstCase:
    """min over policies of max over alpha in [low, high] of J: the optimum at ``high``,
    since J is non-decreasing in alpha; the property is checked at ``alphas`` (default
    :func:`alpha_grid`) and the check's worst J is returned as J_worst (= J*(high) when it
    holds)."""
    _check_interval(low, high)
    x, jh = bound.optimum(high)
    alphas = np.sort(np.asarray(alpha_grid(low, high) if alphas is None else alphas, float))
    if not np.isfinite(jh):
        return WorstCase(float(x[0]), float(x[1]), float("inf"), alphas,
                         np.full(alphas.size, np.inf), 0.0)
    jj = np.array([float(bound.values(a, x[None])[0]) for a in alphas])
    with np.errstate(invalid="ignore"):
        drops = (jj[:-1] - jj[1:]) / np.abs(jj[:-1])
    violation = float(max(0.0, np.nanmax(drops))) if drops.size else 0.0
    return WorstCase(float(x[0]), float(x[1]), float(max(jh, np.max(jj))), alphas, jj,
                     violation)


# --------------------------------------------------------------------------- minimax regret


@dataclass(frozen=True)
class RobustPolicy:
    """The minimax-regret policy over [low, high]: (p, q); ``regret`` = max over alpha of
    J(p, q, alpha) / J*(alpha) - 1 (continuous alpha); ``alpha_worst`` where that max is;
    ``alphas`` every alpha whose J* was computed (sorted) with ``J_star`` there;
    ``regret_set`` the regret over the final set S; ``evaluations`` the J points solved
    (values and gradients)."""

    p: float
    q: float
    regret: float
    alpha_worst: float
    alphas: np.ndarray
    J_star: np.ndarray
    regret_set: float
    evaluations: int


def _regret_slope(bound: RegretBound, x: np.ndarray, alpha: float) -> tuple[float, float]:
    """(r, dr/dalpha) of policy x at alpha (+inf, NaN where J diverges)."""
    js = bound.optimum(alpha)[1]
    if not np.isfinite(js):
        return float("inf"), float("nan")
    djs = bound.optimum_slope(alpha)
    j, g = bound.gradients(alpha, x[None])
    j, ja = float(j[0]), float(g[0, 2])
    if not (np.isfinite(j) and np.isfinite(js)):
        return float("inf"), float("nan")
    return j / js - 1.0, (ja * js - j * djs) / js ** 2


def max_regret(bound: RegretBound, x: np.ndarray, low: float, high: float,
               alphas: np.ndarray | None = None) -> tuple[float, float]:
    """max over continuous alpha in [low, high] of the regret of policy x, and its arg max:
    r at ``alphas`` (default :func:`alpha_grid`); at each local max of r on them,
    dr/dalpha there and at the neighbour it points to, and where it changes sign from + to
    - the root between them by safeguarded secant steps (bisection when a step leaves the
    bracket), as long as the tangents at the bracket's ends leave room above the best
    regret found (beyond the solver's noise)."""
    _check_interval(low, high)
    x = np.asarray(x, float)
    grid = np.sort(np.asarray(alpha_grid(low, high) if alphas is None else alphas, float))
    r = np.array([_regret(bound, x, a) for a in grid])
    cands = list(zip(r, grid))
    if not np.all(np.isfinite(r)) or grid.size < 2:
        return _tied_max(cands)
    slopes: dict = {}

    def at(k):
        if k not in slopes:
            slopes[k] = (grid[k], *_regret_slope(bound, x, grid[k]))
        return slopes[k]

    n = grid.size
    peaks = [k for k in range(n) if (k == 0 or r[k] >= r[k - 1]) and
             (k == n - 1 or r[k] >= r[k + 1])]
    for k in sorted(peaks, key=lambda i: -r[i]):
        d = at(k)[2]
        if not np.isfinite(d):
            continue
        j = k + 1 if d > 0 else k - 1
        if not 0 <= j < n:
            continue
        lo, hi = (at(k), at(j)) if j > k else (at(j), at(k))
        if lo[2] > 0 > hi[2]:
            best = max(c[0] for c in cands)
            cands.append(_slope_root(bound, x, lo, hi, best))
    return _tied_max(cands)


def _regret(bound: RegretBound, x: np.ndarray, alpha: float) -> float:
    """r of policy x at alpha, from J alone (+inf where J diverges)."""
    js = bound.optimum(alpha)[1]
    j = float(bound.values(alpha, x[None])[0])
    return j / js - 1.0 if np.isfinite(j) and np.isfinite(js) else float("inf")


def _room(lo, hi) -> float:
    """The largest regret the tangents at a bracket's ends (alpha, r, dr/dalpha) allow."""
    (a, ra, da), (b, rb, db) = lo, hi
    c = (rb - ra + da * a - db * b) / (da - db)
    return ra + da * (min(max(c, a), b) - a)


def _slope_root(bound, x, lo, hi, best: float) -> tuple[float, float]:
    """(r, alpha) at the root of dr/dalpha in a bracket lo = (a, r_a, dr_a > 0), hi = (b,
    r_b, dr_b < 0); the bracket's better end if the tangents leave no room above
    ``best``."""
    out = max((lo[1], lo[0]), (hi[1], hi[0]))
    for _ in range(60):
        (a, ra, da), (b, rb, db) = lo, hi
        if b - a <= ALPHA_XTOL or _room(lo, hi) <= max(best, out[0]) + TIE_RTOL * (1 + abs(best)):
            break
        c = a - da * (b - a) / (db - da)  # the secant through the bracket's slopes
        if not (a + 0.05 * (b - a) < c < b - 0.05 * (b - a)):
            c = 0.5 * (a + b)
        rc, dc = _regret_slope(bound, x, c)
        if rc > out[0]:
            out = (rc, c)
        if not np.isfinite(dc) or dc == 0.0:
            break
        if dc > 0:
            lo = (c, rc, dc)
        else:
            hi = (c, rc, dc)
    return out


def _tied_max(cands) -> tuple[float, float]:
    """The largest regret of (r, alpha) candidates and the smallest alpha tying with it."""
    r_max = max(r for r, _ in cands)
    if not np.isfinite(r_max):
        return float(r_max), float(min(a for r, a in cands if r == r_max))
    tie = TIE_RTOL * (1.0 + abs(r_max))
    return float(r_max), float(min(a for r, a in cands if r >= r_max - tie))


def _minimise_over_set(bound: RegretBound, alphas: list[float], x0: np.ndarray
                       ) -> tuple[np.ndarray, float]:
    """min over x in [0, 1]^2 of max over alpha in S of r(x, alpha): SLSQP on the epigraph
    form (min t s.t. r(x, alpha) <= t) with the exact dr/dp, dr/dq; (x, regret over S)."""
    jstar = np.array([bound.optimum(a)[1] for a in alphas])
    memo: dict = {}

    def ratios(x):
        x = np.clip(np.asarray(x, float), 0.0, 1.0)
        key = (float(x[0]), float(x[1]))
        if key not in memo:
            r, jac = np.full(len(alphas), _BIG), np.zeros((len(alphas), 2))
            if x.sum() > 0:
                for k, a in enumerate(alphas):
                    j, g = bound.gradients(a, x[None])
                    if np.isfinite(j[0]) and np.all(np.isfinite(g[0, :2])):
                        r[k], jac[k] = j[0] / jstar[k] - 1.0, g[0, :2] / jstar[k]
            memo.clear()
            memo[key] = (r, jac)
        return memo[key]

    r0 = float(np.max(ratios(x0)[0]))
    best_x, best_f = np.asarray(x0, float), r0
    if r0 >= _BIG:
        return best_x, float("inf")
    if r0 <= TIE_RTOL:  # no regret over S (the optimum of each of its alphas): nothing to gain
        return _snap(bound, alphas, best_x, best_f, ratios)
    from scipy import optimize  # here: importing it costs 0.2 s, and few runs get this far

    try:
        res = optimize.minimize(
            lambda z: z[2], np.array([x0[0], x0[1], r0]), jac=lambda z: np.array([0, 0, 1.0]),
            method="SLSQP", bounds=[(0.0, 1.0), (0.0, 1.0), (None, None)],
            constraints=[dict(type="ineq", fun=lambda z: z[2] - ratios(z[:2])[0],
                              jac=lambda z: np.column_stack([-ratios(z[:2])[1],
                                                             np.ones(len(alphas))]))],
            options=dict(ftol=SLSQP_FTOL, maxiter=SLSQP_MAX_ITER))
        x = np.clip(res.x[:2], 0.0, 1.0)
        f = float(np.max(ratios(x)[0]))
        if f < best_f:
            best_x, best_f = x, f
    except (ValueError, FloatingPointError):
        pass
    return _snap(bound, alphas, best_x, best_f, ratios)


def _snap(bound, alphas, x, f, ratios) -> tuple[np.ndarray, float]:
    """Coordinates within 1e-7 of a bound onto it, then the tie rule, each kept if the
    regret over S does not grow beyond the solver's noise."""
    for k in range(2):
        for edge in (0.0, 1.0):
            if 0 < abs(x[k] - edge) <= 1e-7:
                y = x.copy()
                y[k] = edge
                fy = float(np.max(ratios(y)[0])) if y.sum() > 0 else np.inf
                if fy <= f + TIE_RTOL * (1 + abs(f)):
                    x, f = y, min(f, fy)
    y = tie_rule(x)
    if not np.array_equal(y, x):
        fy = float(np.max(ratios(y)[0]))
        if fy <= f + TIE_RTOL * (1 + abs(f)):
            x, f = y, min(f, fy)
    return x, f


def minimax_regret(bound: RegretBound, low: float, high: float,
                   points: int = POLICY_GRID_POINTS, starts: int = STARTS,
                   gap_rtol: float = GAP_RTOL, max_exchanges: int = MAX_EXCHANGES
                   ) -> RobustPolicy:
    """The minimax-regret policy over [low, high] (see the module docstring). A ValueError
    if some alpha of the interval has no policy of finite J (no regret exists)."""
    _check_interval(low, high)
    n0 = bound.points + bound.gradient_points
    grid = alpha_grid(low, high)
    opts = [bound.optimum(a) for a in grid]
    bad = [a for a, o in zip(grid, opts) if not np.isfinite(o[1])]
    if bad:
        raise ValueError(f"no policy has a finite J at alpha = {bad[0]:g}: no regret exists")
    if high == low:  # the optimum is the robust policy, with no regret
        x = tie_rule(opts[0][0])
        r, a = max_regret(bound, x, low, high, grid)
        return _result(bound, x, max(r, 0.0), a, r, n0)
    pol = policy_grid(points)
    table = np.stack([bound.values(a, pol) for a in grid], axis=1)   # (policies, alphas)
    for k, a in enumerate(grid):  # a grid policy clearly better than the optimizer's
        i = int(np.argmin(table[:, k]))
        if table[i, k] < opts[k][1] * (1.0 - TIE_RTOL):
            bound.improve(a, pol[i], table[i, k])
    jstar = np.array([bound.optimum(a)[1] for a in grid])
    grid_regret = table / jstar - 1.0
    worst = np.max(grid_regret, axis=1)
    order = _basins(pol, worst, points)
    start_pts = [pol[i] for i in order[:starts]]
    # S: the interval's ends and the alpha of the best start's largest grid regret
    s = sorted({float(grid[0]), float(grid[-1]),
                float(grid[int(np.argmax(grid_regret[order[0]]))])})
    x, r_set, r_cont, a_worst = None, np.inf, np.inf, float(low)
    for _ in range(max_exchanges + 1):
        found = [_minimise_over_set(bound, s, x0) for x0 in start_pts]
        x, r_set = min(found, key=lambda v: v[1])
        if not np.isfinite(r_set):
            break
        r_cont, a_worst = max_regret(bound, x, low, high, _searched(bound, low, high, grid))
        if r_cont - r_set <= gap_rtol * (1.0 + r_set) or a_worst in s:
            break
        s = sorted(set(s) | {a_worst})
        start_pts = [x]  # the next round starts from this answer
    return _result(bound, x, max(r_cont, r_set), a_worst, r_set, n0)


def _basins(pol: np.ndarray, value: np.ndarray, points: int) -> np.ndarray:
    """Indices of the grid policies ``pol`` (from :func:`policy_grid`) that are local
    minima of ``value`` among their grid neighbours (one start per basin), best first;
    then every other policy, best first."""
    idx = np.rint(pol * (points - 1)).astype(int)
    full = np.full((points, points), np.inf)
    full[idx[:, 0], idx[:, 1]] = value
    pad = np.pad(full, 1, constant_values=np.inf)
    i, j = idx[:, 0] + 1, idx[:, 1] + 1
    neighbours = np.min([pad[i + di, j + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)
                         if di or dj], axis=0)
    local = np.isfinite(value) & (value <= neighbours)
    order = np.argsort(value, kind="stable")
    return np.concatenate([order[local[order]], order[~local[order]]])


def _searched(bound, low, high, grid) -> np.ndarray:
    """The grid plus every alpha in [low, high] whose J* is known."""
    known = bound.known()[0]
    return np.unique(np.concatenate([grid, known[(known >= low) & (known <= high)]]))


def _result(bound, x, regret, alpha_worst, r_set, n0) -> RobustPolicy:
    al, js = bound.known()
    return RobustPolicy(p=float(x[0]), q=float(x[1]), regret=float(regret),
                        alpha_worst=float(alpha_worst), alphas=al, J_star=js,
                        regret_set=float(r_set),
                        evaluations=bound.points + bound.gradient_points - n0)


def _check_interval(low: float, high: float) -> None:
    if not (0.0 <= low <= high <= 1.0):
        raise ValueError(f"need 0 <= LOW <= HIGH <= 1, got [{low:g}, {high:g}]")
