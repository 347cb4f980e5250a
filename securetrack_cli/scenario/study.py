"""The ``study:`` section: parameters of the scenario to vary, each over its values.

A parameter is a dotted key path into the scenario as written (``noise.gps``,
``model.sample_time``, ``attack.correlation``, ``simulation.runs``), a sensor of the
``sensors`` list named by its ``name`` (``sensors.gnss.noise``, ``sensors.gnss.wait``); its
values a list, ``{start, stop, step}`` (stop inclusive) or ``{start, stop, num}`` with
``scale: log`` for geometric spacing (``linear`` the default); ``{scale: VALUES}`` makes
the values factors of what the scenario gives at the path (a noise matrix, a vector, a
number). :func:`study_section` checks the section; the study points themselves (each a
whole scenario, checked like a file) are built by :func:`.load.study_points`.
"""
from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from typing import Any

from . import keys as _keys
from .reader import Reader, describe, fmt

#: Most points a study may have (the product of its parameters' values).
MAX_STUDY_POINTS = 10_000
#: Keys a study cannot vary: the axes every point is solved over, and what is no physics.
FIXED_KEYS = ("name", "study", "wait", "alpha", "grid")
#: Key kinds a study varies by value, and by a ``scale`` factor.
VALUE_KINDS = ("number", "integer", "matrix")
SCALE_KINDS = ("number", "matrix", "vector")
_PART = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class StudyParameter:
    """One parameter of a study: its dotted ``path`` as written, its ``values`` (strictly
    increasing) and whether they are ``scale`` factors of the scenario's own value."""

    path: str
    values: tuple[float, ...]
    scale: bool = False
    integer: bool = False

    def to_dict(self) -> Any:
        values = [int(v) if self.integer else float(v) for v in self.values]
        return {"scale": values} if self.scale else values


def spec_path(path: str) -> str:
    """The path of :data:`keys.SPEC` a study path names (a sensor's name dropped)."""
    parts = path.split(".")
    if parts[0] == "sensors" and len(parts) >= 3:
        parts = ["sensors"] + parts[2:]
    return ".".join(parts)


def study_section(r: Reader, value: Any, sensor_names: tuple[str, ...] | None
                  ) -> tuple[StudyParameter, ...]:
    """The ``study`` mapping -> its parameters, in the section's order; ``sensor_names``:
    the names of the ``sensors`` list (None: the file uses the paper's keys)."""
    if value is None:
        return ()
    if not isinstance(value, dict) or not value:
        r.fail("study", "must be a non-empty mapping of parameter paths to their values, "
                        f"got {describe(value)}")
    out = []
    for path, values in value.items():
        where = f"study.{path}"
        kind = _check_path(r, path, where, sensor_names)
        scale = isinstance(values, dict) and set(values) == {"scale"} \
            and not isinstance(values["scale"], str)
        if scale:
            if kind not in SCALE_KINDS:
                r.fail(where, f"scale: applies to a number, a vector or a matrix, not to "
                              f"this {kind} key")
            numbers_ = _values(r, values["scale"], f"{where}.scale")
            if min(numbers_) <= 0:
                r.fail(f"{where}.scale", f"factors must be > 0, got {fmt(min(numbers_))}")
        else:
            if kind not in VALUE_KINDS:
                r.fail(where, f"a {kind} key is varied by a scale factor: {{scale: [...]}}")
            numbers_ = _values(r, values, where)
        integer = kind == "integer" and not scale
        if integer:
            for x in numbers_:
                if x != math.floor(x):
                    r.fail(where, f"must be integers, got {fmt(x)}")
        out.append(StudyParameter(str(path), numbers_, scale, integer))
    size = math.prod(len(p.values) for p in out)
    if size > MAX_STUDY_POINTS:
        r.fail("study", f"has {size} points (the product of its parameters' values), more "
                        f"than {MAX_STUDY_POINTS}")
    return tuple(out)


def _check_path(r: Reader, path: Any, where: str, sensor_names) -> str:
    """The kind of the key a study path names; UserError for one that names none."""
    if not isinstance(path, str) or not all(_PART.match(p) for p in path.split(".")):
        r.fail("study", f"{describe(path)} is not a dotted key path (e.g. noise.gps, "
                        "sensors.NAME.noise)")
    parts = path.split(".")
    if parts[0] in FIXED_KEYS:
        r.fail(where, f"'{parts[0]}' is not varied by a study (wait and alpha are the axes "
                      "of every study point)")
    if parts[0] == "sensors":
        if sensor_names is None:
            r.fail(where, "the scenario has no `sensors` list (its sensors are noise.gps "
                          "and noise.camera)")
        if len(parts) < 3 or parts[1] not in sensor_names:
            r.fail(where, f"sensors.NAME.KEY, NAME one of {', '.join(sensor_names)}")
    try:
        key = _keys.lookup(spec_path(path))
    except KeyError:
        key = None
    if key is None or key.kind in ("section", "list"):
        r.fail(where, "names no number, vector or matrix key of the scenario")
    return key.kind


def _values(r: Reader, value: Any, path: str) -> tuple[float, ...]:
    """A list, {start, stop, step} or {start, stop, num[, scale]} -> strictly increasing
    numbers."""
    if isinstance(value, dict):
        if "num" in value:
            r.mapping(value, path, ("start", "stop", "num", "scale"), ("start", "stop", "num"))
            start, stop = r.number(value["start"], f"{path}.start"), \
                r.number(value["stop"], f"{path}.stop")
            num = r.integer(value["num"], f"{path}.num", 1, MAX_STUDY_POINTS)
            spacing = value.get("scale", "linear")
            if spacing not in ("linear", "log"):
                r.fail(f"{path}.scale", f"must be linear or log, got {describe(spacing)}")
            if spacing == "log" and (start <= 0 or stop <= 0):
                r.fail(path, "scale: log needs start > 0 and stop > 0")
            if num == 1:
                out = [start]
            elif spacing == "log":
                a, b = math.log10(start), math.log10(stop)
                out = [10 ** (a + k * (b - a) / (num - 1)) for k in range(num)]
                out[0], out[-1] = start, stop
            else:
                out = [start + k * (stop - start) / (num - 1) for k in range(num)]
                out[-1] = stop
            out = [round(x, 12) if spacing == "linear" else x for x in out]
        else:
            r.mapping(value, path, ("start", "stop", "step"), ("start", "stop", "step"))
            start, stop = r.number(value["start"], f"{path}.start"), \
                r.number(value["stop"], f"{path}.stop")
            step = r.number(value["step"], f"{path}.step")
            if step <= 0:
                r.fail(f"{path}.step", f"must be > 0, got {fmt(step)}")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count < 1:
                r.fail(path, f"the range is empty (stop {fmt(stop)} < start {fmt(start)})")
            if count > MAX_STUDY_POINTS:
                r.fail(path, f"has more than {MAX_STUDY_POINTS} values")
            out = [min(round(start + k * step, 12), stop) for k in range(count)]
    elif isinstance(value, list):
        if not value:
            r.fail(path, "must not be an empty list")
        out = [r.number(v, f"{path}[{i}]") for i, v in enumerate(value)]
    elif isinstance(value, numbers.Real) and not isinstance(value, bool):
        out = [r.number(value, path)]
    else:
        r.fail(path, "must be a list of numbers, {start, stop, step} or {start, stop, num, "
                     f"scale: log}}, got {describe(value)}")
    for k in range(1, len(out)):
        if not out[k] > out[k - 1]:
            r.fail(path, f"values must be strictly increasing ({fmt(out[k])} follows "
                         f"{fmt(out[k - 1])})")
    return tuple(float(x) + 0.0 for x in out)


def apply_value(data: dict, param: StudyParameter, value: float) -> None:
    """Set ``param`` to ``value`` in the plain data of a scenario (as ``Scenario.to_dict``
    writes it), in place; a scale factor multiplies what the data holds there. Raises
    KeyError when the path holds nothing to scale."""
    parts = param.path.split(".")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):  # the sensors list: the item of that name
            node = next(item for item in node if item.get("name") == part)
        else:
            node = node.setdefault(part, {})
            if node is None:
                node = data[parts[i]] = {}
    last = parts[-1]
    if param.scale:
        node[last] = _scaled(node[last], value)
    else:
        node[last] = int(value) if param.integer else float(value)


def _scaled(x: Any, s: float) -> Any:
    if isinstance(x, list):
        return [_scaled(v, s) for v in x]
    return float(x) * s


def parameter_label(path: str, scale: bool = False) -> str:
    """A study parameter as a figure's axis names it: its path and unit (from the key's
    description, e.g. ``model.sample_time [s]``), or ``(factor)`` for a scale factor."""
    if scale:
        return f"{path} (factor)"
    try:
        doc = _keys.lookup(spec_path(path)).doc
    except KeyError:
        return path
    units = re.findall(r"\[([^\]]+)\]", doc)
    return f"{path} [{units[-1]}]" if units else path
