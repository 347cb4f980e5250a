"""The one adapter from a system to the policy searches: J_est of switching matrices, its
exact gradient in (p, q), and the optimum at one (D, alpha) by the chosen search."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .box import box_dim, policy_from_box, policy_jacobian
from .descent import DESCENT_POINTS, optimize_descent
from .search import Evaluate, SliceOptimum, optimize_slice


@dataclass(frozen=True, eq=False)
class PolicyEvaluator:
    """J_est of switching matrices for one system: the one place the searches call the bound.

    ``system``: the estimation side of the MJLS (:class:`~securetrack_cli.model.system.System`;
    the bound picks its kernel). ``at(wait, alpha)`` returns ``evaluate(policies (K, N, N))
    -> J (K,)``; ``search``: 'gradient' (descent on the exact gradient) or 'pattern'
    (:mod:`securetrack_cli.policy.search`), used by :meth:`optimum`.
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
        """``grad(x (K, d)) -> (J (K,), dJ/dx, dJ/dalpha (K, d + 1))`` in box coordinates:
        for two sensors (p, q) (:func:`securetrack_cli.bound.gradient.gradient_arrays`),
        for N >= 3 :func:`box_gradient`."""
        wait, alpha = int(wait), float(alpha)
        work: dict = {}  # the kernel's buffers: each call warm-starts from the last
        if self.n_sensors != 2:
            return lambda x: box_gradient(self.system, self.n_sensors, x, alpha=alpha,
                                          wait=wait, tol=self.tol, max_iter=self.max_iter,
                                          work=work)

        def grad(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            from ..bound.gradient import gradient_arrays

            x = np.atleast_2d(np.asarray(x, dtype=float))
            j, g = gradient_arrays(self.system, x[:, 0], x[:, 1], alpha=alpha, wait=wait,
                                   tol=self.tol, max_iter=self.max_iter, work=work)
            return j, g

        return grad

    def optimum(self, wait: int, alpha: float, j_grid: np.ndarray | None = None,
                p: np.ndarray | None = None, q: np.ndarray | None = None,
                extra: Sequence[np.ndarray] = (), own_starts: bool = True) -> SliceOptimum:
        """The optimum at one (D, alpha) by this evaluator's search
        (:func:`~securetrack_cli.policy.search.optimize_slice`; the gradient search's own
        start grid is DESCENT_POINTS^2; without ``own_starts``, from ``extra`` alone)."""
        evaluate = self.at(wait, alpha)
        if self.search == "gradient":
            grad, n = self.gradient_at(wait, alpha), self.n_sensors
            return optimize_slice(evaluate, n, j_grid, p, q, extra,
                                  refine=lambda starts, best: optimize_descent(grad, starts,
                                                                                best, n),
                                  grid_points=DESCENT_POINTS, own_starts=own_starts)
        return optimize_slice(evaluate, self.n_sensors, j_grid, p, q, extra,
                              own_starts=own_starts)


def box_gradient(system, n: int, x: np.ndarray, *, alpha: float, wait: int, tol: float,
                 max_iter: int, work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J (K,) and (K, d + 1) dJ/dx, dJ/dalpha at box points x (K, d) of N = ``n`` >= 3
    sensors: the compiled adjoint along the columns of dP/dx
    (:func:`securetrack_cli.bound.solve.gradient_matrices`,
    :func:`~securetrack_cli.policy.box.policy_jacobian`), one-sided into the box on its
    faces. Where a direction makes a transient mode recurrent (a coordinate on a bound,
    alpha at 0 or 1) the derivative is the limit of the interior one, extrapolated
    (Richardson) from FACE_STEP and 2 FACE_STEP inside; what is still missing, from the
    adjoint in numpy (:func:`securetrack_cli.bound.gradient.gradient_policy`). ``work``: a
    dict one caller keeps across calls at this alpha (the kernel's warm starts)."""
    from ..bound.gradient import gradient_policy
    from ..bound.paper import FACE_STEP
    from ..bound.solve import gradient_matrices

    def compiled(xs, a):
        pols = policy_from_box(xs, n)
        jac = np.array([policy_jacobian(xi, n) for xi in xs]).reshape(
            (len(xs), box_dim(n), n, n))
        return gradient_matrices(system, pols, jac, alpha=a, wait=wait, tol=tol,
                                 max_iter=max_iter, work=work if a == alpha else None)

    x = np.clip(np.atleast_2d(np.asarray(x, dtype=float)), 0.0, 1.0)
    d, h = box_dim(n), FACE_STEP
    j, g = compiled(x, alpha)
    face = np.isfinite(j)[:, None] & np.isnan(g[:, :d]) & ((x == 0.0) | (x == 1.0))
    ii, kk = np.nonzero(face)
    if ii.size:  # every face's two inside points in one call
        pts = np.repeat(x[ii], 2, axis=0)
        inward = np.where(x[ii, kk] == 0.0, 1.0, -1.0)
        pts[np.arange(pts.shape[0]), np.repeat(kk, 2)] += (
            np.repeat(inward, 2) * np.tile([h, 2 * h], ii.size))
        _, inside = compiled(pts, alpha)
        rows = np.arange(ii.size)
        g[ii, kk] = 2 * inside[0::2][rows, kk] - inside[1::2][rows, kk]
    if alpha in (0.0, 1.0):
        idx = np.flatnonzero(np.isfinite(j) & np.isnan(g[:, d]))
        if idx.size:
            side = 1.0 if alpha == 0.0 else -1.0
            _, g1 = compiled(x[idx], alpha + side * h)
            _, g2 = compiled(x[idx], alpha + 2 * side * h)
            g[idx, d] = 2 * g1[:, d] - g2[:, d]
    for i in np.flatnonzero(np.isfinite(j) & ~np.all(np.isfinite(g), axis=1)):
        r = gradient_policy(system, policy_from_box(x[i], n), alpha=alpha, wait=wait,
                            tol=tol, max_iter=max_iter)
        dx = np.einsum("kij,ij->k", policy_jacobian(x[i], n), r.dP)
        g[i] = np.where(np.isfinite(g[i]), g[i], np.concatenate([dx, [r.dalpha]]))
    g[~np.isfinite(j)] = np.nan
    return j, g
