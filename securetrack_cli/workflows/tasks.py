"""Keyed, cached, parallel tasks: the one engine behind every result that is cached.

A :class:`Task` is one unit of work and of caching: a key (a recipe of
:mod:`~securetrack_cli.workflows.keys`: exactly what determines its numbers), a tag (the
caller's index, e.g. (D index, alpha index)) and the arguments of one call.
:func:`run_tasks` returns the value of every task:

* read from the cache when it holds a valid entry (unless ``force``);
* else computed once across concurrent runs: each task is claimed under its cache lock
  (:meth:`~securetrack_cli.store.cache.SliceCache.try_lock`), lazily, as workers pull
  work; a task another run is computing is waited for and read from the cache (or computed
  here, if that run died before it finished);
* on joblib or Dask workers (:func:`~securetrack_cli.workflows.parallel.as_finished`;
  ``start_here``: here until the workers are worth their start), up
  to ``chunk`` tasks per worker call (:func:`chunk_size`), each value put in the cache by
  this process as soon as its call returns, with SIGINT held back during the write (an
  interrupted run resumes from what it finished, never from a half-written entry);
* a worker that dies (killed by the out-of-memory killer, a crash) costs only its tasks:
  they are resubmitted, up to :data:`MAX_WORKER_DEATHS` deaths (or two in a row with no task
  finished between them), then one line (:class:`WorkerDied`, exit 3).

:class:`Progress` counts the tasks of a command across its phases (the bar's done/total,
and how many came from the cache, were computed, lost a worker).
"""
from __future__ import annotations

import itertools
import threading
import warnings
from dataclasses import dataclass
from typing import Callable, Hashable, Iterable, Iterator, Sequence

import numpy as np

from .parallel import WorkerDied, as_finished, death_detail, is_worker_death, workers_for

#: A run stops (one line, exit 3) at this many worker deaths, or at two in a row with no
#: task finished between them; before that, the lost tasks are resubmitted.
MAX_WORKER_DEATHS = 3


@dataclass(frozen=True)
class Task:
    """One cached computation: ``func(shared, *args)`` (see :func:`run_tasks`) stored under
    ``key``; ``tag`` identifies it to the caller. ``func`` and ``valid``, if given, are
    this task's own function and cache check instead of the run's: one call of
    :func:`run_tasks` then runs tasks of several kinds side by side (the workers never
    wait at the end of one kind while the other could start)."""

    tag: Hashable
    key: str
    args: tuple = ()
    func: Callable | None = None
    valid: Callable[[np.ndarray], bool] | None = None


class Progress:
    """The tasks of one command, over all its phases: ``done`` of ``total`` (told to
    ``callback(done, total)`` after every change), and how many were read from the cache,
    computed here, or lost with a worker that died."""

    def __init__(self, callback: Callable[[int, int], None] | None = None):
        self.callback = callback
        self.done = self.total = 0
        self.cached = self.computed = self.worker_deaths = 0

    def expect(self, n: int, cached: int = 0) -> None:
        """``n`` more tasks, of which ``cached`` are done already (read from the cache)."""
        self.total += int(n)
        self.done += int(cached)
        self.cached += int(cached)
        self._tell()

    def finish(self, cached: bool) -> None:
        self.done += 1
        if cached:
            self.cached += 1
        else:
            self.computed += 1
        self._tell()

    def _tell(self) -> None:
        if self.callback is not None:
            self.callback(self.done, self.total)


def as_progress(progress: "Progress | Callable[[int, int], None] | None") -> Progress:
    """A :class:`Progress` from one, from a ``callback(done, total)``, or from None."""
    return progress if isinstance(progress, Progress) else Progress(progress)


def chunk_size(n_tasks: int, n_jobs: int, most: int) -> int:
    """Tasks per worker call: about four calls per worker, at most ``most`` tasks each (a
    task of a few milliseconds costs less than its own dispatch to a worker)."""
    workers = workers_for(n_jobs)
    return max(1, min(most, -(-n_tasks // (4 * workers))))


def run_tasks(func: Callable, tasks: Sequence[Task], *, cache=None, n_jobs: int = 1,
              backend: str | None = None, setup: Callable[[], object] | None = None,
              valid: Callable[[np.ndarray], bool] | None = None, force: bool = False,
              chunk: int = 1, progress: Progress | None = None,
              log: Callable[[str], None] | None = None, what: str = "tasks",
              whose: str = "this run",
              keep: Callable[[Hashable, np.ndarray], None] | None = None,
              start_here: bool = False) -> dict[Hashable, np.ndarray]:
    """{task.tag: value} for every task, value = ``func(shared, *task.args)`` (an array),
    read from ``cache`` or computed as the module docstring says.

    ``setup()`` gives ``shared`` (e.g. a system whose kernel it compiles); it is called
    once, in this process, and only if some task must be computed. ``valid(value)`` tells
    a usable cache entry (one that is not is computed again); ``force`` computes every task
    and refreshes its entry. ``chunk`` > 1: up to that many tasks per worker call, fewer
    when there are few (:func:`chunk_size`); one job computes here, one task at a time.
    ``progress`` counts every task as it is read or finishes; ``log`` gets the one line
    "waiting for another securetrack run"; ``what`` and ``whose`` name the tasks in
    messages ("slices", "this sweep"). ``keep(tag, value)``: each value is handed to it as
    it comes instead of being returned (a caller that stores large values where they
    belong holds each once); the dict returned is then empty. ``start_here``: ``setup``
    made this process ready to compute (e.g. loaded the kernel), so with the default
    ``n_jobs`` the first tasks run here and workers start only once they are worth it
    (:func:`~securetrack_cli.workflows.parallel.as_finished`).
    """
    progress = Progress() if progress is None else progress
    check = valid or (lambda value: True)
    out: dict[Hashable, np.ndarray] = {}
    stored = [0]

    def store(tag, value):
        (keep or out.__setitem__)(tag, value)
        stored[0] += 1

    todo: list[Task] = []
    for task in tasks:
        hit = None if (cache is None or force) else _entry(cache, task.key,
                                                            task.valid or check)
        if hit is not None:
            store(task.tag, hit)
        else:
            todo.append(task)
    total = len(tasks)
    progress.expect(total, cached=total - len(todo))
    if not todo:
        return out
    shared = setup() if setup is not None else None
    remaining, stalled, deaths, waited = todo, 0, 0, False
    while remaining:  # more rounds only for tasks of other runs or of a dead worker
        finished: set[str] = set()
        claim = _Claim(cache, remaining, check, force)
        size = chunk_size(len(remaining), n_jobs, chunk) if n_jobs != 1 else 1
        calls = ((func, shared, group) for group in claim.groups(size))
        results = as_finished(compute_group, calls, n_jobs, -(-len(remaining) // size),
                              backend, start_here=start_here)
        try:
            for batch in itertools.chain(results, [None]):  # None: the last hits
                for task, hit in claim.drain_hits():  # finished by another run meanwhile
                    store(task.tag, hit)
                    finished.add(task.key)
                    progress.finish(cached=True)
                for key, value in batch or ():
                    task = claim.task(key)
                    if cache is not None:
                        put_uninterrupted(cache, key, value)
                    claim.release(key)
                    store(task.tag, value)
                    finished.add(key)
                    progress.finish(cached=False)
            remaining = claim.busy
        except Exception as exc:
            if not is_worker_death(exc):
                raise
            # a worker was killed (OOM killer) or crashed: resubmit what was lost, unless
            # it keeps happening (a task that crashes its worker every time)
            deaths += 1
            progress.worker_deaths += 1
            stalled = 0 if finished else stalled + 1
            remaining = [t for t in remaining if t.key not in finished]
            if deaths >= MAX_WORKER_DEATHS or stalled >= 2:
                kept = ("finished and kept in the cache: rerun to resume"
                        if cache is not None else "finished, not kept (--no-cache)")
                raise WorkerDied(f"a worker process died {deaths} times "
                                 f"({death_detail(exc)}: killed, e.g. by the out-of-memory "
                                 f"killer, or crashed); {stored[0]} of {total} {what} are "
                                 f"{kept}") from None
            continue
        finally:
            close_quietly(results)
            claim.release_all()
        if remaining:  # all left are being computed by another run: wait for one
            if log is not None and not waited:
                log(f"waiting for another securetrack run that is computing "
                    f"{len(remaining)} {what} of {whose} (they will be read from the cache)")
            waited = True
            cache.wait_unlocked(remaining[0].key)
    return out


def compute_group(func: Callable, shared, tasks: Sequence[Task]) -> list[tuple[str, object]]:
    """(key, func(shared, *args)) for the tasks of one worker call."""
    return [(task.key, (task.func or func)(shared, *task.args)) for task in tasks]


def _entry(cache, key: str, check: Callable) -> np.ndarray | None:
    value = cache.get(key)
    return value if value is not None and check(value) else None


class _Claim:
    """The tasks of one round, handed out lazily in groups (as joblib pulls them, possibly
    from its dispatch thread), each under its cache lock, taken without waiting. A task
    whose lock another process holds goes to ``busy``; one that the cache holds by the time
    its lock is ours (another run finished it) goes to the hits, not to a worker."""

    def __init__(self, cache, tasks: Sequence[Task], check: Callable, force: bool):
        self.cache, self.tasks, self.check, self.force = cache, tasks, check, force
        self.busy: list[Task] = []
        self._by_key = {t.key: t for t in tasks}
        self._hits: list = []
        self._locks: dict = {}
        self._mutex = threading.Lock()

    def task(self, key: str) -> Task:
        return self._by_key[key]

    def groups(self, size: int) -> Iterator[list[Task]]:
        group: list[Task] = []
        for task in self._claimed():
            group.append(task)
            if len(group) == size:
                yield group
                group = []
        if group:
            yield group

    def _claimed(self) -> Iterable[Task]:
        for task in self.tasks:
            if self.cache is None:
                yield task
                continue
            lock = self.cache.try_lock(task.key)
            if lock is None:
                self.busy.append(task)
                continue
            hit = None if self.force else _entry(self.cache, task.key,
                                                 task.valid or self.check)
            if hit is not None:
                lock.release()
                with self._mutex:
                    self._hits.append((task, hit))
                continue
            with self._mutex:
                self._locks[task.key] = lock
            yield task

    def drain_hits(self) -> list:
        with self._mutex:
            hits, self._hits = self._hits, []
        return hits

    def release(self, key: str) -> None:
        with self._mutex:
            lock = self._locks.pop(key, None)
        if lock is not None:
            lock.release()

    def release_all(self) -> None:
        with self._mutex:
            locks, self._locks = list(self._locks.values()), {}
        for lock in locks:
            lock.release()


def put_uninterrupted(cache, key: str, value: np.ndarray) -> None:
    """cache.put with SIGINT held back until the entry is complete: a Ctrl-C in the middle
    of the write would leave its temporary file behind. The KeyboardInterrupt arrives as
    soon as the entry is in place (slices finish every ~0.1 s, so the parent spends a good
    part of its time writing entries)."""
    import signal

    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        cache.put(key, value)
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        cache.put(key, value)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def close_quietly(results) -> None:
    """Stop a parallel run (on error or Ctrl-C) without joblib's "N tasks ... have been
    cancelled" UserWarning: the error itself is the one line the user sees."""
    close = getattr(results, "close", None)
    if close is None:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        close()
