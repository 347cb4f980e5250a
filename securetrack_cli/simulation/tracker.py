"""The LQG reference tracker of Lemma 4.2 (paper eqs. 9-11, 14-15) and the circular
reference of Section V-C.

With the tracking error x~(k) = x(k) - d_k the plant (1) reads (eq. 14)

    x~(k+1) = A x~(k) + B u(k) + d~_{k+1} + w(k),    d~_{k+1} = A d_k - d_{k+1},

and minimising the cost-to-go ||x~||_S^2 + 2 q' x~ + c over u(k) gives
u = -L^-1 B' (S (A x~(k) + d~_{k+1}) + q_{k+1}). Since A x~(k) + d~_{k+1} = A x(k) - d_{k+1},
this is eq. (15), u(k) = -L^-1 B' (S (A xhat(k) - d_{k+1}) + q_{k+1}): A multiplies the
state estimate only, and the reference enters un-propagated at time k+1. The tests check
it on a noise-free plant with exact state, which must follow the reference.

:class:`Tracker` is that controller for one simulation's reference. Lemma 4.2 is an
infinite-horizon law and the reference is known, so q_k of eq. (11) is computed on the
reference extended beyond the end of the run until the closed loop A Z has forgotten the
truncation q_{N+1} = 0 (rho(AZ)^extra < 1e-13), which removes a spurious end-of-run
transient.

Everything here is pure numpy/scipy, with no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from ..model.quadrotor import N_STATES

if TYPE_CHECKING:
    from .inputs import SimulationInputs


def lqr_steady_state(a: np.ndarray, b: np.ndarray, q: np.ndarray,
                     r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady state (S, L, Z) of the Riccati recursion (9)-(10).

    S solves S = A' S Z A + Q with Z = I - B L^-1 B' S and L = B' S B + R, i.e. the
    discrete algebraic Riccati equation S = A'SA - A'SB (B'SB + R)^-1 B'SA + Q
    (scipy.linalg.solve_discrete_are). Returns S (n, n) symmetric, L (l, l), Z (n, n).
    """
    a, b, q, r = (np.asarray(x, dtype=float) for x in (a, b, q, r))
    s = scipy.linalg.solve_discrete_are(a, b, q, r)
    s = 0.5 * (s + s.T)
    ell = b.T @ s @ b + r
    ell = 0.5 * (ell + ell.T)
    z = np.eye(a.shape[0]) - b @ np.linalg.solve(ell, b.T @ s)
    return s, ell, z


def feedforward(a: np.ndarray, s: np.ndarray, z: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Feed-forward terms q_0..q_{N+1} of the backward recursion (11) at steady state (S, Z).

    q_k = A' Z' (q_{k+1} + S d~_{k+1}),  d~_{k+1} = A d_k - d_{k+1},  q_{N+1} = 0,
    over the whole known reference ``d`` = (d_0, ..., d_{N+1}), shape (N+2, n).
    Returns q, shape (N+2, n). (Lemma 4.2 uses the steady-state S, Z in place of S_k, Z_k.)
    """
    d = np.asarray(d, dtype=float)
    n_ref = d.shape[0]
    dtil = d[:-1] @ a.T - d[1:]          # row k is d~_{k+1}, k = 0..N
    sd = dtil @ s.T                      # S d~_{k+1}
    m = (a.T @ z.T)                      # A' Z'
    out = np.zeros_like(d)
    acc = np.zeros(d.shape[1])
    for k in range(n_ref - 2, -1, -1):
        acc = m @ (acc + sd[k])
        out[k] = acc
    return out


def tracking_gains(a: np.ndarray, b: np.ndarray, s: np.ndarray,
                   ell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, G) with eq. (15) written as u(k) = -K xhat(k) + G (S d_{k+1} - q_{k+1}):
    K = L^-1 B' S A (l, n), G = L^-1 B' (l, n)."""
    g = np.linalg.solve(ell, b.T)
    return g @ s @ a, g


def tracking_input(xhat: np.ndarray, d_next: np.ndarray, q_next: np.ndarray, b: np.ndarray,
                   s: np.ndarray, ell: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Eq. (15): u(k) = -L^-1 B' (S (A xhat(k) - d_{k+1}) + q_{k+1}).

    ``xhat`` (runs, n) or (n,): the Kalman estimate x^(k) of eq. (17) (based on I_k);
    ``d_next`` (n,): d_{k+1}; ``q_next`` (n,): q_{k+1} of eq. (11); (S, L) from
    :func:`lqr_steady_state`. A is needed (it propagates the estimate) and comes last.
    Returns u (runs, l) or (l,), the input as a deviation from hover.
    """
    xhat = np.asarray(xhat, dtype=float)
    arg = (xhat @ a.T - d_next) @ s.T + q_next     # rows: S (A xhat - d_{k+1}) + q_{k+1}
    return -np.linalg.solve(ell, b.T @ np.atleast_2d(arg).T).T.reshape(
        xhat.shape[:-1] + (b.shape[1],))


def circle_reference(center, radius: float, period: float, sample_time: float, steps: int,
                     phase: float | None = None) -> np.ndarray:
    """Reference d_0..d_{steps+1} of Section V-C for the quadrotor, shape (steps+2, 12)
    (state order of :mod:`model`): :func:`circle_on_states` on the positions x, y, z with
    the velocities vx, vy, vz."""
    return circle_on_states(center, radius, period, sample_time, steps, N_STATES,
                            positions=(0, 1, 2), velocities=(6, 7, 8), phase=phase)


def circle_on_states(center, radius: float, period: float, sample_time: float, steps: int,
                     n_states: int, positions, velocities=None,
                     phase: float | None = None) -> np.ndarray:
    """Reference d_0..d_{steps+1} of Section V-C on chosen states, shape (steps+2, n_states).

    The horizontal circle of ``radius`` about ``center`` (paper: (0, 0, 30), radius 30),
    flown counter-clockwise once per ``period`` seconds on the 2 or 3 states of
    ``positions`` (their indices; a third one is held at center[2]): position
    c + radius (cos th_k, sin th_k[, 0]), th_k = phase + w k Ts, w = 2 pi / period.
    ``velocities`` (same length, an index or None each) are the states that get the
    circle's derivative radius w (-sin th_k, cos th_k[, 0]); every other state is 0.
    Starting point: the point of the circle closest to the start at the origin,
    phase = atan2(-c_2, -c_1). When the centre is straight above the origin (the paper's
    case) every point is equally close, and phase = 0 is taken: the circle starts at
    c + (radius, 0[, 0]). ``phase`` (radians) overrides the choice.
    """
    positions = tuple(int(i) for i in positions)
    k = len(positions)
    if k not in (2, 3):
        raise ValueError(f"the circle needs 2 or 3 position states, got {k}")
    velocities = (None,) * k if velocities is None else tuple(velocities)
    if len(velocities) != k:
        raise ValueError("velocities must match positions")
    center = np.asarray(center, dtype=float)
    if center.shape != (k,):
        raise ValueError(f"center must have {k} coordinates, got shape {center.shape}")
    if period <= 0 or sample_time <= 0:
        raise ValueError("period and sample_time must be positive")
    if phase is None:
        phase = float(np.arctan2(-center[1], -center[0])) if np.hypot(*center[:2]) > 0 else 0.0
    omega = 2.0 * np.pi / period
    th = phase + omega * sample_time * np.arange(steps + 2)
    d = np.zeros((steps + 2, int(n_states)))
    d[:, positions[0]] = center[0] + radius * np.cos(th)
    d[:, positions[1]] = center[1] + radius * np.sin(th)
    if k == 3:
        d[:, positions[2]] = center[2]
    if velocities[0] is not None:
        d[:, velocities[0]] = -radius * omega * np.sin(th)
    if velocities[1] is not None:
        d[:, velocities[1]] = radius * omega * np.cos(th)
    return d


@dataclass(frozen=True, eq=False)
class Tracker:
    """The controller of Lemma 4.2 for one reference: S, L, Z (eqs. 9-10), q (eq. 11) and
    eq. (15) split as u(k) = -K x^(k) + ff[k], K = L^-1 B' S A, ff[k] = L^-1 B' (S d_{k+1} - q_{k+1})."""

    S: np.ndarray
    L: np.ndarray
    Z: np.ndarray
    K: np.ndarray
    d: np.ndarray    # (steps+2, n)
    qff: np.ndarray  # (steps+2, n)
    ff: np.ndarray   # (steps, l)

    @classmethod
    def build(cls, inputs: SimulationInputs) -> "Tracker":
        a, b = inputs.A, inputs.B
        s, ell, z = lqr_steady_state(a, b, inputs.Q, inputs.R)
        steps = inputs.steps
        rho = float(np.max(np.abs(np.linalg.eigvals(a @ z))))
        extra = 0 if rho == 0 else int(min(20_000, math.ceil(math.log(1e-13) / math.log(min(rho, 1 - 1e-12)))))
        d_ext = circle_on_states(inputs.center, inputs.radius, inputs.period,
                                 inputs.sample_time, steps + extra, a.shape[0],
                                 inputs.position_index, inputs.velocity_index)
        q_ext = feedforward(a, s, z, d_ext)
        d, qff = d_ext[:steps + 2], q_ext[:steps + 2]
        k_gain, g = tracking_gains(a, b, s, ell)
        ff = (d[1:steps + 1] @ s.T - qff[1:steps + 1]) @ g.T
        return cls(s, ell, z, k_gain, d, qff, ff)
