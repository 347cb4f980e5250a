"""The quadrotor's rigid body (eqs. 25-26) compiled (numba, cached on disk): the sample's
step of :func:`plant.nonlinear_step` (fixed-step RK4, the input held) and its Jacobians,
each run of a batch on its own.

Per run, with T = m g + u_T the thrust and tau the torques:

    zeta'' = (T R e3 - Dd zeta') / m - g e3                                   (eq. 25)
    eta''  = M^-1 (tau - C eta'),  M = W^T I W,
             C eta' = W^T (I (dW/dt) eta' + omega x I omega),  omega = W eta'     (eq. 26)

(as :func:`model.quadrotor.continuous_dynamics`). M^-1 is applied as W^-1 I^-1 W^-T:
W's lower 2 x 2 block is a rotation by the roll with its second column scaled by
cos(theta) (det W = cos(theta)), so both solves are in closed form, singular only at
theta = +-pi/2 (the Euler angles' own singularity).

The Jacobians of the step, A = df/dx (and B = df/du), are its exact derivative: the
tangent (dx_s/dx0, dx_s/du) is carried through every RK4 stage by the chain rule,
dk_i = J(X_i) (dX_i/dx0) (+ J_u), with J = d(dx/dt)/d(x, u) at the stage's state in
closed form: the translational rows from d(R e3)/d(roll, pitch, yaw) and the drag, the
rotational rows (eta'' against roll, pitch, the three angle rates and the torques) by
differentiating the lines of eq. (26) one by one (forward mode). The position enters no
derivative, the yaw only R e3. The tests check A and B against the complex step and
finite differences of a plain numpy RK4 of :func:`model.quadrotor.continuous_dynamics`.

Why compiled: at every step of every run the EKF needs the step and its 12 x 12 Jacobian;
numpy's batched complex step spent milliseconds a step on arrays of a few runs.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..bound.kernels.flags import PLAIN, inner

#: numba's defaults, cached, with numpy's error model (a division by zero gives inf/NaN,
#: as numpy does, with no exception check) and the GIL released (threads run chunks).
FLAGS = dict(PLAIN, nogil=True, error_model="numpy")


@njit(**inner(FLAGS))
def _rotational(cf, sf, ct, st, a0, a1, a2, t0, t1, t2, ixx, iyy, izz):
    """eta'' of eq. (26) at the cosines and sines of roll (cf, sf) and pitch (ct, st),
    rates a = eta', torques t. Returns (eta''_0, eta''_1, eta''_2)."""
    # omega = W a
    w0 = a0 - st * a2
    w1 = cf * a1 + sf * ct * a2
    w2 = -sf * a1 + cf * ct * a2
    # v = (dW/dt) a
    v0 = -ct * a1 * a2
    v1 = -sf * a0 * a1 + (cf * ct * a0 - sf * st * a1) * a2
    v2 = -cf * a0 * a1 + (-sf * ct * a0 - cf * st * a1) * a2
    # g = I v + omega x I omega
    iw0, iw1, iw2 = ixx * w0, iyy * w1, izz * w2
    g0 = ixx * v0 + (w1 * iw2 - w2 * iw1)
    g1 = iyy * v1 + (w2 * iw0 - w0 * iw2)
    g2 = izz * v2 + (w0 * iw1 - w1 * iw0)
    # r = tau - W^T g
    r0 = t0 - g0
    r1 = t1 - (cf * g1 - sf * g2)
    r2 = t2 - (-st * g0 + sf * ct * g1 + cf * ct * g2)
    # W^T y = r
    s = (r2 + st * r0) / ct
    y0, y1, y2 = r0, cf * r1 + sf * s, -sf * r1 + cf * s
    # W e = y / I
    z0, z1, z2 = y0 / ixx, y1 / iyy, y2 / izz
    e1 = cf * z1 - sf * z2
    e2 = (sf * z1 + cf * z2) / ct
    return z0 + st * e2, e1, e2


@njit(**inner(FLAGS))
def _derivative(x, thrust, tau, mass, gravity, drag, inertia, out):
    """out (12,) = dx/dt of eqs. (25)-(26) at x (12,), thrust T, torques tau (3,)."""
    cf, sf = np.cos(x[3]), np.sin(x[3])
    ct, st = np.cos(x[4]), np.sin(x[4])
    cp, sp = np.cos(x[5]), np.sin(x[5])
    for i in range(3):
        out[i] = x[6 + i]
        out[3 + i] = x[9 + i]
    out[6] = ((cp * st * cf + sp * sf) * thrust - drag[0] * x[6]) / mass
    out[7] = ((sp * st * cf - cp * sf) * thrust - drag[1] * x[7]) / mass
    out[8] = (ct * cf * thrust - drag[2] * x[8]) / mass - gravity
    e0, e1, e2 = _rotational(cf, sf, ct, st, x[9], x[10], x[11], tau[0], tau[1], tau[2],
                             inertia[0], inertia[1], inertia[2])
    out[9], out[10], out[11] = e0, e1, e2


@njit(**inner(FLAGS))
def _rotational_partials(cf, sf, ct, st, a0, a1, a2, t0, t1, t2, ixx, iyy, izz, n_dir, rot):
    """rot[:, j] = d eta''/d z_j of :func:`_rotational` (eq. 26) for the directions z =
    (roll, pitch, the three rates, the three torques), the first ``n_dir`` of them: the
    lines of :func:`_rotational` differentiated one by one (forward mode). The primal
    lines are :func:`_rotational`'s again: one function doing both (no directions for
    the step) measured 20 % slower on the Jacobians."""
    w0 = a0 - st * a2
    w1 = cf * a1 + sf * ct * a2
    w2 = -sf * a1 + cf * ct * a2
    pv = cf * ct * a0 - sf * st * a1
    qv = -sf * ct * a0 - cf * st * a1
    v0 = -ct * a1 * a2
    v1 = -sf * a0 * a1 + pv * a2
    v2 = -cf * a0 * a1 + qv * a2
    iw0, iw1, iw2 = ixx * w0, iyy * w1, izz * w2
    g0 = ixx * v0 + (w1 * iw2 - w2 * iw1)
    g1 = iyy * v1 + (w2 * iw0 - w0 * iw2)
    g2 = izz * v2 + (w0 * iw1 - w1 * iw0)
    r0 = t0 - g0
    r1 = t1 - (cf * g1 - sf * g2)
    r2 = t2 - (-st * g0 + sf * ct * g1 + cf * ct * g2)
    s = (r2 + st * r0) / ct
    y1, y2 = cf * r1 + sf * s, -sf * r1 + cf * s
    z1, z2 = y1 / iyy, y2 / izz
    e2 = (sf * z1 + cf * z2) / ct
    for j in range(n_dir):
        dcf = -sf if j == 0 else 0.0
        dsf = cf if j == 0 else 0.0
        dct = -st if j == 1 else 0.0
        dst = ct if j == 1 else 0.0
        da0 = 1.0 if j == 2 else 0.0
        da1 = 1.0 if j == 3 else 0.0
        da2 = 1.0 if j == 4 else 0.0
        dt0 = 1.0 if j == 5 else 0.0
        dt1 = 1.0 if j == 6 else 0.0
        dt2 = 1.0 if j == 7 else 0.0
        dsfct = dsf * ct + sf * dct
        dcfct = dcf * ct + cf * dct
        dw0 = da0 - dst * a2 - st * da2
        dw1 = dcf * a1 + cf * da1 + dsfct * a2 + sf * ct * da2
        dw2 = -dsf * a1 - sf * da1 + dcfct * a2 + cf * ct * da2
        dpv = dcfct * a0 + cf * ct * da0 - (dsf * st + sf * dst) * a1 - sf * st * da1
        dqv = -dsfct * a0 - sf * ct * da0 - (dcf * st + cf * dst) * a1 - cf * st * da1
        dv0 = -dct * a1 * a2 - ct * (da1 * a2 + a1 * da2)
        dv1 = -dsf * a0 * a1 - sf * (da0 * a1 + a0 * da1) + dpv * a2 + pv * da2
        dv2 = -dcf * a0 * a1 - cf * (da0 * a1 + a0 * da1) + dqv * a2 + qv * da2
        diw0, diw1, diw2 = ixx * dw0, iyy * dw1, izz * dw2
        dg0 = ixx * dv0 + (dw1 * iw2 + w1 * diw2 - dw2 * iw1 - w2 * diw1)
        dg1 = iyy * dv1 + (dw2 * iw0 + w2 * diw0 - dw0 * iw2 - w0 * diw2)
        dg2 = izz * dv2 + (dw0 * iw1 + w0 * diw1 - dw1 * iw0 - w1 * diw0)
        dr0 = dt0 - dg0
        dr1 = dt1 - (dcf * g1 + cf * dg1 - dsf * g2 - sf * dg2)
        dr2 = dt2 - (-dst * g0 - st * dg0 + dsfct * g1 + sf * ct * dg1 + dcfct * g2
                     + cf * ct * dg2)
        ds = (dr2 + dst * r0 + st * dr0 - s * dct) / ct
        dz0 = dr0 / ixx
        dz1 = (dcf * r1 + cf * dr1 + dsf * s + sf * ds) / iyy
        dz2 = (-dsf * r1 - sf * dr1 + dcf * s + cf * ds) / izz
        de2 = (dsf * z1 + sf * dz1 + dcf * z2 + cf * dz2 - e2 * dct) / ct
        rot[0, j] = dz0 + dst * e2 + st * de2
        rot[1, j] = dcf * z1 + cf * dz1 - dsf * z2 - sf * dz2
        rot[2, j] = de2


@njit(**inner(FLAGS))
def _tangent(x, thrust, tau, mass, drag, inertia, phi_t, dk, re3, rot):
    """dk (12, c) = J(x) phi_t + [0 | J_u] (c = 12: the state's columns only; c = 16:
    also the input's, whose direct term J_u = d(dx/dt)/du is added), J = d(dx/dt)/dx at
    x (12,) under thrust T and torques tau (3,). ``re3`` (3, 3), ``rot`` (3, 8): work
    space."""
    cols = phi_t.shape[1]
    cf, sf = np.cos(x[3]), np.sin(x[3])
    ct, st = np.cos(x[4]), np.sin(x[4])
    cp, sp = np.cos(x[5]), np.sin(x[5])
    # d(R e3)/d(roll, pitch, yaw), rows x, y, z
    re3[0, 0], re3[0, 1], re3[0, 2] = -cp * st * sf + sp * cf, cp * ct * cf, -sp * st * cf + cp * sf
    re3[1, 0], re3[1, 1], re3[1, 2] = -sp * st * sf - cp * cf, sp * ct * cf, cp * st * cf + sp * sf
    re3[2, 0], re3[2, 1], re3[2, 2] = -ct * sf, -st * cf, 0.0
    # eta'' against roll, pitch, the rates and (with inputs) the torques
    _rotational_partials(cf, sf, ct, st, x[9], x[10], x[11], tau[0], tau[1], tau[2],
                         inertia[0], inertia[1], inertia[2], 8 if cols > 12 else 5, rot)
    t_m = thrust / mass
    for c in range(cols):
        for i in range(3):
            dk[i, c] = phi_t[6 + i, c]
            dk[3 + i, c] = phi_t[9 + i, c]
            dk[6 + i, c] = (t_m * (re3[i, 0] * phi_t[3, c] + re3[i, 1] * phi_t[4, c]
                                   + re3[i, 2] * phi_t[5, c])
                            - drag[i] / mass * phi_t[6 + i, c])
            dk[9 + i, c] = (rot[i, 0] * phi_t[3, c] + rot[i, 1] * phi_t[4, c]
                            + rot[i, 2] * phi_t[9, c] + rot[i, 3] * phi_t[10, c]
                            + rot[i, 4] * phi_t[11, c])
    if cols > 12:
        # R e3 / m on the thrust's column, M^-1 on the torques'
        dk[6, 12] += (cp * st * cf + sp * sf) / mass
        dk[7, 12] += (sp * st * cf - cp * sf) / mass
        dk[8, 12] += ct * cf / mass
        for i in range(3):
            for j in range(3):
                dk[9 + i, 13 + j] += rot[i, 5 + j]


@njit(**FLAGS)
def derivatives(x, u, mass, gravity, drag, inertia, out):
    """out (runs, 12) = dx/dt of eqs. (25)-(26) at x (runs, 12) under u (runs, 4) = (T,
    tau), T the total thrust."""
    for r in range(x.shape[0]):
        _derivative(x[r], u[r, 0], u[r, 1:4], mass, gravity, drag, inertia, out[r])


@njit(**FLAGS)
def rk4_steps(x, u_dev, mass, gravity, drag, inertia, dt, substeps, out):
    """out (runs, 12) = the step of each run: RK4 of eqs. (25)-(26) over dt in
    ``substeps`` substeps, x (runs, 12), u_dev (runs, 4) (T = m g + u_T) held."""
    runs = x.shape[0]
    h = dt / substeps
    k1, k2, k3, k4 = np.empty(12), np.empty(12), np.empty(12), np.empty(12)
    xs, xi = np.empty(12), np.empty(12)
    for r in range(runs):
        thrust = u_dev[r, 0] + mass * gravity
        tau = u_dev[r, 1:4]
        xs[:] = x[r]
        for _ in range(substeps):
            _derivative(xs, thrust, tau, mass, gravity, drag, inertia, k1)
            for i in range(12):
                xi[i] = xs[i] + 0.5 * h * k1[i]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k2)
            for i in range(12):
                xi[i] = xs[i] + 0.5 * h * k2[i]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k3)
            for i in range(12):
                xi[i] = xs[i] + h * k3[i]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k4)
            for i in range(12):
                xs[i] = xs[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        out[r] = xs


@njit(**FLAGS)
def rk4_jacobians(x, u_dev, mass, gravity, drag, inertia, dt, substeps, out, jac):
    """out (runs, 12) = the step of each run (as :func:`rk4_steps`) and jac (runs, 12, c)
    its exact derivative: c = 12, df/dx; c = 16, [df/dx | df/du]."""
    runs = x.shape[0]
    cols = jac.shape[2]
    h = dt / substeps
    k1, k2, k3, k4 = np.empty(12), np.empty(12), np.empty(12), np.empty(12)
    xs, xi = np.empty(12), np.empty(12)
    d1, d2, d3, d4 = (np.empty((12, cols)), np.empty((12, cols)), np.empty((12, cols)),
                      np.empty((12, cols)))
    ps, pi = np.empty((12, cols)), np.empty((12, cols))
    re3, rot = np.empty((3, 3)), np.empty((3, 8))
    for r in range(runs):
        thrust = u_dev[r, 0] + mass * gravity
        tau = u_dev[r, 1:4]
        xs[:] = x[r]
        ps[:] = 0.0
        for i in range(12):
            ps[i, i] = 1.0
        for _ in range(substeps):
            _derivative(xs, thrust, tau, mass, gravity, drag, inertia, k1)
            _tangent(xs, thrust, tau, mass, drag, inertia, ps, d1, re3, rot)
            for i in range(12):
                xi[i] = xs[i] + 0.5 * h * k1[i]
            for i in range(12):
                for c in range(cols):
                    pi[i, c] = ps[i, c] + 0.5 * h * d1[i, c]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k2)
            _tangent(xi, thrust, tau, mass, drag, inertia, pi, d2, re3, rot)
            for i in range(12):
                xi[i] = xs[i] + 0.5 * h * k2[i]
            for i in range(12):
                for c in range(cols):
                    pi[i, c] = ps[i, c] + 0.5 * h * d2[i, c]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k3)
            _tangent(xi, thrust, tau, mass, drag, inertia, pi, d3, re3, rot)
            for i in range(12):
                xi[i] = xs[i] + h * k3[i]
            for i in range(12):
                for c in range(cols):
                    pi[i, c] = ps[i, c] + h * d3[i, c]
            _derivative(xi, thrust, tau, mass, gravity, drag, inertia, k4)
            _tangent(xi, thrust, tau, mass, drag, inertia, pi, d4, re3, rot)
            for i in range(12):
                xs[i] = xs[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                for c in range(cols):
                    ps[i, c] = ps[i, c] + (h / 6.0) * (d1[i, c] + 2.0 * d2[i, c]
                                                       + 2.0 * d3[i, c] + d4[i, c])
        out[r] = xs
        jac[r] = ps


def warmup() -> None:
    """Compile (or load from numba's on-disk cache) the step and its Jacobians with the
    argument types :mod:`plant` and :mod:`flatness` pass (one compiled variant each)."""
    x, u = np.zeros((1, 12)), np.zeros((1, 4))
    drag, inertia = np.ones(3), np.ones(3)
    out = np.empty((1, 12))
    derivatives(x, u, 1.0, 9.81, drag, inertia, out)
    rk4_steps(x, u, 1.0, 9.81, drag, inertia, 0.1, 4, out)
    for cols in (12, 16):
        rk4_jacobians(x, u, 1.0, 9.81, drag, inertia, 0.1, 4, out, np.empty((1, 12, cols)))
