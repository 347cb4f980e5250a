"""Compiled exact derivatives of one block's J_est for a general system, along any
directions of the policy and alpha (for two sensors d/dp, d/dq, d/dalpha).

The general counterpart of :mod:`.paper_adjoint`, on the folded eq. (22) of
:mod:`securetrack_cli.bound.kernels.general`: unknowns Y_u, each target a sum of terms
h_j(X_t, pi_t) with X_t = A^d (sum_k coef_tk Y_src_tk) A^d' + pi_t S_d. At the converged
fixed point each h_j is a minimum over its gain, so by the envelope (Danskin's) theorem
the derivative along a direction theta (of the policy and alpha) is the partial
derivative at the optimal gains. With the gains fixed eq. (22) is the linear coupled
Stein system y = T y + b on vech(Y_u), M = I - T, and

    J = sum_u tr(Y_u) + sum_k [sum_u ent_ku <G_k, Y_u> + (sum_u ent_ku pi_u) s_k]

(the folded wait chains' share, G_k their gram, s_k their noise trace), so one transposed
solve M' lambda = dJ/dy gives

    dJ/dtheta = dJ/dtheta|_y + lambda' vech(dR/dtheta),
    dR_j/dtheta = sum_{t -> j} Phi_t (sum_k dcoef_tk Y_src_tk) Phi_t' + dpi_t N_t,

Phi_t the closed loop times A^d, N_t = W + K R K' + Phi S_d Phi' its noise (the
evaluation's own linearisation), dpi_t = sum_k dcoef_tk pi_k + coef_tk dpi_k; dcoef,
dpi and dent are the caller's (:func:`securetrack_cli.bound.general.gradient_block`).

A transient unknown (pi_u = 0) is Y_u = 0 and its row of M the identity: the derivative
is exact along every direction that keeps it at probability zero; along one that makes it
recurrent (|dpi_u| > dpi_zero), or one that opens a term whose input is 0, it is NaN here
and the caller takes the limit from inside.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .common import lu_solve_sparse, zero2, zero3
from .flags import LEAN, PLAIN, inner
from .general import direct, gain_buffers, linearise, term_input, term_weight, vech_op


@njit(**PLAIN)
def adjoint_points(zs, stored, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, ads, sds, grams,
                   stot, coef_all, pis_all, ent_all, dcoef_all, dpis_all, dent_all, iu0, iu1,
                   dpi_zero, grads):
    """grads (K, D) = the derivatives of one block's J along D directions (for two
    sensors p, q, alpha) at each point whose converged solution zs[i] (u, n, n)
    :func:`~securetrack_cli.bound.kernels.general.solve_points` stored (stored[i]); NaN
    elsewhere, where the adjoint system is singular and along a direction that makes a
    transient unknown recurrent (module docstring). The arrays are solve_points' (per
    point: coef_all[i], pis_all[i], ent_all[i]) and their derivatives along the
    directions dcoef_all[i] (D, T, S), dpis_all[i] (D, u), dent_all[i] (D, nk, u)."""
    nu, n = meas.shape[0], a.shape[0]
    s = iu0.shape[0]
    n_terms = tgt.shape[0]
    bmax = cs.shape[1]
    sml, ktl = gain_buffers(bs, n)
    gb = np.zeros((3, max(bmax, n), n))
    phis = np.zeros((n_terms, n, n))
    noises = np.zeros((n_terms, n, n))
    ops = np.zeros((n_terms, s, s))
    mb = np.zeros((4, n, n))
    big = nu * s
    mt = np.zeros((big, big))
    mtt = np.zeros((big, big))
    lam = np.zeros((big, 1))
    work = np.zeros((3, big), dtype=np.int64)
    n_dir = grads.shape[1]
    dr = np.zeros((n_dir, nu, n, n))
    bad = np.zeros(n_dir, dtype=np.bool_)
    _adjoint_all(zs, stored, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, ads, sds, grams,
                 stot, coef_all, pis_all, ent_all, dcoef_all, dpis_all, dent_all, iu0, iu1,
                 dpi_zero, grads, sml, ktl, gb, phis, noises, ops, mb, mt, mtt, lam, dr, bad,
                 work)


@njit(**inner(LEAN))
def _adjoint_all(zs, stored, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, ads, sds, grams,
                 stot, coef_all, pis_all, ent_all, dcoef_all, dpis_all, dent_all, iu0, iu1,
                 dpi_zero, grads, sml, ktl, gb, phis, noises, ops, mb, mt, mtt, lam, dr, bad,
                 work):
    """The point loop of :func:`adjoint_points` on its buffers (work: of
    :func:`~.common.lu_solve_sparse`); allocates nothing."""
    nu, n = meas.shape[0], a.shape[0]
    s = iu0.shape[0]
    n_terms = tgt.shape[0]
    big = nu * s
    n_dir = grads.shape[1]
    for idx in range(zs.shape[0]):
        for th in range(n_dir):
            grads[idx, th] = np.nan
        if not stored[idx]:
            continue
        y = zs[idx]
        pis, coef, ent = pis_all[idx], coef_all[idx], ent_all[idx]
        dcoef, dpis, dent = dcoef_all[idx], dpis_all[idx], dent_all[idx]
        for th in range(n_dir):
            bad[th] = False
            for u in range(nu):
                if not pis[u] > 0.0 and abs(dpis[th, u]) > dpi_zero:
                    bad[th] = True  # a transient unknown made recurrent
        zero2(mt)
        for th in range(n_dir):
            zero3(dr[th])
        ok = True
        for t in range(n_terms):
            j = tgt[t]
            mi = meas[j]
            b = bs[mi]
            if not pis[j] > 0.0:
                continue  # a transient target: Y_j = 0 (its row the identity)
            if direct(t, dix, nsrc):
                u = srcs[t, 0]
                cf = coef[t, 0]
                if not pis[u] > 0.0:
                    continue
                opens = False
                for th in range(n_dir):
                    if dcoef[th, t, 0] != 0.0:
                        opens = True
                if cf == 0.0 and not opens:
                    continue
                if not linearise(y, u, pis[u], a, w, cs, rs, b, mi, gb, sml, ktl, phis,
                                 noises, t):
                    ok = False
                    break
                vech_op(phis, t, ops, iu0, iu1)
                for e in range(s):
                    for f in range(s):
                        mt[j * s + e, u * s + f] -= cf * ops[t, e, f]
                for th in range(n_dir):
                    dc = dcoef[th, t, 0]
                    dpit = dc * pis[u] + cf * dpis[th, u]
                    for r in range(n):
                        for c in range(n):
                            acc = 0.0
                            if dc != 0.0:
                                for k in range(n):
                                    for l in range(n):
                                        acc += phis[t, r, k] * y[u, k, l] * phis[t, c, l]
                            dr[th, j, r, c] += dc * acc + dpit * noises[t, r, c]
                continue
            pit = term_weight(t, pis, coef, srcs, nsrc)
            if pit == 0.0:  # X_t = 0: a direction that opens the term is left to the caller
                for th in range(n_dir):
                    for k in range(nsrc[t]):
                        if dcoef[th, t, k] != 0.0 and pis[srcs[t, k]] > 0.0:
                            bad[th] = True
                continue
            term_input(t, y, pit, coef, srcs, nsrc, dix, ads, sds, mb)
            if not linearise(mb, 0, pit, a, w, cs, rs, b, mi, gb, sml, ktl, phis, noises, t):
                ok = False
                break
            d = dix[t]
            for r in range(n):  # noise += Phi S_d Phi'; Phi <- Phi A^d
                for c in range(n):
                    acc = 0.0
                    acc2 = 0.0
                    for k in range(n):
                        acc += phis[t, r, k] * sds[d, k, c]
                        acc2 += phis[t, r, k] * ads[d, k, c]
                    mb[1, r, c] = acc
                    mb[2, r, c] = acc2
            for r in range(n):
                for c in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += mb[1, r, k] * phis[t, c, k]
                    noises[t, r, c] += acc
            for r in range(n):
                for c in range(n):
                    phis[t, r, c] = mb[2, r, c]
            vech_op(phis, t, ops, iu0, iu1)
            for k in range(nsrc[t]):
                u = srcs[t, k]
                cf = coef[t, k]
                if cf != 0.0 and pis[u] > 0.0:
                    for e in range(s):
                        for f in range(s):
                            mt[j * s + e, u * s + f] -= cf * ops[t, e, f]
            for th in range(n_dir):
                dpit = 0.0
                any_dx = False
                for r in range(n):
                    for c in range(n):
                        mb[3, r, c] = 0.0
                for k in range(nsrc[t]):
                    u = srcs[t, k]
                    dc = dcoef[th, t, k]
                    dpit += dc * pis[u] + coef[t, k] * dpis[th, u]
                    if dc != 0.0 and pis[u] > 0.0:
                        any_dx = True
                        for r in range(n):
                            for c in range(n):
                                mb[3, r, c] += dc * y[u, r, c]
                for r in range(n):
                    for c in range(n):
                        acc = 0.0
                        if any_dx:
                            for k in range(n):
                                for l in range(n):
                                    acc += phis[t, r, k] * mb[3, k, l] * phis[t, c, l]
                        dr[th, j, r, c] += acc + dpit * noises[t, r, c]
        if not ok:
            continue
        for e in range(big):
            mt[e, e] += 1.0
        for i in range(big):
            for k in range(big):
                mtt[i, k] = mt[k, i]
        for u in range(nu):  # dJ/dy on vech (an off-diagonal entry counted twice)
            for e in range(s):
                r, c = iu0[e], iu1[e]
                val = 1.0 if r == c else 0.0
                for k in range(grams.shape[0]):
                    val += ent[k, u] * grams[k, r, c]
                lam[u * s + e, 0] = val if r == c else 2.0 * val
        if not lu_solve_sparse(mtt, lam, work):
            continue
        for th in range(n_dir):
            if bad[th]:
                continue
            total = 0.0
            for k in range(grams.shape[0]):  # the folded wait chains' explicit share
                for u in range(nu):
                    de = dent[th, k, u]
                    total += (de * pis[u] + ent[k, u] * dpis[th, u]) * stot[k]
                    if de != 0.0 and pis[u] > 0.0:
                        for r in range(n):
                            for c in range(n):
                                total += de * grams[k, r, c] * y[u, r, c]
            for u in range(nu):
                if pis[u] > 0.0:
                    for e in range(s):
                        total += lam[u * s + e, 0] * dr[th, u, iu0[e], iu1[e]]
            grads[idx, th] = total if math.isfinite(total) else np.nan
