"""The `simulate` command's own checks (options, policy parsing, "no optimum", a sweep file of
other physics) and that `simulate --sweep` really takes (p*, q*) from the file."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

import dataclasses
from pathlib import Path

from securetrack_cli.data.provenance import result_info
from securetrack_cli.scenario.load import load_config
from securetrack_cli.store.files import read_simulate, read_sweep, save

from clikit import GRID, assert_one_line_error, run, write

CFG = "name: s\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID + "simulation: {runs: 2, duration: 1.0}\n"
SIM = ["--alpha", "0.5", "--wait", "0", "-q", "-j", "1"]


@pytest.fixture(autouse=True)
def _config(isolated):
    """Every test starts in an empty directory holding s.yaml (CFG)."""
    write("s.yaml", CFG)


@pytest.mark.parametrize("args,fragment", [
    (["--alpha", "-0.1", "--wait", "0"], "--alpha: must be in [0, 1], got -0.1"),
    (["--alpha", "1.5", "--wait", "0"], "--alpha: must be in [0, 1], got 1.5"),
    (["--alpha", "0.5", "--wait", "-1"], "--wait: must be an integer >= 0, got -1"),
    (["--alpha", "0.5", "--wait", "0", "--runs", "0"], "--runs: must be an integer >= 1, got 0"),
    (["--alpha", "0.5", "--wait", "0", "--runs", "-3"], "--runs: must be an integer >= 1, got -3"),
    (["--alpha", "0.5", "--wait", "0", "--seed", "-1"], "--seed: must be an integer >= 0"),
    (["--alpha", "0.5", "--wait", "0", "--plant", "rigid"], "--plant: must be 'linear' or 'nonlinear', got string 'rigid'"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "bogus"], "unknown policy"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "p=0.3"], "unknown policy"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "p=0.3,q=0.2,r=1"], "unknown policy"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "p=a,q=0.5"], "must be numbers"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "p=1.5,q=0.2"], "must be in [0, 1]"),
    (["--alpha", "0.5", "--wait", "0", "--policy", "p=0,q=0"], "p = q = 0"),
])
def test_bad_options_are_one_line_and_write_nothing(capsys, args, fragment):
    rc, out, err = run(capsys, "simulate", "s.yaml", *args, "-o", "sim.h5")
    assert_one_line_error(rc, out, err, fragment)
    assert not (Path("sim.h5")).exists()


def test_policy_text_is_normalised_and_each_given_policy_is_simulated(capsys):
    rc, out, err = run(capsys, "simulate", "s.yaml", *SIM, "--policy", " P = 0.30 , Q = 0.7 ",
                       "--policy", "gps", "--policy", "periodic", "-o", "sim.h5")
    assert rc == 0, err
    data = read_simulate("sim.h5")
    assert list(data.policies) == ["p=0.3,q=0.7", "gps", "periodic"]
    got = {k: (v.p, v.q) for k, v in data.policies.items()}
    assert got == {"p=0.3,q=0.7": (0.3, 0.7), "gps": (0.0, 1.0), "periodic": (1.0, 1.0)}
    assert (data.runs, data.seed, data.alpha, data.wait) == (2, 2017, 0.5, 0)


def test_runs_seed_and_plant_override_the_config(capsys):
    rc, out, err = run(capsys, "simulate", "s.yaml", *SIM, "--policy", "gps", "--runs", "3",
                       "--seed", "11", "--plant", "nonlinear", "-o", "sim.h5")
    assert rc == 0, err
    data = read_simulate("sim.h5")
    assert (data.runs, data.seed, data.plant) == (3, 11, "nonlinear")
    assert data.policies["gps"].cost.shape == (3,)


def test_no_optimum_when_the_bound_is_infinite_on_the_whole_grid(capsys):
    """alpha = 1 jams the GPS always; a grid that only holds all-GPS (p = 0, q = 1) then
    never measures: +inf everywhere, so 'optimal' has nothing to choose."""
    write("g.yaml", "name: g\nwait: [0]\nalpha: [1.0]\ngrid: {p: [0.0], q: [1.0]}\n"
          "simulation: {runs: 2, duration: 1.0}\n")
    rc, out, err = run(capsys, "simulate", "g.yaml", "--alpha", "1", "--wait", "0", "-q",
                       "-j", "1", "--policy", "optimal", "-o", "sim.h5")
    assert_one_line_error(rc, out, err, "no optimal policy exists", "alpha = 1, D = 0")
    assert not Path("sim.h5").exists()


def test_a_sweep_file_of_other_physics_is_refused(capsys):
    rc, _, err = run(capsys, "sweep", "s.yaml", "-q", "-j", "1", "-o", "sweep.h5")
    assert rc == 0, err
    write("other.yaml", CFG.replace("name: s\n", "name: s\nnoise: {camera: 5.0}\n"))
    rc, out, err = run(capsys, "simulate", "other.yaml", *SIM, "--policy", "optimal",
                       "--sweep", "sweep.h5", "-o", "sim.h5")
    assert_one_line_error(rc, out, err, "sweep.h5", "physics hashes differ")
    rc, out, err = run(capsys, "simulate", "s.yaml", "--alpha", "0.25", "--wait", "0", "-q",
                       "-j", "1", "--policy", "optimal", "--sweep", "sweep.h5", "-o", "sim.h5")
    assert_one_line_error(rc, out, err, "holds no slice for alpha = 0.25")
    assert not Path("sim.h5").exists()


def test_sweep_option_takes_p_star_q_star_from_the_file(capsys):
    """A sweep file whose recorded optimum is deliberately not the true one (written by the
    production writer with the config's own provenance): --sweep must use the file's."""
    scenario = load_config("s.yaml")
    rc, _, err = run(capsys, "sweep", "s.yaml", "-q", "-j", "1", "-o", "true.h5")
    assert rc == 0, err
    true = read_sweep("true.h5")
    k = int(np.flatnonzero(true.alpha == 0.5)[0])
    assert (true.p_star[0, k], true.q_star[0, k]) != (0.5, 0.5)
    fake_p, fake_q = true.p_star.copy(), true.q_star.copy()
    fake_p[0, k], fake_q[0, k] = 0.5, 0.5
    save(dataclasses.replace(true, info=result_info(scenario, "sweep"), p_star=fake_p,
                             q_star=fake_q), "fake.h5")
    rc, out, err = run(capsys, "simulate", "s.yaml", *SIM, "--policy", "optimal", "--sweep",
                       "fake.h5", "-o", "from-file.h5")
    assert rc == 0, err
    assert any(line.split()[:3] == ["optimal", "0.50", "0.50"] for line in out.splitlines()), out
    with h5py.File("from-file.h5", "r") as f:
        assert (f["simulate/optimal"].attrs["p"], f["simulate/optimal"].attrs["q"]) == (0.5, 0.5)
    # without --sweep the optimum is computed: the true one
    rc, out, err = run(capsys, "simulate", "s.yaml", *SIM, "--policy", "optimal",
                       "-o", "computed.h5")
    assert rc == 0, err
    computed = read_simulate("computed.h5").policies["optimal"]
    assert (computed.p, computed.q) == (true.p_star[0, k], true.q_star[0, k])
