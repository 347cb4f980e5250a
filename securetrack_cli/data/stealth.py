"""The clairvoyant stealthy reach of ``securetrack stealth``: per policy, how far a spoofer
drags the position without alarming more often than its level, over time and runs, with
the bound J_est it costs against jamming, and the trade-off over a (p, q) grid."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile


@dataclass(frozen=True, eq=False)
class Frontier:
    """The trade-off over a (p, q) grid (common random numbers): ``p``, ``q``, ``J``
    (J_est of eq. 22) and ``reach_steady`` (K,) per grid policy; ``pareto`` the indices of
    the Pareto frontier (no other policy has both smaller J and smaller reach), by
    increasing J; ``chosen`` the index picked at ``reach_limit`` (the least J whose reach is
    at most the limit, else the least reach), -1 and NaN without a limit."""

    p: np.ndarray
    q: np.ndarray
    J: np.ndarray
    reach_steady: np.ndarray
    pareto: np.ndarray
    chosen: int = -1
    reach_limit: float = float("nan")


@dataclass(frozen=True, eq=False)
class StealthData:
    """``policy`` (labels); ``time`` (T,) [s]; ``reach`` (policies, runs, T) the clairvoyant
    reach, the norm in the reference states (inf: unbounded); ``reach_mean``, ``reach_p95``
    (policies, T) over runs; ``reach_steady`` (policies,) the mean over runs at the last
    time; ``J`` (policies,) J_est; ``attrs``: level, the noncentrality, alpha, D, runs,
    seed, the spoofed sensor and rows, the detector's sensors and false-alarm level and
    ``unbounded`` (why a reach is inf, or ''); ``frontier`` a :class:`Frontier` or None."""

    info: ResultFile
    policy: tuple[str, ...]
    time: np.ndarray
    reach: np.ndarray
    reach_mean: np.ndarray
    reach_p95: np.ndarray
    reach_steady: np.ndarray
    J: np.ndarray
    attrs: dict
    frontier: Frontier | None = None
