"""The numpy closed loop of a flight: the tracker (eq. 15, or the time-varying gain and feed-forward
of :mod:`ltv`), the Kalman filter of eqs. (17)-(19) or the extended one (its time update
in :mod:`ekf`) and the plant (linear, eq. 1, or the quadrotor's rigid body, eqs. 25-26),
with the integrity attack (:mod:`spoof`): the spoofed readings, the residual detector and
its reaction, all runs of a chunk at once (numpy, grouped by each step's mode).

It flies what the compiled loops do not: the default (hover + kf without
``simulation.spoof`` or ``simulation.detector``) flies in :mod:`kernel`, the linear plant
with the kf under a bias, ramp, replay or flip spoof or a detector in :mod:`guarded`; this
loop is their reference in the tests. The draws, the
mode path of the policy and the formulas are those of :mod:`montecarlo`: with no spoof
and no alarm the runs equal the kernel's to rounding (the tests check it). A run whose
state stops being finite is frozen as NaN; under the EKF it is no longer updated.

Per step k and mode r (rows C_r, R_r; innovation r = C_r (x - x^) + F_r z_v, eq. 19):
    S = C_r Pi C_r' + R_r;  spoofed rows: r + offset_k (bias, ramp), the recorded reading
    minus C x^ (replay), -r_s (flip: r_s the innovation of a filter fed the true readings
    with the same updates, the spoofer's own), r + the offset of
    :func:`stealthy.stealthy_step` (stealthy: called once per step with the modes flown);
    g_k = r_T' S_TT^-1 r_T on the tested rows T; the alarm (chi2 or cusum, :mod:`spoof`);
    update on the kept rows K (all; without T at a rejected step):
    x^_f = x^ + Pi C_K' S_KK^-1 r_K,  Pi_f = Pi - Pi C_K' S_KK^-1 C_K Pi,
    then the time update of :func:`ekf.time_update` (kf: Pi+ = A Pi_f A' + W,
    x^+ = A x^_f + B u; ekf: through the nonlinear step and its Jacobian).
Under the EKF the innovation covariance S is the EKF's (its Pi): the detector's law is
then chi2 only as far as the linearisation holds.
"""
from __future__ import annotations

import numpy as np

from .ekf import check_estimator, predict, rows_times, time_update
from .inputs import Draws, SensorLayout, SimulationInputs, square_root_factor, mode_dtype
from .rows import labelled_rows
from .spoof import Detector, Integrity
from .stealthy import initial_state, stealthy_law, stealthy_step


def tested_slots(system, tested) -> dict[tuple[int, int], int]:
    """The cusum's slot of each tested (sensor, row): 0, 1, ... in sensor then row order."""
    return {(i, j): k for k, (i, j) in enumerate(
        (i, j) for i in sorted(tested) for j in range(system.sensors[i].rows))}


def whitened(s: np.ndarray, r: np.ndarray) -> np.ndarray:
    """z = L^-1 r with S = L L' (Cholesky), per run: s (K, b, b), r (K, b) -> (K, b).
    A run whose S is not positive definite (an EKF's covariance blown up by a run going
    astray) gets NaN: it is not tested."""
    try:
        return np.linalg.solve(np.linalg.cholesky(s), r[..., None])[..., 0]
    except np.linalg.LinAlgError:
        z = np.full(r.shape, np.nan)
        for i in range(s.shape[0]):
            try:
                z[i] = np.linalg.solve(np.linalg.cholesky(s[i]), r[i])
            except np.linalg.LinAlgError:
                pass
        return z


def sensor_columns(system, sensor: int) -> np.ndarray:
    """The noise-draw columns of one sensor's rows (inputs' module docstring)."""
    if sensor in system.selectable:
        return np.arange(system.sensors[sensor].rows)
    off = max(system.sensors[i].rows for i in system.selectable)
    for i in system.always_on:
        if i == sensor:
            return np.arange(off, off + system.sensors[i].rows)
        off += system.sensors[i].rows
    raise ValueError(f"sensor {sensor} is not a sensor of the system")


def fly(inputs: SimulationInputs, tracker, modes: np.ndarray, attack: np.ndarray,
        draws: Draws, layout: SensorLayout, integrity: Integrity | None,
        plant: str = "linear", estimator: str = "kf", law: np.ndarray | None = None) -> dict:
    """The runs of ``draws`` on the base mode path ``modes`` (runs, steps) of a policy
    (jam path ``attack``) under ``integrity`` (None: no spoof, no detector). ``tracker``:
    anything with K ((l, n) or (steps, l, n)), ff (steps, l) and d (steps+2, n);
    ``estimator`` kf or ekf. Returns the PolicyRun arrays (position, error, trace_cov,
    sensor: the modes flown, attack, cost) and ``statistic`` (runs, steps; g_k, NaN where
    no tested row measured), ``alarm`` (runs, steps) bool. ``law`` (n_modes + 1,): the
    stationary probability of each mode, the stealthy spoofer's knowledge of the future
    (None: every mode alike)."""
    check_estimator(estimator)
    system = inputs.system
    if integrity is None:
        integrity = Integrity(None, Detector("none", ()))
    spoof, det = integrity.spoof, integrity.detector
    w = inputs.W
    steps, dt = inputs.steps, inputs.sample_time
    runs, n = draws.z0.shape
    rows = labelled_rows(system, layout)
    tested = set(det.sensors)
    # cusum sums, one pair per tested (sensor, row)
    slot = tested_slots(system, tested)
    c_plus = np.zeros((runs, max(len(slot), 1)))
    c_minus = np.zeros_like(c_plus)
    tau = det.chi2_thresholds(max(1, len(slot)))
    code = layout.code
    waits = np.asarray(layout.waits)
    # the spoof: per mode, the positions of the corrupted rows and their index in spoof.rows
    window = np.zeros(steps, bool) if spoof is None else spoof.active(steps)
    offset = None if spoof is None else spoof.offset(steps, dt)
    spoofed, recorded = {}, None
    if spoof is not None:
        for m, lr in rows.items():
            hit = (lr.sensor == spoof.sensor) & np.isin(lr.row, spoof.rows)
            if hit.any():
                spoofed[m] = (np.flatnonzero(hit), np.searchsorted(spoof.rows, lr.row[hit]))
        sen = system.sensors[spoof.sensor]
        rec_c = np.asarray(sen.c)[spoof.rows]
        rec_f = square_root_factor(np.asarray(sen.noise))[spoof.rows]
        rec_cols = sensor_columns(system, spoof.sensor)
        recorded = np.empty((runs, steps, spoof.rows.size)) if spoof.kind == "replay" else None

    stealthy = None
    if spoof is not None and spoof.kind == "stealthy":
        stealthy = stealthy_law(inputs, tracker, layout, spoof, det, law)
        attacker = initial_state(stealthy, inputs.X0, runs)
    x = np.einsum("ij,kj->ik", draws.z0, square_root_factor(inputs.X0))
    xhat = np.zeros((runs, n))
    # flip: the spoofer's own filter on the true readings (same updates), whose innovation
    # it reverses (Guo et al.: the reversed innovation keeps the law N(0, S))
    shadow = np.zeros((runs, n)) if spoof is not None and spoof.kind == "flip" else None
    mean = inputs.initial_mean(tracker.d[0])
    if mean is not None:  # simulation.initial: the runs and the filters start from the mean
        x, xhat = x + mean, xhat + mean
        shadow = None if shadow is None else shadow + mean
    pi = np.broadcast_to(np.asarray(inputs.X0, float), (runs, n, n)).copy()
    fw = square_root_factor(w)
    ff, d = np.asarray(tracker.ff, float), np.asarray(tracker.d, float)
    kgain = np.asarray(tracker.K, float)
    alive = np.ones(runs, bool)
    # the EKF's covariance depends on the state: a dead run's is NaN, it is not updated
    live = estimator == "ekf" and plant != "linear"
    pos = list(inputs.position_index)
    position = np.empty((runs, steps + 1, len(pos)))
    trace_cov = np.empty((runs, steps + 1))
    cost = np.zeros(runs)
    statistic = np.full((runs, steps), np.nan)
    alarm = np.zeros((runs, steps), bool)
    flown = np.empty((runs, steps), np.int64)
    # switch's override of the policy's chain
    held = np.zeros(runs, bool)
    held_s = np.zeros(runs, np.int64)
    held_ph = np.zeros(runs, np.int64)
    hold_left = np.zeros(runs, np.int64)
    q, rw = np.asarray(inputs.Q), np.asarray(inputs.R)
    for k in range(steps):
        position[:, k] = x[:, pos]
        trace_cov[:, k] = np.trace(pi, axis1=1, axis2=2)
        u = ff[k] - rows_times(xhat, kgain[k] if kgain.ndim == 3 else kgain)  # eq. (15)
        e = x - d[k]
        cost += np.einsum("ij,jk,ik->i", e, q, e) + np.einsum("ij,jk,ik->i", u, rw, u)
        mode = modes[:, k].astype(np.int64)
        if held.any():
            idx = np.flatnonzero(held)
            mode[idx] = [code[s][ph, int(j)] for s, ph, j in
                         zip(held_s[idx], held_ph[idx], attack[idx, k])]
        flown[:, k] = mode
        if stealthy is not None:
            attacker, push = stealthy_step(stealthy, attacker, k, mode)
        if recorded is not None:
            recorded[:, k] = rows_times(x, rec_c) + rows_times(draws.zv[:, k][:, rec_cols], rec_f)
        xf = xhat.copy()
        pf = pi.copy()
        sf = None if shadow is None else shadow.copy()
        alarmed = np.zeros(runs, bool)
        for m in np.unique(mode):
            lr = rows.get(int(m))
            if lr is None:
                continue
            idx = np.flatnonzero((mode == m) & alive) if live else np.flatnonzero(mode == m)
            if idx.size == 0:
                continue
            c = lr.c
            noise = rows_times(draws.zv[idx, k][:, lr.cols], lr.f)
            innov = rows_times(x[idx] - xhat[idx], c) + noise
            if shadow is not None:
                innov_s = rows_times(x[idx] - shadow[idx], c) + noise
            if window[k] and int(m) in spoofed:
                at, which = spoofed[int(m)]
                if spoof.kind in ("bias", "ramp"):
                    innov[:, at] += offset[k, which]
                elif spoof.kind == "stealthy":
                    innov[:, at] += push[idx][:, which]
                elif spoof.kind == "flip":   # minus the innovation of the true readings
                    innov[:, at] = -innov_s[:, at]
                else:  # replay: the recorded reading minus the prediction C x^
                    innov[:, at] = recorded[idx, k - spoof.lag][:, which] \
                        - rows_times(xhat[idx], c[at])
            cp = c @ pi[idx]               # C Pi
            s_full = cp @ c.T + lr.r          # eq. (19)
            t_rows = np.flatnonzero(np.isin(lr.sensor, list(tested)))
            bad = np.zeros(idx.size, bool)
            if t_rows.size:
                z = whitened(s_full[:, t_rows][:, :, t_rows], innov[:, t_rows])
                g = np.sum(z * z, axis=1)
                statistic[idx, k] = g
                if det.kind == "chi2":
                    bad = g > tau[t_rows.size]
                elif det.kind == "cusum":
                    sl = [slot[(int(lr.sensor[t]), int(lr.row[t]))] for t in t_rows]
                    held_z = np.isnan(z)   # no test (S not positive definite): sums kept
                    cpl = np.where(held_z, c_plus[idx][:, sl],
                                   np.maximum(0.0, c_plus[idx][:, sl] + z - det.drift))
                    cmi = np.where(held_z, c_minus[idx][:, sl],
                                   np.maximum(0.0, c_minus[idx][:, sl] - z - det.drift))
                    bad = np.any((cpl > det.threshold) | (cmi > det.threshold), axis=1)
                    cpl[bad] = 0.0
                    cmi[bad] = 0.0
                    c_plus[np.ix_(idx, sl)] = cpl
                    c_minus[np.ix_(idx, sl)] = cmi
                    c_plus[idx[bad]] = 0.0
                    c_minus[idx[bad]] = 0.0
                alarm[idx, k] = bad
                alarmed[idx] = bad
            groups = [(np.ones(idx.size, bool), np.arange(c.shape[0]))]
            if det.on_alarm == "reject" and bad.any():
                keep = np.setdiff1d(np.arange(c.shape[0]), t_rows)
                groups = [(~bad, np.arange(c.shape[0])), (bad, keep)]
            for sel, kept in groups:
                if not sel.any() or kept.size == 0:
                    continue
                ii = idx[sel]
                cpk = cp[sel][:, kept]
                sk = s_full[sel][:, kept][:, :, kept]
                gain_t = np.linalg.solve(sk, cpk)                    # S^-1 C Pi
                xf[ii] += np.einsum("rkj,rk->rj", gain_t, innov[sel][:, kept])
                if shadow is not None:
                    sf[ii] += np.einsum("rkj,rk->rj", gain_t, innov_s[sel][:, kept])
                pf[ii] -= np.swapaxes(cpk, 1, 2) @ gain_t
        xhat, pi, x = time_update(inputs, xf, pf, u, x, alive, plant, estimator)
        if shadow is not None:
            shadow = predict(inputs, sf, u, plant, estimator)
        x = x + rows_times(draws.zw[:, k], fw)                       # eq. (1)
        alive &= np.all(np.isfinite(x), axis=1)
        if live:
            alive &= np.all(np.isfinite(xhat), axis=1) & np.all(np.isfinite(pi), axis=(1, 2))
        x[~alive] = np.nan
        if det.on_alarm == "switch":
            # a held cycle ends: restart it while the hold lasts, else back to the policy
            idx = np.flatnonzero(held)
            end = held_ph[idx] == waits[held_s[idx]]
            held_ph[idx] = np.where(end, 0, held_ph[idx] + 1)
            hold_left[idx] -= 1
            held[idx[end & (hold_left[idx] <= 0)]] = False
            new = alarmed & ~held
            held_s[new], held_ph[new] = det.switch_to, 0
            held[new] = True
            hold_left[alarmed] = det.hold
    position[:, steps] = x[:, pos]
    trace_cov[:, steps] = np.trace(pi, axis1=1, axis2=2)
    error = np.linalg.norm(position - d[None, :steps + 1, pos], axis=2)
    return dict(position=position, error=error, trace_cov=trace_cov,
                sensor=flown.astype(mode_dtype(layout.n_modes)), attack=attack,
                cost=cost / steps, statistic=statistic, alarm=alarm)

