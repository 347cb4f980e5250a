"""`--backend dask`: sweeps and Monte Carlo on a real (loopback) Dask cluster.

One LocalCluster (2 worker processes, 1 thread each) serves the whole module. Results must
equal a local run bit for bit; a worker killed mid-sweep costs only its slices; an
unreachable scheduler, a version mismatch and a missing dask are exit 2 with one line.
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import securetrack_cli  # noqa: E402
from securetrack_cli import cli
from securetrack_cli.workflows import parallel  # noqa: E402

from clikit import run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "configs" / "quick.yaml"
# quick.yaml's physics and p-q grid with alpha in steps of 0.05: 42 slices, enough for a
# worker to die while most of them are still to do.
MANY = QUICK.read_text(encoding="utf-8").replace(
    "name: quick", "name: many").replace("step: 0.1}\ngrid", "step: 0.05}\ngrid")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  host="127.0.0.1", dashboard_address=None) as c:
        with distributed.Client(c, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            where = set(client.run(lambda: __import__("securetrack_cli").__file__).values())
            assert where == {securetrack_cli.__file__}  # workers import this tree
        yield c


pytestmark = pytest.mark.usefixtures("isolated")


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


def test_worker_killed_mid_sweep_costs_only_its_slices(cluster, capsys, tmp_path):
    Path("many.yaml").write_text(MANY, encoding="utf-8")
    cache = tmp_path / "cache"
    with distributed.Client(cluster, set_as_default=False) as client:
        victim = sorted(client.run(os.getpid).values())[0]
    killed = {}

    def kill_after_first_slices():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            n = sum(1 for f in cache.rglob("*.npy") if f.is_file()) if cache.exists() else 0
            if n >= 3:
                os.kill(victim, signal.SIGKILL)
                killed["at"] = n
                return
            time.sleep(0.02)

    watcher = threading.Thread(target=kill_after_first_slices, daemon=True)
    watcher.start()
    assert cli.main(["sweep", "many.yaml", "-q", "-o", "dask.h5", "--cache-dir", str(cache),
                     "--scheduler", cluster.scheduler_address]) == 0
    watcher.join(5)
    assert "at" in killed and killed["at"] < 42, f"not killed during the sweep: {killed}"
    assert "42 computed" in capsys.readouterr().out
    assert cli.main(["sweep", "many.yaml", "--no-cache", "-q", "-j", "2", "-o", "local.h5"]) == 0
    assert_same("local.h5", "dask.h5")
    with distributed.Client(cluster, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=30)  # the nanny restarts it for later tests
        assert victim not in client.run(os.getpid).values()


def test_unreachable_scheduler_is_exit_2_after_the_connect_timeout(capsys, monkeypatch):
    """The client is asked to give up after parallel.CONNECT_TIMEOUT (5 s, not distributed's
    default 30 s): checked on the call itself, not by the wall clock of a loaded machine."""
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
    assert timeouts == [parallel.CONNECT_TIMEOUT] and parallel.CONNECT_TIMEOUT <= 5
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
