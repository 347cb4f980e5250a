"""The worked example of docs/tracking.md (tracking past hover): the paper's physics and
sensors with physically sized noises (configs/nonlinear-demo.yaml) at alpha = 0.2, D = 0,
laps of 120, 60 and 30 s on the nonlinear plant, hover + kf against trajectory + ekf.

    python docs/tracking_example.py [--runs N] [--grid STEP] [--figure OUT.png]

Prints the Monte Carlo table (RMS tracking error, diverged runs per policy) and the bound
along the lap (J_est of the hover model against the time average J_traj of the
trajectory model's bound, bound.periodic), with the (p, q) that minimises each on a grid
of step STEP (p = 0 flies the GPS for ever: every q ties, the first is shown); draws the figure (default docs/figures/tracking-past-hover.png).
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import yaml

import securetrack_cli as st
from securetrack_cli.bound.periodic import j_est_periodic
from securetrack_cli.bound.solve import j_est_matrices
from securetrack_cli.scenario.load import parse_config
from securetrack_cli.simulation.inputs import SimulationInputs, as_policy
from securetrack_cli.simulation.ltv import lap_jacobians

ROOT = Path(__file__).resolve().parents[1]
PERIODS = (120.0, 60.0, 30.0)
FLIGHTS = (("hover", "kf"), ("trajectory", "ekf"))
POLICIES = ("optimal", "gps", "camera", "p=0.3,q=0.6")


def scenario(period: float):
    data = yaml.safe_load((ROOT / "configs" / "nonlinear-demo.yaml").read_text())
    data["simulation"]["reference"]["period"] = period
    data["name"] = f"tracking-{period:g}s"
    return parse_config(data, source="tracking_example")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--grid", type=float, default=0.2)
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "tracking-past-hover.png"))
    args = ap.parse_args()
    results = {}
    print(f"Monte Carlo: alpha = 0.2, D = 0, {args.runs} runs x 120 s, nonlinear plant")
    print("| lap | policy | hover+kf RMS [m] | trajectory+ekf RMS [m] | hover+kf RMS>10s | "
          "trajectory+ekf RMS>10s | diverged hover+kf | diverged trajectory+ekf |")
    print("|---|---|---|---|---|---|---|---|")
    for period in PERIODS:
        sc = scenario(period)
        rows = {}
        for controller, estimator in FLIGHTS:
            t0 = time.time()
            data = st.run_simulation(sc, policies=list(POLICIES), alpha=0.2, wait=0,
                                     runs=args.runs, plant="nonlinear", controller=controller,
                                     estimator=estimator)
            rows[controller] = ({r["policy"]: r for r in st.summarize(data)}, data,
                                time.time() - t0)
        results[period] = rows
        for name in POLICIES:
            h, t = rows["hover"][0][name], rows["trajectory"][0][name]
            print(f"| {period:g} s | {name} (p={h['p']:.2f}, q={h['q']:.2f}) | "
                  f"{h['rms_error']:.3f} | {t['rms_error']:.3f} | {h['rms_error_settled']:.3f} | "
                  f"{t['rms_error_settled']:.3f} | {h['diverged_runs']} | {t['diverged_runs']} |")
    print()
    print("Bound along the lap: J_est (hover model, eq. 22) and J_traj (time average of the "
          "bound with the lap's A_k)")
    print("| lap | policy | J_est hover | J_traj | tr(Pi) ss trajectory+ekf | grid argmin J_est "
          "(p, q) -> J | grid argmin J_traj (p, q) -> J |")
    print("|---|---|---|---|---|---|---|")
    grid = np.round(np.arange(0.0, 1.0 + 1e-9, args.grid), 10)
    for period in PERIODS:
        sc = scenario(period)
        system = sc.system()
        a_lap = lap_jacobians(SimulationInputs.from_scenario(sc))
        points = [(p, q) for p in grid for q in grid if p + q > 0]
        mats = np.stack([as_policy(pq, 2) for pq in points])
        j_hover = np.asarray(j_est_matrices(system, mats, alpha=0.2, wait=0), float)
        j_traj = np.array([j_est_periodic(system, m, 0.2, 0, a_lap) for m in mats])
        best_h, best_t = points[int(np.argmin(j_hover))], points[int(np.argmin(j_traj))]
        summ = results[period]["trajectory"][0]
        for name in POLICIES:
            r = summ[name]
            P = as_policy((r["p"], r["q"]), 2)
            jt = j_est_periodic(system, P, 0.2, 0, a_lap)
            print(f"| {period:g} s | {name} | {r['J_bound']:.5f} | {jt:.5f} | "
                  f"{r['trace_cov_ss']:.5f} | ({best_h[0]:.2f}, {best_h[1]:.2f}) -> "
                  f"{j_hover.min():.5f} | ({best_t[0]:.2f}, {best_t[1]:.2f}) -> "
                  f"{j_traj.min():.5f} |")
    draw(results, args.figure)


def draw(results, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(PERIODS), figsize=(4.2 * len(PERIODS), 7.6))
    for col, period in enumerate(PERIODS):
        ax, ax2 = axes[0, col], axes[1, col]
        for controller, style in (("hover", "tab:red"), ("trajectory", "tab:blue")):
            rows, data, _ = results[period][controller]
            pol = data.policies["optimal"]
            ref = data.reference
            label = "hover + kf" if controller == "hover" else "trajectory + ekf"
            pos = pol["position"][0]
            ax.plot(pos[:, 0], pos[:, 1], color=style, lw=1.0, label=f"{label} (run 0)")
            err = np.sqrt(np.nanmean(pol["error"] ** 2, axis=0))
            lost = rows["optimal"]["diverged_runs"]
            ax2.plot(data.time, err, color=style, lw=1.2,
                     label=f"{label}: {lost} diverged (not in the RMS)")
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8, label="reference")
        ax.set_aspect("equal", "datalim")
        ax.set_title(f"lap {period:g} s, policy optimal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax2.set_yscale("log")
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("RMS position error over the runs kept [m]")
        ax.legend(fontsize=7, loc="lower left")
        ax2.legend(fontsize=7)
    fig.suptitle("Nonlinear quadrotor, alpha = 0.2, D = 0: hover LQR + KF against "
                 "trajectory TV-LQR + EKF")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
