"""The optimum of a policy by descent on the exact gradient of the bound, and its exact KKT
certificate.

The alternative to the pattern search of :mod:`securetrack_cli.policy.search` where the
bound's derivatives are exact and cheap (:func:`securetrack_cli.bound.gradient.gradient_points`,
:func:`securetrack_cli.policy.evaluator.box_gradient`, compiled for both kernels): each
start is refined by a projected quasi-Newton method in the box [0, 1]^d of
:mod:`securetrack_cli.policy.box` ((p, q) for two sensors; for N >= 3 the stick-breaking
coordinates of each row's simplex) (BFGS on the free coordinates, J and dJ/dx one-sided
into the box on its faces; :func:`descend`), interior coordinates are finished by Newton
steps (:func:`polish`); the best point is snapped onto nearby bounds and the tie rule as the pattern
search does (:func:`~securetrack_cli.policy.search.snap`); the KKT multiplier of each
active bound is the exact inward derivative there (0 exactly where J does not depend on the
coordinate: p = 0 for q, q = 0 for p).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .box import box_dim
from .search import (NOISE_RTOL, SliceOptimum, clearly_less, policy_from_box, snap)

#: Bumped whenever the descent could give different numbers for the same inputs.
DESCENT_VERSION = "1"
#: Own start grid per coordinate: the grid only has to put a start in each basin of J,
#: the descent does the rest (the pattern search's is COARSE_POINTS).
DESCENT_POINTS = 11
#: (x (K, d)) -> (J (K,), dJ/dx, dJ/dalpha (K, d + 1)); J = +inf (NaN derivatives) where
#: it diverges.
Gradient = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: The descent's settings (:func:`descend`): the free derivatives' stopping level
#: relative to J; the predicted decrease below which nothing is left to gain (relative
#: to J, far below the solver's noise: on a flat bound J moves by 1e-13 relative over
#: 1e-4 in q, and a test at the noise stopped the descent at a corner whose one-sided
#: derivative was still negative); the first step (a tenth of the box); Armijo's
#: constant, backtracking halvings and steps per start.
PGTOL_REL = 1e-14
NOISE_DECREASE = 1e-17
FIRST_STEP = 0.1
ARMIJO = 1e-4
MAX_HALVINGS = 30
MAX_ITER = 200
#: Step of the curvature estimate of :func:`polish` (a difference of exact gradients).
CURVATURE_STEP = 1e-6
#: A multiplier of an active bound below -MULT_RTOL * J is a descent direction into the
#: box (the search goes on from there); above it the bound is active or J flat in it.
MULT_RTOL = 1e-12


class Oracle:
    """J and its gradient at single points, counting them; +inf where J diverges."""

    def __init__(self, grad: Gradient):
        self.grad = grad
        self.points = 0
        self.seen: dict = {}

    def __call__(self, x: np.ndarray, full: bool = False) -> tuple[float, np.ndarray]:
        """(J, dJ/dx) at x, with dJ/dalpha too if ``full``; a point asked for again (a
        projected step clipped onto the same corner) is not solved again."""
        x = np.clip(np.asarray(x, float), 0.0, 1.0)
        key = tuple(float(v) for v in x)
        if key not in self.seen:
            self.points += 1
            j, g = self.grad(x[None, :])
            self.seen = {key: (float(j[0]), np.asarray(g[0], float))}  # the last point only
        j, g = self.seen[key]
        if not np.isfinite(j) or not np.all(np.isfinite(g[:2])):
            return np.inf, np.zeros(x.size + 1 if full else x.size)
        return j, (g if full else g[:x.size])

    def values(self, x: np.ndarray) -> np.ndarray:
        """J at points (K, d), NaN as +inf (the pattern search's convention)."""
        x = np.atleast_2d(x)
        self.points += len(x)
        j = np.asarray(self.grad(x)[0], float)
        return np.where(np.isnan(j), np.inf, j)


def descend(oracle: Oracle, x0: np.ndarray) -> tuple[np.ndarray, float]:
    """The local minimum of J in [0, 1]^d reached from x0: (x, J(x)).

    Projected quasi-Newton: the coordinates on a bound whose derivative points out of the
    box are held (the binding set), the others move along -H g (H the BFGS inverse
    Hessian of the free coordinates, learnt afresh, from a step of at most FIRST_STEP,
    whenever the binding set changes or -H g is not a descent direction), projected onto
    the box, with Armijo backtracking (parabolic steps). Stops when
    the free derivatives are below PGTOL_REL * J, when the predicted decrease is below
    the solver's noise, when no step decreases J, or after MAX_ITER steps."""
    x = np.clip(np.asarray(x0, float), 0.0, 1.0)
    f, g = oracle(x)
    if not np.isfinite(f):
        return x, np.inf
    h, held = None, None
    for _ in range(MAX_ITER):
        free = ~(((x <= 0.0) & (g > 0)) | ((x >= 1.0) & (g < 0)))
        gf = np.where(free, g, 0.0)
        if np.max(np.abs(gf)) <= PGTOL_REL * abs(f):
            break
        if held is None or not np.array_equal(free, held):
            h, held = None, free  # another binding set: its curvature is learnt afresh
        if h is None:
            h = np.eye(x.size) * (FIRST_STEP / np.max(np.abs(gf)))
        d = -(h @ gf) * free
        if not gf @ d < 0:  # not a descent direction: steepest descent again
            h = np.eye(x.size) * (FIRST_STEP / np.max(np.abs(gf)))
            d = -(h @ gf) * free
        if -(gf @ d) <= NOISE_DECREASE * abs(f):
            break  # what is left to gain is below the solver's noise
        t, accepted = 1.0, False
        for _ in range(MAX_HALVINGS):
            xn = np.clip(x + t * d, 0.0, 1.0)
            if np.array_equal(xn, x) or -t * (gf @ d) <= NOISE_DECREASE * abs(f):
                break  # no move left, or one whose gain would be below the noise
            fn, gn = oracle(xn)
            slope = g @ (xn - x)
            if np.isfinite(fn) and fn <= f + ARMIJO * slope:
                accepted = True
                break
            # the minimum of the parabola through f, its slope and fn, within [t/10, t/2]
            curv = fn - f - slope
            t *= (min(0.5, max(0.1, -slope / (2 * curv))) if np.isfinite(fn) and curv > 0
                  else 0.1)
        if not accepted:
            break
        sk, yk = (xn - x) * free, (gn - g) * free  # the free coordinates' curvature only
        sy = sk @ yk
        if sy > 0:  # BFGS update of the inverse Hessian
            rho = 1.0 / sy
            v = np.eye(x.size) - rho * np.outer(sk, yk)
            h = v @ h @ v.T + rho * np.outer(sk, sk)
        x, f, g = xn, fn, gn
    return x, f


def polish(oracle: Oracle, x: np.ndarray, fx: float,
           sweeps: int = 3) -> tuple[np.ndarray, float]:
    """Newton steps on dJ/dx_k = 0 for each interior coordinate (curvature from the exact
    gradient at x and at x + CURVATURE_STEP e_k), each kept if J is not worse (within the
    solver's noise) and |dJ/dx_k| falls: where J is flat the descent's last steps are
    decided by J's noise, a Newton step on the exact derivative is not."""
    x = x.copy()
    _, g = oracle(x)
    for _ in range(sweeps):
        moved = False
        for k in range(x.size):
            if not (0.0 < x[k] < 1.0) or g[k] == 0.0:
                continue
            h = CURVATURE_STEP if x[k] + CURVATURE_STEP <= 1.0 else -CURVATURE_STEP
            y = x.copy()
            y[k] += h
            curv = (oracle(y)[1][k] - g[k]) / h
            if not curv > 0:
                continue
            y = x.copy()
            y[k] = min(max(x[k] - g[k] / curv, 0.0), 1.0)
            if abs(y[k] - x[k]) > 1e3 * CURVATURE_STEP:
                continue
            fy, gy = oracle(y)
            if np.isfinite(fy) and fy <= fx * (1 + NOISE_RTOL) and abs(gy[k]) < abs(g[k]):
                x, fx, g, moved = y, min(fx, fy), gy, True
        if not moved:
            break
    return x, fx


def certify_exact(oracle: Oracle, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact KKT certificate of the box at x: (active (d,) int8, multiplier (d,), gradient
    (d + 1,): dJ/dx, dJ/dalpha). Active 1 on the lower bound (multiplier dJ/dx_k,
    one-sided), 2 on the upper (multiplier -dJ/dx_k: J's inward slope); interior
    coordinates 0 and NaN."""
    _, g = oracle(x, full=True)
    active = np.zeros(x.size, dtype=np.int8)
    mult = np.full(x.size, np.nan)
    for k in range(x.size):
        if x[k] == 0.0:
            active[k], mult[k] = 1, g[k]
        elif x[k] == 1.0:
            active[k], mult[k] = 2, -g[k]
    return active, mult, g


def optimize_descent(grad: Gradient, starts: Sequence[tuple[np.ndarray, float]],
                     grid_best: tuple[np.ndarray, float] | None = None,
                     n: int = 2) -> SliceOptimum:
    """Minimise J over the switching matrices of N = ``n`` sensors from box starts
    [(x, J(x)), ...] (see the module docstring); the grid optimum ``grid_best`` (default
    the first start) is returned itself if nothing better was found."""
    oracle = Oracle(grad)
    d = box_dim(n)
    if grid_best is None:
        grid_best = starts[0] if starts else (np.full(d, np.nan), np.inf)
    xg, jg = np.asarray(grid_best[0], float), float(grid_best[1])
    best_x, best_f = xg, np.inf
    for x0, _ in starts:
        x, fx = descend(oracle, np.asarray(x0, float))
        if clearly_less(fx, best_f):
            best_x, best_f = x, fx
    if not np.isfinite(best_f):
        nan = np.full(d, np.nan)
        return SliceOptimum(nan, np.full((n, n), np.nan), np.inf, np.zeros(d, np.int8), nan,
                            jg, xg, oracle.points, np.full(d + 1, np.nan))
    best_x, best_f = snap(oracle.values, best_x, best_f, n)
    best_x, best_f = polish(oracle, best_x, best_f)
    active, mult, grad_x = certify_exact(oracle, best_x)
    for _ in range(3):  # a negative multiplier: J decreases into the box, descend from there
        bad = active.astype(bool) & (mult < -MULT_RTOL * abs(best_f))
        if not bad.any():
            break
        x0 = best_x.copy()
        x0[bad] += np.where(active[bad] == 1, 1.0, -1.0) * 1e-6
        x, fx = descend(oracle, x0)
        if not clearly_less(fx, best_f):
            break
        best_x, best_f = snap(oracle.values, x, fx, n)
        active, mult, grad_x = certify_exact(oracle, best_x)
    mult = np.where(active.astype(bool) & (np.abs(mult) <= NOISE_RTOL * abs(best_f)), 0.0,
                    mult)
    return SliceOptimum(best_x, policy_from_box(best_x, n), best_f, active, mult, jg, xg,
                        oracle.points, grad_x)
