"""Provenance: what every result records about how it was made (:class:`ResultFile`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from ..version import __version__


@dataclass(frozen=True)
class ResultFile:
    """The root attributes of a result file and the groups it holds; ``path`` is None for
    a result still in memory. ``names``: the scenario's words
    (:class:`~securetrack_cli.model.naming.Names`) for the file's attributes and
    coordinates, known for a result still in memory (None for one read from a file)."""

    path: Path | None
    version: str
    created: str
    config_yaml: str
    config_sha256: str
    physics_sha256: str
    groups: tuple[str, ...]
    names: object = field(default=None, compare=False, repr=False)


def result_info(scenario, group: str) -> ResultFile:
    """The provenance of a result of ``scenario`` still in memory: this version, the time
    now (ISO 8601, UTC), the full resolved config (YAML) and its hashes."""
    return ResultFile(path=None, version=__version__,
                      created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                      config_yaml=scenario.to_yaml(), config_sha256=scenario.config_sha256(),
                      physics_sha256=scenario.physics_sha256(), groups=(group,),
                      names=scenario.names())
