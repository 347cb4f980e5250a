"""The optimal switching policy past the grid (eq. 24 refined) and its certificate.

The paper searches the p-q grid for the minimiser of J_est (eq. 24). Here the policy is
the N x N row-stochastic switching matrix P (row i: after sensor i measures, or is tried
and jammed, the next sensor is j with probability P[i, j]); for N = 2,
P = [[1 - p, p], [q, 1 - q]] and J(P) = J_est(p, q) of eq. (22).

Built around one callable ``evaluate(policies (K, N, N)) -> J (K,)`` (+inf where the bound
diverges, NaN where the chain has no unique stationary distribution);
:class:`~securetrack_cli.policy.evaluator.PolicyEvaluator` is the one adapter from a system
to it. The search runs in the
box coordinates of :mod:`securetrack_cli.policy.box` (for N = 2 exactly (p, q)).

* :func:`optimize` refines several starts (grid optimum, other grid local minima) by a
  batched pattern search in the box (a (2m+1)^d stencil of step h around the incumbent,
  h divided by 4 when the incumbent is the stencil's best, until h < H_MIN); +inf and NaN
  count as worse than any finite value, so divergent regions and regime kinks need no
  smoothness. Coordinates within a few H_MIN of a bound are snapped onto it (kept if J
  does not increase); on the tie lines of N = 2 (p = 0: J does not depend on q; q = 0:
  not on p) the grid's tie rule picks q = 1, resp. p = 1; interior coordinates are
  polished by a parabola through +-POLISH_STEP (:func:`polish`). The answer is the best of all
  refined points and the grid optimum itself: never worse than the best grid point.
* Certificate (:func:`certify`): for every coordinate on a bound, the one-sided inward
  finite-difference derivative (the KKT multiplier of that constraint) at two steps;
  > 0 at both certifies the constraint is active, 0 (within the solver's noise) says J
  does not depend on it there.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .box import box_dim, box_from_policy, policy_from_box

#: Bumped whenever the optimizer could give different numbers for the same inputs.
OPTIMIZER_VERSION = "5"
#: Pattern search stops when its step falls below this (resolution in the probabilities).
H_MIN = 1e-7
#: Points of the stencil per side and coordinate (stencil (2m+1)^d for d <= 3).
STENCIL_M = 2
#: Bound solver tolerance used while refining (tighter than the sweep's usual 1e-9).
REFINE_TOL = 1e-12
#: Relative J change that a move must beat (the solver's noise at REFINE_TOL is ~1e-15):
#: equal values on the tie lines (J(0, q) does not depend on q) never move the search.
NOISE_RTOL = 1e-14
#: Snapping onto a bound or a tie-rule point is accepted if J grows by at most this.
J_RTOL = 1e-11
#: Half-width of the final parabolic polish of interior coordinates (:func:`polish`).
POLISH_STEP = 1e-4
#: Steps of the one-sided finite differences of the certificate.
CERT_STEPS = (1e-6, 1e-4)
#: Own coarse start grid (per coordinate, N = 2) when no sweep is given.
COARSE_POINTS = 21
#: Local minima of the start grid refined besides the grid optimum.
EXTRA_STARTS = 3
#: Seed of the random starts for N >= 3 (recorded in the output).
START_SEED = 12

Evaluate = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- refinement


def _stencil(d: int, m: int = STENCIL_M) -> np.ndarray:
    """Offsets (in units of the step) of the pattern: the (2m+1)^d grid without its centre
    for d <= 3; for larger d the 2 m points on every axis and the 4 diagonals of every
    coordinate plane (a compass pattern with plane diagonals)."""
    if d <= 3:
        axis = np.arange(-m, m + 1) / m
        grid = np.stack(np.meshgrid(*([axis] * d), indexing="ij"), -1).reshape(-1, d)
        return grid[np.any(grid != 0, axis=1)]
    rows = []
    for k in range(d):
        for s in np.arange(-m, m + 1) / m:
            if s != 0:
                e = np.zeros(d)
                e[k] = s
                rows.append(e)
    for a in range(d):
        for b in range(a + 1, d):
            for sa in (-1.0, 1.0):
                for sb in (-1.0, 1.0):
                    e = np.zeros(d)
                    e[a], e[b] = sa, sb
                    rows.append(e)
    return np.array(rows)


def clearly_less(a: float, b: float) -> bool:
    """a is a strict improvement on b (NaN and +inf are worse than any finite value)."""
    if not np.isfinite(a):
        return False
    return (not np.isfinite(b)) or a < b - NOISE_RTOL * abs(b)


def _key(j: np.ndarray) -> np.ndarray:
    """J with NaN mapped to +inf (for argmin)."""
    j = np.asarray(j, dtype=float)
    return np.where(np.isnan(j), np.inf, j)


@dataclass
class _Counter:
    evaluate: Evaluate
    n: int
    calls: int = 0
    points: int = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        self.calls += 1
        self.points += len(x)
        return _key(self.evaluate(policy_from_box(x, self.n)))


def pattern_search(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, fx0: float,
                   h0: float, h_min: float = H_MIN,
                   max_batches: int = 400) -> tuple[np.ndarray, float]:
    """Batched pattern search in [0, 1]^d from x0 (f(x0) = fx0): minimise f, (x, f(x)).

    Each batch evaluates the stencil of step h around the incumbent (clipped to the box);
    the incumbent moves to the stencil's best point if that is a strict improvement,
    else h /= 4. Stops when h < h_min (the incumbent is then the best of a stencil of step
    < h_min: a local minimum at that resolution) or after max_batches batches.
    """
    x = np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)
    fx = float(fx0)
    d = x.size
    stencil = _stencil(d)
    h = float(h0)
    for _ in range(max_batches):
        if h < h_min:
            break
        cand = np.unique(np.clip(x + h * stencil, 0.0, 1.0), axis=0)
        cand = cand[np.any(cand != x, axis=1)]
        if not len(cand):
            h /= 4.0
            continue
        fc = f(cand)
        i = int(np.argmin(fc))
        if clearly_less(float(fc[i]), fx):
            x, fx = cand[i], float(fc[i])
        else:
            h /= 4.0
    return x, fx


def grid_starts(j_grid: np.ndarray, p: np.ndarray, q: np.ndarray,
                n_extra: int = EXTRA_STARTS) -> list[tuple[np.ndarray, float]]:
    """Starts from a p x q grid of J (N = 2): the grid optimum (eq. 24 with the sweep's tie
    rule) first, then up to ``n_extra`` other local minima of the grid (J <= its 8
    neighbours), best first, at least 3 cells apart. Each as ((p, q), J)."""
    from ..bound.solve import grid_optimum

    j = _key(j_grid)
    ps, qs, js = grid_optimum(j_grid, p, q)
    if not np.isfinite(js):
        return []
    starts = [(np.array([ps, qs]), float(js))]
    picked = [(int(np.argmin(np.abs(p - ps))), int(np.argmin(np.abs(q - qs))))]
    pad = np.pad(j, 1, constant_values=np.inf)
    n_p, n_q = j.shape
    is_min = np.isfinite(j)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                is_min &= j <= pad[1 + di:1 + di + n_p, 1 + dj:1 + dj + n_q]
    ip, iq = np.nonzero(is_min)
    order = np.lexsort((-q[iq], -(p[ip] + q[iq]), j[ip, iq]))
    for k in order:
        if len(starts) > n_extra:
            break
        a, b = int(ip[k]), int(iq[k])
        same = any(abs(j[a, b] - s[1]) <= J_RTOL * abs(s[1]) for s in starts)  # tie lines
        if not same and all(max(abs(a - c), abs(b - e)) >= 3 for c, e in picked):
            picked.append((a, b))
            starts.append((np.array([p[a], q[b]]), float(j[a, b])))
    return starts


def random_starts(n: int, count: int = 24, seed: int = START_SEED) -> np.ndarray:
    """Start policies for N >= 3, (K, N, N): uniform switching, always-to-sensor-j for
    every j, staying put, and ``count`` Dirichlet(1) random matrices from ``seed``."""
    rng = np.random.default_rng(seed)
    mats = [np.full((n, n), 1.0 / n), np.eye(n)]
    for j in range(n):
        m = np.zeros((n, n))
        m[:, j] = 1.0
        mats.append(m)
    mats.extend(rng.dirichlet(np.ones(n), size=(count, n)))
    return np.array(mats)


@dataclass(frozen=True)
class SliceOptimum:
    """The optimum at one (D, alpha).

    x (d,): box coordinates ((p*, q*) for N = 2); policy (N, N); J: J*; active (d,) int8:
    0 interior, 1 on the lower bound, 2 on the upper bound; multiplier (d,): the one-sided
    inward derivative there (the KKT multiplier; NaN for interior coordinates, 0 where J
    does not depend on the coordinate); J_grid, x_grid: the start grid's optimum;
    n_points: bound evaluations used; gradient (d + 1,) or None: the exact dJ/dx there
    (one-sided on the bounds), then dJ/dalpha, where the search computed them.
    """

    x: np.ndarray
    policy: np.ndarray
    J: float
    active: np.ndarray
    multiplier: np.ndarray
    J_grid: float
    x_grid: np.ndarray
    n_points: int
    gradient: np.ndarray | None = None

    def pack(self) -> np.ndarray:
        """One float vector (the cache entry): J, x, policy, active, multiplier, J_grid,
        x_grid, n_points, and the gradient if there is one."""
        extra = [] if self.gradient is None else [self.gradient]
        return np.concatenate([[self.J], self.x, self.policy.ravel(), self.active,
                               self.multiplier, [self.J_grid], self.x_grid,
                               [self.n_points], *extra]).astype(float)

    @staticmethod
    def packed_sizes(n: int) -> tuple[int, int]:
        """Lengths of :meth:`pack` for N sensors: without and with the gradient."""
        d = box_dim(n)
        return 3 + 4 * d + n * n, 4 + 5 * d + n * n

    @classmethod
    def unpack(cls, v: np.ndarray, n: int) -> "SliceOptimum":
        d = box_dim(n)
        v = np.asarray(v, dtype=float)
        if v.ndim != 1 or v.size not in cls.packed_sizes(n):
            raise ValueError(f"packed optimum has {v.shape} values, expected one of "
                             f"{cls.packed_sizes(n)}")
        o = np.cumsum([1, d, n * n, d, d, 1, d, 1])
        return cls(x=v[1:o[1]], policy=v[o[1]:o[2]].reshape(n, n),
                   active=v[o[2]:o[3]].astype(np.int8), multiplier=v[o[3]:o[4]],
                   J=float(v[0]), J_grid=float(v[o[4]]), x_grid=v[o[5]:o[6]],
                   n_points=int(v[o[6]]), gradient=v[o[7]:] if v.size > o[7] else None)


def snap(f: Callable, x: np.ndarray, fx: float, n: int) -> tuple[np.ndarray, float]:
    """Put coordinates within a few H_MIN of a bound onto it if J does not increase, then
    the N = 2 tie rule: p = 0 -> q = 1, q = 0 -> p = 1 (J does not depend on the other)."""
    x = x.copy()
    for k in range(x.size):
        for bound in (0.0, 1.0):
            if 0 < abs(x[k] - bound) <= 8 * H_MIN:
                y = x.copy()
                y[k] = bound
                fy = float(f(y)[0])
                if np.isfinite(fy) and fy <= fx * (1 + J_RTOL):
                    x, fx = y, min(fx, fy)
    if n == 2:
        for k in (0, 1):
            other = 1 - k
            if x[k] == 0.0 and x[other] != 1.0:
                y = x.copy()
                y[other] = 1.0
                fy = float(f(y)[0])
                if np.isfinite(fy) and abs(fy - fx) <= J_RTOL * abs(fx):
                    x, fx = y, fy
    return x, fx


def polish(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, fx: float,
           delta: float = POLISH_STEP, sweeps: int = 2) -> tuple[np.ndarray, float]:
    """Parabolic polish of the interior coordinates: through f at x_k - delta, x_k,
    x_k + delta (delta far above the solver's noise), move x_k to the parabola's vertex
    when it lies within delta and f there is not worse (within the noise). Near a minimum
    the pattern search's own resolution is set by the noise (J changes by c h^2 / 2);
    the vertex is not: its error is about noise / (c delta)."""
    x = x.copy()
    for _ in range(sweeps):
        for k in range(x.size):
            if not (delta < x[k] < 1.0 - delta):
                continue
            pts = np.repeat(x[None, :], 2, axis=0)
            pts[0, k] -= delta
            pts[1, k] += delta
            fm, fp = f(pts)
            curv = fm - 2.0 * fx + fp
            if not (np.isfinite(fm) and np.isfinite(fp)) or curv <= 0:
                continue
            step = 0.5 * delta * (fm - fp) / curv
            if abs(step) > delta:
                continue
            y = x.copy()
            y[k] += step
            fy = float(f(y)[0])
            if np.isfinite(fy) and fy <= fx * (1 + NOISE_RTOL):
                x, fx = y, min(fx, fy)
    return x, fx


def certify(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
            fx: float) -> tuple[np.ndarray, np.ndarray]:
    """KKT certificate of the box constraints at x: (active (d,) int8, multiplier (d,)).

    For a coordinate on its lower (upper) bound, the multiplier is the one-sided derivative
    (f(x + h e_k) - f(x)) / h (with -h at the upper bound) at the steps of CERT_STEPS;
    ``active`` is 1 (lower) or 2 (upper). Reported: the smallest-step value, or 0 when the
    change is within the solver noise (NOISE_RTOL * J) at every step (J does not depend on the
    coordinate there). Interior coordinates: 0 and NaN.
    """
    d = x.size
    active = np.zeros(d, dtype=np.int8)
    mult = np.full(d, np.nan)
    for k in range(d):
        if x[k] not in (0.0, 1.0):
            continue
        inward = 1.0 if x[k] == 0.0 else -1.0
        active[k] = 1 if x[k] == 0.0 else 2
        pts = np.repeat(x[None, :], len(CERT_STEPS), axis=0)
        for r, h in enumerate(CERT_STEPS):
            pts[r, k] = x[k] + inward * h
        fy = f(pts)
        diff = fy - fx
        if np.all(np.abs(diff) <= NOISE_RTOL * abs(fx)):
            mult[k] = 0.0
        else:
            mult[k] = float(diff[0] / CERT_STEPS[0])
    return active, mult


def optimize(evaluate: Evaluate, n: int, starts: Sequence[tuple[np.ndarray, float]],
             h0: float, grid_best: tuple[np.ndarray, float] | None = None) -> SliceOptimum:
    """Minimise J over the switching matrices from box starts [(x, J(x)), ...].

    Each start is refined by :func:`pattern_search` with initial step h0; the best result
    is snapped (:func:`_snap`) and certified (:func:`certify`). ``grid_best`` (default the
    first start) is the grid optimum to which the answer is compared: it is returned
    itself if nothing better was found (a grid corner that is the true optimum).
    """
    f = _Counter(evaluate, n)
    d = box_dim(n)
    if grid_best is None:
        grid_best = starts[0] if starts else (np.full(d, np.nan), np.inf)
    xg, jg = np.asarray(grid_best[0], float), float(grid_best[1])
    best_x, best_f = xg, np.inf
    for x0, f0 in starts:
        x0 = np.asarray(x0, float)
        f0 = float(f(x0)[0])  # at the refinement tolerance, not the start grid's
        x, fx = pattern_search(f, x0, f0, h0)
        if clearly_less(fx, best_f):
            best_x, best_f = x, fx
    if not np.isfinite(best_f):
        nan = np.full(d, np.nan)
        return SliceOptimum(nan, np.full((n, n), np.nan), np.inf, np.zeros(d, np.int8),
                            nan, jg, xg, f.points)
    best_x, best_f = snap(f, best_x, best_f, n)
    best_x, best_f = polish(f, best_x, best_f)
    active, mult = certify(f, best_x, best_f)
    for _ in range(3):  # a negative multiplier: J decreases into the box, search on from there
        bad = np.flatnonzero(active.astype(bool) & (mult < 0))
        if not bad.size:
            break
        x0 = best_x.copy()
        for k in bad:
            x0[k] += (1.0 if active[k] == 1 else -1.0) * CERT_STEPS[0]
        x, fx = pattern_search(f, x0, float(f(x0)[0]), 16 * CERT_STEPS[0])
        if not clearly_less(fx, best_f):
            break
        best_x, best_f = snap(f, x, fx, n)
        active, mult = certify(f, best_x, best_f)
    return SliceOptimum(best_x, policy_from_box(best_x, n), best_f, active, mult, jg, xg,
                        f.points)


def coarse_grid(n_points: int = COARSE_POINTS) -> np.ndarray:
    """Axis of the own start grid: n_points values from 0 to 1."""
    return np.linspace(0.0, 1.0, n_points)


def optimize_slice(evaluate: Evaluate, n: int, j_grid: np.ndarray | None = None,
                   p: np.ndarray | None = None, q: np.ndarray | None = None,
                   extra: Sequence[np.ndarray] = (), refine: Callable | None = None,
                   grid_points: int = COARSE_POINTS, own_starts: bool = True) -> SliceOptimum:
    """The optimum at one (D, alpha) from a start grid: for N = 2 the p x q grid J
    ``j_grid`` on axes ``p``, ``q`` (a sweep slice), else the own coarse grid evaluated
    here (``grid_points`` per coordinate); for N >= 3 the :func:`random_starts`.
    ``extra``: more box starts (e.g. the optima of neighbouring alphas); without
    ``own_starts`` (and no ``j_grid``) they are the only starts: a local search from them
    (the pattern search's first step then 1 / (COARSE_POINTS - 1)). The starts are
    refined by ``refine(starts, grid_best) -> SliceOptimum`` (e.g. the descent of
    :mod:`securetrack_cli.policy.descent`), by default by :func:`optimize`."""
    if j_grid is None and not own_starts:
        starts: list = []
        h0 = 1.0 / (COARSE_POINTS - 1)
    elif n == 2:
        if j_grid is None:
            p = q = coarse_grid(grid_points)
            pp, qq = np.meshgrid(p, q, indexing="ij")
            x = np.stack([pp.ravel(), qq.ravel()], -1)
            j_grid = evaluate(policy_from_box(x, 2)).reshape(pp.shape)
        p, q = np.asarray(p, float), np.asarray(q, float)
        starts = grid_starts(j_grid, p, q)
        h0 = float(np.max(np.diff(p)) if p.size > 1 else 0.1)
    else:
        pols = random_starts(n)
        xs = box_from_policy(pols)
        js = _key(evaluate(pols))
        order = np.argsort(js, kind="stable")[:1 + EXTRA_STARTS]
        starts = [(xs[i], float(js[i])) for i in order if np.isfinite(js[i])]
        h0 = 0.1
    grid_best = starts[0] if starts else None
    for x in extra:
        x = np.asarray(x, float)
        if np.all(np.isfinite(x)):
            starts.append((x, np.nan))
    if not starts:
        d = box_dim(n)
        nan = np.full(d, np.nan)
        return SliceOptimum(nan, np.full((n, n), np.nan), np.inf, np.zeros(d, np.int8), nan,
                            np.inf, nan, 0)
    if refine is not None:
        return refine(starts, grid_best)
    return optimize(evaluate, n, starts, h0, grid_best)
