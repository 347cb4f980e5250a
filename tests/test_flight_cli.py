"""simulate's --controller / --estimator and the keys simulation.controller /
simulation.estimator: parsed, refused in one line where they have no meaning (the linear
plant), recorded in the result's config only when they differ from the defaults."""
from __future__ import annotations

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
    assert "--controller trajectory" in err and "nonlinear plant" in err
    err = _refused(capsys, "simulate", "--estimator", "ekf", "--plant", "linear", "-q", "-o", out)
    assert "--estimator ekf" in err and "--plant linear" in err
    err = _refused(capsys, "simulate", "--controller", "lqr", "-q", "-o", out)
    assert "--controller 'lqr'" in err and "hover or trajectory" in err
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
