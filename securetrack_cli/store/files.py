"""Result files as wholes: :func:`save` writes any result object, :func:`read_file` reads
everything a file holds in one open, ``read_sweep`` and the others one group.

Every kind of result has one layout module (:mod:`.sweep`, :mod:`.optimize`,
:mod:`.simulate`, :mod:`.detect`, :mod:`.study`): its group name, its data class, ``write(f, data)`` and
``read(f, info)``, side by side, so what is read back is what was written, field by field.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..data.detect import DetectData
from ..data.game import GameData
from ..data.optimize import OptimizeData
from ..data.provenance import ResultFile
from ..data.simulate import SimulateData
from ..data.stealth import StealthData
from ..data.study import StudyData
from ..data.sweep import SweepData
from . import detect, game, optimize, simulate, stealth, study, sweep
from .common import atomic_h5, open_result, verify_datasets

#: The layout of each group, in the order a file lists them.
LAYOUTS = (sweep, optimize, simulate, detect, study, game, stealth)
_BY_DATA = {layout.DATA: layout for layout in LAYOUTS}


def save(data, path: str | os.PathLike) -> Path:
    """Write a result object (SweepData, OptimizeData, SimulateData, DetectData, StudyData,
    GameData or StealthData) to ``path`` atomically (a good file at ``path`` is never
    replaced by a half-written one),
    with the provenance of ``data.info``. Returns the path."""
    layout = _BY_DATA.get(type(data))
    if layout is None:
        kinds = ", ".join(cls.__name__ for cls in _BY_DATA)
        raise TypeError(f"save: expected one of {kinds}, got {type(data).__name__}")
    path = Path(path)
    with atomic_h5(path, data.info) as f:
        layout.write(f, data)
    return path


@dataclass(frozen=True, eq=False)
class ResultSet:
    """Everything a result file holds: its provenance and each group's data (None where
    the file has no such group)."""

    info: ResultFile
    sweep: SweepData | None = None
    optimize: OptimizeData | None = None
    simulate: SimulateData | None = None
    detect: DetectData | None = None
    study: StudyData | None = None
    game: GameData | None = None
    stealth: StealthData | None = None
    #: with ``read_file(check=True)``: every dataset of the file, its checksum verified
    checked: tuple[str, ...] | None = None


def read_file(path: str | os.PathLike, check: bool = False) -> ResultSet:
    """Every group of a securetrack file, read and verified in one open (UserError for a
    file that is missing, not HDF5, not securetrack's, or damaged); with ``check``, every
    dataset of the file too (:func:`~.common.verify_file`)."""
    with open_result(Path(path)) as (f, info):
        groups = {layout.GROUP: layout.read(f, info) for layout in LAYOUTS
                  if layout.GROUP in info.groups}
        checked = tuple(verify_datasets(f, Path(path))) if check else None
        return ResultSet(info, checked=checked, **groups)


def _read_group(path: str | os.PathLike, layout):
    with open_result(Path(path)) as (f, info):
        return layout.read(f, info)


def read_sweep(path: str | os.PathLike) -> SweepData:
    """``/sweep`` of a securetrack file, verified."""
    return _read_group(path, sweep)


def read_optimize(path: str | os.PathLike) -> OptimizeData:
    """``/optimize`` (with its robust policies, if any) of a securetrack file, verified."""
    return _read_group(path, optimize)


def read_simulate(path: str | os.PathLike) -> SimulateData:
    """``/simulate`` of a securetrack file (every policy with its adaptive and detection
    records, the true attack rate, the spoof's offset), verified."""
    return _read_group(path, simulate)


def read_detect(path: str | os.PathLike) -> DetectData:
    """``/detect`` of a securetrack file, verified."""
    return _read_group(path, detect)


def read_study(path: str | os.PathLike) -> StudyData:
    """``/study`` of a securetrack file, verified."""
    return _read_group(path, study)


def read_game(path: str | os.PathLike) -> GameData:
    """``/game`` of a securetrack file, verified."""
    return _read_group(path, game)


def read_stealth(path: str | os.PathLike) -> StealthData:
    """``/stealth`` (with its frontier, if any) of a securetrack file, verified."""
    return _read_group(path, stealth)
