"""simulate on issue 11's general scenario: per-sensor C, always-on sensors, bursty and
noise jamming, N selectable sensors, generic linear plants; and the paper scenario
unchanged bit for bit."""
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from securetrack_cli import bound, chain, config, model, simulate as sm
from securetrack_cli.scenario import Attack, Plant, Sensor, System

DATA = Path(__file__).with_name("data")
KEYS = ("position", "error", "trace_cov", "sensor", "attack", "cost")


# ------------------------------------------------------------------ the paper, bit for bit


def _baseline_cases():
    sys.path.insert(0, str(DATA))
    try:
        import make_simulate_baseline as mb
    finally:
        sys.path.pop(0)
    return mb


def _case_inputs(mb, duration, overrides):
    scen = config.default_scenario()
    scen = scen.with_updates(simulation=dataclasses.replace(scen.simulation, duration=duration))
    inputs = sm.SimulationInputs.from_scenario(scen)
    if not overrides:
        return inputs
    mats = scen.matrices()
    kw = {k: v for k, v in overrides.items() if k in ("W", "V1", "V2", "X0", "Q", "R")}
    return sm.SimulationInputs.from_matrices(
        A=mats["A"], B=mats["B"], C=mats["C"], **{"W": mats["W"], "V1": mats["V1"],
                                                 "V2": mats["V2"], "X0": mats["X0"],
                                                 "Q": inputs.Q, "R": inputs.R, **kw},
        params=inputs.params, sample_time=inputs.sample_time, center=inputs.center,
        radius=inputs.radius, period=overrides.get("period", inputs.period), duration=duration)


@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_paper_scenario_is_bit_for_bit_todays(case):
    """The default scenario through the generalised code gives exactly the arrays the code
    before issue 11 wrote (tests/data/simulate_baseline.npz, made at commit 98ca2dd):
    linear (4 and 2 policies, D = 2 and 0, chunked and not) and nonlinear."""
    mb = _baseline_cases()
    duration, overrides, policies, alpha, wait, runs, seed, plant, chunk = mb.CASES[case]
    base = np.load(DATA / "simulate_baseline.npz")
    res = sm.run_policies(_case_inputs(mb, duration, overrides), policies, alpha, wait, runs,
                          seed, plant=plant, chunk_runs=chunk)
    assert np.array_equal(res.time, base[f"{case}/time"])
    assert np.array_equal(res.reference, base[f"{case}/reference"])
    for name, pr in res.policies.items():
        for key in KEYS:
            want = base[f"{case}/{name}/{key}"]
            got = getattr(pr, key)
            assert got.dtype == want.dtype and np.array_equal(got, want), (name, key)
        assert pr.J_bound == float(base[f"{case}/{name}/J_bound"])
