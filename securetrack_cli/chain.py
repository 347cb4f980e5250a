"""The sensor-selection Markov chain (paper Section III, Fig. 1, eq. 5) and its modes (eq. 6).

States are numbered 1..m as in the paper, m = D + 3: 1 = GPS, no attack; 2 = GPS under
attack; 3..D+2 = camera computing (no measurement); D+3 = camera measuring (for D = 0,
state 3 measures). Arrays index them 0..m-1.
"""
from __future__ import annotations

import numpy as np


def n_modes(wait: int) -> int:
    """m = D + 3."""
    return int(wait) + 3


def transition_matrix(p: float, q: float, alpha: float, wait: int) -> np.ndarray:
    """P = [p_ij] of eq. (5), shape (m, m); rows sum to 1.

    GPS (1, 2) -> camera (3) w.p. p, else GPS again, attacked w.p. alpha; camera waiting
    states step deterministically; the measuring camera state m -> GPS w.p. q, else
    starts a new camera cycle in state 3.
    """
    m = n_modes(wait)
    P = np.zeros((m, m))
    for i in (0, 1):
        P[i, 0] = (1.0 - p) * (1.0 - alpha)
        P[i, 1] = (1.0 - p) * alpha
        P[i, 2] = p
    for i in range(2, m - 1):
        P[i, i + 1] = 1.0
    P[m - 1, 0] = q * (1.0 - alpha)
    P[m - 1, 1] = q * alpha
    P[m - 1, 2] += 1.0 - q
    return P


def stationary_distribution(p: float | np.ndarray, q: float | np.ndarray, alpha: float,
                            wait: int) -> np.ndarray:
    """Closed-form stationary distribution pi of eq. (5), shape (..., m).

    With g = q / (q + (D+1) p): pi_1 = (1-alpha) g, pi_2 = alpha g, and each of the D+1
    camera states has (1 - g) / (D+1) = p / (q + (D+1) p). Unique for every p + q > 0
    (p = 0 or q = 0 make one sensor's states transient); NaN at p = q = 0, where the chain
    has two closed classes and no unique limit. At p = q = 1 the chain is periodic; pi
    still solves pi P = pi.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    m = n_modes(wait)
    denom = q + (wait + 1) * p
    with np.errstate(invalid="ignore", divide="ignore"):
        gps = np.where(denom > 0, q / np.where(denom > 0, denom, 1.0), np.nan)
        cam = np.where(denom > 0, p / np.where(denom > 0, denom, 1.0), np.nan)
    out = np.empty(np.broadcast(p, q).shape + (m,))
    out[..., 0] = (1.0 - alpha) * gps
    out[..., 1] = alpha * gps
    out[..., 2:] = cam[..., None]
    return out


def measuring_modes(wait: int) -> tuple[int, int]:
    """0-based indices of the modes that receive a measurement: GPS (state 1), camera (m)."""
    return 0, n_modes(wait) - 1


def mode_matrices(c: np.ndarray, v_gps: np.ndarray, v_camera: np.ndarray,
                  wait: int) -> tuple[np.ndarray, np.ndarray]:
    """(C_i, R_i) for i = 1..m of eq. (6), shapes (m, b, n) and (m, b, b).

    C_1 = C_m = C with R_1 = V1 and R_m = V2; every other mode receives nothing, modelled
    exactly as C_i = 0 (the sigma^2 -> infinity limit of the paper). R_i there is set to
    V1 only to keep it invertible; with C_i = 0 it has no effect.
    """
    m = n_modes(wait)
    cs = np.zeros((m,) + c.shape)
    rs = np.broadcast_to(v_gps, (m,) + v_gps.shape).copy()
    gps, cam = measuring_modes(wait)
    cs[gps] = c
    cs[cam] = c
    rs[cam] = v_camera
    return cs, rs


def sample_modes(p: float, q: float, wait: int, attack: np.ndarray,
                 switch: np.ndarray) -> np.ndarray:
    """Sample chain paths r_0..r_{K-1} (1-based, as in the paper) driven by common random numbers.

    ``attack`` (runs, K) bool is the i.i.d. Bernoulli(alpha) attack sequence a_k and
    ``switch`` (runs, K) uniforms in [0, 1) decide the sensor switches, so two policies
    fed the same arrays face the same attacks. The chain starts on the GPS: r_0 = 1 + a_0.
    A GPS state at k switches to the camera at k+1 if switch[k+1] < p; the measuring camera
    state returns to the GPS if switch[k+1] < q; entering the GPS, r = 1 + a_{k+1}.
    Returns int8 array (runs, K).
    """
    attack = np.asarray(attack, dtype=bool)
    runs, steps = attack.shape
    m = n_modes(wait)
    r = np.empty((runs, steps), dtype=np.int16)
    cur = 1 + attack[:, 0].astype(np.int16)
    r[:, 0] = cur
    for k in range(1, steps):
        gps = cur <= 2
        meas = cur == m
        to_cam = gps & (switch[:, k] < p)
        to_gps = (gps & ~to_cam) | (meas & (switch[:, k] < q))
        nxt = np.where(to_gps, 1 + attack[:, k].astype(np.int16), 0)
        nxt = np.where(to_cam | (meas & ~to_gps), 3, nxt)
        waiting = (cur >= 3) & (cur < m)
        nxt = np.where(waiting, cur + 1, nxt)
        r[:, k] = nxt
        cur = nxt
    return r.astype(np.int8) if m < 127 else r


# ------------------------------------------------------------------ general sampling
# (simulate's Monte Carlo on a general scenario: N selectable sensors, bursty jamming)


def sample_jam(u_attack: np.ndarray, alpha: float, memory: float = 0.0) -> np.ndarray:
    """Jam sequence a_k (runs, K) bool from uniforms ``u_attack`` (runs, K) in [0, 1).

    memory c = 0 (Bernoulli, eq. 4): a_k = u_k < alpha, i.i.d. Otherwise the two-state
    chain of :meth:`scenario.Attack.jam_matrix`: a_0 = u_0 < alpha (its stationary law),
    a_k = u_k < P(jammed | a_{k-1}), i.e. alpha + c (1 - alpha) after a jammed step and
    alpha (1 - c) after a clear one. Both thresholds equal alpha exactly at c = 0, so
    c = 0 gives the Bernoulli draws bit for bit.
    """
    u = np.asarray(u_attack, dtype=float)
    stay = alpha + memory * (1.0 - alpha)   # P(jammed next | jammed)
    enter = alpha * (1.0 - memory)          # P(jammed next | clear)
    a = np.empty(u.shape, dtype=bool)
    a[:, 0] = u[:, 0] < alpha
    for k in range(1, u.shape[1]):
        a[:, k] = u[:, k] < np.where(a[:, k - 1], stay, enter)
    return a


def switch_thresholds(policy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Targets (N, N-1) and cumulative thresholds (N, N-1) of a switching matrix P (N, N):
    row i lists the sensors j != i in increasing order and the running sums of P[i, j]."""
    policy = np.asarray(policy, dtype=float)
    n = policy.shape[0]
    targets = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.int64)
    thresholds = np.cumsum(np.take_along_axis(policy, targets, axis=1), axis=1)
    return targets.reshape(n, n - 1), thresholds.reshape(n, n - 1)


def sample_phases(policy: np.ndarray, waits, switch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Policy phase paths of N selectable sensors driven by common random numbers.

    ``policy`` P (N, N): after sensor i measures (or tries to and is jammed) the next is
    sensor j with probability P[i, j]; ``waits`` (N,) their waits w_i: sensor i spends
    phases 0..w_i of each cycle, measuring at phase w_i only; choosing i again (P[i, i])
    restarts its cycle at phase 0. ``switch`` (runs, K) uniforms: at the measuring phase at
    step k-1 the sensor moves to target j if switch[k] falls in j's slot of the
    cumulative thresholds of :func:`switch_thresholds` (j != i in increasing order), else
    stays. Starts on S1 at phase 0. For N = 2 (P = [[1-p, p], [q, 1-q]]) this is exactly
    :func:`sample_modes`' rule (S1 -> S2 if u < p, S2 -> S1 if u < q).
    Returns (sensor (runs, K) int 0-based, phase (runs, K) int).
    """
    switch = np.asarray(switch, dtype=float)
    runs, steps = switch.shape
    waits = np.asarray(waits, dtype=np.int64)
    targets, thresholds = switch_thresholds(policy)
    sensor = np.zeros((runs, steps), dtype=np.int64)
    phase = np.zeros((runs, steps), dtype=np.int64)
    cur_s = np.zeros(runs, dtype=np.int64)
    cur_p = np.zeros(runs, dtype=np.int64)
    for k in range(1, steps):
        measuring = cur_p == waits[cur_s]
        slot = np.sum(switch[:, k, None] >= thresholds[cur_s], axis=1)
        move = measuring & (slot < targets.shape[1])
        nxt_s = np.where(move, targets[cur_s, np.minimum(slot, targets.shape[1] - 1)], cur_s)
        cur_p = np.where(measuring, 0, cur_p + 1)
        cur_s = nxt_s
        sensor[:, k] = cur_s
        phase[:, k] = cur_p
    return sensor, phase
