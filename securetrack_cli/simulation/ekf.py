"""The closed loop with an extended Kalman filter (``simulation.estimator: ekf``) or a
time-varying gain (``simulation.controller: trajectory``), for every run of a chunk at
once in numpy: the Monte Carlo of :func:`montecarlo.simulate_batch` for every
combination but the default (hover + kf, which the compiled kernel flies).

Per step k (x^(k) the one-step predictor based on I_k, Pi_k its covariance, as in
:mod:`montecarlo`):

    u(k) = ff_k - K_k x^(k)                         (eq. 15, or the TV-LQR of :mod:`ltv`)
    measurement update of mode r_k as today        (eqs. 17-19, C_r, R_r of the mode;
                                                    a mode without rows skips it)
    kf:  x^(k+1) = A x^_f + B u,  Pi_{k+1} = A Pi_f A' + W                     (eq. 18)
    ekf: x^(k+1) = f(x^_f, u),    Pi_{k+1} = F Pi_f F' + W,  F = df/dx at (x^_f, u)

with f the plant's step: the nonlinear rigid body (:func:`plant.nonlinear_step`, F by the
complex step, :func:`flatness.step_jacobians`) or, on the linear plant, x -> A x + B u
(F = A: the EKF is the Kalman filter). The estimate's step, F and the plant's step come
from one complex-step evaluation (:func:`flatness.step_with_jacobian`). The draws, the modes and the costs are those of
:func:`montecarlo.simulate_batch`; a run whose state stops being finite is frozen as NaN.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.system import ESTIMATORS
from .flatness import step_with_jacobian
from .inputs import _factor
from .plant import nonlinear_step

if TYPE_CHECKING:
    from .inputs import Draws, SensorLayout, SimulationInputs


def _rows(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.einsum("ij,kj->ik", x, m)


def simulate_loop(inputs: SimulationInputs, tracker, modes: np.ndarray, draws: Draws,
                  layout: SensorLayout, plant: str = "nonlinear",
                  estimator: str = "ekf") -> dict:
    """The closed loop of the module docstring on the runs of ``draws`` with mode paths
    ``modes`` (runs, steps), 1-based. ``tracker``: anything with K ((l, n) or (steps, l,
    n)), ff (steps, l) and d (steps+2, n). Returns position (runs, steps+1, n_ref),
    error (runs, steps+1), trace_cov (runs, steps+1) and cost (runs,)."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    a, b, w = inputs.A, inputs.B, np.asarray(inputs.W, dtype=float)
    q_w, r_w = inputs.Q, inputs.R
    params, dt = inputs.params, inputs.sample_time
    steps = inputs.steps
    runs, n = draws.z0.shape
    pos = list(inputs.position_index)
    k_gain = np.asarray(tracker.K, dtype=float)
    ff = np.asarray(tracker.ff, dtype=float)
    d = np.asarray(tracker.d, dtype=float)
    fw = _factor(w)
    x = _rows(draws.z0, _factor(inputs.X0))
    xhat = np.zeros((runs, n))
    mean = inputs.initial_mean(d[0])
    if mean is not None:  # simulation.initial: the runs and the filter start from the mean
        x, xhat = x + mean, xhat + mean
    pi = np.broadcast_to(np.asarray(inputs.X0, dtype=float), (runs, n, n)).copy()
    position = np.empty((runs, steps + 1, len(pos)))
    trace_cov = np.empty((runs, steps + 1))
    cost = np.zeros(runs)
    alive = np.ones(runs, dtype=bool)

    def step(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        if plant == "linear":
            return _rows(xs, a) + _rows(us, b)
        return nonlinear_step(xs, us, params, dt)

    for k in range(steps):
        position[:, k] = x[:, pos]
        trace_cov[:, k] = np.trace(pi, axis1=1, axis2=2)
        gain = k_gain[k] if k_gain.ndim == 3 else k_gain
        u = ff[k][None, :] - _rows(xhat, gain)
        e = x - d[k]
        cost += np.einsum("ij,jk,ik->i", e, q_w, e) + np.einsum("ij,jk,ik->i", u, r_w, u)
        xf, pf = xhat.copy(), pi.copy()
        for mode, pat in layout.patterns.items():
            idx = np.flatnonzero((modes[:, k] == mode) & alive)
            if idx.size == 0:
                continue
            cols = slice(None) if pat.columns is None else pat.columns
            innov = _rows(x[idx] - xhat[idx], pat.c) + _rows(draws.zv[idx, k][:, cols], pat.f)
            cp = pat.c @ pi[idx]                                # C Pi
            lt = cp @ pat.c.T + pat.r                           # eq. (19)
            g = np.linalg.solve(lt, cp)                         # Lt^-1 C Pi = K_k'
            xf[idx] = xhat[idx] + np.einsum("rbi,rb->ri", cp,
                                            np.linalg.solve(lt, innov[..., None])[..., 0])
            pf[idx] = pi[idx] - np.swapaxes(cp, 1, 2) @ g
        xn = np.full((runs, n), np.nan)
        with np.errstate(over="ignore", invalid="ignore"):
            if estimator == "kf" or plant == "linear":   # the EKF of a linear step is the KF
                xhat = _rows(xf, a) + _rows(u, b)
                jac = np.broadcast_to(a, (runs, n, n))
                xn[alive] = step(x[alive], u[alive])
            else:
                xhat = np.full((runs, n), np.nan)
                jac = np.full((runs, n, n), np.nan)
                if alive.any():
                    xhat[alive], jac[alive], xn[alive] = step_with_jacobian(
                        xf[alive], u[alive], params, dt, x[alive])
            pi = jac @ pf @ np.swapaxes(jac, 1, 2) + w
            pi = 0.5 * (pi + np.swapaxes(pi, 1, 2))
            xn[alive] += _rows(draws.zw[alive, k], fw)
        x = xn
        alive &= np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(xhat), axis=1) \
            & np.all(np.isfinite(pi), axis=(1, 2))
        x[~alive] = np.nan
    position[:, steps] = x[:, pos]
    trace_cov[:, steps] = np.trace(pi, axis1=1, axis2=2)
    error = np.linalg.norm(position - d[None, :steps + 1, pos], axis=2)
    return dict(position=position, error=error, trace_cov=trace_cov, cost=cost / steps)
