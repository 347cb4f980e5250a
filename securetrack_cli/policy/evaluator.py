"""The one adapter from a system to the policy searches: J_est of switching matrices, its
exact gradient in (p, q), and the optimum at one (D, alpha) by the chosen search."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .descent import DESCENT_POINTS, optimize_descent
from .search import Evaluate, SliceOptimum, optimize_slice


@dataclass(frozen=True, eq=False)
class PolicyEvaluator:
    """J_est of switching matrices for one system: the one place the searches call the bound.

    ``system``: the estimation side of the MJLS (:class:`~securetrack_cli.model.system.System`;
    the bound picks its kernel). ``at(wait, alpha)`` returns ``evaluate(policies (K, N, N))
    -> J (K,)``; ``search``: 'gradient' (descent on the exact gradient, two sensors) or
    'pattern' (:mod:`securetrack_cli.policy.search`), used by :meth:`optimum`.
    """

    system: object
    n_sensors: int
    tol: float
    max_iter: int
    search: str = "pattern"

    def at(self, wait: int, alpha: float) -> Evaluate:
        wait, alpha = int(wait), float(alpha)

        def evaluate(policies: np.ndarray) -> np.ndarray:
            from ..bound.solve import j_est_matrices

            pol = np.asarray(policies, dtype=float).reshape(-1, self.n_sensors, self.n_sensors)
            if not len(pol):
                return np.zeros(0)
            return np.asarray(j_est_matrices(self.system, pol, alpha=alpha, wait=wait,
                                             tol=self.tol, max_iter=self.max_iter), float)

        return evaluate

    def gradient_at(self, wait: int, alpha: float):
        """``grad(x (K, 2)) -> (J (K,), dJ/dp, dJ/dq, dJ/dalpha (K, 3))`` of a two-sensor
        system (:func:`securetrack_cli.bound.gradient.gradient_arrays`)."""
        if self.n_sensors != 2:
            raise ValueError("gradient_at: the gradient in (p, q) needs two sensors")
        wait, alpha = int(wait), float(alpha)
        work: dict = {}  # the kernel's buffers: each call warm-starts from the last

        def grad(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            from ..bound.gradient import gradient_arrays

            x = np.atleast_2d(np.asarray(x, dtype=float))
            j, g = gradient_arrays(self.system, x[:, 0], x[:, 1], alpha=alpha, wait=wait,
                                   tol=self.tol, max_iter=self.max_iter, work=work)
            return j, g

        return grad

    def optimum(self, wait: int, alpha: float, j_grid: np.ndarray | None = None,
                p: np.ndarray | None = None, q: np.ndarray | None = None,
                extra: Sequence[np.ndarray] = ()) -> SliceOptimum:
        """The optimum at one (D, alpha) by this evaluator's search
        (:func:`~securetrack_cli.policy.search.optimize_slice`; the gradient search's own
        start grid is DESCENT_POINTS^2)."""
        evaluate = self.at(wait, alpha)
        if self.search == "gradient" and self.n_sensors == 2:
            grad = self.gradient_at(wait, alpha)
            return optimize_slice(evaluate, 2, j_grid, p, q, extra,
                                  refine=lambda starts, best: optimize_descent(grad, starts,
                                                                                best),
                                  grid_points=DESCENT_POINTS)
        return optimize_slice(evaluate, self.n_sensors, j_grid, p, q, extra)
