"""The table of docs/defences.md: adaptive vs fixed policies against a switching attacker.

Paper scenario (W = V1 = I, V2 = 4 I, X0 = I), D = 0, 120 s flight (1200 steps of 0.1 s),
alpha = 0.1 for t < 60 s and 0.85 after; 200 runs, seed 2017. tr(Pi_k) depends only on the
mode path and the covariance recursion (eqs. 18-19), so the table is computed from mode
paths (simulation.inputs.draw_runs's attack and switch uniforms, the same for every
policy) and simulation.plain.kalman_covariances, without the closed-loop plant.

    python docs/defences_table.py        # ~3-5 min on a loaded 2-core machine
"""
from __future__ import annotations

import platform
import sys
import time

import numpy as np

from securetrack_cli.policy import adaptive
from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.model import chain
from securetrack_cli.policy import robust
from securetrack_cli.policy.evaluator import PolicyEvaluator
from securetrack_cli.simulation.inputs import draw_runs
from securetrack_cli.simulation.plain import kalman_covariances
from securetrack_cli.model.quadrotor import linear_model

RUNS, STEPS, TS, SEED, WAIT = 200, 1200, 0.1, 2017, 0
SCHEDULE = [(0.0, 0.1), (60.0, 0.85)]
SETTLE = 10.0


def main() -> None:
    t0 = time.time()
    a, _ = linear_model()
    n = a.shape[0]
    eye = np.eye(n)
    problem = EstimationProblem(a, eye, eye, eye, 4 * eye)
    evaluator = PolicyEvaluator(problem, 2, 1e-12, 100_000, "gradient")
    bound_d = robust.RegretBound(evaluator, WAIT)

    def opt(x):
        (p, q), js = bound_d.optimum(x)
        return p, q, js

    alpha_true = adaptive.alpha_schedule(SCHEDULE, STEPS, TS)
    alpha_avg = adaptive.time_average(SCHEDULE, STEPS * TS)
    # the adaptive policy's table: the optimum on a 0.01 alpha axis (as a sweep's)
    table_alpha = np.round(np.linspace(0.0, 1.0, 101), 12)
    table = np.array([opt(x)[:2] for x in table_alpha])
    low, high = SCHEDULE[0][1], SCHEDULE[1][1]
    rob = robust.minimax_regret(bound_d, low, high)
    wc = robust.worst_case(bound_d, low, high, rob.alphas)
    p_lo, q_lo, _ = opt(low)
    p_hi, q_hi, _ = opt(high)
    p_av, q_av, _ = opt(alpha_avg)
    print(f"optimal at {low}: ({p_lo:.4g}, {q_lo:.4g}); at {high}: ({p_hi:.4g}, {q_hi:.4g}); "
          f"at the time average {alpha_avg:g}: ({p_av:.4g}, {q_av:.4g})")
    print(f"robust [{low}, {high}]: minimax regret ({rob.p:.4f}, {rob.q:.4f}), regret "
          f"{rob.regret:.4f} at alpha {rob.alpha_worst:.4f}; worst case ({wc.p:.4g}, {wc.q:.4g}) "
          f"J_worst {wc.J_worst:.4f} (monotone violation {wc.monotone_violation:.1e})")
    draws = draw_runs(SEED, RUNS, range(RUNS), n, n, STEPS)
    attack = adaptive.attacks(draws.u_attack, alpha_true)
    us = draws.u_switch
    half = STEPS // 2
    oracle_p = np.where(np.arange(STEPS) < half - 1, p_lo, p_hi)  # policy k decides r_{k+1}
    oracle_q = np.where(np.arange(STEPS) < half - 1, q_lo, q_hi)
    modes = {
        "gps": chain.sample_modes(0.0, 1.0, WAIT, attack, us),
        "camera": chain.sample_modes(1.0, 0.0, WAIT, attack, us),
        f"optimal({alpha_avg:g})": chain.sample_modes(p_av, q_av, WAIT, attack, us),
        f"robust[{low},{high}]": chain.sample_modes(rob.p, rob.q, WAIT, attack, us),
        "oracle": adaptive.sample_scheduled_modes(attack, us, WAIT, oracle_p, oracle_q),
    }
    ad_modes, ahat, pol = adaptive.sample_adaptive_modes(
        attack, us, WAIT, table_alpha, table[:, 0], table[:, 1], adaptive.DEFAULT_WINDOW,
        adaptive.DEFAULT_PROBE, adaptive.Prior(alpha_avg))
    modes["adaptive"] = ad_modes
    t = np.arange(STEPS + 1) * TS
    first = (t >= SETTLE - 1e-9) & (t < 60.0 - 1e-9)
    second = t >= 60.0 + SETTLE - 1e-9
    every = t >= 0
    rows = {}
    for name, md in modes.items():
        tr = kalman_covariances(a, eye, eye, eye, 4 * eye, eye, md, WAIT)
        rows[name] = [(tr[:, sel].mean(axis=1).mean(),
                       tr[:, sel].mean(axis=1).std(ddof=1) / np.sqrt(RUNS))
                      for sel in (first, second, every)]
    print(f"\n{RUNS} runs x {STEPS} steps, seed {SEED}, D = {WAIT}; mean tr(Pi_k) +- s.e. over runs")
    print(f"{'policy':<20} {'10-60 s (a=0.1)':>18} {'70-120 s (a=0.85)':>19} {'0-120 s':>18}")
    for name, r in rows.items():
        print(f"{name:<20} " + " ".join(f"{m:>11.3f} +- {s:<5.3f}" for m, s in r))
    o, ad = rows["oracle"], rows["adaptive"]
    print(f"\nadaptive / oracle: first half {ad[0][0] / o[0][0]:.4f}, second half "
          f"{ad[1][0] / o[1][0]:.4f}")
    fixed = {k: v for k, v in rows.items() if k not in ("oracle", "adaptive")}
    best = min(fixed, key=lambda k: fixed[k][2][0])
    print(f"best fixed policy over the flight: {best} {fixed[best][2][0]:.3f}; adaptive "
          f"{ad[2][0]:.3f} ({'beats' if ad[2][0] < fixed[best][2][0] else 'does NOT beat'} it)")
    switch_k = np.argmax(pol[:, half:, 0] > 0.5, axis=1)
    print(f"detection: p_k > 0.5 after the switch at 60 s in median {np.median(switch_k) * TS:.1f} s "
          f"(5-95 %: {np.percentile(switch_k, 5) * TS:.1f}-{np.percentile(switch_k, 95) * TS:.1f} s);"
          f" alpha_hat mean at 59.9 s {ahat[:, half - 1].mean():.3f}, at 120 s {ahat[:, -1].mean():.3f}")
    print(f"GPS share of steps in the second half: adaptive {np.mean(ad_modes[:, half:] <= 2):.3f}")
    print(f"\n{platform.platform()}, python {sys.version.split()[0]}, {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
