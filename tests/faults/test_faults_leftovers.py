"""Leftovers: a hidden ``.<name>.h5.<random>.tmp`` left by a kill during the final write is
removed by the next run writing that path: only temporary files of this tool's own naming
for that path, older than the run, and not locked by a live writer."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from faultkit import (GRID, finish, run, spawn, temps, wait_for, write)

CFG = "name: x\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID
#: the /sweep writer done, then a 30 s pause: the kill lands while the temporary file exists
SLOW_WRITE = """\
import sys, time
import securetrack_cli.store.sweep as sweep_store
_write = sweep_store.write
def _slow(*a, **k):
    _write(*a, **k)
    open("writing", "w").close()
    time.sleep(30)
sweep_store.write = _slow
from securetrack_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_kill_during_the_final_write_leaves_a_temp_file_the_next_run_removes(capsys):
    cfg = write("x.yaml", CFG)
    proc = spawn("sweep", cfg, "-q", "-j", "1", driver=SLOW_WRITE)
    try:
        wait_for(lambda: Path("writing").exists() or proc.poll() is not None, 60,
                 "the final write")
        assert proc.poll() is None, finish(proc)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    left = temps(Path("results"))
    assert [t.name.startswith(".x.h5.") for t in left] == [True], left
    time.sleep(0.05)  # the leftover is older than the next run (mtime resolution)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "all from cache" in out, (out, err)
    assert temps(Path("results")) == []
    assert Path("results/x.h5").exists()


def test_only_our_own_old_unlocked_temp_files_are_removed(capsys, tmp_path):
    cfg = write("x.yaml", CFG)
    results = Path("results")
    results.mkdir()
    hour_ago = time.time() - 3600
    names = {
        ".x.h5.ab12cd_9.tmp": True,     # ours, old: removed
        ".x.h5.zz99yy88.tmp": False,    # ours, but newer than the run (a concurrent run's)
        ".x.h5.locked01.tmp": False,    # ours, old, locked by a live writer
        ".y.h5.ab12cd_9.tmp": False,    # another output's
        ".x.h5.short.tmp": False,       # not mkstemp's naming
        "x.h5.ab12cd_9.tmp": False,     # not hidden
        ".x.h5.ab12cd_9.tmp.keep": False,
    }
    for name in names:
        (results / name).write_bytes(b"partial")
        os.utime(results / name, (hour_ago, hour_ago))
    future = time.time() + 3600
    os.utime(results / ".x.h5.zz99yy88.tmp", (future, future))
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time\n"
        "f = open(sys.argv[1], 'rb')\n"
        "fcntl.flock(f, fcntl.LOCK_EX)\n"
        "print('locked', flush=True)\n"
        "time.sleep(120)\n"), str(results / ".x.h5.locked01.tmp")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
        assert rc == 0, err
    finally:
        holder.kill()
        holder.wait()
    for name, removed in names.items():
        assert (results / name).exists() != removed, name
    # a killed writer's lock is gone with it: the next run removes that file too
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert not (results / ".x.h5.locked01.tmp").exists()
