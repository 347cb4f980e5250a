"""The time update of the closed loop's filter (``simulation.estimator``), for every run
of a chunk at once (numpy), and the plant's step under the same input: the part of the
numpy closed loop (:func:`flight.fly`) that tells the Kalman filter
from the extended one.

Per step k (x^_f, Pi_f the filtered estimate and covariance of eqs. 17-19, u(k) the
input):

    kf:  x^(k+1) = A x^_f + B u,  Pi_{k+1} = A Pi_f A' + W                     (eq. 18)
    ekf: x^(k+1) = f(x^_f, u),    Pi_{k+1} = F Pi_f F' + W,  F = df/dx at (x^_f, u)

with f the plant's step: the nonlinear rigid body (:func:`plant.nonlinear_step`, F its
exact derivative through the RK4 stages, compiled: :func:`flatness.step_with_jacobian`)
or, on the linear plant, x -> A x + B u (F = A: the EKF is the Kalman filter). A run
that is no longer alive (its state stopped being finite) is not stepped: its state is
NaN, and under the EKF so are its estimate and covariance.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.system import ESTIMATORS
from .flatness import step_with_jacobian
from .plant import nonlinear_step

if TYPE_CHECKING:
    from .inputs import SimulationInputs


def rows_times(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """x m' row by row (x (K, j), m (i, j) -> (K, i)), each row on its own (einsum, no
    BLAS blocking): a run's numbers do not depend on the runs beside it (any chunking)."""
    return np.einsum("ij,kj->ik", x, m)


def check_estimator(estimator: str) -> None:
    """ValueError unless ``estimator`` is one of :data:`model.system.ESTIMATORS`."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")


def predict(inputs: SimulationInputs, xs: np.ndarray, u: np.ndarray, plant: str,
            estimator: str) -> np.ndarray:
    """The filter's predicted state only (x^(k+1) of the module docstring) from xs (K, n)
    under u (K, l): a second filter's (the flip spoofer's own copy)."""
    if estimator == "kf" or plant == "linear":
        return rows_times(xs, inputs.A) + rows_times(u, inputs.B)
    with np.errstate(over="ignore", invalid="ignore"):
        return nonlinear_step(xs, u, inputs.params, inputs.sample_time)


def time_update(inputs: SimulationInputs, xf: np.ndarray, pf: np.ndarray, u: np.ndarray,
                x: np.ndarray, alive: np.ndarray, plant: str, estimator: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x^(k+1) (runs, n), Pi_{k+1} (runs, n, n), the plant's noise-free step of x (runs,
    n), NaN where not ``alive``) from the filtered xf, pf, the input u (runs, l) and the
    true state x (runs, n)."""
    a, b, w = inputs.A, inputs.B, np.asarray(inputs.W, dtype=float)
    runs, n = x.shape
    xn = np.full((runs, n), np.nan)
    with np.errstate(over="ignore", invalid="ignore"):
        if estimator == "kf" or plant == "linear":    # the EKF of a linear step is the KF
            xhat = rows_times(xf, a) + rows_times(u, b)                 # eq. (17)
            pi = a @ pf @ a.T + w                                       # eq. (18)
            if plant == "linear":
                xn[alive] = rows_times(x[alive], a) + rows_times(u[alive], b)  # eq. (1)
            else:
                xn[alive] = nonlinear_step(x[alive], u[alive], inputs.params,
                                           inputs.sample_time)
        else:
            xhat = np.full((runs, n), np.nan)
            jac = np.full((runs, n, n), np.nan)
            if alive.any():
                xhat[alive], jac[alive], xn[alive] = step_with_jacobian(
                    xf[alive], u[alive], inputs.params, inputs.sample_time, x[alive])
            pi = jac @ pf @ np.swapaxes(jac, 1, 2) + w
    pi = 0.5 * (pi + np.swapaxes(pi, 1, 2))
    return xhat, pi, xn
