"""Simulate's options applied to a Scenario (load.with_options): the same Scenario as the
file with those keys written into it and read again, the same one-line refusal as the
file's key would get, and nothing but the simulation keys changed."""
from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import pytest

from securetrack_cli.errors import UserError
from securetrack_cli.scenario.load import (default_scenario, load_config, parse_config,
                                           with_options)
from securetrack_cli.scenario.sections import OPTIONS

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
TWO = {"name": "two",
       "plant": {"A": [[1.0, 0.1], [0.0, 1.0]], "B": [[0.005], [0.1]], "states": ["p", "v"]},
       "sensors": [{"name": "a", "measured": ["p"], "noise": 1.0, "jam": "loss"},
                   {"name": "b", "measured": ["p", "v"], "noise": [4.0, 1.0]}],
       "simulation": {"reference": {"states": ["p", "v"]}}}


def reread(scenario, **options):
    """The reference: the scenario's dictionary with the options written into its
    ``simulation`` keys, parsed again as a file."""
    data = copy.deepcopy(scenario.to_dict())
    data["simulation"].update(options)
    return parse_config(data, source="c.yaml")


def refusal(scenario, **options) -> str:
    with pytest.raises(UserError) as info:
        with_options(scenario, source="c.yaml", **options)
    msg = str(info.value)
    assert "\n" not in msg and "internal error" not in msg, msg
    return msg


def file_refusal(scenario, **options) -> str:
    with pytest.raises(UserError) as info:
        reread(scenario, **options)
    return str(info.value)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
@pytest.mark.parametrize("options", [
    {"alpha": 0.65}, {"wait": 3}, {"runs": 7, "seed": 0}, {"alpha": 1, "wait": 0},
    {"alpha": 0.0, "wait": 2, "runs": 1, "seed": 12345},
])
def test_options_are_the_file_read_again(path, options):
    s = load_config(path)
    got = with_options(s, **options)
    want = reread(s, **options)
    assert got == want
    assert got.to_dict() == want.to_dict() and got.config_sha256() == want.config_sha256()
    assert got.physics_sha256() == s.physics_sha256()
    assert dataclasses.replace(got, simulation=s.simulation) == s  # nothing else moved
    for key, value in options.items():
        assert getattr(got.simulation, key) == value
        assert type(getattr(got.simulation, key)) is type(getattr(want.simulation, key))


def test_the_flight_options_of_the_quadrotor():
    s = default_scenario()
    flown = with_options(s, plant="nonlinear", controller="trajectory", estimator="ekf")
    assert flown == reread(s, plant="nonlinear", controller="trajectory", estimator="ekf")
    assert (flown.simulation.plant, flown.simulation.controller,
            flown.simulation.estimator) == ("nonlinear", "trajectory", "ekf")
    # an option that changes the plant back is checked against the keys it leaves
    assert refusal(flown, plant="linear") == file_refusal(flown, plant="linear")
    assert "simulation.controller: trajectory linearises" in refusal(flown, plant="linear")
    assert with_options(flown, plant="linear", controller="hover", estimator="kf") == \
        dataclasses.replace(flown, simulation=s.simulation)


def test_none_and_nothing_keep_the_scenario():
    s = default_scenario()
    assert with_options(s) is s
    assert with_options(s, alpha=None, wait=None, runs=None) is s
    assert with_options(s, alpha=0.2) == s  # the value it has


@pytest.mark.parametrize("options, key", [
    ({"alpha": 1.5}, "simulation.alpha: must be in [0, 1], got 1.5"),
    ({"alpha": -0.1}, "simulation.alpha"),
    ({"alpha": "0.5"}, "simulation.alpha: must be a number"),
    ({"alpha": True}, "simulation.alpha: must be a number"),
    ({"wait": -1}, "simulation.wait: must be an integer >= 0"),
    ({"wait": 0.5}, "simulation.wait: must be an integer"),
    ({"wait": 5000}, "simulation.wait: must be at most 1000"),
    ({"runs": 0}, "simulation.runs: must be an integer >= 1"),
    ({"seed": -1}, "simulation.seed: must be an integer >= 0"),
    ({"plant": "rigid"}, "simulation.plant: must be 'linear' or 'nonlinear'"),
    ({"controller": "lqr"}, "simulation.controller"),
    ({"estimator": "ukf"}, "simulation.estimator"),
    ({"controller": "trajectory"}, "simulation.controller: trajectory linearises"),
    ({"estimator": "ekf"}, "simulation.estimator: ekf linearises"),
])
def test_a_bad_option_is_refused_as_its_key_would_be(options, key):
    s = default_scenario()
    msg = refusal(s, **options)
    assert msg.startswith("c.yaml: ") and key in msg, msg
    assert msg == file_refusal(s, **options)


def test_the_nonlinear_plant_is_the_quadrotors():
    s = parse_config(copy.deepcopy(TWO), source="c.yaml")
    msg = refusal(s, plant="nonlinear")
    assert "simulation.plant: nonlinear simulates the quadrotor's rigid body" in msg
    assert msg == file_refusal(s, plant="nonlinear")
    assert with_options(s, alpha=0.5, wait=4) == reread(s, alpha=0.5, wait=4)


def test_only_simulates_options():
    assert set(OPTIONS) == {"alpha", "wait", "runs", "seed", "plant", "controller",
                            "estimator"}
    with pytest.raises(TypeError, match="duration"):
        with_options(default_scenario(), duration=5.0)
