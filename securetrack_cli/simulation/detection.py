"""Detection figures of the residual detectors (:mod:`spoof`): per-run figures of a
Monte Carlo (:func:`run_figures`), the detectors' in-control average run lengths
(:func:`chi2_arl0`, :func:`cusum_arl0` by Brook and Evans' Markov chain, Biometrika 1972,
and :func:`siegmund_arl`, Siegmund's approximation), and the chi2 detector's noncentrality
and first-alarm probability along a mode path (:func:`first_alarm_probability`).
"""
from __future__ import annotations

import math

import numpy as np


def run_figures(time: np.ndarray, error: np.ndarray, statistic: np.ndarray,
                alarm: np.ndarray, start: int | None) -> dict:
    """Per-run figures of one policy's runs. time (steps+1,) [s]; error (runs, steps+1)
    the position error; statistic, alarm (runs, steps); start: the spoof's first step
    (None: no spoof). Returns detection_time (runs,) [s from start to the first alarm at
    or after it, NaN if none], deviation_at_detection (runs,) [error then], max_deviation
    (runs,) [largest error from start to the end] (all NaN without a spoof) and
    false_alarm_rate (alarms per tested step before start; all steps without a spoof)."""
    runs, steps = alarm.shape
    first = steps if start is None else int(start)
    tested = np.isfinite(statistic[:, :first])
    n_tested = int(tested.sum())
    rate = float(alarm[:, :first][tested].sum() / n_tested) if n_tested else math.nan
    nan = np.full(runs, np.nan)
    if start is None or first >= steps:
        return dict(detection_time=nan, deviation_at_detection=nan.copy(),
                    max_deviation=nan.copy(), false_alarm_rate=rate)
    late = alarm[:, first:]
    hit = late.any(axis=1)
    k = first + np.argmax(late, axis=1)
    det_time = np.where(hit, time[np.minimum(k, steps)] - time[first], np.nan)
    dev = np.where(hit, error[np.arange(runs), np.minimum(k, steps)], np.nan)
    return dict(detection_time=det_time, deviation_at_detection=dev,
                max_deviation=np.max(error[:, first:], axis=1), false_alarm_rate=rate)


def chi2_arl0(level: float) -> float:
    """The chi2 detector's mean tested steps to a false alarm: 1 / level (a geometric
    run length: independent innovations, each alarming with probability level)."""
    return 1.0 / float(level)


def one_sided_arl(drift: float, threshold: float, shift: float = 0.0,
                  states: int = 401) -> float:
    """Brook and Evans' ARL of the one-sided CUSUM C = max(0, C + z - k) > h on
    z ~ N(shift, 1): the interval [0, h) cut into ``states`` - 1 cells of width
    w = h / (states - 1/2) plus the state 0 (the midpoints i w), transition
    probabilities of the N(shift, 1) increments between the cells, ARL = e_0' (I - Q)^-1 1."""
    from scipy import stats

    k, h = float(drift), float(threshold)
    m = int(states)
    w = 2.0 * h / (2 * m - 1)
    mid = np.arange(m) * w
    upper = mid[None, :] + w / 2.0 - mid[:, None] + k - shift   # z below this lands in j
    lower = mid[None, :] - w / 2.0 - mid[:, None] + k - shift
    q = stats.norm.cdf(upper) - stats.norm.cdf(lower)
    q[:, 0] = stats.norm.cdf(w / 2.0 - mid + k - shift)         # to 0 (C + z - k < w/2)
    arl = np.linalg.solve(np.eye(m) - q, np.ones(m))
    return float(arl[0])


def cusum_arl0(drift: float, threshold: float, rows: int = 1, states: int = 401) -> float:
    """The cusum detector's in-control mean tested steps to a false alarm on ``rows``
    whitened rows (two sums each): 1 / ARL0 = 2 rows / ARL+ (Brook-Evans' one-sided ARL+;
    the two-sided combination of Montgomery, Introduction to Statistical Quality Control,
    Sec. 9.1, exact for the one-row two-sided chart up to its Markov-chain cells)."""
    return one_sided_arl(drift, threshold, 0.0, states) / (2.0 * int(rows))


def siegmund_arl(drift: float, threshold: float, shift: float = 0.0,
                 two_sided: bool = True) -> float:
    """Siegmund's approximation of the CUSUM's ARL: with Delta = shift - k and
    b = h + 1.166, ARL+ = (exp(-2 Delta b) + 2 Delta b - 1) / (2 Delta^2) (b^2 if Delta =
    0); two-sided in control 1 / ARL = 2 / ARL+."""
    delta = float(shift) - float(drift)
    b = float(threshold) + 1.166
    one = b * b if delta == 0 else (math.exp(-2 * delta * b) + 2 * delta * b - 1) / (2 * delta ** 2)
    return one / 2.0 if two_sided else one


def spoof_response(inputs, tracker, modes: np.ndarray, layout, integrity) -> dict:
    """The spoof's deterministic effect on the linear plant along mode paths ``modes``
    (paths, steps), by superposition (on_alarm none): the noise-free loop driven by the
    offset alone, dx+ = A dx + B du, du = -K dx^, dr = C_r (dx - dx^) + offset_k (corrupted
    rows), dx^+ = A (dx^ + Pi C_r' S^-1 dr) + B du, with the filter's Pi_k of the path
    (eqs. 18-19). Returns ``lam`` (paths, steps) the noncentrality dr_T' S_TT^-1 dr_T
    (0 where nothing is tested), ``rows`` (paths, steps) the tested rows measured,
    ``shift`` (paths, steps, tested slots) the whitened mean L_TT^-1 dr_T per tested
    (sensor, row) slot (NaN where not measured), and ``deviation`` (paths, steps+1)
    ||dx|| on the reference states."""
    from .flight import tested_slots
    from .rows import labelled_rows

    system = inputs.system
    spoof, det = integrity.spoof, integrity.detector
    a, b, w = inputs.A, inputs.B, inputs.W
    steps = inputs.steps
    paths = modes.shape[0]
    n = a.shape[0]
    rows = labelled_rows(system, layout)
    tested = set(det.sensors)
    slot = tested_slots(system, tested)
    window = np.zeros(steps, bool) if spoof is None else spoof.active(steps)
    offset = None if spoof is None else spoof.offset(steps, inputs.sample_time)
    if spoof is not None and spoof.kind in ("replay", "flip"):
        raise ValueError("replay and flip have no deterministic offset")
    dx = np.zeros((paths, n))
    dxh = np.zeros((paths, n))
    pi = np.broadcast_to(np.asarray(inputs.X0, float), (paths, n, n)).copy()
    pos = list(inputs.position_index)
    lam = np.zeros((paths, steps))
    nrows = np.zeros((paths, steps), np.int64)
    shift = np.full((paths, steps, max(len(slot), 1)), np.nan)
    deviation = np.zeros((paths, steps + 1))
    for k in range(steps):
        deviation[:, k] = np.linalg.norm(dx[:, pos], axis=1)
        du = -dxh @ tracker.K.T
        dxf = dxh.copy()
        pf = pi.copy()
        mode = modes[:, k].astype(np.int64)
        for m in np.unique(mode):
            lr = rows.get(int(m))
            if lr is None:
                continue
            idx = np.flatnonzero(mode == m)
            c = lr.c
            dr = (dx[idx] - dxh[idx]) @ c.T
            if window[k]:
                hit = np.flatnonzero((lr.sensor == spoof.sensor) & np.isin(lr.row, spoof.rows))
                dr[:, hit] += offset[k, np.searchsorted(spoof.rows, lr.row[hit])]
            cp = c @ pi[idx]
            s_full = cp @ c.T + lr.r
            t_rows = np.flatnonzero(np.isin(lr.sensor, list(tested)))
            if t_rows.size:
                chol = np.linalg.cholesky(s_full[:, t_rows][:, :, t_rows])
                z = np.linalg.solve(chol, dr[:, t_rows, None])[..., 0]
                lam[idx, k] = np.sum(z * z, axis=1)
                nrows[idx, k] = t_rows.size
                sl = [slot[(int(lr.sensor[t]), int(lr.row[t]))] for t in t_rows]
                shift[np.ix_(idx, [k], sl)] = z[:, None, :]
            gain_t = np.linalg.solve(s_full, cp)
            dxf[idx] += np.einsum("rkj,rk->rj", gain_t, dr)
            pf[idx] -= np.swapaxes(cp, 1, 2) @ gain_t
        pi = a @ pf @ a.T + w
        pi = 0.5 * (pi + np.swapaxes(pi, 1, 2))
        dxh = dxf @ a.T + du @ b.T
        dx = dx @ a.T + du @ b.T
    deviation[:, steps] = np.linalg.norm(dx[:, pos], axis=1)
    return dict(lam=lam, rows=nrows, shift=shift, deviation=deviation)


def chi2_first_alarm(lam: np.ndarray, rows: np.ndarray, level: float, start: int) -> np.ndarray:
    """P(an alarm at some step j, start <= j <= k) per path and step k (paths, steps) of
    the chi2 detector: the statistics are independent given the path, the one at j is
    noncentral chi2(b_j, lam_j), so P(none by k) = prod_j (1 - ncx2.sf(tau_b, b_j, lam_j))
    (steps without tested rows alarm with probability 0; before start the figure is 0)."""
    from scipy import stats

    lam = np.asarray(lam, float)
    rows = np.asarray(rows)
    p = np.zeros(lam.shape)
    on = rows > 0
    tau = stats.chi2.isf(level, rows[on])
    p[on] = stats.ncx2.sf(tau, rows[on], lam[on])
    p[:, :start] = 0.0
    return 1.0 - np.cumprod(1.0 - p, axis=1)


def cusum_first_alarm(shift: np.ndarray, drift: float, threshold: float, start: int,
                      cells: int = 60) -> np.ndarray:
    """P(an alarm at some step j, start <= j <= k) per path and step k (paths, steps) of
    the cusum detector, by Brook and Evans' chain run along the path: each tested slot's
    two sums (C+ on z, C- on -z, z ~ N(shift, 1) where measured, held where NaN) as a
    distribution over ``cells`` cells of [0, h) plus the alarm; the sums start at 0 and
    restart after an alarm, so before ``start`` each chain is carried with restarts (the
    distribution after a false alarm is the chain's from 0). The slots and sides are taken
    as independent (exact for one side; the two sides of a row are negatively dependent,
    which this neglects)."""
    from scipy.special import ndtr

    shift = np.asarray(shift, float)
    paths, steps, slots = shift.shape
    k, h = float(drift), float(threshold)
    m = int(cells)
    wd = 2.0 * h / (2 * m - 1)
    mid = np.arange(m) * wd
    diff = np.arange(-(m - 1), m) * wd                     # mid_j - mid_i
    survive = np.ones((paths, steps))
    for side in (1.0, -1.0):
        mu = side * shift                                  # (paths, steps, slots)
        v = np.zeros((paths, slots, m))
        v[:, :, 0] = 1.0
        alive = np.ones((paths, slots))
        for t in range(steps):
            measured = np.isfinite(mu[:, t])
            if not measured.any():
                survive[:, t] *= alive.prod(axis=1)
                continue
            mut = np.where(measured, mu[:, t], 0.0)[..., None]       # (paths, slots, 1)
            cdf_hi = ndtr(diff[None, None, :] + wd / 2 + k - mut)    # (paths, slots, 2m-1)
            cdf_lo = ndtr(diff[None, None, :] - wd / 2 + k - mut)
            band = cdf_hi - cdf_lo
            ij = (np.arange(m)[None, :] - np.arange(m)[:, None]) + (m - 1)  # j - i
            q = band[:, :, ij]                                           # (paths, slots, m, m)
            q[..., 0] = ndtr(wd / 2 - mid[None, None, :] + k - mut)
            nv = np.einsum("psi,psij->psj", v, q)
            lost = v.sum(axis=2) - nv.sum(axis=2)                       # alarm mass
            if t < start:   # a false alarm restarts the sums at 0
                nv[:, :, 0] += lost
            v = np.where(measured[..., None], nv, v)
            if t >= start:  # v: the sub-distribution of the runs without an alarm since start
                alive = v.sum(axis=2)
            survive[:, t] *= alive.prod(axis=1)
    out = 1.0 - survive
    out[:, :start] = 0.0
    return out
