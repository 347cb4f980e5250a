"""The break-even value of a design parameter: where the optimal policy's regime changes
as a parameter theta of the system (a sensor's noise scale, a sample time) moves, at one
(D, alpha).

Between all-S1 (regime 1, p* = 0) and mixed (3) the change is continuous: the multiplier
of p >= 0 on the tie line p = 0, phi(theta) = min_q dJ/dp(0+, q; theta) (the condition of
:func:`securetrack_cli.policy.exact.condition`, from the exact derivatives of
:mod:`securetrack_cli.bound.gradient`), crosses zero; all-S1 is locally optimal iff
phi >= 0 (mixed <-> all-S2 and mixed <-> periodic alike, with their multipliers). A jump
between two regimes of fixed policies (all-S1 (0, q), all-S2 (p, 0), periodic (1, 1)) is
where their J are equal. Each root is found by Brent's method in the bracket of two study
values with those regimes, and certified by the regime of the global optimum at
root -+ CERT_STEP. Any other change, and a root that is not certified, is bisected on the
regime to CERT_STEP (method 'bisection').
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..bound.gradient import gradient_points
from .evaluator import PolicyEvaluator
from .exact import condition
from .regimes import locate_boundary, regime_of

#: The regime is certified this far either side of a root (in the parameter's units).
CERT_STEP = 1e-6
#: The first change in a bracket is separated by bisection to this share of its width.
COARSE_XTOL = 1e-3
#: Parameter resolution of the roots.
ROOT_XTOL = 1e-12
#: How a break-even value was found (index = the stored method code).
METHODS = ("derivative", "crossing", "bisection")
#: The two-sensor regimes whose optimum is one fixed policy (p, q): all-S1 (J(0, q) does
#: not depend on q), all-S2 (J(p, 0) does not depend on p), periodic.
FIXED_POLICIES = {1: (0.0, 1.0), 2: (1.0, 0.0), 7: (1.0, 1.0)}
#: The regime pairs whose continuous change is a KKT multiplier crossing zero.
KKT_PAIRS = (frozenset({1, 3}), frozenset({2, 3}), frozenset({3, 7}))

#: theta -> (the evaluator of the system at theta, the selectable sensors' waits (N,))
EvaluatorAt = Callable[[float], "tuple[PolicyEvaluator, np.ndarray]"]


def kkt_multiplier(ev: PolicyEvaluator, wait: int, alpha: float,
                   pair: frozenset = frozenset({1, 3})) -> float:
    """The multiplier of the constraint between the regimes of ``pair`` at (D, alpha)
    (:func:`securetrack_cli.policy.exact.condition`; for all-S1 <-> mixed, min over q of
    dJ/dp(0+, q)): >= 0 iff the constrained regime is locally optimal (two sensors)."""
    def g(p, q, a):
        return gradient_points(ev.system, p, q, alpha=a, wait=wait, max_iter=ev.max_iter)

    return float(condition(g, pair)(alpha)[0])


def fixed_gap(ev: PolicyEvaluator, wait: int, alpha: float, code_a: int,
              code_b: int) -> float:
    """J of regime ``code_a``'s fixed policy minus J of ``code_b``'s at (D, alpha): zero
    where a jump between the two is a tie (:data:`FIXED_POLICIES`)."""
    pols = np.array([[[1 - p, p], [q, 1 - q]] for p, q in
                     (FIXED_POLICIES[code_a], FIXED_POLICIES[code_b])])
    j = ev.at(wait, alpha)(pols)
    return float(j[0] - j[1])


def regime_at(at: EvaluatorAt, wait: int, alpha: float, theta: float) -> int:
    """Regime code of the global optimum at (D, alpha) of the system at theta."""
    ev, waits = at(theta)
    return regime_of(ev.optimum(wait, alpha), waits)


def root_function(wait: int, alpha: float, r_a: int, r_b: int, n: int
                  ) -> tuple[Callable[[PolicyEvaluator], float], str] | None:
    """(f(evaluator), method) whose root in the parameter is the change from ``r_a`` to
    ``r_b``: the KKT multiplier ('derivative') or the gap of two fixed policies' J
    ('crossing'); None for any other change."""
    pair = frozenset({r_a, r_b})
    if n != 2:
        return None
    if pair in KKT_PAIRS:
        return (lambda ev: kkt_multiplier(ev, wait, alpha, pair)), "derivative"
    if pair <= set(FIXED_POLICIES):
        return (lambda ev: fixed_gap(ev, wait, alpha, r_a, r_b)), "crossing"
    return None


def break_even(at: EvaluatorAt, wait: int, alpha: float, lo: float, hi: float,
               regime_lo: int, regime_hi: int) -> tuple[float, float, float, int, int, str]:
    """The parameter value in [lo, hi] where the regime at (D, alpha) first changes from
    ``regime_lo`` (at lo) on the way to ``regime_hi`` (at hi): (value, value_lo, value_hi,
    regime below, regime above, method). The first change is separated by bisection to
    COARSE_XTOL of the bracket; then it is the certified root (Brent's method, regimes
    checked at root -+ CERT_STEP) of its KKT multiplier ('derivative') or of the gap of the
    two fixed policies' J ('crossing'); any other change, or a root not certified, is
    bisected on to CERT_STEP ('bisection': value the bracket's middle)."""
    from scipy.optimize import brentq

    def regime(theta: float) -> int:
        return regime_at(at, wait, alpha, theta)

    a, b, r_a, r_b = lo, hi, regime_lo, regime_hi
    if frozenset({r_a, r_b}) not in KKT_PAIRS:  # a jump: the first change may be another
        a, b, r_a, r_b = locate_boundary(regime, lo, hi, r_a, r_b,
                                         xtol=COARSE_XTOL * (hi - lo))
    found = root_function(wait, alpha, r_a, r_b, at(a)[0].n_sensors)
    if found is not None:
        f, method = found

        def phi(theta: float) -> float:
            return f(at(theta)[0])

        f_a, f_b = phi(a), phi(b)
        if np.isfinite(f_a) and np.isfinite(f_b) and f_a * f_b <= 0:
            root = float(brentq(phi, a, b, xtol=ROOT_XTOL, rtol=4 * np.finfo(float).eps))
            below, above = root - CERT_STEP, root + CERT_STEP
            if lo <= below and above <= hi and regime(below) == r_a and regime(above) == r_b:
                return root, below, above, r_a, r_b, method
    a, b, r_a, r_b = locate_boundary(regime, a, b, r_a, r_b, xtol=CERT_STEP)
    return 0.5 * (a + b), a, b, r_a, r_b, "bisection"
