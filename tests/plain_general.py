"""The bound of eq. (22) for a general scenario, written from the definitions alone.

Nothing of ``securetrack_cli`` is imported: the chain, the measurements, the stationary
distribution and the fixed point are built here from the paper (eqs. 4-6, 20-22) and
docs/method.md ("General scenarios", "Beyond the paper"), so a wrong transition or a wrong
measurement in the production chain cannot cancel out of a comparison with it.

* Selectable sensors S1..SN, each (C_k, R_k, d_k, jam_k): while S_k is in use the UAV goes
  through phases 0..d_k and S_k measures at phase d_k only; after that phase the next sensor
  is S_j with probability P[k, j] (the switching matrix).
* The jammer's state s (0 clear, 1 jammed) evolves at every step whatever sensor is in use:
  P(jammed next | jammed) = alpha + c (1 - alpha), P(jammed next | clear) = alpha (1 - c)
  (c = 0: the paper's i.i.d. jammer, eq. 4).
* Modes are every (k, phase, s), jam state kept everywhere (no lumping): m = 2 sum (d_k + 1).
* At a measuring phase the mode measures (C_k, R_k) if clear; if jammed, nothing
  (``loss``), (C_k, inflation R_k) (``noise``) or (C_k, R_k) (``none``). Other phases
  measure nothing.
* pi solves pi P = pi, sum pi = 1 (least squares on the stacked system); the fixed point of
  Y_j = sum_i p_ij pi_i g_j(Y_i / pi_i) (eq. 22, Y_j = pi_j Pibar_j, g_j of eq. 21) is
  reached by plain value iteration from Y = 0; J = tr sum_j Y_j.
"""
from __future__ import annotations

import itertools

import numpy as np


def modes(waits):
    """[(k, phase, s)] for every selectable sensor k, phase 0..d_k and jam state s."""
    return [(k, ph, s) for k, d in enumerate(waits) for ph in range(d + 1) for s in (0, 1)]


def jam_row(s: int, alpha: float, c: float) -> tuple[float, float]:
    """(P(clear next), P(jammed next)) from jam state s."""
    jammed_next = alpha + c * (1.0 - alpha) if s == 1 else alpha * (1.0 - c)
    return 1.0 - jammed_next, jammed_next


def chain(policy, waits, alpha: float, c: float = 0.0):
    """(mode list, transition matrix) of the unfolded chain."""
    ms = modes(waits)
    where = {md: i for i, md in enumerate(ms)}
    n = len(waits)
    T = np.zeros((len(ms), len(ms)))
    for i, (k, ph, s) in enumerate(ms):
        row = jam_row(s, alpha, c)
        if ph < waits[k]:
            nexts = [(k, ph + 1, 1.0)]
        else:
            nexts = [(j, 0, float(policy[k][j])) for j in range(n)]
        for (j, phj, w), s2 in itertools.product(nexts, (0, 1)):
            T[i, where[(j, phj, s2)]] += w * row[s2]
    return ms, T


def stationary(T: np.ndarray) -> np.ndarray:
    m = T.shape[0]
    lhs = np.vstack([T.T - np.eye(m), np.ones((1, m))])
    rhs = np.zeros(m + 1)
    rhs[-1] = 1.0
    pi, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    pi[np.abs(pi) < 1e-15] = 0.0
    return pi


def measurement(mode, sensors, waits, inflation: float):
    """(C, R) of a mode; (None, None) when it measures nothing."""
    k, ph, s = mode
    c_k, r_k, jam = sensors[k]
    if ph != waits[k]:
        return None, None
    if s == 1 and jam == "loss":
        return None, None
    if s == 1 and jam == "noise":
        return np.asarray(c_k, float), inflation * np.asarray(r_k, float)
    return np.asarray(c_k, float), np.asarray(r_k, float)


def j_bound(a, w, sensors, waits, policy, alpha: float, c: float = 0.0,
            inflation: float = 1.0, tol: float = 1e-12, max_iter: int = 200_000) -> float:
    """tr sum_j Y_j at the fixed point of eq. (22) for ``sensors`` [(C_k, R_k, jam_k)] with
    waits ``waits``, switching matrix ``policy`` (N, N), jam rate ``alpha``, jam memory
    ``c``, noise inflation ``inflation``; +inf if the iterates blow up."""
    a = np.asarray(a, float)
    w = np.asarray(w, float)
    ms, T = chain(policy, waits, alpha, c)
    pi = stationary(T)
    meas = [measurement(md, sensors, waits, inflation) for md in ms]
    m, n = len(ms), a.shape[0]
    live = pi > 0
    y = np.zeros((m, n, n))
    j_old = 0.0
    for it in range(max_iter):
        x = np.zeros_like(y)
        x[live] = y[live] / pi[live, None, None]            # Pibar_i
        prior = np.einsum("ab,ibc,dc->iad", a, x, a) + w     # A X A' + W, every i
        new = np.zeros_like(y)
        for j in range(m):
            cj, rj = meas[j]
            g = prior
            if cj is not None:
                axc = np.einsum("ab,ibc,dc->iad", a, x, cj)  # A X C'
                s = np.einsum("ab,ibc,dc->iad", cj, x, cj) + rj
                g = prior - axc @ np.linalg.solve(s, np.transpose(axc, (0, 2, 1)))
            weights = T[:, j] * pi
            new[j] = np.einsum("i,iab->ab", weights, g)
        y = 0.5 * (new + np.transpose(new, (0, 2, 1)))
        j_new = float(np.trace(y.sum(axis=0)))
        if not np.isfinite(j_new) or j_new > 1e12 * np.trace(w):
            return float("inf")
        if it > 10 and abs(j_new - j_old) <= tol * j_new:
            return j_new
        j_old = j_new
    return float("inf")
