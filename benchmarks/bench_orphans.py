"""Measurement: how long the helper processes of a killed run outlive it.

Run:  python benchmarks/bench_orphans.py [--cap SECONDS] [--commands sweep,optimize,simulate]

Each command runs with ``-j 2`` on loky workers (sweep: the default backend; optimize and
simulate: ``--backend loky``) and is killed with SIGKILL

* at start: as soon as its first loky worker appears (the workers exist, none has a task;
  nothing is slowed down: the parent waits for its workers, so the kill always comes first);
* mid-work: as soon as a worker has started a task, every task slowed down (SLEEP) in the
  process computing it (the fault suite's WORKER_SITE), so the other worker may be idle.

It prints, per case, the seconds until no process of the run (found by an environment tag,
workers and resource trackers included) is left, or ``> cap`` if some are still alive at the
cap (they are then killed). The figures are wall times on whatever machine runs this; the
watchdog looks at the parent every ``parallel.WATCHDOG_PERIOD`` s.
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "faults")]

from faultkit import (GRID, TAG_ENV, kill_tagged, loky_workers, marked_pids,  # noqa: E402
                      slow_worker_env, spawn, tagged, write)

CONFIG = ("name: o\nwait: [0]\nalpha: [0.0, 0.5, 1.0]\n" + GRID
          + "simulation: {runs: 250, duration: 1.0}\n")
#: seconds each task sleeps: simulate runs one batch in the parent before it starts workers
SLEEP = {"sweep": 60.0, "optimize": 60.0, "simulate": 5.0}
COMMANDS = {
    "sweep": ["sweep", "o.yaml", "-q", "-j", "2", "-o", "o.h5"],
    "optimize": ["optimize", "o.yaml", "-q", "-j", "2", "--backend", "loky", "-o", "opt.h5"],
    "simulate": ["simulate", "o.yaml", "--alpha", "0.5", "--wait", "0", "--policy", "gps",
                 "-q", "-j", "2", "--backend", "loky", "-o", "sim.h5"],
}


def _until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


def measure(command: str, moment: str, cap: float) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        write("o.yaml", CONFIG)
        tag = uuid.uuid4().hex
        slow = slow_worker_env(SLEEP[command]) if moment == "mid-work" else {}
        proc = spawn(*COMMANDS[command], extra_env={**slow, TAG_ENV: tag})
        try:
            if moment == "at start":
                ready = lambda: bool(loky_workers(proc.pid))  # noqa: E731
            else:
                ready = lambda: any(p != proc.pid for p in marked_pids())  # noqa: E731
            if not _until(lambda: ready() or proc.poll() is not None, 120):
                return "no worker within 120 s"
            if proc.poll() is not None:
                return "run ended before the kill"
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            t0 = time.monotonic()
            gone = _until(lambda: not tagged(tag), cap)
            return f"{time.monotonic() - t0:.1f} s" if gone else f"> {cap:g} s"
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            kill_tagged(tag)
            os.chdir(ROOT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cap", type=float, default=90.0)
    ap.add_argument("--commands", default=",".join(COMMANDS))
    args = ap.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}")
    print("| case | helpers gone after the kill |\n|---|---|")
    for command in args.commands.split(","):
        for moment in ("at start", "mid-work"):
            print(f"| {command}, SIGKILL {moment} | {measure(command, moment, args.cap)} |",
                  flush=True)


if __name__ == "__main__":
    main()
