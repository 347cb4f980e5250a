"""Compiled per-point solver of eq. (22) for one decoupled block (numba, cached on disk).

Why compiled: each point is a coupled fixed point on a handful of 4 x 4 or 2 x 2
matrices; numpy's per-call overhead on such tiny arrays dominated the batched version
(about 4 s per 101 x 101 slice) while the arithmetic is a few microseconds per point.
``cache=True`` stores the machine code beside this file, so only the first run on a
machine pays the compile time (see :func:`warmup`).

The algorithm is the one described in :mod:`securetrack_cli.bound`: folded unknowns
(Y_1, Y_2, Y_m); certified policy iteration (Newton) started from the previous point's
solution (points are visited in order, so along a grid line the neighbour's gains are
almost optimal), else from value iteration at iterations 1, 2, 3, 4, 6, 9, ...; value
iteration accepted when it converges on its own; +inf on divergence.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_MAX_NEWTON = 60


@njit(cache=True)
def _mm(x, y):
    """x @ y by plain loops: for 2 x 2 to 12 x 12 blocks this beats a BLAS call."""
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


@njit(cache=True)
def _mm_t(x, z):
    """x @ z' by plain loops (no transposed views: one compiled layout only)."""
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


@njit(cache=True)
def _transpose(x):
    n, m = x.shape
    out = np.empty((m, n))
    for i in range(n):
        for j in range(m):
            out[j, i] = x[i, j]
    return out


@njit(cache=True)
def _mmt(x, y, z):
    """x @ y @ z'."""
    return _mm_t(_mm(x, y), z)


@njit(cache=True)
def _gain(y, pi, a, c, r):
    """K = A Y C' (C Y C' + pi R)^-1 (pi -> 1 where pi = 0: then Y = 0 and K = 0)."""
    cy = _mm(c, y)
    return _gain_from(_mm_t(cy, c), _mm_t(cy, a), pi, r)


@njit(cache=True)
def _solve(m, v):
    """Solve m x = v (v is (k, r)) by Gaussian elimination with partial pivoting: (x, ok)."""
    m = m.copy()
    v = v.copy()
    k, nr = v.shape
    for col in range(k):
        piv = col
        best = abs(m[col, col])
        for r in range(col + 1, k):
            if abs(m[r, col]) > best:
                best = abs(m[r, col])
                piv = r
        if not (best > 0.0) or not np.isfinite(best):
            return v, False
        if piv != col:
            for j in range(k):
                tmp = m[col, j]
                m[col, j] = m[piv, j]
                m[piv, j] = tmp
            for j in range(nr):
                tmp = v[col, j]
                v[col, j] = v[piv, j]
                v[piv, j] = tmp
        inv = 1.0 / m[col, col]
        for r in range(col + 1, k):
            f = m[r, col] * inv
            if f != 0.0:
                for j in range(col, k):
                    m[r, j] -= f * m[col, j]
                for j in range(nr):
                    v[r, j] -= f * v[col, j]
    for col in range(k - 1, -1, -1):
        for j in range(col + 1, k):
            for t in range(nr):
                v[col, t] -= m[col, j] * v[j, t]
        for t in range(nr):
            v[col, t] = v[col, t] / m[col, col]
    return v, True


@njit(cache=True)
def _posdef_above(x, delta):
    """True iff lambda_min(x) > delta (Cholesky of x - delta I succeeds)."""
    n = x.shape[0]
    l = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = x[i, j] - (delta if i == j else 0.0)
            for t in range(j):
                s -= l[i, t] * l[j, t]
            if i == j:
                if not (s > 0.0):
                    return False
                l[i, i] = np.sqrt(s)
            else:
                l[i, j] = s / l[j, j]
    return True


@njit(cache=True)
def _h(y, pi, a, w, c, r):
    """h(Y, pi) = A Y A' + pi W - A Y C' (C Y C' + pi R)^-1 C Y A' (perspective of eq. 21)."""
    out = _mmt(a, y, a) + pi * w
    if c.shape[0] > 0:
        k = _gain(y, pi, a, c, r)
        out = out - _mm(k, _mmt(c, y, a))
    return 0.5 * (out + _transpose(out))


@njit(cache=True)
def _weights(p, q, alpha):
    w1 = np.array([(1 - p) * (1 - alpha), (1 - p) * (1 - alpha), q * (1 - alpha)])
    w2 = np.array([(1 - p) * alpha, (1 - p) * alpha, q * alpha])
    wm = np.array([p, p, 1 - q])
    return w1, w2, wm


@njit(cache=True)
def _m_matrix(y, p, q):
    return p * (y[0] + y[1]) + (1 - q) * y[2]


@njit(cache=True)
def _apply(y, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd):
    """F(Y) of the folded eq. (22), y (3, n, n)."""
    w1, w2, wm = _weights(p, q, alpha)
    new = np.zeros_like(y)
    for i in range(3):
        new[0] += w1[i] * _h(y[i], pis[i], a, w, c, v1)
        new[1] += w2[i] * _mmt(a, y[i], a)
    new[1] += pis[1] * w
    if wait == 0:
        for i in range(3):
            new[2] += wm[i] * _h(y[i], pis[i], a, w, c, v2)
    else:
        pre = _mmt(ad, _m_matrix(y, p, q), ad) + pis[2] * sd
        new[2] = _h(pre, pis[2], a, w, c, v2)
    return new


@njit(cache=True)
def _trace(y, p, q, wait, pic, gram, s_total):
    """J = tr(sum over all m modes): the folded three plus the D wait modes."""
    j = 0.0
    for i in range(3):
        j += np.trace(y[i])
    if wait > 0:
        j += np.sum(gram * _m_matrix(y, p, q)) + pic * s_total
    return j


@njit(cache=True)
def _lu_solve_inplace(m, v):
    """Solve m x = v for a vector v by partial pivoting, destroying m; x is left in v."""
    k = m.shape[0]
    for col in range(k):
        piv = col
        best = abs(m[col, col])
        for r in range(col + 1, k):
            if abs(m[r, col]) > best:
                best = abs(m[r, col])
                piv = r
        if not (best > 0.0) or not np.isfinite(best):
            return False
        if piv != col:
            for j in range(col, k):
                tmp = m[col, j]
                m[col, j] = m[piv, j]
                m[piv, j] = tmp
            tmp = v[col]
            v[col] = v[piv]
            v[piv] = tmp
        inv = 1.0 / m[col, col]
        for r in range(col + 1, k):
            f = m[r, col] * inv
            if f != 0.0:
                for j in range(col + 1, k):
                    m[r, j] -= f * m[col, j]
                v[r] -= f * v[col]
    for col in range(k - 1, -1, -1):
        acc = v[col]
        for j in range(col + 1, k):
            acc -= m[col, j] * v[j]
        v[col] = acc / m[col, col]
    return True


@njit(cache=True)
def _gain_from(cyc, cya, pi, r):
    """K from the products C Y C' and C Y A' (shared by the GPS and camera gains)."""
    pis = pi if pi > 0.0 else 1.0
    x, ok = _solve(cyc + pis * r, cya)
    return _transpose(x)


@njit(cache=True)
def _put_vech_op(t, row0, col0, phi, wt, iu0, iu1):
    """t[row0 + a, col0 + b] -= wt * (matrix of Y -> Phi Y Phi' on vech), in place."""
    s = iu0.shape[0]
    for a_ in range(s):
        i, k = iu0[a_], iu1[a_]
        for b_ in range(s):
            j, l = iu0[b_], iu1[b_]
            val = phi[i, j] * phi[k, l]
            if j != l:
                val += phi[i, l] * phi[k, j]
            t[row0 + a_, col0 + b_] -= wt * val


@njit(cache=True)
def _add_noise(const, wt, w, k, r):
    """const += wt * (W + K R K'), in place."""
    n, b = k.shape
    kr = _mm(k, r)
    for i in range(n):
        for j in range(n):
            acc = w[i, j]
            for t in range(b):
                acc += kr[i, t] * k[j, t]
            const[i, j] += wt * acc


@njit(cache=True)
def _evaluate(y, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd, iu0, iu1, check,
              margin, lam_w):
    """Policy evaluation at the gains optimal for Y: the linear eq. (22). (Z, ok).

    Builds (I - T) z = rhs on vech(Y_1), vech(Y_2), vech(Y_m) directly (few temporaries:
    for 2 x 2 and 4 x 4 blocks allocation, not arithmetic, was the cost).
    """
    n = a.shape[0]
    s = iu0.shape[0]
    w1, w2, wm = _weights(p, q, alpha)
    lhs = np.zeros((3 * s, 3 * s))
    rhs = np.zeros(3 * s)
    const1 = np.zeros((n, n))
    constm = np.zeros((n, n))
    for i in range(3):
        cy = _mm(c, y[i])
        cyc = _mm_t(cy, c)
        cya = _mm_t(cy, a)
        k = _gain_from(cyc, cya, pis[i], v1)
        _put_vech_op(lhs, 0, i * s, a - _mm(k, c), w1[i], iu0, iu1)
        _add_noise(const1, w1[i] * pis[i], w, k, v1)
        _put_vech_op(lhs, s, i * s, a, w2[i], iu0, iu1)
        if wait == 0:
            k = _gain_from(cyc, cya, pis[i], v2)
            _put_vech_op(lhs, 2 * s, i * s, a - _mm(k, c), wm[i], iu0, iu1)
            _add_noise(constm, wm[i] * pis[i], w, k, v2)
    if wait > 0:
        pre = _mmt(ad, _m_matrix(y, p, q), ad) + pis[2] * sd
        cy = _mm(c, pre)
        k = _gain_from(_mm_t(cy, c), _mm_t(cy, a), pis[2], v2)
        phi = a - _mm(k, c)
        psi = _mm(phi, ad)
        for i in range(3):
            _put_vech_op(lhs, 2 * s, i * s, psi, wm[i], iu0, iu1)
        constm = _mmt(phi, sd, phi)
        _add_noise(constm, 1.0, w, k, v2)
        constm *= pis[2]
    for e in range(s):
        rhs[e] = const1[iu0[e], iu1[e]]
        rhs[s + e] = pis[1] * w[iu0[e], iu1[e]]
        rhs[2 * s + e] = constm[iu0[e], iu1[e]]
    for j in range(3):
        if pis[j] == 0.0:  # transient mode: Y_j = 0 exactly
            lhs[j * s:(j + 1) * s, :] = 0.0
            rhs[j * s:(j + 1) * s] = 0.0
    for e in range(3 * s):
        lhs[e, e] += 1.0
    out = np.zeros((3, n, n))
    if not _lu_solve_inplace(lhs, rhs):
        return out, False
    for j in range(3):
        for e in range(s):
            val = rhs[j * s + e]
            if not np.isfinite(val):
                return out, False
            out[j, iu0[e], iu1[e]] = val
            out[j, iu1[e], iu0[e]] = val
    if check:
        for j in range(3):
            if pis[j] > 0.0 and not _posdef_above(out[j], margin * pis[j] * lam_w):
                return out, False
    return out, True


@njit(cache=True)
def _newton(z, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd, iu0, iu1, margin, lam_w,
            gram, s_total, tol):
    """Policy iteration from a certified Z; (J, Z, converged).

    J decreases monotonically. Stop when a step changes J by at most tol (relative), or
    earlier when the quadratic regime is evident: with relative decrements r_k, the last
    two steps satisfy r_{k-1} <= 1e-2 and r_k <= 100 r_{k-1}^2, so the next decrement,
    about 100 r_k^2, is below tol / 10. (A step from far away can be small by luck; the
    two-step test does not trust a single small step.)
    """
    j = _trace(z, p, q, wait, pis[2], gram, s_total)
    r_prev = np.inf
    for _ in range(_MAX_NEWTON):
        znew, ok = _evaluate(z, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd, iu0, iu1,
                             False, margin, lam_w)
        jnew = _trace(znew, p, q, wait, pis[2], gram, s_total)
        if not ok or not np.isfinite(jnew) or jnew > j * (1 + 1e-8):
            return np.nan, z, False
        r = abs(j - jnew) / abs(jnew)
        done = r <= tol
        if not done and r_prev <= 1e-2 and r <= 100.0 * r_prev * r_prev:
            done = 100.0 * r * r <= 0.1 * tol
        if done:
            for m in range(3):
                if pis[m] > 0.0 and not _posdef_above(znew[m], margin * pis[m] * lam_w):
                    return np.nan, z, False
            return jnew, znew, True
        z, j, r_prev = znew, jnew, r
    return np.nan, z, False


@njit(cache=True)
def solve_points(a, w, c, v1, v2, wait, alpha, p_arr, q_arr, tol, max_iter, limit,
                 pi_transient, margin, ad, sd, gram, s_total, lam_w, iu0, iu1):
    """J_est of one block at the points (p_arr[i], q_arr[i]), visited in order, (N,).

    ad = A^D, sd = S_D, gram = sum_{l=1..D} A^l' A^l, s_total = sum_{l=1..D} tr(S_l),
    lam_w = lambda_min(W), (iu0, iu1) the upper-triangle indices: see :func:`prepare`.
    """
    n = a.shape[0]
    npts = p_arr.shape[0]
    out = np.empty(npts)
    measures = c.shape[0] > 0
    warm = np.zeros((3, n, n))
    have_warm = False
    for idx in range(npts):
        p, q = p_arr[idx], q_arr[idx]
        denom = q + (wait + 1) * p
        if not (denom > 0.0):
            out[idx] = np.nan
            have_warm = False
            continue
        g = q / denom
        pis = np.array([(1 - alpha) * g, alpha * g, p / denom])
        for m in range(3):
            if pis[m] < pi_transient:
                pis[m] = 0.0
        if not measures or (pis[0] == 0.0 and pis[2] == 0.0):
            # nothing recurrent measures: eq. (22) is linear, one evaluation decides it
            z, ok = _evaluate(np.zeros((3, n, n)), pis, p, q, alpha, wait, a, w, c, v1, v2,
                              ad, sd, iu0, iu1, True, margin, lam_w)
            out[idx] = _trace(z, p, q, wait, pis[2], gram, s_total) if ok else np.inf
            have_warm = False
            continue
        result = np.nan
        if have_warm:
            z, ok = _evaluate(warm, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd, iu0,
                              iu1, True, margin, lam_w)
            if ok:
                jn, zn, conv = _newton(z, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd,
                                       iu0, iu1, margin, lam_w, gram, s_total, tol)
                if conv:
                    result = jn
                    warm = zn
        if np.isnan(result):
            have_warm = False
            y = np.zeros((3, n, n))
            j_prev = 0.0
            inc_prev = np.nan
            next_try = 1
            result = np.inf
            for k in range(1, max_iter + 1):
                y = _apply(y, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd)
                if k == next_try:
                    next_try = max(next_try + 1, int(next_try * 1.5))
                    z, ok = _evaluate(y, pis, p, q, alpha, wait, a, w, c, v1, v2, ad, sd,
                                      iu0, iu1, True, margin, lam_w)
                    if ok:
                        jn, zn, conv = _newton(z, pis, p, q, alpha, wait, a, w, c, v1, v2,
                                               ad, sd, iu0, iu1, margin, lam_w, gram,
                                               s_total, tol)
                        if conv:
                            result = jn
                            warm = zn
                            have_warm = True
                            break
                jv = _trace(y, p, q, wait, pis[2], gram, s_total)
                if not np.isfinite(jv) or jv > limit:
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
        out[idx] = result
    return out


def prepare(a: np.ndarray, w: np.ndarray, wait: int) -> tuple:
    """Per-(block, D) constants of the folded system, computed once in numpy."""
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
    lam_w = float(np.linalg.eigvalsh(w)[0])
    return (np.ascontiguousarray(ad), np.ascontiguousarray(sd), np.ascontiguousarray(gram),
            s_total, lam_w, iu0, iu1)


def solve(a, w, c, v1, v2, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
          tol: float, max_iter: int, limit: float, pi_transient: float,
          margin: float) -> np.ndarray:
    """Typed entry point: every array C-contiguous, writable float64 (one compiled variant)."""
    arr = [np.array(x, dtype=np.float64, order="C") for x in (a, w, c, v1, v2, p, q)]
    if arr[2].shape[0] == 0:  # no measurement rows: keep a (0, n) array 2-D
        arr[2] = np.zeros((0, arr[0].shape[0]))
    consts = prepare(arr[0], arr[1], wait)
    return solve_points(arr[0], arr[1], arr[2], arr[3], arr[4], int(wait), float(alpha),
                        arr[5], arr[6], float(tol), int(max_iter), float(limit),
                        float(pi_transient), float(margin), *consts)


def warmup() -> None:
    """Compile (or load from the on-disk cache) the kernel before workers start."""
    eye = np.eye(2)
    for wait in (0, 1):
        solve(eye, eye, eye, eye, 4 * eye, wait, 0.5, np.array([0.5]), np.array([0.5]),
              1e-9, 100, 1e12, 1e-13, 0.5)
