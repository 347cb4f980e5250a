"""The JSON Schema of scenario files (`securetrack schema`): generated from the
key table the parser reads (securetrack_cli.keys.SPEC), valid, satisfied by every shipped
config, violated by bad ones, and in agreement with the parser."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from securetrack_cli.scenario import keys
from securetrack_cli.scenario.load import load_config, parse_config
from securetrack_cli.errors import UserError
from securetrack_cli.model.system import ATTACK_MODELS, JAM_KINDS

from clikit import run
from test_config_scenarios import DELETE, GENERAL, SCALAR, TWO, parse, with_

ROOT = Path(__file__).parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.fixture(scope="module")
def validator():
    schema = keys.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_cli_prints_the_schema(capsys):
    rc, out, err = run(capsys, "schema")
    assert rc == 0, err
    assert json.loads(out) == keys.json_schema()


def test_checked_in_schema_is_generated():
    """docs/scenario.schema.json (for editors) is the generated schema, not a hand copy:
    regenerate it with `securetrack schema > docs/scenario.schema.json`."""
    text = (ROOT / "docs" / "scenario.schema.json").read_text(encoding="utf-8")
    assert json.loads(text) == keys.json_schema()


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_configs_satisfy_the_schema(validator, path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    errors = [e.message for e in validator.iter_errors(data)]
    assert not errors, errors
    load_config(path)  # and the parser accepts them


@pytest.mark.parametrize("data", [GENERAL, SCALAR, TWO], ids=["general", "scalar", "two"])
def test_resolved_configs_satisfy_the_schema(validator, data):
    """to_dict (what result files record) is a valid scenario file too."""
    assert not list(validator.iter_errors(data))
    assert not [e.message for e in validator.iter_errors(parse(data).to_dict())]


BAD = [
    {"nam": "x"},
    {"name": "x", "foo": 1},
    {"name": 3},
    {"name": ""},
    {"name": "x", "model": {"mass": -1.0}},
    {"name": "x", "model": {"drag": [1.0, 1.0]}},
    {"name": "x", "measured": []},
    {"name": "x", "measured": 5},
    {"name": "x", "alpha": 1.5},
    {"name": "x", "alpha": {"start": 0.0, "stop": 1.0}},
    {"name": "x", "grid": {"p": [0.1, -0.1]}},
    {"name": "x", "wait": -1},
    {"name": "x", "wait": [0, 0]},
    {"name": "x", "solver": {"tol": 0.1}},
    {"name": "x", "solver": {"max_iter": 0}},
    {"name": "x", "noise": {"process": "big"}},
    {"name": "x", "simulation": {"plant": "quantum"}},
    {"name": "x", "simulation": {"runs": 0}},
    {"name": "x", "simulation": {"reference": {"states": ["x"]}}},
    with_(TWO, "model", {"mass": 1.0}),
    with_(GENERAL, "measured", "all"),
    with_(GENERAL, "noise", {"gps": 1.0}),
    with_(GENERAL, "noise", {"camera": 1.0}),
    with_(GENERAL, "sensors", []),
    with_(GENERAL, "sensors.0.jam", "jammed"),
    with_(GENERAL, "sensors.0.always_on", "yes"),
    with_(GENERAL, "sensors.0.wait", -1),
    with_(GENERAL, "sensors.0.name", "all the sensors"),
    with_(GENERAL, "sensors.0.noise", "low"),
    with_(GENERAL, "sensors.0.extra", 1),
    {"name": "x", "sensors": [{"name": "a", "measured": "all"},
                              {"name": "b", "measured": "all", "noise": 1.0}]},
    with_(GENERAL, "attack.model", "burst"),
    with_(GENERAL, "attack.correlation", 1.0),
    with_(GENERAL, "attack.inflation", 1.0),
    with_(TWO, "plant.A", 1.0),
    with_(TWO, "plant.B", DELETE),
    with_(TWO, "plant.time", "analog"),
    with_(TWO, "plant.states", ["p", "p"]),
]


@pytest.mark.parametrize("data", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_configs_fail_the_schema_and_the_parser(validator, data):
    assert list(validator.iter_errors(data)), data
    with pytest.raises(UserError):
        parse_config(copy.deepcopy(data), source="c.yaml")


def test_enums_are_the_models():
    assert keys.lookup("sensors.jam").enum == JAM_KINDS
    assert keys.lookup("attack.model").enum == ATTACK_MODELS
    schema = keys.json_schema()
    item = schema["properties"]["sensors"]["items"]
    assert item["properties"]["jam"]["enum"] == list(JAM_KINDS)
    assert item["required"] == ["name", "measured", "noise"]
    assert schema["properties"]["attack"]["properties"]["model"]["enum"] == list(ATTACK_MODELS)


# --------------------------------------------------------------------------- parser = table


def _leaves(key: keys.Key, path: str = ""):
    for name, child in key.children.items():
        sub = f"{path}.{name}" if path else name
        if child.kind == "section":
            yield from _leaves(child, sub)
        elif child.kind == "list" and child.item is not None and child.item.kind == "section":
            yield from _leaves(child.item, sub + "[0]")
        else:
            yield sub, child


LEAVES = list(_leaves(keys.SPEC))


def _base_for(path: str) -> dict:
    if path.startswith("plant") or path.startswith("simulation.reference.states"):
        return copy.deepcopy(TWO)
    if path.startswith("sensors") or path.startswith("attack"):
        return copy.deepcopy(GENERAL)
    if path.startswith("simulation.attack_schedule"):
        return {"name": "x", "simulation": {"attack_schedule": [{"from": 0.0, "alpha": 0.1}]}}
    if path.startswith(("simulation.spoof", "simulation.detector")):
        return _integrity_base()
    return {"name": "x"}


def _integrity_base() -> dict:
    return {"name": "x", "simulation": {"spoof": {"sensor": "gps", "kind": "flip"},
                                        "detector": {}}}


@pytest.mark.parametrize("path,key", LEAVES, ids=[p for p, _ in LEAVES])
def test_every_key_of_the_table_is_checked_by_the_parser(path, key):
    """A key in the table the parser did not read would be accepted with any value."""
    data = _base_for(path)
    dotted = path.replace("[0]", ".0")
    data = with_(data, dotted, {"zz": [1]})
    with pytest.raises(UserError) as info:
        parse_config(data, source="c.yaml")
    assert str(info.value).startswith(f"c.yaml: {path}"), (path, str(info.value))


def _without(data: dict, dotted: str) -> dict:
    node = data
    parts = [int(x) if x.isdigit() else x for x in dotted.split(".")]
    for part in parts[:-1]:
        if isinstance(part, str) and part not in node:
            return data
        node = node[part]
    if isinstance(node, dict):
        node.pop(parts[-1], None)
    return data


@pytest.mark.parametrize("path,key", [(p, k) for p, k in LEAVES if k.default is not None],
                         ids=[p for p, k in LEAVES if k.default is not None])
def test_table_defaults_are_the_parsers(path, key):
    """Writing a key's documented default is the same as leaving it out."""
    dotted = path.replace("[0]", ".0")
    if path.startswith("plant"):
        data = copy.deepcopy(TWO)
    elif path.startswith("sensors"):
        data = copy.deepcopy(SCALAR)
    elif path.startswith("attack.strategic"):
        data = {"name": "x", "attack": {"strategic": {"budget": 0.5}}}
    elif path.startswith("attack"):
        data = {"name": "x", "attack": {}}
    elif path.startswith(("simulation.spoof", "simulation.detector")):
        data = _integrity_base()
    else:  # the quadrotor's defaults
        data = {"name": "x"}
    data = _without(data, dotted)
    base = parse_config(copy.deepcopy(data), source="c.yaml")
    given = parse_config(with_(data, dotted, copy.deepcopy(key.default)), source="c.yaml")
    assert given == base, path
