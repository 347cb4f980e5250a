"""Config fuzzing: any file is a scenario or one error line, never a traceback.

The one property, on each file: ``load_config`` gives a Scenario that round-trips
(``parse_config(s.to_dict()) == s``) or raises ONE UserError line naming the file; a file
that loads then goes through `securetrack validate` (its summary reads the whole system):
exit 0 and its summary, or 2 and one line; never a traceback or "internal error", and a
YAML tag is never executed (marker file absent).

The files come from one generator: one to three edits of a valid config (a paper-style
one with every key, sensors on the quadrotor, a plant of one state, a plant of two; a
value replaced by a random document, a key deleted or added, a number scaled or replaced
by an edge value, a value replaced by a special scalar or an object-building tag as text;
half the examples), random documents (whole, or as one key of a minimal config), text
over YAML's punctuation, and raw bytes (non-UTF-8 included). Every tag at every place,
deep nesting and long strings are examples of their own.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from faultkit import run
from securetrack_cli.errors import UserError
from securetrack_cli.scenario.load import load_config, parse_config

MARKER = "PWNED"
#: a paper-style config with a value at every key
VALID = {"name": "t", "wait": [0], "alpha": [0.0, 0.5],
         "grid": {"p": {"start": 0.0, "stop": 1.0, "step": 0.5}, "q": [0.0, 1.0]},
         "measured": "all",
         "noise": {"process": 1.0, "gps": [1.0] * 12, "camera": 4.0, "initial": 1.0},
         "model": {"mass": 0.468, "gravity": 9.81, "drag": [1.0, 1.0, 1.0],
                   "inertia": [4.85e-3, 4.85e-3, 8.801e-3], "sample_time": 0.1},
         "solver": {"tol": 1.0e-9, "max_iter": 100},
         "simulation": {"runs": 3, "seed": 1, "plant": "linear", "duration": 1.0,
                        "reference": {"center": [0.0, 0.0, 30.0], "radius": 30.0,
                                      "period": 60.0},
                        "weights": {"state": 1.0, "input": [1, 1, 1, 1]}}}
#: scenarios of the general keys: sensors on the quadrotor with a bursty jammer, a plant of
#: one state (`measured: all`, a sensor lost while jammed), a plant of two with the circle
#: on both states
GENERAL = {"name": "general",
           "sensors": [{"name": "gps", "measured": ["x", "y", "z", "vx", "vy", "vz"],
                        "noise": [2.25, 2.25, 4.0, 0.01, 0.01, 0.01], "jam": "noise",
                        "wait": 1},
                       {"name": "camera", "measured": ["x", "y", "z"], "noise": 9.0},
                       {"name": "imu", "measured": ["roll", "pitch", "yaw", "roll_rate",
                                                    "pitch_rate", "yaw_rate"],
                        "noise": 1.0e-3, "always_on": True}],
           "attack": {"model": "bursty", "correlation": 0.8, "inflation": 50.0}}
SCALAR = {"name": "scalar", "plant": {"A": [[1.2]], "B": [[1.0]]},
          "sensors": [{"name": "s1", "measured": "all", "noise": 1.0, "jam": "loss"},
                      {"name": "s2", "measured": ["x1"], "noise": 4.0}]}
TWO = {"name": "two",
       "plant": {"A": [[1.0, 0.1], [0.0, 1.0]], "B": [[0.005], [0.1]], "states": ["p", "v"],
                 "sample_time": 0.1},
       "sensors": [{"name": "a", "measured": ["p"], "noise": 1.0, "jam": "loss"},
                   {"name": "b", "measured": ["p", "v"], "noise": [4.0, 1.0]}],
       "simulation": {"reference": {"states": ["p", "v"]}}}
BASES = {"valid": VALID, "general": GENERAL, "scalar": SCALAR, "two": TWO}

SPECIAL_SCALARS = [".nan", ".inf", "-.inf", ".NaN", "1e400", "1.0e+400", "-1.0e+400",
                   "9" * 400, "-" + "9" * 30, "0x7fffffffffffffff", "0b1", "1_000", "0o17",
                   "~", "null", "yes", "no", "on", "''", "\"\\u0000\"", "2001-12-14",
                   "'" + "x" * 100_000 + "'", "[]", "{}", "!!binary aGVsbG8=",
                   "!!set {a, b}", "!!omap [a: 1]", "!!timestamp 2001-12-14", "*undefined",
                   "&a [*a]", "!custom 1"]
TAGS = [f"!!python/object/apply:os.system ['touch {MARKER}']",
        f"!!python/object/apply:subprocess.call [['touch', '{MARKER}']]",
        f"!!python/object/new:os.system ['touch {MARKER}']",
        "!!python/name:os.system", "!!python/module:os",
        f"!!python/object:builtins.open {{file: {MARKER}}}",
        "!!python/tuple [1, 2]"]
#: words and numbers the parser gives a meaning to, and names of keys
WORDS = ["all", "linear", "nonlinear", "x", "yaw", "p", "gps", "start", "stop", "step",
         "loss", "noise", "bursty", "continuous", ""]
NUMBERS = [0, 1, 2, 0.0, 0.5, 1.0, -1, 1e-12, 1e-300, 1e300, 12]
KEYS = ["name", "model", "noise", "gps", "start", "stop", "step", "mass", "measured", "jam",
        "A", "B", "states", "zz"]
SCALE = [-1.0, 0.0, 1e-12, 0.5, 3.0, 1e200, math.nan]
#: numbers at the edges: of a probability, an integer, a float, a count
EDGES = [0, -1, 1, 2, 0.5, 1.5, -0.0, 1e-300, 1e300, 2**63, -2**63, 10**400, math.inf,
         -math.inf, math.nan, True]

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-10, 10),
                    st.integers(-10**30, 10**30), st.integers(min_value=2**62, max_value=2**80),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=30),
                    st.sampled_from(WORDS), st.sampled_from(NUMBERS))
#: large documents, and small ones of the parser's own words, keys and numbers
values = st.one_of(
    st.recursive(scalars, lambda kids: st.one_of(
        st.lists(kids, max_size=13),
        st.dictionaries(st.text(max_size=12) | st.sampled_from(KEYS), kids, max_size=5)),
        max_leaves=25),
    st.recursive(st.sampled_from(WORDS + NUMBERS) | st.integers(-10, 10), lambda kids:
                 st.lists(kids, max_size=4) | st.dictionaries(st.sampled_from(KEYS), kids,
                                                              max_size=3),
                 max_leaves=8))


def _dump(data) -> str:
    return yaml.safe_dump(data, allow_unicode=True, sort_keys=False)


def _paths(node, prefix=()):
    """Every path of keys and indices in a document, the empty one first."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def documents(draw) -> str:
    """A random document, whole or as one key of a minimal config."""
    value = draw(values)
    if draw(st.booleans()):
        value = {"name": "x", draw(st.sampled_from(KEYS[1:])): value}
    return _dump(value)


def _draw_path(draw, data, numbers: bool = False) -> tuple:
    """A path to a value of ``data`` (with ``numbers``, to a number)."""
    paths = [p for p in _paths(data) if p and (not numbers or _is_number(_at(data, p)))]
    return draw(st.sampled_from(paths)) if paths else ()


def _at(data, path: tuple):
    for key in path:
        data = data[key]
    return data


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@st.composite
def edited_configs(draw) -> str:
    """One to three edits of a valid config: a value replaced by a random document, a key
    deleted or added; a number scaled or replaced by an edge value; a value replaced by
    a special scalar or a tag (as text)."""
    data = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    special = None
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["replace", "delete", "add", "scale", "edge",
                                       "special"]))
        path = _draw_path(draw, data, numbers=action in ("scale", "edge"))
        if not path:
            continue
        parent, last = _at(data, path[:-1]), path[-1]
        if action == "replace":
            parent[last] = draw(values)
        elif action == "delete":
            del parent[last]
        elif action == "add":
            node = parent[last] if isinstance(parent[last], dict) else parent
            if isinstance(node, dict):
                node[draw(st.text(max_size=10) | st.sampled_from(KEYS))] = draw(values)
        elif action == "scale":
            factor = draw(st.sampled_from(SCALE))
            try:
                parent[last] = parent[last] * factor
            except OverflowError:  # an int past float's range (an earlier edit's 10**400)
                parent[last] = -parent[last]
        elif action == "edge":
            parent[last] = draw(st.sampled_from(EDGES))
        elif special is None:
            parent[last] = "@@SPECIAL@@"
            special = draw(st.sampled_from(SPECIAL_SCALARS + TAGS))
    text = _dump(data)
    if special is not None:
        text = text.replace("'@@SPECIAL@@'", special).replace("@@SPECIAL@@", special)
    return text


yaml_text = st.text(alphabet=st.sampled_from(list("name: x\n-[]{},&*!|>'\"#%@`?0123456789.e+"
                                                  "alpha gps yaw")), max_size=80)
raw_bytes = st.binary(max_size=200).map(lambda blob: b"name: t\n" + blob)


def _check(capsys, text: str | bytes, cli: bool = False) -> None:
    """The property on one file: load_config gives a Scenario that round-trips or raises
    ONE UserError line naming the file; what loads (and, with ``cli``, anything) then
    goes through `securetrack validate`: exit 0 with its summary, or 2 and one line."""
    path = Path("fuzz.yaml")
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8",
                                                                      "surrogatepass"))
    subjects = ("error: fuzz.yaml",)
    try:
        scenario = load_config(path)
    except UserError as exc:
        message = str(exc)
        assert "\n" not in message and "internal error" not in message, message
        assert message.startswith("fuzz.yaml"), message
    else:
        assert parse_config(scenario.to_dict()) == scenario
        # validate's own checks of a loaded scenario speak of it by its name
        subjects += (f"error: {scenario.name}: ",)
        cli = True
    if cli:  # validate checks more than loading: its summary reads the whole system
        rc, out, err = run(capsys, "validate", path)
        assert rc in (0, 2), (rc, err)
        assert "Traceback" not in err and "internal error" not in err, err
        if rc == 2:
            assert len(err.strip().splitlines()) == 1, err
            assert err.startswith(subjects), err
        else:
            assert out.rstrip().splitlines()[-1].startswith("fuzz.yaml: ok ("), out[-300:]
    assert not Path(MARKER).exists()


def test_every_base_is_a_valid_config():
    """The edits start from valid configs (else they would test nothing but refusals)."""
    for name, data in BASES.items():
        scenario = parse_config(copy.deepcopy(data), source=name)
        assert parse_config(scenario.to_dict()) == scenario, name


@settings(max_examples=1000, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.one_of(edited_configs(), edited_configs(), documents(), yaml_text, raw_bytes))
def test_any_file_is_a_scenario_or_one_error_line(capsys, text):
    _check(capsys, text)


def test_object_tags_are_refused_never_run(capsys):
    for tag in TAGS:
        for text in [tag + "\n", f"name: {tag}\n", f"name: t\n? {tag}\n: 1\n",
                     f"name: t\nmodel:\n  mass: {tag}\n", f"name: t\nalpha: {tag}\n",
                     f"name: t\nnoise: {tag}\n"]:
            _check(capsys, text, cli=True)


def test_deep_nesting_long_strings_and_non_utf8(capsys):
    for text in ["name: t\nalpha: " + "[" * 50_000 + "]" * 50_000 + "\n",
                 "name: t\nmodel: " + "{a: " * 5_000 + "1" + "}" * 5_000 + "\n",
                 "name: t\nalpha: " + "- " * 3_000 + "1\n",
                 "name: '" + "x" * 1_000_000 + "'\n",
                 "name: t\n" + "#" * 2_000_000 + "\n",
                 "name: t\nalpha: &a [*a]\n",
                 "name: t\nx: &a [*a, *a]\ny: &b [*a, *a, *a]\nz: [*b, *b, *b, *b]\n",
                 "name: t\nsolver: {max_iter: " + "9" * 5000 + "}\n"]:
        _check(capsys, text, cli=True)
    for blob in [b"name: \xff\xfe\n", b"\xef\xbb\xbfname: t\n", b"name: t\x00\n",
                 b"name: '\xc3\x28'\n", "name: t\n".encode("utf-16"), b"\x89HDF\r\n\x1a\n"]:
        _check(capsys, blob, cli=True)
