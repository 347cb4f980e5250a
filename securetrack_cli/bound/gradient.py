"""Exact sensitivities of the bound J_est = tr(Pibar) of eq. (22) to the policy and to alpha.

At the fixed point of eq. (22), Y_j = sum_i p_ij h_j(Y_i, pi_i) with h_j(Y, pi) =
min_K (A - K C_j) Y (A - K C_j)' + pi (W + K R_j K') (eq. 21 in perspective form,
Y_j = pi_j Pibar_j). Each h_j is a minimum over the gains, so by Danskin's (envelope)
theorem its derivative is the partial derivative at the optimal gains K_ij. With the gains
fixed, eq. (22) is the linear coupled Stein system (on vech of the symmetric Y_j)

    y = T y + b,   T[j, i] = p_ij (Phi_ij (x) Phi_ij),   b_j = sum_i p_ij pi_i vec(Q_ij),

Phi_ij = A - K_ij C_j, Q_ij = W + K_ij R_j K_ij', i.e. M y = b with M = I - T, and
J = c'y with c = vech(I) for every mode. One transposed solve M' lambda = c gives, for any
direction theta of the transition matrix P (modes) and so of pi,

    dJ/dtheta = lambda' (db/dtheta - dM/dtheta y)
              = lambda' vec(sum_i dp_ij h_j(Y_i, pi_i) + p_ij dpi_i Q_ij)

(the adjoint of the coupled Lyapunov operator, Costa, Fragoso and Marques, ch. 3, the
paper's ref. [11]). dpi' = pi' dP Z with Z = (I - P + 1 pi')^-1, the fundamental matrix.

Transient modes (pi_i = 0, e.g. the camera's at p = 0): Y_i = 0 and h_i is homogeneous of
degree 1, so a direction that gives them probability (dpi_i > 0, one-sided) moves them by
dY_i with dY_i / dpi_i their *conditional* covariance, the fixed point of

    dY_j = sum_{i recurrent} dp_ij h_j(Y_i, pi_i) + sum_{i transient} p_ij h_j(dY_i, dpi_i)

over the transient modes j (eq. 22 again, with dpi for pi, solved the same way); their
effect on the recurrent modes enters the adjoint formula as one more source.

Computed per decoupled block (:mod:`securetrack_cli.bound.decouple`) on the unfolded chain
of :func:`securetrack_cli.model.chain.chain_modes` (the paper's eq. 5 for its structure),
so it serves both kernels' systems alike. The fixed point itself is re-solved here by
policy iteration (Newton) from certified value iteration, in numpy.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..model.chain import (chain_modes, general_transition_matrix, mode_measurement,
                           stationary_from_matrix, unique_stationary)
from ..model.system import System
from .decouple import decouple
from .limits import DIVERGENCE_RATIO, MAX_NEWTON, PI_TRANSIENT

#: Derivatives of the stationary probability of a transient mode below this are 0.
_DPI_ZERO = 1e-14


class Gradient(NamedTuple):
    """J_est(p, q) and its derivatives for two selectable sensors; one-sided (into the
    box) where p, q or alpha is on 0 or 1. J = +inf, derivatives NaN where J diverges."""

    J: float
    dp: float
    dq: float
    dalpha: float


class PolicyGradient(NamedTuple):
    """J_est(P) and its derivatives for N selectable sensors: ``dP`` (N, N) is the
    gradient in the tangent space of each row's simplex (row sums 0), so
    dJ = sum(dP * E) for a feasible change E of P (rows summing to 0); entry (k, j) is
    measured along e_kj - e_kr, r the largest entry of row k (one-sided where that
    direction makes a transient mode recurrent)."""

    J: float
    dP: np.ndarray
    dalpha: float


# --------------------------------------------------------------------- the fixed point


def _gain(y_i, wt_i, meas_j, a, w):
    """(Phi, Q) = (A - K C_j, W + K R_j K') with K optimal at Pibar_i = Y_i / wt_i (eq. 21)."""
    c, r = meas_j
    if c.shape[0] == 0:
        return a, w
    x = y_i / wt_i
    k = a @ x @ c.T @ np.linalg.inv(c @ x @ c.T + r)
    return a - k @ c, w + k @ r @ k.T


def _gains(y, wts, meas, a, w, pairs):
    """Per pair (i, j) of modes: :func:`_gain` of source i into destination j."""
    return {(i, j): _gain(y[i], wts[i], meas[j], a, w) for i, j in pairs}


def _h(gain, y_i, wt_i):
    phi, qn = gain
    return phi @ y_i @ phi.T + wt_i * qn


@lru_cache(maxsize=None)
def _triu(n: int):
    return np.triu_indices(n)


def _vech(x):
    """The upper triangles, row by row, of symmetric matrices (..., n, n) -> (..., s)."""
    iu0, iu1 = _triu(x.shape[-1])
    return x[..., iu0, iu1]


def _unvech(v, n):
    """Inverse of :func:`_vech`: (..., s) -> symmetric (..., n, n)."""
    iu0, iu1 = _triu(n)
    out = np.zeros(v.shape[:-1] + (n, n))
    out[..., iu0, iu1] = v
    out[..., iu1, iu0] = v
    return out


def _stein(P, wts, gains, src, n):
    """M = I - T and the right side b of the linear eq. (22) at fixed gains, on vech of
    the symmetric unknowns (over the modes of P, (k, k)); src (k, n, n) is an extra
    constant source."""
    k = P.shape[0]
    iu0, iu1 = _triu(n)
    s = iu0.size
    off = iu0 != iu1
    M = np.eye(k * s)
    b = _vech(src).copy()
    for (i, j), (phi, qn) in gains.items():
        # vech(Phi Y Phi') = op vech(Y): op[(a, c), (e, f)] = Phi_ae Phi_cf + Phi_af Phi_ce
        g = phi[iu0][:, None, :, None] * phi[iu1][:, None, None, :]  # (s, 1, n, n)
        g = g[:, 0]
        op = g[:, iu0, iu1] + np.where(off, g[:, iu1, iu0], 0.0)
        M[j * s:(j + 1) * s, i * s:(i + 1) * s] -= P[i, j] * op
        b[j] += P[i, j] * wts[i] * _vech(qn)
    return M, b.ravel()


def _pos_def(y, wts, lam_w):
    for yi, wi in zip(y, wts):
        if wi > 0 and np.linalg.eigvalsh(0.5 * (yi + yi.T))[0] <= 0.5 * wi * lam_w:
            return False
    return True


def _fixed_point(P, wts, meas, a, w, src, tol, max_iter):
    """Y_j = src_j + sum_i P_ij h_j(Y_i, wts_i) (eq. 22 over k modes, P (k, k), all
    wts > 0): (Y (k, n, n), gains) by policy iteration from certified value iteration;
    None if it diverges."""
    k, n = P.shape[0], a.shape[0]
    pairs = [(i, j) for i in range(k) for j in range(k) if P[i, j] != 0.0]
    lam_w = float(np.linalg.eigvalsh(w)[0])
    limit = DIVERGENCE_RATIO * max(float(np.trace(w)), 1e-300) * max(1.0, float(np.sum(wts)))
    y = np.zeros((k, n, n))
    next_try, step, j_prev = 1, 0, 0.0
    while step < max_iter:
        new = src.copy()
        gains = _gains(y, wts, meas, a, w, pairs)
        for (i, j), g in gains.items():
            new[j] += P[i, j] * _h(g, y[i], wts[i])
        y = 0.5 * (new + np.swapaxes(new, 1, 2))
        step += 1
        jv = float(np.trace(y.sum(axis=0)))
        if not np.isfinite(jv) or jv > limit:
            return None
        if abs(jv - j_prev) <= tol * jv:  # value iteration converged by itself
            return y, _gains(y, wts, meas, a, w, pairs)
        j_prev = jv
        if step == next_try:
            next_try = max(next_try + 1, int(next_try * 1.5))
            z = _newton(y, P, wts, meas, a, w, src, pairs, tol, lam_w)
            if z is not None:
                return z
    return None


def _newton(y, P, wts, meas, a, w, src, pairs, tol, lam_w):
    """Policy iteration from y if its first evaluation is certified: (Y, gains) or None."""
    k, n = P.shape[0], a.shape[0]
    j_old = np.inf
    for _ in range(MAX_NEWTON):
        gains = _gains(y, wts, meas, a, w, pairs)
        M, b = _stein(P, wts, gains, src, n)
        try:
            sol = _unvech(np.linalg.solve(M, b).reshape(k, -1), n)
        except np.linalg.LinAlgError:
            return None
        sol = 0.5 * (sol + np.swapaxes(sol, 1, 2))
        if not np.all(np.isfinite(sol)) or not _pos_def(sol, wts, lam_w):
            return None
        j_new = float(np.trace(sol.sum(axis=0)))
        y = sol
        if abs(j_old - j_new) <= tol * abs(j_new):
            return y, _gains(y, wts, meas, a, w, pairs)
        j_old = j_new
    return None


# --------------------------------------------------------------------- one block


class _Point:
    """The converged fixed point of one block at one policy, ready for derivatives."""

    def __init__(self, system: System, policy, alpha, wait, tol, max_iter):
        self.modes = chain_modes(system, wait)
        self.policy, self.alpha, self.wait, self.system = policy, alpha, wait, system
        self.P = general_transition_matrix(system, policy, alpha, wait, self.modes)
        pi = stationary_from_matrix(self.P)
        self.pi = np.where(pi < PI_TRANSIENT, 0.0, pi)
        # a recurrent mode's flow into a mode below PI_TRANSIENT is rounding (a policy
        # entry of 1e-17 from the searches' arithmetic): dropped, as the kernels drop
        # that mode, so the recurrent modes stay closed under the chain
        self.P[np.ix_(self.pi > 0, self.pi == 0)] = 0.0
        m = len(self.modes)
        self.Zf = np.linalg.inv(np.eye(m) - self.P + np.outer(np.ones(m), self.pi))
        self.meas = [mode_measurement(system, md, wait) for md in self.modes]
        self.rec = np.flatnonzero(self.pi > 0)
        self.tra = np.flatnonzero(self.pi == 0)
        self.a, self.w, self.tol, self.max_iter = system.a, system.w, tol, max_iter
        rec = self.rec
        sol = _fixed_point(self.P[np.ix_(rec, rec)], self.pi[rec], [self.meas[j] for j in rec],
                           self.a, self.w, np.zeros((rec.size,) + self.a.shape), tol, max_iter)
        self.ok = sol is not None
        if not self.ok:
            return
        n = self.a.shape[0]
        yr, gains = sol
        self.y = np.zeros((m, n, n))
        self.y[rec] = yr
        self.J = float(np.trace(yr.sum(axis=0)))
        # gains of every pair out of a recurrent mode, in full mode numbering
        # every transition a policy or alpha could open: affine in both, so nonzero at a
        # policy of positive entries and an interior alpha wherever it can be nonzero
        n_sel = policy.shape[0]
        reach = general_transition_matrix(system, np.full((n_sel, n_sel), 1.0 / n_sel), 0.5,
                                          wait, self.modes) != 0
        full = _gains(self.y, np.where(self.pi > 0, self.pi, 1.0), self.meas, self.a, self.w,
                      [(int(i), j) for i in rec for j in range(m) if reach[i, j]])
        self.gains = full
        M, _ = _stein(self.P[np.ix_(rec, rec)], self.pi[rec],
                      {(int(np.searchsorted(rec, i)), int(np.searchsorted(rec, j))): g
                                      for (i, j), g in full.items() if self.P[i, j] != 0.0},
                      np.zeros((rec.size, n, n)), n)
        self.lam = np.linalg.solve(M.T, np.tile(_vech(np.eye(n)), rec.size))

    def derivative(self, dpolicy: np.ndarray, dalpha: float,
                   dcorrelation: float = 0.0) -> float:
        """One-sided derivative of this block's J along (dpolicy (N, N), dalpha,
        dcorrelation); the last only for a bursty attack."""
        sys_, m, n = self.system, len(self.modes), self.a.shape[0]
        if not hasattr(self, "_p_fixed"):  # the policy-free part; the alpha slope
            zero = np.zeros_like(self.policy)
            self._p_fixed = general_transition_matrix(sys_, zero, self.alpha, self.wait,
                                                      self.modes)
            # eq. (5) and the jam chain are affine in alpha
            self._p_alpha = (
                general_transition_matrix(sys_, self.policy, 1.0, self.wait, self.modes)
                - general_transition_matrix(sys_, self.policy, 0.0, self.wait, self.modes))
        dP = dalpha * self._p_alpha
        if dcorrelation:
            dP = dP + dcorrelation * self._correlation_slope()
        if np.any(dpolicy):
            dP = dP + general_transition_matrix(sys_, dpolicy, self.alpha, self.wait,
                                                self.modes) - self._p_fixed
        dpi = self.pi @ dP @ self.Zf
        rhs = np.zeros((m, n, n))
        for (i, j), g in self.gains.items():
            rhs[j] += dP[i, j] * _h(g, self.y[i], self.pi[i]) + self.P[i, j] * dpi[i] * g[1]
        total = 0.0
        if self.tra.size:
            tra = self.tra
            dpt = np.where(np.abs(dpi[tra]) < _DPI_ZERO, 0.0, dpi[tra])
            if np.any(dpt < 0):
                raise ValueError("derivative: the direction leaves the probability simplex")
            active = (dpt > 0) | np.any(rhs[tra] != 0, axis=(1, 2))
            while True:  # and every transient mode they feed
                more = active | np.any(self.P[np.ix_(tra[active], tra)] != 0, axis=0)
                if np.array_equal(more, active):
                    break
                active = more
            if np.any(active):
                t_act, wt = tra[active], dpt[active]
                if np.any(wt == 0):
                    return float("nan")
                sol = _fixed_point(self.P[np.ix_(t_act, t_act)], wt,
                                   [self.meas[j] for j in t_act], self.a, self.w,
                                   rhs[t_act], self.tol, self.max_iter)
                if sol is None:
                    return float("inf")
                zt = sol[0]
                total += float(np.trace(zt.sum(axis=0)))
                for ii, i in enumerate(t_act):  # the transient modes' flow into the rest
                    for j in self.rec:
                        if self.P[i, j] != 0.0:
                            g = _gain(zt[ii], wt[ii], self.meas[j], self.a, self.w)
                            rhs[j] += self.P[i, j] * _h(g, zt[ii], wt[ii])
        total += float(self.lam @ _vech(rhs[self.rec]).reshape(-1))
        return total

    def _correlation_slope(self) -> np.ndarray:
        """dP/dc of the bursty jam chain (affine in its correlation c at fixed alpha)."""
        from dataclasses import replace

        attack = self.system.attack
        if attack.model != "bursty":
            raise ValueError("derivative: the correlation moves a bursty attack only")
        sys_ = self.system
        at = [general_transition_matrix(System(sys_.a, sys_.w, sys_.sensors,
                                               replace(attack, correlation=c)),
                                        self.policy, self.alpha, self.wait, self.modes)
              for c in (0.0, 0.5)]
        return 2.0 * (at[1] - at[0])


# --------------------------------------------------------------------- entry points


def _directions(policy: np.ndarray) -> list[tuple[int, int, int]]:
    """(k, j, r) for every row k and j != r: the direction e_kj - e_kr, r the row's
    largest entry (always a feasible direction into the simplex)."""
    out = []
    for k in range(policy.shape[0]):
        r = int(np.argmax(policy[k]))
        out += [(k, j, r) for j in range(policy.shape[0]) if j != r]
    return out


def _rounded(policy: np.ndarray) -> np.ndarray:
    """``policy`` with its entries below PI_TRANSIENT (rounding, e.g. p = 1e-17 from a
    search's arithmetic) put to 0, their mass on the row's largest entry: the modes they
    would feed are transient to the kernels, and so they are here, in every direction."""
    small = (policy > 0) & (policy < PI_TRANSIENT)
    if not small.any():
        return policy
    out = np.where(small, 0.0, policy)
    rows = np.arange(out.shape[0])
    out[rows, np.argmax(out, axis=1)] += 1.0 - out.sum(axis=1)
    return out


def _blocks(system, policy, alpha, wait, tol, max_iter):
    pts = []
    for blk in decouple(system):
        pt = _Point(blk.system, policy, alpha, wait, tol, max_iter)
        if not pt.ok:
            return None
        pts.append((blk.multiplicity, pt))
    return pts


def _along(pts, dpolicy, dalpha, side=1.0, dcorrelation=0.0) -> float:
    return side * sum(mult * pt.derivative(side * dpolicy, side * dalpha,
                                           side * dcorrelation) for mult, pt in pts)


def gradient_policy(system: System, policy: np.ndarray, *, alpha: float, wait: int,
                    tol: float = 1e-12, max_iter: int = 100_000) -> PolicyGradient:
    """J_est and dJ/dP, dJ/dalpha at switching matrix ``policy`` (N, N) (see
    :class:`PolicyGradient`); NaN derivatives where J is +inf or NaN."""
    policy = np.asarray(policy, dtype=float)
    n_sel = policy.shape[0]
    nan = PolicyGradient(float("nan"), np.full((n_sel, n_sel), np.nan), float("nan"))
    if not unique_stationary(policy):
        return nan
    pts = _blocks(system, _rounded(policy), float(alpha), int(wait), tol, max_iter)
    if pts is None:
        return nan._replace(J=float("inf"))
    J = sum(mult * pt.J for mult, pt in pts)
    d = np.zeros((n_sel, n_sel))
    for k, j, r in _directions(policy):
        e = np.zeros((n_sel, n_sel))
        e[k, j], e[k, r] = 1.0, -1.0
        d[k, j] = _along(pts, e, 0.0)
    d -= d.mean(axis=1, keepdims=True)
    side = -1.0 if alpha >= 1.0 else 1.0
    return PolicyGradient(J, d, _along(pts, np.zeros_like(policy), 1.0, side))


def gradient_points(system: System, p: float, q: float, *, alpha: float, wait: int,
                    tol: float = 1e-12, max_iter: int = 100_000,
                    compiled: bool = True) -> Gradient:
    """J_est(p, q) and dJ/dp, dJ/dq, dJ/dalpha of a two-sensor system (one-sided into the
    box on its edges); J = +inf and NaN derivatives where J diverges, all NaN at
    p = q = 0. A system of the paper's structure takes the compiled adjoint
    (:func:`gradient_arrays`) unless ``compiled`` is False."""
    if compiled:
        j, g = gradient_arrays(system, np.array([p], float), np.array([q], float),
                               alpha=alpha, wait=wait, tol=tol, max_iter=max_iter)
        return Gradient(float(j[0]), *(float(v) for v in g[0]))
    return _numpy_gradient_points(system, p, q, alpha=alpha, wait=wait, tol=tol,
                                  max_iter=max_iter)


def gradient_arrays(system: System, p: np.ndarray, q: np.ndarray, *, alpha: float,
                    wait: int, tol: float = 1e-12, max_iter: int = 100_000,
                    work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J_est (K,) and (K, 3) dJ/dp, dJ/dq, dJ/dalpha at points (p, q) (K,) of a two-sensor
    system, as :func:`gradient_points` gives them: the compiled adjoint of the system's
    kernel (:func:`securetrack_cli.bound.solve.gradient_paper_points`,
    :func:`~securetrack_cli.bound.solve.gradient_general_points`), the adjoint in numpy
    here for every point the compiled one leaves out.
    ``work``: a dict one caller keeps across calls at one (D, alpha): the compiled
    kernel's buffers, whose solutions warm-start the next call."""
    from .solve import capabilities, gradient_general_points, gradient_paper_points

    p = np.atleast_1d(np.asarray(p, dtype=float))
    q = np.atleast_1d(np.asarray(q, dtype=float))
    if system.n_selectable != 2:
        raise ValueError("gradient_points: (p, q) needs two selectable sensors")
    can = capabilities(system)
    if can.compiled_derivatives:
        if can.kernel == "paper":
            j, g = gradient_paper_points(system, int(wait), float(alpha), p, q, tol,
                                         max_iter, work)
        else:
            j, g = gradient_general_points(system, int(wait), float(alpha), p, q, tol,
                                           max_iter, work)
        todo = np.flatnonzero(np.isfinite(j) & ~np.all(np.isfinite(g), axis=1))
    else:
        j, g = np.full(p.size, np.nan), np.full((p.size, 3), np.nan)
        todo = range(p.size)
    for k in todo:
        r = _numpy_gradient_points(system, p[k], q[k], alpha=alpha, wait=wait, tol=tol,
                                   max_iter=max_iter)
        j[k], g[k] = r.J, (r.dp, r.dq, r.dalpha)
    return j, g


def _numpy_gradient_points(system: System, p: float, q: float, *, alpha: float, wait: int,
                           tol: float = 1e-12, max_iter: int = 100_000) -> Gradient:
    """:func:`gradient_points` by the adjoint in numpy on the unfolded chain."""
    from ..model.chain import policy_matrix

    if system.n_selectable != 2:
        raise ValueError("gradient_points: (p, q) needs two selectable sensors")
    p, q, alpha = float(p), float(q), float(alpha)
    nan = float("nan")
    if p + q <= 0:
        return Gradient(nan, nan, nan, nan)
    policy = _rounded(policy_matrix(p, q))
    pts = _blocks(system, policy, alpha, int(wait), tol, max_iter)
    if pts is None:
        return Gradient(float("inf"), nan, nan, nan)
    J = sum(mult * pt.J for mult, pt in pts)
    zero = np.zeros((2, 2))
    e_p = np.array([[-1.0, 1.0], [0.0, 0.0]])
    e_q = np.array([[0.0, 0.0], [1.0, -1.0]])
    return Gradient(J, _along(pts, e_p, 0.0, -1.0 if p >= 1.0 else 1.0),
                    _along(pts, e_q, 0.0, -1.0 if q >= 1.0 else 1.0),
                    _along(pts, zero, 1.0, -1.0 if alpha >= 1.0 else 1.0))


class JammerGradient(NamedTuple):
    """J_est at one policy and its derivatives in the jammer's choices: the stationary
    jam rate alpha and (bursty attacks) the burst correlation c; one-sided into [0, 1]
    at alpha = 1 (from below) and into [0, 1) at c (from above). J = +inf, derivatives
    NaN where J diverges."""

    J: float
    dalpha: float
    dcorrelation: float


def gradient_jammer(system: System, policy: np.ndarray, *, alpha: float, wait: int,
                    tol: float = 1e-12, max_iter: int = 100_000) -> JammerGradient:
    """J_est and dJ/dalpha, dJ/dc at switching matrix ``policy`` (N, N) of a system whose
    attack is bursty (dJ/dc by the same adjoint solve as dJ/dalpha: the jam chain of
    :meth:`~securetrack_cli.model.system.Attack.jam_matrix` is affine in c); dJ/dc is 0
    for a Bernoulli attack, whose law has no correlation."""
    policy = np.asarray(policy, dtype=float)
    nan = float("nan")
    if not unique_stationary(policy):
        return JammerGradient(nan, nan, nan)
    pts = _blocks(system, policy, float(alpha), int(wait), tol, max_iter)
    if pts is None:
        return JammerGradient(float("inf"), nan, nan)
    J = sum(mult * pt.J for mult, pt in pts)
    zero = np.zeros_like(policy)
    d_alpha = _along(pts, zero, 1.0, -1.0 if alpha >= 1.0 else 1.0)
    d_corr = _along(pts, zero, 0.0, 1.0, 1.0) if system.attack.model == "bursty" else 0.0
    return JammerGradient(J, d_alpha, d_corr)
