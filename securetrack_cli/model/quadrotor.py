"""The quadrotor UAV (paper Section V-A, eqs. 25-26): nonlinear dynamics, hover
linearisation, zero-order-hold discretisation (eq. 1) and the sensor model (eqs. 2-3).

State order ``x, y, z, roll, pitch, yaw, vx, vy, vz, roll_rate, pitch_rate, yaw_rate``
(roll = phi, pitch = theta, yaw = psi); input order ``T, tau_roll, tau_pitch, tau_yaw``.
The attitude uses the zyx Euler angles, R = Rz(psi) Ry(theta) Rx(phi).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .linalg import zoh

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "roll", "pitch", "yaw",
    "vx", "vy", "vz", "roll_rate", "pitch_rate", "yaw_rate",
)
#: The unit of each state of STATE_NAMES.
STATE_UNITS: tuple[str, ...] = ("m", "m", "m", "rad", "rad", "rad",
                                "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
INPUT_NAMES: tuple[str, ...] = ("T", "tau_roll", "tau_pitch", "tau_yaw")
N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of the quadrotor (paper Section V-A defaults)."""

    mass: float = 0.468
    gravity: float = 9.81
    drag: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inertia: tuple[float, float, float] = (4.85e-3, 4.85e-3, 8.801e-3)
    sample_time: float = 0.1


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi): body frame -> inertial frame, shape (3, 3)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    return rz @ ry @ rx


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """W(eta) with body angular velocity omega = W(eta) @ eta_dot (zyx angles), (3, 3)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def continuous_dynamics(state: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Nonlinear rigid-body dynamics, eqs. (25)-(26): returns d(state)/dt, shape (12,).

    ``u = (T, tau_roll, tau_pitch, tau_yaw)`` with T the total thrust [N] and tau the
    generalised torques on the Euler angles. Translational: m zeta'' = -m g e3 + R T e3
    - Dd zeta'. Rotational: M(eta) eta'' = tau - C(eta, eta') eta' with
    M = W' I W and C eta' = W' (I W' eta' + omega x I omega) (the Lagrangian form of
    Euler's equations, which carries the centrifugal and gyroscopic terms).
    """
    m, g = params.mass, params.gravity
    drag = np.asarray(params.drag, dtype=float)
    inertia = np.diag(np.asarray(params.inertia, dtype=float))
    phi, theta, psi = state[3:6]
    vel = state[6:9]
    eta_dot = state[9:12]
    thrust = u[0]
    acc = (np.array([0.0, 0.0, -m * g]) + rotation_matrix(phi, theta, psi)[:, 2] * thrust
           - drag * vel) / m
    w = euler_rate_matrix(phi, theta)
    dphi, dtheta = eta_dot[0], eta_dot[1]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    w_dot = np.array([
        [0.0, 0.0, -ct * dtheta],
        [0.0, -sf * dphi, cf * ct * dphi - sf * st * dtheta],
        [0.0, -cf * dphi, -sf * ct * dphi - cf * st * dtheta],
    ])
    omega = w @ eta_dot
    mass_matrix = w.T @ inertia @ w
    coriolis = w.T @ (inertia @ (w_dot @ eta_dot) + np.cross(omega, inertia @ omega))
    eta_ddot = np.linalg.solve(mass_matrix, np.asarray(u[1:4], dtype=float) - coriolis)
    return np.concatenate([vel, eta_dot, acc, eta_ddot])


def hover_input(params: QuadrotorParams) -> np.ndarray:
    """The hover operating point input (T0 = m g, no torque), shape (4,)."""
    return np.array([params.mass * params.gravity, 0.0, 0.0, 0.0])


def continuous_linearisation(params: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians (Ac, Bc) of eqs. (25)-(26) at hover (angles 0, T0 = m g), (12,12), (12,4).

    Signs from R e3 ~ (theta, -phi, 1): x'' = g theta - Dx/m x', y'' = -g phi - Dy/m y',
    z'' = u_T/m - Dz/m z', and eta'' = I^-1 tau (M = I, C = 0 at rest).
    """
    m, g = params.mass, params.gravity
    dx, dy, dz = params.drag
    ixx, iyy, izz = params.inertia
    ac = np.zeros((N_STATES, N_STATES))
    ac[0:3, 6:9] = np.eye(3)
    ac[3:6, 9:12] = np.eye(3)
    ac[6, 4] = g
    ac[7, 3] = -g
    ac[6, 6], ac[7, 7], ac[8, 8] = -dx / m, -dy / m, -dz / m
    bc = np.zeros((N_STATES, N_INPUTS))
    bc[8, 0] = 1.0 / m
    bc[9, 1], bc[10, 2], bc[11, 3] = 1.0 / ixx, 1.0 / iyy, 1.0 / izz
    return ac, bc


def linear_model(params: QuadrotorParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time hover model x(k+1) = A x(k) + B u(k) (eq. 1): (A (12,12), B (12,4))."""
    params = params or QuadrotorParams()
    ac, bc = continuous_linearisation(params)
    return zoh(ac, bc, params.sample_time)


def output_matrix(measured: str | list[str] | tuple[str, ...] = "all") -> np.ndarray:
    """C selecting the measured states by name (eqs. 2-3), shape (b, 12). ``"all"``: C = I."""
    if isinstance(measured, str):
        if measured != "all":
            measured = [measured]
        else:
            return np.eye(N_STATES)
    unknown = [s for s in measured if s not in STATE_NAMES]
    if unknown:
        raise ValueError(f"unknown state name(s) {unknown}; valid: {', '.join(STATE_NAMES)}")
    if len(set(measured)) != len(measured):
        raise ValueError(f"measured states repeated: {list(measured)}")
    c = np.zeros((len(measured), N_STATES))
    for row, name in enumerate(measured):
        c[row, STATE_NAMES.index(name)] = 1.0
    return c
