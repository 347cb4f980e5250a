"""simulate's --controller / --estimator and the keys simulation.controller /
simulation.estimator: parsed, refused in one line where they have no meaning (the linear
plant), recorded in the result's config only when they differ from the defaults; flown
with a spoofer and a detector, the detection datasets written."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import yaml

from clikit import run
from securetrack_cli.scenario.load import default_scenario, parse_config


def test_defaults_leave_the_config_and_its_hash_as_they_were():
    sc = default_scenario()
    assert (sc.simulation.controller, sc.simulation.estimator) == ("hover", "kf")
    sim = sc.to_dict()["simulation"]
    assert "controller" not in sim and "estimator" not in sim
    explicit = parse_config({"name": sc.name, "simulation": {"controller": "hover",
                                                             "estimator": "kf"}})
    assert explicit.config_sha256() == sc.config_sha256()
    flown = parse_config({"name": "t", "simulation": {"plant": "nonlinear",
                                                      "controller": "trajectory",
                                                      "estimator": "ekf"}})
    assert flown.to_dict()["simulation"]["controller"] == "trajectory"
    assert flown.physics_sha256() == parse_config({"name": "t"}).physics_sha256()


def _refused(capsys, *args) -> str:
    rc, out, err = run(capsys, *args)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_linear_plant_refuses_trajectory_and_ekf_in_one_line(capsys, tmp_path):
    out = tmp_path / "x.h5"
    err = _refused(capsys, "simulate", "--controller", "trajectory", "-q", "-o", out)
    assert "--controller: trajectory" in err and "nonlinear plant" in err
    err = _refused(capsys, "simulate", "--estimator", "ekf", "--plant", "linear", "-q", "-o", out)
    assert "--estimator: ekf" in err and "set --plant to nonlinear" in err
    err = _refused(capsys, "simulate", "--controller", "lqr", "-q", "-o", out)
    assert "--controller: must be 'hover' or 'trajectory', got string 'lqr'" in err
    err = _refused(capsys, "simulate", "--estimator", "ukf", "-q", "-o", out)
    assert "ekf" in err
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"name": "c", "simulation": {"estimator": "ekf"}}))
    err = _refused(capsys, "validate", cfg)
    assert "simulation.estimator" in err and "nonlinear" in err
    cfg.write_text(yaml.safe_dump({"name": "c", "simulation": {"plant": "nonlinear",
                                                               "controller": "trajectory"}}))
    err = _refused(capsys, "simulate", cfg, "--plant", "linear", "-q", "-o", out)
    assert "simulation.controller: trajectory" in err
    cfg.write_text(yaml.safe_dump({"name": "c", "simulation": {
        "plant": "nonlinear", "controller": "trajectory",
        "reference": {"states": ["x", "roll"], "center": [0, 0]}}}))
    err = _refused(capsys, "validate", cfg)
    assert "positions x, y, z" in err
    assert not out.exists()


def test_trajectory_ekf_flies_a_spoofer_and_a_detector_and_writes_the_detection(capsys,
                                                                                tmp_path):
    root = Path(__file__).resolve().parents[1]
    data = yaml.safe_load((root / "configs" / "nonlinear-demo.yaml").read_text())
    data["simulation"].update(
        runs=3, duration=3.0,
        spoof={"sensor": "gps", "kind": "bias", "states": ["x", "y"], "start": 1.0,
               "stop": 2.0, "bias": [50.0, 50.0]},
        detector={"type": "chi2", "sensors": ["gps"], "false_alarm": 0.01,
                  "on_alarm": "reject"})
    cfg, out = tmp_path / "c.yaml", tmp_path / "s.h5"
    cfg.write_text(yaml.safe_dump(data))
    rc, printed, err = run(capsys, "simulate", cfg, "--plant", "nonlinear", "--controller",
                           "trajectory", "--estimator", "ekf", "--policy", "gps", "-o", out,
                           "-q", "-j", "1")
    assert rc == 0, err
    assert "trajectory + ekf" in printed and "false alarms" in printed
    with h5py.File(out, "r") as f:
        g = f["simulate"]
        offset = g["spoof_offset"][()]
        assert offset.shape == (30, 2)
        np.testing.assert_array_equal(offset[10:20], 50.0)
        assert not offset[:10].any() and not offset[20:].any()
        pg = g["gps"]
        assert pg["statistic"].shape == pg["alarm"].shape == (3, 30)
        for name in ("detection_time", "deviation_at_detection", "max_deviation"):
            assert pg[name].shape == (3,)
        alarm, tested = pg["alarm"][()], np.isfinite(pg["statistic"][()])
        # a 50 m bias against a 0.1 m GPS: every spoofed step the GPS reads (not jammed)
        # alarms, and the first of them is the detection
        np.testing.assert_array_equal(alarm[:, 10:20], tested[:, 10:20])
        assert tested[:, 10:20].any(axis=1).all()
        first = 10 + np.argmax(tested[:, 10:20], axis=1)
        np.testing.assert_allclose(pg["detection_time"][()], first * 0.1 - 1.0, atol=1e-9)
        sim = yaml.safe_load(f.attrs["config"])["simulation"]
    assert (sim["controller"], sim["estimator"]) == ("trajectory", "ekf")
    assert sim["detector"]["on_alarm"] == "reject"
