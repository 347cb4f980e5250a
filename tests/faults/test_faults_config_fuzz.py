"""Config fuzzing at the CLI edge: `securetrack validate` on random YAML documents, random
perturbations of a valid config, raw bytes (non-UTF-8 included), special numbers, deep
nesting, long strings and object-building YAML tags. Always exit 0 or 2, one line on error,
never a traceback or "internal error", and a tag is never executed (marker file absent).
"""
from __future__ import annotations

import copy
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from faultkit import run

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
MARKER = "PWNED"
VALID = {"name": "t", "wait": [0], "alpha": [0.0, 0.5],
         "grid": {"p": {"start": 0.0, "stop": 1.0, "step": 0.5}, "q": [0.0, 1.0]},
         "noise": {"process": 1.0, "gps": [1.0] * 12, "camera": 4.0},
         "model": {"mass": 0.468, "drag": [1.0, 1.0, 1.0]}, "solver": {"tol": 1.0e-9},
         "simulation": {"runs": 3, "seed": 1, "plant": "linear", "duration": 1.0}}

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

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True),
                    st.text(max_size=30), st.integers(min_value=2**62, max_value=2**80))
plain_data = st.recursive(scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=5), st.dictionaries(st.text(max_size=12), kids, max_size=5)),
    max_leaves=25)


def _validate(capsys, text: str | bytes) -> None:
    path = Path("fuzz.yaml")
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8",
                                                                      "surrogatepass"))
    rc, out, err = run(capsys, "validate", path)
    assert rc in (0, 2), (rc, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith("error: fuzz.yaml"), err
    else:
        assert out.rstrip().splitlines()[-1].startswith("fuzz.yaml: ok ("), out[-300:]
    assert not Path(MARKER).exists()


@SETTINGS
@given(plain_data)
def test_random_yaml_documents(capsys, data):
    _validate(capsys, yaml.safe_dump(data, allow_unicode=True))


@SETTINGS
@given(st.data())
def test_random_perturbations_of_a_valid_config(capsys, data):
    cfg = copy.deepcopy(VALID)
    for _ in range(data.draw(st.integers(1, 3))):
        node, key = cfg, None
        path = []
        while True:  # walk down to a random key
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            if not keys:
                key = None
                break
            key = data.draw(st.sampled_from(keys))
            path.append(key)
            if isinstance(node[key], (dict, list)) and data.draw(st.booleans()):
                node = node[key]
            else:
                break
        if key is None:
            continue
        action = data.draw(st.sampled_from(["replace", "delete", "special"]))
        if action == "delete" and isinstance(node, dict):
            del node[key]
        elif action == "special":
            node[key] = "@@SPECIAL@@"
        else:
            node[key] = data.draw(plain_data)
    text = yaml.safe_dump(cfg, allow_unicode=True)
    if "@@SPECIAL@@" in text:
        special = data.draw(st.sampled_from(SPECIAL_SCALARS + TAGS))
        text = text.replace("'@@SPECIAL@@'", special).replace("@@SPECIAL@@", special)
    _validate(capsys, text)


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes(capsys, blob):
    _validate(capsys, b"name: t\n" + blob)


@SETTINGS
@given(st.sampled_from(TAGS), st.sampled_from(["name", "alpha", "noise", "model.mass",
                                               "top", "key"]))
def test_object_tags_are_refused_never_run(capsys, tag, where):
    if where == "top":
        text = tag + "\n"
    elif where == "key":
        text = f"name: t\n? {tag}\n: 1\n"
    elif "." in where:
        a, b = where.split(".")
        text = f"name: t\n{a}:\n  {b}: {tag}\n"
    else:
        text = ("name: t\n" if where != "name" else "") + f"{where}: {tag}\n"
    _validate(capsys, text)


def test_deep_nesting_long_strings_and_non_utf8(capsys):
    for text in ["name: t\nalpha: " + "[" * 50_000 + "]" * 50_000 + "\n",
                 "name: t\nmodel: " + "{a: " * 5_000 + "1" + "}" * 5_000 + "\n",
                 "name: t\nalpha: " + "- " * 3_000 + "1\n",
                 "name: '" + "x" * 1_000_000 + "'\n",
                 "name: t\n" + "#" * 2_000_000 + "\n",
                 "name: t\nalpha: &a [*a]\n",
                 "name: t\nx: &a [*a, *a]\ny: &b [*a, *a, *a]\nz: [*b, *b, *b, *b]\n",
                 "name: t\nsolver: {max_iter: " + "9" * 5000 + "}\n"]:
        _validate(capsys, text)
    for blob in [b"name: \xff\xfe\n", b"\xef\xbb\xbfname: t\n", b"name: t\x00\n",
                 b"name: '\xc3\x28'\n", "name: t\n".encode("utf-16"), b"\x89HDF\r\n\x1a\n"]:
        _validate(capsys, blob)
