"""The finite-horizon time-varying LQR with an affine term (the paper's Lemma 4.1 with
A_k, B_k), and the tracker that flies it along the quadrotor's flatness nominal
(``simulation.controller: trajectory``).

Along a nominal (x_k^o, u_k^o) the step x(k+1) = f(x(k), u(k)) + w(k) is, to first order,

    e(k+1) = A_k e(k) + B_k v(k) + c_k + w(k),   e = x - x^o,  v = u - u^o,
    c_k = f(x_k^o, u_k^o) - x_{k+1}^o  (the nominal's defect: the flat nominal holds the
    continuous dynamics, not the sample-and-hold step),

and minimising sum ||e||_Q^2 + ||v||_R^2 backwards from S_H, q_H (Lemma 4.1, eqs. 9-11):

    L_k = B_k' S_{k+1} B_k + R,   Z_k = I - B_k L_k^-1 B_k' S_{k+1},
    S_k = A_k' S_{k+1} Z_k A_k + Q,   q_k = A_k' Z_k' (q_{k+1} + S_{k+1} c_k),
    v(k) = -L_k^-1 B_k' (S_{k+1} (A_k e(k) + c_k) + q_{k+1}).

With A_k = A, B_k = B, x^o = d and u^o = 0 this is eq. (14)-(15) (c_k = d~_{k+1} =
A d_k - d_{k+1}), which :class:`tracker.Tracker` flies with the steady S. Written as
u(k) = -K_k x^(k) + ff_k: K_k = L_k^-1 B_k' S_{k+1} A_k and
ff_k = u_k^o + K_k x_k^o - L_k^-1 B_k' (S_{k+1} c_k + q_{k+1}).

Pure numpy/scipy, no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import flatness
from .plant import nonlinear_step
from .tracker import circle_on_states, lqr_steady_state

if TYPE_CHECKING:
    from .inputs import SimulationInputs


@dataclass(frozen=True, eq=False)
class TimeVaryingLQR:
    """The backward recursion's result over a horizon of H steps: S (H+1, n, n),
    q (H+1, n), K (H, l, n) = L_k^-1 B_k' S_{k+1} A_k, G (H, l, n) = L_k^-1 B_k' and
    h (H, l) = G_k (S_{k+1} c_k + q_{k+1}), so v(k) = -K_k e(k) - h_k."""

    S: np.ndarray
    q: np.ndarray
    K: np.ndarray
    G: np.ndarray
    h: np.ndarray


def tv_lqr(a: np.ndarray, b: np.ndarray, c: np.ndarray, q_w: np.ndarray, r_w: np.ndarray,
           s_end: np.ndarray, q_end: np.ndarray | None = None) -> TimeVaryingLQR:
    """Lemma 4.1 with A_k (H, n, n), B_k (H, n, l), affine terms c_k (H, n), weights Q
    (n, n), R (l, l) and the terminal S_H = ``s_end`` (n, n), q_H = ``q_end`` (n,) (default
    0). See the module docstring for the recursion."""
    a, b, c = (np.asarray(m, dtype=float) for m in (a, b, c))
    horizon, n = c.shape
    l = b.shape[2]
    s = np.empty((horizon + 1, n, n))
    q = np.empty((horizon + 1, n))
    k_gain = np.empty((horizon, l, n))
    g_gain = np.empty((horizon, l, n))
    h = np.empty((horizon, l))
    s[horizon] = s_end
    q[horizon] = 0.0 if q_end is None else q_end
    eye = np.eye(n)
    for k in range(horizon - 1, -1, -1):
        sn, ak, bk = s[k + 1], a[k], b[k]
        ell = bk.T @ sn @ bk + r_w
        ell = 0.5 * (ell + ell.T)
        g = np.linalg.solve(ell, bk.T)
        z = eye - bk @ g @ sn
        sk = ak.T @ sn @ z @ ak + q_w
        s[k] = 0.5 * (sk + sk.T)
        q[k] = ak.T @ z.T @ (q[k + 1] + sn @ c[k])
        k_gain[k] = g @ sn @ ak
        g_gain[k] = g
        h[k] = g @ (sn @ c[k] + q[k + 1])
    return TimeVaryingLQR(s, q, k_gain, g_gain, h)


def forgetting_steps(a: np.ndarray, b: np.ndarray, q_w: np.ndarray, r_w: np.ndarray) -> int:
    """Steps after which the steady closed loop A Z (eqs. 9-10) has forgotten a terminal
    condition: rho(AZ)^extra < 1e-13 (as :class:`tracker.Tracker`)."""
    _, _, z = lqr_steady_state(a, b, q_w, r_w)
    rho = float(np.max(np.abs(np.linalg.eigvals(a @ z))))
    if rho == 0:
        return 0
    return int(min(20_000, math.ceil(math.log(1e-13) / math.log(min(rho, 1 - 1e-12)))))


@dataclass(frozen=True, eq=False)
class TrajectoryTracker:
    """u(k) = -K[k] x^(k) + ff[k] along a nominal: K (steps, l, n), ff (steps, l) (inputs
    as the deviation from hover), the reference d (steps+2, n) whose positions the errors
    are measured against, and the nominal x_nom (steps+1, n), u_nom (steps, l)."""

    K: np.ndarray
    ff: np.ndarray
    d: np.ndarray
    x_nom: np.ndarray
    u_nom: np.ndarray

    @classmethod
    def from_nominal(cls, x_nom: np.ndarray, u_nom: np.ndarray, d: np.ndarray, steps: int,
                     q_w: np.ndarray, r_w: np.ndarray, params, dt: float,
                     period_steps: int | None = None) -> "TrajectoryTracker":
        """The TV-LQR along x_nom (H+1, 12), u_nom (H, 4) (deviation from hover), H >= steps:
        A_k, B_k and c_k of :func:`plant.nonlinear_step` along it, S_H = Q, q_H = 0; the
        first ``steps`` gains are kept. ``period_steps``: the nominal repeats after that
        many steps, so A_k, B_k, c_k are computed on one period and repeated."""
        x_nom = np.asarray(x_nom, dtype=float)
        u_nom = np.asarray(u_nom, dtype=float)
        horizon = u_nom.shape[0]
        if x_nom.shape[0] != horizon + 1 or horizon < steps:
            raise ValueError("x_nom needs one row more than u_nom, and u_nom at least steps rows")
        m = horizon if period_steps is None else min(int(period_steps), horizon)
        a, b = flatness.step_jacobians(x_nom[:m], u_nom[:m], params, dt)
        c = nonlinear_step(x_nom[:m], u_nom[:m], params, dt) - x_nom[1:m + 1]
        if m < horizon:
            reps = -(-horizon // m)
            a, b, c = (np.concatenate([v] * reps)[:horizon] for v in (a, b, c))
        lqr = tv_lqr(a, b, c, q_w, r_w, np.asarray(q_w, dtype=float))
        k_gain = lqr.K[:steps]
        ff = u_nom[:steps] + np.einsum("kij,kj->ki", k_gain, x_nom[:steps]) - lqr.h[:steps]
        return cls(k_gain, ff, np.asarray(d, dtype=float)[:steps + 2], x_nom[:steps + 1],
                   u_nom[:steps])

    @classmethod
    def build(cls, inputs: SimulationInputs) -> "TrajectoryTracker":
        """Along the flatness nominal of the scenario's circle, on a horizon extended past
        the run until the closed loop has forgotten its end (:func:`forgetting_steps`)."""
        params = inputs.params
        if params is None:
            raise ValueError("the trajectory controller linearises the quadrotor's rigid "
                             "body (eqs. 25-26); this plant is a linear model")
        steps = inputs.steps
        extra = forgetting_steps(inputs.A, inputs.B, inputs.Q, inputs.R)
        horizon = steps + extra
        d = circle_on_states(inputs.center, inputs.radius, inputs.period, inputs.sample_time,
                             horizon, inputs.A.shape[0], inputs.position_index,
                             inputs.velocity_index)
        flat = flatness.circle_flat_outputs(d, inputs.position_index, inputs.center,
                                            inputs.radius, inputs.period, inputs.sample_time)
        x_nom, _, u = flatness.flat_nominal(flat[:, :horizon + 1], params)
        u_nom = flatness.hover_deviation(u[:horizon], params)
        lap = inputs.period / inputs.sample_time
        period_steps = int(round(lap)) if abs(lap - round(lap)) < 1e-9 * lap else None
        return cls.from_nominal(x_nom, u_nom, d, steps, inputs.Q, inputs.R, params,
                                inputs.sample_time, period_steps)


def lap_jacobians(inputs: SimulationInputs) -> np.ndarray:
    """A_k (K, 12, 12) of the step along one lap of the scenario's circle (K = period /
    sample time, rounded): the time-varying model of :func:`bound.periodic.j_est_periodic`."""
    params = inputs.params
    if params is None:
        raise ValueError("the lap's Jacobians exist only for the quadrotor")
    lap = max(1, int(round(inputs.period / inputs.sample_time)))
    d = circle_on_states(inputs.center, inputs.radius, inputs.period, inputs.sample_time,
                         lap, inputs.A.shape[0], inputs.position_index, inputs.velocity_index)
    flat = flatness.circle_flat_outputs(d, inputs.position_index, inputs.center,
                                        inputs.radius, inputs.period, inputs.sample_time)
    x_nom, _, u = flatness.flat_nominal(flat[:, :lap], params)
    a, _ = flatness.step_jacobians(x_nom, flatness.hover_deviation(u, params), params,
                                   inputs.sample_time, inputs=False)
    return a
