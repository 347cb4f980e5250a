"""The optimal switching policy past the grid (eq. 24 refined), its certificate, regimes.

The paper searches the p-q grid for the minimiser of J_est (eq. 24). Here the policy is
the N x N row-stochastic switching matrix P (row i: after sensor i measures, or is tried
and jammed, the next sensor is j with probability P[i, j]); for N = 2,
P = [[1 - p, p], [q, 1 - q]] and J(P) = J_est(p, q) of eq. (22).

Numerical core (no I/O), built around one callable ``evaluate(policies (K, N, N)) -> J (K,)``
(+inf where the bound diverges, NaN where the chain has no unique stationary
distribution); :class:`PolicyEvaluator` is the one adapter from a scenario to it.

* Box coordinates: each row's off-diagonal entries come from a point of [0, 1]^(N-1) by
  stick-breaking (:func:`policy_from_box`), so the search space is the box [0, 1]^(N(N-1));
  for N = 2 the coordinates are exactly (p, q).
* :func:`optimise` refines several starts (grid optimum, other grid local minima) by a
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
* Regime class (:func:`regime_code`): which sensors are used (stationary share of time,
  :func:`sensor_usage`, above USAGE_ATOL) as a bit mask, plus 2^N for a deterministic
  switching cycle (p = q = 1 for N = 2); boundaries in alpha between classes are located
  by bisection (:func:`locate_boundary`).

Orchestration (:func:`run_optimize`) works like the sweep: one task per (D, alpha) slice,
joblib workers, every finished slice cached at once by the parent (interruptible,
resumable), then one task per class change found on the alpha axis (bisection).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

#: Bumped whenever the optimiser could give different numbers for the same inputs.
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
#: A sensor is "used" if its stationary share of time exceeds this.
USAGE_ATOL = 1e-9
#: Half-width of the final parabolic polish of interior coordinates (:func:`polish`).
POLISH_STEP = 1e-4
#: Steps of the one-sided finite differences of the certificate.
CERT_STEPS = (1e-6, 1e-4)
#: Own coarse start grid (per coordinate, N = 2) when no sweep is given.
COARSE_POINTS = 21
#: Local minima of the start grid refined besides the grid optimum.
EXTRA_STARTS = 3
#: Alpha resolution of the regime boundaries.
ALPHA_XTOL = 1e-6
#: Seed of the random starts for N >= 3 (recorded in the output).
START_SEED = 12
#: Bisection (and the caller's ``bracket``) never goes on past this many steps.
MAX_BISECTIONS = 60

Evaluate = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- the adapter


@dataclass(frozen=True, eq=False)
class PolicyEvaluator:
    """J_est of switching matrices for one scenario: the one place the bound is called.

    ``system``: the estimation problem (``EstimationProblem`` for N = 2; for N >= 3 the
    general system that ``bound.j_est_policies`` takes). ``at(wait, alpha)`` returns
    ``evaluate(policies (K, N, N)) -> J (K,)``.
    """

    system: object
    n_sensors: int
    tol: float
    max_iter: int

    def at(self, wait: int, alpha: float) -> Evaluate:
        wait, alpha = int(wait), float(alpha)

        def evaluate(policies: np.ndarray) -> np.ndarray:
            pol = np.asarray(policies, dtype=float).reshape(-1, self.n_sensors, self.n_sensors)
            if not len(pol):
                return np.zeros(0)
            if self.n_sensors == 2:  # eq. (5)'s (p, q); any two-sensor system
                from ..bound.solve import j_est_points

                return j_est_points(self.system, wait, alpha, pol[:, 0, 1], pol[:, 1, 0],
                                    self.tol, self.max_iter)
            from ..bound.solve import j_est_policies  # the general kernel (N >= 3 sensors)

            return np.asarray(j_est_policies(self.system, pol, alpha=alpha, wait=wait,
                                             tol=self.tol, max_iter=self.max_iter), float)

        return evaluate


def n_sensors(scenario) -> int:
    """Number of selectable sensors of a scenario (always-on sensors are not chosen)."""
    return scenario.system().n_selectable


def sensor_waits(scenario, wait: int) -> np.ndarray:
    """Wait (samples without a measurement after each selection) of every selectable
    sensor, (N,): S2's is the ``wait`` axis, the others' their fixed wait."""
    return np.array(scenario.system().waits(int(wait)), dtype=np.int64)


def evaluator_for(scenario, tol: float | None = None) -> PolicyEvaluator:
    """The :class:`PolicyEvaluator` of a scenario (refinement tolerance by default)."""
    from ..workflows.sweep import prepare_problem

    system = scenario.system()
    n = system.n_selectable
    tol = min(float(scenario.tol), REFINE_TOL) if tol is None else float(tol)
    system = prepare_problem(system)  # the paper's structure -> the specialised kernel
    return PolicyEvaluator(system, n, tol, int(scenario.max_iter))


# --------------------------------------------------------------------------- policies


def box_dim(n: int) -> int:
    """Number of free probabilities of an N x N switching matrix: N (N - 1)."""
    return n * (n - 1)


def policy_from_box(x: np.ndarray, n: int) -> np.ndarray:
    """Switching matrices from box points by stick-breaking, (..., d) -> (..., N, N).

    Row i's off-diagonal entries j_1 < j_2 < ... (j != i) are u_1, (1 - u_1) u_2, ...
    with u = x[..., i (N-1) : (i+1) (N-1)] in [0, 1]^(N-1); the diagonal takes the rest.
    Onto {P >= 0, rows sum to 1}; for N = 2, x = (p, q) and P = [[1-p, p], [q, 1-q]].
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    out = np.zeros(x.shape[:-1] + (n, n))
    for i in range(n):
        left = np.ones(x.shape[:-1])
        for k, j in enumerate(c for c in range(n) if c != i):
            u = x[..., i * (n - 1) + k]
            out[..., i, j] = left * u
            left = left * (1.0 - u)
        out[..., i, i] = left
    return out


def box_from_policy(policy: np.ndarray) -> np.ndarray:
    """Inverse of :func:`policy_from_box` (where a stick is used up, u = 0), (..., N, N) -> (..., d)."""
    policy = np.asarray(policy, dtype=float)
    n = policy.shape[-1]
    out = np.zeros(policy.shape[:-2] + (box_dim(n),))
    for i in range(n):
        left = np.ones(policy.shape[:-2])
        for k, j in enumerate(c for c in range(n) if c != i):
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.where(left > 0, policy[..., i, j] / np.where(left > 0, left, 1.0), 0.0)
            out[..., i * (n - 1) + k] = np.clip(u, 0.0, 1.0)
            left = left - policy[..., i, j]
    return out


def coordinate_names(n: int) -> list[str]:
    """Names of the box coordinates: ``p``, ``q`` for N = 2, else ``u[i,j]`` (the stick
    share of P[i, j], sensors numbered from 1)."""
    if n == 2:
        return ["p", "q"]
    return [f"u[{i + 1},{j + 1}]" for i in range(n) for j in range(n) if j != i]


def constraint_name(n: int, k: int, upper: bool) -> str:
    """The constraint of box coordinate k at its bound, in policy terms (e.g. ``p = 0``)."""
    if n == 2:
        return f"{'pq'[k]} = {1 if upper else 0}"
    i, kk = divmod(k, n - 1)
    cols = [c for c in range(n) if c != i]
    j = cols[kk]
    if not upper:
        return f"P[{i + 1},{j + 1}] = 0"
    rest = " = ".join(f"P[{i + 1},{int(c) + 1}]" for c in list(cols[kk + 1:]) + [i])
    return f"P[{i + 1},{j + 1}] takes all that is left ({rest} = 0)"


def sensor_usage(policy: np.ndarray, waits: Sequence[int]) -> np.ndarray:
    """Stationary share of time on each sensor, its waits included, (..., N, N) -> (..., N).

    nu = the stationary distribution of the switching chain P (the sequence of selected
    sensors); a selection of sensor j occupies 1 + waits[j] samples, so the share is
    nu_j (1 + w_j) / sum_k nu_k (1 + w_k). For N = 2: GPS q / (q + (D + 1) p). NaN where
    P has no unique stationary distribution (e.g. p = q = 0).
    """
    policy = np.asarray(policy, dtype=float)
    n = policy.shape[-1]
    dwell = 1.0 + np.asarray(waits, dtype=float)
    flat = policy.reshape(-1, n, n)
    out = np.full((len(flat), n), np.nan)
    for k, p in enumerate(flat):
        if not np.all(np.isfinite(p)):
            continue
        a = p.T - np.eye(n)
        if np.linalg.matrix_rank(a, tol=1e-12) != n - 1:
            continue
        lhs = np.vstack([a, np.ones((1, n))])
        rhs = np.zeros(n + 1)
        rhs[-1] = 1.0
        nu = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        nu = np.clip(nu, 0.0, None)
        share = nu * dwell
        out[k] = share / share.sum()
    return out.reshape(policy.shape[:-1])


#: Regime code of "no finite J" (no optimum).
REGIME_NONE = 0


def regime_code(policy: np.ndarray, usage: np.ndarray, j_star: float) -> int:
    """Class of an optimal policy: the bit mask sum 2^i over the sensors i used (share of
    time > USAGE_ATOL), plus 2^N when the policy is a deterministic cycle over >= 2 sensors
    (every used sensor's row of P is a unit vector: p = q = 1 for N = 2); 0 if J* = +inf.
    For N = 2: 1 all-GPS (p* = 0), 2 all-camera (q* = 0), 3 mixed, 7 periodic."""
    if not np.isfinite(j_star):
        return REGIME_NONE
    policy = np.asarray(policy, float)
    n = policy.shape[-1]
    used = np.asarray(usage, float) > USAGE_ATOL
    code = int(sum(1 << i for i in range(n) if used[i]))
    if used.sum() >= 2:
        rows = policy[used]
        if np.all(np.isclose(rows, 0.0, atol=1e-12) | np.isclose(rows, 1.0, atol=1e-12)):
            code += 1 << n
    return code


def regime_names(n: int) -> dict[int, str]:
    """Human names of the regime codes that can occur for N sensors (see :func:`regime_code`)."""
    names = {REGIME_NONE: "none (J = +inf everywhere)"}
    for mask in range(1, 1 << n):
        used = [i for i in range(n) if mask >> i & 1]
        if n == 2:
            names[mask] = {1: "all-GPS (p* = 0)", 2: "all-camera (q* = 0)", 3: "mixed"}[mask]
        else:
            names[mask] = ("only S" if len(used) == 1 else "S") + \
                "+S".join(str(i + 1) for i in used)
        if len(used) >= 2:
            names[mask + (1 << n)] = ("periodic (p* = q* = 1)" if n == 2 else
                                      names[mask] + ", deterministic cycle")
    return names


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


def _less(a: float, b: float) -> bool:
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
        if _less(float(fc[i]), fx):
            x, fx = cand[i], float(fc[i])
        else:
            h /= 4.0
    return x, fx


def grid_starts(j_grid: np.ndarray, p: np.ndarray, q: np.ndarray,
                n_extra: int = EXTRA_STARTS) -> list[tuple[np.ndarray, float]]:
    """Starts from a p x q grid of J (N = 2): the grid optimum (eq. 24 with the sweep's tie
    rule) first, then up to ``n_extra`` other local minima of the grid (J <= its 8
    neighbours), best first, at least 3 cells apart. Each as ((p, q), J)."""
    from ..bound.solve import optimum

    j = _key(j_grid)
    ps, qs, js = optimum(j_grid, p, q)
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
    n_points: bound evaluations used.
    """

    x: np.ndarray
    policy: np.ndarray
    J: float
    active: np.ndarray
    multiplier: np.ndarray
    J_grid: float
    x_grid: np.ndarray
    n_points: int

    def pack(self) -> np.ndarray:
        """One float vector (the cache entry): J, x, policy, active, multiplier, J_grid,
        x_grid, n_points."""
        return np.concatenate([[self.J], self.x, self.policy.ravel(), self.active,
                               self.multiplier, [self.J_grid], self.x_grid,
                               [self.n_points]]).astype(float)

    @classmethod
    def unpack(cls, v: np.ndarray, n: int) -> "SliceOptimum":
        d = box_dim(n)
        v = np.asarray(v, dtype=float)
        if v.shape != (3 + 4 * d + n * n,):
            raise ValueError(f"packed optimum has {v.shape} values, expected "
                             f"{3 + 4 * d + n * n}")
        o = np.cumsum([1, d, n * n, d, d, 1, d, 1])
        return cls(x=v[1:o[1]], policy=v[o[1]:o[2]].reshape(n, n),
                   active=v[o[2]:o[3]].astype(np.int8), multiplier=v[o[3]:o[4]],
                   J=float(v[0]), J_grid=float(v[o[4]]), x_grid=v[o[5]:o[6]],
                   n_points=int(v[o[6]]))


def _snap(f: Callable, x: np.ndarray, fx: float, n: int) -> tuple[np.ndarray, float]:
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


def optimise(evaluate: Evaluate, n: int, starts: Sequence[tuple[np.ndarray, float]],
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
        if _less(fx, best_f):
            best_x, best_f = x, fx
    if not np.isfinite(best_f):
        nan = np.full(d, np.nan)
        return SliceOptimum(nan, np.full((n, n), np.nan), np.inf, np.zeros(d, np.int8),
                            nan, jg, xg, f.points)
    best_x, best_f = _snap(f, best_x, best_f, n)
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
        if not _less(fx, best_f):
            break
        best_x, best_f = _snap(f, x, fx, n)
        active, mult = certify(f, best_x, best_f)
    return SliceOptimum(best_x, policy_from_box(best_x, n), best_f, active, mult, jg, xg,
                        f.points)


def coarse_grid(n_points: int = COARSE_POINTS) -> np.ndarray:
    """Axis of the own start grid: n_points values from 0 to 1."""
    return np.linspace(0.0, 1.0, n_points)


def optimise_slice(evaluate: Evaluate, n: int, j_grid: np.ndarray | None = None,
                   p: np.ndarray | None = None, q: np.ndarray | None = None,
                   extra: Sequence[np.ndarray] = ()) -> SliceOptimum:
    """The optimum at one (D, alpha) from a start grid: for N = 2 the p x q grid J
    ``j_grid`` on axes ``p``, ``q`` (a sweep slice), else the own coarse grid evaluated
    here; for N >= 3 the :func:`random_starts`. ``extra``: more box starts (e.g. the
    optima of neighbouring alphas)."""
    if n == 2:
        if j_grid is None:
            p = q = coarse_grid()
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
    return optimise(evaluate, n, starts, h0, grid_best)


# --------------------------------------------------------------------------- boundaries


@dataclass(frozen=True)
class Boundary:
    """A change of the optimal policy's class between alpha_lo and alpha_hi (width <=
    ALPHA_XTOL): ``code_lo`` at alpha_lo, ``code_hi`` at alpha_hi; x_lo, x_hi (d,) and
    J_lo, J_hi: the optima there."""

    wait: int
    alpha_lo: float
    alpha_hi: float
    code_lo: int
    code_hi: int
    x_lo: np.ndarray
    x_hi: np.ndarray
    J_lo: float
    J_hi: float

    @property
    def alpha(self) -> float:
        return 0.5 * (self.alpha_lo + self.alpha_hi)

    def pack(self) -> np.ndarray:
        return np.concatenate([[self.wait, self.alpha_lo, self.alpha_hi, self.code_lo,
                                self.code_hi, self.J_lo, self.J_hi], self.x_lo, self.x_hi])

    @classmethod
    def unpack(cls, v: np.ndarray, d: int) -> "Boundary":
        v = np.asarray(v, float)
        return cls(int(v[0]), float(v[1]), float(v[2]), int(v[3]), int(v[4]), v[7:7 + d],
                   v[7 + d:7 + 2 * d], float(v[5]), float(v[6]))


def locate_boundary(classify: Callable[[float], int], lo: float, hi: float, code_lo: int,
                    code_hi: int, xtol: float = ALPHA_XTOL) -> tuple[float, float, int, int]:
    """Bisection on the class: (lo, hi, class at lo, class at hi) with hi - lo <= xtol.

    ``classify(alpha)`` is the class of the optimum at alpha; the classes at lo and hi
    differ. A third class found in between becomes the new ``hi`` end (the first change
    above lo is located).
    """
    if code_lo == code_hi:
        raise ValueError("locate_boundary: the classes at both ends are equal")
    for _ in range(MAX_BISECTIONS):
        if hi - lo <= xtol:
            break
        mid = 0.5 * (lo + hi)
        c = classify(mid)
        if c == code_lo:
            lo = mid
        else:
            hi, code_hi = mid, c
    return lo, hi, code_lo, code_hi


def class_changes(codes: np.ndarray) -> list[int]:
    """Indices k with codes[k] != codes[k + 1] (1-D)."""
    codes = np.asarray(codes)
    return [int(k) for k in np.flatnonzero(codes[1:] != codes[:-1])]


# --------------------------------------------------------------------------- orchestration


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


def _digest(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _base_key(scenario, start: str) -> dict:
    return {"what": "optimize", "physics": scenario.physics_sha256(),
            "n_sensors": n_sensors(scenario), "start": start,
            "tol": repr(min(float(scenario.tol), REFINE_TOL)),
            "max_iter": int(scenario.max_iter), "optimizer": OPTIMIZER_VERSION,
            "solver": _solver_version(scenario)}


def _solver_version(scenario) -> str:
    from ..workflows.sweep import solver_version

    return solver_version(scenario)


def slice_key(scenario, wait: int, alpha: float, start: str) -> str:
    """Cache key of one (D, alpha) optimum: physics, D, alpha, the start grid, solver and
    optimiser versions."""
    return _digest({**_base_key(scenario, start), "wait": int(wait), "alpha": repr(float(alpha))})


def boundary_key(scenario, wait: int, lo: float, hi: float, x_lo, x_hi) -> str:
    """Cache key of the bisections between two slice optima (value: rows of
    (alpha_lo, alpha_hi, class below, class above))."""
    return _digest({**_base_key(scenario, "coarse"), "what": "optimize-boundary",
                    "wait": int(wait), "lo": repr(float(lo)), "hi": repr(float(hi)),
                    "x_lo": [repr(float(v)) for v in x_lo],
                    "x_hi": [repr(float(v)) for v in x_hi], "xtol": repr(ALPHA_XTOL)})


def classify(opt: SliceOptimum, waits: np.ndarray) -> int:
    """Regime code of an optimum."""
    usage = sensor_usage(opt.policy, waits)
    return regime_code(opt.policy, usage, opt.J)


def _slice_task(ev: PolicyEvaluator, task, wait, alpha, j_grid, p, q, parent_pid=None):
    if parent_pid is not None:
        from ..workflows.parallel import quiet_worker

        quiet_worker(parent_pid)
    opt = optimise_slice(ev.at(wait, alpha), ev.n_sensors, j_grid, p, q)
    return task, opt.pack()


def bisect_boundary(ev: PolicyEvaluator, waits: np.ndarray, wait: int, lo: float, hi: float,
                    x_lo: np.ndarray, x_hi: np.ndarray, code_lo: int, code_hi: int,
                    j_lo: float = np.nan, j_hi: float = np.nan,
                    samples: list | None = None) -> list[Boundary]:
    """Every class change between alpha = lo and hi (optima x_lo, x_hi; classes code_lo,
    code_hi), each located by bisection (:class:`Boundary` rows, lowest first).

    The first change above lo is located; if the class found just above it is not yet
    code_hi, the search goes on from there to hi, and so on (a class that appears and
    vanishes again between two bisection points is not seen). The optimum at each
    midpoint starts from the own coarse grid and the optima at both current ends; each is
    appended to ``samples`` (if given) as (alpha, J*, class, x*).
    """
    found: list[Boundary] = []
    left = (np.asarray(x_lo, float), float(j_lo))
    right = (np.asarray(x_hi, float), float(j_hi))
    while len(found) < 8:
        ends = {"lo": left, "hi": right}

        def at(a: float) -> int:
            opt = optimise_slice(ev.at(wait, a), ev.n_sensors,
                                 extra=[ends["lo"][0], ends["hi"][0]])
            code = classify(opt, waits)
            ends["lo" if code == code_lo else "hi"] = (opt.x, opt.J)
            if samples is not None:
                samples.append((a, opt.J, code, opt.x))
            return code

        a_lo, a_hi, c_lo, c_hi = locate_boundary(at, lo, hi, code_lo, code_hi)
        (xl, jl), (xh, jh) = ends["lo"], ends["hi"]
        found.append(Boundary(int(wait), a_lo, a_hi, c_lo, c_hi, xl, xh, float(jl), float(jh)))
        if c_hi == code_hi:
            break
        lo, code_lo, left = a_hi, c_hi, ends["hi"]
    return found


def _boundary_task(ev, task, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi,
                   parent_pid=None):
    if parent_pid is not None:
        from ..workflows.parallel import quiet_worker

        quiet_worker(parent_pid)
    samples: list = []
    rows = bisect_boundary(ev, waits, wait, lo, hi, x_lo, x_hi, code_lo, code_hi, j_lo, j_hi,
                           samples)
    return task, pack_boundaries(rows, samples, ev.n_sensors)


def pack_boundaries(rows: list[Boundary], samples: list, n: int) -> np.ndarray:
    """One 2-D float array (the cache entry of a bisection task): boundary rows
    [0, *Boundary.pack()] and sample rows [1, alpha, J, class, *x, NaN padding]."""
    d = box_dim(n)
    width = 1 + 7 + 2 * d
    out = np.full((len(rows) + len(samples), width), np.nan)
    for r, b in enumerate(rows):
        out[r, 0] = 0.0
        out[r, 1:] = b.pack()
    for r, (a, j, c, x) in enumerate(samples, start=len(rows)):
        out[r, 0] = 1.0
        out[r, 1:4] = (a, j, c)
        out[r, 4:4 + d] = x
    return out


def unpack_boundaries(v: np.ndarray, n: int, wait: int) -> tuple[list[Boundary], list]:
    """Inverse of :func:`pack_boundaries`: (boundaries, [(wait, alpha, J, class, x)])."""
    d = box_dim(n)
    v = np.asarray(v, float)
    rows = [Boundary.unpack(r[1:], d) for r in v if r[0] == 0.0]
    samples = [(int(wait), float(r[1]), float(r[2]), int(r[3]), r[4:4 + d]) for r in v
               if r[0] == 1.0]
    return rows, samples


def _run(func, calls: list[tuple], n_jobs: int, backend: str | None) -> Iterable:
    """Yield func(*args) results as they finish (in this process for one job or task)."""
    from ..workflows.parallel import as_finished

    return as_finished(func, calls, n_jobs, len(calls), backend)


def run_optimize(scenario, sweep=None, cache=None, n_jobs: int = -1,
                 progress: Callable[[int, int], None] | None = None,
                 backend: str | None = None) -> OptimizeResult:
    """The optimum at every (D, alpha) of the scenario and the regime boundaries per D.

    ``sweep``: a ``store.SweepData`` made with the same physics (checked) holding every
    (D, alpha) of the scenario; its p-q slices are the start grids. Without it, N = 2
    starts from the own COARSE_POINTS^2 grid. ``cache``: a ``store.SliceCache``; every
    finished slice and boundary is put there at once (so an interrupted run resumes).
    ``progress(done, total)`` runs in this process.
    """
    n = n_sensors(scenario)
    d = box_dim(n)
    wait = np.asarray(scenario.wait, dtype=np.int64)
    alpha = np.asarray(scenario.alpha, dtype=float)
    n_d, n_a = len(wait), len(alpha)
    index = None
    if sweep is not None:
        from ..workflows.sweep import optimum_from_sweep

        if n != 2:
            from ..errors import UserError

            raise UserError(f"{sweep.info.path}: a p-q sweep cannot start a {n}-sensor "
                            "optimisation; run optimize without --sweep")
        index = {}
        for i, dd in enumerate(wait):
            for k, a in enumerate(alpha):
                optimum_from_sweep(sweep, scenario, int(dd), float(a))  # physics, presence
                index[i, k] = (int(np.flatnonzero(sweep.wait == dd)[0]),
                               int(np.flatnonzero(np.abs(sweep.alpha - a) <= 1e-9)[0]))
        start = _digest({"p": [repr(float(v)) for v in sweep.p],
                         "q": [repr(float(v)) for v in sweep.q],
                         "tol": repr(float(sweep.tol))})
        start_grid = (f"sweep p-q grid {len(sweep.p)} x {len(sweep.q)} "
                      f"({sweep.info.path.name})")
    else:
        start = f"coarse {COARSE_POINTS}" if n == 2 else f"random seed {START_SEED}"
        start_grid = (f"own {COARSE_POINTS} x {COARSE_POINTS} p-q grid" if n == 2 else
                      f"{len(random_starts(n))} starts (seed {START_SEED})")
    packed = np.full((n_d, n_a), None, dtype=object)
    todo = []
    for i in range(n_d):
        for k in range(n_a):
            key = slice_key(scenario, wait[i], alpha[k], start)
            hit = cache.get(key) if cache is not None else None
            if hit is not None and hit.shape == (3 + 4 * d + n * n,):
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
        ev = evaluator_for(scenario)  # compiles (or loads) the kernel it needs, once
        calls = []
        for i, k, key in todo:
            if index is not None:
                si, sk = index[i, k]
                grid = (np.asarray(sweep.J[si, sk]), np.asarray(sweep.p), np.asarray(sweep.q))
            else:
                grid = (None, None, None)
            calls.append((ev, (i, k, key), int(wait[i]), float(alpha[k])) + grid)
        for (i, k, key), value in _run(_slice_task, calls, n_jobs, backend):
            packed[i, k] = value
            if cache is not None:
                cache.put(key, value)
            done += 1
            if progress:
                progress(done, total)
    opts = [[SliceOptimum.unpack(packed[i, k], n) for k in range(n_a)] for i in range(n_d)]
    waits = [sensor_waits(scenario, int(dd)) for dd in wait]
    regime = np.array([[classify(o, waits[i]) for o in row] for i, row in enumerate(opts)],
                      dtype=np.int64).reshape(n_d, n_a)
    # boundaries: one bisection per class change on the alpha axis
    b_todo, b_found = [], {}
    for i in range(n_d):
        for k in class_changes(regime[i]):
            o_lo, o_hi = opts[i][k], opts[i][k + 1]
            key = boundary_key(scenario, wait[i], alpha[k], alpha[k + 1], o_lo.x, o_hi.x)
            hit = cache.get(key) if cache is not None else None
            if hit is not None and hit.ndim == 2 and hit.shape[1] == 8 + 2 * d \
                    and np.any(hit[:, 0] == 0.0):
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
            ev = evaluator_for(scenario)
        calls = [(ev, (i, k, key), waits[i], int(wait[i]), float(alpha[k]), float(alpha[k + 1]),
                  opts[i][k].x, opts[i][k + 1].x, int(regime[i, k]), int(regime[i, k + 1]),
                  opts[i][k].J, opts[i][k + 1].J)
                 for i, k, key in b_todo]
        for (i, k, key), value in _run(_boundary_task, calls, n_jobs, backend):
            b_found[i, k] = value
            if cache is not None:
                cache.put(key, value)
            done += 1
            if progress:
                progress(done, total)
    boundaries, samples = [], []
    for (i, k), value in sorted(b_found.items()):
        rows, smp = unpack_boundaries(value, n, int(wait[i]))
        boundaries.extend(rows)
        samples.extend(smp)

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
        boundaries=boundaries, samples=samples, start_grid=start_grid,
        n_cached=n_cached, n_computed=total - n_cached)


def result_arrays(result: OptimizeResult) -> tuple[dict, dict, dict]:
    """(arrays, boundaries, samples) of a result in the layout of ``store.write_optimize``."""
    arrays = {name: getattr(result, name) for name in
              ("policy", "J_star", "usage", "regime", "x", "active", "multiplier", "J_grid",
               "x_grid")}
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
                        "(D, alpha): pattern search in the box of free probabilities from "
                        "the start grid's optimum and other starts, KKT certificate of the "
                        "active bounds, regime boundaries by bisection in alpha"),
        "optimizer_version": OPTIMIZER_VERSION,
        "start_grid": result.start_grid,
        "start_seed": START_SEED,
        "tol": min(float(scenario.tol), REFINE_TOL),
        "max_iter": int(scenario.max_iter),
        "h_min": H_MIN,
        "alpha_xtol": ALPHA_XTOL,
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
