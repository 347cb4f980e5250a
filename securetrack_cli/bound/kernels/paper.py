"""Compiled per-point solver of eq. (22) for one decoupled block (numba, cached on disk).

Why compiled: each point is a coupled fixed point on a handful of 4 x 4 or 2 x 2
matrices; numpy's per-call overhead on such tiny arrays dominated the batched version
(about 4 s per 101 x 101 slice) while the arithmetic is a few microseconds per point.
``cache=True`` stores the machine code beside this file, so only the first run on a
machine pays the compile time (see :mod:`securetrack_cli.bound.kernels.compile`).

The algorithm is the one described in :mod:`securetrack_cli.bound.paper`: folded unknowns
(Y_1, Y_2, Y_m), solved point by point by the fixed-point skeleton both kernels share
(:mod:`.fixed_point`: certified policy iteration (Newton); value iteration from 0, tried
for a certificate at iterations 1, 2, 3, 4, 6, 9, ..., where no warm start is certified;
value iteration accepted when it converges on its own; +inf on divergence); here are the
maps of the folded system. What makes it fast:

* warm starts extrapolated along the grid line: points are visited in order; when the last
  two or three points lie on a line with equal steps, the start is the linear or quadratic
  extrapolation of their solutions (error O(h^2) or O(h^3) instead of O(h)), so the first
  policy evaluation is already within about 1e-12 and the second confirms it: two
  evaluations per point instead of three. A start that is not certified falls back to the
  previous point's solution, then to value iteration.
* Y_2 eliminated: rows 1 and 2 of eq. (5) are equal, so mode 2 (GPS jammed: no
  measurement) receives Y_2 = a (1-p) A (Y_1 + Y_2) A' + a q A Y_m A' + pi_2 W with no gain
  at all. With B = (I - a (1-p) A (x) A)^-1 (A (x) A), computed once per p (on vech),
  Y_2 = a (1-p) B Y_1 + a q B Y_m + pi_2 (I - a (1-p) A (x) A)^-1 W, and each policy
  evaluation solves 2 s instead of 3 s unknowns (s = n (n + 1) / 2).
* J(0, q) does not depend on q (the camera modes are transient) and J(p, 0) not on p (the
  GPS modes are): within one call such points are solved once and copied.
* no allocation in the per-point loop: every buffer is made once per call (by numpy,
  in the caller), so the kernel is compiled without reference counting
  (:data:`~.flags.FAST`): numba's atomic count updates on every array view, tuple item
  and call argument were a third of its time.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import fixed_point
from .common import copy3, lu_solve, posdef_above, zero2, zero3
from .flags import FAST, inline, inner
from .paper_adjoint import MM_SLOTS, adjoint_points
from .paper_maps import (add_noise, closed_loop, gain, products, sandwich, stationary, trace,
                         vech_op, wait_prior)

#: Every function: the paper kernel's flags (:mod:`.flags`). The four maps of the skeleton
#: are inlined into it: a point costs a few microseconds, and maps called through a plain
#: call that unpacks ctx made the Fig. 2 slices 8-10 % slower (CPU time; 11 % without
#: reference counting, for a first compile only 5 % shorter).
_INNER = inner(FAST)
_INLINE = inline(FAST)


@njit(**_INLINE)
def _apply(y, new, ctx):
    """new = F(y): one value iteration of the folded eq. (22), y and new (3, n, n); ctx of
    :func:`solve_points`.

    h(Y, pi) = A Y A' + pi W - K C Y A' with the optimal K of :func:`gain`. False if an
    innovation covariance is singular."""
    pis, p, q, alpha, wait, mats, bufs, ws = ctx[0], ctx[1], ctx[2], ctx[3], ctx[4], ctx[5], \
        ctx[6], ctx[7]
    a, w, c, v1, v2, ad, sd = mats[0], mats[1], mats[2], mats[3], mats[4], mats[5], mats[6]
    cy, cya, cyc, sm, kt = bufs[0], bufs[1], bufs[2], bufs[3], bufs[4]
    n, b = a.shape[0], c.shape[0]
    aya, pre, tmp, mtmp = ws[0], ws[1], ws[2], ws[3]
    zero3(new)
    wsum = (1 - p, 1 - p, q)
    wcam = (p, p, 1 - q)
    for i in range(3 if wait == 0 else 4):
        src = y[i] if i < 3 else pre
        pi = pis[i] if i < 3 else pis[2]
        if i == 3:
            wait_prior(y, p, q, pis[2], ad, sd, mtmp, tmp, pre)
        sandwich(a, src, a, tmp, aya, 1.0)
        products(src, a, c, cy, cya, cyc)
        for slot in range(2):
            if (i < 3 and slot == 1 and wait > 0) or (i == 3 and slot == 0):
                continue
            if not gain(pi, v1 if slot == 0 else v2, cya, cyc, sm, kt):
                return False
            wt = ((1 - alpha) * wsum[i] if slot == 0 else wcam[i]) if i < 3 else 1.0
            dest = 0 if slot == 0 else 2
            for u in range(n):
                for v in range(n):
                    acc = aya[u, v] + pi * w[u, v]
                    for t in range(b):
                        acc -= kt[t, u] * cya[t, v]
                    new[dest, u, v] += wt * acc
        if i < 3:
            for u in range(n):
                for v in range(n):
                    new[1, u, v] += alpha * wsum[i] * aya[u, v]
    for u in range(n):
        for v in range(n):
            new[1, u, v] += pis[1] * w[u, v]
    for m in range(3):
        for u in range(n):
            for v in range(u):
                val = 0.5 * (new[m, u, v] + new[m, v, u])
                new[m, u, v] = val
                new[m, v, u] = val
    return True


@njit(**_INNER)
def _y2_elimination(alpha, p, mats, bufs, iu0, iu1):
    """bufs[9] = (I - a (1-p) A (x) A)^-1 [A (x) A | vech W] on vech, (s, s + 1): Y_2 as a
    function of Y_1 and Y_m (see the module docstring). False if singular."""
    w, a_op = mats[1], mats[8]
    bl, m = bufs[9], bufs[10]
    s = iu0.shape[0]
    beta = alpha * (1 - p)
    for i in range(s):
        for j in range(s):
            m[i, j] = (1.0 if i == j else 0.0) - beta * a_op[i, j]
            bl[i, j] = a_op[i, j]
        bl[i, s] = w[iu0[i], iu1[i]]
    return lu_solve(m, bl)


@njit(**_INLINE)
def _evaluate(y, out, ctx):
    """Policy evaluation at the gains optimal for y: the linear eq. (22) solved for
    vech(Y_1), vech(Y_m), with Y_2 eliminated through bufs[9] (:func:`_y2_elimination`);
    out (3, n, n). False if singular or not finite (certify with :func:`_certified`).
    """
    pis, p, q, alpha, wait, mats, bufs, ws = ctx[0], ctx[1], ctx[2], ctx[3], ctx[4], ctx[5], \
        ctx[6], ctx[7]
    iu0, iu1 = ctx[8], ctx[9]
    a, w, c, v1, v2, ad, sd = mats[0], mats[1], mats[2], mats[3], mats[4], mats[5], mats[6]
    cy, cya, cyc, sm, kt = bufs[0], bufs[1], bufs[2], bufs[3], bufs[4]
    lhs, rhs, opb, pext, bl = bufs[5], bufs[6], bufs[7], bufs[8], bufs[9]
    const1, constm, phi, psi, pre, tmp, mtmp = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6]
    n = a.shape[0]
    s = iu0.shape[0]
    zero2(lhs)
    zero2(rhs)
    zero2(const1)
    zero2(constm)
    beta = alpha * (1 - p)
    wsum = (1 - p, 1 - p, q)
    wcam = (p, p, 1 - q)
    if wait > 0 and pis[2] > 0.0:  # one camera gain, from the prior after the wait modes
        wait_prior(y, p, q, pis[2], ad, sd, mtmp, tmp, pre)
        products(pre, a, c, cy, cya, cyc)
        if not gain(pis[2], v2, cya, cyc, sm, kt):
            return False
        closed_loop(a, c, kt, phi)
        for u in range(n):
            for v in range(n):
                acc = 0.0
                for t in range(n):
                    acc += phi[u, t] * ad[t, v]
                psi[u, v] = acc
        sandwich(phi, sd, phi, tmp, constm, pis[2])
        add_noise(constm, pis[2], w, kt, v2, bufs[11])
    for i in range(3):
        if pis[i] == 0.0:
            continue  # a transient source: Y_i = 0 and its noise weight is 0
        products(y[i], a, c, cy, cya, cyc)
        for slot in range(2):
            row0 = 0 if slot == 0 else s
            wt = (1 - alpha) * wsum[i] if slot == 0 else wcam[i]
            if slot == 0 or wait == 0:
                if not gain(pis[i], v1 if slot == 0 else v2, cya, cyc, sm, kt):
                    return False
                closed_loop(a, c, kt, phi)
                add_noise(const1 if slot == 0 else constm, wt * pis[i], w, kt,
                           v1 if slot == 0 else v2, bufs[11])
                op = phi
            else:
                op = psi
                if pis[2] == 0.0:
                    continue
            col_i = 0 if i == 0 else s
            if i != 1:
                if wt == 0.0:
                    continue  # (a zero weight would mean "write", see vech_op)
                vech_op(op, lhs, row0, col_i, wt)
                continue
            # source Y_2 = beta B Y_1 + alpha q B Y_m + pi_2 l_w, [B | l_w] = bl
            vech_op(op, opb, row0, col_i, 0.0)
            zero2(pext)
            for u in range(s):
                for t in range(s):
                    f = opb[u, t]
                    for v in range(s + 1):
                        pext[u, v] += f * bl[t, v]
            for u in range(s):
                for v in range(s):
                    lhs[row0 + u, v] -= wt * beta * pext[u, v]
                    lhs[row0 + u, s + v] -= wt * alpha * q * pext[u, v]
                rhs[row0 + u, 0] += wt * pis[1] * pext[u, s]
    for e in range(s):
        rhs[e, 0] += const1[iu0[e], iu1[e]]
        rhs[s + e, 0] += constm[iu0[e], iu1[e]]
    for blk in range(2):
        if pis[0 if blk == 0 else 2] == 0.0:  # transient mode: Y_j = 0 exactly
            for e in range(s):
                rhs[blk * s + e, 0] = 0.0
                for f in range(2 * s):
                    lhs[blk * s + e, f] = 0.0
    for e in range(2 * s):
        lhs[e, e] += 1.0
    if not lu_solve(lhs, rhs):
        return False
    for e in range(2 * s):
        if not math.isfinite(rhs[e, 0]):
            return False
    for e in range(s):
        y1v, ymv = rhs[e, 0], rhs[s + e, 0]
        y2v = 0.0
        if pis[1] > 0.0:
            y2v = pis[1] * bl[e, s]
            for t in range(s):
                y2v += bl[e, t] * (beta * rhs[t, 0] + alpha * q * rhs[s + t, 0])
        out[0, iu0[e], iu1[e]] = y1v
        out[0, iu1[e], iu0[e]] = y1v
        out[1, iu0[e], iu1[e]] = y2v
        out[1, iu1[e], iu0[e]] = y2v
        out[2, iu0[e], iu1[e]] = ymv
        out[2, iu1[e], iu0[e]] = ymv
    return True


@njit(**_INLINE)
def _certified(z, ctx):
    """Every recurrent Y_j > margin * pi_j * lambda_min(W): the gains stabilise the jump
    system (a policy evaluation is positive definite iff they do)."""
    pis, margin, lam_w, l = ctx[0], ctx[10], ctx[11], ctx[7][5]
    for j in range(3):
        if pis[j] > 0.0 and not posdef_above(z[j], margin * pis[j] * lam_w, l):
            return False
    return True


@njit(**_INLINE)
def _trace(y, ctx):
    """J = tr(sum over all modes) (:func:`~.paper_maps.trace`)."""
    return trace(y, ctx[1], ctx[2], ctx[4], ctx[0][2], ctx[5][7], ctx[12])


#: The fixed-point skeleton on these maps (:mod:`.fixed_point`).
_solve_point, _push = fixed_point.build(FAST, _evaluate, _apply, _trace, _certified)


@njit(**FAST)
def solve_points(mats, wait, alpha, p_arr, q_arr, tol, max_iter, limit, pi_transient,
                 margin, s_total, lam_w, iu0, iu1, bufs, ws, work, hist, vecs, out, zs,
                 stored):
    """J_est of one block at the points (p_arr[i], q_arr[i]), visited in order, (N,).

    mats = (A, W, C, V1, V2, A^D, S_D, gram, A (x) A on vech) with
    gram = sum_{l=1..D} A^l' A^l, s_total = sum_{l=1..D} tr(S_l), lam_w = lambda_min(W),
    (iu0, iu1) the upper-triangle indices: see :func:`block_arrays`; bufs, ws, work, hist,
    vecs: buffers from :func:`_buffers` (zeroed, or of an earlier call at the same
    alpha: its last certified solutions then warm-start the first point); out (N,)
    receives J. Unless zs (N, 3, n, n) has no rows, it receives each point's converged
    solution and stored (N,) whether it did (for the derivatives of
    :func:`~securetrack_cli.bound.kernels.paper_adjoint.adjoint_points`, compiled apart so
    that a run that needs none never compiles them). (Allocated by numpy:
    every numpy function used in here is one more overload for numba to compile.)
    The maps read ctx = (pis, p, q, alpha, wait, mats, bufs, ws, iu0, iu1, margin, lam_w,
    s_total).
    """
    measures = mats[2].shape[0] > 0
    npts = p_arr.shape[0]
    z, znew, warm, y, ynew, z_p0, z_q0 = work
    pis, hpos, count, pos = vecs
    n_hist = int(count[0])  # solutions of an earlier call on these buffers (0 when fresh)
    beta_done = -1.0
    elim_ok = False
    # J(0, q) for q > 0 and J(p, 0) for p > 0 are constants: solved once, then copied
    j_p0 = np.nan
    j_q0 = np.nan
    have_p0 = False
    have_q0 = False
    cert_p0 = False
    cert_q0 = False
    want = zs.shape[0] > 0
    for idx in range(npts):
        p, q = p_arr[idx], q_arr[idx]
        pos[0], pos[1] = p, q
        if want:
            stored[idx] = False
        denom = q + (wait + 1) * p
        if not (denom > 0.0):
            out[idx] = np.nan
            n_hist = 0
            continue
        stationary(p, q, alpha, wait, pi_transient, pis)
        ctx = (pis, p, q, alpha, wait, mats, bufs, ws, iu0, iu1, margin, lam_w, s_total)
        edge = 1 if p == 0.0 else (2 if q == 0.0 else 0)
        beta = alpha * (1 - p)
        if not ((edge == 1 and have_p0) or (edge == 2 and have_q0)) and beta != beta_done:
            elim_ok = _y2_elimination(alpha, p, mats, bufs, iu0, iu1)
            beta_done = beta
        if (edge == 1 and have_p0) or (edge == 2 and have_q0):
            result = j_p0 if edge == 1 else j_q0
            copy3(z, z_p0 if edge == 1 else z_q0)
            if math.isfinite(result) and (cert_p0 if edge == 1 else cert_q0):
                n_hist = _push(hist, hpos, n_hist, z, pos)
            else:
                n_hist = 0
        elif not measures or (pis[0] == 0.0 and pis[2] == 0.0):
            # nothing recurrent measures: eq. (22) is linear, one evaluation decides it
            zero3(y)
            ok = elim_ok and _evaluate(y, z, ctx) and _certified(z, ctx)
            out[idx] = _trace(z, ctx) if ok else np.inf
            n_hist = 0
            continue
        else:
            result, n_hist = _solve_point(ctx, hist, hpos, n_hist, pos, warm, z, znew, y,
                                          ynew, tol, max_iter, limit, elim_ok)
            if edge == 1:
                j_p0, have_p0, cert_p0 = result, True, n_hist > 0
                copy3(z_p0, z)
            elif edge == 2:
                j_q0, have_q0, cert_q0 = result, True, n_hist > 0
                copy3(z_q0, z)
        out[idx] = result
        if want and math.isfinite(result):
            copy3(zs[idx], z)
            stored[idx] = True
    count[0] = float(n_hist)  # the history stays valid for a next call at the same alpha
    return out


def block_constants(a: np.ndarray, w: np.ndarray, wait: int) -> tuple:
    """Per-(block, D) constants of the folded system, computed once in numpy:
    (A^D, S_D, gram, A (x) A on vech, s_total, lambda_min(W), iu0, iu1)."""
    n = a.shape[0]
    ad = np.eye(n)
    sd = np.zeros((n, n))
    gram = np.zeros((n, n))
    s_total = 0.0
    for _ in range(int(wait)):
        sd = sd + ad @ w @ ad.T
        ad = a @ ad
        gram = gram + ad.T @ ad
        s_total += float(np.trace(sd))
    iu0, iu1 = (np.ascontiguousarray(i, dtype=np.int64) for i in np.triu_indices(n))
    # (A (x) A) on vech: vech(A Y A') = a_op vech(Y), off-diagonal Y entries counted twice
    a_op = a[iu0][:, iu0] * a[iu1][:, iu1]
    off = iu0 != iu1
    a_op[:, off] += (a[iu0][:, iu1] * a[iu1][:, iu0])[:, off]
    lam_w = float(np.linalg.eigvalsh(w)[0])
    return (np.ascontiguousarray(ad), np.ascontiguousarray(sd), np.ascontiguousarray(gram),
            np.ascontiguousarray(a_op), s_total, lam_w, iu0, iu1)


def block_arrays(a, w, c, v1, v2, wait: int) -> tuple:
    """What :func:`solve_points` takes of one block at one D, computed once in numpy: the
    matrices C-contiguous, writable float64 (one compiled variant) with the constants of
    :func:`block_constants`, as (mats, wait, s_total, lam_w, iu0, iu1)."""
    arr = [np.array(x, dtype=np.float64, order="C") for x in (a, w, c, v1, v2)]
    if arr[2].shape[0] == 0:  # no measurement rows: keep a (0, n) array 2-D
        arr[2] = np.zeros((0, arr[0].shape[0]))
    ad, sd, gram, a_op, s_total, lam_w, iu0, iu1 = block_constants(arr[0], arr[1], wait)
    return (*arr, ad, sd, gram, a_op), int(wait), s_total, lam_w, iu0, iu1


def solve_block_arrays(prepared: tuple, alpha: float, p: np.ndarray, q: np.ndarray, tol: float,
                   max_iter: int, limit: float, pi_transient: float, margin: float,
                   gradient: bool = False, work: tuple | None = None):
    """J at the points (p, q) (K,) of a block made ready by :func:`block_arrays`; with
    ``gradient`` also (K, 3): dJ/dp, dJ/dq, dJ/dalpha there (exact along directions that
    keep transient modes transient, NaN where not computed), as (J, grads). Fresh work
    buffers on every call (threads may share ``prepared``), unless ``work``
    (:func:`new_work`, one caller, one alpha): its solutions warm-start the next call."""
    mats, wait, s_total, lam_w, iu0, iu1 = prepared
    p = np.array(p, dtype=np.float64, order="C")
    q = np.array(q, dtype=np.float64, order="C")
    n = mats[0].shape[0]
    k = p.shape[0] if gradient else 0
    zs, stored = np.empty((k, 3, n, n)), np.zeros(k, dtype=np.bool_)
    if work is None:
        work = new_work(prepared, gradient)
    out = solve_points(mats, wait, float(alpha), p, q, float(tol), int(max_iter),
                       float(limit), float(pi_transient), float(margin), s_total, lam_w,
                       iu0, iu1, *work[0], np.empty(p.shape[0]), zs, stored)
    if not gradient:
        return out
    grads = np.empty((k, 3))
    bufs, ws = work[0][0], work[0][1]
    adjoint_points(zs, stored, p, q, float(alpha), wait, mats, s_total, float(pi_transient),
                   bufs, ws, iu0, iu1, *work[1], grads)
    return out, grads


def new_work(prepared: tuple, gradient: bool = False) -> tuple:
    """Zeroed work buffers of :func:`solve_points` for a block made ready by
    :func:`block_arrays` (and of the adjoint with ``gradient``)."""
    mats = prepared[0]
    n = mats[0].shape[0]
    return _buffers(n, mats[2].shape[0]), _gradient_buffers(n if gradient else 1)


def solve(a, w, c, v1, v2, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
          tol: float, max_iter: int, limit: float, pi_transient: float,
          margin: float) -> np.ndarray:
    """J at the points (p, q) (K,) of the block (a, w, c, v1, v2) at D = ``wait``."""
    return solve_block_arrays(block_arrays(a, w, c, v1, v2, wait), alpha, p, q, tol, max_iter, limit,
                          pi_transient, margin)


def _buffers(n: int, b: int) -> tuple:
    """Work arrays of :func:`solve_points` for n states and b measurement rows."""
    s = n * (n + 1) // 2
    bufs = tuple(np.zeros(shape) for shape in (
        (b, n), (b, n), (b, b), (b, b), (b, n),             # C Y, C Y A', C Y C', S, K'
        (2 * s, 2 * s), (2 * s, 1), (s, s), (s, s + 1),    # system, rhs, op, op [B | l_w]
        (s, s + 1), (s, s), (b, n)))                       # [B | l_w], its LU, R K'
    work = tuple(np.zeros((3, n, n)) for _ in range(7))    # z, znew, warm, y, ynew, edges
    # pi, the history's points (p, q), its length, this point (p, q)
    vecs = (np.zeros(3), np.zeros((3, 2)), np.zeros(1), np.zeros(2))
    return bufs, np.zeros((8, n, n)), work, np.zeros((3, 3, n, n)), vecs


def _gradient_buffers(n: int) -> tuple:
    """Work arrays of the adjoint for n states (n = 1 when no derivative is asked):
    mm, mt, mtt, lam and the stationary probabilities."""
    big = 3 * (n * (n + 1) // 2)
    return (np.zeros((MM_SLOTS, n, n)), np.zeros((big, big)), np.zeros((big, big)),
            np.zeros((big, 1)), np.zeros(3))


def warmup() -> None:
    """Compile (or load from the on-disk cache) the kernel with the argument types
    :func:`solve` passes (one compiled variant)."""
    eye = np.eye(2)
    for wait in (0, 1):
        solve(eye, eye, eye, eye, 4 * eye, wait, 0.5, np.array([0.5]), np.array([0.5]),
              1e-9, 100, 1e12, 1e-13, 0.5)


def warmup_adjoint() -> None:
    """Compile (or load) the derivatives' entry point
    (:func:`~securetrack_cli.bound.kernels.paper_adjoint.adjoint_points`) as
    :func:`solve_prepared` calls it."""
    eye = np.eye(2)
    prepared = block_arrays(eye, eye, eye, eye, 4 * eye, 1)
    solve_block_arrays(prepared, 0.5, np.array([0.5]), np.array([0.5]), 1e-9, 100, 1e12, 1e-13,
                   0.5, gradient=True)
