"""Tests of the scenario keys beyond the paper: plant, sensors, attack,
simulation.reference.states; Scenario.plant() / system(); the pinned physics hashes (on
which the cache keys are built) of paper-style configs, which use none of them."""
from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
from securetrack_cli.scenario.load import with_updates
import pytest
import scipy.linalg
import yaml

from securetrack_cli.scenario import sections
from securetrack_cli.scenario.load import default_scenario, load_config, loads_config, parse_config
from securetrack_cli.scenario.scenario import AttackConfig, Scenario
from securetrack_cli.errors import UserError
from securetrack_cli.model.quadrotor import STATE_NAMES, QuadrotorParams, linear_model
from securetrack_cli.model.system import System

from clikit import run

ROOT = Path(__file__).parents[1]
CONFIGS = ROOT / "configs"

# physics_sha256 of the paper-style configs (none of the keys plant / sensors / attack), as
# printed by
#   python -c "from securetrack_cli.scenario.load import default_scenario; print(default_scenario().physics_sha256())"
# and load_config(f).physics_sha256() for each file. Sweep cache keys are built on them:
# if one changes, every cached slice of the paper's scenario is silently recomputed.
PAPER_STYLE_PHYSICS_SHA256 = {
    "<default>": "6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453",
    "paper-fig2.yaml": "6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453",
    "quick.yaml": "6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453",
    "nonlinear-demo.yaml": "875da0e902e0a89186a72d5156bd5aff0965443abdfede6fdde6d57a3c6e3bc6",
}
PAPER_STYLE_TOP_KEYS = ["name", "model", "measured", "noise", "wait", "alpha", "grid",
                        "solver", "simulation"]

GENERAL = {
    "name": "general",
    "sensors": [
        {"name": "gps", "measured": ["x", "y", "z", "vx", "vy", "vz"],
         "noise": [2.25, 2.25, 4.0, 0.01, 0.01, 0.01], "jam": "noise", "wait": 1},
        {"name": "camera", "measured": ["x", "y", "z"], "noise": 9.0},
        {"name": "imu", "measured": ["roll", "pitch", "yaw", "roll_rate", "pitch_rate",
                                     "yaw_rate"], "noise": 1.0e-3, "always_on": True},
    ],
    "attack": {"model": "bursty", "correlation": 0.8, "inflation": 50.0},
}
SCALAR = {
    "name": "scalar",
    "plant": {"A": [[1.2]], "B": [[1.0]]},
    "sensors": [{"name": "s1", "measured": "all", "noise": 1.0, "jam": "loss"},
                {"name": "s2", "measured": ["x1"], "noise": 4.0}],
}
TWO = {
    "name": "two",
    "plant": {"A": [[1.0, 0.1], [0.0, 1.0]], "B": [[0.005], [0.1]], "states": ["p", "v"],
              "sample_time": 0.1},
    "sensors": [{"name": "a", "measured": ["p"], "noise": 1.0, "jam": "loss"},
                {"name": "b", "measured": ["p", "v"], "noise": [4.0, 1.0]}],
    "simulation": {"reference": {"states": ["p", "v"]}},
}


def parse(data: dict) -> Scenario:
    return parse_config(copy.deepcopy(data), source="c.yaml")


def error(data: dict) -> str:
    with pytest.raises(UserError) as info:
        parse(data)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("c.yaml: "), msg
    assert "internal error" not in msg, msg
    return msg


def with_(data: dict, path: str, value) -> dict:
    """A copy of ``data`` with the dotted ``path`` (list indices as numbers) set; value
    DELETE removes the key."""
    out = copy.deepcopy(data)
    node = out
    parts = [int(p) if p.isdigit() else p for p in path.split(".")]
    for part in parts[:-1]:
        if isinstance(part, str) and part not in node:
            node[part] = {}
        node = node[part]
    if value is DELETE:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return out


DELETE = object()


# --------------------------------------------------------------------------- paper-style configs


@pytest.mark.parametrize("name", sorted(PAPER_STYLE_PHYSICS_SHA256))
def test_physics_hash_of_paper_style_configs_is_pinned(name):
    s = default_scenario() if name == "<default>" else load_config(CONFIGS / name)
    assert s.physics_sha256() == PAPER_STYLE_PHYSICS_SHA256[name]
    assert list(s.to_dict()) == PAPER_STYLE_TOP_KEYS
    assert "states" not in s.to_dict()["simulation"]["reference"]
    assert s.written == frozenset() and s.is_quadrotor


def test_paper_style_config_system_is_the_papers():
    s = default_scenario()
    m = s.matrices()
    sys_ = s.system()
    ref = System.paper(m["A"], m["W"], m["C"], m["V1"], m["V2"])
    got = sys_.paper_matrices()
    assert got is not None
    for x, y in zip(got, ref.paper_matrices()):
        np.testing.assert_array_equal(x, y)
    assert [x.name for x in sys_.sensors] == ["gps", "camera"]
    assert [x.jam for x in sys_.sensors] == ["loss", "none"]
    assert sys_.attack.model == "bernoulli"
    np.testing.assert_array_equal(s.system().sensors[0].c, m["C"])


def test_paper_style_config_plant_is_the_quadrotor():
    s = loads_config("name: x\nmodel: {mass: 0.5, sample_time: 0.05}\nmeasured: [x, y, z, "
                     "roll, pitch, yaw]\n")
    plant = s.plant()
    a, b = linear_model(QuadrotorParams(mass=0.5, sample_time=0.05))
    np.testing.assert_array_equal(plant.a, a)
    np.testing.assert_array_equal(plant.b, b)
    assert plant.states == STATE_NAMES and plant.sample_time == 0.05
    assert plant.quadrotor.mass == 0.5
    c = s.system().sensors[0].c
    assert c.shape == (6, 12) and np.array_equal(c[:, :6], np.eye(6)) and not c[:, 6:].any()


# --------------------------------------------------------------------------- good input


def test_general_sensors_resolved():
    s = parse(GENERAL)
    sys_ = s.system()
    assert [x.name for x in sys_.sensors] == ["gps", "camera", "imu"]
    assert sys_.selectable == (0, 1) and sys_.always_on == (2,)
    gps, cam, imu = sys_.sensors
    x = np.arange(1.0, 13.0)  # state values 1..12 in STATE_NAMES order
    idx = {n: i for i, n in enumerate(STATE_NAMES)}
    # C x reads exactly the named states, in the order given
    np.testing.assert_array_equal(gps.c @ x, [x[idx[n]] for n in ("x", "y", "z", "vx", "vy",
                                                                   "vz")])
    np.testing.assert_array_equal(cam.c @ x, x[:3])
    np.testing.assert_array_equal(imu.c @ x, [x[idx[n]] for n in GENERAL["sensors"][2]
                                              ["measured"]])
    np.testing.assert_array_equal(gps.noise, np.diag([2.25, 2.25, 4.0, 0.01, 0.01, 0.01]))
    np.testing.assert_array_equal(cam.noise, 9.0 * np.eye(3))
    assert (gps.jam, cam.jam, imu.jam) == ("noise", "none", "none")
    assert imu.always_on and not cam.always_on
    assert gps.wait == 1 and sys_.waits(4) == (1, 4)
    assert sys_.attack.model == "bursty" and sys_.attack.correlation == 0.8
    assert sys_.attack.inflation == 50.0
    assert sys_.paper_matrices() is None
    assert "C" not in s.matrices()


def test_defaults_of_plant_sensors_and_attack():
    s = parse(SCALAR)
    assert s.plant().states == ("x1",)
    assert s.plant_config.time == "discrete" and s.plant().sample_time == 1.0
    sens = s.system().sensors
    assert [x.jam for x in sens] == ["loss", "none"]
    assert [x.always_on for x in sens] == [False, False]
    assert [x.wait for x in sens] == [0, 0]
    assert s.system().attack.model == "bernoulli" and s.attack == AttackConfig()
    assert "attack" not in s.to_dict() and s.written == frozenset({"sensors"})
    assert s.simulation.states == () and s.simulation.center == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(s.simulation.Q, np.eye(1))
    np.testing.assert_array_equal(s.simulation.R, np.eye(1))
    q = parse(GENERAL)
    assert q.simulation.states == ("x", "y", "z")
    assert q.simulation.center == (0.0, 0.0, 30.0)


def test_continuous_plant_is_zero_order_hold_of_the_double_integrator():
    ts = 0.2
    s = parse(with_(with_(TWO, "plant.A", [[0.0, 1.0], [0.0, 0.0]]), "plant",
                    {"A": [[0.0, 1.0], [0.0, 0.0]], "B": [[0.0], [1.0]], "time": "continuous",
                     "sample_time": ts, "states": ["p", "v"]}))
    plant = s.plant()
    # closed form: A = [[1, T], [0, 1]], B = [T^2/2, T]
    np.testing.assert_allclose(plant.a, [[1.0, ts], [0.0, 1.0]], rtol=0, atol=1e-14)
    np.testing.assert_allclose(plant.b, [[ts * ts / 2], [ts]], rtol=0, atol=1e-14)
    assert plant.sample_time == ts


def test_continuous_plant_matches_expm():
    ac = [[-0.5, 1.0, 0.0], [0.0, -1.0, 2.0], [0.3, 0.0, -2.0]]
    bc = [[0.0], [0.0], [1.0]]
    data = {"name": "c", "plant": {"A": ac, "B": bc, "time": "continuous", "sample_time": 0.3}}
    plant = parse(data).plant()
    np.testing.assert_allclose(plant.a, scipy.linalg.expm(0.3 * np.array(ac)), rtol=1e-12)
    # B = int_0^T e^{A s} ds B = A^-1 (e^{AT} - I) B for invertible A
    ref_b = np.linalg.solve(np.array(ac), (scipy.linalg.expm(0.3 * np.array(ac)) - np.eye(3))
                            @ np.array(bc))
    np.testing.assert_allclose(plant.b, ref_b, rtol=1e-10, atol=1e-14)


def test_general_plant_without_sensors_uses_measured_and_paper_noises():
    data = {"name": "g", "plant": TWO["plant"], "measured": ["p"],
            "noise": {"gps": 1.0, "camera": 4.0}}
    s = parse(data)
    sys_ = s.system()
    assert [x.name for x in sys_.sensors] == ["gps", "camera"]
    np.testing.assert_array_equal(sys_.sensors[0].c, [[1.0, 0.0]])
    m = s.matrices()  # the paper's structure on another plant: C, V1, V2 available
    np.testing.assert_array_equal(m["C"], [[1.0, 0.0]])
    assert s.system().paper_matrices()[2].shape == (1, 2)


def test_sample_time_and_duration():
    msg = error(with_(TWO, "simulation.duration", 0.05))
    assert "simulation.duration: must be at least plant.sample_time (0.1 s)" in msg


def test_weights_sized_by_plant():
    s = parse(with_(TWO, "simulation.weights", {"state": [1.0, 2.0], "input": 3.0}))
    np.testing.assert_array_equal(s.simulation.Q, np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(s.simulation.R, [[3.0]])
    assert "simulation.weights.state" in error(with_(TWO, "simulation.weights",
                                                     {"state": [1.0, 2.0, 3.0]}))
    assert "simulation.weights.input" in error(with_(TWO, "simulation.weights",
                                                     {"input": [1.0, 2.0]}))
    # the quadrotor's sizes stay 12 and 4
    assert "12" in error(with_(GENERAL, "simulation.weights", {"state": [1.0, 2.0]}))


def test_reference_states():
    s = parse(TWO)
    assert s.simulation.states == ("p", "v") and s.simulation.center == (0.0, 0.0)
    s = parse(with_(GENERAL, "simulation.reference", {"states": ["x", "y"]}))
    assert s.simulation.states == ("x", "y") and s.simulation.center == (0.0, 0.0)
    assert s.to_dict()["simulation"]["reference"]["states"] == ["x", "y"]
    s = parse(with_(TWO, "simulation.reference", {"states": ["v", "p"], "center": [1.0, 2.0]}))
    assert s.simulation.center == (1.0, 2.0)


def test_selectable_limit_is_one_constant(monkeypatch):
    three = with_(GENERAL, "sensors.2.always_on", False)
    assert parse(three).system().n_selectable == 3  # optimize takes N >= 3 sensors
    monkeypatch.setattr(sections, "MAX_SELECTABLE", 2)
    assert "needs exactly 2 selectable sensors" in error(three)


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("data", [GENERAL, SCALAR, TWO,
                                  with_(TWO, "plant.time", "continuous"),
                                  with_(GENERAL, "attack", {"model": "bernoulli",
                                                            "inflation": 3.0})],
                         ids=["general", "scalar", "two", "continuous", "bernoulli-noise"])
def test_round_trip(data):
    s = parse(data)
    again = parse_config(s.to_dict())
    assert again == s
    assert again.physics_sha256() == s.physics_sha256()
    text = loads_config(s.to_yaml())
    assert text == s


def test_round_trip_realistic():
    s = load_config(CONFIGS / "realistic.yaml")
    assert parse_config(s.to_dict()) == s
    sys_ = s.system()
    assert [x.name for x in sys_.sensors] == ["gps", "camera", "imu"]
    assert sys_.attack.model == "bursty" and s.wait == (0, 2, 5)
    assert sys_.sensors[2].always_on and sys_.sensors[0].jam == "loss"


def test_with_updates_keeps_the_general_keys():
    s = parse(GENERAL)
    t = with_updates(s, name="other")
    assert t.sensors == s.sensors and t.attack == s.attack and t.written == s.written
    assert t.physics_sha256() == s.physics_sha256()


# --------------------------------------------------------------------------- physics hash

PHYSICS_CHANGES = [
    ("sensors.0.measured", ["x", "y", "z", "vy", "vx", "vz"]),
    ("sensors.0.noise", [2.25, 2.25, 4.0, 0.01, 0.01, 0.02]),
    ("sensors.0.jam", "loss"),
    ("sensors.0.wait", 2),
    ("sensors.1.jam", "loss"),
    ("sensors.2.noise", 2.0e-3),
    ("sensors.2.always_on", DELETE),  # imu becomes selectable... needs 3 -> see below
    ("attack.model", "bernoulli"),
    ("attack.correlation", 0.5),
    ("attack.inflation", 40.0),
    ("noise.process", 2.0),
    ("model.mass", 0.5),
]


@pytest.mark.parametrize("path,value", PHYSICS_CHANGES, ids=[p for p, _ in PHYSICS_CHANGES])
def test_physics_hash_changes_with_every_physics_field(monkeypatch, path, value):
    monkeypatch.setattr(sections, "MAX_SELECTABLE", 3)
    data = with_(GENERAL, path, value)
    if path == "attack.model":
        data["attack"].pop("correlation")
    if path == "sensors.0.jam":
        data["attack"].pop("inflation")
    assert parse(data).physics_sha256() != parse(GENERAL).physics_sha256()


PLANT_CHANGES = [
    ("plant.A", [[1.0, 0.2], [0.0, 1.0]]),
    ("plant.B", [[0.005], [0.2]]),
    ("plant.time", "continuous"),
    ("plant.sample_time", 0.2),
    ("plant.states", ["q", "v"]),
    ("sensors.0.measured", ["v"]),
    ("sensors.1.noise", [4.0, 2.0]),
    ("attack", {"model": "bursty", "correlation": 0.1}),
]


@pytest.mark.parametrize("path,value", PLANT_CHANGES, ids=[p for p, _ in PLANT_CHANGES])
def test_physics_hash_changes_with_plant_fields(path, value):
    data = with_(TWO, path, value)
    if path == "plant.states":
        data = with_(data, "sensors.0.measured", ["q"])
        data = with_(data, "sensors.1.measured", ["q", "v"])
        data = with_(data, "simulation.reference.states", ["q", "v"])
    if path == "sensors.0.measured":
        data = with_(data, "sensors.1.measured", ["p"])
        data = with_(data, "sensors.1.noise", 4.0)
        base = with_(with_(TWO, "sensors.1.measured", ["p"]), "sensors.1.noise", 4.0)
        assert parse(data).physics_sha256() != parse(base).physics_sha256()
        return
    assert parse(data).physics_sha256() != parse(TWO).physics_sha256()


def test_physics_hash_ignores_non_physics():
    base = parse(GENERAL).physics_sha256()
    for path, value in [("name", "other"), ("simulation.seed", 1), ("wait", [0, 3]),
                        ("alpha", [0.1]), ("grid", {"p": [0.5]}), ("noise.initial", 2.0),
                        ("solver", {"tol": 1.0e-8})]:
        assert parse(with_(GENERAL, path, value)).physics_sha256() == base, path


def test_general_physics_differs_from_paper():
    paper_like = {"name": "p", "sensors": [
        {"name": "gps", "measured": "all", "noise": 1.0, "jam": "loss"},
        {"name": "camera", "measured": "all", "noise": 4.0}]}
    s = parse(paper_like)
    # the same numbers as the paper's scenario (the fast solver applies) ...
    for x, y in zip(s.system().paper_matrices(), default_scenario().system().paper_matrices()):
        np.testing.assert_array_equal(x, y)
    # ... but a file with sensors: is its own cache entry
    assert s.physics_sha256() != default_scenario().physics_sha256()


@pytest.mark.parametrize("measured", ["all", ["x", "y", "z", "roll", "pitch", "yaw"]])
def test_the_papers_keys_and_the_general_ones_are_one_representation(measured):
    """The paper's keys and the same sensors written as `sensors` (and `attack`) resolve
    to one Scenario but for `written`: the same sensors, attacker, plant and System; only
    the words written back and the form of the physics hash differ."""
    paper = parse({"name": "p", "measured": measured,
                   "noise": {"gps": 2.0, "camera": 5.0, "process": 0.5}})
    listed = parse({"name": "p", "sensors": [
        {"name": "gps", "measured": measured, "noise": 2.0, "jam": "loss"},
        {"name": "camera", "measured": measured, "noise": 5.0}],
        "attack": {"model": "bernoulli"}, "noise": {"process": 0.5}})
    assert paper.written == frozenset() and listed.written == {"sensors", "attack"}
    assert dataclasses.replace(listed, written=frozenset()) == paper
    a, b = paper.system(), listed.system()
    for x, y in [(a.a, b.a), (a.w, b.w)] + [(s.c, t.c) for s, t in zip(a.sensors, b.sensors)] \
            + [(s.noise, t.noise) for s, t in zip(a.sensors, b.sensors)]:
        assert x.tobytes() == y.tobytes()
    assert a.attack == b.attack and paper.names() == listed.names()
    assert "measured" in paper.to_dict() and "sensors" not in paper.to_dict()
    assert "sensors" in listed.to_dict() and "measured" not in listed.to_dict()
    assert list(paper.physics_dict()) == ["model", "measured", "noise"]
    assert paper.physics_sha256() != listed.physics_sha256()


def test_what_was_written_must_fit_the_sensors_and_attacker():
    s = default_scenario()
    three = s.sensors + (dataclasses.replace(s.sensors[1], name="imu", always_on=True),)
    with pytest.raises(ValueError, match="the paper's gps and camera"):
        dataclasses.replace(s, sensors=three)
    with pytest.raises(ValueError, match="the paper's gps and camera"):
        dataclasses.replace(s, sensors=(dataclasses.replace(s.sensors[0], jam="noise"),
                                        s.sensors[1]))
    with pytest.raises(ValueError, match="the attacker is the default"):
        dataclasses.replace(s, attack=AttackConfig("bursty", correlation=0.5))
    with pytest.raises(ValueError, match="not among"):
        dataclasses.replace(s, written=frozenset({"plant"}))
    both = dataclasses.replace(s, sensors=three, attack=AttackConfig("bursty", 0.5),
                               written=frozenset({"sensors", "attack"}))
    assert parse_config(both.to_dict()) == both


# --------------------------------------------------------------------------- bad input

BAD = [
    # (data, key path in the message, fragment)
    (with_(GENERAL, "measured", "all"), "measured", "together with 'sensors'"),
    (with_(GENERAL, "noise", {"gps": 1.0}), "noise.gps", "together with 'sensors'"),
    (with_(GENERAL, "noise", {"camera": 1.0}), "noise.camera", "together with 'sensors'"),
    (with_(TWO, "model", {"mass": 1.0}), "model", "together with 'plant'"),
    (with_(GENERAL, "sensors", "gps"), "sensors", "must be a list of sensors"),
    (with_(GENERAL, "sensors", []), "sensors", "needs 2 to 4 selectable sensors"),
    (with_(GENERAL, "sensors.1.always_on", True), "sensors", "got 1 (gps)"),
    (with_(GENERAL, "sensors", [{"name": f"s{i}", "measured": "all", "noise": 1.0}
                                for i in range(5)]), "sensors", "got 5 (s0, s1, s2, s3, s4)"),
    (with_(GENERAL, "sensors.1", 3), "sensors[1]", "must be a mapping"),
    (with_(GENERAL, "sensors.1.name", DELETE), "sensors[1]", "missing required key 'name'"),
    (with_(GENERAL, "sensors.1.measured", DELETE), "sensors[1]", "'measured'"),
    (with_(GENERAL, "sensors.1.noise", DELETE), "sensors[1]", "'noise'"),
    (with_(GENERAL, "sensors.1.nois", 1.0), "sensors[1]", "did you mean 'noise'"),
    (with_(GENERAL, "sensors.2.name", "gps"), "sensors[2].name", "duplicate sensor name 'gps'"),
    (with_(GENERAL, "sensors.2.name", "all"), "sensors[2].name", "reserved"),
    (with_(GENERAL, "sensors.2.name", "i m u"), "sensors[2].name", "must be a sensor name"),
    (with_(GENERAL, "sensors.2.name", 5), "sensors[2].name", "must be a sensor name"),
    (with_(GENERAL, "sensors.1.measured", ["x", "yy"]), "sensors[1].measured[1]",
     "unknown state 'yy' (did you mean 'y'?)"),
    (with_(GENERAL, "sensors.1.measured", ["x", "x"]), "sensors[1].measured[1]", "duplicate"),
    (with_(GENERAL, "sensors.1.measured", []), "sensors[1].measured", "at least one state"),
    (with_(GENERAL, "sensors.1.noise", [1.0, 2.0]), "sensors[1].noise", "3 entries"),
    (with_(GENERAL, "sensors.1.noise", -1.0), "sensors[1].noise", "positive definite"),
    (with_(GENERAL, "sensors.1.jam", "jammed"), "sensors[1].jam",
     "must be one of 'none', 'loss', 'noise'"),
    (with_(GENERAL, "sensors.2.always_on", "yes"), "sensors[2].always_on", "true or false"),
    (with_(GENERAL, "sensors.1.wait", 2), "sensors[1].wait", "`wait` axis"),
    (with_(GENERAL, "sensors.1.wait", 0), "sensors[1].wait", "S2"),
    (with_(GENERAL, "sensors.2.wait", 1), "sensors[2].wait", "always_on"),
    (with_(GENERAL, "sensors.0.wait", -1), "sensors[0].wait", ">= 0"),
    (with_(GENERAL, "sensors.0.wait", 1.5), "sensors[0].wait", "integer"),
    (with_(GENERAL, "sensors.2.measured", ["roll", "pitch", "roll_rate", "pitch_rate"]),
     "sensors", "unobservable in yaw, yaw_rate"),
    (with_(GENERAL, "attack", 3), "attack", "must be a mapping"),
    (with_(GENERAL, "attack.model", "burst"), "attack.model", "did you mean 'bursty'"),
    (with_(GENERAL, "attack.correlation", DELETE), "attack", "bursty needs 'correlation'"),
    (with_(GENERAL, "attack.correlation", 1.0), "attack.correlation", "[0, 1)"),
    (with_(GENERAL, "attack.correlation", -0.1), "attack.correlation", "[0, 1)"),
    (with_(GENERAL, "attack.correlation", "high"), "attack.correlation", "must be a number"),
    (with_(with_(GENERAL, "attack.model", "bernoulli"), "attack.correlation", 0.5),
     "attack.correlation", "only to model: bursty"),
    (with_(GENERAL, "attack.inflation", 1.0), "attack.inflation", "must be > 1"),
    (with_(GENERAL, "attack.inflation", DELETE), "attack", "needs attack.inflation"),
    (with_(GENERAL, "attack", DELETE), "sensors", "needs attack.inflation"),
    (with_(with_(GENERAL, "sensors.0.jam", "loss"), "attack.inflation", 3.0),
     "attack.inflation", "no sensor has it"),
    (with_(GENERAL, "attack.memory", 1), "attack", "unknown key 'memory'"),
    (with_(TWO, "plant", [[1.0]]), "plant", "must be a mapping"),
    (with_(TWO, "plant.A", DELETE), "plant", "missing required key 'A'"),
    (with_(TWO, "plant.B", DELETE), "plant", "missing required key 'B'"),
    (with_(TWO, "plant.A", 1.2), "plant.A", "list of rows"),
    (with_(TWO, "plant.A", [1.0, 2.0]), "plant.A", "list of rows"),
    (with_(TWO, "plant.A", [[1.0, 0.1]]), "plant.A", "square"),
    (with_(TWO, "plant.A", [[1.0, 0.1], [0.0]]), "plant.A[1]", "has 1 entries"),
    (with_(TWO, "plant.A", [[1.0, 0.1], [0.0, "x"]]), "plant.A[1][1]", "must be a number"),
    (with_(TWO, "plant.A", [[1.0, 0.1], [0.0, float("nan")]]), "plant.A[1][1]", "finite"),
    (with_(TWO, "plant.A", [[1.0, 0.1], []]), "plant.A[1]", "empty row"),
    (with_(TWO, "plant.B", [[0.1]]), "plant.B", "must have 2 rows"),
    (with_(TWO, "plant.time", "analog"), "plant.time", "'discrete' or 'continuous'"),
    (with_(TWO, "plant.time", "continuous") | {"plant": {**TWO["plant"], "time": "continuous",
                                                         "sample_time": -1.0}},
     "plant.sample_time", "must be > 0"),
    ({"name": "c", "plant": {"A": [[0.0]], "B": [[1.0]], "time": "continuous"}}, "plant",
     "needs 'sample_time'"),
    ({"name": "c", "plant": {"A": [[800.0]], "B": [[1.0]], "time": "continuous",
                             "sample_time": 10.0}}, "plant", "not finite"),
    (with_(TWO, "plant.states", ["p"]), "plant.states", "must name all 2 states"),
    (with_(TWO, "plant.states", "p"), "plant.states", "must be a list of 2 state names"),
    (with_(TWO, "plant.states", ["p", "p"]), "plant.states[1]", "duplicate state name 'p'"),
    (with_(TWO, "plant.states", ["p", "2v"]), "plant.states[1]", "must be a state name"),
    (with_(TWO, "plant.states", ["p", "all"]), "plant.states[1]", "reserved"),
    (with_(with_(with_(TWO, "sensors.1.measured", ["v"]), "sensors.1.noise", 4.0),
           "sensors.0.measured", ["v"]), "sensors", "unobservable in p:"),
    (with_(TWO, "sensors.1.measured", ["x"]), "sensors[1].measured[0]", "unknown state 'x'"),
    (with_(TWO, "simulation.plant", "nonlinear"), "simulation.plant", "quadrotor"),
    (with_(TWO, "simulation.reference.states", ["p"]), "simulation.reference.states",
     "2 or 3 state names"),
    (with_(TWO, "simulation.reference.states", ["p", "v", "p", "v"]),
     "simulation.reference.states", "2 or 3 state names"),
    (with_(TWO, "simulation.reference.states", "p"), "simulation.reference.states",
     "2 or 3 state names"),
    (with_(TWO, "simulation.reference.states", ["p", "p"]), "simulation.reference.states[1]",
     "duplicate reference state 'p'"),
    (with_(TWO, "simulation.reference.states", ["p", "w"]), "simulation.reference.states[1]",
     "unknown state 'w'"),
    (with_(TWO, "simulation.reference.center", [0.0, 0.0, 1.0]), "simulation.reference.center",
     "2 numbers"),
    (with_(GENERAL, "simulation.reference.states", ["x", "y", "q"]),
     "simulation.reference.states[2]", "unknown state 'q'"),
    (with_(TWO, "noise.process", [1.0, 2.0, 3.0]), "noise.process", "2 entries"),
    (with_(TWO, "noise.initial", [[1.0]]), "noise.initial", "2 x 2"),
]


@pytest.mark.parametrize("data,path,fragment", BAD,
                         ids=[f"{i}-{p}" for i, (_, p, _f) in enumerate(BAD)])
def test_bad_key_is_one_line_naming_its_path(data, path, fragment):
    msg = error(data)
    assert msg.startswith(f"c.yaml: {path}: "), msg
    assert fragment in msg, msg


def test_observability_names_generic_states():
    # x3 is driven by nothing and seen by nobody: only it is unobservable
    data = {"name": "o", "plant": {"A": [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.9]],
                                   "B": [[0.0], [1.0], [0.0]], "states": ["pos", "vel", "bias"]},
            "sensors": [{"name": "a", "measured": ["pos"], "noise": 1.0, "jam": "loss"},
                        {"name": "b", "measured": ["pos"], "noise": 2.0}]}
    assert error(data) == ("c.yaml: sensors: (A, the rows of every sensor) is unobservable in "
                           "bias: J would be infinite for every policy")
    # an always-on sensor's rows count too
    data["sensors"].append({"name": "c", "measured": ["bias"], "noise": 1.0, "always_on": True})
    assert parse(data).system().always_on == (2,)


def test_observability_sees_coupled_states():
    # p is integrated from v: measuring p observes both, measuring v leaves p unobservable
    base = with_(TWO, "sensors.1.measured", ["p"])
    base = with_(base, "sensors.1.noise", 4.0)
    assert parse(base).system().n_selectable == 2
    only_v = with_(with_(base, "sensors.0.measured", ["v"]), "sensors.1.measured", ["v"])
    assert "unobservable in p:" in error(only_v)


# --------------------------------------------------------------------------- through the CLI

SWEEP_BAD = {0, 4, 13, 24, 29, 32, 39, 50, 58, 64, 67}


@pytest.mark.parametrize("i", range(len(BAD)), ids=[f"{i}-{p}" for i, (_, p, _f) in
                                                     enumerate(BAD)])
def test_bad_key_through_cli_is_one_line_and_writes_nothing(isolated, capsys, i):
    """validate for every case, sweep (which must not write) for a few."""
    data, path, fragment = BAD[i]
    cfg = isolated / "c.yaml"
    cfg.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = isolated / "out.h5"
    commands = [["validate", "c.yaml"]]
    if i in SWEEP_BAD:
        commands.append(["sweep", "c.yaml", "-o", str(out), "-q"])
    for args in commands:
        rc, stdout, err = run(capsys, *args)
        assert rc == 2, (args, stdout, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert f"c.yaml: {path}: " in lines[0] and fragment in lines[0], lines[0]
        assert "Traceback" not in err
    assert list(isolated.iterdir()) == [cfg]  # nothing written


def test_validate_prints_sensors_and_attack(capsys):
    rc, text, _err = run(capsys, "validate", CONFIGS / "realistic.yaml", "--full")
    assert rc == 0
    lines = [x for x in text.splitlines() if x.startswith("# ")]
    gps = next(x for x in lines if x.startswith("#   gps [S1]"))
    assert "measures x, y, z, vx, vy, vz (6 rows)" in gps and "jam loss" in gps
    assert "noise diag [2.25, 2.25, 6.25, 0.01, 0.01, 0.01]" in gps and "wait 0" in gps
    cam = next(x for x in lines if x.startswith("#   camera [S2]"))
    assert "(3 rows)" in cam and "noise 9 I" in cam and "D = 0, 2, 5" in cam
    imu = next(x for x in lines if x.startswith("#   imu [always on]"))
    assert "(6 rows)" in imu and "every step" in imu
    att = next(x for x in lines if x.startswith("# attack: bursty"))
    # at alpha = 0.5 and c = 0.8 a burst lasts 1 / (1 - (0.5 + 0.8 * 0.5)) = 10 steps
    assert "correlation c = 0.8" in att and "10 steps" in att
    # the YAML part is still the resolved config
    assert parse_config(yaml.safe_load(text)) == load_config(CONFIGS / "realistic.yaml")


def test_reference_states_indices():
    assert default_scenario().reference_states() == (0, 1, 2)
    assert parse(with_(TWO, "simulation.reference.states", ["v", "p"])).reference_states() \
        == (1, 0)
    with pytest.raises(UserError, match="simulation.reference.states: required to simulate"):
        parse(SCALAR).reference_states()

