"""Compiled helpers shared by the bound's kernels: small in-place array loops, a dense LU
solve, a Cholesky test of positive definiteness and the stopping rule of policy iteration.

One compiled copy, with :data:`~.flags.FAST`, called by both kernels (why: :mod:`.flags`):
no allocation, no reference counting (the caller holds every array).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .flags import FAST, inline, inner

_INNER = inner(FAST)
_INLINE = inline(FAST)


@njit(**_INNER)
def zero2(x):
    """x[:] = 0 for a 2-D array (a loop: numpy's slice assignment is one more compiled
    overload per array type; the kernel keeps to plain loops to compile fast)."""
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            x[i, j] = 0.0


@njit(**_INNER)
def copy3(dst, src):
    """dst[:] = src for (k, n, n) arrays."""
    for k in range(dst.shape[0]):
        for i in range(dst.shape[1]):
            for j in range(dst.shape[2]):
                dst[k, i, j] = src[k, i, j]


@njit(**_INNER)
def zero3(x):
    for k in range(x.shape[0]):
        for i in range(x.shape[1]):
            for j in range(x.shape[2]):
                x[k, i, j] = 0.0


@njit(**_INLINE)
def swap_rows(m, v, a, b):
    """Rows a < b of m (from column a on: left of it both are eliminated) and of v,
    exchanged (a pivot of :func:`lu_solve`)."""
    for j in range(a, m.shape[1]):
        tmp = m[a, j]
        m[a, j] = m[b, j]
        m[b, j] = tmp
    for j in range(v.shape[1]):
        tmp = v[a, j]
        v[a, j] = v[b, j]
        v[b, j] = tmp


@njit(**_INLINE)
def back_substitute(m, v):
    """v = U^-1 v, U the upper triangle of m (the end of :func:`lu_solve`)."""
    k, nr = v.shape
    for col in range(k - 1, -1, -1):
        inv = 1.0 / m[col, col]
        for t in range(nr):
            acc = v[col, t]
            for j in range(col + 1, k):
                acc -= m[col, j] * v[j, t]
            v[col, t] = acc * inv


@njit(**_INNER)
def lu_solve(m, v):
    """Solve m x = v by Gaussian elimination with partial pivoting, in place: m (k, k) is
    destroyed, v (k, r) receives x. False if m is singular or not finite."""
    k, nr = v.shape
    for col in range(k):
        piv = col
        best = abs(m[col, col])
        for r in range(col + 1, k):
            if abs(m[r, col]) > best:
                best = abs(m[r, col])
                piv = r
        if not (best > 0.0) or not math.isfinite(best):
            return False
        if piv != col:
            swap_rows(m, v, col, piv)
        inv = 1.0 / m[col, col]
        for r in range(col + 1, k):
            f = m[r, col] * inv
            if f != 0.0:
                for j in range(col + 1, k):
                    m[r, j] -= f * m[col, j]
                for j in range(nr):
                    v[r, j] -= f * v[col, j]
    back_substitute(m, v)
    return True


#: Zero gaps up to this length inside a pivot row are swept with their neighbours
#: (:func:`lu_solve_sparse`): one contiguous loop costs less than two short ones.
RUN_GAP = 4


@njit(**_INNER)
def lu_solve_sparse(m, v, work):
    """:func:`lu_solve` for a sparse m: the same arithmetic in the same order, so the
    same numbers bit for bit, without the work an exact zero makes: a row whose first
    nonzero entry lies right of the pivot column is neither read for the pivot nor
    updated (m is row-major, so reading a column costs a cache line per row), and each
    row update sweeps only the runs of the pivot row's nonzero entries. For the
    block-sparse systems of the general kernel (a mode's row has blocks only for its
    predecessors) ~3x fewer operations at 14 modes. work (3, k) int64 is a buffer (the
    runs, and each row's first possibly nonzero column). False as :func:`lu_solve`."""
    k, nr = v.shape
    first = work[2]
    for r in range(k):
        j = 0
        while j < k and m[r, j] == 0.0:
            j += 1
        first[r] = j
    for col in range(k):
        piv = col
        best = abs(m[col, col]) if first[col] <= col else 0.0
        for r in range(col + 1, k):
            if first[r] <= col:
                x = abs(m[r, col])
                if x > best:
                    best = x
                    piv = r
        if not (best > 0.0) or not math.isfinite(best):
            return False
        if piv != col:
            swap_rows(m, v, col, piv)
            tmp_i = first[col]
            first[col] = first[piv]
            first[piv] = tmp_i
        n_runs = 0
        for j in range(col + 1, k):
            if m[col, j] != 0.0:
                if n_runs > 0 and j - work[1, n_runs - 1] <= RUN_GAP:
                    work[1, n_runs - 1] = j + 1
                else:
                    work[0, n_runs] = j
                    work[1, n_runs] = j + 1
                    n_runs += 1
        inv = 1.0 / m[col, col]
        for r in range(col + 1, k):
            if first[r] > col:
                continue  # m[r, col] is 0: nothing to do, nothing read
            f = m[r, col] * inv
            if f != 0.0:
                if math.isfinite(f):
                    for e in range(n_runs):
                        for j in range(work[0, e], work[1, e]):
                            m[r, j] -= f * m[col, j]
                else:  # inf * 0 is NaN: the zeros count too, as in lu_solve
                    for j in range(col + 1, k):
                        m[r, j] -= f * m[col, j]
                for j in range(nr):
                    v[r, j] -= f * v[col, j]
                first[r] = col + 1
            else:
                j = col + 1
                while j < k and m[r, j] == 0.0:
                    j += 1
                first[r] = j
    back_substitute(m, v)
    return True


@njit(**_INNER)
def posdef_above(x, delta, l):
    """True iff lambda_min(x) > delta (Cholesky of x - delta I into the buffer l)."""
    n = x.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = x[i, j] - (delta if i == j else 0.0)
            for t in range(j):
                s -= l[i, t] * l[j, t]
            if i == j:
                if not (s > 0.0):
                    return False
                l[i, i] = math.sqrt(s)
            else:
                l[i, j] = s / l[j, j]
    return True


@njit(**_INNER)
def newton_step(j, jnew, r_prev, tol):
    """The stopping rule of policy iteration (both kernels): a step took J from j to jnew,
    the previous step's relative decrement was r_prev. (state, r): state 0 = failed (not
    finite, or J grew), 1 = go on, 2 = converged; r = this step's relative decrement.

    Converged when r <= tol, or earlier when the quadratic regime is evident: the last two
    steps satisfy r_prev <= 1e-2 and r <= 100 r_prev^2, so the next decrement, about
    100 r^2, is below tol / 10. (A step from far away can be small by luck; the two-step
    test does not trust a single small step.)"""
    if not math.isfinite(jnew) or jnew > j * (1 + 1e-8):
        return 0, np.inf
    r = abs(j - jnew) / abs(jnew)
    done = r <= tol
    if not done and r_prev <= 1e-2 and r <= 100.0 * r_prev * r_prev:
        done = 100.0 * r * r <= 0.1 * tol
    return (2 if done else 1), r
