"""Compiled closed-loop step of the Monte Carlo (numba, cached on disk): eq. (15), the
Kalman filter of eqs. (17)-(19) and the linear plant of eq. (1), for every run of a chunk
at one time step.

Why compiled: per run and step the work is a handful of 12 x 12 products and one small
Cholesky factorisation; numpy's batched calls on such tiny matrices spent most of their
time in per-matrix overhead (about 10 us per run and step). Here each run is a plain
loop, and the sparsity of A and of every mode's C_r (the sensors read states by name:
C_r is a selection) is used through CSR lists, so a step costs about a microsecond.
Every run is computed on its own, so results never depend on the chunking or n_jobs. The
kernel releases the GIL (``nogil``): chunks run in parallel in threads, with no worker
processes to start.

Formulas (x^ the one-step predictor, Pi its error covariance, mode r with rows C_r, R_r):
    u = ff_k - K x^                                           (eq. 15)
    Lt = C_r Pi C_r' + R_r = L L'                             (eq. 19, Cholesky)
    M = L^-1 C_r Pi;  Pi_f = Pi - M' M;  x^_f = x^ + M' L^-1 (y - C_r x^)
    Pi+ = A Pi_f A' + W;  x^+ = A x^_f + B u                  (eqs. 17-18)
    x+ = A x + B u + F_W z_w                                  (eq. 1, linear plant)
with y - C_r x^ = C_r (x - x^) + F_r z_v (F_r F_r' = R_r). A mode without rows skips the
update (C_r = 0 exactly).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def csr(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row pointers, column indices and values of the nonzeros of m (rows, cols)."""
    m = np.asarray(m, dtype=float)
    ptr = np.zeros(m.shape[0] + 1, dtype=np.int64)
    idx, val = [], []
    for i, row in enumerate(m):
        nz = np.flatnonzero(row)
        idx.extend(nz.tolist())
        val.extend(row[nz].tolist())
        ptr[i + 1] = len(idx)
    return ptr, np.array(idx, dtype=np.int64), np.array(val, dtype=float)


@njit(cache=True, nogil=True, inline="always")
def innovation_row(pat, r, xi, est, c_ptr, c_idx, c_val, fpat, cols, zv, i, k, bmax):
    """Row r of the innovation C (x - est) + F z_v (eq. 19) of run i at step k, est the
    filter's estimate (or, in the integrity loop, the spoofer's own filter's); C and F of
    measurement pattern pat as compressed rows (c_ptr, c_idx, c_val) and dense fpat."""
    acc = 0.0
    for z in range(c_ptr[pat, r], c_ptr[pat, r + 1]):
        col = c_idx[pat, z]
        acc += c_val[pat, z] * (xi[col] - est[col])
    for s2 in range(bmax):
        f = fpat[pat, r, s2]
        if f != 0.0:
            acc += f * zv[i, k, cols[pat, s2]]
    return acc


@njit(cache=True, nogil=True)
def run_steps(k0, k1, modes, pi, xhat, x, zv, zw, ff, d, kgain, q_ptr, q_idx, q_val, r_w,
              b_ptr, b_idx, b_val, a_ptr, a_idx, a_val, w, f_ptr, f_idx, f_val, blo, bhi,
              mode_pat, rptr, c_ptr, c_idx, c_val, rpat, fpat, cols, pos, linear,
              trace_cov, position, cost, u_out):
    """Steps k0..k1-1 of every run (the per-run state is updated in place).

    States are in block order: the covariance is block diagonal with blocks
    [blo[j], bhi[j]) (A, W, X0 and every mode's C_r, R_r respect them), so the filter works
    block by block. modes (runs, K) int64 r_k (1-based); pi (runs, n, n); xhat, x (runs, n);
    zv (runs, K, b_max), zw (runs, K, n) standard normals; ff (K, l), d (K+1, n); kgain
    (l, n); Q, B, A, F_W (F_W F_W' = W) as CSR (ptr, idx, val); r_w (l, l); w (n, n);
    mode_pat (n_modes + 1,) the pattern of each mode or -1; per pattern p: its rows grouped
    by block (rows rptr[p, j]..rptr[p, j+1] belong to block j), C_r as CSR (c_ptr[p],
    c_idx[p], c_val[p]), R_r rpat[p], F_r fpat[p] (rows in that order, columns those of
    the noise draws cols[p]); pos: the reference states; linear: also step x by eq. (1)
    (else the caller steps the plant, with k1 = k0 + 1).
    Writes trace_cov[:, k] = tr(Pi_k) and position[:, k] = x(k)[pos] for k0 <= k < k1,
    adds the stage costs to cost (runs,), and u_out (runs, l) = u(k1 - 1).
    """
    runs, n = x.shape
    ell = r_w.shape[0]
    bmax = rpat.shape[1]
    nblk = blo.shape[0]
    cp = np.empty((bmax, n))
    lt = np.empty((bmax, bmax))
    filt = np.empty((n, n))
    tmp = np.empty((n, n))
    xf = np.empty(n)
    e = np.empty(n)
    u = np.empty(ell)
    innov = np.empty(bmax)
    for i in range(runs):
        p_ = pi[i]
        xi = x[i]
        xh = xhat[i]
        for k in range(k0, k1):
            for j in range(pos.shape[0]):
                position[i, k, j] = xi[pos[j]]
            tr = 0.0
            for s in range(n):
                tr += p_[s, s]
            trace_cov[i, k] = tr
            for j in range(ell):                      # eq. (15)
                acc = ff[k, j]
                for t in range(n):
                    acc -= kgain[j, t] * xh[t]
                u[j] = acc
            for s in range(n):
                e[s] = xi[s] - d[k, s]
            c = 0.0
            for s in range(n):
                acc = 0.0
                for z in range(q_ptr[s], q_ptr[s + 1]):
                    acc += q_val[z] * e[q_idx[z]]
                c += e[s] * acc
            for s in range(ell):
                acc = 0.0
                for t in range(ell):
                    acc += r_w[s, t] * u[t]
                c += u[s] * acc
            cost[i] += c
            for s in range(n):
                xf[s] = xh[s]
            pat = mode_pat[modes[i, k]]
            for jb in range(nblk):
                lo, hi = blo[jb], bhi[jb]
                r0 = rptr[pat, jb] if pat >= 0 else 0
                r1 = rptr[pat, jb + 1] if pat >= 0 else 0
                if r0 == r1:                          # this block receives nothing
                    for s in range(lo, hi):
                        for t in range(lo, hi):
                            filt[s, t] = p_[s, t]
                    continue
                for r in range(r0, r1):               # C_r Pi
                    for t in range(lo, hi):
                        cp[r, t] = 0.0
                    for z in range(c_ptr[pat, r], c_ptr[pat, r + 1]):
                        col = c_idx[pat, z]
                        v = c_val[pat, z]
                        for t in range(lo, hi):
                            cp[r, t] += v * p_[col, t]
                for r in range(r0, r1):               # Lt = C Pi C' + R (eq. 19)
                    for s2 in range(r0, r1):
                        acc = rpat[pat, r, s2]
                        for z in range(c_ptr[pat, s2], c_ptr[pat, s2 + 1]):
                            acc += cp[r, c_idx[pat, z]] * c_val[pat, z]
                        lt[r, s2] = acc
                for r in range(r0, r1):               # Lt = L L' in place (lower)
                    for s2 in range(r0, r + 1):
                        acc = lt[r, s2]
                        for t in range(r0, s2):
                            acc -= lt[r, t] * lt[s2, t]
                        if s2 == r:
                            lt[r, r] = np.sqrt(acc)
                        else:
                            lt[r, s2] = acc / lt[s2, s2]
                for r in range(r0, r1):               # innovation C (x - x^) + F z
                    innov[r] = innovation_row(pat, r, xi, xh, c_ptr, c_idx, c_val, fpat,
                                              cols, zv, i, k, bmax)
                for r in range(r0, r1):               # M = L^-1 C Pi, v = L^-1 innov
                    for t in range(r0, r):
                        f = lt[r, t]
                        innov[r] -= f * innov[t]
                        for s2 in range(lo, hi):
                            cp[r, s2] -= f * cp[t, s2]
                    dd = lt[r, r]
                    innov[r] /= dd
                    for s2 in range(lo, hi):
                        cp[r, s2] /= dd
                for s in range(lo, hi):               # x^_f = x^ + M' v
                    acc = 0.0
                    for r in range(r0, r1):
                        acc += cp[r, s] * innov[r]
                    xf[s] += acc
                for s in range(lo, hi):               # Pi_f = Pi - M' M
                    for t in range(s, hi):
                        acc = p_[s, t]
                        for r in range(r0, r1):
                            acc -= cp[r, s] * cp[r, t]
                        filt[s, t] = acc
                        filt[t, s] = acc
            for jb in range(nblk):                    # Pi+ = A Pi_f A' + W (eq. 18)
                lo, hi = blo[jb], bhi[jb]
                for s in range(lo, hi):
                    for t in range(lo, hi):
                        tmp[s, t] = 0.0
                    for z in range(a_ptr[s], a_ptr[s + 1]):
                        col = a_idx[z]
                        v = a_val[z]
                        for t in range(lo, hi):
                            tmp[s, t] += v * filt[col, t]
                for s in range(lo, hi):
                    for t in range(s, hi):
                        acc = w[s, t]
                        for z in range(a_ptr[t], a_ptr[t + 1]):
                            acc += tmp[s, a_idx[z]] * a_val[z]
                        p_[s, t] = acc
                        p_[t, s] = acc
            for s in range(n):                        # x^+ = A x^_f + B u (eq. 17)
                acc = 0.0
                for z in range(a_ptr[s], a_ptr[s + 1]):
                    acc += a_val[z] * xf[a_idx[z]]
                for z in range(b_ptr[s], b_ptr[s + 1]):
                    acc += b_val[z] * u[b_idx[z]]
                xh[s] = acc
            if linear:                                # x+ = A x + B u + w (eq. 1)
                for s in range(n):
                    acc = 0.0
                    for z in range(a_ptr[s], a_ptr[s + 1]):
                        acc += a_val[z] * xi[a_idx[z]]
                    for z in range(b_ptr[s], b_ptr[s + 1]):
                        acc += b_val[z] * u[b_idx[z]]
                    for z in range(f_ptr[s], f_ptr[s + 1]):
                        acc += f_val[z] * zw[i, k, f_idx[z]]
                    e[s] = acc
                for s in range(n):
                    xi[s] = e[s]
        for j in range(ell):
            u_out[i, j] = u[j]


@njit(cache=True, nogil=True)
def sample_paths(u_attack, u_switch, alpha, stay, enter, targets, thresholds, waits, code,
                 modes_out, jam_out):
    """The jam chain and the sensor phases of every run, the rules of
    :func:`chain.sample_jam` and :func:`chain.sample_phases` one run at a time (same
    comparisons, same results), and the mode numbers ``code[sensor, phase, jam]``.

    u_attack, u_switch (runs, K) uniforms; stay = P(jammed | jammed), enter =
    P(jammed | clear); targets, thresholds (N, N-1); waits (N,); code (N, w_max+1, 2).
    Writes modes_out (runs, K) int64 and jam_out (runs, K) bool.
    """
    runs, steps = u_attack.shape
    nt = targets.shape[1]
    for i in range(runs):
        s = 0
        ph = 0
        a = u_attack[i, 0] < alpha
        for k in range(steps):
            if k > 0:
                a = u_attack[i, k] < (stay if a else enter)
                if ph == waits[s]:
                    u = u_switch[i, k]
                    nxt = s
                    for j in range(nt):
                        if u < thresholds[s, j]:
                            nxt = targets[s, j]
                            break
                    s = nxt
                    ph = 0
                else:
                    ph += 1
            jam_out[i, k] = a
            modes_out[i, k] = code[s, ph, 1 if a else 0]
