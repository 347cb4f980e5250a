"""Helpers of the fault-injection suite (tests/faults): the CLI runners of tests/clikit.py
(re-exported here), files damaged at chosen byte offsets, helper processes slowed down and
watched.

Grids are tiny (wait [0], a few alphas, p/q step 0.5) so every sweep takes well under a
second; where a run must be slow enough to be hit mid-way, each slice is slowed down by a
sleep in a wrapper script (``spawn(..., sleep=s)``), as in tests/test_sweep_cli.py.
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py

from clikit import (GRID, SLOW_DRIVER, TINY, assert_one_line_error, clean_j,  # noqa: F401
                    command, default_sigint, entries, env, finish, read_j, run, run_process,
                    same, spawn, temps, wait_for, write)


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


# --------------------------------------------------------------------------- worker faults

#: Imported at start-up by every Python process of a run (parent, loky workers, resource
#: trackers) through PYTHONPATH: with ST_WORKER_SLEEP set, every slice (sweep) and every
#: batch (simulate) first leaves a mark ``<ST_MARK_DIR>/start-<pid>-<n>`` and sleeps, in
#: whichever process computes it, so a test knows a worker is mid-task and which one; a
#: sweep slice at alpha = ST_CRASH_ALPHA then kills its process with SIGSEGV, as a crash in
#: compiled code would.
WORKER_SITE = '''\
import os
if os.environ.get("ST_WORKER_SLEEP"):
    import itertools, signal, time
    import securetrack_cli.simulation.montecarlo as _sim
    import securetrack_cli.workflows.sweep as _sweep
    _count = itertools.count()
    def _mark():
        path = os.path.join(os.environ["ST_MARK_DIR"], f"start-{os.getpid()}-{next(_count)}")
        open(path, "w").close()
        time.sleep(float(os.environ["ST_WORKER_SLEEP"]))
    _slice = _sweep.compute_slice
    def _slow_slice(problem, wait, alpha, *args, **kwargs):
        _mark()
        crash = os.environ.get("ST_CRASH_ALPHA")
        if crash and abs(alpha - float(crash)) < 1e-9:
            os.kill(os.getpid(), signal.SIGSEGV)
        return _slice(problem, wait, alpha, *args, **kwargs)
    _sweep.compute_slice = _slow_slice
    _batch = _sim.simulate_batch
    def _slow_batch(*args, **kwargs):
        _mark()
        return _batch(*args, **kwargs)
    _sim.simulate_batch = _slow_batch
'''


def spawn_slow_workers(*args, sleep: float, crash_alpha: float | None = None,
                       **kw):
    """Start the CLI with every slice / simulate batch slowed by ``sleep`` s in the process
    that computes it (workers included; see WORKER_SITE); marks go to ./marks."""
    site = Path("site").resolve()
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(WORKER_SITE)
    marks = Path("marks").resolve()
    marks.mkdir(exist_ok=True)
    extra = {"PYTHONPATH": str(site) + os.pathsep + env()["PYTHONPATH"],
             "ST_WORKER_SLEEP": str(sleep), "ST_MARK_DIR": str(marks)}
    if crash_alpha is not None:
        extra["ST_CRASH_ALPHA"] = repr(float(crash_alpha))
    return spawn(*args, extra_env=extra, **kw)


def marked_pids() -> list[int]:
    """Pids that started a slowed task (see spawn_slow_workers), oldest mark first."""
    marks = sorted(Path("marks").glob("start-*"), key=lambda m: m.stat().st_mtime_ns)
    return list(dict.fromkeys(int(m.name.split("-")[1]) for m in marks))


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


def alive(pid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"
