"""The bound of eq. (22) along a trajectory: the same recursion with a time-varying A_k
that repeats after a lap (the Jacobians of the quadrotor's step along a circle).

With A_k in place of A, the per-mode iteration of eqs. (21)-(22),

    Y_j(k+1) = sum_i p_ij pi_i g_j^k(Y_i(k) / pi_i),
    g_j^k(X) = A_k X A_k' + W - A_k X C_j' (C_j X C_j' + R_j)^-1 C_j X A_k',

has no fixed point but a periodic orbit (one lap of K steps); it is reached from Y = 0
by iterating whole laps until the state at the lap's start stops moving, and its
time average J_traj = (1/K) sum_k tr(sum_j Y_j(k)) takes the place of J_est. With
A_k = A for every k it is J_est (the tests check it against :mod:`reference`). Remark 3
(the policy does not depend on the reference) no longer holds: A_k, and so J_traj, depend
on the lap.

Plain numpy, one policy at a time; a yardstick and a study, not a sweep kernel.
"""
from __future__ import annotations

import numpy as np

from ..model.chain import unfolded_chain
from ..model.system import System
from .limits import DIVERGENCE_RATIO


def j_est_periodic(system: System, policy: np.ndarray, alpha: float, wait: int,
                   a_lap: np.ndarray, tol: float = 1e-9, max_laps: int = 500) -> float:
    """J_traj of the module docstring for the switching matrix ``policy`` (N, N) (for the
    paper's two sensors P = [[1-p, p], [q, 1-q]]) at (alpha, wait), with A_k = a_lap[k mod K]
    (K, n, n). Returns +inf if the orbit diverges, NaN without a unique stationary law."""
    policy = np.asarray(policy, dtype=float)
    a_lap = np.asarray(a_lap, dtype=float)
    chain = unfolded_chain(system, policy, alpha, wait)
    if chain is None:
        return float("nan")
    P, pi, meas = chain
    w = np.asarray(system.w, dtype=float)
    m, n = P.shape[0], w.shape[0]
    live = pi > 0
    y = np.zeros((m, n, n))
    limit = DIVERGENCE_RATIO * np.trace(w)
    start_old = None
    for _ in range(max_laps):
        total = 0.0
        start = y.copy()
        for a in a_lap:
            x = np.zeros_like(y)
            x[live] = y[live] / pi[live][:, None, None]      # Pibar_i
            ax = a @ x                                       # (m, n, n)
            base = ax @ a.T + w
            new = np.zeros_like(y)
            for j in range(m):
                c, r = meas[j]
                g = base
                if c.shape[0] and np.any(c):
                    cx = c @ x                               # (m, b, n)
                    s = cx @ c.T + r
                    g = base - (ax @ c.T) @ np.linalg.solve(s, cx @ a.T)
                weights = P[:, j] * pi
                new[j] = np.einsum("i,ikl->kl", weights, g)
            y = 0.5 * (new + np.transpose(new, (0, 2, 1)))
            total += float(np.trace(y.sum(axis=0)))
            if not np.isfinite(total) or np.trace(y.sum(axis=0)) > limit:
                return float("inf")
        if start_old is not None:
            moved = np.abs(y - start).max()
            if moved <= tol * max(np.abs(y).max(), 1e-300):
                return total / len(a_lap)
        start_old = start
    return float("inf")
