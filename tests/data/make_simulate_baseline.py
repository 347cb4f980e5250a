"""Writes tests/data/simulate_baseline.npz: the Monte Carlo outputs of the paper scenario
as computed by the paper-only simulator (the code at commit 98ca2dd).

Kept for provenance only (it runs against the API of 98ca2dd, e.g. `git worktree add`
that commit): tests/test_simulate_general.py compares today's run_policies against the
saved arrays (CASES is read from here). Re-running it on newer code would overwrite the
yardstick with the code under test; do not.
"""
import dataclasses
from pathlib import Path

import numpy as np
from securetrack_cli.scenario.load import with_updates

from securetrack_cli.scenario import load
from securetrack_cli.simulation import montecarlo as sm
from securetrack_cli.simulation.inputs import SimulationInputs

GENTLE = dict(W=np.diag([1e-2] * 3 + [1e-6] * 3 + [1e-2] * 3 + [1e-6] * 3),
              V1=1e-2 * np.eye(12), V2=4e-2 * np.eye(12), X0=1e-4 * np.eye(12),
              Q=np.diag([0.1] * 3 + [30.0] * 3 + [3.0] * 3 + [1.0] * 3),
              R=np.diag([1.0, 100.0, 100.0, 100.0]), period=120.0)

CASES = {
    # name: (duration, overrides of SimulationInputs, policies, alpha, wait, runs, seed, plant, chunk)
    "a": (15.0, {}, {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "mixed": (0.3, 0.6),
                     "periodic": (1.0, 1.0)}, 0.3, 2, 7, 11, "linear", 3),
    "b": (12.0, {}, {"optimal": (0.0, 1.0), "p=0.7,q=0.2": (0.7, 0.2)}, 0.6, 0, 5, 2017,
          "linear", 125),
    "c": (5.0, GENTLE, {"gps": (0.0, 1.0), "mixed": (0.5, 0.5)}, 0.2, 1, 3, 5,
          "nonlinear", 2),
}


def run_case(duration, overrides, policies, alpha, wait, runs, seed, plant, chunk):
    scen = load.default_scenario()
    scen = with_updates(scen, simulation=dataclasses.replace(scen.simulation, duration=duration))
    inputs = SimulationInputs.from_scenario(scen)
    if overrides:
        inputs = dataclasses.replace(inputs, **overrides)
    return sm.run_policies(inputs, policies, alpha, wait, runs, seed, plant=plant,
                           chunk_runs=chunk)


def main() -> None:
    out = {}
    for case, spec in CASES.items():
        res = run_case(*spec)
        out[f"{case}/time"] = res.time
        out[f"{case}/reference"] = res.reference
        for name, pr in res.policies.items():
            for key in ("position", "error", "trace_cov", "sensor", "attack", "cost"):
                out[f"{case}/{name}/{key}"] = getattr(pr, key)
            out[f"{case}/{name}/J_bound"] = np.array(pr.J_bound)
    np.savez_compressed(Path(__file__).with_name("simulate_baseline.npz"), **out)


if __name__ == "__main__":
    main()
