"""The nonlinear rigid body (model.continuous_dynamics, simulation.plant.dynamics_batch and the
RK4 step simulation.plant.nonlinear_step) far from hover, against an independent formulation:
Newton-Euler with rotation-matrix kinematics, R' = R [omega]x and I omega' = tau_b - omega x
I omega in the body frame, integrated separately (scipy, tight tolerances).

The tool's inputs are generalised torques on the Euler angles (the Lagrangian form
M(eta) eta'' + C eta' = tau); the body torque doing the same work is tau_b = W(eta)^-T tau
(omega = W eta', so tau . eta' = tau_b . omega). The reference reads eta off its own R only
to convert the held input."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from securetrack_cli.model.quadrotor import (QuadrotorParams, continuous_dynamics, euler_rate_matrix,
                                   rotation_matrix)
from securetrack_cli.simulation.plant import dynamics_batch, nonlinear_step

PARAMS = QuadrotorParams()
#: (x, y, z, roll, pitch, yaw, vx, vy, vz, roll_rate, pitch_rate, yaw_rate): large angles,
#: fast rates, yaw past pi/2
STARTS = [
    np.array([1.0, -2.0, 30.0, 0.7, -0.4, 2.5, 3.0, -1.0, 0.5, 1.5, 0.8, -2.0]),
    np.array([0.0, 0.0, 10.0, -1.0, 0.6, -2.8, -2.0, 4.0, -1.0, -2.5, -1.0, 3.0]),
]
#: (T, generalised torques): T away from m g, torques giving rad/s^2 accelerations
INPUTS = [np.array([1.3 * PARAMS.mass * PARAMS.gravity, 0.01, -0.02, 0.005]),
          np.array([0.6 * PARAMS.mass * PARAMS.gravity, -0.015, 0.01, -0.01])]
HORIZON = 0.4  # [s]


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _euler_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of R = Rz Ry Rx (|pitch| < pi/2)."""
    return (float(np.arctan2(r[2, 1], r[2, 2])), float(-np.arcsin(r[2, 0])),
            float(np.arctan2(r[1, 0], r[0, 0])))


def _newton_euler(t, s, u, params: QuadrotorParams):
    """d/dt of (position 3, velocity 3, R 9 row-major, body rate 3)."""
    m, g = params.mass, params.gravity
    inertia = np.diag(params.inertia)
    vel, r, omega = s[3:6], s[6:15].reshape(3, 3), s[15:18]
    acc = (-m * g * np.array([0.0, 0.0, 1.0]) + r @ np.array([0.0, 0.0, u[0]])
           - np.asarray(params.drag) * vel) / m
    phi, theta, _psi = _euler_zyx(r)
    tau_body = np.linalg.solve(euler_rate_matrix(phi, theta).T, u[1:4])
    omega_dot = np.linalg.solve(inertia, tau_body - np.cross(omega, inertia @ omega))
    return np.concatenate([vel, acc, (r @ _hat(omega)).ravel(), omega_dot])


def _reference(x0: np.ndarray, u: np.ndarray, t: float) -> dict[str, np.ndarray]:
    r0 = rotation_matrix(*x0[3:6])
    omega0 = euler_rate_matrix(x0[3], x0[4]) @ x0[9:12]
    s0 = np.concatenate([x0[0:3], x0[6:9], r0.ravel(), omega0])
    sol = solve_ivp(_newton_euler, (0.0, t), s0, args=(u, PARAMS), method="DOP853",
                    rtol=1e-12, atol=1e-12)
    s = sol.y[:, -1]
    return {"position": s[0:3], "velocity": s[3:6], "R": s[6:15].reshape(3, 3),
            "omega": s[15:18]}


def _compare(x: np.ndarray, ref: dict[str, np.ndarray], tol: float) -> None:
    assert np.cos(x[4]) > 0.3  # far from the Euler-angle singularity: the check is valid
    np.testing.assert_allclose(x[0:3], ref["position"], atol=tol)
    np.testing.assert_allclose(x[6:9], ref["velocity"], atol=tol)
    np.testing.assert_allclose(rotation_matrix(*x[3:6]), ref["R"], atol=tol)
    np.testing.assert_allclose(euler_rate_matrix(x[3], x[4]) @ x[9:12], ref["omega"],
                               atol=tol * 10)


@pytest.mark.parametrize("k", range(len(STARTS)))
def test_euler_lagrange_model_equals_newton_euler_with_rotation_matrices(k):
    x0, u = STARTS[k], INPUTS[k]
    sol = solve_ivp(lambda t, x: continuous_dynamics(x, u, PARAMS), (0.0, HORIZON), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12)
    _compare(sol.y[:, -1], _reference(x0, u, HORIZON), 1e-8)


def test_batched_dynamics_and_rk4_step_equal_newton_euler():
    """The simulation's own integrator (4 samples of 0.1 s) on both starts at once."""
    x = np.stack(STARTS)
    u = np.stack(INPUTS)
    u_dev = u.copy()
    u_dev[:, 0] -= PARAMS.mass * PARAMS.gravity
    np.testing.assert_allclose(dynamics_batch(x, u, PARAMS),
                               np.stack([continuous_dynamics(xi, ui, PARAMS)
                                         for xi, ui in zip(x, u)]), rtol=1e-12, atol=1e-12)
    steps = 4
    for _ in range(steps):
        x = nonlinear_step(x, u_dev, PARAMS, 0.1)
    for k in range(len(STARTS)):
        # RK4 with the simulation's substeps: local error ~ (h |rate|)^5, here < 1e-6
        _compare(x[k], _reference(STARTS[k], INPUTS[k], steps * 0.1), 1e-6)


def _plain_step(x: np.ndarray, u: np.ndarray, substeps: int = 4, dt: float = 0.1) -> np.ndarray:
    """One sample of RK4 on model.continuous_dynamics, written out (real or complex x)."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = continuous_dynamics(x, u, PARAMS)
        k2 = continuous_dynamics(x + 0.5 * h * k1, u, PARAMS)
        k3 = continuous_dynamics(x + 0.5 * h * k2, u, PARAMS)
        k4 = continuous_dynamics(x + h * k3, u, PARAMS)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def test_compiled_step_and_jacobians_equal_the_plain_numpy_step():
    """The compiled step to rounding; A by the complex step of the plain step (exact to
    rounding), B by a five-point central difference (error ~ h^4)."""
    from securetrack_cli.simulation.flatness import step_jacobians, step_with_jacobian

    x = np.stack(STARTS)
    u = np.stack(INPUTS)
    u_dev = u - np.array([PARAMS.mass * PARAMS.gravity, 0.0, 0.0, 0.0])
    a, b = step_jacobians(x, u_dev, PARAMS, 0.1)
    f, jac, other = step_with_jacobian(x, u_dev, PARAMS, 0.1, x[::-1])
    np.testing.assert_array_equal(jac, a)
    for k in range(len(STARTS)):
        ref = _plain_step(x[k], u[k])
        np.testing.assert_allclose(f[k], ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(other[k], _plain_step(x[::-1][k], u[k]), rtol=1e-13,
                                   atol=1e-13)
        cs = np.stack([_plain_step(x[k] + 1e-30j * e, u[k]).imag / 1e-30 for e in np.eye(12)], 1)
        np.testing.assert_allclose(a[k], cs, rtol=0, atol=1e-12 * np.abs(cs).max())
        h = 1e-3
        fd = np.stack([(-_plain_step(x[k], u[k] + 2 * h * e) + 8 * _plain_step(x[k], u[k] + h * e)
                        - 8 * _plain_step(x[k], u[k] - h * e) + _plain_step(x[k], u[k] - 2 * h * e))
                       / (12 * h) for e in np.eye(4)], 1)
        np.testing.assert_allclose(b[k], fd, rtol=0, atol=1e-9 * np.abs(fd).max())
    # a run gone astray: NaN in, NaN out (no exception), its neighbour untouched
    bad = x.copy()
    bad[0, 4] = np.nan
    stepped = nonlinear_step(bad, u_dev, PARAMS, 0.1)
    assert np.isnan(stepped[0]).all() and np.array_equal(stepped[1], f[1])
