"""Box coordinates of switching matrices: the free probabilities of an N x N
row-stochastic matrix P as a point of the box [0, 1]^(N(N-1)) (stick-breaking), and the
names of the coordinates and of their bound constraints. For N = 2 the coordinates are
eq. (5)'s (p, q) and P = [[1 - p, p], [q, 1 - q]].
"""
from __future__ import annotations

import math

import numpy as np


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


def policy_jacobian(x: np.ndarray, n: int) -> np.ndarray:
    """dP/dx of :func:`policy_from_box` at one box point x (d,): (d, N, N); each slice has
    rows summing to 0."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    out = np.zeros((box_dim(n), n, n))
    for i in range(n):
        cols = [c for c in range(n) if c != i]
        u = x[i * (n - 1):(i + 1) * (n - 1)]
        for m in range(n - 1):
            k = i * (n - 1) + m
            for kk, j in enumerate(cols):  # P[i, j_kk] = prod_{l < kk} (1 - u_l) u_kk
                if kk < m:
                    continue
                rest = math.prod([1.0 - u[l] for l in range(kk) if l != m])
                out[k, i, j] = rest if kk == m else -rest * u[kk]
            out[k, i, i] = -math.prod([1.0 - u[l] for l in range(n - 1) if l != m])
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
