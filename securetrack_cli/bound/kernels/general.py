"""Compiled solver of eq. (22) on a general folded Markov jump linear system (numba).

The general counterpart of :mod:`securetrack_cli.bound.kernels.paper` (which is specialised to the
paper's three folded unknowns). The unknowns are Y_u = pi_u Pibar_u of the modes kept by
:mod:`securetrack_cli.bound.general`; eq. (22) is a sum of *terms*, each the perspective Riccati map
of one target mode applied to one input

    X_t = A^d (sum_k coef_tk Y_src_tk) A^d' + pi_t S_d,   pi_t = sum_k coef_tk pi_src_tk,

with d = 0 (a direct predecessor, X_t = p_ij Y_i) or d = the wait of a sensor whose
non-measuring wait modes were folded (S_d = sum_{l<d} A^l W A^l'). So

    Y_j = sum_{t: target j} h_j(X_t, pi_t),
    h_j(X, pi) = A X A' + pi W - A X C_j' (C_j X C_j' + pi R_j)^-1 C_j X A'.

The algorithm is the skeleton both kernels share (:mod:`.fixed_point`): certified policy
iteration (Newton) warm started from the previous points (extrapolated along equally
spaced points), else from value iteration tried at iterations 1, 2, 3, 4, 6, 9, ...; +inf
on divergence. Here: the maps of the sum of terms, and one linear evaluation when no
recurrent mode measures.

What makes it fast:

* gains shared between terms whose inputs are proportional (the perspective map is
  homogeneous): one per (source, measurement) for direct terms, one per (folded wait mode,
  measurement) for folded ones; the vech operator of each closed loop is built once and
  added, scaled, for every term that uses it (the open loop A's, for the modes that
  measure nothing, once per call);
* measurement types stacked in arrays (cs, rs) and every per-(source, type) result in
  flat arrays indexed by source * n_types + type, so the hot helpers take few arrays and
  make no views: each array argument of a compiled call costs two atomic reference-count
  updates, which, not the arithmetic, dominated the 2 x 2 and 4 x 4 products;
* the policy evaluation's linear system solved by :func:`~.common.lu_solve_sparse`: a
  mode's rows have blocks only for its predecessors (13 % of the entries at 14 modes),
  so the LU skips the exact zeros (the dense LU's arithmetic, a third of its work), on
  the system itself when nothing is eliminated;
* no allocation per point: :func:`solve_points` makes every buffer once and hands them
  to its point loop, compiled without reference counting (:data:`.flags.LEAN`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import fixed_point
from .common import copy3, lu_solve, lu_solve_sparse, posdef_above, zero2, zero3
from .flags import LEAN, PLAIN, inline, inner

#: Every function that allocates nothing: the general kernel's uncounted flags
#: (:mod:`.flags`); the tiniest helpers, called per term, inlined. The entry point,
#: which makes the buffers, is counted (PLAIN).
_INNER = inner(LEAN)
_INLINE = inline(LEAN)


@njit(**_INLINE)
def carve(stack, i, rows, cols):
    """Matrix i (rows, cols) of stack = (flat, off): flat[off[i]:off[i] + rows * cols]
    as a C-contiguous view (a list of arrays in one buffer: reading a list needs reference
    counting, a view of one array does not)."""
    flat, off = stack
    return flat[off[i]:off[i] + rows * cols].reshape((rows, cols))


@njit(**PLAIN)
def stacked(sizes):
    """(flat, off) for :func:`carve`: zeros of sizes[i] entries per matrix i."""
    off = np.zeros(sizes.shape[0] + 1, dtype=np.int64)
    for i in range(sizes.shape[0]):
        off[i + 1] = off[i] + sizes[i]
    return np.zeros(off[-1]), off


@njit(**PLAIN)
def gain_buffers(bs, n):
    """(sml, ktl) of :func:`_gain_solve`: per measurement type i, C X C' + pi R
    (bs[i], bs[i]) and K' (bs[i], n), each stacked for :func:`carve`."""
    return stacked(bs * bs), stacked(bs * n)


@njit(**_INLINE)
def direct(t, dix, nsrc):
    """A term whose input is one unknown: X = coef Y_u (d = 0). By homogeneity of the
    perspective map its gain, closed loop and h depend on (u, target measurement) only."""
    return dix[t] == 0 and nsrc[t] == 1


@njit(**_INLINE)
def term_weight(t, pis, coef, srcs, nsrc):
    """pi_t of the module docstring."""
    pit = 0.0
    for k in range(nsrc[t]):
        cf = coef[t, k]
        if cf != 0.0:
            pit += cf * pis[srcs[t, k]]
    return pit


@njit(**_INNER)
def term_input(t, y, pit, coef, srcs, nsrc, dix, ads, sds, mb):
    """mb[0] = X_t of the module docstring (mb[1] is a buffer)."""
    n = y.shape[1]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(nsrc[t]):
                acc += coef[t, k] * y[srcs[t, k], i, j]
            mb[0, i, j] = acc
    d = dix[t]
    if d > 0:  # A^d X A^d' + pi_t S_d
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += ads[d, i, k] * mb[0, k, j]
                mb[1, i, j] = acc
        for i in range(n):
            for j in range(n):
                acc = pit * sds[d, i, j]
                for k in range(n):
                    acc += mb[1, i, k] * ads[d, j, k]
                mb[0, i, j] = acc


@njit(**_INNER)
def _gain_solve(xs, xi, pi, a, cs, rs, b, mi, gb, sml, ktl):
    """The gain of eq. (21) for X = xs[xi] and measurement type mi (b > 0 rows):
    gb[0] = C X, gb[1] = C X A', ktl[mi] = K' = (C X C' + pi R)^-1 C X A' (pi -> 1 where
    pi = 0: then X = 0 and K = 0). False if C X C' + pi R is singular.

    Index-based, without array views or helper calls: every array argument of a compiled
    call costs two atomic reference-count updates, which dominated these tiny products."""
    n = a.shape[0]
    sm, kt = carve(sml, mi, b, b), carve(ktl, mi, b, n)
    pis = pi if pi > 0.0 else 1.0
    for i in range(b):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += cs[mi, i, t] * xs[xi, t, j]
            gb[0, i, j] = acc
    for i in range(b):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += gb[0, i, t] * a[j, t]
            gb[1, i, j] = acc
            kt[i, j] = acc
        for j in range(b):
            acc = 0.0
            for t in range(n):
                acc += gb[0, i, t] * cs[mi, j, t]
            sm[i, j] = acc + pis * rs[mi, i, j]
    return lu_solve(sm, kt)


@njit(**_INNER)
def linearise(xs, xi, pi, a, w, cs, rs, b, mi, gb, sml, ktl, phis, noises, oi):
    """At the gain optimal for (X = xs[xi], pi) and measurement type mi: phis[oi] = A - K C
    and noises[oi] = W + K R K' (b = 0, no measurement: A and W). False if singular."""
    n = a.shape[0]
    if b == 0:
        for i in range(n):
            for j in range(n):
                phis[oi, i, j] = a[i, j]
                noises[oi, i, j] = w[i, j]
        return True
    if not _gain_solve(xs, xi, pi, a, cs, rs, b, mi, gb, sml, ktl):
        return False
    kt = carve(ktl, mi, b, n)
    for i in range(n):
        for j in range(n):
            acc = a[i, j]
            for t in range(b):
                acc -= kt[t, i] * cs[mi, t, j]
            phis[oi, i, j] = acc
    for s_ in range(b):  # R K' into gb[0]
        for j in range(n):
            acc = 0.0
            for t in range(b):
                acc += rs[mi, s_, t] * kt[t, j]
            gb[0, s_, j] = acc
    for i in range(n):
        for j in range(n):
            acc = w[i, j]
            for s_ in range(b):
                acc += kt[s_, i] * gb[0, s_, j]
            noises[oi, i, j] = acc
    return True


@njit(**_INNER)
def _h(xs, xi, pi, a, w, cs, rs, b, mi, gb, sml, ktl, out, oi):
    """out[oi] = h(X, pi) for X = xs[xi]: A X A' + pi W - A X C' (C X C' + pi R)^-1 C X A'
    (perspective of eq. 21), symmetrised; False if the innovation covariance is singular.
    gb[2] is a buffer."""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += a[i, k] * xs[xi, k, j]
            gb[2, i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = pi * w[i, j]
            for k in range(n):
                acc += gb[2, i, k] * a[j, k]
            out[oi, i, j] = acc
    if b > 0:
        if not _gain_solve(xs, xi, pi, a, cs, rs, b, mi, gb, sml, ktl):
            return False
        kt = carve(ktl, mi, b, n)
        for u in range(n):
            for v in range(n):
                acc = 0.0
                for t in range(b):
                    acc += kt[t, u] * gb[1, t, v]
                out[oi, u, v] -= acc
    for u in range(n):
        for v in range(u):
            val = 0.5 * (out[oi, u, v] + out[oi, v, u])
            out[oi, u, v] = val
            out[oi, v, u] = val
    return True


@njit(**_INNER)
def _apply(y, new, ctx):
    """new = F(y): one value iteration of eq. (22) as a sum of terms, y and new (u, n, n);
    ctx of :func:`solve_points`. hs (u * types + 1, n, n) caches h per (source,
    measurement), its last slot a buffer; done (u * types,) flags (the slots' flags). False
    if an innovation covariance is singular."""
    (pis, coef, _, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, _, ads, sds, _, _, _, _, gb,
     sml, ktl, _, done, mb, _, hs, _, _) = ctx
    zero3(new)
    n = y.shape[1]
    nt = bs.shape[0]
    hb = hs.shape[0] - 1
    for e in range(done.shape[0]):
        done[e] = False
    for t in range(tgt.shape[0]):
        j = tgt[t]
        mi = meas[j]
        if direct(t, dix, nsrc):
            cf = coef[t, 0]
            if cf == 0.0:
                continue
            u = srcs[t, 0]
            oi = u * nt + mi
            if not done[oi]:
                if not _h(y, u, pis[u], a, w, cs, rs, bs[mi], mi, gb, sml, ktl, hs, oi):
                    return False
                done[oi] = True
        else:
            cf = 1.0
            oi = hb
            pit = term_weight(t, pis, coef, srcs, nsrc)
            term_input(t, y, pit, coef, srcs, nsrc, dix, ads, sds, mb)
            if not _h(mb, 0, pit, a, w, cs, rs, bs[mi], mi, gb, sml, ktl, hs, oi):
                return False
        for u_ in range(n):
            for v in range(n):
                new[j, u_, v] += cf * hs[oi, u_, v]
    return True


@njit(**_INLINE)
def _trace(y, ctx):
    """J = tr(sum of every mode's Y): the unknowns plus the folded wait modes."""
    pis, ent, grams, stot = ctx[0], ctx[2], ctx[16], ctx[17]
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


@njit(**_INLINE)
def _certified(z, ctx):
    """Every recurrent Y_u > margin * pi_u * lambda_min(W) (:mod:`.fixed_point`)."""
    pis, l, margin, lam_w = ctx[0], ctx[25][3], ctx[28], ctx[29]
    for u in range(z.shape[0]):
        if pis[u] > 0.0 and not posdef_above(z[u], margin * pis[u] * lam_w, l):
            return False
    return True


@njit(**_INNER)
def vech_op(phis, oi, ops, iu0, iu1):
    """ops[oi] = the matrix (s, s) of Y -> Phi Y Phi' on vech(Y), Phi = phis[oi]."""
    s = iu0.shape[0]
    for a_ in range(s):
        i, k = iu0[a_], iu1[a_]
        for b_ in range(s):
            j, l = iu0[b_], iu1[b_]
            val = phis[oi, i, j] * phis[oi, k, l]
            if j != l:
                val += phis[oi, i, l] * phis[oi, k, j]
            ops[oi, a_, b_] = val


@njit(**_INLINE)
def _sub_block(lhs, row0, col0, ops, oi, wt):
    """lhs[row0:, col0:] -= wt * ops[oi], in place."""
    s = ops.shape[1]
    for a_ in range(s):
        for b_ in range(s):
            lhs[row0 + a_, col0 + b_] -= wt * ops[oi, a_, b_]


@njit(**_INLINE)
def _add_const(const, j, wt, noises, oi):
    """const[j] += wt * noises[oi]."""
    n = const.shape[1]
    for u in range(n):
        for v in range(n):
            const[j, u, v] += wt * noises[oi, u, v]


@njit(**_INNER)
def _solve_linear(lhs, const, pis, zt, aop, iu0, iu1, out):
    """Solve the evaluation's linear system (lhs without its identity, constants const)
    for the recurrent unknowns; the solution into out (transient ones: 0 exactly).

    Transient modes are left out of the system (Y = 0 there, so their columns vanish).
    A recurrent mode z without a gain (:func:`securetrack_cli.bound.general.gainless`) has rows
    y_z = sum_u c_uz Aop y_u + r_z (c_uz: cmat, the coefficients of its direct terms), so
    it is eliminated first: with L_ZZ = I - [c_z'z Aop] and, cached while C_ZZ is unchanged
    (along a grid line it often is), Inv = L_ZZ^-1 and IA = Inv (I (x) Aop),
    y_Z = Inv r_Z + sum_k sum_z c_kz IA[:, z] y_k, and the other unknowns solve their Schur
    complement L_KK + sum_z c_kz (L_KZ IA)[:, z]: one LU of nk s unknowns instead of nu s.
    When every unknown is recurrent and none is eliminated the LU runs on lhs itself, in
    place (no copy). False if singular or not finite."""
    kidx, zidx, cmat, reds, rreds, lzzs, izzs, ccache, zprev, uu, vz, ck, kb, zb, _, runs = zt
    s = iu0.shape[0]
    nk = 0
    for i in range(kidx.shape[0]):
        if pis[kidx[i]] > 0.0:
            kb[nk] = kidx[i]
            nk += 1
    nz = 0
    for i in range(zidx.shape[0]):
        if pis[zidx[i]] > 0.0:
            zb[nz] = zidx[i]
            nz += 1
    for u in range(out.shape[0]):
        if not pis[u] > 0.0:
            for i in range(out.shape[1]):
                for j in range(out.shape[2]):
                    out[u, i, j] = 0.0
    nzs = nz * s
    lzz, izz = carve(lzzs, nz, nzs, nzs), carve(izzs, nz, nzs, 2 * nzs)
    if nz > 0:
        same = zprev[0] == nz
        for a_ in range(nz):
            if zprev[1 + a_] != zb[a_]:
                same = False
            zprev[1 + a_] = zb[a_]
            for b_ in range(nz):  # row a_ of C_ZZ: the coefficients of y_{z_b} in y_{z_a}
                c = cmat[zb[b_], zb[a_]]
                if c != ccache[a_, b_]:
                    same = False
                ccache[a_, b_] = c
        if not same:
            zprev[0] = -1
            for r in range(nzs):
                for c in range(nzs):
                    lzz[r, c] = (1.0 if r == c else 0.0) \
                        - ccache[r // s, c // s] * aop[r % s, c % s]
                    izz[r, c] = 1.0 if r == c else 0.0
                    izz[r, nzs + c] = aop[r % s, c % s] if r // s == c // s else 0.0
            if not lu_solve(lzz, izz):
                return False
            zprev[0] = nz
        for i in range(nk):
            for a_ in range(nz):
                ck[i, a_] = cmat[kb[i], zb[a_]]
        for a_ in range(nz):  # vz = Inv r_Z
            for e in range(s):
                acc = 0.0
                for b_ in range(nz):
                    for f in range(s):
                        acc += izz[a_ * s + e, b_ * s + f] * const[zb[b_], iu0[f], iu1[f]]
                vz[a_ * s + e, 0] = acc
    red, rred = carve(reds, nk, nk * s, nk * s), carve(rreds, nk, nk * s, 1)
    if nk == out.shape[0]:  # every unknown recurrent and none eliminated: lhs is the system
        red = lhs
        for r in range(nk * s):
            rred[r, 0] = const[r // s, iu0[r % s], iu1[r % s]]
            lhs[r, r] += 1.0
    else:
        for i in range(nk):
            k = kb[i]
            for e in range(s):
                ri = i * s + e
                row = k * s + e
                acc = const[k, iu0[e], iu1[e]]
                for col in range(nzs):
                    uu[ri, col] = 0.0
                for a_ in range(nz):  # U row = L_KZ row @ IA; rhs = r_k - L_KZ row @ vz
                    zc = zb[a_] * s
                    for f in range(s):
                        v = lhs[row, zc + f]
                        if v != 0.0:
                            acc -= v * vz[a_ * s + f, 0]
                            for col in range(nzs):
                                uu[ri, col] += v * izz[a_ * s + f, nzs + col]
                rred[ri, 0] = acc
                for j2 in range(nk):
                    kc = kb[j2] * s
                    for f in range(s):
                        red[ri, j2 * s + f] = lhs[row, kc + f]
                    for a_ in range(nz):
                        c = ck[j2, a_]
                        if c != 0.0:
                            for f in range(s):
                                red[ri, j2 * s + f] += c * uu[ri, a_ * s + f]
                red[ri, ri] += 1.0
    if not lu_solve_sparse(red, rred, runs):
        return False
    for i in range(nk):
        for e in range(s):
            val = rred[i * s + e, 0]
            if not math.isfinite(val):
                return False
            out[kb[i], iu0[e], iu1[e]] = val
            out[kb[i], iu1[e], iu0[e]] = val
    for a_ in range(nz):  # y_z = vz + sum_k sum_b c_{k z_b} IA[z_a, z_b] y_k
        for e in range(s):
            acc = vz[a_ * s + e, 0]
            r = a_ * s + e
            for i in range(nk):
                for b_ in range(nz):
                    c = ck[i, b_]
                    if c != 0.0:
                        for f in range(s):
                            acc += c * izz[r, nzs + b_ * s + f] * rred[i * s + f, 0]
            if not math.isfinite(acc):
                return False
            out[zb[a_], iu0[e], iu1[e]] = acc
            out[zb[a_], iu1[e], iu0[e]] = acc
    return True


@njit(**_INNER)
def _evaluate(y, out, ctx):
    """Policy evaluation at the gains optimal for y: eq. (22) is then linear in vech(Y_u);
    solved into out (u, n, n). False if singular or not finite (certify with
    :func:`_certified`). ev = (lhs, const, phis, noises, ops): the linear system and
    per (source or folded wait mode, type) the closed loop, its noise and its vech
    operator (folded wait modes after the u * types sources); ops[-1] holds the open
    loop's operator (set by :func:`solve_points`). flags: done per slot. zt: the
    unknowns that measure nothing, eliminated first (:func:`_solve_linear`)."""
    (pis, coef, _, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, _, _, iu0, iu1,
     gb, sml, ktl, ev, flags, mb, zt, _, _, _) = ctx
    lhs, const, phis, noises, ops = ev
    nu, n = y.shape[0], y.shape[1]
    nt = bs.shape[0]
    s = iu0.shape[0]
    a_slot = ops.shape[0] - 1
    cmat, gainless = zt[2], zt[14]
    zero2(lhs)
    zero3(const)
    zero2(cmat)
    for e in range(flags.shape[0]):
        flags[e] = False
    for t in range(tgt.shape[0]):
        j = tgt[t]
        mi = meas[j]
        b = bs[mi]
        if not pis[j] > 0.0:
            continue  # a transient target: Y_j = 0, its rows are not solved for
        if direct(t, dix, nsrc):
            cf = coef[t, 0]
            u = srcs[t, 0]
            if cf == 0.0 or not pis[u] > 0.0:
                continue  # (a transient source: Y_u = 0, its columns vanish)
            oi = u * nt + mi
            if not flags[oi]:
                if not linearise(y, u, pis[u], a, w, cs, rs, b, mi, gb, sml, ktl, phis,
                                  noises, oi):
                    return False
                if b > 0:
                    vech_op(phis, oi, ops, iu0, iu1)
                flags[oi] = True
            if gainless[j]:  # a row of an eliminated unknown: its coefficients
                cmat[u, j] += cf
            else:
                _sub_block(lhs, j * s, u * s, ops, oi if b > 0 else a_slot, cf)
            _add_const(const, j, cf * pis[u], noises, oi)
            continue
        pit = term_weight(t, pis, coef, srcs, nsrc)
        if pit == 0.0:
            continue  # a transient input: X = 0 exactly
        oi = (nu + grp[t]) * nt + mi
        if not flags[oi]:  # terms from one folded wait mode share the gain
            term_input(t, y, pit, coef, srcs, nsrc, dix, ads, sds, mb)
            if not linearise(mb, 0, pit, a, w, cs, rs, b, mi, gb, sml, ktl, phis, noises, oi):
                return False
            d = dix[t]
            # noise += Phi S_d Phi'; the operator acts through Phi A^d
            for u in range(n):
                for v in range(n):
                    acc = 0.0
                    acc2 = 0.0
                    for k in range(n):
                        acc += phis[oi, u, k] * sds[d, k, v]
                        acc2 += phis[oi, u, k] * ads[d, k, v]
                    mb[1, u, v] = acc
                    mb[2, u, v] = acc2
            for u in range(n):
                for v in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += mb[1, u, k] * phis[oi, v, k]
                    noises[oi, u, v] += acc
            for u in range(n):
                for v in range(n):
                    phis[oi, u, v] = mb[2, u, v]
            vech_op(phis, oi, ops, iu0, iu1)
            flags[oi] = True
        for kk in range(nsrc[t]):
            cf = coef[t, kk]
            if cf != 0.0:
                _sub_block(lhs, j * s, srcs[t, kk] * s, ops, oi, cf)
        _add_const(const, j, pit, noises, oi)
    return _solve_linear(lhs, const, pis, zt, ops[a_slot], iu0, iu1, out)


#: The fixed-point skeleton on these maps (:mod:`.fixed_point`).
_solve_point, _push = fixed_point.build(LEAN, _evaluate, _apply, _trace, _certified)


@njit(**PLAIN)
def solve_points(a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot,
                 coef_all, pis_all, ent_all, valid, pos, tol, max_iter, limit, margin, lam_w,
                 iu0, iu1, gainless, zs, stored, hist, hpos, count):
    """J_est of one block at every point (visited in order, warm started), shape (K,).

    Per point: coef_all[i] (T, S) term coefficients, pis_all[i] (u,) stationary
    probabilities of the unknowns (transient ones exactly 0), ent_all[i] (nk, u) the flow
    into each folded wait chain; valid[i] False gives NaN; pos[i] the point's coordinates
    (its policy); gainless[u] True for the unknowns solved by elimination (they measure
    nothing and every term into them is direct: :func:`_solve_linear`). Each point by the
    fixed-point skeleton (:mod:`.fixed_point`: warm started from the last solutions,
    extrapolated along equally spaced points). The maps read ctx = (pis, coef, ent, a, w,
    cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot, iu0, iu1, gb, sml,
    ktl, ev, flags, mb, zt, hs, margin, lam_w). Unless zs (K, u, n, n) has no rows, it
    receives each finite point's solution and stored (K,) whether it did (for the
    derivatives of :func:`~securetrack_cli.bound.kernels.general_adjoint.adjoint_points`).
    hist (3, u, n, n), hpos (3, N * N) and count (1,) hold the last count[0] certified
    solutions and their positions, newest first (count[0] = 0: a fresh start; one caller
    that keeps them across calls at one (D, alpha) warm-starts each call from the last).
    """
    nu, n = meas.shape[0], a.shape[0]
    nt = bs.shape[0]
    s = iu0.shape[0]
    npts = coef_all.shape[0]
    bmax = cs.shape[1]
    sml, ktl = gain_buffers(bs, n)  # C X C' + pi R and K' per type
    gb = np.zeros((3, max(bmax, n), n))
    ng = 0
    for t in range(grp.shape[0]):
        ng = max(ng, grp[t] + 1)
    slots = (nu + ng) * nt  # per (source, type), then per (folded wait mode, type)
    ev = (np.zeros((nu * s, nu * s)), np.zeros((nu, n, n)),
          np.zeros((slots, n, n)), np.zeros((slots, n, n)), np.zeros((slots + 1, s, s)))
    mb = np.zeros((4, n, n))
    for i in range(n):
        for k in range(n):
            mb[0, i, k] = a[i, k]
    vech_op(mb, 0, ev[4], iu0, iu1)  # the open loop's operator, into the last slot
    for i in range(s):
        for k in range(s):
            ev[4][slots, i, k] = ev[4][0, i, k]
    flags = np.zeros(slots, dtype=np.bool_)
    hs = np.zeros((nu * nt + 1, n, n))
    nz = 0
    for u in range(nu):
        if gainless[u]:
            nz += 1
    nk = nu - nz
    kidx = np.zeros(nk, dtype=np.int64)
    zidx = np.zeros(nz, dtype=np.int64)
    ik = 0
    iz = 0
    for u in range(nu):
        if gainless[u]:
            zidx[iz] = u
            iz += 1
        else:
            kidx[ik] = u
            ik += 1
    mk, mz = np.arange(nk + 1) * s, np.arange(nz + 1) * s  # systems of m unknowns, m s rows
    zt = (kidx, zidx, np.zeros((nu, nu)), stacked(mk * mk), stacked(mk),
          stacked(mz * mz), stacked(2 * mz * mz), np.zeros((nz, nz)),
          np.full(nz + 1, -1, dtype=np.int64), np.zeros((nk * s, nz * s)),
          np.zeros((nz * s, 1)), np.zeros((nk, nz)), np.zeros(nk, dtype=np.int64),
          np.zeros(nz, dtype=np.int64), gainless, np.zeros((3, nk * s), dtype=np.int64))
    vi = np.zeros((5, nu, n, n))
    out = np.empty(npts)
    count[0] = _solve_all(a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams,
                          stot, coef_all, pis_all, ent_all, valid, pos, tol, max_iter, limit,
                          margin, lam_w, iu0, iu1, zs, stored, hist, hpos, int(count[0]), gb,
                          sml, ktl, ev, flags, mb, zt, hs, vi, out)
    return out


@njit(**_INNER)
def _solve_all(a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot,
               coef_all, pis_all, ent_all, valid, pos, tol, max_iter, limit, margin, lam_w,
               iu0, iu1, zs, stored, hist, hpos, n_hist, gb, sml, ktl, ev, flags, mb, zt, hs,
               vi, out):
    """The point loop of :func:`solve_points` on its buffers (vi (5, u, n, n): warm, z,
    znew, y, ynew), J into out (K,); returns the history's count. Allocates nothing."""
    nu = meas.shape[0]
    npts = coef_all.shape[0]
    warm, z, znew, y, ynew = vi[0], vi[1], vi[2], vi[3], vi[4]
    want = zs.shape[0] > 0
    for idx in range(npts):
        if want:
            stored[idx] = False
        if not valid[idx]:
            n_hist = 0
            out[idx] = np.nan
            continue
        coef, pis, ent = coef_all[idx], pis_all[idx], ent_all[idx]
        ctx = (pis, coef, ent, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds,
               grams, stot, iu0, iu1, gb, sml, ktl, ev, flags, mb, zt, hs, margin, lam_w)
        measures = False
        for u in range(nu):
            if pis[u] > 0.0 and bs[meas[u]] > 0:
                measures = True
        if not measures:  # eq. (22) is linear: one evaluation decides it
            zero3(y)
            ok = _evaluate(y, z, ctx) and _certified(z, ctx)
            jz = _trace(z, ctx) if ok else np.inf
            # A not stable and no measurement: the Stein system is singular, and a solve
            # can still return a huge "certified" matrix (e.g. 4.6e73): that is divergence
            out[idx] = jz if jz <= limit else np.inf
            n_hist = 0
        else:
            result, n_hist = _solve_point(ctx, hist, hpos, n_hist, pos[idx], warm, z, znew,
                                          y, ynew, tol, max_iter, limit, True)
            out[idx] = result if result <= limit else np.inf
        if want and math.isfinite(out[idx]):
            copy3(zs[idx], z)
            stored[idx] = True
    return n_hist
