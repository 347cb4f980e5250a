"""Resource limits on input: a sweep of more than 1e8 points (or an hour of work at the
measured speed) says how long it would take and, without --yes, stops (exit 2) when stdin
is not a terminal, asks when it is; a scenario whose points take seconds says so up front.

The real 2e8-point config is refused in seconds (nothing allocated, nothing computed). The
prompt, --yes and the note are exercised on a tiny grid by a driver that lowers the
thresholds (sweep.LARGE_SWEEP_POINTS, SLOW_POINT_SECONDS, SLOW_BLOCK_STATES) before main().
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

from faultkit import (GRID, assert_one_line_error, entries, finish, run_process, spawn,
                      write)

CACHE = Path("results/.cache")
HUGE = ("name: huge\nwait: [0]\nalpha: [0.0, 0.5]\n"
        "grid:\n  p: {start: 0.0, stop: 1.0, step: 0.0001}\n"
        "  q: {start: 0.0, stop: 1.0, step: 0.0001}\n")
TINY = "name: tiny\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID
THRESHOLDS = """\
import sys
import securetrack_cli.workflows.sweep as sweep
sweep.LARGE_SWEEP_POINTS = {large}
sweep.SLOW_POINT_SECONDS = {slow}
sweep.SLOW_BLOCK_STATES = {block}
from securetrack_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _driver(large=10, slow=1e9, block=10**6) -> str:
    return THRESHOLDS.format(large=large, slow=slow, block=block)


def test_a_2e8_point_sweep_is_not_started_without_yes():
    cfg = write("huge.yaml", HUGE)
    rc, out, err = run_process("sweep", cfg, "-j", "2", stdin=subprocess.DEVNULL)
    line = assert_one_line_error(rc, out, err, "2e+08 points to compute", "per point",
                                 "on 2 workers", "not started: pass --yes")
    # a long job said in minutes or hours (the measured speed depends on machine and load)
    assert " min " in line or " h " in line or "days" in line, line
    assert not Path("results/huge.h5").exists() and entries(CACHE) == []


def test_yes_starts_it_and_a_cached_rerun_does_not_ask():
    cfg = write("tiny.yaml", TINY)
    rc, out, err = run_process("sweep", cfg, "-j", "1", stdin=subprocess.DEVNULL,
                               driver=_driver())
    assert_one_line_error(rc, out, err, "18 points to compute", "pass --yes")
    rc, out, err = run_process("sweep", cfg, "-j", "1", "-q", "--yes",
                               stdin=subprocess.DEVNULL, driver=_driver())
    assert rc == 0 and "2 computed" in out, err
    rc, out, err = run_process("sweep", cfg, "-j", "1", "-q", stdin=subprocess.DEVNULL,
                               driver=_driver())
    # nothing asked, nothing computed; the file written again is said
    assert rc == 0 and "all from cache" in out, (out, err)
    assert err.strip() == "results/tiny.h5: replaced the file that was there", err


def _at_terminal(answer: str) -> tuple[int, str, str]:
    """Run the sweep with stdin on a pseudo-terminal, answering ``answer``."""
    master, slave = os.openpty()
    try:
        proc = spawn("sweep", "tiny.yaml", "-j", "1", "-q", driver=_driver(), stdin=slave)
        os.write(master, answer.encode() + b"\n")
        return finish(proc)
    finally:
        os.close(slave)
        os.close(master)


def test_at_a_terminal_it_asks():
    write("tiny.yaml", TINY)
    rc, out, err = _at_terminal("n")
    assert rc == 2 and "Start it? [y/N]" in err and "not started" in err, (out, err)
    assert entries(CACHE) == []
    rc, out, err = _at_terminal("y")
    assert rc == 0 and "2 computed" in out, (out, err)


def test_slow_points_are_said_up_front():
    cfg = write("tiny.yaml", TINY)
    rc, out, err = run_process("sweep", cfg, "-j", "1", "-q", stdin=subprocess.DEVNULL,
                               driver=_driver(large=10**12, slow=0.0, block=1))
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("note: one point of this scenario takes"), err


def test_points_to_compute_counts_only_slices_missing_from_the_cache(capsys):
    from faultkit import run
    from securetrack_cli.scenario.load import load_config
    from securetrack_cli.store.cache import SliceCache
    from securetrack_cli.workflows.sweep import SweepEstimate, duration, points_to_compute

    cfg = write("tiny.yaml", TINY)
    scenario = load_config(cfg)
    cache = SliceCache(CACHE)
    assert points_to_compute(scenario, cache, force=False) == 18
    rc, _, err = run(capsys, "sweep", write("half.yaml", TINY.replace("[0.0, 0.5]", "[0.5]")),
                     "-q", "-j", "1")
    assert rc == 0, err
    assert points_to_compute(scenario, cache, force=False) == 9
    assert points_to_compute(scenario, cache, force=True) == 18
    assert points_to_compute(scenario, None, force=False) == 18
    est = SweepEstimate(points=2 * 10**8, seconds_per_point=90e-6, workers=2)
    assert est.seconds == 9000.0 and est.large and not est.slow_points
    assert "2e+08 points to compute: about 2.5 h at the measured 90 us per point" \
        in est.describe()
    assert [duration(s) for s in (42, 600, 9000, 3 * 86400)] == \
        ["42 s", "10 min", "2.5 h", "3.0 days"]
