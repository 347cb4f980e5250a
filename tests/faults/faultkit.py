"""Helpers of the fault-injection suite (tests/faults): run the CLI in-process or as a real
process, damage files at chosen byte offsets, compare results.

Grids are tiny (wait [0], a few alphas, p/q step 0.5) so every sweep takes well under a
second; where a run must be slow enough to be hit mid-way, each slice is slowed down by a
sleep in a wrapper script (``spawn(..., sleep=s)``), as in tests/test_sweep_cli.py.
"""
from __future__ import annotations

from pathlib import Path

import h5py

from clikit import (GRID, SLOW_DRIVER, TINY, assert_one_line_error, clean_j,  # noqa: F401
                    command, entries, env, finish, read_j, run, run_process, same, spawn,
                    temps, wait_for, write)


#: the simulate settings used with TINY-like configs: 2 runs of 1 s
SIM = "simulation: {runs: 2, duration: 1.0}\n"


def data_region(path: Path, dataset: str, chunk: int = 0) -> tuple[int, int]:
    """(byte offset, size) of a dataset's data in the file: the chunk ``chunk`` of a chunked
    dataset (compressed bytes + fletcher32), or the whole contiguous storage."""
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        if ds.chunks:
            info = ds.id.get_chunk_info(chunk)
            offset, size = info.byte_offset, info.size
        else:
            offset, size = ds.id.get_offset(), ds.id.get_storage_size()
    assert offset is not None and size > 0
    return int(offset), int(size)


def flip(path: Path, offset: int, mask: int = 0x40) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        b = fh.read(1)
        fh.seek(offset)
        fh.write(bytes([b[0] ^ mask]))


def zero(path: Path, offset: int, size: int) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(b"\0" * size)


def truncate(path: Path, size: int) -> None:
    with open(path, "r+b") as fh:
        fh.truncate(size)


def files_under(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}
