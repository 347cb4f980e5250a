"""Compiled solver of eq. (22) on a general folded Markov jump linear system (numba).

The general counterpart of :mod:`securetrack_cli.kernel` (which is specialised to the
paper's three folded unknowns). The unknowns are Y_u = pi_u Pibar_u of the modes kept by
:mod:`securetrack_cli.mjls`; eq. (22) is a sum of *terms*, each the perspective Riccati map
of one target mode applied to one input

    X_t = A^d (sum_k coef_tk Y_src_tk) A^d' + pi_t S_d,   pi_t = sum_k coef_tk pi_src_tk,

with d = 0 (a direct predecessor, X_t = p_ij Y_i) or d = the wait of a sensor whose
non-measuring wait modes were folded (S_d = sum_{l<d} A^l W A^l'). So

    Y_j = sum_{t: target j} h_j(X_t, pi_t),
    h_j(X, pi) = A X A' + pi W - A X C_j' (C_j X C_j' + pi R_j)^-1 C_j X A'.

Algorithm as in :mod:`securetrack_cli.kernel`: certified policy iteration (Newton) warm
started from the previous point, else from value iteration at iterations 1, 2, 3, 4, 6, 9,
...; +inf on divergence; one linear evaluation when no recurrent mode measures.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel import _lu_solve, _posdef_above  # the paper kernel's (same semantics)

_MAX_NEWTON = 60
#: cache the machine code on disk (see :func:`securetrack_cli.kernel.is_compiled`).
_JIT = dict(cache=True)
#: helpers called only from compiled code: no CPython wrapper to compile (compile time).
_INNER = dict(cache=True, no_cpython_wrapper=True)


@njit(**_INNER)
def _mm(x, y):
    """x @ y by loops (tiny blocks: faster than a BLAS call)."""
    n, k = x.shape
    m = y.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for t in range(k):
            xv = x[i, t]
            if xv != 0.0:
                for j in range(m):
                    out[i, j] += xv * y[t, j]
    return out


@njit(**_INNER)
def _mm_t(x, z):
    """x @ z'."""
    n, k = x.shape
    m = z.shape[0]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for t in range(k):
                acc += x[i, t] * z[j, t]
            out[i, j] = acc
    return out


@njit(**_INNER)
def _sandwich(x, y):
    """x @ y @ x'."""
    return _mm_t(_mm(x, y), x)


@njit(**_INNER)
def _gain(x, pi, a, c, r):
    """K = A X C' (C X C' + pi R)^-1 (pi -> 1 where pi = 0: then X = 0 and K = 0); ok."""
    cx = _mm(c, x)
    s = _mm_t(cx, c) + (pi if pi > 0.0 else 1.0) * r
    rhs = _mm_t(cx, a)  # C X A'
    ok = _lu_solve(s, rhs)
    return np.ascontiguousarray(rhs.T), ok


@njit(**_INNER)
def _term_input(t, y, pis, coef, srcs, nsrc, dix, ads, sds):
    """(X_t, pi_t) of the module docstring."""
    n = y.shape[1]
    x = np.zeros((n, n))
    pit = 0.0
    for k in range(nsrc[t]):
        cf = coef[t, k]
        if cf != 0.0:
            u = srcs[t, k]
            x += cf * y[u]
            pit += cf * pis[u]
    d = dix[t]
    if d > 0:
        x = _sandwich(ads[d], x) + pit * sds[d]
    return x, pit


@njit(**_INNER)
def _apply(y, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc, dix, ads, sds):
    """F(Y): eq. (22) as a sum of terms, y (u, n, n)."""
    new = np.zeros_like(y)
    nu, n = y.shape[0], y.shape[1]
    nt = bs.shape[0]
    done = np.zeros((nu, nt), dtype=np.bool_)
    hs = np.empty((nu, nt, n, n))
    for t in range(tgt.shape[0]):
        j = tgt[t]
        mi = meas[j]
        if _direct(t, dix, nsrc):
            cf = coef[t, 0]
            if cf == 0.0:
                continue
            u = srcs[t, 0]
            if not done[u, mi]:
                hs[u, mi] = _h(y[u], pis[u], a, w, cl[mi], rl[mi], bs[mi])
                done[u, mi] = True
            _axpy(new[j], cf, hs[u, mi])
            continue
        x, pit = _term_input(t, y, pis, coef, srcs, nsrc, dix, ads, sds)
        _axpy(new[j], 1.0, _h(x, pit, a, w, cl[mi], rl[mi], bs[mi]))
    return new


@njit(**_INNER)
def _h(x, pi, a, w, c, r, b):
    """h(X, pi) = A X A' + pi W - A X C' (C X C' + pi R)^-1 C X A' (perspective of eq. 21)."""
    h = _sandwich(a, x) + pi * w
    if b > 0:
        k, ok = _gain(x, pi, a, c, r)
        h -= _mm(k, _mm_t(_mm(c, x), a))
    return 0.5 * (h + h.T)


@njit(**_INNER)
def _trace(y, pis, ent, grams, stot):
    """J = tr(sum of every mode's Y): the unknowns plus the folded wait modes."""
    j = 0.0
    for u in range(y.shape[0]):
        for i in range(y.shape[1]):
            j += y[u, i, i]
    for k in range(grams.shape[0]):
        pk = 0.0
        for u in range(y.shape[0]):
            e = ent[k, u]
            if e != 0.0:
                acc = 0.0
                for i in range(y.shape[1]):
                    for l in range(y.shape[2]):
                        acc += grams[k, i, l] * y[u, i, l]
                j += e * acc
                pk += e * pis[u]
        j += pk * stot[k]
    return j


@njit(**_INNER)
def _vech_op(phi, iu0, iu1):
    """The matrix (s, s) of Y -> Phi Y Phi' acting on vech(Y)."""
    s = iu0.shape[0]
    out = np.empty((s, s))
    for a_ in range(s):
        i, k = iu0[a_], iu1[a_]
        for b_ in range(s):
            j, l = iu0[b_], iu1[b_]
            val = phi[i, j] * phi[k, l]
            if j != l:
                val += phi[i, l] * phi[k, j]
            out[a_, b_] = val
    return out


@njit(**_INNER)
def _sub_block(t, row0, col0, op, wt):
    """t[row0:, col0:] -= wt * op, in place."""
    s = op.shape[0]
    for a_ in range(s):
        for b_ in range(s):
            t[row0 + a_, col0 + b_] -= wt * op[a_, b_]


@njit(**_INNER)
def _axpy(out, wt, x):
    """out += wt * x, in place."""
    n, m = x.shape
    for i in range(n):
        for j in range(m):
            out[i, j] += wt * x[i, j]


@njit(**_INNER)
def _direct(t, dix, nsrc):
    """A term whose input is one unknown: X = coef Y_u (d = 0). By homogeneity of the
    perspective map its gain, closed loop and h depend on (u, target measurement) only."""
    return dix[t] == 0 and nsrc[t] == 1


@njit(**_INNER)
def _evaluate(y, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds,
              iu0, iu1, check, margin, lam_w):
    """Policy evaluation at the gains optimal for Y: eq. (22) is then linear. (Z, ok)."""
    nu, n = y.shape[0], y.shape[1]
    s = iu0.shape[0]
    lhs = np.zeros((nu * s, nu * s))
    const = np.zeros((nu, n, n))
    nt = bs.shape[0]
    done = np.zeros((nu, nt), dtype=np.bool_)
    ops = np.empty((nu, nt, s, s))
    noises = np.empty((nu, nt, n, n))
    ng = np.max(grp) + 1 if grp.shape[0] > 0 else 0
    gdone = np.zeros((max(ng, 1), nt), dtype=np.bool_)
    gops = np.empty((max(ng, 1), nt, s, s))
    gnoise = np.empty((max(ng, 1), nt, n, n))
    for t in range(tgt.shape[0]):
        j = tgt[t]
        mi = meas[j]
        if _direct(t, dix, nsrc):
            cf = coef[t, 0]
            if cf == 0.0:
                continue
            u = srcs[t, 0]
            if not done[u, mi]:
                phi = a
                noise = w.copy()
                if bs[mi] > 0:
                    k, ok = _gain(y[u], pis[u], a, cl[mi], rl[mi])
                    if not ok:
                        return const, False
                    phi = a - _mm(k, cl[mi])
                    noise += _mm_t(_mm(k, rl[mi]), k)
                ops[u, mi] = _vech_op(phi, iu0, iu1)
                noises[u, mi] = noise
                done[u, mi] = True
            _sub_block(lhs, j * s, u * s, ops[u, mi], cf)
            _axpy(const[j], cf * pis[u], noises[u, mi])
            continue
        x, pit = _term_input(t, y, pis, coef, srcs, nsrc, dix, ads, sds)
        if pit == 0.0:
            continue  # a transient input: X = 0 exactly
        g = grp[t]
        if not gdone[g, mi]:  # terms from one folded wait mode share the gain
            phi = a
            noise = w.copy()
            if bs[mi] > 0:
                k, ok = _gain(x, pit, a, cl[mi], rl[mi])
                if not ok:
                    return const, False
                phi = a - _mm(k, cl[mi])
                noise += _mm_t(_mm(k, rl[mi]), k)
            d = dix[t]
            noise += _sandwich(phi, sds[d])
            gops[g, mi] = _vech_op(_mm(phi, ads[d]), iu0, iu1)
            gnoise[g, mi] = noise
            gdone[g, mi] = True
        for kk in range(nsrc[t]):
            cf = coef[t, kk]
            if cf != 0.0:
                _sub_block(lhs, j * s, srcs[t, kk] * s, gops[g, mi], cf)
        _axpy(const[j], pit, gnoise[g, mi])
    rhs = np.zeros((nu * s, 1))
    for j in range(nu):
        if pis[j] == 0.0:  # transient mode: Y_j = 0 exactly
            lhs[j * s:(j + 1) * s, :] = 0.0
            continue
        for e in range(s):
            rhs[j * s + e, 0] = const[j, iu0[e], iu1[e]]
    for e in range(nu * s):
        lhs[e, e] += 1.0
    out = np.zeros((nu, n, n))
    if not _lu_solve(lhs, rhs):
        return out, False
    for j in range(nu):
        for e in range(s):
            val = rhs[j * s + e, 0]
            if not math.isfinite(val):
                return out, False
            out[j, iu0[e], iu1[e]] = val
            out[j, iu1[e], iu0[e]] = val
    if check:
        for j in range(nu):
            if pis[j] > 0.0 and not _posdef_above(out[j], margin * pis[j] * lam_w, np.empty((n, n))):
                return out, False
    return out, True


@njit(**_INNER)
def _newton(z, pis, coef, ent, a, w, cl, rl, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds,
            grams, stot, iu0, iu1, margin, lam_w, tol):
    """Policy iteration from a certified Z; (J, Z, converged). Stopping rule as in
    :func:`securetrack_cli.kernel._newton` (two consistent quadratic steps)."""
    j = _trace(z, pis, ent, grams, stot)
    r_prev = np.inf
    for _ in range(_MAX_NEWTON):
        znew, ok = _evaluate(z, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc, dix,
                             grp, ads, sds, iu0, iu1, False, margin, lam_w)
        jnew = _trace(znew, pis, ent, grams, stot)
        if not ok or not math.isfinite(jnew) or jnew > j * (1 + 1e-8):
            return np.nan, z, False
        r = abs(j - jnew) / abs(jnew)
        done = r <= tol
        if not done and r_prev <= 1e-2 and r <= 100.0 * r_prev * r_prev:
            done = 100.0 * r * r <= 0.1 * tol
        if done:
            for m in range(z.shape[0]):
                if pis[m] > 0.0 and not _posdef_above(znew[m], margin * pis[m] * lam_w,
                                                     np.empty((z.shape[1], z.shape[1]))):
                    return np.nan, z, False
            return jnew, znew, True
        z, j, r_prev = znew, jnew, r
    return np.nan, z, False


@njit(**_INNER)
def _equal_steps(pos, idx, back):
    """pos[idx] - pos[idx-1] == pos[idx-1-k] - pos[idx-2-k] for every k < back (equally
    spaced points: the last solutions can be extrapolated)."""
    if idx < back + 1:
        return False
    for k in range(back):
        for c in range(pos.shape[1]):
            d1 = pos[idx, c] - pos[idx - 1, c]
            d2 = pos[idx - 1 - k, c] - pos[idx - 2 - k, c]
            if abs(d1 - d2) > 1e-9:
                return False
    return True


@njit(**_JIT)
def solve_points(a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot,
                 coef_all, pis_all, ent_all, valid, pos, tol, max_iter, limit, margin, lam_w,
                 iu0, iu1):
    """J_est of one block at every point (visited in order, warm started), shape (K,).

    Per point: coef_all[i] (T, S) term coefficients, pis_all[i] (u,) stationary
    probabilities of the unknowns (transient ones exactly 0), ent_all[i] (nk, u) the flow
    into each folded wait chain; valid[i] False gives NaN; pos[i] the point's coordinates
    (its policy). Along equally spaced points Newton starts from the last two or three
    solutions extrapolated (quadratic, else linear), else from the last solution; an
    extrapolated start that does not certify falls back to the last solution.
    """
    nu, n = meas.shape[0], a.shape[0]
    npts = coef_all.shape[0]
    cl = [np.ascontiguousarray(cs[i, :bs[i], :]) for i in range(bs.shape[0])]
    rl = [np.ascontiguousarray(rs[i, :bs[i], :bs[i]]) for i in range(bs.shape[0])]
    out = np.empty(npts)
    warm = np.zeros((nu, n, n))
    have_warm = False
    h2 = np.zeros((nu, n, n))
    h3 = np.zeros((nu, n, n))
    n_hist = 0  # converged solutions in a row: warm (latest), h2, h3
    for idx in range(npts):
        if not valid[idx]:
            n_hist = 0
            out[idx] = np.nan
            have_warm = False
            continue
        coef, pis, ent = coef_all[idx], pis_all[idx], ent_all[idx]
        measures = False
        for u in range(nu):
            if pis[u] > 0.0 and bs[meas[u]] > 0:
                measures = True
        if not measures:  # eq. (22) is linear: one evaluation decides it
            z, ok = _evaluate(np.zeros((nu, n, n)), pis, coef, a, w, cl, rl, bs, meas, tgt,
                              srcs, nsrc, dix, grp, ads, sds, iu0, iu1, True, margin, lam_w)
            jz = _trace(z, pis, ent, grams, stot) if ok else np.inf
            # A not stable and no measurement: the Stein system is singular, and a solve
            # can still return a huge "certified" matrix (e.g. 4.6e73): that is divergence
            out[idx] = jz if jz <= limit else np.inf
            have_warm = False
            n_hist = 0
            continue
        result = np.nan
        if have_warm:
            order = 0
            if n_hist >= 2 and _equal_steps(pos, idx, 1):
                order = 2 if (n_hist >= 3 and _equal_steps(pos, idx, 2)) else 1
            ok = False
            if order > 0:
                start = 2.0 * warm - h2 if order == 1 else 3.0 * warm - 3.0 * h2 + h3
                z, ok = _evaluate(start, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc,
                                  dix, grp, ads, sds, iu0, iu1, True, margin, lam_w)
            if not ok:
                z, ok = _evaluate(warm, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc,
                                  dix, grp, ads, sds, iu0, iu1, True, margin, lam_w)
            if ok:
                jn, zn, conv = _newton(z, pis, coef, ent, a, w, cl, rl, bs, meas, tgt, srcs,
                                       nsrc, dix, grp, ads, sds, grams, stot, iu0, iu1, margin,
                                       lam_w, tol)
                if conv:
                    result = jn
                    h3, h2, warm = h2, warm, zn
                    n_hist += 1
        if math.isnan(result):
            have_warm = False
            n_hist = 0
            y = np.zeros((nu, n, n))
            j_prev = 0.0
            inc_prev = np.nan
            next_try = 1
            result = np.inf
            for k in range(1, max_iter + 1):
                y = _apply(y, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc, dix, ads,
                           sds)
                if k == next_try:
                    next_try = max(next_try + 1, int(next_try * 1.5))
                    z, ok = _evaluate(y, pis, coef, a, w, cl, rl, bs, meas, tgt, srcs, nsrc,
                                      dix, grp, ads, sds, iu0, iu1, True, margin, lam_w)
                    if ok:
                        jn, zn, conv = _newton(z, pis, coef, ent, a, w, cl, rl, bs, meas,
                                               tgt, srcs, nsrc, dix, grp, ads, sds, grams,
                                               stot, iu0, iu1, margin, lam_w, tol)
                        if conv:
                            result = jn
                            warm = zn
                            have_warm = True
                            n_hist = 1
                            break
                jv = _trace(y, pis, ent, grams, stot)
                if not math.isfinite(jv) or jv > limit:
                    break
                inc = jv - j_prev
                if inc == 0.0:
                    result = jv
                    break
                if inc_prev > 0.0:
                    r = inc / inc_prev
                    if r < 1.0 and inc * r / (1.0 - r) <= tol * jv and inc <= tol * jv:
                        result = jv
                        break
                j_prev, inc_prev = jv, inc
        else:
            have_warm = True
        out[idx] = result if result <= limit else np.inf
    return out
