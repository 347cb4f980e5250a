"""The game between the policy and a strategic jammer of ``securetrack game``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile


@dataclass(frozen=True, eq=False)
class GameData:
    """The game per budget and D (arrays (n_budget, n_D, ...)), the jammer's law s =
    (alpha, correlation): ``V_lead`` min over (p, q) of max over s of the payoff
    (J_est - cost alpha), at the leader ``policy`` (p, q) (..., 2) with the jammer's best
    response ``alpha_best``, ``correlation_best``, its exact derivatives ``derivative``
    (..., 2) and ``certified``; ``V_follow`` max over s of min over (p, q), the jammer's
    law ``follower_alpha``, ``follower_correlation`` and the UAV's ``follower_policy``;
    ``saddle`` (V_lead = V_follow); ``iid_policy`` optimal for i.i.d. jamming at alpha =
    budget and ``J_iid_policy`` the best jammer's payoff against it; ``map_J``
    (n_budget, n_D, n_alpha, n_correlation) J at the leader policy over the jammer's box
    (``map_alpha`` (n_budget, n_alpha), ``map_correlation`` (n_correlation,)).
    ``budget_sweep``: the budgets came as a sweep (the file's leading axis ``budget``);
    ``family`` 'bernoulli' | 'bursty', ``correlation`` (low, high), ``cost``."""

    info: ResultFile
    wait: np.ndarray
    budget: np.ndarray
    budget_sweep: bool
    family: str
    correlation: np.ndarray
    cost: float
    V_lead: np.ndarray
    V_follow: np.ndarray
    saddle: np.ndarray
    policy: np.ndarray
    alpha_best: np.ndarray
    correlation_best: np.ndarray
    derivative: np.ndarray
    certified: np.ndarray
    follower_policy: np.ndarray
    follower_alpha: np.ndarray
    follower_correlation: np.ndarray
    iid_policy: np.ndarray
    J_iid_policy: np.ndarray
    map_alpha: np.ndarray
    map_correlation: np.ndarray
    map_J: np.ndarray
    attrs: dict

    #: The per-(budget, D) datasets, in the order the file lists them.
    PER_GAME = ("V_lead", "V_follow", "saddle", "policy", "alpha_best", "correlation_best",
                "derivative", "certified", "follower_policy", "follower_alpha",
                "follower_correlation", "iid_policy", "J_iid_policy", "map_J")
