"""Regime boundaries of two-sensor policies from the exact derivatives of the bound.

A change of the optimal policy's regime along alpha is either continuous (the optimum
leaves a face of the box: a KKT multiplier of the constrained regime crosses zero) or a
jump between two local minima (their J cross). With the exact sensitivities of
:mod:`securetrack_cli.bound.gradient` both are roots of smooth scalar functions:

* all-GPS (1) <-> mixed (3): phi(alpha) = min_q dJ/dp(0+, q), the multiplier of p >= 0
  on the tie line p = 0 (J(0, q) does not depend on q); all-GPS is locally optimal iff
  phi >= 0;
* mixed (3) <-> periodic (7): phi(alpha) = -max(dJ/dp(1-, 1), dJ/dq(1, 1-)), the smaller
  multiplier of p <= 1, q <= 1;
* mixed (3) <-> all-camera (2): phi(alpha) = min_p dJ/dq(p, 0+);
* anything else, and a condition whose root is not certified (the paper's D = 2, where
  p* jumps from 0 to 0.148): the crossing psi(alpha) = J_a(alpha) - J_b(alpha) of the two
  local minima tracked from the optima at both ends, found by Newton's method with
  dpsi/dalpha = dJ/dalpha(x_a) - dJ/dalpha(x_b) (envelope theorem at a KKT point),
  safeguarded by bisection.

Each root is certified by the regime of the global optimum (:meth:`PolicyEvaluator.optimum`,
as the bisection uses) at root -+ 1e-7, else -+ 1e-6 (CERT_EPS); a root that is not is not
reported (the caller then bisects).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..bound.gradient import Gradient, gradient_arrays, gradient_points
from .regimes import ALPHA_XTOL, Boundary, bisect_boundary, regime_of
from .evaluator import PolicyEvaluator

#: The regime changes are first separated by bisection to this.
COARSE_XTOL = 1e-3
#: Classes are certified at the root -+ the first of these that shows them (the second
#: is the bisection's own resolution, ALPHA_XTOL).
CERT_EPS = (1e-7, 1e-6)
#: Alpha resolution of the roots.
ROOT_XTOL = 1e-12
#: Smallest p (q) of the inner minimisation along the tie lines (p + q = 0 has no J).
_TIE_MIN = 1e-3
_MAX_NEWTON = 40
#: Derivative evaluations one boundary may take before it is bisected instead (the
#: paper's Fig. 2 takes 8-126).
MAX_GRADIENTS = 200


def _tie_min(f: Callable[[float], float], hint: float | None = None) -> tuple[float, float]:
    """(min, argmin) of f over [_TIE_MIN, 1] (bounded Brent plus the end 1)."""
    from scipy.optimize import minimize_scalar

    if hint is not None:
        return f(hint), hint
    res = minimize_scalar(f, bounds=(_TIE_MIN, 1.0), method="bounded",
                          options={"xatol": 1e-5})
    end = f(1.0)
    return (float(end), 1.0) if end <= res.fun else (float(res.fun), float(res.x))


class _OverBudget(Exception):
    """More than MAX_GRADIENTS derivative evaluations for one boundary."""


def _budgeted(system, wait: int, limit: int) -> Callable:
    """g(p, q, alpha) -> Gradient, raising _OverBudget after ``limit`` calls. On the
    general kernel each alpha's calls warm-start from its last (the tie-line searches
    and the local minima probe one alpha many times); the paper kernel's start cold, as
    its pinned boundaries were found."""
    from ..bound.solve import capabilities

    calls = [0]
    works: dict | None = {} if capabilities(system).kernel == "general" else None

    def g(p, q, a):
        calls[0] += 1
        if calls[0] > limit:
            raise _OverBudget
        if works is None:
            return gradient_points(system, p, q, alpha=a, wait=wait)
        j, d = gradient_arrays(system, np.array([p], float), np.array([q], float), alpha=a,
                               wait=wait, work=works.setdefault(float(a), {}))
        return Gradient(float(j[0]), *(float(v) for v in d[0]))

    return g


def condition(g: Callable, pair: frozenset) -> Callable | None:
    """phi(alpha, hint) of the continuous change between the regimes of ``pair`` (see the
    module docstring; the constrained regime is locally optimal iff phi >= 0), returning
    (phi, argmin on the tie line); None for a pair that has no such condition.
    ``g(p, q, alpha)`` is the :class:`~securetrack_cli.bound.gradient.Gradient`."""

    if pair == frozenset({1, 3}):
        return lambda a, hint=None: _tie_min(lambda q: g(0.0, q, a).dp, hint)
    if pair == frozenset({2, 3}):
        return lambda a, hint=None: _tie_min(lambda p: g(p, 0.0, a).dq, hint)
    if pair == frozenset({3, 7}):
        def phi(a, hint=None):
            d = g(1.0, 1.0, a)
            return -max(d.dp, d.dq), None
        return phi
    return None


def _root(phi: Callable, lo: float, hi: float) -> float | None:
    """Root of phi(alpha) -> (value, argmin) in [lo, hi] by Brent's method, or None if
    phi has no sign change there. The tie-line argmin found at both ends is kept inside
    when it is the same end point (checked again at the root)."""
    from scipy.optimize import brentq

    (f_lo, h_lo), (f_hi, h_hi) = phi(lo), phi(hi)
    if not (np.isfinite(f_lo) and np.isfinite(f_hi)) or f_lo * f_hi > 0:
        return None
    hint = h_lo if h_lo is not None and h_lo == h_hi == 1.0 else None
    root = brentq(lambda a: phi(a, hint)[0], lo, hi, xtol=ROOT_XTOL, rtol=1e-15)
    if hint is not None and phi(root)[1] != hint:  # the tie-line minimum moved inside
        root = brentq(lambda a: phi(a)[0], lo, hi, xtol=ROOT_XTOL, rtol=1e-15)
    return float(root)


def _local_min(grad: Callable, alpha: float, x0: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The local minimum of J in the (p, q) box from x0 (the descent of
    :mod:`securetrack_cli.policy.descent` on the exact gradient ``grad(p, q, alpha)``):
    (x, J, dJ/dalpha there)."""
    from .descent import Oracle, descend, polish

    def gradients(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = grad(x[0, 0], x[0, 1], alpha)
        return np.array([g.J]), np.array([[g.dp, g.dq, g.dalpha]])

    oracle = Oracle(gradients)
    x, f = descend(oracle, np.asarray(x0, float))
    if np.isfinite(f):
        x, f = polish(oracle, x, f)
    j, g = oracle(x, full=True)
    return x, float(j), float(g[2])


def crossing(grad: Callable, lo: float, hi: float, x_a: np.ndarray,
             x_b: np.ndarray) -> float | None:
    """The alpha in [lo, hi] where the local minima tracked from x_a (better at lo) and x_b
    (better at hi) have equal J, by Newton's method safeguarded by bisection; None if
    there is none. Where only one of the two minima exists (the other's descent falls into
    it), alpha is on that minimum's side of the crossing."""
    x_a, x_b = np.asarray(x_a, float), np.asarray(x_b, float)

    def psi(alpha):
        xa, ja, da = _local_min(grad, alpha, x_a)
        xb, jb, db = _local_min(grad, alpha, x_b)
        if not (np.isfinite(ja) and np.isfinite(jb)):
            return np.nan, None
        if np.max(np.abs(xa - xb)) < 1e-3:  # one minimum: whose?
            near_a = np.max(np.abs(xa - x_a)) <= np.max(np.abs(xa - x_b))
            return (-1.0 if near_a else 1.0), None
        return ja - jb, da - db

    a, b = lo, hi
    f_a, s_a = psi(a)
    f_b, s_b = psi(b)
    if not (f_a < 0 < f_b):
        return None
    alpha, f, slope = (a, f_a, s_a) if s_a is not None else (b, f_b, s_b)
    for _ in range(_MAX_NEWTON):
        new = alpha - f / slope if slope else np.nan
        if not (a < new < b):
            new = 0.5 * (a + b)
        if b - a <= ROOT_XTOL or (slope is not None and abs(new - alpha) <= ROOT_XTOL):
            return float(new)
        alpha = new
        f, s = psi(alpha)
        if not np.isfinite(f):
            return None
        if f < 0:
            a = alpha
        else:
            b = alpha
        slope = s
    return None


def exact_boundaries(ev: PolicyEvaluator, waits: np.ndarray, wait: int, lo: float, hi: float,
                     x_lo: np.ndarray, x_hi: np.ndarray, regime_lo: int, regime_hi: int,
                     j_lo: float = np.nan, j_hi: float = np.nan,
                     samples: list | None = None) -> list[Boundary]:
    """Every regime change between alpha = lo and hi (optima x_lo, x_hi; regimes regime_lo,
    regime_hi), lowest first: the changes are first separated by bisection to COARSE_XTOL
    (:func:`bisect_boundary`, its optima appended to ``samples``), then each is the
    certified root of its derivative condition or crossing (:class:`Boundary` with
    ``root`` and ``method``, the regimes checked at root -+ CERT_EPS); one that is neither
    is bisected on to ALPHA_XTOL (method 'bisection'). Two-sensor scenarios; for more
    every change is bisected.

    On the general kernel, whose start grid costs a hundred times the paper's, the
    bisection's midpoints start from the optima at the current ends alone (a local search,
    :func:`located`), and every change is then confirmed by the full search: the
    roots' certificates for two sensors, the regimes at both ends of each bracket for
    more; anything not confirmed is searched again as on the paper kernel."""
    from ..bound.solve import capabilities

    if capabilities(ev.system).kernel == "general":
        first = len(samples) if samples is not None else 0
        rows = located(ev, waits, wait, lo, hi, x_lo, x_hi, regime_lo, regime_hi, j_lo, j_hi,
                       samples, local=True)
        if rows is not None:
            return rows
        if samples is not None:  # the local search's optima are not kept
            del samples[first:]
    return located(ev, waits, wait, lo, hi, x_lo, x_hi, regime_lo, regime_hi, j_lo, j_hi,
                   samples, local=False)


def located(ev: PolicyEvaluator, waits: np.ndarray, wait: int, lo: float, hi: float,
            x_lo: np.ndarray, x_hi: np.ndarray, regime_lo: int, regime_hi: int, j_lo: float,
            j_hi: float, samples: list | None, local: bool) -> list[Boundary] | None:
    """:func:`exact_boundaries` with the bisection's midpoints started from the own start
    grid and the ends' optima (``local`` False) or from the ends' optima alone; None if a
    change the local bisection found is not confirmed by the full search."""
    coarse = bisect_boundary(ev, waits, wait, lo, hi, x_lo, x_hi, regime_lo, regime_hi, j_lo,
                             j_hi, samples, xtol=COARSE_XTOL if ev.n_sensors == 2
                             else ALPHA_XTOL, own_starts=not local)
    if ev.n_sensors != 2:
        if not local:
            return coarse
        try:
            return [_confirmed(ev, waits, row, samples) for row in coarse]
        except _Unconfirmed:
            return None
    out = []
    for row in coarse:
        exact = _one(ev, ev.system, waits, wait, row.alpha_lo, row.alpha_hi, row.x_lo,
                     row.x_hi, row.regime_lo, row.regime_hi)
        if exact is None:
            if local:
                return None
            exact = bisect_boundary(ev, waits, wait, row.alpha_lo, row.alpha_hi, row.x_lo,
                                    row.x_hi, row.regime_lo, row.regime_hi, row.J_lo, row.J_hi,
                                    samples)
        else:
            exact = [exact]
        out.extend(exact)
    return out


class _Unconfirmed(Exception):
    """The full search disagrees with a local bisection's regime."""


def _confirmed(ev, waits, row: Boundary, samples: list | None) -> Boundary:
    """``row`` of a local bisection with both ends' optima by the full search (their
    samples replaced); raises _Unconfirmed if their regimes are not the row's."""
    hint = [row.x_lo, row.x_hi]
    below = ev.optimum(row.wait, row.alpha_lo, extra=hint)
    above = ev.optimum(row.wait, row.alpha_hi, extra=hint)
    if regime_of(below, waits) != row.regime_lo or regime_of(above, waits) != row.regime_hi:
        raise _Unconfirmed
    if samples is not None:
        for k, (a, _, c, _) in enumerate(samples):
            for alpha, opt in ((row.alpha_lo, below), (row.alpha_hi, above)):
                if a == alpha and c == regime_of(opt, waits):
                    samples[k] = (a, opt.J, c, opt.x)
    return Boundary(row.wait, row.alpha_lo, row.alpha_hi, row.regime_lo, row.regime_hi,
                    below.x, above.x, float(below.J), float(above.J))


def _certify(ev, waits, wait, root, method, x_hint, regime_lo, regime_hi) -> Boundary | None:
    """The boundary at ``root`` if the optimum's regime is regime_lo at root - eps and regime_hi
    at root + eps for the first eps of CERT_EPS that shows it, else None. (Near a
    continuous change the optimum leaves the face linearly in alpha - root and J by its
    square, which a flat bound hides in the search's noise within 1e-7.)"""
    for eps in CERT_EPS:
        below = ev.optimum(wait, root - eps, extra=x_hint)
        above = ev.optimum(wait, root + eps, extra=x_hint)
        if regime_of(below, waits) == regime_lo and regime_of(above, waits) == regime_hi:
            return Boundary(int(wait), root - eps, root + eps, regime_lo, regime_hi, below.x,
                            above.x, float(below.J), float(above.J), root=root,
                            method=method)
    return None


def _one(ev, system, waits, wait, lo, hi, x_lo, x_hi, regime_lo, regime_hi) -> Boundary | None:
    """The one regime change in [lo, hi]: a certified root of its derivative condition,
    else a certified crossing, else None (also past MAX_GRADIENTS evaluations)."""
    hint = [x_lo, x_hi]
    grad = _budgeted(system, wait, MAX_GRADIENTS)
    try:
        phi = condition(grad, frozenset({regime_lo, regime_hi}))
        if phi is not None:
            root = _root(phi, lo, hi)
            if root is not None:
                row = _certify(ev, waits, wait, root, "derivative", hint, regime_lo, regime_hi)
                if row is not None:
                    return row
        root = crossing(grad, lo, hi, x_lo, x_hi)
    except _OverBudget:
        return None
    if root is not None:
        return _certify(ev, waits, wait, root, "crossing", hint, regime_lo, regime_hi)
    return None
