"""A plain, obviously correct solver of eq. (22), kept as the yardstick for the fast one.

Value iteration of eq. (22) over all m = D + 3 modes of eq. (5), one point at a time, on
the full matrices, started at Y = 0:

    Y_j <- sum_i p_ij pi_i g_j(Y_i / pi_i)      (terms with pi_i = 0 are 0)

The iterates increase monotonically to the fixed point. It stops when the estimated
remaining error, (last increment) * r / (1 - r) with r the ratio of the last two
increments, is below ``tol`` relative; it reports +inf when the trace exceeds
DIVERGENCE_RATIO * tr(W) or ``max_iter`` is reached without converging.
Used by the tests and ``benchmarks/bench_sweep.py``; never by the tool itself.
"""
from __future__ import annotations

import numpy as np

from ..model.chain import mode_matrices, stationary_distribution, transition_matrix
from ..model.system import System
from .limits import DIVERGENCE_RATIO


def j_est_reference(system: System, p: float, q: float, alpha: float, wait: int,
                    tol: float = 1e-10, max_iter: int = 200_000) -> float:
    """tr(sum_j Y_j) at the fixed point of eq. (22), by plain value iteration over the
    m = D + 3 modes of eq. (5), for a system of the paper's structure."""
    mats = system.paper_matrices()
    if mats is None:
        raise ValueError("j_est_reference: the system is not of the paper's structure")
    a, w, c, v_gps, v_camera = mats
    if p + q == 0:
        return float("nan")
    P = transition_matrix(p, q, alpha, wait)
    pi = stationary_distribution(p, q, alpha, wait)
    cs, rs = mode_matrices(c, v_gps, v_camera, wait)
    return _value_iteration(P, pi, list(zip(cs, rs)), a, w, tol, max_iter)


def j_est_reference_general(system, policy: np.ndarray, alpha: float, wait: int,
                            tol: float = 1e-10, max_iter: int = 200_000) -> float:
    """The same plain value iteration for a general scenario (:class:`scenario.System`):
    every mode of the unfolded chain (policy phase x jam state, :func:`chain.chain_modes`),
    full matrices, per-mode (C_j, R_j) of :func:`chain.mode_measurement`, no decoupling and
    no folding. ``policy`` (N, N) is the switching matrix."""
    from ..model.chain import unfolded_chain

    chain = unfolded_chain(system, np.asarray(policy, dtype=float), alpha, wait)
    if chain is None:
        return float("nan")
    P, pi, meas = chain
    return _value_iteration(P, pi, meas, system.a, system.w, tol, max_iter)


def _value_iteration(P: np.ndarray, pi: np.ndarray, meas: list, a: np.ndarray, w: np.ndarray,
                     tol: float, max_iter: int) -> float:
    """Y_j <- sum_i p_ij pi_i g_j(Y_i / pi_i) from Y = 0 (eqs. 21-22) until the stopping rule
    of the module docstring; meas[j] = (C_j, R_j), a mode with C_j = 0 (or no rows)
    measures nothing."""
    m, n = P.shape[0], a.shape[0]
    y = np.zeros((m, n, n))
    limit = DIVERGENCE_RATIO * np.trace(w)
    j_old, inc_old = 0.0, None
    for _ in range(max_iter):
        new = np.zeros_like(y)
        for j in range(m):
            c, r = meas[j]
            for i in range(m):
                if P[i, j] == 0.0 or pi[i] <= 0.0:
                    continue
                x = y[i] / pi[i]  # Pibar_i
                g = a @ x @ a.T + w  # g_j of eq. (21)
                if c.shape[0] and np.any(c):
                    g = g - a @ x @ c.T @ np.linalg.solve(c @ x @ c.T + r, c @ x @ a.T)
                new[j] += P[i, j] * pi[i] * g
        y = 0.5 * (new + np.transpose(new, (0, 2, 1)))
        j_new = float(np.trace(y.sum(axis=0)))
        if not np.isfinite(j_new) or j_new > limit:
            return float("inf")
        inc = j_new - j_old
        if inc_old is not None and inc_old > 0:
            rate = inc / inc_old
            if rate < 1 and inc * rate / (1 - rate) <= tol * j_new and inc <= tol * j_new:
                return j_new
        if inc == 0.0:
            return j_new
        j_old, inc_old = j_new, inc
    return float("inf")
