"""The textbook yardsticks of the Monte Carlo (tests and benchmarks/bench_simulate.py; the
production path never uses them): :func:`simulate_plain`, the closed loop one run and one
step at a time with the formulas of eqs. (15), (17)-(19) written out, and the covariance
recursion of eqs. (18)-(19) alone for given mode paths (:func:`filter_covariances`, the
paper's two sensors: :func:`kalman_covariances`).
"""
from __future__ import annotations

import numpy as np

from ..model.system import System
from . import tracker as control
from .inputs import Draws, SensorLayout, SimulationInputs, block_diagonal, square_root_factor, mode_dtype, as_policy
from .plant import check_plant, nonlinear_step
from .tracker import Tracker


def simulate_plain(inputs: SimulationInputs, policy, alpha: float, wait: int,
                   draws: Draws, plant: str = "linear") -> dict:
    """The same closed loop one run and one step at a time with the textbook formulas
    (eqs. 15, 17-19 via :func:`control.tracking_input`), its own sampling of the sensor
    chain and the jam chain (plain loops over the rules of :mod:`inputs`) and each
    mode's stacked C_r, R_r built here from the sensors: the yardstick of
    :func:`montecarlo.simulate_batch` for tests and benchmarks; never used by
    :func:`montecarlo.run_policies`."""
    check_plant(inputs, plant)
    system = inputs.system
    P = as_policy(policy, system.n_selectable)
    waits = system.waits(wait)
    sel = [system.sensors[i] for i in system.selectable]
    always = [system.sensors[i] for i in system.always_on]
    b_sel = max(s.rows for s in sel)
    a, b = inputs.A, inputs.B
    steps = inputs.steps
    runs, n = draws.z0.shape
    pos = list(inputs.position_index)
    s, ell, z = control.lqr_steady_state(a, b, inputs.Q, inputs.R)
    tracker = Tracker.build(inputs)  # for the (extended) reference and q only
    d, qff = tracker.d, tracker.qff
    fw, fx0 = np.linalg.cholesky(inputs.W), square_root_factor(inputs.X0)
    c_mem = system.attack.memory
    infl = system.attack.inflation
    layout = SensorLayout.build(system, wait)   # only to number the modes in the output
    out = dict(position=np.empty((runs, steps + 1, len(pos))),
               trace_cov=np.empty((runs, steps + 1)), cost=np.zeros(runs),
               sensor=np.empty((runs, steps), dtype=mode_dtype(layout.n_modes)),
               attack=np.empty((runs, steps), dtype=bool))
    for i in range(runs):
        x = fx0 @ draws.z0[i]
        xhat = np.zeros(n)
        pi = inputs.X0.copy()
        total = 0.0
        cur, ph, jam = 0, 0, False
        for k in range(steps):
            # the chains: jam every step; the sensor moves after its measuring phase
            u_a, u_s = draws.u_attack[i, k], draws.u_switch[i, k]
            if k == 0:
                jam = u_a < alpha
            else:
                jam = u_a < (alpha + c_mem * (1 - alpha) if jam else alpha * (1 - c_mem))
                if ph == waits[cur]:
                    acc, nxt = 0.0, cur
                    for j in range(len(waits)):
                        if j == cur:
                            continue
                        acc += P[cur, j]
                        if u_s < acc:
                            nxt = j
                            break
                    cur, ph = nxt, 0
                else:
                    ph += 1
            out["attack"][i, k] = jam
            out["sensor"][i, k] = layout.code[cur][ph, int(jam)]
            out["position"][i, k] = x[pos]
            out["trace_cov"][i, k] = np.trace(pi)
            u = control.tracking_input(xhat, d[k + 1], qff[k + 1], b, s, ell, a)
            e = x - d[k]
            total += e @ inputs.Q @ e + u @ inputs.R @ u
            # this step's measurement: stacked rows of the active and always-on sensors
            cs, rs, vs = [], [], []
            active = [(sel[cur], 0)] if ph == waits[cur] else []
            offs = np.cumsum([b_sel] + [t.rows for t in always])
            for sensor, off in active + list(zip(always, offs)):
                if jam and sensor.jam == "loss":
                    continue
                r_s = sensor.noise * (infl if jam and sensor.jam == "noise" else 1.0)
                cs.append(sensor.c)
                rs.append(r_s)
                vs.append(np.linalg.cholesky(r_s) @ draws.zv[i, k, off:off + sensor.rows])
            if cs:
                c = np.vstack(cs)
                rr = block_diagonal(rs)
                y = c @ x + np.concatenate(vs)
                lt = c @ pi @ c.T + rr                            # eq. (19)
                gain = pi @ c.T @ np.linalg.inv(lt)               # K_k
                xhat_next = a @ (xhat + gain @ (y - c @ xhat)) + b @ u            # eq. (17)
                pi = a @ pi @ a.T + inputs.W - a @ pi @ c.T @ np.linalg.inv(lt) @ c @ pi @ a.T  # eq. (18)
            else:
                xhat_next = a @ xhat + b @ u
                pi = a @ pi @ a.T + inputs.W
            pi = 0.5 * (pi + pi.T)
            xhat = xhat_next
            if plant == "linear":
                x = a @ x + b @ u + fw @ draws.zw[i, k]
            else:
                x = nonlinear_step(x[None], u[None], inputs.params,
                                   inputs.sample_time)[0] + fw @ draws.zw[i, k]
        out["position"][i, steps] = x[pos]
        out["trace_cov"][i, steps] = np.trace(pi)
        out["cost"][i] = total / steps
    out["error"] = np.linalg.norm(out["position"] - d[None, :steps + 1, pos], axis=2)
    return out


def paper_layout(c: np.ndarray, v1: np.ndarray, v2: np.ndarray, wait: int) -> SensorLayout:
    """The layout of the paper's two sensors (GPS: jam loss, camera with wait D, one C)."""
    a = np.zeros((c.shape[1], c.shape[1]))
    return SensorLayout.build(System.paper(a, np.eye(c.shape[1]), c, v1, v2), wait)


def kalman_covariances(a: np.ndarray, w: np.ndarray, c: np.ndarray, v1: np.ndarray,
                       v2: np.ndarray, x0: np.ndarray, modes: np.ndarray,
                       wait: int) -> np.ndarray:
    """tr(Pi_k), k = 0..K, of eqs. (18)-(19) for paper mode paths ``modes`` (runs, K),
    1-based (eq. 5's numbering). Returns (runs, K+1). See :func:`filter_covariances`."""
    return filter_covariances(a, w, x0, modes, paper_layout(c, v1, v2, wait))


def filter_covariances(a: np.ndarray, w: np.ndarray, x0: np.ndarray, modes: np.ndarray,
                       layout: SensorLayout) -> np.ndarray:
    """tr(Pi_k), k = 0..K, of eqs. (18)-(19) for mode paths ``modes`` (runs, K) of
    ``layout``. Vectorised over runs (the recursion depends on the modes only)."""
    runs, steps = modes.shape
    out = np.empty((runs, steps + 1))
    pi = np.broadcast_to(x0, (runs,) + x0.shape).copy()
    out[:, 0] = np.trace(pi, axis1=1, axis2=2)
    for k in range(steps):
        pi, _ = _covariance_step(pi, modes[:, k], layout.patterns, a, w)
        out[:, k + 1] = np.trace(pi, axis1=1, axis2=2)
    return out


def _covariance_step(pi, r, patterns, a, w):
    """Pi_{k+1} of eq. (18) for all runs, and the Kalman gains G = Lt^-1 C_r Pi (so
    K_k = G') of the measuring runs: returns (Pi_next, [(pattern, idx, G), ...]) by mode."""
    filt = pi.copy()
    gains = []
    for mode, pat in patterns.items():
        idx = np.flatnonzero(r == mode)
        if idx.size == 0:
            continue
        p_ = pi[idx]
        cp = pat.c @ p_                               # C Pi       (k, b, n)
        lt = cp @ pat.c.T + pat.r                     # eq. (19)  C Pi C' + R_r
        g = np.linalg.solve(lt, cp)                   # Lt^-1 C Pi = K_k'
        filt[idx] = p_ - np.swapaxes(cp, 1, 2) @ g    # Pi - Pi C' Lt^-1 C Pi
        gains.append((pat, idx, g))
    nxt = a @ filt @ a.T + w                          # eq. (18)
    return 0.5 * (nxt + np.swapaxes(nxt, 1, 2)), gains

