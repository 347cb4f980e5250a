"""Compiled maps of the folded eq. (22) for the paper's structure (one decoupled block): the
optimal gains of eq. (21), the measurement updates and the vech operators that the
solver (:mod:`securetrack_cli.bound.kernels.paper`) and its adjoint
(:mod:`securetrack_cli.bound.kernels.paper_adjoint`) share. Plain loops on small arrays,
no allocation, no reference counting (:data:`~.flags.FAST`)."""
from __future__ import annotations

from numba import njit

from .common import lu_solve
from .flags import FAST, inner

_INNER = inner(FAST)


@njit(**_INNER)
def vech_op(phi, out, row0, col0, wt):
    """out[row0:, col0:] -= wt * (the matrix of Y -> Phi Y Phi' acting on vech(Y), the
    upper triangle row by row); wt = 0 writes the matrix itself into out[:s, :s]."""
    n = phi.shape[0]
    a_ = 0
    for i in range(n):
        for k in range(i, n):
            b_ = 0
            for j in range(n):
                for l in range(j, n):
                    val = phi[i, j] * phi[k, l]
                    if l != j:
                        val += phi[i, l] * phi[k, j]
                    if wt != 0.0:
                        out[row0 + a_, col0 + b_] -= wt * val
                    else:
                        out[a_, b_] = val
                    b_ += 1
            a_ += 1


@njit(**_INNER)
def gain(pi, r, cya, cyc, sm, kt):
    """kt = K' with K = A Y C' (C Y C' + pi R)^-1, from cya = C Y A' and cyc = C Y C'
    (:func:`products`, shared by the GPS and the camera gain); pi -> 1 where pi = 0 (then
    Y = 0 and K = 0). sm (b, b) is a buffer. False if C Y C' + pi R is singular."""
    b, n = cya.shape
    pis = pi if pi > 0.0 else 1.0
    for i in range(b):
        for j in range(b):
            sm[i, j] = cyc[i, j] + pis * r[i, j]
        for j in range(n):
            kt[i, j] = cya[i, j]
    return lu_solve(sm, kt)


@njit(**_INNER)
def products(y, a, c, cy, cya, cyc):
    """cy = C Y, cya = C Y A', cyc[:b] = C Y C' (for the gains of one Y)."""
    b, n = cy.shape
    for i in range(b):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += c[i, t] * y[t, j]
            cy[i, j] = acc
    for i in range(b):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += cy[i, t] * a[j, t]
            cya[i, j] = acc
        for j in range(b):
            acc = 0.0
            for t in range(n):
                acc += cy[i, t] * c[j, t]
            cyc[i, j] = acc


@njit(**_INNER)
def closed_loop(a, c, kt, phi):
    """phi = A - K C with K = kt'."""
    b, n = kt.shape
    for i in range(n):
        for j in range(n):
            acc = a[i, j]
            for t in range(b):
                acc -= kt[t, i] * c[t, j]
            phi[i, j] = acc


@njit(**_INNER)
def add_noise(out, wt, w, kt, r, rk):
    """out += wt * (W + K R K'), K = kt'; rk (b, n) is a buffer (R K')."""
    b, n = kt.shape
    for j in range(n):
        for s_ in range(b):
            acc = 0.0
            for t in range(b):
                acc += r[s_, t] * kt[t, j]
            rk[s_, j] = acc
    for i in range(n):
        for j in range(n):
            acc = w[i, j]
            for s_ in range(b):
                acc += kt[s_, i] * rk[s_, j]
            out[i, j] += wt * acc


@njit(**_INNER)
def sandwich(x, y, z, tmp, out, wt):
    """out = wt * x y z' (all n x n; tmp is a buffer)."""
    n = x.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += x[i, t] * y[t, j]
            tmp[i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += tmp[i, t] * z[j, t]
            out[i, j] = wt * acc


@njit(**_INNER)
def trace(y, p, q, wait, pic, gram, s_total):
    """J = tr(sum over all m modes): the folded three plus the D wait modes."""
    n = y.shape[1]
    j = 0.0
    for m in range(3):
        for i in range(n):
            j += y[m, i, i]
    if wait > 0:
        acc = 0.0
        for i in range(n):
            for k in range(n):
                acc += gram[i, k] * (p * (y[0, i, k] + y[1, i, k]) + (1 - q) * y[2, i, k])
        j += acc + pic * s_total
    return j


@njit(**_INNER)
def wait_prior(y, p, q, pic, ad, sd, mtmp, tmp, pre):
    """pre = A^D M A^D' + pi_c S_D, M = p (Y_1 + Y_2) + (1 - q) Y_m (the D wait modes)."""
    n = ad.shape[0]
    for i in range(n):
        for k in range(n):
            mtmp[i, k] = p * (y[0, i, k] + y[1, i, k]) + (1 - q) * y[2, i, k]
    sandwich(ad, mtmp, ad, tmp, pre, 1.0)
    for i in range(n):
        for k in range(n):
            pre[i, k] += pic * sd[i, k]


@njit(**_INNER)
def stationary(p, q, alpha, wait, pi_transient, pis):
    """pis = (pi_1, pi_2, pi_c): the stationary probabilities of the folded modes (eq. 6:
    GPS clear, GPS jammed, the camera's D + 1 modes together), each below pi_transient
    set to 0 (transient). Needs q + (D + 1) p > 0."""
    denom = q + (wait + 1) * p
    g = q / denom
    pis[0], pis[1], pis[2] = (1 - alpha) * g, alpha * g, p / denom
    for m in range(3):
        if pis[m] < pi_transient:
            pis[m] = 0.0
