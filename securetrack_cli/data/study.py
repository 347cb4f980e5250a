"""A design study: the optimum at every (D, alpha) of every point of a study (scenario
parameters over their values), its regimes, their boundaries in alpha and the break-even
values of each parameter."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile

#: The 1-D arrays of ``StudyData.boundaries`` (one entry per regime change in alpha of a
#: point: ``point`` its flat index) and of ``StudyData.break_even`` (one entry per change
#: of regime between two neighbouring values of a parameter at one (D, alpha): ``point``
#: the flat index of the lower one, ``parameter`` its index).
BOUNDARY_FIELDS = ("point", "wait", "alpha", "regime_below", "regime_above", "method")
BREAK_EVEN_FIELDS = ("parameter", "point", "wait", "alpha", "value", "value_lo", "value_hi",
                     "regime_below", "regime_above", "method")
#: The per-point arrays of ``StudyData.simulation`` (``--simulate RUNS``).
SIMULATION_FIELDS = ("rms_error", "rms_error_settled", "trace_cov_ss", "trace_cov_ss_se",
                     "J_bound")


@dataclass(frozen=True, eq=False)
class StudyData:
    """``parameters``: the study's dotted key paths, in the section's order; ``values``
    {path: (n_j,)} each parameter's values (with ``paired``, every path's (n_points,), the
    points' i-th values); ``scale`` {path: bool} whether they are factors of the
    scenario's own value. The arrays are (*shape, n_D, n_alpha[, ...]), ``shape`` one
    dimension per parameter (paired: one, the points): ``J_star``, ``policy`` (N, N) the
    optimal switching matrix (for N = 2 ``p_star``, ``q_star`` its (p, q)), ``regime``
    (the code named by ``regime_names``). ``boundaries``, ``break_even``: 1-D arrays
    (:data:`BOUNDARY_FIELDS`, :data:`BREAK_EVEN_FIELDS`). ``simulation``: per point
    (:data:`SIMULATION_FIELDS`, shape ``shape``) with ``runs``, ``seed``, ``alpha``,
    ``wait`` of the Monte Carlo, or None. ``J`` (*shape, n_D, n_alpha, n_p, n_q): with
    ``study --sweep``, every point's p-q sweep over the grid ``p``, ``q`` (else None; the
    optima are then the grid's, eq. 24). ``attrs``: how it was found."""

    info: ResultFile
    parameters: tuple[str, ...]
    values: dict
    scale: dict
    paired: bool
    wait: np.ndarray
    alpha: np.ndarray
    J_star: np.ndarray
    policy: np.ndarray
    regime: np.ndarray
    boundaries: dict
    break_even: dict
    regime_names: dict
    attrs: dict
    simulation: dict | None = None
    J: np.ndarray | None = None
    p: np.ndarray | None = None
    q: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        """The points' dimensions: one per parameter (paired: one)."""
        return tuple(self.J_star.shape[:-2])

    @property
    def n_sensors(self) -> int:
        return int(self.policy.shape[-1])

    @property
    def p_star(self) -> np.ndarray:
        """p* = P*[0, 1] (*shape, n_D, n_alpha), two sensors."""
        return self._pair(0, 1)

    @property
    def q_star(self) -> np.ndarray:
        """q* = P*[1, 0] (*shape, n_D, n_alpha), two sensors."""
        return self._pair(1, 0)

    def _pair(self, i: int, j: int) -> np.ndarray:
        if self.n_sensors != 2:
            raise AttributeError(f"p_star and q_star are the (p, q) of two sensors; this "
                                 f"study has {self.n_sensors} (see policy)")
        return self.policy[..., i, j]

    def point_values(self, flat: int) -> dict:
        """{path: value} of the point of flat index ``flat``."""
        if self.paired:
            return {p: float(self.values[p][flat]) for p in self.parameters}
        index = np.unravel_index(int(flat), self.shape)
        return {p: float(self.values[p][k]) for p, k in zip(self.parameters, index)}
