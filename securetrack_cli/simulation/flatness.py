"""The quadrotor's nominal state and input along a reference by differential flatness
(Mellinger and Kumar, ICRA 2011), and the Jacobians of the discretised nonlinear step
along it (the A_k, B_k of a trajectory linearisation).

Flat outputs: the position zeta(t) and the yaw psi = 0. From eq. (25),
R e3 T = m (zeta'' + g e3) + Dd zeta' =: f, so the thrust is T = ||f|| and the body axis
z_b = R e3 = f / T = (sin theta cos phi, -sin phi, cos theta cos phi) at psi = 0 gives
phi = -asin(z_b,y), theta = atan2(z_b,x, z_b,z). Their first and second derivatives come
from zeta''' and zeta'''' by second-order forward differentiation (a value and two
derivatives carried through every operation, :class:`_Jet`), and eq. (26) gives the
torques tau = M(eta) eta'' + C(eta, eta') eta'.

The Jacobians of the step (RK4 of eqs. 25-26 over one sample with the input held,
:func:`plant.nonlinear_step`) are its exact derivative, carried through the RK4 stages by
the compiled rigid body (:mod:`rigid_body`): exact to rounding, no step to tune.

Arrays in, arrays out (numpy; the step and its Jacobians compiled).
"""
from __future__ import annotations

import numpy as np

from ..model.quadrotor import QuadrotorParams
from .plant import NONLINEAR_SUBSTEPS, linearised_step, nonlinear_step


class _Jet:
    """A value with its first and second time derivatives (arrays of one shape)."""

    __slots__ = ("v", "d1", "d2")

    def __init__(self, v, d1, d2):
        self.v, self.d1, self.d2 = v, d1, d2

    def __add__(self, o: "_Jet") -> "_Jet":
        return _Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)

    def __mul__(self, o: "_Jet") -> "_Jet":
        return _Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1,
                    self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2)

    def __truediv__(self, o: "_Jet") -> "_Jet":
        c0 = self.v / o.v
        c1 = (self.d1 - c0 * o.d1) / o.v
        c2 = (self.d2 - 2.0 * c1 * o.d1 - c0 * o.d2) / o.v
        return _Jet(c0, c1, c2)

    def apply(self, f0, f1, f2) -> "_Jet":
        """g(self) for g with value f0, derivative f1 and second derivative f2 at self.v."""
        return _Jet(f0, f1 * self.d1, f2 * self.d1 ** 2 + f1 * self.d2)

    def sqrt(self) -> "_Jet":
        r = np.sqrt(self.v)
        return self.apply(r, 0.5 / r, -0.25 / (r * self.v))

    def asin(self) -> "_Jet":
        c = 1.0 - self.v ** 2
        return self.apply(np.arcsin(self.v), 1.0 / np.sqrt(c), self.v / c ** 1.5)


def _atan2(y: _Jet, x: _Jet) -> _Jet:
    """atan2(y, x) with theta' = (x y' - y x') / r2, theta'' from its quotient rule."""
    r2 = x.v ** 2 + y.v ** 2
    num = x.v * y.d1 - y.v * x.d1
    num1 = x.v * y.d2 - y.v * x.d2
    r21 = 2.0 * (x.v * x.d1 + y.v * y.d1)
    return _Jet(np.arctan2(y.v, x.v), num / r2, (num1 * r2 - num * r21) / r2 ** 2)


def circle_flat_outputs(d: np.ndarray, positions, center, radius: float, period: float,
                        sample_time: float) -> np.ndarray:
    """zeta and its derivatives 1..4 at the samples of a circle reference ``d``
    (:func:`tracker.circle_on_states`, (K, n)) flown on the quadrotor's position states
    ``positions`` (indices among x, y, z = 0, 1, 2): shape (5, K, 3). The phase is read
    from d_0; a position not referenced is held at 0, as in d."""
    positions = tuple(int(i) for i in positions)
    if not set(positions) <= {0, 1, 2}:
        raise ValueError(f"the flatness nominal needs the reference on positions x, y, z, "
                         f"got state indices {positions}")
    d = np.asarray(d, dtype=float)
    center = np.asarray(center, dtype=float)
    i0, i1 = positions[0], positions[1]
    phase = np.arctan2(d[0, i1] - center[1], d[0, i0] - center[0])
    omega = 2.0 * np.pi / period
    th = phase + omega * sample_time * np.arange(d.shape[0])
    out = np.zeros((5, d.shape[0], 3))
    for order in range(5):
        scale = radius * omega ** order
        out[order, :, i0] = scale * np.cos(th + order * np.pi / 2)
        out[order, :, i1] = scale * np.sin(th + order * np.pi / 2)
    out[0, :, i0] += center[0]
    out[0, :, i1] += center[1]
    if len(positions) == 3:
        out[0, :, positions[2]] = center[2]
    return out


def flat_nominal(flat: np.ndarray, params: QuadrotorParams
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nominal of flat outputs ``flat`` (5, K, 3) (zeta, zeta', ..., zeta''''; yaw 0):
    state x (K, 12), its time derivative x' (K, 12) and input u (K, 4) = (T, tau) with T
    the total thrust (eqs. 25-26 inverted; see the module docstring)."""
    flat = np.asarray(flat, dtype=float)
    m, g = params.mass, params.gravity
    drag = np.asarray(params.drag, dtype=float)
    inertia = np.asarray(params.inertia, dtype=float)
    pos, vel, acc, jerk, snap = flat
    e3 = np.array([0.0, 0.0, 1.0])
    f = [_Jet(m * (acc[:, i] + g * e3[i]) + drag[i] * vel[:, i],
              m * jerk[:, i] + drag[i] * acc[:, i],
              m * snap[:, i] + drag[i] * jerk[:, i]) for i in range(3)]
    thrust = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()
    zb = [fi / thrust for fi in f]
    phi = zb[1].asin()
    phi = _Jet(-phi.v, -phi.d1, -phi.d2)
    theta = _atan2(zb[0], zb[2])
    k = pos.shape[0]
    zero = np.zeros(k)
    eta = np.stack([phi.v, theta.v, zero], 1)
    eta_d = np.stack([phi.d1, theta.d1, zero], 1)
    eta_dd = np.stack([phi.d2, theta.d2, zero], 1)
    tau = _euler_torques(eta, eta_d, eta_dd, inertia)
    x = np.concatenate([pos, eta, vel, eta_d], axis=1)
    xdot = np.concatenate([vel, eta_d, acc, eta_dd], axis=1)
    u = np.concatenate([thrust.v[:, None], tau], axis=1)
    return x, xdot, u


def _euler_torques(eta, eta_d, eta_dd, inertia) -> np.ndarray:
    """Eq. (26) solved for the torques: tau = M eta'' + C eta', with M = W' I W and
    C eta' = W' (I W' eta' + omega x I omega), omega = W eta' (as
    :func:`model.quadrotor.continuous_dynamics`). All (K, 3)."""
    phi, theta = eta[:, 0], eta[:, 1]
    dphi, dtheta = eta_d[:, 0], eta_d[:, 1]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    zero, one = np.zeros_like(phi), np.ones_like(phi)
    w = np.stack([np.stack([one, zero, -st], 1), np.stack([zero, cf, sf * ct], 1),
                  np.stack([zero, -sf, cf * ct], 1)], 1)
    w_dot = np.stack([
        np.stack([zero, zero, -ct * dtheta], 1),
        np.stack([zero, -sf * dphi, cf * ct * dphi - sf * st * dtheta], 1),
        np.stack([zero, -cf * dphi, -sf * ct * dphi - cf * st * dtheta], 1)], 1)
    omega = np.einsum("kij,kj->ki", w, eta_d)
    i_wdot = inertia * np.einsum("kij,kj->ki", w_dot, eta_d)
    coriolis = np.einsum("kji,kj->ki", w, i_wdot + np.cross(omega, inertia * omega))
    m_eta = np.einsum("kji,kj->ki", w, inertia * np.einsum("kij,kj->ki", w, eta_dd))
    return m_eta + coriolis


def hover_deviation(u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Input (K, 4) as the deviation from hover (T - m g, tau), the convention of
    :func:`plant.nonlinear_step` and of the linear model."""
    out = np.array(u, dtype=float)
    out[:, 0] -= params.mass * params.gravity
    return out


def step_jacobians(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                   inputs: bool = True, substeps: int = NONLINEAR_SUBSTEPS
                   ) -> tuple[np.ndarray, np.ndarray | None]:
    """A_k = df/dx, B_k = df/du of the step f = :func:`plant.nonlinear_step` at each row
    of x (K, 12), u_dev (K, 4) (deviation from hover), exact to rounding
    (:func:`plant.linearised_step`). Returns (A (K, 12, 12), B (K, 12, 4) or None when
    ``inputs`` is False)."""
    _, jac = linearised_step(np.asarray(x, dtype=float), np.asarray(u_dev, dtype=float),
                             params, dt, inputs, substeps)
    n = jac.shape[1]
    return (np.ascontiguousarray(jac[:, :, :n]),
            np.ascontiguousarray(jac[:, :, n:]) if inputs else None)


def step_with_jacobian(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                       x_other: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """f(x), A = df/dx at x and f(x_other) under the same inputs (the EKF's predicted
    estimate, its Jacobian and the true state's step). x, x_other (K, 12), u_dev (K, 4)."""
    fx, jac = linearised_step(np.asarray(x, dtype=float), np.asarray(u_dev, dtype=float),
                              params, dt, False)
    other = None if x_other is None else nonlinear_step(x_other, u_dev, params, dt)
    return fx, jac, other
