"""`simulate` and `detect` under an integrity attack through the CLI: the HDF5 datasets,
the printed figures, the refusals, the figures of `plot`, and the worked example's
reaction (switch lowers the spoofer's drag)."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from securetrack_cli.scenario.load import parse_config
from securetrack_cli.simulation.detection import run_figures
from securetrack_cli.simulation.inputs import SensorLayout, SimulationInputs, draw_runs
from securetrack_cli.simulation.montecarlo import simulate_batch
from securetrack_cli.simulation.tracker import Tracker
from securetrack_cli.store.files import read_detect, read_simulate
from securetrack_cli.simulation.spoof import Integrity

from clikit import GRID, assert_one_line_error, run, write

ROOT = Path(__file__).resolve().parents[1]
BASE = "name: tiny\nwait: [0]\nalpha: [0.5]\n" + GRID
SPOOF = ("  spoof: {sensor: gps, kind: ramp, states: [x], start: 1.0, rate: [2.0]}\n"
         "  detector: {type: chi2, sensors: [gps], false_alarm: 0.05, on_alarm: switch, "
         "hold: 0.5}\n")

pytestmark = pytest.mark.usefixtures("isolated")


def _config(extra: str = SPOOF) -> str:
    return write("c.yaml", BASE + "simulation:\n  runs: 6\n  duration: 3.0\n" + extra)


def test_simulate_writes_and_prints_the_detection_figures(capsys):
    rc, out, err = run(capsys, "simulate", _config(), "--policy", "gps", "--policy",
                       "p=0.5,q=0.5", "-o", "s.h5", "-q", "-j", "1")
    assert rc == 0, err
    assert "false alarms" in out and "median max dev" in out
    with h5py.File("s.h5", "r") as f:
        g = f["simulate"]
        assert g["spoof_offset"].shape == (30, 1)
        np.testing.assert_allclose(g["spoof_offset"][:, 0],
                                   np.where(np.arange(30) >= 10, 2.0 * (np.arange(30) * 0.1 - 1.0), 0.0),
                                   atol=1e-12)
        for label in ("gps", "p=0.5,q=0.5"):
            pg = g[label]
            assert pg["statistic"].shape == pg["alarm"].shape == (6, 30)
            for name in ("detection_time", "deviation_at_detection", "max_deviation"):
                assert pg[name].shape == (6,)
            assert "false_alarm_rate" in pg.attrs
    data = read_simulate("s.h5").policies["gps"].detection
    # the stored figures are those of the stored alarms and errors
    with h5py.File("s.h5", "r") as f:
        error = f["simulate/gps/error"][()]
        time = f["simulate/time"][()]
    again = run_figures(time, error, data.statistic, data.alarm, 10)
    np.testing.assert_array_equal(again["max_deviation"], data.max_deviation)
    assert np.all(data.max_deviation == error[:, 10:].max(axis=1))
    try:  # netCDF readers see named dimensions (the optional xarray extra)
        import xarray as xr
    except ImportError:
        return
    tree = xr.open_datatree("s.h5", engine="h5netcdf")
    assert tree["simulate/gps"].statistic.dims == ("run", "step")
    assert tree["simulate/gps"].max_deviation.dims == ("run",)


def test_detect_writes_its_group_and_plot_draws_it(capsys):
    cfg = _config(SPOOF.replace("switch", "none"))
    rc, out, err = run(capsys, "detect", cfg, "--policy", "gps", "-o", "d.h5")
    assert rc == 0, err
    assert "ARL0 = 20.0" in out
    d = read_detect("d.h5")
    assert d.policy == ("gps",) and d.p_detect.shape == d.deviation.shape == (1, 30)
    assert np.all(d.p_detect[:, :10] == 0) and np.all(np.diff(d.p_detect[0]) >= -1e-12)
    rc, out, err = run(capsys, "show", "d.h5", "--check")
    assert rc == 0 and "detect     detector chi2: ARL0 = 20.0" in out, err
    rc, out, err = run(capsys, "simulate", cfg, "--policy", "gps", "-o", "s.h5", "-q")
    assert rc == 0, err
    rc, out, err = run(capsys, "plot", "d.h5", "--simulate", "s.h5", "-o", "plots")
    assert rc == 0, err
    assert {p.split("/")[-1] for p in out.split()} == {
        "detect_probability.png", "detect_deviation.png", "detect_roc.png"}


@pytest.mark.parametrize("extra, words", [
    ("", "detect needs simulation.detector"),
    ("  spoof: {sensor: gps, kind: replay, start: 2.0, replay_from: 1.0}\n"
     "  detector: {type: chi2}\n", "kind replay"),
    (SPOOF, "simulation.detector.on_alarm: switch"),
    (SPOOF.replace("switch", "reject"), "simulation.detector.on_alarm: reject"),
])
def test_detect_refuses_in_one_line(capsys, extra, words):
    rc, out, err = run(capsys, "detect", _config(extra), "-o", "d.h5")
    assert_one_line_error(rc, out, err, words)


def test_nonlinear_plant_without_spoof_equals_the_kernel():
    data = yaml.safe_load((ROOT / "configs" / "nonlinear-demo.yaml").read_text())
    data["simulation"].update(duration=3.0, detector={"type": "chi2"})
    sc = parse_config(data)
    inputs = SimulationInputs.from_scenario(sc)
    tracker = Tracker.build(inputs)
    layout = SensorLayout.build(inputs.system, 0)
    draws = draw_runs(5, 4, range(4), 12, layout.b_max, inputs.steps)
    ref = simulate_batch(inputs, tracker, (0.0, 1.0), 0.2, 0, draws, "nonlinear", layout)
    got = simulate_batch(inputs, tracker, (0.0, 1.0), 0.2, 0, draws, "nonlinear", layout,
                         integrity=Integrity.from_scenario(sc, inputs))
    assert np.all(np.isfinite(ref["position"]))
    np.testing.assert_allclose(got["position"], ref["position"], rtol=0, atol=1e-7)


WORKED = {"name": "worked", "simulation": {
    "spoof": {"sensor": "gps", "kind": "ramp", "states": ["x"], "start": 20.0, "rate": [0.5]},
    "detector": {"type": "chi2", "sensors": ["gps"], "false_alarm": 0.01}}}


def test_switch_lowers_the_median_max_deviation_of_the_worked_example():
    # the worked example's policy: the optimum at alpha = 0.2, D = 0 is GPS only (p, q) =
    # (0, 1) (the README's table; the sweep's own tests check the optimum)
    medians = {}
    for reaction in ("none", "switch"):
        data = {**WORKED, "simulation": {**WORKED["simulation"], "detector": {
            **WORKED["simulation"]["detector"], "on_alarm": reaction}}}
        sc = parse_config(data)
        inputs = SimulationInputs.from_scenario(sc)
        layout = SensorLayout.build(inputs.system, 0)
        draws = draw_runs(2017, 16, range(16), 12, layout.b_max, inputs.steps)
        res = simulate_batch(inputs, Tracker.build(inputs), (0.0, 1.0), 0.2, 0, draws,
                             layout=layout, integrity=Integrity.from_scenario(sc, inputs))
        time = np.arange(inputs.steps + 1) * inputs.sample_time
        figs = run_figures(time, res["error"], res["statistic"], res["alarm"], 200)
        medians[reaction] = np.median(figs["max_deviation"])
    assert medians["switch"] < 0.9 * medians["none"], medians


def test_the_adaptive_and_robust_policies_fly_under_a_spoof(capsys):
    """The defences draw their mode paths themselves; under a spoof and a detector with
    switch they are flown by the integrity loop like the fixed policies: the same datasets,
    alarms only where a tested sensor measured, and a switch flies the camera."""
    rc, out, err = run(capsys, "simulate", _config(), "--policy", "adaptive", "--policy",
                       "robust", "--robust", "0.3:0.7", "-o", "d.h5", "-q", "-j", "1")
    assert rc == 0, err
    assert "false alarms" in out
    det = {label: run.detection for label, run in read_simulate("d.h5").policies.items()}
    assert set(det) == {"adaptive", "robust"}
    for label, data in det.items():
        stat, alarm = data.statistic, data.alarm
        assert stat.shape == alarm.shape == (6, 30)
        assert not alarm[np.isnan(stat)].any()       # no test, no alarm
        assert np.isfinite(data.false_alarm_rate)
