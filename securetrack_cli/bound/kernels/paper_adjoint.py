"""Compiled exact derivatives of one block's J_est(p, q, alpha) for the paper's structure.

At the converged fixed point of the folded eq. (22) (unknowns Y_1, Y_2, Y_m of
:mod:`securetrack_cli.bound.paper`) each measurement update is a minimum over its gain, so
by the envelope (Danskin's) theorem the derivative in theta in {p, q, alpha} is the
partial derivative at the optimal gains. With the gains fixed the folded eq. (22) is the
linear coupled Stein system y = T y + b on vech(Y_1, Y_2, Y_m), M = I - T, and
J = c'y + J_wait(theta) with c = dJ/dy (identity, plus the D wait modes' A^l M A^l'
through ``gram``). One transposed solve M' lambda = c then gives

    dJ/dtheta = dJ_wait/dtheta + lambda' vech(dR/dtheta),   R = T y + b at the gains,

with dR/dtheta written out term by term from the weights of eq. (5) and the stationary
probabilities pi_1 = (1 - alpha) g, pi_2 = alpha g, pi_c = p / (q + (D + 1) p),
g = q / (q + (D + 1) p) (eq. 6).

A mode with pi_j = 0 (transient: the camera at p = 0, the GPS at q = 0, the jammed GPS at
alpha = 0) is Y_j = 0 and its row of M the identity: the derivatives are exact along
every direction that keeps it at probability zero; along one that makes it recurrent the
caller takes the limit from inside (:func:`securetrack_cli.bound.paper.gradient_block`).

Every buffer comes from numpy in the caller: compiled with :data:`~.flags.FAST`, without
reference counting.
"""
from __future__ import annotations

from numba import njit

import math

import numpy as np

from .common import lu_solve
from .flags import FAST, inner
from .paper_maps import (add_noise, closed_loop, gain, products, sandwich,
                         stationary, vech_op, wait_prior)

#: Slots of the (MM_SLOTS, n, n) work array: per source i the GPS update h_1 (0-2) and its
#: noise W + K V1 K' (3-5), the camera update h_c (6-8) and noise (9-11), A Y_i A'
#: (12-14); the camera gain from the wait modes' prior: closed loop (15), noise (16),
#: closed loop times A^D (17); scratch (18-20); the three dR/dtheta (21-23).
MM_SLOTS = 24
_INNER = inner(FAST)


@njit(**_INNER)
def _update(phi, y, pi, noise, tmp, out):
    """out = phi y phi' + pi * noise."""
    sandwich(phi, y, phi, tmp, out, 1.0)
    n = y.shape[0]
    for u in range(n):
        for v in range(n):
            out[u, v] += pi * noise[u, v]


@njit(**_INNER)
def _noise(out, w, kt, r, rk):
    """out = W + K R K' (K = kt')."""
    n = out.shape[0]
    for u in range(n):
        for v in range(n):
            out[u, v] = 0.0
    add_noise(out, 1.0, w, kt, r, rk)


@njit(**_INNER)
def adjoint(z, pis, p, q, alpha, wait, mats, s_total, bufs, ws, iu0, iu1, mm, mt, mtt, lam,
            grad):
    """grad (3,) = dJ/dp, dJ/dq, dJ/dalpha of one block at its converged solution z
    (3, n, n) of the folded eq. (22) (see the module docstring); s_total as for
    :func:`~securetrack_cli.bound.kernels.paper.solve_points`. mm (MM_SLOTS, n, n),
    mt, mtt (3s, 3s), lam (3s, 1) are work arrays; the kernel's bufs and ws are reused.
    False if the adjoint system is singular."""
    a, w, c, v1, v2, ad, sd, gram = (mats[0], mats[1], mats[2], mats[3], mats[4], mats[5],
                                     mats[6], mats[7])
    cy, cya, cyc, sm, kt = bufs[0], bufs[1], bufs[2], bufs[3], bufs[4]
    rk = bufs[11]
    phi, pre, tmp, mtmp = ws[2], ws[4], ws[5], ws[6]
    n = a.shape[0]
    s = iu0.shape[0]
    big = 3 * s
    for i in range(big):
        for j in range(big):
            mt[i, j] = 0.0
    wsum = (1 - p, 1 - p, q)
    wcam = (p, p, 1 - q)
    for i in range(3):
        if pis[i] == 0.0:
            continue  # a transient source: Y_i = 0, no column
        products(z[i], a, c, cy, cya, cyc)
        if not gain(pis[i], v1, cya, cyc, sm, kt):
            return False
        closed_loop(a, c, kt, phi)
        _noise(mm[3 + i], w, kt, v1, rk)
        _update(phi, z[i], pis[i], mm[3 + i], tmp, mm[i])
        wt = (1 - alpha) * wsum[i]
        if wt != 0.0:
            vech_op(phi, mt, 0, i * s, wt)
        sandwich(a, z[i], a, tmp, mm[12 + i], 1.0)
        wt = alpha * wsum[i]
        if wt != 0.0:
            vech_op(a, mt, s, i * s, wt)
        if wait == 0:
            if not gain(pis[i], v2, cya, cyc, sm, kt):
                return False
            closed_loop(a, c, kt, phi)
            _noise(mm[9 + i], w, kt, v2, rk)
            _update(phi, z[i], pis[i], mm[9 + i], tmp, mm[6 + i])
            if wcam[i] != 0.0:
                vech_op(phi, mt, 2 * s, i * s, wcam[i])
    if wait > 0 and pis[2] > 0.0:  # one camera gain, at the prior after the wait modes
        wait_prior(z, p, q, pis[2], ad, sd, mtmp, tmp, pre)
        products(pre, a, c, cy, cya, cyc)
        if not gain(pis[2], v2, cya, cyc, sm, kt):
            return False
        closed_loop(a, c, kt, mm[15])
        _noise(mm[16], w, kt, v2, rk)
        for u in range(n):
            for v in range(n):
                acc = 0.0
                for t in range(n):
                    acc += mm[15, u, t] * ad[t, v]
                mm[17, u, v] = acc
        for i in range(3):
            if pis[i] > 0.0 and wcam[i] != 0.0:
                vech_op(mm[17], mt, 2 * s, i * s, wcam[i])
    for blk in range(3):  # a transient mode's row: Y_j = 0
        if pis[blk] == 0.0:
            for e in range(s):
                for f in range(big):
                    mt[blk * s + e, f] = 0.0
    for e in range(big):
        mt[e, e] += 1.0
    for i in range(big):
        for j in range(big):
            mtt[i, j] = mt[j, i]
    # c = dJ/dy on vech (an off-diagonal entry of Y counted twice)
    for blk in range(3):
        wm = wcam[blk] if wait > 0 else 0.0
        for e in range(s):
            u, v = iu0[e], iu1[e]
            val = (1.0 if u == v else 0.0) + wm * gram[u, v]
            lam[blk * s + e, 0] = val if u == v else 2.0 * val
    if not lu_solve(mtt, lam):
        return False
    den = q + (wait + 1) * p
    g = q / den
    dg = (-q * (wait + 1) / (den * den), (wait + 1) * p / (den * den), 0.0)
    dpic = (q / (den * den), -p / (den * den), 0.0)
    dwsum = ((-1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    dwcam = ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
    d1, d2, dm = mm[21], mm[22], mm[23]
    for th in range(3):
        is_a = 1.0 if th == 2 else 0.0
        dpis = ((1 - alpha) * dg[th] - is_a * g, alpha * dg[th] + is_a * g, dpic[th])
        for u in range(n):
            for v in range(n):
                d1[u, v] = 0.0
                d2[u, v] = dpis[1] * w[u, v]
                dm[u, v] = 0.0
                mtmp[u, v] = 0.0
        for i in range(3):
            if pis[i] == 0.0:
                continue
            dw1 = (1 - alpha) * dwsum[i][th] - is_a * wsum[i]
            w1 = (1 - alpha) * wsum[i]
            dw2 = alpha * dwsum[i][th] + is_a * wsum[i]
            for u in range(n):
                for v in range(n):
                    d1[u, v] += dw1 * mm[i, u, v] + w1 * dpis[i] * mm[3 + i, u, v]
                    d2[u, v] += dw2 * mm[12 + i, u, v]
                    if wait == 0:
                        dm[u, v] += dwcam[i][th] * mm[6 + i, u, v] \
                            + wcam[i] * dpis[i] * mm[9 + i, u, v]
                    else:
                        mtmp[u, v] += dwcam[i][th] * z[i, u, v]  # dM
        total = 0.0
        if wait > 0:
            for u in range(n):  # the wait modes' explicit share: tr(gram dM) + dpi_c s_total
                for v in range(n):
                    total += gram[u, v] * mtmp[u, v]
            total += dpic[th] * s_total
            if pis[2] > 0.0:
                sandwich(ad, mtmp, ad, tmp, mm[18], 1.0)
                for u in range(n):
                    for v in range(n):
                        mm[18, u, v] += dpic[th] * sd[u, v]
                sandwich(mm[15], mm[18], mm[15], tmp, dm, 1.0)
                for u in range(n):
                    for v in range(n):
                        dm[u, v] += dpic[th] * mm[16, u, v]
        for e in range(s):
            u, v = iu0[e], iu1[e]
            total += lam[e, 0] * d1[u, v] + lam[s + e, 0] * d2[u, v] \
                + lam[2 * s + e, 0] * dm[u, v]
        grad[th] = total
    return True


@njit(**FAST)
def adjoint_points(zs, stored, p_arr, q_arr, alpha, wait, mats, s_total, pi_transient, bufs,
                   ws, iu0, iu1, mm, mt, mtt, lam, pis, grads):
    """grads (N, 3) = dJ/dp, dJ/dq, dJ/dalpha at each point whose converged solution
    zs[i] (3, n, n) :func:`~securetrack_cli.bound.kernels.paper.solve_points` stored
    (stored[i]); NaN elsewhere and where the adjoint system is singular. The stationary
    probabilities are solve_points' (:func:`~.paper_maps.stationary`); bufs,
    ws: its work arrays, reused; mm, mt, mtt, lam, pis (3,): work arrays of
    :func:`adjoint`."""
    for idx in range(p_arr.shape[0]):
        for th in range(3):
            grads[idx, th] = np.nan
        if not stored[idx]:
            continue
        p, q = p_arr[idx], q_arr[idx]
        stationary(p, q, alpha, wait, pi_transient, pis)
        if not adjoint(zs[idx], pis, p, q, alpha, wait, mats, s_total, bufs, ws, iu0, iu1,
                       mm, mt, mtt, lam, grads[idx]):
            for th in range(3):
                grads[idx, th] = np.nan
        elif not (math.isfinite(grads[idx, 0]) and math.isfinite(grads[idx, 1])):
            for th in range(3):
                grads[idx, th] = np.nan
