"""The adaptive policy: estimate the attack rate alpha in flight and switch policy with it.

The paper's optimal policy (eq. 24) needs alpha; Section II says the UAV can estimate it
"empirically based on the number of measurements received in a given time window". Here
the UAV does exactly that, inside the chain of eq. (5):

* Estimator. A GPS attempt is a step in state 1 or 2 (the GPS is selected); it is jammed
  iff the state is 2 (no measurement arrives, which the UAV sees). alpha_hat_k is the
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
  if q = 1 is not enough, lowers p) until the GPS's stationary share of the steps,
  q / (q + (D + 1) p) (:func:`chain.stationary_distribution`), is at least ``probe``.

Timing and random numbers are those of :func:`chain.sample_modes`: r_0 = 1 + a_0; the
estimate after observing r_k sets (p_k, q_k), which decide r_{k+1} with the same switch
uniform u_{k+1} (GPS -> camera if u < p_k; measuring camera -> GPS if u < q_k). With a
constant table and ``probe = 0`` the mode paths equal chain.sample_modes bit for bit.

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
    same draw as ``simulation.inputs.Draws.attack`` for a constant alpha."""
    return np.asarray(u_attack) < np.asarray(alpha_true, dtype=float)


# --------------------------------------------------------------------------- policy table


def probe_floor(p: np.ndarray, q: np.ndarray, wait: int,
                probe: float) -> tuple[np.ndarray, np.ndarray]:
    """Smallest change of (p, q) that gives the GPS a stationary share
    q / (q + (D + 1) p) >= probe: raise q to probe (D + 1) p / (1 - probe) (at most 1), and
    if that is not enough lower p to q (1 - probe) / (probe (D + 1)). probe in [0, 1)."""
    if not 0.0 <= probe < 1.0:
        raise ValueError(f"probe must be in [0, 1), got {probe}")
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if probe == 0.0:
        return p, q
    d1 = int(wait) + 1
    q_new = np.minimum(1.0, np.maximum(q, probe * d1 * p / (1.0 - probe)))
    p_new = np.minimum(p, q_new * (1.0 - probe) / (probe * d1))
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


def _step(cur: np.ndarray, p: np.ndarray, q: np.ndarray, u: np.ndarray, a: np.ndarray,
          m: int) -> np.ndarray:
    """r_{k+1} from r_k = cur (1-based) with per-run (p, q), switch uniforms u and attacks
    a at k+1: chain.sample_modes's rule."""
    gps = cur <= 2
    meas = cur == m
    to_cam = gps & (u < p)
    to_gps = (gps & ~to_cam) | (meas & (u < q))
    nxt = np.where(to_gps, 1 + a.astype(np.int16), 0)
    nxt = np.where(to_cam | (meas & ~to_gps), 3, nxt)
    waiting = (cur >= 3) & (cur < m)
    return np.where(waiting, cur + 1, nxt).astype(np.int16)


def sample_scheduled_modes(attack: np.ndarray, switch: np.ndarray, wait: int,
                           p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Mode paths under a known time-varying policy (p_k, q_k), k = 0..K-1 (shape (K,)
    or (runs, K)); (p_k, q_k) decide r_{k+1} as in :func:`sample_adaptive_modes`. E.g. the
    oracle that knows the attacker's schedule. Returns (runs, K) int8, 1-based."""
    attack = np.asarray(attack, dtype=bool)
    runs, steps = attack.shape
    p = np.broadcast_to(np.asarray(p, dtype=float), (runs, steps))
    q = np.broadcast_to(np.asarray(q, dtype=float), (runs, steps))
    m = chain.n_modes(int(wait))
    modes = np.empty((runs, steps), dtype=np.int16)
    cur = 1 + attack[:, 0].astype(np.int16)
    modes[:, 0] = cur
    for k in range(1, steps):
        cur = _step(cur, p[:, k - 1], q[:, k - 1], switch[:, k], attack[:, k], m)
        modes[:, k] = cur
    return modes.astype(np.int8) if m < 127 else modes



def sample_adaptive_modes(attack: np.ndarray, switch: np.ndarray, wait: int,
                          table_alpha: np.ndarray, table_p: np.ndarray, table_q: np.ndarray,
                          window: int = DEFAULT_WINDOW, probe: float = DEFAULT_PROBE,
                          prior: Prior | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mode paths of the chain of eq. (5) flown by the adaptive policy.

    attack (runs, K) bool a_k; switch (runs, K) uniforms (as for chain.sample_modes);
    wait D; the policy table alpha -> (p*, q*); window; probe; prior (default
    Prior(0.5): pass the design alpha). Returns modes (runs, K) int8 1-based,
    alpha_hat (runs, K) (the estimate after observing r_k) and policy (runs, K, 2) (the
    (p_k, q_k) that decide r_{k+1}).
    """
    attack = np.asarray(attack, dtype=bool)
    switch = np.asarray(switch, dtype=float)
    if attack.ndim != 2 or switch.shape != attack.shape:
        raise ValueError(f"attack {attack.shape} and switch {switch.shape} must be the same "
                         "(runs, steps)")
    window = int(window)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    table_alpha = np.asarray(table_alpha, dtype=float)
    if prior is None:
        prior = Prior(0.5)
    if prior.count > window:
        raise ValueError(f"prior count {prior.count} exceeds the window {window}")
    runs, steps = attack.shape
    wait = int(wait)
    m = chain.n_modes(wait)
    ring = np.zeros((runs, window), dtype=bool)   # outcomes of the last real attempts
    n_real = np.zeros(runs, dtype=np.int64)
    jams = np.zeros(runs, dtype=np.int64)          # jammed among the ring's valid entries
    rows = np.arange(runs)
    modes = np.empty((runs, steps), dtype=np.int16)
    alpha_hat = np.empty((runs, steps))
    policy = np.empty((runs, steps, 2))
    n0, a0 = int(prior.count), float(prior.alpha)

    def observe(cur: np.ndarray) -> np.ndarray:
        tried = cur <= 2
        idx = rows[tried]
        slot = n_real[idx] % window
        full = n_real[idx] >= window
        jammed = cur[idx] == 2
        jams[idx] += jammed.astype(np.int64) - (full & ring[idx, slot]).astype(np.int64)
        ring[idx, slot] = jammed
        n_real[idx] += 1
        virtual = np.maximum(0, n0 - np.maximum(0, n0 + n_real - window))
        real = np.minimum(n_real, window)
        denom = real + virtual
        with np.errstate(invalid="ignore", divide="ignore"):
            est = np.where(denom > 0, (jams + a0 * virtual) / np.where(denom > 0, denom, 1), a0)
        return est

    cur = 1 + attack[:, 0].astype(np.int16)
    for k in range(steps):
        if k > 0:
            cur = _step(cur, policy[:, k - 1, 0], policy[:, k - 1, 1], switch[:, k],
                        attack[:, k], m)
        modes[:, k] = cur
        est = observe(cur)
        alpha_hat[:, k] = est
        pp, qq = table_policy(est, table_alpha, table_p, table_q)
        pp, qq = probe_floor(pp, qq, wait, probe)
        policy[:, k, 0] = pp
        policy[:, k, 1] = qq
    return (modes.astype(np.int8) if m < 127 else modes), alpha_hat, policy


@dataclass(frozen=True, eq=False)
class AdaptivePolicy:
    """The adaptive policy as a mode sampler for ``simulation.montecarlo.run_policies``:
    the table alpha -> (p*, q*) (each (n,)), window, probe and prior of
    :func:`sample_adaptive_modes`.
    ``sample(attack, u_switch, wait)`` returns (modes, {"alpha_hat", "policy"})."""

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

    def sample(self, attack: np.ndarray, u_switch: np.ndarray, wait: int):
        modes, alpha_hat, policy = sample_adaptive_modes(
            attack, u_switch, wait, self.table_alpha, self.table_p, self.table_q,
            self.window, self.probe, self.prior)
        return modes, {"alpha_hat": alpha_hat, "policy": policy}
