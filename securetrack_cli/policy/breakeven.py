"""The break-even value of a design parameter: where the optimal policy's regime changes
as a parameter theta of the system (a sensor's noise scale, a sample time) moves, at one
(D, alpha).

Between all-S1 (regime 1, p* = 0) and mixed (3) the change is continuous: the multiplier
of p >= 0 on the tie line p = 0, phi(theta) = min_q dJ/dp(0+, q; theta) (the condition of
:func:`securetrack_cli.policy.exact.condition`, from the exact derivatives of
:mod:`securetrack_cli.bound.gradient`), crosses zero; all-S1 is locally optimal iff
phi >= 0. Its root is found by Brent's method in the bracket [theta_lo, theta_hi] of two
study values with those regimes, and certified by the regime of the global optimum at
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
METHODS = ("derivative", "bisection")

#: theta -> (the evaluator of the system at theta, the selectable sensors' waits (N,))
EvaluatorAt = Callable[[float], "tuple[PolicyEvaluator, np.ndarray]"]


def kkt_multiplier(ev: PolicyEvaluator, wait: int, alpha: float) -> float:
    """phi = min over q of dJ/dp(0+, q) at (D, alpha): >= 0 iff all-S1 is locally optimal
    (two sensors)."""
    def g(p, q, a):
        return gradient_points(ev.system, p, q, alpha=a, wait=wait, max_iter=ev.max_iter)

    return float(condition(g, frozenset({1, 3}))(alpha)[0])


def regime_at(at: EvaluatorAt, wait: int, alpha: float, theta: float) -> int:
    """Regime code of the global optimum at (D, alpha) of the system at theta."""
    ev, waits = at(theta)
    return regime_of(ev.optimum(wait, alpha), waits)


def break_even(at: EvaluatorAt, wait: int, alpha: float, lo: float, hi: float,
               regime_lo: int, regime_hi: int) -> tuple[float, float, float, int, int, str]:
    """The parameter value in [lo, hi] where the regime at (D, alpha) first changes from
    ``regime_lo`` (at lo) on the way to ``regime_hi`` (at hi): (value, value_lo, value_hi,
    regime below, regime above, method). The first change is separated by bisection to
    COARSE_XTOL of the bracket; an all-S1 <-> mixed change is then the certified root of
    phi ('derivative': value_lo, value_hi = value -+ CERT_STEP); any other, or a root not
    certified, is bisected on to CERT_STEP ('bisection': value the bracket's middle)."""
    from scipy.optimize import brentq

    def regime(theta: float) -> int:
        return regime_at(at, wait, alpha, theta)

    a, b, r_a, r_b = lo, hi, regime_lo, regime_hi
    if {r_a, r_b} != {1, 3}:
        a, b, r_a, r_b = locate_boundary(regime, lo, hi, r_a, r_b,
                                         xtol=COARSE_XTOL * (hi - lo))
    if {r_a, r_b} == {1, 3}:
        def phi(theta: float) -> float:
            return kkt_multiplier(at(theta)[0], wait, alpha)

        f_a, f_b = phi(a), phi(b)
        if np.isfinite(f_a) and np.isfinite(f_b) and f_a * f_b <= 0:
            root = float(brentq(phi, a, b, xtol=ROOT_XTOL, rtol=4 * np.finfo(float).eps))
            below, above = root - CERT_STEP, root + CERT_STEP
            if lo <= below and above <= hi and regime(below) == r_a and regime(above) == r_b:
                return root, below, above, r_a, r_b, "derivative"
    a, b, r_a, r_b = locate_boundary(regime, a, b, r_a, r_b, xtol=CERT_STEP)
    return 0.5 * (a + b), a, b, r_a, r_b, "bisection"
