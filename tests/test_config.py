"""Tests of securetrack_cli.scenario: YAML scenario files -> validated Scenario."""
from __future__ import annotations

import copy
import dataclasses
import os
import time
from pathlib import Path

import numpy as np
from securetrack_cli.scenario.load import with_updates
import pytest
import yaml

from securetrack_cli.model.system import Attack, EstimationProblem
from securetrack_cli.scenario.load import (default_scenario, load_config, loads_config,
                                           parse_config)
from securetrack_cli.scenario.scenario import AttackConfig, ModelConfig, Scenario, SimulationConfig
from securetrack_cli.errors import UserError
from securetrack_cli.model.quadrotor import STATE_NAMES, QuadrotorParams, linear_model, output_matrix

ROOT = Path(__file__).parents[1]
PAPER = ROOT / "configs" / "paper-fig2.yaml"
QUICK = ROOT / "configs" / "quick.yaml"


def write(tmp_path: Path, text: str, name: str = "config.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(tmp_path: Path, text: str) -> str:
    """Load ``text`` from config.yaml; return the (one-line) UserError message."""
    path = write(tmp_path, text)
    with pytest.raises(UserError) as info:
        load_config(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path) + ":"), msg
    return msg


def check(tmp_path: Path, text: str, *fragments: str) -> str:
    msg = error_of(tmp_path, text)
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    return msg


# --------------------------------------------------------------------------- good input


def test_default_equals_paper_file():
    assert default_scenario() == load_config(PAPER)


def test_default_is_the_papers_scenario():
    s = default_scenario()
    assert s.name == "paper-fig2"
    assert s.wait == (0, 1, 2)
    assert [(x.name, x.jam, x.measured, x.always_on, x.wait) for x in s.sensors] == \
        [("gps", "loss", STATE_NAMES, False, 0), ("camera", "none", STATE_NAMES, False, 0)]
    assert s.attack == AttackConfig() and s.attack.resolved() == Attack()
    assert s.is_quadrotor and s.plant_config == ModelConfig()
    m = s.matrices()
    np.testing.assert_array_equal(m["W"], np.eye(12))
    np.testing.assert_array_equal(m["V1"], np.eye(12))
    np.testing.assert_array_equal(m["V2"], 4 * np.eye(12))
    np.testing.assert_array_equal(m["X0"], np.eye(12))
    np.testing.assert_array_equal(m["C"], np.eye(12))
    a, b = linear_model()
    np.testing.assert_array_equal(m["A"], a)
    np.testing.assert_array_equal(m["B"], b)
    assert s.tol == 1e-9 and s.max_iter == 100_000
    assert s.simulation == SimulationConfig()
    assert s.simulation.plant == "linear" and s.simulation.runs == 100
    assert s.simulation.seed == 2017


def test_default_system_is_the_paper_problem():
    mats = default_scenario().system().paper_matrices()
    ref = EstimationProblem.paper()
    assert mats is not None
    for got, name in zip(mats, ("a", "w", "c", "v_gps", "v_camera")):
        np.testing.assert_array_equal(got, getattr(ref, name))


def test_quick_loads():
    s = load_config(QUICK)
    assert s.name == "quick"
    assert s.wait == (0, 1)
    assert s.alpha == tuple(round(0.1 * k, 12) for k in range(11))
    assert s.p == s.q == s.alpha
    assert s.simulation.runs == 20 and s.simulation.duration == 30.0
    assert s.physics_dict() == default_scenario().physics_dict()


def test_inclusive_range_has_101_values_last_exactly_one():
    s = default_scenario()
    for axis in (s.alpha, s.p, s.q):
        assert len(axis) == 101
        assert axis[0] == 0.0 and axis[-1] == 1.0
        assert axis[1] == 0.01 and axis[37] == 0.37
        assert all(b > a for a, b in zip(axis, axis[1:]))


def test_range_not_hitting_stop_and_single_value(tmp_path):
    s = loads_config("name: x\nalpha: {start: 0.2, stop: 0.75, step: 0.25}\n"
                     "grid: {p: {start: 0.5, stop: 0.5, step: 0.1}, q: 0.3}")
    assert s.alpha == (0.2, 0.45, 0.7)
    assert s.p == (0.5,)
    assert s.q == (0.3,)


def test_explicit_lists_kept_as_given():
    s = loads_config("name: x\nwait: 3\nalpha: [0, 0.25, 1]\ngrid: {p: [0.1, 0.9], q: [1]}")
    assert s.wait == (3,)
    assert s.alpha == (0.0, 0.25, 1.0)
    assert all(isinstance(v, float) for v in s.alpha)
    assert s.p == (0.1, 0.9) and s.q == (1.0,)


def test_matrix_forms():
    s = loads_config(
        "name: x\nmeasured: [x, y, z, vx, vy, vz, roll, pitch, yaw, roll_rate, pitch_rate,"
        " yaw_rate]\n"
        "noise:\n"
        "  process: 2.5\n"
        "  gps: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]\n"
        f"  camera: {np.diag(np.arange(1.0, 13.0)).tolist()}\n"
        "  initial: 0\n")
    m = s.matrices()
    np.testing.assert_array_equal(m["W"], 2.5 * np.eye(12))
    np.testing.assert_array_equal(m["V1"], np.diag(np.arange(1.0, 13.0)))
    np.testing.assert_array_equal(m["V2"], np.diag(np.arange(1.0, 13.0)))
    np.testing.assert_array_equal(m["X0"], np.zeros((12, 12)))


def test_full_matrix_with_off_diagonal():
    v = np.eye(6)
    v[:3, :3] = 2.0 * np.eye(3) + 0.5 * (np.ones((3, 3)) - np.eye(3))
    s = loads_config("name: x\nmeasured: [x, y, z, roll, pitch, yaw]\n"
                     f"noise: {{gps: {v.tolist()}}}\n")
    gps, camera = s.sensors
    np.testing.assert_array_equal(np.array(gps.noise), v)
    assert gps.measured == camera.measured == ("x", "y", "z", "roll", "pitch", "yaw")
    np.testing.assert_array_equal(s.matrices()["C"], output_matrix(list(gps.measured)))
    np.testing.assert_array_equal(np.array(camera.noise), 4 * np.eye(6))  # 4.0 -> 4 I_b


def test_weights_forms():
    s = loads_config("name: x\nsimulation: {weights: {state: [1, 1, 1, 2, 2, 2, 1, 1, 1, 3, 3,"
                     " 3], input: 0.5}}")
    np.testing.assert_array_equal(s.simulation.Q, np.diag([1, 1, 1, 2, 2, 2, 1, 1, 1, 3, 3, 3]))
    np.testing.assert_array_equal(s.simulation.R, 0.5 * np.eye(4))
    q = s.simulation.Q
    q[0, 0] = 99.0  # a copy: the scenario is unchanged
    assert s.simulation.Q[0, 0] == 1.0


def test_round_trip_default_and_custom():
    for s in (default_scenario(), load_config(QUICK), loads_config(
            "name: custom\nmodel: {mass: 1.2, drag: [0, 0.5, 1]}\n"
            "measured: [x, y, z, yaw, roll, pitch]\nnoise: {gps: [1, 2, 3, 4, 5, 6]}\n"
            "wait: [0, 4]\nalpha: [0.3]\nsimulation: {plant: nonlinear, seed: 0}")):
        d = s.to_dict()
        assert parse_config(d) == s
        assert parse_config(yaml.safe_load(s.to_yaml())) == s
        assert loads_config(s.to_yaml()) == s
        assert parse_config(copy.deepcopy(d)).config_sha256() == s.config_sha256()


def test_to_dict_plain_types_and_schema():
    d = default_scenario().to_dict()

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                assert type(k) is str
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        else:
            assert type(x) in (int, float, str), type(x)

    walk(d)
    assert list(d) == ["name", "model", "measured", "noise", "wait", "alpha", "grid", "solver",
                       "simulation"]
    assert d["measured"] == list(STATE_NAMES)
    assert len(d["noise"]["process"]) == 12 and len(d["noise"]["process"][0]) == 12
    assert len(d["grid"]["p"]) == 101
    assert d["simulation"]["reference"] == {"center": [0.0, 0.0, 30.0], "radius": 30.0,
                                            "period": 60.0}
    assert default_scenario().to_yaml().startswith("name: paper-fig2\n")


def test_frozen():
    s = default_scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "other"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.plant_config.mass = 1.0  # type: ignore[misc]
    assert hash(s) == hash(load_config(PAPER))


def test_model_params():
    s = loads_config("name: x\nmodel: {mass: 1.5, gravity: 9.0, drag: [0, 0, 0.5],"
                     " inertia: [0.01, 0.02, 0.03], sample_time: 0.05}")
    p = s.plant_config.params()
    assert (p.mass, p.gravity, p.drag, p.inertia, p.sample_time) == \
        (1.5, 9.0, (0.0, 0.0, 0.5), (0.01, 0.02, 0.03), 0.05)
    np.testing.assert_array_equal(s.matrices()["A"], linear_model(p)[0])
    assert ModelConfig().params() == QuadrotorParams()


def test_physics_sha256():
    base = default_scenario()
    other_grid = loads_config("name: paper-fig2\nalpha: [0.1, 0.2]\nwait: 5\n"
                              "grid: {p: [0.5], q: [0.5]}\nsolver: {tol: 1.0e-6}\n"
                              "simulation: {runs: 3}")
    assert other_grid.physics_sha256() == base.physics_sha256()
    assert other_grid.config_sha256() != base.config_sha256()
    renamed = loads_config("name: something-else")
    assert renamed.physics_sha256() == base.physics_sha256()
    noisier = loads_config("name: paper-fig2\nnoise: {camera: 5.0}")
    assert noisier.physics_sha256() != base.physics_sha256()
    assert loads_config("name: paper-fig2\nnoise: {process: 2.0}").physics_sha256() \
        != base.physics_sha256()
    heavier = loads_config("name: paper-fig2\nmodel: {mass: 0.5}")
    assert heavier.physics_sha256() != base.physics_sha256()
    # the same physics written differently hashes the same
    same = loads_config("name: y\nmeasured: all\nnoise: {gps: [1,1,1,1,1,1,1,1,1,1,1,1]}")
    assert same.physics_sha256() == base.physics_sha256()
    assert len(base.physics_sha256()) == 64


def test_with_updates_validates():
    s = default_scenario()
    t = with_updates(s, alpha=(0.5,), name="half")
    assert t.alpha == (0.5,) and t.name == "half" and t.p == s.p
    with pytest.raises(UserError, match=r"alpha\[0\]: must be in \[0, 1\]"):
        with_updates(s, alpha=(1.5,))
    with pytest.raises(UserError, match="model.mass: must be > 0"):
        with_updates(s, plant_config=ModelConfig(mass=-1.0))


def test_bool_and_yaml_cast_strings_not_numbers(tmp_path):
    check(tmp_path, "name: x\nmodel: {mass: yes}", "model.mass", "must be a number",
          "boolean true")


# --------------------------------------------------------------------------- files


def test_missing_file(tmp_path):
    with pytest.raises(UserError, match="nope.yaml: no such file"):
        load_config(tmp_path / "nope.yaml")


def test_directory(tmp_path):
    with pytest.raises(UserError, match="is a directory"):
        load_config(tmp_path)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads everything")
def test_unreadable_file(tmp_path):
    path = write(tmp_path, "name: x\n")
    path.chmod(0)
    try:
        with pytest.raises(UserError, match="permission denied"):
            load_config(path)
    finally:
        path.chmod(0o644)


def test_non_utf8(tmp_path):
    path = tmp_path / "config.yaml"
    path.write_bytes(b"name: x\nmodel: {mass: 0.4\xff}\n")
    with pytest.raises(UserError, match=r"config.yaml: line 2: not valid UTF-8 \(byte 0xff"):
        load_config(path)


def test_yaml_syntax_error_gives_line(tmp_path):
    check(tmp_path, "name: x\nmodel:\n  mass: [1, 2\nwait: 1\n", "YAML syntax error", "line 4")


def test_empty_file(tmp_path):
    check(tmp_path, "", "empty")
    check(tmp_path, "# only a comment\n", "empty")


def test_top_level_not_mapping(tmp_path):
    check(tmp_path, "- name: x\n", "top level must be a mapping", "list")
    check(tmp_path, "just a string\n", "top level must be a mapping", "string")


def test_missing_name(tmp_path):
    check(tmp_path, "wait: 1\n", "missing required key 'name'")
    check(tmp_path, "name: ''\n", "name: must be a non-empty string")
    check(tmp_path, "name: 3\n", "name: must be a non-empty string")


def test_duplicate_key(tmp_path):
    check(tmp_path, "name: x\nnoise: {gps: 1.0}\nnoise: {gps: 2.0}\n", "duplicate key 'noise'",
          "line 3")


def test_unknown_key_with_suggestion(tmp_path):
    check(tmp_path, "name: x\nnosie: {gps: 1.0}\n",
          "config.yaml: unknown key 'nosie' (did you mean 'noise'?)")
    check(tmp_path, "name: x\nnoise: {gsp: 1.0}\n", "noise: unknown key 'gsp'",
          "did you mean 'gps'?")
    check(tmp_path, "name: x\nsimulation: {reference: {radus: 3.0}}\n",
          "simulation.reference: unknown key 'radus'", "did you mean 'radius'?")
    check(tmp_path, "name: x\ngrid: {p: {start: 0, stop: 1, stepp: 0.1}}\n",
          "grid.p: unknown key 'stepp'", "did you mean 'step'?")
    check(tmp_path, "name: x\n1: 2\n", "unknown key 1", "valid keys")


@pytest.mark.parametrize("text, path, nature", [
    ("model: {mass: true}", "model.mass", "must be a number, got boolean true"),
    ("model: {mass: '0.5'}", "model.mass", "must be a number, got string '0.5'"),
    ("solver: {tol: 1e-9}", "solver.tol", "YAML also reads exponents"),
    ("model: {drag: 1.0}", "model.drag", "must be a list of 3 numbers"),
    ("model: {inertia: [1, 2]}", "model.inertia", "must be a list of 3 numbers, got 2"),
    ("noise: {gps: abc}", "noise.gps", "must be a number (s: s*I), a list"),
    ("noise: {process: [[1, 0], 3]}", "noise.process", "must be 12 x 12"),
    ("wait: [0, x]", "wait[1]", "D must be a non-negative integer, got string 'x'"),
    ("wait: true", "wait", "D must be a non-negative integer, got boolean"),
    ("simulation: {runs: 2.5}", "simulation.runs", "must be an integer"),
    ("simulation: {runs: false}", "simulation.runs", "must be an integer, got boolean"),
    ("simulation: [1]", "simulation", "must be a mapping"),
    ("measured: 3", "measured", "must be 'all' or a list of state names"),
    ("measured: [x, 3]", "measured[1]", "must be a state name"),
    ("alpha: yes", "alpha", "must be a range {start, stop, step}"),
    ("simulation: {plant: 1}", "simulation.plant", "must be 'linear' or 'nonlinear'"),
])
def test_wrong_type(tmp_path, text, path, nature):
    check(tmp_path, "name: x\n" + text, f": {path}: ", nature)


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", ".NaN"])
@pytest.mark.parametrize("where", ["model: {{mass: {v}}}", "noise: {{gps: {v}}}",
                                   "noise: {{process: [1, 1, 1, {v}, 1, 1, 1, 1, 1, 1, 1, 1]}}",
                                   "alpha: [{v}]",
                                   "simulation: {{reference: {{center: [0, {v}, 0]}}}}",
                                   "grid: {{p: {{start: 0, stop: {v}, step: 0.1}}}}",
                                   "solver: {{tol: {v}}}"])
def test_nan_inf_refused(tmp_path, value, where):
    msg = check(tmp_path, "name: x\n" + where.format(v=value), "must be a finite number")
    assert "nan" in msg or "inf" in msg


def test_nan_inf_in_matrix_has_index(tmp_path):
    rows = np.eye(12).tolist()
    text = "name: x\nnoise: {process: " + str(rows).replace("0.0", "0") + "}"
    text = text.replace("[1.0, 0, 0", "[.nan, 0, 0", 1)
    check(tmp_path, text, "noise.process[0][0]: must be a finite number, got nan")


@pytest.mark.parametrize("text, path", [
    ("alpha: [0.5, 1.5]", "alpha[1]"),
    ("alpha: -0.1", "alpha"),
    ("alpha: {start: -0.5, stop: 1, step: 0.5}", "alpha.start"),
    ("grid: {p: {start: 0, stop: 1.01, step: 0.01}}", "grid.p.stop"),
    ("grid: {q: [0, 2]}", "grid.q[1]"),
])
def test_probability_outside_unit_interval(tmp_path, text, path):
    check(tmp_path, "name: x\n" + text, f": {path}: must be in [0, 1]")


@pytest.mark.parametrize("step", ["0", "-0.1"])
def test_step_not_positive(tmp_path, step):
    check(tmp_path, f"name: x\nalpha: {{start: 0, stop: 1, step: {step}}}",
          "alpha.step: must be > 0")


def test_empty_range(tmp_path):
    check(tmp_path, "name: x\ngrid: {p: {start: 0.8, stop: 0.2, step: 0.1}}",
          "grid.p: the range is empty (stop 0.2 < start 0.8)")


def test_range_missing_key(tmp_path):
    check(tmp_path, "name: x\nalpha: {start: 0, stop: 1}", "alpha: missing required key 'step'")


def test_range_step_too_small(tmp_path):
    check(tmp_path, "name: x\nalpha: {start: 0, stop: 1, step: 1.0e-9}", "alpha",
          "more than 1000000 values")


@pytest.mark.parametrize("text, path", [
    ("alpha: []", "alpha"), ("grid: {p: []}", "grid.p"), ("grid: {q: []}", "grid.q"),
    ("wait: []", "wait"), ("measured: []", "measured"),
])
def test_explicit_list_empty(tmp_path, text, path):
    msg = error_of(tmp_path, "name: x\n" + text)
    assert f": {path}: " in msg and ("empty" in msg or "at least one" in msg), msg


@pytest.mark.parametrize("text, path, detail", [
    ("alpha: [0.1, 0.1]", "alpha[1]", "0.1 follows 0.1"),
    ("grid: {p: [0.5, 0.2]}", "grid.p[1]", "0.2 follows 0.5"),
    ("wait: [2, 1]", "wait[1]", "1 follows 2"),
    ("wait: [0, 0]", "wait[1]", "0 follows 0"),
])
def test_list_duplicates_or_unsorted(tmp_path, text, path, detail):
    check(tmp_path, "name: x\n" + text, f": {path}: ", "strictly increasing", "duplicates",
          detail)


@pytest.mark.parametrize("text, path", [
    ("wait: -1", "wait"), ("wait: [0, -2]", "wait[1]"), ("wait: [1.5]", "wait[0]"),
    ("wait: '1'", "wait"),
])
def test_wait_negative_or_not_integer(tmp_path, text, path):
    check(tmp_path, "name: x\n" + text, f": {path}: D must be a non-negative integer")


def test_wait_too_large(tmp_path):
    check(tmp_path, "name: x\nwait: 100000", "wait: D = 100000 is too large")


def test_integral_float_wait_accepted():
    assert loads_config("name: x\nwait: [0, 2.0]").wait == (0, 2)


@pytest.mark.parametrize("key", ["process", "gps", "camera"])
def test_covariance_not_positive_definite(tmp_path, key):
    check(tmp_path, f"name: x\nnoise: {{{key}: [1, 1, 1, 1, -0.5, 1, 1, 1, 1, 1, 1, 1]}}",
          f"config.yaml: noise.{key}: must be symmetric positive definite "
          "(min eigenvalue -0.5)")
    check(tmp_path, f"name: x\nnoise: {{{key}: 0}}",
          f"noise.{key}: must be symmetric positive definite (min eigenvalue 0)")


def test_covariance_singular_full_matrix(tmp_path):
    rows = np.eye(12)
    rows[0, 1] = rows[1, 0] = 1.0  # eigenvalues 0 and 2 in the (x, y) block
    check(tmp_path, f"name: x\nnoise: {{gps: {rows.tolist()}}}",
          "noise.gps: must be symmetric positive definite")


def test_covariance_not_symmetric(tmp_path):
    rows = np.eye(12)
    rows[0, 1] = 0.5
    check(tmp_path, f"name: x\nnoise: {{process: {rows.tolist()}}}",
          "noise.process: must be symmetric positive definite (not symmetric: [0][1] = 0.5 "
          "but [1][0] = 0)")


def test_initial_semidefinite_ok_indefinite_refused(tmp_path):
    s = loads_config("name: x\nnoise: {initial: [0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1, 1]}")
    assert np.array(s.initial)[0, 0] == 0.0
    check(tmp_path, "name: x\nnoise: {initial: [0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1, -1]}",
          "noise.initial: must be symmetric positive semi-definite (min eigenvalue -1)")


def test_covariance_wrong_size_for_measured(tmp_path):
    head = "name: x\nmeasured: [x, y, z, roll, pitch, yaw]\n"
    check(tmp_path, head + "noise: {gps: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]}",
          "noise.gps: a diagonal list must have 6 entries", "measured state", "got 12")
    check(tmp_path, head + f"noise: {{camera: {np.eye(12).tolist()}}}",
          "noise.camera: must be 6 x 6", "got 12 rows")
    check(tmp_path, head + f"noise: {{camera: {[[1.0] * 5] * 6}}}",
          "noise.camera[0]: must be 6 x 6", "got a row of 5")
    check(tmp_path, "name: x\nnoise: {process: [1, 1, 1]}",
          "noise.process: a diagonal list must have 12 entries")
    check(tmp_path, "name: x\nnoise: {initial: [[1]]}", "noise.initial: must be 12 x 12")


def test_unknown_state_name(tmp_path):
    check(tmp_path, "name: x\nmeasured: [x, y, z, yaww]",
          "measured[3]: unknown state 'yaww' (did you mean 'yaw'?)")
    check(tmp_path, "name: x\nmeasured: everything", "measured: unknown state 'everything'",
          "valid: all, x, y, z")


def test_duplicate_measured_state(tmp_path):
    check(tmp_path, "name: x\nmeasured: [x, y, z, roll, pitch, yaw, x]",
          "measured[6]: duplicate measured state 'x'")


def test_unobservable_names_yaw(tmp_path):
    msg = check(tmp_path, "name: x\nmeasured: [x, y, z, vx, vy, vz, roll, pitch, roll_rate,"
                          " pitch_rate]",
                "config.yaml: measured: (A, C) is unobservable in yaw, yaw_rate: "
                "J would be infinite for every policy")
    assert "pitch" not in msg.split("unobservable in")[1].split(":")[0]


def test_observable_subset_accepted():
    s = loads_config("name: x\nmeasured: [x, y, z, roll, pitch, yaw]")
    assert s.matrices()["C"].shape == (6, 12)
    assert s.system().paper_matrices()[2].shape == (6, 12)


def test_grid_too_large(tmp_path):
    msg = check(tmp_path, "name: x\ngrid: {p: {start: 0, stop: 1, step: 0.0001},"
                          " q: {start: 0, stop: 1, step: 0.0001}}",
                "grid: the sweep is too large for memory", "3 x 101 x 10001 x 10001",
                "GiB", "4 GiB")
    gib = 3 * 101 * 10001 * 10001 * 8 / 2**30
    assert f"{gib:.1f} GiB" in msg


def test_grid_just_fits():
    # 2 x 101 x 1001 x 1001 x 8 B = 1.5 GiB: allowed (not materialised here)
    s = loads_config("name: x\nwait: [0, 1]\ngrid: {p: {start: 0, stop: 1, step: 0.001},"
                     " q: {start: 0, stop: 1, step: 0.001}}")
    assert len(s.p) == 1001 and s.p[-1] == 1.0


@pytest.mark.parametrize("text, path, nature", [
    ("model: {mass: 0}", "model.mass", "must be > 0"),
    ("model: {mass: -0.4}", "model.mass", "must be > 0"),
    ("model: {gravity: 0}", "model.gravity", "must be > 0"),
    ("model: {inertia: [1, 0, 1]}", "model.inertia[1]", "must be > 0"),
    ("model: {sample_time: 0}", "model.sample_time", "must be > 0"),
    ("model: {drag: [1, -1, 1]}", "model.drag[1]", "must be >= 0"),
])
def test_physical_parameters(tmp_path, text, path, nature):
    check(tmp_path, "name: x\n" + text, f": {path}: {nature}")


def test_zero_drag_allowed():
    assert loads_config("name: x\nmodel: {drag: [0, 0, 0]}").plant_config.drag == (0.0, 0.0, 0.0)


def test_model_overflow_refused(tmp_path):
    check(tmp_path, "name: x\nmodel: {sample_time: 1.0e+300}", "model:", "not finite")


@pytest.mark.parametrize("text, path, nature", [
    ("simulation: {runs: 0}", "simulation.runs", "must be an integer >= 1"),
    ("simulation: {duration: 0}", "simulation.duration", "must be > 0"),
    ("simulation: {duration: 0.01}", "simulation.duration", "at least model.sample_time"),
    ("simulation: {reference: {period: -60}}", "simulation.reference.period", "must be > 0"),
    ("simulation: {reference: {radius: 0}}", "simulation.reference.radius", "must be > 0"),
    ("simulation: {reference: {center: [0, 0]}}", "simulation.reference.center",
     "must be a list of 3 numbers"),
    ("simulation: {seed: -1}", "simulation.seed", "must be an integer >= 0"),
    ("simulation: {seed: 1.5}", "simulation.seed", "must be an integer"),
    ("simulation: {seed: abc}", "simulation.seed", "must be an integer"),
    ("simulation: {plant: nonlinaer}", "simulation.plant", "did you mean 'nonlinear'?"),
    ("simulation: {plant: quantum}", "simulation.plant", "must be 'linear' or 'nonlinear'"),
    ("simulation: {weights: {state: 0}}", "simulation.weights.state",
     "must be symmetric positive definite"),
    ("simulation: {weights: {state: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0]}}",
     "simulation.weights.state", "must be symmetric positive definite (min eigenvalue 0)"),
    ("simulation: {weights: {input: [1, 1, -1, 1]}}", "simulation.weights.input",
     "must be symmetric positive definite (min eigenvalue -1)"),
    ("simulation: {weights: {input: [1, 1, 1]}}", "simulation.weights.input",
     "must have 4 entries"),
])
def test_simulation(tmp_path, text, path, nature):
    check(tmp_path, "name: x\n" + text, f": {path}: ", nature)


@pytest.mark.parametrize("text, path, nature", [
    ("solver: {tol: 0}", "solver.tol", "must be in (0, 1e-3]"),
    ("solver: {tol: 0.01}", "solver.tol", "must be in (0, 1e-3]"),
    ("solver: {tol: -1.0e-9}", "solver.tol", "must be in (0, 1e-3]"),
    ("solver: {max_iter: 0}", "solver.max_iter", "must be an integer >= 1"),
    ("solver: {max_iter: 10.5}", "solver.max_iter", "must be an integer"),
])
def test_solver(tmp_path, text, path, nature):
    check(tmp_path, "name: x\n" + text, f": {path}: ", nature)


def test_solver_edges_accepted():
    s = loads_config("name: x\nsolver: {tol: 1.0e-3, max_iter: 1}")
    assert s.tol == 1e-3 and s.max_iter == 1


def test_huge_integer_refused(tmp_path):
    check(tmp_path, "name: x\nsimulation: {seed: " + "9" * 40 + "}", "simulation.seed",
          "at most")
    check(tmp_path, "name: x\nmodel: {mass: " + "9" * 400 + "}", "model.mass",
          "must be a finite number")


def test_huge_python_integers_from_parse_config():
    big = 10**5000  # str(big) raises in Python >= 3.11: messages must not call it
    for data, path in [({"name": "x", "simulation": {"seed": big}}, "simulation.seed"),
                       ({"name": "x", "wait": -big}, "wait"),
                       ({"name": "x", "alpha": [big]}, "alpha[0]"),
                       ({big: 1, "name": "x"}, "unknown key"),
                       ({"name": "x", "measured": [big]}, "measured[0]")]:
        with pytest.raises(UserError) as info:
            parse_config(data)
        assert path in str(info.value) and "internal error" not in str(info.value)
        assert "integer of about 5001 digits" in str(info.value)


def test_python_tag_refused_and_not_executed(tmp_path):
    target = tmp_path / "pwned"
    text = f'name: x\nmodel: !!python/object/apply:os.system ["touch {target}"]\n'
    check(tmp_path, text, "YAML tag '!!python/object/apply:os.system' is not allowed",
          "line 2")
    assert not target.exists()
    text = f'!!python/object/apply:os.system ["touch {target}"]\n'
    check(tmp_path, text, "is not allowed")
    assert not target.exists()
    check(tmp_path, "name: !!python/name:os.system ''\n", "is not allowed")


def test_python_tag_tmp_pwned(tmp_path):
    pwned = Path("/tmp/pwned")
    existed = pwned.exists()
    check(tmp_path, '!!python/object/apply:os.system ["touch /tmp/pwned"]\n', "not allowed")
    if not existed:
        assert not pwned.exists()


def test_deeply_nested_input(tmp_path):
    check(tmp_path, "name: x\nalpha: " + "[" * 50_000 + "]" * 50_000 + "\n",
          "nested too deeply")
    deep: list = []
    cur = deep
    for _ in range(100_000):
        cur.append([])
        cur = cur[0]
    with pytest.raises(UserError, match="alpha"):
        parse_config({"name": "x", "alpha": deep})


def _alias_bomb(depth: int = 8) -> str:
    """A YAML flow list standing for 12**(depth+1) numbers when expanded (12 KB as text)."""
    level = "&a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"
    for i in range(1, depth + 1):
        level = f"&a{i} [{level}, " + ", ".join([f"*a{i - 1}"] * 11) + "]"
    return level


def test_alias_bomb_is_cheap(tmp_path):
    bomb = _alias_bomb()
    t0 = time.perf_counter()
    check(tmp_path, f"name: x\nnoise: {{process: {bomb}}}\n",
          "noise.process[0][0]: must be a number, got a list of 12 items")
    check(tmp_path, f"name: x\nalpha: {bomb}\n", "alpha[0]: must be a number")
    check(tmp_path, f"name: x\nsimulation: {{weights: {{input: {bomb}}}}}\n",
          "simulation.weights.input: must be 4 x 4")
    check(tmp_path, f"name: x\nbomb: {bomb}\n", "unknown key 'bomb'")
    # a guard against expansion (12**9 = 5e9 items would take hours), not a benchmark: on
    # a loaded machine these four checks take well under a second, never a minute
    assert time.perf_counter() - t0 < 60.0


def test_recursive_structure(tmp_path):
    check(tmp_path, "name: x\nalpha: &a [*a]\n", "alpha[0]: must be a number")
    check(tmp_path, "name: x\nnoise: {process: &a [*a, *a]}\n", "noise.process")


def test_multiple_documents(tmp_path):
    check(tmp_path, "name: x\n---\nname: y\n", "YAML")


def test_parse_config_source_and_non_mapping():
    with pytest.raises(UserError, match=r"^mine: the top level must be a mapping"):
        parse_config([1, 2], source="mine")
    with pytest.raises(UserError, match=r"^<config>: the config is empty"):
        parse_config(None)


_QUICK_DATA = yaml.safe_load(QUICK.read_text(encoding="utf-8"))
_QUICK_DATA.update({
    "model": {"mass": 0.468, "gravity": 9.81, "drag": [1.0, 1.0, 1.0],
              "inertia": [4.85e-3, 4.85e-3, 8.801e-3], "sample_time": 0.1},
    "solver": {"tol": 1e-9, "max_iter": 100},
})
_QUICK_DATA["simulation"].update({"reference": {"center": [0.0, 0.0, 30.0], "radius": 30.0,
                                                "period": 60.0},
                                  "weights": {"state": 1.0, "input": [1, 1, 1, 1]},
                                  "seed": 1, "plant": "linear"})


def test_quick_with_every_key_written_out_is_valid():
    s = parse_config(copy.deepcopy(_QUICK_DATA))
    assert s.name == "quick" and s.max_iter == 100


@pytest.mark.parametrize("big", [1.0e+300, 1.0e+80])
def test_a_plant_too_large_for_float64_is_one_line_naming_the_plant(tmp_path, big):
    """Entries whose Krylov products overflow float64 (the rank tests would meet inf or an
    SVD that does not converge) are refused by name; the shipped plants are far below."""
    b = f"{big:.1e}"
    msg = error_of(tmp_path, f"name: big\nplant:\n  A: [[{b}, {b}], [{b}, -{b}]]\n"
                             f"  B: [[1.0], [{b}]]\nsensors:\n"
                             "  - {name: gps, measured: all, noise: 1.0, jam: loss}\n"
                             "  - {name: camera, measured: [x1], noise: 6.0}\n")
    assert ": plant: the discretised model is too large to analyse in float64" in msg, msg
