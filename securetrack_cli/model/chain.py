"""The sensor-selection Markov chain (paper Section III, Fig. 1, eq. 5) and its modes (eq. 6).

States are numbered 1..m as in the paper, m = D + 3: 1 = GPS, no attack; 2 = GPS under
attack; 3..D+2 = camera computing (no measurement); D+3 = camera measuring (for D = 0,
state 3 measures). Arrays index them 0..m-1.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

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


# --------------------------------------------------------------------------- general chains
# Remark 2 (more sensors, any combination of attacks and waits) and Section VI (bursty
# jamming): a mode is (selectable sensor k, phase l, jam state s). Sensor k in use goes
# through phases 0..d_k and measures at phase d_k (the camera's D of eq. 3, d = 0 for a
# sensor that measures at once); at phase d_k the policy picks the next sensor j with
# probability policy[k, j] (staying restarts the cycle at phase 0). The jam state evolves
# at every step by Attack.jam_matrix. Under Bernoulli jamming the jam state is i.i.d., so
# it is kept only in modes whose measurement depends on it (the paper's modes 1 and 2);
# under bursty jamming the jammer remembers and every mode carries it.


#: Switching probabilities at or below this count as 0 for the uniqueness of the
#: stationary distribution (:func:`unique_stationary`).
LEAK_ZERO = 1e-12


@dataclass(frozen=True)
class Mode:
    """One state of the general chain: selectable sensor ``sensor`` (0-based, S1 = 0) at
    ``phase``; ``jam`` 0 clear, 1 jammed, -1 not tracked (Bernoulli, no effect here)."""

    sensor: int
    phase: int
    jam: int


def _jam_matters(system, k: int, phase: int, waits: tuple[int, ...]) -> bool:
    """Does the jam state change what mode (k, phase) measures?"""
    sensors = system.sensors
    if phase == waits[k] and sensors[system.selectable[k]].jam != "none":
        return True
    return any(sensors[i].jam != "none" for i in system.always_on)


def chain_modes(system, wait: int) -> tuple[Mode, ...]:
    """The modes of the general chain for S2's wait ``wait``, in the order (sensor, phase,
    jam). For the paper's system this is eq. (5)'s order: (S1, clear), (S1, jammed), then
    the camera's D + 1 phases.

    Kept with the system (a search asks at every point), and one tuple for all systems
    whose chains are equal (a system and its decoupled blocks), so comparing them is an
    identity test."""
    memo = system.__dict__.setdefault("_chain_modes", {})  # not a field: eq, repr unchanged
    wait = int(wait)
    if wait not in memo:
        waits = system.waits(wait)
        tracked = tuple(system.attack.model == "bursty" or _jam_matters(system, k, phase, waits)
                        for k, d in enumerate(waits) for phase in range(d + 1))
        memo[wait] = _modes(waits, tracked)
    return memo[wait]


@functools.lru_cache(maxsize=256)
def _modes(waits: tuple[int, ...], tracked: tuple[bool, ...]) -> tuple[Mode, ...]:
    """:func:`chain_modes` from the waits and, per (sensor, phase), whether the jam state
    is tracked."""
    out = []
    flags = iter(tracked)
    for k, d in enumerate(waits):
        for phase in range(d + 1):
            if next(flags):
                out.extend((Mode(k, phase, 0), Mode(k, phase, 1)))
            else:
                out.append(Mode(k, phase, -1))
    return tuple(out)


def free_coordinates(p, q) -> tuple[np.ndarray, np.ndarray]:
    """(p free, q free) of two-sensor policies, booleans: on q = 0 the chain of eq. (5)
    never leaves S2 once there, so nothing depends on p > 0 (p is free); on p = 0 it never
    leaves S1, so nothing depends on q > 0."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    return (q == 0.0) & (p > 0.0), (p == 0.0) & (q > 0.0)


def policy_matrix(p, q) -> np.ndarray:
    """The two-sensor switching matrix [[1-p, p], [q, 1-q]] of eq. (5), shape (..., 2, 2)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    p, q = np.broadcast_arrays(p, q)
    out = np.empty(p.shape + (2, 2))
    out[..., 0, 0] = 1.0 - p
    out[..., 0, 1] = p
    out[..., 1, 0] = q
    out[..., 1, 1] = 1.0 - q
    return out


def general_transition_matrix(system, policy: np.ndarray, alpha: float, wait: int,
                              modes: tuple[Mode, ...] | None = None) -> np.ndarray:
    """Transition matrix of the general chain, shape (..., m, m) for policy (..., N, N).

    For the paper's system and policy_matrix(p, q) this is eq. (5) exactly. Each entry is
    one product, weight x jam factor (weight: 1 along a wait, else the policy's entry;
    factor: the jam chain's row, alpha's marginal, or 1 where the jam is not tracked), set
    for every entry at once from :func:`_transition_layout`.
    """
    policy = np.asarray(policy, dtype=float)
    n_sel = policy.shape[-1]
    own = chain_modes(system, wait)
    modes = own if modes is None else modes
    if modes is own:  # kept with the system: no hashing of the modes per call
        memo = system.__dict__.setdefault("_transition_layouts", {})  # not a field
        key = (int(wait), n_sel)
        if key not in memo:
            memo[key] = _transition_layout(modes, tuple(system.waits(wait)), n_sel)
        rows, cols, weight, factor = memo[key]
    else:
        rows, cols, weight, factor = _transition_layout(modes, tuple(system.waits(wait)),
                                                        n_sel)
    factors = _jam_factors(system.attack, float(alpha))
    lead = policy.shape[:-2]
    weights = np.concatenate([policy.reshape(lead + (n_sel * n_sel,)),
                              np.ones(lead + (1,))], axis=-1)
    out = np.zeros(lead + (len(modes), len(modes)))
    out[..., rows, cols] = weights[..., weight] * factors[factor]
    return out


@functools.lru_cache(maxsize=1024)
def _jam_factors(attack, alpha: float) -> np.ndarray:
    """The jam factors of :func:`_transition_layout`'s entries: (1, the jam matrix
    row-major, 1 - alpha, alpha) (read only)."""
    jm = attack.jam_matrix(alpha)
    out = np.array([1.0, jm[0, 0], jm[0, 1], jm[1, 0], jm[1, 1], 1.0 - alpha, alpha])
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=256)
def _transition_layout(modes: tuple[Mode, ...], waits: tuple[int, ...], n_sel: int) -> tuple:
    """The entries of :func:`general_transition_matrix`: (rows, cols, weight, factor) with
    weight the index of the entry's policy element in the flattened (N * N) policy (N * N:
    the weight 1 of a wait), factor its jam factor's index in (1, jam matrix row-major,
    1 - alpha, alpha). Each (row, col) once: a mode's successors are distinct modes."""
    index = {(md.sensor, md.phase, md.jam): i for i, md in enumerate(modes)}
    rows, cols, weight, factor = [], [], [], []
    for i, md in enumerate(modes):
        waiting = md.phase < waits[md.sensor]
        targets = [(md.sensor, md.phase + 1)] if waiting else \
            [(j, 0) for j in range(len(waits))]
        for j, phase in targets:
            w = n_sel * n_sel if waiting else md.sensor * n_sel + j
            if (j, phase, -1) in index:
                entries = [(index[(j, phase, -1)], 0)]
            else:
                entries = [(index[(j, phase, s)], 1 + 2 * md.jam + s if md.jam >= 0 else 5 + s)
                           for s in (0, 1)]
            for col, f in entries:
                rows.append(i)
                cols.append(col)
                weight.append(w)
                factor.append(f)
    if len(set(zip(rows, cols))) != len(rows):
        raise ValueError("general_transition_matrix: an entry with two terms")
    return tuple(np.array(v, dtype=np.int64) for v in (rows, cols, weight, factor))


def unique_stationary(policy: np.ndarray) -> np.ndarray:
    """True where the switching matrix (..., N, N) has exactly one closed class, i.e.
    where the chain has a unique stationary distribution (p = q = 0 has two)."""
    policy = np.asarray(policy, dtype=float)
    n = policy.shape[-1]
    # a switching probability below LEAK_ZERO cannot be told from 0 in the stationary
    # equations (they become singular to working precision): it counts as 0 here
    links = policy > LEAK_ZERO
    if links.ndim == 3 and links.shape[0] == 1:  # one policy (a search's point): by pattern
        return np.array([_unique_pattern(links[0].tobytes(), n)])
    return _unique_links(links)


@functools.lru_cache(maxsize=4096)
def _unique_pattern(links: bytes, n: int) -> bool:
    """:func:`unique_stationary` of one policy's pattern of links (an (n, n) boolean
    array's bytes)."""
    return bool(_unique_links(np.frombuffer(links, dtype=bool).reshape(n, n)))


def _unique_links(links: np.ndarray) -> np.ndarray:
    """:func:`unique_stationary` from the links (..., N, N) (policy > LEAK_ZERO)."""
    n = links.shape[-1]
    reach = links | np.eye(n, dtype=bool)
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        reach = reach | (np.einsum("...ij,...jk->...ik", reach.astype(np.int64),
                                   reach.astype(np.int64)) > 0)
    back = np.swapaxes(reach, -1, -2)
    # i is recurrent iff everything it reaches reaches it back
    recurrent = np.all(~reach | back, axis=-1)
    both = recurrent[..., :, None] & recurrent[..., None, :]
    return np.all(~both | reach, axis=(-1, -2))


def stationary_from_matrix(P: np.ndarray, unique: np.ndarray | None = None) -> np.ndarray:
    """Stationary distribution pi P = pi, sum pi = 1, of P (..., m, m); NaN where
    ``unique`` is False. Tiny negative round-off is clipped to 0."""
    P = np.asarray(P, dtype=float)
    m = P.shape[-1]
    lead = P.shape[:-2]
    flat = P.reshape((-1, m, m))
    ok = np.ones(flat.shape[0], dtype=bool) if unique is None else \
        np.broadcast_to(unique, lead).reshape(-1)
    mat = np.swapaxes(flat, -1, -2) - np.eye(m)
    mat[:, -1, :] = 1.0
    rhs = np.zeros(m)
    rhs[-1] = 1.0
    out = np.full((flat.shape[0], m), np.nan)
    idx = np.flatnonzero(ok)
    if idx.size:
        try:
            out[idx] = np.linalg.solve(mat[idx], np.broadcast_to(rhs, (idx.size, m))[..., None])[..., 0]
        except np.linalg.LinAlgError:  # singular to working precision somewhere: one by one
            for i in idx:
                try:
                    out[i] = np.linalg.solve(mat[i], rhs)
                except np.linalg.LinAlgError:
                    pass
    out = np.where(out < 0, 0.0, out)
    out /= out.sum(axis=-1, keepdims=True)
    return out.reshape(lead + (m,))


def mode_measurement(system, mode: Mode, wait: int) -> tuple[np.ndarray, np.ndarray]:
    """(C_j, R_j) of eq. (6) for a general mode: the active sensor's rows at its measuring
    phase (none if jammed with ``loss``; R times the inflation if jammed with ``noise``)
    stacked with every always-on sensor's rows. Shapes (b_j, n), (b_j, b_j); b_j may be 0
    (the mode measures nothing, C_j = 0 exactly)."""
    waits = system.waits(wait)
    active = []
    if mode.phase == waits[mode.sensor]:
        active.append(system.selectable[mode.sensor])
    active.extend(system.always_on)
    cs, rs = [], []
    for i in active:
        s = system.sensors[i]
        jammed = mode.jam == 1 and s.jam != "none"
        if jammed and s.jam == "loss":
            continue
        cs.append(s.c)
        rs.append(s.noise * (system.attack.inflation if jammed else 1.0))
    n = system.n_states
    if not cs:
        return np.zeros((0, n)), np.zeros((0, 0))
    b = sum(c.shape[0] for c in cs)
    r = np.zeros((b, b))
    at = 0
    for ri in rs:
        r[at:at + ri.shape[0], at:at + ri.shape[0]] = ri
        at += ri.shape[0]
    return np.vstack(cs), r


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


def unfolded_chain(system, policy: np.ndarray, alpha: float, wait: int):
    """The general chain of the switching matrix ``policy`` (N, N) at (alpha, wait), unfolded
    (no lumping): (P (m, m), its stationary law pi (m,), each mode's (C, R) measurement),
    or None without a unique stationary law."""
    if not unique_stationary(policy):
        return None
    modes = chain_modes(system, wait)
    P = general_transition_matrix(system, policy, alpha, wait, modes)
    return P, stationary_from_matrix(P), [mode_measurement(system, md, wait) for md in modes]

