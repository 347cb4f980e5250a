"""The quadrotor UAV (paper Section V-A, eqs. 25-26): nonlinear dynamics, hover
linearisation, zero-order-hold discretisation (eq. 1) and the sensor model (eqs. 2-3).

State order ``x, y, z, roll, pitch, yaw, vx, vy, vz, roll_rate, pitch_rate, yaw_rate``
(roll = phi, pitch = theta, yaw = psi); input order ``T, tau_roll, tau_pitch, tau_yaw``.
The attitude uses the zyx Euler angles, R = Rz(psi) Ry(theta) Rx(phi).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "roll", "pitch", "yaw",
    "vx", "vy", "vz", "roll_rate", "pitch_rate", "yaw_rate",
)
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


def zoh(ac: np.ndarray, bc: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: A = e^{Ac Ts}, B = int_0^Ts e^{Ac s} ds Bc (eq. 1)."""
    n, k = bc.shape
    aug = np.zeros((n + k, n + k))
    aug[:n, :n] = ac
    aug[:n, n:] = bc
    phi = expm(aug * ts)
    return phi[:n, :n], phi[:n, n:]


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


def _names(n: int, names: tuple[str, ...] | list[str] | None) -> list[str]:
    """The n state names: ``names`` if given, the quadrotor's for n = 12, else indices."""
    if names is not None:
        if len(names) != n:
            raise ValueError(f"{len(names)} state names for {n} states")
        return [str(x) for x in names]
    return list(STATE_NAMES) if n == N_STATES else [str(i) for i in range(n)]


def _subspace_states(basis: np.ndarray, tol: float = 1e-9,
                     names: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """Names of the states with a non-zero component in the subspace spanned by ``basis``."""
    if basis.size == 0:
        return []
    weight = np.linalg.norm(basis, axis=1)
    labels = _names(len(weight), names)
    return [labels[i] for i in np.flatnonzero(weight > tol)]


def _null_basis(mat: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``mat``."""
    u, s, vt = np.linalg.svd(mat)
    scale = s[0] if s.size and s[0] > 0 else 1.0
    rank = int(np.sum(s > rtol * scale))
    return vt[rank:].T


def _scaled(a: np.ndarray) -> np.ndarray:
    """Diagonal state scaling that balances A, so rank tests are not fooled by units."""
    return balance_scaling(a)


# Pure numpy (no scipy on the import path: a sweep served from the cache validates the
# config, hence discretises the model, and must start fast).

_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}
_THETA = ((3, 1.495585217958292e-2), (5, 2.539398330063230e-1), (7, 9.504178996162932e-1),
          (9, 2.097847961257068e0))
_THETA13 = 5.371920351148152


def expm(x: np.ndarray) -> np.ndarray:
    """Matrix exponential e^X, (n, n): Pade approximant with scaling and squaring
    (Higham 2005, the algorithm of scipy.linalg.expm before 1.9)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    eye = np.eye(n)
    norm = float(np.max(np.sum(np.abs(x), axis=0), initial=0.0))
    if not np.isfinite(norm):
        raise ValueError("expm: matrix is not finite")
    x2 = x @ x
    for m, theta in _THETA:
        if norm <= theta:
            b = _PADE[m]
            u_even, v_even = b[1] * eye, b[0] * eye
            power = eye
            for k in range(1, m // 2 + 1):
                power = power @ x2
                u_even = u_even + b[2 * k + 1] * power
                v_even = v_even + b[2 * k] * power
            return np.linalg.solve(v_even - x @ u_even, v_even + x @ u_even)
    s = max(0, int(np.ceil(np.log2(norm / _THETA13))))
    if s > 53:  # 2^s squarings amplify the rounding of the Pade step (1e-16) beyond 1:
        return np.full((n, n), np.nan)  # no meaningful result (scipy returns NaN/garbage too)
    y = np.ldexp(x, -s)  # exact; x / 2.0 ** s overflows to x / inf = 0 for s > 1023
    b = _PADE[13]
    y2 = y @ y
    y4 = y2 @ y2
    y6 = y4 @ y2
    u = y @ (y6 @ (b[13] * y6 + b[11] * y4 + b[9] * y2) + b[7] * y6 + b[5] * y4 + b[3] * y2
             + b[1] * eye)
    v = y6 @ (b[12] * y6 + b[10] * y4 + b[8] * y2) + b[6] * y6 + b[4] * y4 + b[2] * y2 \
        + b[0] * eye
    r = np.linalg.solve(v - u, v + u)
    for _ in range(s):
        r = r @ r
    return r


def balance_scaling(a: np.ndarray) -> np.ndarray:
    """Diagonal d (powers of 2) such that D^-1 A D has rows and columns of similar 2-norm
    (LAPACK dgebal, job 'S', no permutation: what scipy.linalg.matrix_balance returns as its
    scaling with permute=False), shape (n,)."""
    a = np.array(a, dtype=float)
    n = a.shape[0]
    d = np.ones(n)
    radix = 2.0
    sfmin1 = np.finfo(float).tiny / np.finfo(float).eps
    sfmin2 = sfmin1 * radix
    sfmax1, sfmax2 = 1.0 / sfmin1, 1.0 / sfmin2
    converged = False
    while not converged:
        converged = True
        for i in range(n):
            c = float(np.linalg.norm(a[:, i]))
            r = float(np.linalg.norm(a[i, :]))
            ca = float(np.max(np.abs(a[:, i])))
            ra = float(np.max(np.abs(a[i, :])))
            if c == 0.0 or r == 0.0:
                continue
            g = r / radix
            f = 1.0
            s = c + r
            while c < g and max(f, c, ca) < sfmax2 and min(r, g, ra) > sfmin2:
                f, c, ca, r, g, ra = f * radix, c * radix, ca * radix, r / radix, g / radix, \
                    ra / radix
            g = c / radix
            while g >= r and max(r, ra) < sfmax2 and min(f, c, g, ca) > sfmin2:
                f, c, g, ca, r, ra = f / radix, c / radix, g / radix, ca / radix, r * radix, \
                    ra * radix
            if c + r >= 0.95 * s:
                continue
            if f < 1.0 and d[i] < 1.0 and f * d[i] <= sfmin1:
                continue
            if f > 1.0 and d[i] > 1.0 and d[i] >= sfmax1 / f:
                continue
            d[i] *= f
            a[i, :] /= f
            a[:, i] *= f
            converged = False
    return d


def unobservable_states(a: np.ndarray, c: np.ndarray,
                        names: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """States with a component in the unobservable subspace of (A, C) (PBH-free rank test).
    ``names``: the n state names (default: the quadrotor's for n = 12, else indices)."""
    n = a.shape[0]
    if c.shape[0] == 0:
        return _names(n, names)
    d = _scaled(a)
    ab = a / d[:, None] * d[None, :]
    cb = c * d[None, :]
    obs = np.vstack([cb @ np.linalg.matrix_power(ab, k) for k in range(n)])
    return _subspace_states(_null_basis(obs), names=names)


def uncontrollable_states(a: np.ndarray, b: np.ndarray) -> list[str]:
    """States with a component orthogonal to the controllable subspace of (A, B)."""
    n = a.shape[0]
    d = _scaled(a)
    ab = a / d[:, None] * d[None, :]
    bb = b / d[:, None]
    ctrb = np.hstack([np.linalg.matrix_power(ab, k) @ bb for k in range(n)])
    return _subspace_states(_null_basis(ctrb.T))
