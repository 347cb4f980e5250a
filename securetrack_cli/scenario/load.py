"""Scenario files: YAML text or plain data -> a validated :class:`~.scenario.Scenario`.

The YAML is read with ``yaml.safe_load`` only (tags that would construct Python objects
are refused, never executed), and a mapping that repeats a key is refused (YAML would
keep the last one silently). Every problem with the input raises
:class:`~securetrack_cli.errors.UserError` with one line naming the file, the key path
and what is wrong, e.g.::

    config.yaml: noise.gps: must be symmetric positive definite (min eigenvalue -0.5)

:func:`load_config` reads a file, :func:`loads_config` YAML text, :func:`parse_config`
plain data (:mod:`sections` validates it); :func:`default_scenario` is the paper's;
:func:`with_options` applies simulate's options to a Scenario; :func:`study_points` builds
the scenarios of a ``study`` section.
The numerical core never imports this package; this package imports the core's model.
"""
from __future__ import annotations

import dataclasses
import os
import re
from functools import lru_cache
from typing import Any

import yaml

from . import integrity, sections
from ..errors import UserError
from .reader import Reader, describe, one_line, short
from .scenario import Scenario

#: Config files larger than this are refused unread.
MAX_FILE_BYTES = 10 * 2**20


def parse_config(data: object, source: str = "<config>") -> Scenario:
    """Validate plain data (as from ``yaml.safe_load``) into a Scenario; raises UserError."""
    source = one_line(str(source))
    try:
        return sections.scenario(Reader(source), data)
    except UserError:
        raise
    except RecursionError:
        raise UserError(f"{source}: the config is nested too deeply") from None
    except Exception as exc:  # noqa: BLE001 - safety net: never a traceback for a config
        raise UserError(f"{source}: internal error while validating the config "
                        f"({type(exc).__name__}: {one_line(str(exc))})") from None


_SAFE_TAG_PREFIX = "tag:yaml.org,2002:"
_TAG_RE = re.compile(r"tag '([^']*)'")


def _yaml_error(source: str, exc: yaml.YAMLError) -> UserError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc)
    if isinstance(exc, yaml.constructor.ConstructorError):
        m = _TAG_RE.search(problem or "")
        if m:
            tag = m.group(1)
            if tag.startswith(_SAFE_TAG_PREFIX):
                tag = "!!" + tag[len(_SAFE_TAG_PREFIX):]
            return UserError(one_line(f"{source}: {where}YAML tag '{tag}' is not allowed "
                                       "(only plain data: mappings, lists, numbers, strings)"))
        return UserError(one_line(f"{source}: {where}invalid YAML value: {problem}"))
    context = getattr(exc, "context", None)
    extra = f" ({context})" if context else ""
    return UserError(one_line(f"{source}: {where}YAML syntax error: {problem}{extra}"))


def _check_duplicate_keys(node: yaml.Node, source: str) -> None:
    """Refuse a mapping that repeats a key (yaml would silently keep the last one)."""
    stack: list[tuple[yaml.Node, str]] = [(node, "")]
    seen_nodes: set[int] = set()
    while stack:
        cur, path = stack.pop()
        if id(cur) in seen_nodes:
            continue
        seen_nodes.add(id(cur))
        if isinstance(cur, yaml.MappingNode):
            keys: set[tuple[str, str]] = set()
            for k, v in cur.value:
                if isinstance(k, yaml.ScalarNode):
                    ident = (k.tag, k.value)
                    if k.tag != _SAFE_TAG_PREFIX + "merge" and ident in keys:
                        where = f"{path}: " if path else ""
                        raise UserError(one_line(
                            f"{source}: {where}line {k.start_mark.line + 1}: duplicate key "
                            f"{short(k.value)}"))
                    keys.add(ident)
                    sub = f"{path}.{k.value}" if path else str(k.value)
                else:
                    sub = path
                stack.append((k, path))
                stack.append((v, sub))
        elif isinstance(cur, yaml.SequenceNode):
            for i, v in enumerate(cur.value):
                stack.append((v, f"{path}[{i}]"))


def loads_config(text: str, source: str = "<string>") -> Scenario:
    """Parse YAML text (safe_load only) and validate it; raises UserError."""
    source = one_line(str(source))
    # This is yaml.safe_load(text) split in its two halves (yaml.load with SafeLoader:
    # get_single_node, then construct_document) so that duplicate keys can be refused on
    # the node tree in between without parsing twice. Only SafeLoader constructors run.
    try:  # the reader checks characters already here (NUL, other control characters)
        loader = yaml.SafeLoader(text)
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from None
    try:
        node = loader.get_single_node()  # nodes only, nothing constructed
        if node is None:
            raise UserError(f"{source}: the file is empty (expected a YAML mapping with at "
                            "least 'name')")
        _check_duplicate_keys(node, source)
        data = loader.construct_document(node)
    except UserError:
        raise
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from None
    except RecursionError:
        raise UserError(f"{source}: the YAML is nested too deeply") from None
    except (ValueError, TypeError, OverflowError, MemoryError) as exc:
        raise UserError(f"{source}: invalid YAML ({one_line(str(exc))})") from None
    finally:
        loader.dispose()
    return parse_config(data, source)


def load_config(path: str | os.PathLike) -> Scenario:
    """Read, parse and validate a YAML scenario file; raises UserError."""
    try:
        fspath = os.fspath(path)
    except TypeError:
        raise UserError(f"{describe(path)}: not a file path") from None
    source = one_line(os.fsdecode(fspath))
    if os.path.isdir(fspath):
        raise UserError(f"{source}: is a directory, not a config file")
    try:
        with open(fspath, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise UserError(f"{source}: no such file") from None
    except PermissionError:
        raise UserError(f"{source}: cannot read the file (permission denied)") from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise UserError(one_line(f"{source}: cannot read the file ({reason})")) from None
    if len(raw) > MAX_FILE_BYTES:
        raise UserError(f"{source}: the file is larger than {MAX_FILE_BYTES // 2**20} MiB; "
                        "not a scenario file?")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise UserError(f"{source}: line {line}: not valid UTF-8 (byte 0x{raw[exc.start]:02x} "
                        f"at offset {exc.start})") from None
    return loads_config(text, source)


@lru_cache(maxsize=1)
def default_scenario() -> Scenario:
    """The paper's Fig. 2 scenario: a config with only ``name``, every other key its
    default."""
    return parse_config({"name": "paper-fig2"}, source="<default>")


def with_options(scenario: Scenario, source: str = "options",
                 names: dict[str, str] | None = None, **options: Any) -> Scenario:
    """The scenario with simulate's options applied to its ``simulation`` keys: alpha,
    wait, runs, seed, plant, controller, estimator (:data:`sections.OPTIONS`; None keeps
    the scenario's value), each checked by the code that checks the file's key
    (:func:`sections.options`), so a bad value is one UserError line naming the key
    (``source``: what the message names, e.g. the file; ``names``: how the caller spells
    each option, e.g. {"alpha": "--alpha"}, named in place of its key). A new frozen
    Scenario; nothing else is parsed again."""
    unknown = sorted(set(options) - set(sections.OPTIONS))
    if unknown:
        raise TypeError(f"with_options: unknown option(s) {', '.join(unknown)}")
    given = {k: v for k, v in options.items() if v is not None}
    if not given:
        return scenario
    sim = scenario.simulation
    renamed = {f"simulation.{k}": v for k, v in (names or {}).items()}
    reader = Reader(one_line(str(source)), renamed)
    fields = sections.options(reader, given, sim, scenario.is_quadrotor, tuple(sim.states))
    new = dataclasses.replace(sim, **fields)
    integrity.check_stealthy(reader, new.spoof, new.detector, scenario.sensor_list(),
                             new.plant, new.estimator)
    return dataclasses.replace(scenario, simulation=new)


def with_updates(scenario: Scenario, **changes) -> Scenario:
    """``dataclasses.replace(scenario, **changes)`` validated again like a file (raises
    UserError on bad values): for changes whose checks reach other keys (the grid, the
    flight's duration, which bounds the attack schedule and the spoof, the plant, whose
    observability the sensors decide)."""
    try:
        data = dataclasses.replace(scenario, **changes).to_dict()
    except (TypeError, ValueError) as exc:
        raise UserError(f"with_updates: {one_line(str(exc))}") from None
    return parse_config(data, source="with_updates")


def study_point(scenario: Scenario, values: tuple[float, ...],
                source: str | None = None) -> Scenario:
    """The scenario at one point of its study (one value per parameter of
    ``scenario.study``, in order): the values applied to its data as written
    (:meth:`Scenario.to_dict`, :func:`.study.apply_value`), without the ``study`` section,
    and checked again like a file; a bad point is one UserError line naming each path and
    value."""
    from copy import deepcopy

    from .study import apply_value

    params = scenario.study
    where = "study point " + ", ".join(f"{p.path} = {fmt_value(v)}"
                                       for p, v in zip(params, values))
    where = f"{one_line(source)}: {where}" if source else where
    data = deepcopy(_plain(scenario))
    for p, v in zip(params, values):
        try:
            apply_value(data, p, v)
        except (KeyError, StopIteration, TypeError):
            raise UserError(f"{where}: the scenario gives no value at {p.path} to "
                            "scale") from None
    return parse_config(data, source=where)


def study_points(scenario: Scenario, paired: bool = False, source: str | None = None
                 ) -> list[tuple[tuple[float, ...], Scenario]]:
    """(values, scenario) of every point of the scenario's study: the product of its
    parameters' values (the last varying fastest), or with ``paired`` the i-th values of
    every parameter together (equal lengths); each value is first checked alone, then every
    point whole (:func:`study_point`), all before any work."""
    import itertools

    params = scenario.study
    if not params:
        raise UserError(f"{one_line(source or 'scenario ' + scenario.name)}: has no study "
                        "section (study: {PATH: VALUES})")
    if paired:
        lengths = {len(p.values) for p in params}
        if len(lengths) != 1:
            raise UserError(f"{one_line(source or 'study')}: --zip pairs lists of equal "
                            "length; the study's have " + ", ".join(
                                f"{p.path}: {len(p.values)}" for p in params))
        combos = list(zip(*(p.values for p in params)))
    else:
        combos = list(itertools.product(*(p.values for p in params)))
    if len(params) > 1:  # a bad value alone names its one path
        for i, p in enumerate(params):
            for v in p.values:
                study_point(_only(scenario, i), (v,), source)
    return [(tuple(c), study_point(scenario, tuple(c), source)) for c in combos]


def _only(scenario: Scenario, index: int) -> Scenario:
    return dataclasses.replace(scenario, study=(scenario.study[index],))


def _plain(scenario: Scenario) -> dict:
    data = scenario.to_dict()
    data.pop("study", None)
    return data


def fmt_value(x: float) -> str:
    """A study value as its messages show it."""
    return f"{x:g}" if float(x) == float(f"{x:g}") else repr(float(x))


def recorded_settle(config_yaml: str) -> float:
    """The start of the steady window [s] (``simulation.settle``) of the config a result
    file records, the default where it has none or cannot be read."""
    from .scenario import SimulationConfig

    try:
        data = yaml.safe_load(config_yaml)
        value = data["simulation"]["settle"]
    except (yaml.YAMLError, TypeError, KeyError):
        return SimulationConfig.settle
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else SimulationConfig.settle
