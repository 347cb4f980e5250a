"""The one way the tests run the CLI, and helpers around it.

* ``run(capsys, *args)``: the CLI in this process; (exit code, stdout, stderr);
  ``isolate(monkeypatch, directory)``: in a fresh directory, none of our variables set.
* ``spawn(*args)`` / ``run_process(*args)``: the CLI as a real process (``python -m
  securetrack_cli``, or the console script with ``console=True``); with ``sleep=s`` each
  sweep slice is slowed down by a wrapper script (SLOW_DRIVER), which can also record when
  the run and each slice started and ended (``events=``) and hold slices back until the
  test opens a gate (``gate=``): how the concurrency tests know two runs overlapped.
* ``spawn_slow_workers(*args, sleep=s)``: every task slowed down in whichever process
  computes it, workers included (WORKER_SITE), each leaving a mark first, so a test knows
  which worker is mid-task, and held at a gate with ``gate=``; ``slow_worker_env`` gives
  the variables for processes started otherwise (a Dask cluster's workers).
* waiting for conditions, comparing sweep results, one-line errors.

Subprocesses import the same copy of the package as the test process (installed or the
source tree), so they share its compiled-kernel cache (see tests/conftest.py).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import securetrack_cli
from securetrack_cli import cli
from securetrack_cli.store.cache import CACHE_ENV

GRID = """\
grid:
  p: {start: 0.0, stop: 1.0, step: 0.5}
  q: {start: 0.0, stop: 1.0, step: 0.5}
"""
TINY = "name: tiny\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID

#: The CLI with every sweep slice computed in this process slowed down by $ST_SLICE_SLEEP
#: seconds (``-j 1``: loky workers import the module unpatched). With $ST_EVENTS, one line
#: "<event> <time.monotonic()>" per event is appended to that file: "start" and "end" of the
#: run, "slice-start" and "slice-end" of each slice. With $ST_GATE, every slice after the
#: first $ST_GATE_FREE waits (its lock held) until the file $ST_GATE exists.
SLOW_DRIVER = """\
import itertools, os, sys, time
import securetrack_cli.workflows.sweep as sweep
_compute = sweep.compute_slice
_count = itertools.count()
def _event(what):
    if os.environ.get("ST_EVENTS"):
        with open(os.environ["ST_EVENTS"], "a") as fh:
            fh.write(f"{what} {time.monotonic()!r}\\n")
def _slow(*args, **kwargs):
    _event("slice-start")
    gate = os.environ.get("ST_GATE")
    if gate and next(_count) >= int(os.environ.get("ST_GATE_FREE", "0")):
        end = time.monotonic() + 600
        while not os.path.exists(gate) and time.monotonic() < end:
            time.sleep(0.01)
    time.sleep(float(os.environ["ST_SLICE_SLEEP"]))
    value = _compute(*args, **kwargs)
    _event("slice-end")
    return value
sweep.compute_slice = _slow
from securetrack_cli.cli import main
_event("start")
try:
    rc = main(sys.argv[1:])
finally:
    _event("end")
sys.exit(rc)
"""


def write(name: str | Path, text: str) -> Path:
    path = Path(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def isolate(monkeypatch, directory: Path) -> None:
    """Run in ``directory`` as a user in a fresh directory would: no $SECURETRACK_CACHE_DIR
    (the cache is ./results/.cache unless the caller sets it), no $SECURETRACK_SCHEDULER
    (local workers), and --debug off (a run that passes it does not leave it on for the
    next); undone with ``monkeypatch``."""
    from securetrack_cli.workflows.parallel import SCHEDULER_ENV

    monkeypatch.chdir(directory)
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    monkeypatch.setitem(cli._STATE, "debug", False)


def run(capsys, *args) -> tuple[int, str, str]:
    """Run the CLI in this process; (exit code, stdout, stderr)."""
    capsys.readouterr()
    rc = cli.main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def env() -> dict[str, str]:
    e = dict(os.environ)
    # the same copy of the package as this process (installed or the source tree), so
    # subprocesses share its compiled-kernel cache (see tests/conftest.py)
    pkg_root = Path(securetrack_cli.__file__).resolve().parents[1]
    e["PYTHONPATH"] = str(pkg_root) + os.pathsep + e.get("PYTHONPATH", "")
    e.pop(CACHE_ENV, None)
    e.setdefault("MPLBACKEND", "Agg")
    return e


def console_script() -> list[str]:
    """The console script of this environment (beside this Python), else the module."""
    script = Path(sys.executable).parent / ("securetrack.exe" if os.name == "nt" else "securetrack")
    return [str(script)] if script.exists() else [sys.executable, "-m", "securetrack_cli"]


def command(*args, sleep: float | None = None, driver: str | None = None,
            console: bool = False, events: str | Path | None = None,
            gate: str | Path | None = None, gate_free: int = 0,
            extra_env: dict[str, str] | None = None) -> tuple[list, dict]:
    """(command line, environment) of the CLI with ``args``: ``python -m securetrack_cli``,
    the console script (``console``), or a wrapper script in the current directory
    (``driver``, or SLOW_DRIVER with ``sleep``/``events``/``gate``)."""
    e = env()
    e.update(extra_env or {})
    slow = sleep is not None or events is not None or gate is not None
    if console:
        assert not slow and driver is None, "the console script runs unwrapped"
        return [*console_script(), *map(str, args)], e
    if not slow and driver is None:
        return [sys.executable, "-m", "securetrack_cli", *map(str, args)], e
    script = Path("driver.py")
    # written whole, then renamed over: a process started a moment ago may be reading
    # it (three spawns in a row), and must never read a half-written script
    Path("driver.py.tmp").write_text(driver if driver is not None else SLOW_DRIVER)
    os.replace("driver.py.tmp", script)
    e["ST_SLICE_SLEEP"] = str(sleep or 0.0)
    if events is not None:
        e["ST_EVENTS"] = str(Path(events).resolve())
    if gate is not None:
        e["ST_GATE"] = str(Path(gate).resolve())
        e["ST_GATE_FREE"] = str(gate_free)
    return [sys.executable, str(script), *map(str, args)], e


def default_sigint(then=None):
    """A ``preexec_fn``: SIGINT back to its default in the child (then ``then()``).

    A shell without job control starts background commands with SIGINT ignored, and an
    ignored signal stays ignored across exec: pytest run as ``pytest &`` from a script (or
    a CI runner doing so) would start every CLI process deaf to SIGINT, and the SIGINT
    tests would see the sweep finish (exit 0). Reproduced with
    ``bash -c 'pytest tests/test_sweep_cli.py -k sigint & wait'``."""
    def setup() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if then is not None:
            then()
    return setup


def spawn(*args, sleep: float | None = None, driver: str | None = None,
          console: bool = False, events: str | Path | None = None,
          gate: str | Path | None = None, gate_free: int = 0,
          extra_env: dict[str, str] | None = None, **kw) -> subprocess.Popen:
    """Start the CLI as a real process (see :func:`command`; each slice slowed down by
    ``sleep`` s if given); ``kw`` go to Popen (stdin, cwd)."""
    cmd, e = command(*args, sleep=sleep, driver=driver, console=console, events=events,
                     gate=gate, gate_free=gate_free, extra_env=extra_env)
    kw["preexec_fn"] = default_sigint(kw.get("preexec_fn"))
    return subprocess.Popen(cmd, env=e, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def finish(proc: subprocess.Popen, timeout: float = 90) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err


def run_process(*args, timeout: float = 90, **kw) -> tuple[int, str, str]:
    return finish(spawn(*args, **kw), timeout)


def events(path: str | Path) -> list[tuple[str, float]]:
    """The (event, time) lines a SLOW_DRIVER run wrote with ``events=path``, in order."""
    lines = Path(path).read_text().splitlines() if Path(path).exists() else []
    return [(what, float(t)) for what, t in (line.split() for line in lines)]


def span(path: str | Path) -> tuple[float, float]:
    """(start, end) of a finished SLOW_DRIVER run that recorded its events to ``path``."""
    got = events(path)
    starts = [t for what, t in got if what == "start"]
    ends = [t for what, t in got if what == "end"]
    assert len(starts) == 1 and len(ends) == 1, got
    return starts[0], ends[0]


def slices_started(path: str | Path) -> int:
    return sum(1 for what, _t in events(path) if what == "slice-start")


def assert_overlapped(*paths: str | Path) -> None:
    """The runs that recorded events to ``paths`` were all running at one moment: the
    latest start comes before the earliest end (so they did not run one after another)."""
    spans = [span(p) for p in paths]
    assert max(s for s, _e in spans) < min(e for _s, e in spans), spans


def run_gated_sweeps(cfg: str | Path, runs: dict[str, list]) -> list[tuple[int, str, str]]:
    """One sweep of ``cfg`` per name in ``runs`` (with those extra options), every slice held
    at a gate (its lock taken) that opens once every run is inside a slice; their (exit
    code, stdout, stderr) after checking that they all ran at one moment."""
    procs = [spawn("sweep", cfg, "-q", "-j", "1", "-o", f"{n}.h5", *extra,
                   events=f"{n}.events", gate="go") for n, extra in runs.items()]
    try:
        wait_for(lambda: all(slices_started(f"{n}.events") for n in runs)
                 or any(p.poll() is not None for p in procs), 180, "every sweep in a slice")
        assert all(p.poll() is None for p in procs), [finish(p) for p in procs]
        write("go", "")
        results = [finish(p) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert_overlapped(*(f"{n}.events" for n in runs))
    return results


def computed(out: str) -> int:
    """How many slices a sweep says it computed (its last line: "N computed" or "all from
    cache")."""
    if "all from cache" in out:
        return 0
    return int(re.search(r"(\d+) computed", out).group(1))


# --------------------------------------------------------------------------- slowed workers

#: Imported at start-up by every Python process of a run (parent, loky or Dask workers,
#: resource trackers) through PYTHONPATH: with ST_WORKER_SLEEP set, every slice (sweep),
#: every batch (simulate) and every slice or bisection task (optimize) first leaves a mark
#: ``<ST_MARK_DIR>/start-<pid>-<n>``, waits for the file ST_WORKER_GATE if that is set, and
#: sleeps, in whichever process computes it, so a test knows a worker is mid-task and which
#: one; a sweep or optimize slice at alpha = ST_CRASH_ALPHA then kills its process with
#: SIGSEGV, as a crash in compiled code would.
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
        gate = os.environ.get("ST_WORKER_GATE")
        end = time.monotonic() + 120
        while gate and not os.path.exists(gate) and time.monotonic() < end:
            time.sleep(0.01)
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
    import securetrack_cli.workflows.optimize as _opt
    _optimum = _opt.optimum_task
    def _slow_optimum(ev, wait, alpha, *args):
        _mark()
        crash = os.environ.get("ST_CRASH_ALPHA")
        if crash and abs(alpha - float(crash)) < 1e-9:
            os.kill(os.getpid(), signal.SIGSEGV)
        return _optimum(ev, wait, alpha, *args)
    _opt.optimum_task = _slow_optimum
    _boundary = _opt.boundary_task
    def _slow_boundary(*args):
        _mark()
        return _boundary(*args)
    _opt.boundary_task = _slow_boundary
'''


def slow_worker_env(sleep: float, crash_alpha: float | None = None,
                    gate: str | Path | None = None) -> dict[str, str]:
    """The variables under which every Python process started with them slows down each
    slice / simulate batch it computes by ``sleep`` s, after the file ``gate`` appears if
    given (WORKER_SITE, written to ./site/sitecustomize.py); marks go to ./marks."""
    site = Path("site").resolve()
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(WORKER_SITE)
    marks = Path("marks").resolve()
    marks.mkdir(exist_ok=True)
    extra = {"PYTHONPATH": str(site) + os.pathsep + env()["PYTHONPATH"],
             "ST_WORKER_SLEEP": str(sleep), "ST_MARK_DIR": str(marks)}
    if crash_alpha is not None:
        extra["ST_CRASH_ALPHA"] = repr(float(crash_alpha))
    if gate is not None:
        extra["ST_WORKER_GATE"] = str(Path(gate).resolve())
    return extra


def spawn_slow_workers(*args, sleep: float, crash_alpha: float | None = None,
                       gate: str | Path | None = None, **kw) -> subprocess.Popen:
    """Start the CLI with every slice / simulate batch slowed by ``sleep`` s (held until
    the file ``gate`` appears, if given) in the process that computes it (workers
    included; see WORKER_SITE); marks go to ./marks."""
    return spawn(*args, extra_env=slow_worker_env(sleep, crash_alpha, gate), **kw)


def marks() -> list[Path]:
    """The marks of the slowed tasks started so far (see WORKER_SITE), oldest first."""
    return sorted(Path("marks").glob("start-*"), key=lambda m: m.stat().st_mtime_ns)


def marked_pids() -> list[int]:
    """Pids that started a slowed task (see spawn_slow_workers), oldest mark first."""
    return list(dict.fromkeys(int(m.name.split("-")[1]) for m in marks()))


# --------------------------------------------------------------------------- results


def read_j(path) -> np.ndarray:
    with h5py.File(path, "r") as f:
        return f["sweep/J"][()]


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def entries(cache_dir: Path) -> list[Path]:
    return sorted(cache_dir.rglob("*.npy")) if cache_dir.exists() else []


def temps(directory: Path) -> list[Path]:
    return sorted(directory.rglob("*.tmp")) if directory.exists() else []


def clean_j(capsys, config: Path) -> np.ndarray:
    """J of an uncached, uninterrupted run of ``config``."""
    rc, _out, err = run(capsys, "sweep", config, "-o", "clean/ref.h5", "--no-cache", "-q",
                        "-j", "1")
    assert rc == 0, err
    return read_j("clean/ref.h5")


def wait_for(predicate, timeout: float = 30.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def assert_one_line_error(rc: int, out: str, err: str, *fragments: str, code: int = 2) -> str:
    assert rc == code, (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    if code == 2:  # a user error is never reported as an internal one
        assert "internal error" not in err
    for frag in fragments:
        assert frag in lines[0], f"{frag!r} not in {lines[0]!r}"
    return lines[0]
