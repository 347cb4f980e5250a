"""The task engine (workflows.tasks.run_tasks): each keyed task read from the cache or
computed once, in parallel or here, whatever the workers; what it counts. (Its behaviour
under killed workers, Ctrl-C and concurrent runs is in tests/faults.)"""
from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from securetrack_cli.store.cache import SliceCache
from securetrack_cli.workflows.tasks import Progress, Task, chunk_size, run_tasks


def square(shared, x):
    """A task: its value depends on its argument and the shared offset only."""
    return np.array([shared + x * x], float)


def _tasks(n=7):
    return [Task(("t", k), f"{k:064x}", (float(k),)) for k in range(n)]


def test_chunk_size_follows_the_workers_asked_for():
    """About four worker calls per worker, at most ``most`` tasks each: -j 5 over 40
    tasks is 2 a call whatever the machine's core count; -1 means every core."""
    assert chunk_size(40, 5, 16) == 2
    assert chunk_size(303, 2, 16) == 16
    assert chunk_size(3, 2, 16) == 1
    assert chunk_size(400, -1, 100) == -(-400 // (4 * (os.cpu_count() or 1)))


@pytest.mark.parametrize("n_jobs,chunk", [(1, 1), (2, 1), (2, 3)])
def test_every_task_once_with_its_own_value(tmp_path, n_jobs, chunk):
    cache = SliceCache(tmp_path)
    calls = []
    progress = Progress(lambda done, total: calls.append((done, total)))
    out = run_tasks(square, _tasks(), cache=cache, n_jobs=n_jobs, chunk=chunk,
                    setup=lambda: 10.0, progress=progress)
    assert out == {("t", k): pytest.approx(np.array([10.0 + k * k])) for k in range(7)}
    assert (progress.computed, progress.cached, progress.done, progress.total) == (7, 0, 7, 7)
    assert calls[-1] == (7, 7) and [d for d, _ in calls] == sorted(d for d, _ in calls)
    for k in range(7):  # each value is in the cache under its own key
        np.testing.assert_array_equal(cache.get(f"{k:064x}"), [10.0 + k * k])


def test_cached_tasks_are_read_and_nothing_is_set_up(tmp_path):
    cache = SliceCache(tmp_path)
    run_tasks(square, _tasks(), cache=cache, setup=lambda: 1.0)

    def never():
        raise AssertionError("set up with nothing to compute")

    progress = Progress()
    again = run_tasks(square, _tasks(), cache=cache, setup=never, progress=progress)
    assert again[("t", 3)][0] == 10.0 and (progress.cached, progress.computed) == (7, 0)


def test_an_invalid_entry_is_computed_again_and_force_recomputes(tmp_path):
    cache = SliceCache(tmp_path)
    cache.put(f"{2:064x}", np.zeros((2, 2)))  # wrong shape: not this task's value
    progress = Progress()
    out = run_tasks(square, _tasks(3), cache=cache, setup=lambda: 0.0,
                    valid=lambda v: v.shape == (1,), progress=progress)
    assert out[("t", 2)][0] == 4.0 and progress.computed == 3
    forced = run_tasks(square, _tasks(3), cache=cache, setup=lambda: 5.0, force=True)
    assert forced[("t", 2)][0] == 9.0  # a new offset: recomputed, not read
    np.testing.assert_array_equal(cache.get(f"{2:064x}"), [9.0])


def test_a_task_another_run_holds_is_waited_for_and_read(tmp_path):
    """A task whose lock another run holds is not computed here: its value is read from
    the cache once that run has written it and let go."""
    cache = SliceCache(tmp_path)
    key = f"{4:064x}"
    lock = cache.try_lock(key)
    logged = []

    def other_run():
        time.sleep(0.3)
        cache.put(key, np.array([-1.0]))  # the other run's value, recognisably its own
        lock.release()

    thread = threading.Thread(target=other_run)
    thread.start()
    progress = Progress()
    out = run_tasks(square, _tasks(6), cache=cache, setup=lambda: 0.0, progress=progress,
                    log=logged.append, what="slices", whose="this sweep")
    thread.join()
    assert out[("t", 4)][0] == -1.0 and out[("t", 5)][0] == 25.0
    assert (progress.computed, progress.cached) == (5, 1)
    assert logged == ["waiting for another securetrack run that is computing 1 slices of "
                      "this sweep (they will be read from the cache)"]


def test_without_a_cache_everything_is_computed(tmp_path):
    out = run_tasks(square, _tasks(4), cache=None, n_jobs=2, setup=lambda: 0.5)
    assert sorted(v[0] for v in out.values()) == [0.5, 1.5, 4.5, 9.5]
    assert not list(tmp_path.iterdir())


def cube(shared, x):
    """A task of another kind: two numbers."""
    return np.array([shared + x ** 3, -1.0], float)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_tasks_of_two_kinds_in_one_call_each_with_its_function_and_check(tmp_path, n_jobs):
    """A task that names its own function and cache check is computed and checked by
    them, the others by the run's: both kinds in one call, every value its own; a cached
    entry only its own kind's check rejects is computed again."""
    cache = SliceCache(tmp_path)
    two = lambda v: v.shape == (2,)  # noqa: E731
    cubes = [Task(("c", k), f"{100 + k:064x}", (float(k),), func=cube, valid=two)
             for k in range(3)]
    cache.put(f"{100 + 1:064x}", np.array([5.0]))  # a one-number entry: not a cube's
    cache.put(f"{2:064x}", np.array([14.0]))  # a square's, valid under the run's check
    progress = Progress()
    out = run_tasks(square, cubes + _tasks(4), cache=cache, n_jobs=n_jobs, setup=lambda: 10.0,
                    valid=lambda v: v.shape == (1,), progress=progress)
    assert {k: list(v) for k, v in out.items()} == {
        **{("c", k): [10.0 + k ** 3, -1.0] for k in range(3)},
        **{("t", k): [10.0 + k * k] for k in range(4)}}
    assert (progress.cached, progress.computed) == (1, 6)


def pid_after(shared, seconds):
    """A task: the process that computed it, after ``seconds`` of sleep."""
    time.sleep(seconds)
    return np.array([os.getpid()], float)


def _timed_tasks(n, seconds, first=0):
    return [Task(("p", k), f"{first + k:064x}", (seconds,)) for k in range(n)]


@pytest.fixture
def no_pool_yet(monkeypatch):
    """This process has started no worker pool, and has two cores to start one on."""
    from securetrack_cli.workflows import parallel

    monkeypatch.setitem(parallel.pool_state, "started", False)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    return parallel


def test_the_default_jobs_compute_a_small_run_here(no_pool_yet):
    """-j -1 (every core) on calls of a few milliseconds, from a caller ready to compute
    (start_here, the sweep's): starting workers (about a second) would cost more than the
    whole run, so every task is computed in this process, and no pool is started."""
    out = run_tasks(pid_after, _timed_tasks(9, 0.002), n_jobs=-1, start_here=True)
    assert {v[0] for v in out.values()} == {os.getpid()}
    assert not no_pool_yet.pool_state["started"]


def test_the_default_jobs_start_workers_once_they_save_their_start(no_pool_yet, monkeypatch):
    """-j -1 on calls that each take longer than the workers' start: the first is computed
    here (timed), the rest on the workers; every task once. A later run then goes to the
    running pool at once, even a small one."""
    monkeypatch.setattr(no_pool_yet, "POOL_START", 0.1)
    out = run_tasks(pid_after, _timed_tasks(7, 0.2), n_jobs=-1, start_here=True)
    pids = [out["p", k][0] for k in range(7)]
    assert pids[0] == os.getpid() and os.getpid() not in pids[1:]
    assert no_pool_yet.pool_state["started"]
    again = run_tasks(pid_after, _timed_tasks(3, 0.002, first=10), n_jobs=-1, start_here=True)
    assert os.getpid() not in {v[0] for v in again.values()}


@pytest.mark.parametrize("n_jobs,start_here", [(2, True), (-1, False)])
def test_workers_at_once_when_named_or_not_ready_here(no_pool_yet, n_jobs, start_here):
    """-j 2 is obeyed even for calls of a few milliseconds (what a user who names the
    workers, or a test of them, asks for); a caller not ready to compute here (optimize's
    parent does not load the kernel) goes to the workers at once with -j -1 too."""
    out = run_tasks(pid_after, _timed_tasks(4, 0.002), n_jobs=n_jobs, start_here=start_here)
    assert os.getpid() not in {v[0] for v in out.values()}


def _gone(pid: int, seconds: float = 10.0) -> bool:
    """Whether process ``pid`` has exited (or is a zombie) within ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().split(")")[-1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_stopping_the_local_pool_ends_its_workers_and_a_next_run_starts_another(no_pool_yet):
    """What a command does before it exits: the idle workers of its pool are killed (none
    is left running), the pool counts as not started, and a later run gets new workers."""
    out = run_tasks(pid_after, _timed_tasks(4, 0.002), n_jobs=2)
    workers = {int(v[0]) for v in out.values()}
    assert os.getpid() not in workers and no_pool_yet.pool_state["started"]
    no_pool_yet.stop_local_pool()
    assert not no_pool_yet.pool_state["started"]
    assert all(_gone(pid) for pid in workers)
    again = run_tasks(pid_after, _timed_tasks(2, 0.002, first=20), n_jobs=2)
    assert not {int(v[0]) for v in again.values()} & (workers | {os.getpid()})
