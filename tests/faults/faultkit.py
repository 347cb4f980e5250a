"""Helpers of the fault-injection suite (tests/faults): the CLI runners of tests/clikit.py
(re-exported here), files damaged at chosen byte offsets, helper processes slowed down and
watched.

Grids are tiny (wait [0], a few alphas, p/q step 0.5) so every sweep takes well under a
second; where a run must be slow enough to be hit mid-way, each slice is slowed down by a
sleep in a wrapper script (``spawn(..., sleep=s)``), or in whichever process computes it
(``spawn_slow_workers``), as in tests/test_sweep_cli.py and tests/test_dask.py.
"""
from __future__ import annotations

import re
from pathlib import Path

import h5py

from clikit import (GRID, SLOW_DRIVER, TINY, WORKER_SITE,  # noqa: F401
                    assert_one_line_error, assert_overlapped, clean_j, command, computed,
                    default_sigint, entries, env, events, finish, marked_pids, read_j, run,
                    run_gated_sweeps,
                    run_process, same, slices_started, slow_worker_env, span, spawn,
                    spawn_slow_workers, temps, wait_for, write)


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


# --------------------------------------------------------------------------- helper processes

def children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live child processes of ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) != pid or fields[0] == "Z":
                continue
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
        found.append((int(stat.parent.name), cmdline))
    return found


def blocked_on_flock(pid: int) -> bool:
    """Whether ``pid`` waits for an flock (a '->' line of /proc/locks)."""
    return any(re.search(rf"->\s+FLOCK\s+\S+\s+\S+\s+{pid}\s", line)
               for line in Path("/proc/locks").read_text().splitlines())


def alive(pid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


#: The variable that tags every process of one run started by :func:`spawn_tagged` (its
#: workers and helpers inherit it), so a test finds them all, even one its parent had not
#: finished starting when it was killed.
TAG_ENV = "ST_FAULT_TAG"


def tagged(tag: str) -> list[int]:
    """Pids of the live processes whose environment holds ``ST_FAULT_TAG=tag``."""
    needle = f"{TAG_ENV}={tag}".encode()
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if needle in environ.read_bytes().split(b"\0"):
                pid = int(environ.parent.name)
                if alive(pid):
                    found.append(pid)
        except (OSError, ValueError):
            continue
    return found


def loky_workers(pid: int) -> list[int]:
    """The loky worker processes among the children of ``pid`` (not its resource tracker)."""
    return [p for p, cmd in children(pid) if "loky" in cmd and "resource_tracker" not in cmd]


def kill_tagged(tag: str) -> None:
    """SIGKILL every live process tagged ``tag`` (the clean-up of a test that failed)."""
    import os
    import signal

    for pid in tagged(tag):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
