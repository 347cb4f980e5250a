"""`--backend dask`: sweeps and Monte Carlo on a real (loopback) Dask cluster.

One LocalCluster (2 worker processes, 1 thread each) serves the module; the worker-kill
test starts one of its own whose workers slow every slice down. Results must equal a local
run bit for bit; a worker killed mid-sweep costs only its slices; an unreachable
scheduler, a version mismatch and a missing dask are exit 2 with one line.
"""
from __future__ import annotations

import os
import signal
import socket
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import securetrack_cli  # noqa: E402
from securetrack_cli.workflows import parallel  # noqa: E402

from clikit import (GRID, entries, finish, marks, run, slow_worker_env, spawn,  # noqa: E402
                    wait_for, write)

pytestmark = pytest.mark.usefixtures("isolated")

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "configs" / "quick.yaml"
#: 11 slices (D = 0, alpha in steps of 0.1) on a 3 x 3 p-q grid, for the worker-kill test
ELEVEN = "name: eleven\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.1}\n" + GRID
#: seconds every slice sleeps on its worker in that test: the sweep takes at least 1.8 s
#: (11 slices on 2 workers) however fast the machine, most of it after the first slice
KILL_SLEEP = 0.3


def _local_cluster():
    return distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                    host="127.0.0.1", dashboard_address=":0")


@pytest.fixture(scope="module")
def cluster():
    with _local_cluster() as c:
        with distributed.Client(c, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            where = set(client.run(lambda: __import__("securetrack_cli").__file__).values())
            assert where == {securetrack_cli.__file__}  # workers import this tree
        yield c


@pytest.fixture
def slow_cluster(isolated, monkeypatch):
    """A cluster of the test's own whose workers sleep KILL_SLEEP s before every slice and
    leave a start mark (clikit.WORKER_SITE): started under slow_worker_env, as is any worker
    a nanny starts in place of a dead one."""
    for name, value in slow_worker_env(KILL_SLEEP).items():
        monkeypatch.setenv(name, value)
    with _local_cluster() as c:
        with distributed.Client(c, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
        yield c


def datasets(path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset)
                     else None)
    return out


def assert_same(a, b) -> None:
    da, db = datasets(a), datasets(b)
    assert da.keys() == db.keys()
    for name in da:
        a, b = np.asarray(da[name]), np.asarray(db[name])  # NaN-equal for floats only
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), name  # (axis is bytes)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_on_cluster_equals_local_run(cluster, capsys):
    rc, _out, err = run(capsys, "sweep", QUICK, "--no-cache", "-q", "-j", "2", "-o", "local.h5")
    assert rc == 0, err
    rc, out, err = run(capsys, "sweep", QUICK, "--no-cache", "-q", "-o", "dask.h5",
                       "--backend", "dask", "--scheduler", cluster.scheduler_address)
    assert rc == 0, err
    assert_same("local.h5", "dask.h5")
    assert "22 computed" in out


def test_scheduler_from_environment(cluster, capsys, monkeypatch):
    monkeypatch.setenv(parallel.SCHEDULER_ENV, cluster.scheduler_address)
    rc, _out, err = run(capsys, "sweep", QUICK, "--no-cache", "-o", "env.h5", "--backend", "dask")
    assert rc == 0, err
    assert f"dask: scheduler {cluster.scheduler_address}, 2 workers" in err


def test_simulate_on_cluster_equals_local_run(cluster, capsys):
    args = ["simulate", QUICK, "--alpha", "0.2", "--wait", "0", "--runs", "8",
            "--policy", "gps", "--policy", "camera", "-q"]
    rc, _out, err = run(capsys, *args, "-o", "local.h5")
    assert rc == 0, err
    rc, _out, err = run(capsys, *args, "-o", "dask.h5", "--scheduler", cluster.scheduler_address)
    assert rc == 0, err
    assert_same("local.h5", "dask.h5")


def test_worker_killed_mid_sweep_costs_only_its_slices(slow_cluster, capsys):
    """A worker is killed in the middle of a slice (just after its start mark) once the
    first slice is in the cache: every slice sleeps KILL_SLEEP s on its worker first, so
    the kill lands mid-sweep on any machine. Dask computes the lost slice again (more slice
    starts than slices), and the file equals a clean local run."""
    cfg = write("eleven.yaml", ELEVEN)
    cache = Path("cache")
    proc = spawn("sweep", cfg, "-q", "-o", "dask.h5", "--cache-dir", cache,
                 "--scheduler", slow_cluster.scheduler_address)
    try:
        wait_for(lambda: entries(cache) or proc.poll() is not None, 120,
                 "a first slice in the cache")
        seen = len(marks())
        wait_for(lambda: len(marks()) > seen or proc.poll() is not None, 60,
                 "a worker to start a slice")
        assert proc.poll() is None, ("the sweep finished before the kill", finish(proc))
        victim = int(marks()[-1].name.split("-")[1])  # the worker that has just started
        os.kill(victim, signal.SIGKILL)
        finished_at_kill = len(entries(cache))
        rc, out, err = finish(proc, timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, err
    assert 1 <= finished_at_kill < 11, finished_at_kill
    assert "11 computed, 0 from cache" in out, out
    assert len(marks()) > 11, "the killed worker's slice was not computed again"
    rc, _out, err = run(capsys, "sweep", cfg, "--no-cache", "-q", "-j", "1", "-o", "local.h5")
    assert rc == 0, err
    assert_same("local.h5", "dask.h5")
    with distributed.Client(slow_cluster, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=30)  # the nanny started a new one
        assert victim not in client.run(os.getpid).values()


def test_unreachable_scheduler_is_exit_2_after_the_connect_timeout(capsys, monkeypatch):
    """The client is asked to give up after parallel.CONNECT_TIMEOUT (5 s, not distributed's
    default 30 s): checked on the call itself, not by the wall clock of a loaded machine
    (and the run here gives up after 0.5 s: the constant is read at the call)."""
    assert parallel.CONNECT_TIMEOUT <= 5
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 0.5)
    address = f"tcp://127.0.0.1:{free_port()}"
    timeouts = []
    real_client = distributed.Client

    def client(*args, **kwargs):
        timeouts.append(kwargs.get("timeout"))
        return real_client(*args, **kwargs)

    monkeypatch.setattr(distributed, "Client", client)
    rc, _out, err = run(capsys, "sweep", QUICK, "--no-cache", "-q", "-o", "x.h5",
                        "--scheduler", address)
    assert rc == 2, err
    assert timeouts == [0.5]
    assert err.startswith(f"error: --scheduler {address}: cannot reach the Dask scheduler")
    assert not Path("x.h5").exists()


def test_bad_address_is_exit_2(capsys):
    rc, _out, err = run(capsys, "sweep", QUICK, "-q", "--scheduler", "foo://x")
    assert rc == 2 and "not a scheduler address" in err, err


def test_version_mismatch_names_workers(cluster, capsys, monkeypatch):
    monkeypatch.setattr(securetrack_cli.version, "__version__", "9.9.9")
    rc, _out, err = run(capsys, "sweep", QUICK, "--no-cache", "-q", "-o", "x.h5",
                        "--scheduler", cluster.scheduler_address)
    assert rc == 2, err
    assert "2 of 2 workers do not run this securetrack 9.9.9" in err
    for worker in cluster.scheduler_info["workers"]:
        assert worker in err


@pytest.mark.parametrize("command", [["sweep", str(QUICK)],
                                     ["simulate", str(QUICK), "--alpha", "0.2", "--wait", "0"]])
def test_missing_dask_says_how_to_install(capsys, monkeypatch, command):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc, _out, err = run(capsys, *command, "-q", "--backend", "dask")
    assert rc == 2, err
    assert "pip install 'securetrack[dask]'" in err and err.count("\n") == 1


def test_option_errors(capsys):
    rc, _out, err = run(capsys, "sweep", QUICK, "--backend", "mpi")
    assert rc == 2 and "must be one of loky, threading, dask" in err, err
    rc, _out, err = run(capsys, "sweep", QUICK, "--backend", "loky", "--scheduler", "tcp://h:1")
    assert rc == 2 and "only used by --backend dask" in err, err


def test_threading_backend_equals_loky(capsys):
    tiny = "name: tiny\nwait: [0]\nalpha: [0.0, 0.5]\ngrid:\n  p: [0.0, 0.5, 1.0]\n  q: [0.0, 0.5, 1.0]\n"
    Path("tiny.yaml").write_text(tiny, encoding="utf-8")
    for backend in ("loky", "threading"):
        rc, _out, err = run(capsys, "sweep", "tiny.yaml", "--no-cache", "-q", "-j", "2", "-o",
                            f"{backend}.h5", "--backend", backend)
        assert rc == 0, err
    assert_same("loky.h5", "threading.h5")
