"""A Monte Carlo of the closed loop: every policy flown on the same runs (common random
numbers), with what its defences and the detector did."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .provenance import ResultFile


@dataclass(frozen=True, eq=False)
class Adaptation:
    """An adaptive policy's own record: ``alpha_hat`` (runs, steps) the estimate of alpha
    after observing r_k, ``policy`` (runs, steps, 2) the (p_k, q_k) flown at step k."""

    alpha_hat: np.ndarray
    policy: np.ndarray


@dataclass(frozen=True, eq=False)
class Detection:
    """What the residual detector did on each run: ``statistic`` (runs, steps) its
    statistic g_k (NaN where no tested sensor measured), ``alarm`` (runs, steps);
    ``detection_time`` (runs,) seconds from the spoof's start to the first alarm at or
    after it (NaN: none), ``deviation_at_detection`` (runs,) the position error then,
    ``max_deviation`` (runs,) the largest position error from the spoof's start on (all
    three NaN without a spoof); ``false_alarm_rate`` the alarms per tested step before the
    spoof's start (every step without a spoof; NaN if none was tested)."""

    statistic: np.ndarray
    alarm: np.ndarray
    detection_time: np.ndarray
    deviation_at_detection: np.ndarray
    max_deviation: np.ndarray
    false_alarm_rate: float


@dataclass(frozen=True, eq=False)
class PolicyRun:
    """One policy flown on every run. ``p``, ``q`` (NaN for more than two sensors or a
    mode sampler), ``J_bound`` = J_est of eq. (22) for the policy (+inf where the bound
    diverges, NaN where it does not apply); arrays over runs, k = 0..steps for the state,
    0..steps-1 for the chain: ``position`` (runs, steps+1, n_ref) the reference states,
    ``error`` (runs, steps+1) the distance to the reference, ``trace_cov`` (runs, steps+1)
    tr(Pi_k) of eq. (18), ``sensor`` (runs, steps) the 1-based mode r_k, ``attack`` (runs,
    steps) a_k, ``cost`` (runs,) eq. (7) for one run; ``policy`` the switching matrix
    (N, N) or None (a mode sampler); ``adaptive`` and ``detection`` where they apply;
    ``spoof_effect`` (runs, steps+1, n_ref) with a spoof: the position minus that of the
    same run (same draws) unspoofed, the deviation the spoof itself causes."""

    p: float
    q: float
    J_bound: float
    position: np.ndarray
    error: np.ndarray
    trace_cov: np.ndarray
    sensor: np.ndarray
    attack: np.ndarray
    cost: np.ndarray
    policy: np.ndarray | None = None
    adaptive: Adaptation | None = None
    detection: Detection | None = None
    spoof_effect: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class SimulateData:
    """The Monte Carlo at one (``alpha``, ``wait``): ``runs`` runs of ``steps`` steps
    (``sample_time`` [s]) on the ``plant`` ('linear' or 'nonlinear'), run i drawn from
    SeedSequence(``seed``).spawn(runs)[i]; ``time`` (steps+1,) [s]; ``reference``
    (steps+1, n_ref) the circle's positions d_k; ``policies`` {label: :class:`PolicyRun`}
    in the order flown; ``alpha_true`` (steps,) the true jam rate per step of a
    time-varying attacker, or None; ``spoof_offset`` (steps, corrupted rows) the spoof's
    offset (NaN for replay and flip), or None. ``info`` is None inside the numerical core,
    which knows no provenance."""

    info: ResultFile | None
    alpha: float
    wait: int
    runs: int
    steps: int
    seed: int
    plant: str
    sample_time: float
    time: np.ndarray
    reference: np.ndarray
    policies: dict[str, PolicyRun] = field(default_factory=dict)
    alpha_true: np.ndarray | None = None
    spoof_offset: np.ndarray | None = None
