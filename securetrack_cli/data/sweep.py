"""A sweep: J = tr(Pibar(p, q)) of eq. (22) over (D, alpha, p, q) and the optima of eq. (24)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile


@dataclass(frozen=True, eq=False)
class SweepData:
    """``J`` (n_D, n_alpha, n_p, n_q): +inf where the bound diverges, NaN at p = q = 0;
    the optima ``p_star``, ``q_star``, ``J_star`` (n_D, n_alpha); the axes ``wait`` (D),
    ``alpha``, ``p``, ``q``; the solver's ``tol`` and ``max_iter``."""

    info: ResultFile
    alpha: np.ndarray
    wait: np.ndarray
    p: np.ndarray
    q: np.ndarray
    J: np.ndarray
    p_star: np.ndarray
    q_star: np.ndarray
    J_star: np.ndarray
    tol: float
    max_iter: int
