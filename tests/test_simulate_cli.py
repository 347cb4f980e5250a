"""`securetrack simulate` through the CLI: alpha and D from `simulation.alpha` /
`simulation.wait` (the paper's Fig. 3a by default), `--alpha` / `--wait` override them and
the file records what was simulated."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml

from securetrack_cli.bound.solve import j_est_points
from securetrack_cli.scenario.load import default_scenario, load_config, parse_config
from securetrack_cli.store.files import read_simulate

from clikit import GRID, assert_one_line_error, run, write

# 40 steps x 8 runs: 320 attack draws per policy, enough to tell alpha = 0.2 from 0.5
BASE = "name: tiny\nwait: [0]\nalpha: [0.5]\n" + GRID


pytestmark = pytest.mark.usefixtures("isolated")


def _config(sim: str) -> str:
    return write("c.yaml", BASE + f"simulation: {{runs: 8, duration: 4.0{sim}}}\n")


def _recorded(path) -> dict:
    with h5py.File(path, "r") as f:
        return yaml.safe_load(f.attrs["config"])["simulation"]


# --------------------------------------------------------------------------- config keys


def test_defaults_are_the_papers_fig3a():
    sim = default_scenario().simulation
    assert (sim.alpha, sim.wait) == (0.2, 0)
    assert default_scenario().to_dict()["simulation"]["alpha"] == 0.2
    assert default_scenario().to_dict()["simulation"]["wait"] == 0


def test_keys_round_trip_and_leave_the_physics_hash_alone():
    base = default_scenario()
    other = parse_config({"name": "paper-fig2", "simulation": {"alpha": 0.85, "wait": 3}})
    assert (other.simulation.alpha, other.simulation.wait) == (0.85, 3)
    assert parse_config(other.to_dict()) == other
    # simulation keys are not physics: sweeps and their caches are shared
    assert other.physics_sha256() == base.physics_sha256()
    assert other.config_sha256() != base.config_sha256()


@pytest.mark.parametrize("key, value, fragment", [
    ("alpha", 1.5, "must be in [0, 1], got 1.5"),
    ("alpha", -0.1, "must be in [0, 1], got -0.1"),
    ("alpha", "high", "must be a number"),
    ("alpha", True, "must be a number"),
    ("alpha", ".nan", "must be a finite number"),
    ("wait", -1, "must be an integer >= 0"),
    ("wait", 1.5, "must be an integer"),
    ("wait", "two", "must be an integer"),
    ("wait", 5000, "at most 1000"),
])
def test_bad_values_are_one_line_errors_naming_the_key(capsys, key, value, fragment):
    text = BASE + f"simulation: {{{key}: {value}}}\n"
    rc, out, err = run(capsys, "validate", write("bad.yaml", text))
    assert_one_line_error(rc, out, err, f"bad.yaml: simulation.{key}:", fragment)
    rc, out, err = run(capsys, "simulate", "bad.yaml", "--policy", "gps", "-q")
    assert_one_line_error(rc, out, err, f"simulation.{key}")


# --------------------------------------------------------------------------- the command


def _attack_rate(path, label: str) -> float:
    return float(np.mean(read_simulate(path).policies[label].attack))


def test_alpha_and_wait_come_from_the_config(capsys):
    cfg = _config(", alpha: 0.5, wait: 2")
    rc, out, err = run(capsys, "simulate", cfg, "--policy", "camera", "--policy", "gps",
                       "-q", "-j", "1", "-o", "sim.h5")
    assert rc == 0, err
    assert "alpha = 0.5, D = 2" in out
    s = read_simulate("sim.h5")
    assert (s.alpha, s.wait) == (0.5, 2)
    assert abs(_attack_rate("sim.h5", "gps") - 0.5) < 0.1  # 320 draws: s.e. 0.028
    # the bound of the camera-only chain depends on D: it was computed with D = 2
    problem = load_config(cfg).system()
    want = j_est_points(problem, 2, 0.5, np.array([1.0]), np.array([0.0]))[0]
    assert s.policies["camera"].J_bound == pytest.approx(want, rel=1e-9)
    assert _recorded("sim.h5")["alpha"] == 0.5 and _recorded("sim.h5")["wait"] == 2


def test_options_override_the_config_and_are_recorded(capsys):
    cfg = _config(", alpha: 0.5, wait: 2")
    rc, out, err = run(capsys, "simulate", cfg, "--policy", "camera", "--alpha", "0.1",
                       "--wait", "0", "-q", "-j", "1", "-o", "sim.h5")
    assert rc == 0, err
    s = read_simulate("sim.h5")
    assert (s.alpha, s.wait) == (0.1, 0)
    assert abs(_attack_rate("sim.h5", "camera") - 0.1) < 0.08
    problem = load_config(cfg).system()
    want = j_est_points(problem, 0, 0.1, np.array([1.0]), np.array([0.0]))[0]
    assert s.policies["camera"].J_bound == pytest.approx(want, rel=1e-9)
    rec = _recorded("sim.h5")
    assert (rec["alpha"], rec["wait"]) == (0.1, 0)
    # the recorded config reproduces the run without the options
    with h5py.File("sim.h5", "r") as f:
        recorded = write("again.yaml", f.attrs["config"])
    rc, _, err = run(capsys, "simulate", recorded, "--policy", "camera", "-q", "-j", "1",
                     "-o", "again.h5")
    assert rc == 0, err
    a = read_simulate("again.h5").policies["camera"]
    b = s.policies["camera"]
    assert all(np.array_equal(getattr(a, k), getattr(b, k))
               for k in ("position", "attack", "sensor"))


def test_defaults_without_any_option(capsys):
    """No --alpha, no --wait, no config: the built-in scenario's alpha = 0.2, D = 0 (only
    the summary line is checked here; the full usage line runs in tests/test_usage_lines.py)."""
    cfg = write("c.yaml", BASE + "simulation: {runs: 8, duration: 4.0}\n")
    rc, out, err = run(capsys, "simulate", cfg, "--policy", "gps", "-q", "-j", "1")
    assert rc == 0, err
    assert out.startswith("alpha = 0.2, D = 0, 8 runs x 40 steps")
    assert abs(_attack_rate("results/tiny-simulate.h5", "gps") - 0.2) < 0.08


@pytest.mark.parametrize("args, fragment", [
    (["--alpha", "1.5"], "--alpha: must be in [0, 1], got 1.5"),
    (["--wait", "-1"], "--wait: must be an integer >= 0, got -1"),
])
def test_bad_overrides(capsys, args, fragment):
    rc, out, err = run(capsys, "simulate", _config(""), "--policy", "gps", "-q", *args)
    assert_one_line_error(rc, out, err, fragment)


def test_progress_counts_runs_and_sweep_counts_slices(capsys):
    cfg = _config("")
    rc, out, err = run(capsys, "simulate", cfg, "--policy", "gps", "-j", "1", "-o", "s.h5")
    assert rc == 0, err
    assert "8/8 runs" in err and "runs/s" in err and "slices" not in err
    rc, out, err = run(capsys, "sweep", cfg, "-j", "1", "-o", "w.h5")
    assert rc == 0, err
    assert "1/1 slices" in err and "slices/s" in err and "runs" not in err
