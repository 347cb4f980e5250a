"""Compiled closed loop under an integrity attack (numba, cached on disk): the step of
:func:`kernel.run_steps` (eq. 15, the Kalman filter of eqs. 17-19 block by block, the
linear plant of eq. 1) with the spoofed readings, the residual detector and its reaction
of :mod:`spoof`, one run at a time, in the block order and with the arrays of
:func:`kernel.run_steps`.

Per run and step k (mode r, rows in the kernel's order, innovation
r_j = C_j (x - x^) + F_j z_v):

* the spoof (from ``start`` to ``stop``) on its rows: r_j + offset_k (bias, ramp), the
  reading recorded ``lag`` steps earlier minus C_j x^ (replay), -r_j^s (flip: the
  innovation of the spoofer's own filter fed the true readings, updated with the same
  gains);
* the test on the tested rows T: z = L_T^-1 r_T (S_TT = L_T L_T', S = C Pi C' + R of
  eq. 19; block diagonal over the covariance blocks, so per block), g_k = z'z; chi2 alarms
  when g_k > tau_b (b the tested rows measured), the cusum keeps C+, C- per tested
  (sensor, row) slot and alarms when one exceeds h (all sums restart at 0);
* the update on all rows, or at an alarmed step under ``reject`` on the untested rows
  only; ``switch``: from the next step on, selectable sensor ``switch_to`` for at least
  ``hold`` steps (to the end of its cycle), then the policy's mode path.

An update on all rows does the arithmetic of :func:`kernel.run_steps` in its order, so a
run the attack and the reaction never touched is the kernel's run bit for bit. The numpy
loop :func:`flight.fly` is the reference the tests compare this loop against.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .kernel import innovation_row

#: the spoof kinds this loop flies (the stealthy spoofer flies in :func:`flight.fly`)
SPOOF_CODE = {None: 0, "bias": 1, "ramp": 1, "replay": 2, "flip": 3}
DETECTOR_CODE = {"none": 0, "chi2": 1, "cusum": 2}
REACTION_CODE = {"none": 0, "reject": 1, "switch": 2}


def flies(integrity) -> bool:
    """Whether this loop flies ``integrity`` (a :class:`spoof.Integrity`)."""
    spoof = integrity.spoof
    return (None if spoof is None else spoof.kind) in SPOOF_CODE


def arguments(integrity, system, layout, row_labels, perm: np.ndarray, steps: int,
              sample_time: float) -> tuple:
    """The integrity arguments of :func:`run_integrity` after ``pos``, in its order.
    ``row_labels``: per pattern of the kernel, (sensor, sensor row) of each of its rows
    in the kernel's order (arrays); ``perm`` the kernel's state order."""
    from .flight import sensor_columns, tested_slots
    from .inputs import square_root_factor

    spoof, det = integrity.spoof, integrity.detector
    n = perm.size
    n_pat = max(len(row_labels), 1)
    bmax = max([1] + [lab[0].size for lab in row_labels])
    tested = set(det.sensors)
    slot = tested_slots(system, tested)
    sp_slot = np.full((n_pat, bmax), -1, np.int64)
    test_slot = np.full((n_pat, bmax), -1, np.int64)
    for k, (sensor, row) in enumerate(row_labels):
        for j, (s, r) in enumerate(zip(sensor.tolist(), row.tolist())):
            if s in tested:
                test_slot[k, j] = slot[(s, r)]
            if spoof is not None and s == spoof.sensor and r in spoof.rows:
                sp_slot[k, j] = int(np.searchsorted(spoof.rows, r))
    n_sp = 1 if spoof is None else spoof.rows.size
    window = np.zeros(steps, np.bool_)
    offset = np.zeros((steps, n_sp))
    lag = 0
    rec_c, rec_f, rec_cols = np.zeros((n_sp, n)), np.zeros((n_sp, 1)), np.zeros(1, np.int64)
    if spoof is not None:
        window = spoof.active(steps)
        if spoof.kind in ("bias", "ramp"):
            offset = np.ascontiguousarray(spoof.offset(steps, sample_time))
        if spoof.kind == "replay":
            sen = system.sensors[spoof.sensor]
            lag = int(spoof.lag)
            rec_c = np.ascontiguousarray(np.asarray(sen.c, float)[spoof.rows][:, perm])
            rec_f = np.ascontiguousarray(square_root_factor(np.asarray(sen.noise))[spoof.rows])
            rec_cols = np.asarray(sensor_columns(system, spoof.sensor), np.int64)
    tau = det.chi2_thresholds(max(1, len(slot)))
    waits = np.asarray(layout.waits, np.int64)
    code = np.zeros((len(layout.code), int(waits.max()) + 1, 2), np.int64)
    for s, table in enumerate(layout.code):
        code[s, :table.shape[0]] = table
    return (SPOOF_CODE[None if spoof is None else spoof.kind], window, offset, lag, sp_slot,
            rec_c, rec_f, rec_cols, DETECTOR_CODE[det.kind], test_slot, tau,
            float(det.drift), float(det.threshold), REACTION_CODE[det.on_alarm],
            int(det.hold), int(det.switch_to), code, waits, max(1, len(slot)))


@njit(cache=True, nogil=True)
def run_integrity(modes, attack, pi, xhat, x, zv, zw, ff, d, kgain, q_ptr, q_idx, q_val,
                  r_w, b_ptr, b_idx, b_val, a_ptr, a_idx, a_val, w, f_ptr, f_idx, f_val,
                  blo, bhi, mode_pat, rptr, c_ptr, c_idx, c_val, rpat, fpat, cols, pos,
                  kind, window, offset, lag, sp_slot, rec_c, rec_f, rec_cols, det_kind,
                  test_slot, tau, drift, threshold, on_alarm, hold, switch_to, code, waits,
                  n_slots, twin, trace_cov, position, cost, flown, statistic, alarm,
                  twin_position):
    """All steps of every run (the per-run state updated in place), the arguments of
    :func:`kernel.run_steps` up to ``pos`` (the plant linear), then those of
    :func:`arguments`: kind 0 none, 1 offset (bias, ramp), 2 replay, 3 flip; window
    (steps,) the spoofed steps; offset (steps, spoofed rows); lag; sp_slot, test_slot
    (patterns, b_max) each kernel row's spoofed row or cusum slot (-1: none); rec_c
    (spoofed rows, n), rec_f, rec_cols: replay's recorded reading; det_kind 0 none,
    1 chi2, 2 cusum; tau (slots + 1,); drift, threshold; on_alarm 0 none, 1 reject,
    2 switch; hold, switch_to; code (N, w_max + 1, 2) the modes; waits (N,); attack
    (runs, K) the jam path; twin: also fly each run unspoofed. Writes trace_cov[:, k],
    position[:, k] (k < K; position[:, K] too), cost (runs,) the summed stage costs,
    flown (runs, K) the modes flown, statistic (runs, K) g_k (NaN where no tested row
    measured), alarm (runs, K) and, with twin, twin_position (runs, K + 1, len(pos)) the
    positions of the same run without the spoof (the same draws, detector and reaction):
    flown again from the first step the spoof reaches a measured row (before it, and for
    a run it never reaches, the two flights are one)."""
    runs, n = x.shape
    steps = modes.shape[1]
    ell = r_w.shape[0]
    bmax = rpat.shape[1]
    nblk = blo.shape[0]
    n_pat = rptr.shape[0]
    n_sp = offset.shape[1]
    npos = pos.shape[0]
    # per pattern and block: the tested rows, m if they are its first m rows (their
    # factor is then the leading block of the update's), -1 if not; whether it is spoofed
    prefix = np.zeros((n_pat, nblk), np.int64)
    spoofed = np.zeros(n_pat, np.bool_)
    for p in range(n_pat):
        for jb in range(nblk):
            m = 0
            for r in range(rptr[p, jb], rptr[p, jb + 1]):
                if test_slot[p, r] >= 0:
                    if r != rptr[p, jb] + m:
                        prefix[p, jb] = -1
                    m += 1
            if prefix[p, jb] == 0:
                prefix[p, jb] = m
        for r in range(rptr[p, nblk]):
            if sp_slot[p, r] >= 0:
                spoofed[p] = True
    cp = np.empty((bmax, n))
    lt = np.empty((bmax, bmax))
    cp2 = np.empty((bmax, n))
    lt2 = np.empty((bmax, bmax))
    filt = np.empty((n, n))
    tmp = np.empty((n, n))
    xf = np.empty(n)
    sf = np.empty(n)
    sh = np.empty(n)
    e = np.empty(n)
    u = np.empty(ell)
    raw = np.empty(bmax)        # the innovation of every row, spoofed
    raw_s = np.zeros(bmax)      # flip: the spoofer's filter's innovation
    innov = np.empty(bmax)
    innov_s = np.zeros(bmax)
    v = np.empty(bmax)
    v_s = np.zeros(bmax)
    sel = np.empty(bmax, np.int64)
    zrow = np.empty(bmax)
    cpl = np.empty(n_slots)
    cmi = np.empty(n_slots)
    c_plus = np.empty(n_slots)
    c_minus = np.empty(n_slots)
    rec = np.empty((steps, n_sp))
    # the state at the first step the spoof reaches, where the unspoofed twin starts
    s_x = np.empty(n)
    s_xh = np.empty(n)
    s_p = np.empty((n, n))
    s_cp = np.empty(n_slots)
    s_cm = np.empty(n_slots)
    for i in range(runs):
        p_ = pi[i]
        xi = x[i]
        xh = xhat[i]
        k_twin = steps + 1          # no step reached: the twin is this run
        s_held = False
        s_hs = 0
        s_hph = 0
        s_hl = 0
        for phase in range(2 if twin else 1):
            if phase == 0:
                for s in range(n):
                    sh[s] = xh[s]
                for s in range(n_slots):
                    c_plus[s] = 0.0
                    c_minus[s] = 0.0
                held = False
                held_s = 0
                held_ph = 0
                hold_left = 0
                k_begin = 0
                sp_kind = kind
            else:
                for k in range(min(k_twin, steps + 1)):
                    for j in range(npos):
                        twin_position[i, k, j] = position[i, k, j]
                if k_twin > steps:
                    break
                xi = s_x                       # from the state where the spoof began (the
                xh = s_xh                      # run's own arrays keep the spoofed flight)
                p_ = s_p
                for s in range(n_slots):
                    c_plus[s] = s_cp[s]
                    c_minus[s] = s_cm[s]
                held = s_held
                held_s = s_hs
                held_ph = s_hph
                hold_left = s_hl
                k_begin = k_twin
                sp_kind = 0
            testing = phase == 0 or on_alarm > 0   # the twin's test only for its reaction
            for k in range(k_begin, steps):
                mode = modes[i, k]
                if held:
                    mode = code[held_s, held_ph, 1 if attack[i, k] else 0]
                pat = mode_pat[mode]
                if phase == 0 and k_twin > steps and window[k] and pat >= 0 and spoofed[pat]:
                    k_twin = k                 # the spoof reaches a reading: keep the state
                    for s in range(n):
                        s_x[s] = xi[s]
                        s_xh[s] = xh[s]
                        for t in range(n):
                            s_p[s, t] = p_[s, t]
                    for s in range(n_slots):
                        s_cp[s] = c_plus[s]
                        s_cm[s] = c_minus[s]
                    s_held = held
                    s_hs = held_s
                    s_hph = held_ph
                    s_hl = hold_left
                if phase == 0:
                    for j in range(npos):
                        position[i, k, j] = xi[pos[j]]
                    tr = 0.0
                    for s in range(n):
                        tr += p_[s, s]
                    trace_cov[i, k] = tr
                    flown[i, k] = mode
                else:
                    for j in range(npos):
                        twin_position[i, k, j] = xi[pos[j]]
                for j in range(ell):                      # eq. (15)
                    acc = ff[k, j]
                    for t in range(n):
                        acc -= kgain[j, t] * xh[t]
                    u[j] = acc
                if phase == 0:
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
                if sp_kind == 2:                          # replay: record this reading
                    for j in range(n_sp):
                        acc = 0.0
                        for t in range(n):
                            acc += rec_c[j, t] * xi[t]
                        for t in range(rec_cols.shape[0]):
                            acc += rec_f[j, t] * zv[i, k, rec_cols[t]]
                        rec[k, j] = acc
                for s in range(n):
                    xf[s] = xh[s]
                    sf[s] = sh[s]
                nrow = rptr[pat, nblk] if pat >= 0 else 0
                for r in range(nrow):                     # innovation C (x - x^) + F z
                    raw[r] = innovation_row(pat, r, xi, xh, c_ptr, c_idx, c_val, fpat, cols,
                                         zv, i, k, bmax)
                    if sp_kind == 3:
                        raw_s[r] = innovation_row(pat, r, xi, sh, c_ptr, c_idx, c_val, fpat,
                                                  cols, zv, i, k, bmax)
                    j = sp_slot[pat, r]
                    if sp_kind > 0 and window[k] and j >= 0:
                        if sp_kind == 1:
                            raw[r] += offset[k, j]
                        elif sp_kind == 3:
                            raw[r] = -raw_s[r]
                        else:
                            acc = 0.0
                            for z in range(c_ptr[pat, r], c_ptr[pat, r + 1]):
                                acc += c_val[pat, z] * xh[c_idx[pat, z]]
                            raw[r] = rec[k - lag, j] - acc
                # the update's factor on every row (kernel.run_steps' arithmetic) and the
                # test: z = L_T^-1 r_T per block on the tested rows
                g = 0.0
                nt = 0
                for jb in range(nblk):
                    lo, hi = blo[jb], bhi[jb]
                    r0 = rptr[pat, jb] if pat >= 0 else 0
                    r1 = rptr[pat, jb + 1] if pat >= 0 else 0
                    if r0 == r1:
                        continue
                    for r in range(r0, r1):               # C Pi
                        for t in range(lo, hi):
                            cp[r, t] = 0.0
                        for z in range(c_ptr[pat, r], c_ptr[pat, r + 1]):
                            col = c_idx[pat, z]
                            vv = c_val[pat, z]
                            for t in range(lo, hi):
                                cp[r, t] += vv * p_[col, t]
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
                    for r in range(r0, r1):
                        v[r] = raw[r]
                        v_s[r] = raw_s[r]
                    for r in range(r0, r1):               # M = L^-1 C Pi, v = L^-1 innov
                        for t in range(r0, r):
                            f = lt[r, t]
                            v[r] -= f * v[t]
                            if sp_kind == 3:
                                v_s[r] -= f * v_s[t]
                            for s2 in range(lo, hi):
                                cp[r, s2] -= f * cp[t, s2]
                        dd = lt[r, r]
                        v[r] /= dd
                        if sp_kind == 3:
                            v_s[r] /= dd
                        for s2 in range(lo, hi):
                            cp[r, s2] /= dd
                    if not testing or pat < 0 or prefix[pat, jb] == 0:
                        continue
                    mt = prefix[pat, jb]
                    if mt > 0:                            # the leading rows: their z is v
                        for a in range(mt):
                            zrow[r0 + a] = v[r0 + a]
                    else:
                        mt = 0
                        for r in range(r0, r1):
                            if test_slot[pat, r] >= 0:
                                sel[mt] = r
                                innov[mt] = raw[r]
                                mt += 1
                        _factor(sel, mt, lo, hi, pat, p_, c_ptr, c_idx, c_val, rpat, cp2, lt2)
                        _whiten(innov, mt, lt2)
                        for a in range(mt):
                            zrow[sel[a]] = innov[a]
                    for r in range(r0, r1):
                        if test_slot[pat, r] >= 0:
                            g += zrow[r] * zrow[r]
                    nt += mt
                bad = False
                if nt > 0:
                    if phase == 0:
                        statistic[i, k] = g
                    if det_kind == 1:
                        bad = g > tau[nt]
                    elif det_kind == 2:
                        for s in range(n_slots):
                            cpl[s] = c_plus[s]
                            cmi[s] = c_minus[s]
                        for r in range(nrow):
                            sl = test_slot[pat, r]
                            if sl < 0 or np.isnan(zrow[r]):
                                continue
                            cpl[sl] = max(0.0, c_plus[sl] + zrow[r] - drift)
                            cmi[sl] = max(0.0, c_minus[sl] - zrow[r] - drift)
                            if cpl[sl] > threshold or cmi[sl] > threshold:
                                bad = True
                        for s in range(n_slots):
                            c_plus[s] = 0.0 if bad else cpl[s]
                            c_minus[s] = 0.0 if bad else cmi[s]
                elif phase == 0:
                    statistic[i, k] = np.nan
                if phase == 0:
                    alarm[i, k] = bad
                reject = bad and on_alarm == 1
                for jb in range(nblk):                    # the update on the kept rows
                    lo, hi = blo[jb], bhi[jb]
                    r0 = rptr[pat, jb] if pat >= 0 else 0
                    r1 = rptr[pat, jb + 1] if pat >= 0 else 0
                    if reject and prefix[pat, jb] != 0:   # refactor without the tested rows
                        m = 0
                        for r in range(r0, r1):
                            if test_slot[pat, r] < 0:
                                sel[m] = r
                                innov[m] = raw[r]
                                innov_s[m] = raw_s[r]
                                m += 1
                        if m > 0:
                            _factor(sel, m, lo, hi, pat, p_, c_ptr, c_idx, c_val, rpat, cp2,
                                    lt2)
                            _solve(cp2, lt2, innov, innov_s, m, lo, hi, sp_kind == 3)
                            _apply(cp2, innov, innov_s, m, lo, hi, p_, xf, sf, filt,
                                   sp_kind == 3)
                        else:
                            _keep(p_, filt, lo, hi)
                    elif r0 == r1:                        # this block receives nothing
                        _keep(p_, filt, lo, hi)
                    else:
                        for s in range(lo, hi):           # x^_f = x^ + M' v
                            acc = 0.0
                            for r in range(r0, r1):
                                acc += cp[r, s] * v[r]
                            xf[s] += acc
                            if sp_kind == 3:
                                acc = 0.0
                                for r in range(r0, r1):
                                    acc += cp[r, s] * v_s[r]
                                sf[s] += acc
                        for s in range(lo, hi):           # Pi_f = Pi - M' M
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
                            vv = a_val[z]
                            for t in range(lo, hi):
                                tmp[s, t] += vv * filt[col, t]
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
                    if sp_kind == 3:
                        acc = 0.0
                        for z in range(a_ptr[s], a_ptr[s + 1]):
                            acc += a_val[z] * sf[a_idx[z]]
                        for z in range(b_ptr[s], b_ptr[s + 1]):
                            acc += b_val[z] * u[b_idx[z]]
                        sh[s] = acc
                for s in range(n):                        # x+ = A x + B u + w (eq. 1)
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
                if on_alarm == 2:                         # switch's override of the chain
                    if held:
                        end = held_ph == waits[held_s]
                        held_ph = 0 if end else held_ph + 1
                        hold_left -= 1
                        if end and hold_left <= 0:
                            held = False
                    if bad:
                        if not held:
                            held_s = switch_to
                            held_ph = 0
                            held = True
                        hold_left = hold
            for j in range(npos):
                if phase == 0:
                    position[i, steps, j] = xi[pos[j]]
                else:
                    twin_position[i, steps, j] = xi[pos[j]]


@njit(cache=True, nogil=True)
def _factor(sel, m, lo, hi, pat, p_, c_ptr, c_idx, c_val, rpat, cp, lt):
    """cp[:m] = C Pi on the rows sel[:m] of one block (columns lo..hi-1) and lt[:m, :m]
    the lower Cholesky factor of their S = C Pi C' + R (eq. 19): a subset of a block's
    rows (the tested ones, or those a rejected step keeps)."""
    for a in range(m):                                # C Pi
        r = sel[a]
        for t in range(lo, hi):
            cp[a, t] = 0.0
        for z in range(c_ptr[pat, r], c_ptr[pat, r + 1]):
            col = c_idx[pat, z]
            v = c_val[pat, z]
            for t in range(lo, hi):
                cp[a, t] += v * p_[col, t]
    for a in range(m):                                # Lt = C Pi C' + R (eq. 19)
        for b in range(m):
            s2 = sel[b]
            acc = rpat[pat, sel[a], s2]
            for z in range(c_ptr[pat, s2], c_ptr[pat, s2 + 1]):
                acc += cp[a, c_idx[pat, z]] * c_val[pat, z]
            lt[a, b] = acc
    for a in range(m):                                # Lt = L L' in place (lower)
        for b in range(a + 1):
            acc = lt[a, b]
            for t in range(b):
                acc -= lt[a, t] * lt[b, t]
            if b == a:
                lt[a, a] = np.sqrt(acc)
            else:
                lt[a, b] = acc / lt[b, b]


@njit(cache=True, nogil=True)
def _solve(cp, lt, innov, innov_s, m, lo, hi, shadow):
    """M = L^-1 C Pi in place in cp[:m] and v = L^-1 innov[:m] (and the shadow
    filter's innov_s with ``shadow``) on the factor of :func:`_factor`."""
    for a in range(m):
        for t in range(a):
            f = lt[a, t]
            innov[a] -= f * innov[t]
            if shadow:
                innov_s[a] -= f * innov_s[t]
            for s2 in range(lo, hi):
                cp[a, s2] -= f * cp[t, s2]
        dd = lt[a, a]
        innov[a] /= dd
        if shadow:
            innov_s[a] /= dd
        for s2 in range(lo, hi):
            cp[a, s2] /= dd


@njit(cache=True, nogil=True)
def _apply(cp, v, v_s, m, lo, hi, p_, xf, sf, filt, shadow):
    """x^_f += M' v (sf += M' v_s with ``shadow``) and Pi_f = Pi - M' M on one block,
    M in cp[:m] (from :func:`_solve`)."""
    for s in range(lo, hi):                           # x^_f = x^ + M' v
        acc = 0.0
        for a in range(m):
            acc += cp[a, s] * v[a]
        xf[s] += acc
        if shadow:
            acc = 0.0
            for a in range(m):
                acc += cp[a, s] * v_s[a]
            sf[s] += acc
    for s in range(lo, hi):                           # Pi_f = Pi - M' M
        for t in range(s, hi):
            acc = p_[s, t]
            for a in range(m):
                acc -= cp[a, s] * cp[a, t]
            filt[s, t] = acc
            filt[t, s] = acc


@njit(cache=True, nogil=True)
def _keep(p_, filt, lo, hi):
    """Pi_f = Pi on a block that receives no reading."""
    for s in range(lo, hi):
        for t in range(lo, hi):
            filt[s, t] = p_[s, t]


@njit(cache=True, nogil=True)
def _whiten(v, m, lt):
    """v[:m] = L^-1 v[:m] (forward substitution on a factor of :func:`_factor`)."""
    for a in range(m):
        for t in range(a):
            v[a] -= lt[a, t] * v[t]
        v[a] /= lt[a, a]
