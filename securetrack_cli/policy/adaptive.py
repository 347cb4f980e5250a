"""The adaptive policy: estimate the attack rate alpha in flight and switch policy with it.

The paper's optimal policy (eq. 24) needs alpha; Section II says the UAV can estimate it
"empirically based on the number of measurements received in a given time window". Here
the UAV does exactly that, inside the two-sensor chain (eq. 5 for the paper's sensors; S1
and S2 with waits w_1, w_2 in general):

* Estimator. An attempt is a step at which S1 (the GPS) is at its measuring phase w_1
  (for the paper, states 1 and 2); it is jammed iff the jam state is on at that step (the
  UAV sees it: a lost fix, or a receiver that reports jamming). alpha_hat_k is the
  jammed fraction of a first-in-first-out window of ``window`` attempts. At the start the
  window holds ``prior.count`` (<= window) *virtual* attempts with jammed fraction
  ``prior.alpha`` (the design alpha): a Beta(count alpha, count (1 - alpha)) prior as
  pseudo-counts, pushed out by real attempts once the window is full. Once ``window``
  real attempts have been made, alpha_hat = (jammed among the last ``window`` attempts) /
  window, i.e. Binomial(window, alpha) / window on a constant alpha: unbiased.
* Policy. (p_k, q_k) is the optimal policy for alpha_hat_k, linearly interpolated along a
  table alpha -> (p*, q*) (a sweep's or optimize file's optimum along its alpha axis,
  clamped at the table's ends), then floored by the probe rule below.
* Probing. On the camera the UAV learns nothing about the jammer, so an all-camera policy
  (p = 1, q = 0) would never notice that the attack stopped. The probe rule raises q (then,
  if q = 1 is not enough, lowers p) until S1's stationary share of the steps,
  q (w_1 + 1) / (q (w_1 + 1) + p (w_2 + 1)) (for the paper q / (q + (D + 1) p),
  :func:`chain.stationary_distribution`), is at least ``probe``.

Timing and random numbers are those of :func:`chain.sample_phases` (for the paper
:func:`chain.sample_modes`): the chain starts on S1 at phase 0; the estimate after step k
sets (p_k, q_k), which decide the move at k + 1 with the switch uniform u_{k+1} (at its
measuring phase S1 -> S2 if u < p_k, S2 -> S1 if u < q_k). With a constant table and
``probe = 0`` the paths equal chain.sample_phases bit for bit. A bursty jammer's
``correlation`` is taken as known (it shapes the table, not the estimator).

The time-varying attacker (:func:`alpha_schedule`) is piecewise constant alpha_k; the
attacks a_k = u_k < alpha_k use the same attack uniforms for every policy (common random
numbers). Pure numerics: no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..model import chain

#: Default window: GPS attempts the estimate looks back over.
DEFAULT_WINDOW = 50
#: Default probe share: the GPS is tried at least this fraction of the steps.
DEFAULT_PROBE = 0.05
#: Default prior strength (virtual attempts at the design alpha).
DEFAULT_PRIOR_COUNT = 10


@dataclass(frozen=True)
class Prior:
    """The estimator's start: ``count`` virtual GPS attempts (0 <= count <= window) with
    jammed fraction ``alpha`` (the design alpha), i.e. a Beta(count alpha, count (1 - alpha))
    prior whose pseudo-counts leave the window as real attempts fill it."""

    alpha: float
    count: int = DEFAULT_PRIOR_COUNT

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.alpha) <= 1.0:
            raise ValueError(f"prior alpha must be in [0, 1], got {self.alpha}")
        if int(self.count) != self.count or self.count < 0:
            raise ValueError(f"prior count must be an integer >= 0, got {self.count}")


# --------------------------------------------------------------------------- attacker


def alpha_schedule(schedule: Sequence[tuple[float, float]], steps: int,
                   sample_time: float) -> np.ndarray:
    """True attack rate alpha_k, k = 0..steps-1, of a piecewise-constant schedule
    [(from_seconds, alpha), ...] (from strictly increasing, the first 0): alpha_k is the
    alpha of the last segment with from <= k Ts (to a relative 1e-9 of Ts). Shape (steps,)."""
    if not schedule:
        raise ValueError("empty attack schedule")
    starts = np.array([float(s) for s, _ in schedule])
    alphas = np.array([float(a) for _, a in schedule])
    if starts[0] != 0.0:
        raise ValueError(f"the attack schedule must start at 0 s, got {starts[0]:g}")
    if np.any(np.diff(starts) <= 0):
        raise ValueError("attack schedule times must be strictly increasing")
    if np.any((alphas < 0) | (alphas > 1)):
        raise ValueError("attack schedule alphas must be in [0, 1]")
    t = np.arange(int(steps)) * float(sample_time)
    seg = np.searchsorted(starts, t + 1e-9 * float(sample_time), side="right") - 1
    return alphas[seg]


def time_average(schedule: Sequence[tuple[float, float]], duration: float) -> float:
    """Time average of a schedule over [0, duration] (the default design alpha)."""
    starts = [float(s) for s, _ in schedule] + [float(duration)]
    total = 0.0
    for (s, a), e in zip(schedule, starts[1:]):
        total += float(a) * max(0.0, min(e, duration) - min(float(s), duration))
    return total / float(duration)


def attacks(u_attack: np.ndarray, alpha_true: np.ndarray | float) -> np.ndarray:
    """a_k = u_k < alpha_k for uniforms (runs, steps) and alpha (steps,) or a scalar: the
    same draw as ``simulate.Draws.attack`` for a constant alpha."""
    return np.asarray(u_attack) < np.asarray(alpha_true, dtype=float)


# --------------------------------------------------------------------------- policy table


def probe_floor(p: np.ndarray, q: np.ndarray, wait: int, probe: float,
                s1_wait: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smallest change of (p, q) that gives S1 (the GPS, wait ``s1_wait`` = w_1) a
    stationary share q e_1 / (q e_1 + p e_2) >= probe, with e_1 = w_1 + 1 and e_2 = D + 1
    (``wait`` = D): raise q to probe e_2 p / ((1 - probe) e_1) (at most 1), and if that is
    not enough lower p to q (1 - probe) e_1 / (probe e_2). probe in [0, 1)."""
    if not 0.0 <= probe < 1.0:
        raise ValueError(f"probe must be in [0, 1), got {probe}")
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if probe == 0.0:
        return p, q
    d1 = int(wait) + 1
    e1 = float(int(s1_wait) + 1)
    q_new = np.minimum(1.0, np.maximum(q, probe * d1 * p / ((1.0 - probe) * e1)))
    p_new = np.minimum(p, q_new * (1.0 - probe) * e1 / (probe * d1))
    return p_new, q_new


def table_policy(alpha_hat: np.ndarray, table_alpha: np.ndarray, table_p: np.ndarray,
                 table_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p*, q*) at alpha_hat, linearly interpolated along the table (clamped at its ends).
    Table entries must be finite (an alpha without an optimum cannot be flown)."""
    table_alpha = np.asarray(table_alpha, dtype=float)
    table_p = np.asarray(table_p, dtype=float)
    table_q = np.asarray(table_q, dtype=float)
    if table_alpha.ndim != 1 or table_alpha.size == 0:
        raise ValueError("the policy table needs at least one alpha")
    if table_p.shape != table_alpha.shape or table_q.shape != table_alpha.shape:
        raise ValueError("table_alpha, table_p and table_q must have the same length")
    if np.any(np.diff(table_alpha) <= 0):
        raise ValueError("table alphas must be strictly increasing")
    if not (np.all(np.isfinite(table_p)) and np.all(np.isfinite(table_q))):
        raise ValueError("the policy table has alphas without an optimal policy (NaN)")
    return (np.interp(alpha_hat, table_alpha, table_p),
            np.interp(alpha_hat, table_alpha, table_q))


# --------------------------------------------------------------------------- the chain


def _move(sensor: np.ndarray, phase: np.ndarray, measure: np.ndarray, u: np.ndarray,
          p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two-sensor chain's step (chain.sample_phases's rule) with per-run (p, q): at its
    measuring phase ``measure[s]`` S1 leaves for S2 if u < p, S2 for S1 if u < q, else the
    sensor restarts its cycle; other phases advance."""
    measuring = phase == measure[sensor]
    leave = np.where(sensor == 0, u < p, u < q)
    return np.where(measuring & leave, 1 - sensor, sensor), np.where(measuring, 0, phase + 1)


def _paper_modes(sensor: np.ndarray, phase: np.ndarray, attack: np.ndarray,
                 wait: int) -> np.ndarray:
    """Eq. (5)'s numbering (1-based) of two-sensor paths: 1 GPS, 2 GPS jammed, 3.. camera."""
    modes = np.where(sensor == 0, 1 + np.asarray(attack, dtype=bool).astype(np.int64),
                     3 + phase)
    return modes.astype(np.int8 if chain.n_modes(int(wait)) < 127 else np.int16)


def sample_scheduled_modes(attack: np.ndarray, switch: np.ndarray, wait: int,
                           p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Mode paths of the paper's chain under a known time-varying policy (p_k, q_k),
    k = 0..K-1 (shape (K,) or (runs, K)); (p_k, q_k) decide the move at k + 1 as in
    :func:`adaptive_paths`. E.g. the oracle that knows the attacker's schedule. Returns
    (runs, K) int8, 1-based."""
    attack = np.asarray(attack, dtype=bool)
    runs, steps = attack.shape
    p = np.broadcast_to(np.asarray(p, dtype=float), (runs, steps))
    q = np.broadcast_to(np.asarray(q, dtype=float), (runs, steps))
    measure = np.array([0, int(wait)], dtype=np.int64)
    sensor = np.zeros((runs, steps), dtype=np.int64)
    phase = np.zeros((runs, steps), dtype=np.int64)
    for k in range(1, steps):
        sensor[:, k], phase[:, k] = _move(sensor[:, k - 1], phase[:, k - 1], measure,
                                          switch[:, k], p[:, k - 1], q[:, k - 1])
    return _paper_modes(sensor, phase, attack, wait)


def adaptive_paths(attack: np.ndarray, switch: np.ndarray, waits: Sequence[int],
                   table_alpha: np.ndarray, table_p: np.ndarray, table_q: np.ndarray,
                   window: int = DEFAULT_WINDOW, probe: float = DEFAULT_PROBE,
                   prior: Prior | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sensor and phase paths of the two-sensor chain flown by the adaptive policy.

    attack (runs, K) bool: the jam state a_k; switch (runs, K) uniforms (as for
    chain.sample_phases); waits (w_1, w_2): S1's and S2's waits; the policy table alpha ->
    (p*, q*); window; probe; prior (default Prior(0.5): pass the design alpha). Returns
    sensor (runs, K) 0-based, phase (runs, K), alpha_hat (runs, K) (the estimate after step
    k) and policy (runs, K, 2) (the (p_k, q_k) that decide the move at k + 1).
    """
    attack = np.asarray(attack, dtype=bool)
    switch = np.asarray(switch, dtype=float)
    if attack.ndim != 2 or switch.shape != attack.shape:
        raise ValueError(f"attack {attack.shape} and switch {switch.shape} must be the same "
                         "(runs, steps)")
    window = int(window)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    w1, w2 = (int(w) for w in waits)
    table_alpha = np.asarray(table_alpha, dtype=float)
    if prior is None:
        prior = Prior(0.5)
    if prior.count > window:
        raise ValueError(f"prior count {prior.count} exceeds the window {window}")
    runs, steps = attack.shape
    ring = np.zeros((runs, window), dtype=bool)   # outcomes of the last real attempts
    n_real = np.zeros(runs, dtype=np.int64)
    jams = np.zeros(runs, dtype=np.int64)          # jammed among the ring's valid entries
    rows = np.arange(runs)
    sensor = np.zeros((runs, steps), dtype=np.int64)
    phase = np.zeros((runs, steps), dtype=np.int64)
    alpha_hat = np.empty((runs, steps))
    policy = np.empty((runs, steps, 2))
    n0, a0 = int(prior.count), float(prior.alpha)
    measure = np.array([w1, w2], dtype=np.int64)

    def observe(tried: np.ndarray, jammed_now: np.ndarray) -> np.ndarray:
        idx = rows[tried]
        slot = n_real[idx] % window
        full = n_real[idx] >= window
        jammed = jammed_now[idx]
        jams[idx] += jammed.astype(np.int64) - (full & ring[idx, slot]).astype(np.int64)
        ring[idx, slot] = jammed
        n_real[idx] += 1
        virtual = np.maximum(0, n0 - np.maximum(0, n0 + n_real - window))
        real = np.minimum(n_real, window)
        denom = real + virtual
        with np.errstate(invalid="ignore", divide="ignore"):
            est = np.where(denom > 0, (jams + a0 * virtual) / np.where(denom > 0, denom, 1), a0)
        return est

    cur_s = np.zeros(runs, dtype=np.int64)
    cur_p = np.zeros(runs, dtype=np.int64)
    for k in range(steps):
        if k > 0:  # the move decided by the previous step's policy
            cur_s, cur_p = _move(cur_s, cur_p, measure, switch[:, k], policy[:, k - 1, 0],
                                 policy[:, k - 1, 1])
        sensor[:, k] = cur_s
        phase[:, k] = cur_p
        est = observe((cur_s == 0) & (cur_p == w1), attack[:, k])
        alpha_hat[:, k] = est
        pp, qq = table_policy(est, table_alpha, table_p, table_q)
        pp, qq = probe_floor(pp, qq, w2, probe, w1)
        policy[:, k, 0] = pp
        policy[:, k, 1] = qq
    return sensor, phase, alpha_hat, policy


def sample_adaptive_modes(attack: np.ndarray, switch: np.ndarray, wait: int,
                          table_alpha: np.ndarray, table_p: np.ndarray, table_q: np.ndarray,
                          window: int = DEFAULT_WINDOW, probe: float = DEFAULT_PROBE,
                          prior: Prior | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`adaptive_paths` on the paper's chain (eq. 5: GPS without wait, camera with
    wait D), as mode paths in eq. (5)'s numbering: modes (runs, K) 1-based (int8),
    alpha_hat (runs, K) and policy (runs, K, 2)."""
    sensor, phase, alpha_hat, policy = adaptive_paths(
        attack, switch, (0, int(wait)), table_alpha, table_p, table_q, window, probe, prior)
    return _paper_modes(sensor, phase, attack, wait), alpha_hat, policy


@dataclass(frozen=True, eq=False)
class AdaptivePolicy:
    """The adaptive policy as a mode sampler for the Monte Carlo: the table alpha -> (p*, q*)
    (each (n,)), window, probe and prior of :func:`adaptive_paths`. ``sample(attack,
    u_switch, layout)`` returns (modes, {"alpha_hat", "policy"}); ``layout`` numbers the
    modes of the two-sensor chain (``layout.waits``; ``layout.modes(sensor, phase, jam)``)."""

    table_alpha: np.ndarray
    table_p: np.ndarray
    table_q: np.ndarray
    window: int = DEFAULT_WINDOW
    probe: float = DEFAULT_PROBE
    prior: Prior = Prior(0.5)

    def __post_init__(self) -> None:
        table_policy(np.zeros(1), self.table_alpha, self.table_p, self.table_q)  # validates
        probe_floor(np.zeros(1), np.ones(1), 0, self.probe)
        if int(self.window) < 1 or self.prior.count > self.window:
            raise ValueError(f"window {self.window} must be >= 1 and >= the prior count "
                             f"{self.prior.count}")

    def sample(self, attack: np.ndarray, u_switch: np.ndarray, layout):
        sensor, phase, alpha_hat, policy = adaptive_paths(
            attack, u_switch, layout.waits, self.table_alpha, self.table_p, self.table_q,
            self.window, self.probe, self.prior)
        return layout.modes(sensor, phase, np.asarray(attack, dtype=bool)), \
            {"alpha_hat": alpha_hat, "policy": policy}
