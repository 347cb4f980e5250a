"""The plants a simulation flies: the linear model of eq. (1) (``"linear"``, any
:class:`model.system.Plant`) or, for the quadrotor only, the nonlinear rigid body of
eqs. (25)-(26) (``"nonlinear"``), here for many runs at once.

The quadrotor's linear state is the deviation from hover at the origin, which is the
full state (hover is 0 except the thrust). The nonlinear plant gets T = m g + u_T and the
torques u_tau, held over a sample and integrated by fixed-step RK4
(``NONLINEAR_SUBSTEPS`` substeps), compiled (:mod:`rigid_body`); the Monte Carlo adds the
process noise w(k) at the sample instants, as in eq. (1).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..bound.kernels.compile import Kernel
from ..model.quadrotor import QuadrotorParams
from ..model.system import PLANTS
from . import rigid_body

if TYPE_CHECKING:
    from .inputs import SimulationInputs

#: RK4 substeps per sample of the nonlinear plant.
NONLINEAR_SUBSTEPS = 4
#: The compiled rigid body (:mod:`rigid_body`), for
#: :func:`~securetrack_cli.bound.kernels.compile.ensure_compiled`.
RIGID_BODY = Kernel("the quadrotor's rigid body", "securetrack_cli.simulation.rigid_body",
                    "rk4_jacobians", "securetrack_cli.simulation.rigid_body:warmup", 10)


def uses_rigid_body(plant: str, controller: str) -> bool:
    """Whether a flight needs :data:`RIGID_BODY`: the nonlinear plant's step, or the
    trajectory controller's Jacobians along its nominal."""
    return plant == "nonlinear" or controller != "hover"


def check_plant(inputs: SimulationInputs, plant: str) -> None:
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    if plant == "nonlinear" and inputs.params is None:
        raise ValueError("the nonlinear plant exists only for the quadrotor (eqs. 25-26); "
                         "this scenario's plant is a linear model: use plant 'linear'")


def _params(params: QuadrotorParams) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(m, g, drag (3,), inertia (3,)) as the compiled rigid body takes them."""
    return (float(params.mass), float(params.gravity), np.asarray(params.drag, dtype=float),
            np.asarray(params.inertia, dtype=float))


def _rows(a: np.ndarray) -> np.ndarray:
    """``a`` as the compiled rigid body takes it: float64, C-contiguous (one variant)."""
    return np.ascontiguousarray(a, dtype=float)


def dynamics_batch(x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """:func:`model.quadrotor.continuous_dynamics` (eqs. 25-26) for many states at once
    (compiled, :mod:`rigid_body`). x (runs, 12), u (runs, 4) = (T, tau) with T the total
    thrust. Returns dx/dt (runs, 12)."""
    out = np.empty((x.shape[0], 12))
    rigid_body.derivatives(_rows(x), _rows(u), *_params(params), out)
    return out


def nonlinear_step(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                   substeps: int = NONLINEAR_SUBSTEPS) -> np.ndarray:
    """Integrate eqs. (25)-(26) over one sample with the input held (RK4, ``substeps``;
    compiled, :func:`rigid_body.rk4_steps`). ``u_dev`` (runs, 4) is the deviation from
    hover: T = m g + u_T. x (runs, 12)."""
    out = np.empty((x.shape[0], 12))
    rigid_body.rk4_steps(_rows(x), _rows(u_dev), *_params(params), float(dt), int(substeps),
                         out)
    return out


def linearised_step(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                    inputs: bool, substeps: int = NONLINEAR_SUBSTEPS
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(f(x) (runs, 12), the Jacobian (runs, 12, 12) df/dx, or (runs, 12, 16) [df/dx |
    df/du] when ``inputs``) of :func:`nonlinear_step` at each row of x (runs, 12), u_dev
    (runs, 4): :func:`rigid_body.rk4_jacobians`, exact to rounding."""
    out = np.empty((x.shape[0], 12))
    jac = np.empty((x.shape[0], 12, 16 if inputs else 12))
    rigid_body.rk4_jacobians(_rows(x), _rows(u_dev), *_params(params), float(dt),
                             int(substeps), out, jac)
    return out, jac
