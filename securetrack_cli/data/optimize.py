"""The optimal policy past the grid (eq. 24 for any number of sensors), its certificate and
regime boundaries; the robust policies for an interval of alpha; the least-J policy within
a stealthy-reach limit."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile

#: The fields of :class:`OptimizeData` indexed (D, alpha, ...).
OPTIMUM_FIELDS = ("policy", "J_star", "usage", "regime", "x", "active", "multiplier",
                  "J_grid", "x_grid", "gradient")
#: The 1-D arrays of ``OptimizeData.boundaries`` (one entry per boundary) and of
#: ``OptimizeData.samples`` (one entry per optimum the boundary search computed).
BOUNDARY_FIELDS = ("wait", "alpha", "alpha_lo", "alpha_hi", "regime_below", "regime_above",
                   "x_below", "x_above", "J_below", "J_above", "method")
SAMPLE_FIELDS = ("wait", "alpha", "J_star", "regime", "x")


@dataclass(frozen=True, eq=False)
class RobustData:
    """For alpha known only to lie in [low, high], per D (``wait`` (n_D,)): the
    minimax-regret policy ``p``, ``q`` with its ``regret`` and ``alpha_worst``, and the
    worst-case policy ``worst_p``, ``worst_q`` with ``J_worst``; ``curves`` (J over alpha
    for the plot: ``alpha``, ``J_star``, ``J_robust``, ``J_worst_case``, each (n_D, n),
    NaN-padded) or None."""

    wait: np.ndarray
    low: float
    high: float
    p: np.ndarray
    q: np.ndarray
    regret: np.ndarray
    alpha_worst: np.ndarray
    worst_p: np.ndarray
    worst_q: np.ndarray
    J_worst: np.ndarray
    curves: dict | None = None


@dataclass(frozen=True, eq=False)
class ReachLimited:
    """At every (D, alpha) (arrays (n_D, n_alpha, ...)): the switching matrix ``policy``
    (N, N) with the least J_est (``J``) whose clairvoyant stealthy steady reach ``reach``
    [m] is at most ``limit`` (else the least-reach one: ``reach > limit`` there), among the
    optimum P* and, for two sensors, the (p, q) grid of ``step``, for more, P* moved toward
    each sensor alone by ``step``, 2 ``step``, ..., 1; ``reach_star`` the reach of P*;
    ``evaluated`` the policies whose reach was computed (in increasing J, up to the first
    within the limit). ``level``: the spoofer's per-step alarm probability; ``attrs``: the
    flight the reach is computed on (runs, seed, duration, spoof and detector words)."""

    limit: float
    level: float
    step: float
    policy: np.ndarray
    J: np.ndarray
    reach: np.ndarray
    reach_star: np.ndarray
    evaluated: np.ndarray
    attrs: dict

    @property
    def p(self) -> np.ndarray:
        """p = policy[0, 1] (n_D, n_alpha), two sensors."""
        return self.policy[..., 0, 1]

    @property
    def q(self) -> np.ndarray:
        """q = policy[1, 0] (n_D, n_alpha), two sensors."""
        return self.policy[..., 1, 0]


@dataclass(frozen=True, eq=False)
class OptimizeData:
    """The optimum at every (D, alpha), arrays (n_D, n_alpha, ...): ``policy`` (N, N) the
    switching matrix P*; ``J_star``; ``usage`` (N,) the share of time on each sensor;
    ``regime`` (the code named by ``regime_names``); ``x`` (d,) its box coordinates ((p*,
    q*) for N = 2, d = N (N - 1)); ``active`` (d,) 0 interior, 1 lower bound, 2 upper bound;
    ``multiplier`` (d,) the KKT multiplier of an active bound; ``J_grid``, ``x_grid`` the
    start grid's optimum; ``gradient`` (d + 1,) dJ/dx then dJ/dalpha (NaN where not
    computed). ``boundaries`` and ``samples``: 1-D arrays (:data:`BOUNDARY_FIELDS`,
    :data:`SAMPLE_FIELDS`). ``attrs``: how it was found (search, boundaries, start grid,
    tolerances). ``robust``: the robust policies (``optimize --robust``) or None;
    ``reach_limited``: the least-J policies within a stealthy-reach limit (``optimize
    --reach-limit``) or None."""

    info: ResultFile
    wait: np.ndarray
    alpha: np.ndarray
    policy: np.ndarray
    J_star: np.ndarray
    usage: np.ndarray
    regime: np.ndarray
    x: np.ndarray
    active: np.ndarray
    multiplier: np.ndarray
    J_grid: np.ndarray
    x_grid: np.ndarray
    gradient: np.ndarray
    boundaries: dict
    samples: dict
    regime_names: dict
    attrs: dict
    robust: RobustData | None = None
    reach_limited: ReachLimited | None = None

    @property
    def n_sensors(self) -> int:
        return int(self.policy.shape[-1])

    @property
    def p_star(self) -> np.ndarray:
        """p* = P*[0, 1] (n_D, n_alpha), two sensors."""
        return self._pair(0)

    @property
    def q_star(self) -> np.ndarray:
        """q* = P*[1, 0] (n_D, n_alpha), two sensors."""
        return self._pair(1)

    def _pair(self, k: int) -> np.ndarray:
        if self.n_sensors != 2:
            raise AttributeError(f"p_star and q_star are the (p, q) of two sensors; this "
                                 f"optimum has {self.n_sensors} (see policy)")
        return self.x[..., k]
