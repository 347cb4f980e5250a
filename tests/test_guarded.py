"""The compiled integrity loop (:mod:`simulation.guarded`) against the numpy reference
:func:`flight.fly` on every spoof kind x detector x reaction, and a run nothing touched
against the compiled kernel bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from securetrack_cli.simulation.flight import fly
from securetrack_cli.simulation.montecarlo import simulate_batch
from securetrack_cli.simulation.spoof import Detector, Integrity, Spoof

from test_integrity import _setup, planar

RUNS = 12
POLICY = (0.3, 0.6)
ALPHA = 0.2


@pytest.fixture(scope="module")
def setup():
    """The planar scenario (GPS and camera on x, y; two covariance blocks) at wait 1 (a
    phase without a reading), its base mode paths and jam paths."""
    inputs, tracker, layout, draws = _setup(planar(duration=4.0), RUNS, seed=5, wait=1)
    base = simulate_batch(inputs, tracker, POLICY, ALPHA, 1, draws, layout=layout)
    return inputs, tracker, layout, draws, base


def _spoof(kind, inputs):
    start = 12
    rows = np.array([0]) if kind in ("bias", "ramp") else np.array([0, 1])
    return Spoof(0, rows, kind, start, inputs.steps, start * inputs.sample_time,
                 np.array([4.0]) if kind == "bias" else None,
                 np.array([3.0]) if kind == "ramp" else None, 8 if kind == "replay" else 0)


DETECTORS = [Detector("none", (0,)),
             Detector("chi2", (0,), level=0.02),
             Detector("chi2", (0,), level=0.02, on_alarm="reject"),
             Detector("chi2", (0,), level=0.02, on_alarm="switch", hold=6, switch_to=1),
             Detector("cusum", (0,), drift=0.5, threshold=3.0),
             Detector("cusum", (0,), drift=0.5, threshold=3.0, on_alarm="reject"),
             Detector("cusum", (0, 1), drift=0.5, threshold=3.0, on_alarm="switch", hold=4,
                      switch_to=1)]


@pytest.mark.parametrize("kind", [None, "bias", "ramp", "replay", "flip"])
def test_the_compiled_loop_flies_as_the_numpy_loop(setup, kind):
    inputs, tracker, layout, draws, base = setup
    modes = base["sensor"].astype(np.int64)
    spoof = None if kind is None else _spoof(kind, inputs)
    alarms = 0
    for det in DETECTORS:
        integrity = Integrity(spoof, det)
        got = simulate_batch(inputs, tracker, POLICY, ALPHA, 1, draws, layout=layout,
                             integrity=integrity)
        ref = fly(inputs, tracker, modes, base["attack"], draws, layout, integrity)
        where = f"{kind} {det.kind} {det.on_alarm}"
        np.testing.assert_array_equal(got["alarm"], ref["alarm"], err_msg=where)
        np.testing.assert_array_equal(got["sensor"], ref["sensor"], err_msg=where)
        np.testing.assert_array_equal(np.isnan(got["statistic"]), np.isnan(ref["statistic"]))
        for key in ("position", "trace_cov", "cost", "statistic"):
            np.testing.assert_allclose(got[key], ref[key], rtol=1e-9, atol=1e-9,
                                       equal_nan=True, err_msg=f"{where}: {key}")
        alarms += int(got["alarm"].sum())
        if spoof is not None:   # the spoof's effect against the numpy twin
            twin = None if det.on_alarm == "none" else Integrity(None, det)
            clean = fly(inputs, tracker, modes, base["attack"], draws, layout, twin)
            np.testing.assert_allclose(got["spoof_effect"], ref["position"] - clean["position"],
                                       rtol=1e-9, atol=1e-9, err_msg=where)
    assert alarms > 0


def test_a_tested_sensor_after_an_untested_one_in_a_block(setup):
    """An always-on altimeter on x, tested, after the GPS's untested x row in the same
    block (the test's own factor of a subset of the block's rows), spoofed, rejected."""
    import copy

    from securetrack_cli.scenario.load import parse_config
    from test_integrity import PLANAR

    data = copy.deepcopy(PLANAR)
    data["sensors"].append({"name": "alt", "measured": ["x"], "noise": 2.0,
                            "always_on": True})
    data["simulation"]["duration"] = 4.0
    inputs, tracker, layout, draws = _setup(parse_config(data), RUNS, seed=5, wait=1)
    base = simulate_batch(inputs, tracker, POLICY, ALPHA, 1, draws, layout=layout)
    spoof = Spoof(2, np.array([0]), "bias", 12, inputs.steps, 1.2, np.array([6.0]), None)
    for det in (Detector("chi2", (2,), level=0.02, on_alarm="reject"),
                Detector("cusum", (2,), drift=0.5, threshold=3.0, on_alarm="switch",
                         hold=4, switch_to=1)):
        integrity = Integrity(spoof, det)
        got = simulate_batch(inputs, tracker, POLICY, ALPHA, 1, draws, layout=layout,
                             integrity=integrity)
        ref = fly(inputs, tracker, base["sensor"].astype(np.int64), base["attack"], draws,
                  layout, integrity)
        assert got["alarm"].sum() > 0
        np.testing.assert_array_equal(got["alarm"], ref["alarm"])
        for key in ("position", "trace_cov", "cost", "statistic"):
            np.testing.assert_allclose(got[key], ref[key], rtol=1e-9, atol=1e-9,
                                       equal_nan=True, err_msg=f"{det.kind}: {key}")


@pytest.mark.parametrize("det", [DETECTORS[1], DETECTORS[3], DETECTORS[6]],
                         ids=["chi2", "switch", "cusum-switch"])
def test_a_run_nothing_touched_is_the_kernels_run_bit_for_bit(setup, det):
    """No spoof: every run without a switch is the kernel's run exactly, flown once."""
    inputs, tracker, layout, draws, base = setup
    got = simulate_batch(inputs, tracker, POLICY, ALPHA, 1, draws, layout=layout,
                         integrity=Integrity(None, det))
    same = np.ones(RUNS, bool) if det.on_alarm == "none" else ~got["alarm"].any(axis=1)
    assert same.any()
    for key in ("position", "error", "trace_cov", "cost"):
        np.testing.assert_array_equal(got[key][same], base[key][same])
