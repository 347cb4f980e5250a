"""The plants a simulation flies: the linear model of eq. (1) (``"linear"``, any
:class:`model.system.Plant`) or, for the quadrotor only, the nonlinear rigid body of
eqs. (25)-(26) (``"nonlinear"``), here for many runs at once.

The quadrotor's linear state is the deviation from hover at the origin, which is the
full state (hover is 0 except the thrust). The nonlinear plant gets T = m g + u_T and the
torques u_tau, held over a sample and integrated by fixed-step RK4
(``NONLINEAR_SUBSTEPS`` substeps); the Monte Carlo adds the process noise w(k) at the
sample instants, as in eq. (1).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.quadrotor import QuadrotorParams
from ..model.system import PLANTS

if TYPE_CHECKING:
    from .inputs import SimulationInputs

#: RK4 substeps per sample of the nonlinear plant.
NONLINEAR_SUBSTEPS = 4


def check_plant(inputs: SimulationInputs, plant: str) -> None:
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    if plant == "nonlinear" and inputs.params is None:
        raise ValueError("the nonlinear plant exists only for the quadrotor (eqs. 25-26); "
                         "this scenario's plant is a linear model: use plant 'linear'")


def dynamics_batch(x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """:func:`model.quadrotor.continuous_dynamics` (eqs. 25-26) for many states at once.

    x (runs, 12), u (runs, 4) = (T, tau) with T the total thrust. Returns dx/dt (runs, 12).
    """
    m, g = params.mass, params.gravity
    drag = np.asarray(params.drag, dtype=float)
    inertia = np.asarray(params.inertia, dtype=float)
    phi, theta, psi = x[:, 3], x[:, 4], x[:, 5]
    vel, eta_dot = x[:, 6:9], x[:, 9:12]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    re3 = np.stack([cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf], axis=1)
    acc = (re3 * u[:, :1] - drag * vel) / m
    acc[:, 2] -= g
    zero, one = np.zeros_like(phi), np.ones_like(phi)
    w = np.stack([np.stack([one, zero, -st], 1), np.stack([zero, cf, sf * ct], 1),
                  np.stack([zero, -sf, cf * ct], 1)], 1)
    dphi, dtheta = eta_dot[:, 0], eta_dot[:, 1]
    w_dot = np.stack([
        np.stack([zero, zero, -ct * dtheta], 1),
        np.stack([zero, -sf * dphi, cf * ct * dphi - sf * st * dtheta], 1),
        np.stack([zero, -cf * dphi, -sf * ct * dphi - cf * st * dtheta], 1)], 1)
    omega = np.einsum("bij,bj->bi", w, eta_dot)
    i_omega = inertia * omega
    mass_matrix = np.einsum("bki,k,bkj->bij", w, inertia, w)
    coriolis = np.einsum("bki,bk->bi", w,
                         inertia * np.einsum("bij,bj->bi", w_dot, eta_dot) + np.cross(omega, i_omega))
    eta_ddot = np.linalg.solve(mass_matrix, (u[:, 1:4] - coriolis)[..., None])[..., 0]
    return np.concatenate([vel, eta_dot, acc, eta_ddot], axis=1)


def nonlinear_step(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                   substeps: int = NONLINEAR_SUBSTEPS) -> np.ndarray:
    """Integrate eqs. (25)-(26) over one sample with the input held (RK4, ``substeps``).
    ``u_dev`` (runs, 4) is the deviation from hover: T = m g + u_T. x (runs, 12)."""
    u = u_dev.copy()
    u[:, 0] += params.mass * params.gravity
    h = dt / substeps
    for _ in range(substeps):
        k1 = dynamics_batch(x, u, params)
        k2 = dynamics_batch(x + 0.5 * h * k1, u, params)
        k3 = dynamics_batch(x + 0.5 * h * k2, u, params)
        k4 = dynamics_batch(x + h * k3, u, params)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x

