"""Where the parallel work runs: joblib's loky or threading backend, or a Dask cluster.

``session(backend, scheduler, n_jobs)`` is a context manager around a sweep or a Monte
Carlo run. Inside it, every ``joblib.Parallel`` without an explicit backend uses the chosen
one (``joblib.parallel_config``). With ``dask`` it connects a ``distributed.Client`` to the
scheduler at ``scheduler`` (else ``$SECURETRACK_SCHEDULER``), or, without an address, starts
a ``LocalCluster`` (processes, one thread each, ``n_jobs`` workers or one per core), and
refuses workers that run another securetrack version. The parent process still receives
every result and does all I/O (files, cache); workers only compute and return arrays.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import re
import time
import warnings
from typing import Iterator

from ..errors import UserError

BACKENDS = ("loky", "threading", "dask")
SCHEDULER_ENV = "SECURETRACK_SCHEDULER"
#: Seconds to wait for a scheduler to answer (an unreachable one is an error after this).
CONNECT_TIMEOUT = 5.0
#: Seconds to wait for at least one worker on a scheduler that has none yet.
WORKER_TIMEOUT = 30.0
INSTALL_HINT = "pip install 'securetrack[dask]'"

_REMOTE: contextvars.ContextVar[bool] = contextvars.ContextVar("securetrack_remote",
                                                                default=False)


#: Wall seconds a pool of local worker processes costs before its first result (starting
#: them, their imports, the kernel loaded in each): measured 1.0-1.4 s for two on 2 cores.
POOL_START = 1.0
#: Whether this process has started its pool of local worker processes (loky keeps it
#: for the next call: a later phase of the command pays no start).
pool_state = {"started": False}


def run_in_process(n_jobs: int, n_tasks: int) -> bool:
    """Whether to skip joblib and run the tasks here, one after another.

    True for ``n_jobs == 1``, a single task, or the default ``n_jobs`` on one core, unless a
    cluster session is active: then even one task goes to the workers (that is what the
    user asked for).
    """
    if _REMOTE.get():
        return False
    return n_jobs == 1 or n_tasks == 1 or (n_jobs < 0 and workers_for(n_jobs) == 1)


def workers_for(n_jobs: int) -> int:
    """The workers ``n_jobs`` stands for (joblib's count: -1 every core, -2 all but one)."""
    cores = os.cpu_count() or 1
    return max(1, n_jobs if n_jobs > 0 else cores + 1 + n_jobs)


def starts_here(n_jobs: int, backend: str | None, prefer: str | None) -> bool:
    """Whether a run that may begin here (``as_finished(start_here=True)``) does: the
    default ``n_jobs`` (< 0, every core) on local worker processes (no backend named,
    none hinted) whose pool is not running yet."""
    return (n_jobs < 0 and backend is None and prefer is None and not _REMOTE.get()
            and not pool_state["started"] and workers_for(n_jobs) > 1)


def worth_a_pool(slowest: float, left: int, workers: int) -> bool:
    """Whether starting ``workers`` local processes for the ``left`` calls still to run, each
    taking up to ``slowest`` s here, saves more than their start costs (POOL_START): in
    this process they would take about slowest * left, on the pool POOL_START +
    slowest * ceil(left / workers)."""
    return slowest * (left - -(-left // workers)) > POOL_START


def as_finished(func, calls, n_jobs: int, n_tasks: int, backend: str | None,
                prefer: str | None = None, start_here: bool = False) -> Iterator:
    """func(*args) for every args in ``calls`` (read lazily), yielded as they finish: in
    this process when :func:`run_in_process` says so, else on joblib workers, each made
    quiet first (:func:`quiet_worker`). ``prefer`` ("threads") is joblib's hint where no
    backend is configured. joblib is imported only then (0.2 s: not on an all-from-cache
    run).

    ``start_here``, for a caller whose process already holds what the calls need (the
    sweep's parent loads the kernel): with the default ``n_jobs`` on local processes
    (:func:`starts_here`) the calls begin here, one after another, timed; the rest go to
    the workers as soon as they would save more than the workers cost to start
    (:func:`worth_a_pool`), so a small run never waits for a pool and a large one loses
    about half of one call. (A caller whose process does not load the kernel, as
    optimize's does not, would lose that load, about 0.5 s, on every large run.) The
    numbers are the same either way (each call is computed alone, wherever it runs)."""
    calls = iter(calls)
    if run_in_process(n_jobs, n_tasks):
        for args in calls:
            yield func(*args)
        return
    if start_here and starts_here(n_jobs, backend, prefer):
        workers, left, slowest = workers_for(n_jobs), n_tasks, 0.0
        for args in calls:
            start = time.perf_counter()
            value = func(*args)
            slowest = max(slowest, time.perf_counter() - start)
            left -= 1
            yield value
            if left > 0 and worth_a_pool(slowest, left, workers):
                break
        else:
            return
    from joblib import Parallel, delayed

    parent = os.getpid()
    chosen = watched_backend(backend, prefer, parent)
    if chosen is not None and not isinstance(chosen, str):  # loky's worker processes
        pool_state["started"] = True
    parallel = Parallel(n_jobs=n_jobs, backend=chosen,
                        return_as="generator_unordered", batch_size=1,
                        pre_dispatch="2*n_jobs", prefer=prefer)
    yield from parallel(delayed(_in_worker)(parent, func, *args) for args in calls)


def stop_local_pool() -> None:
    """Kill the idle workers of this process's local pool, if it started one: for a
    command that has written its results and is about to exit (loky's own exit joins each
    worker as it finalizes, about 0.5 s). Never raises."""
    if not pool_state["started"]:
        return
    pool_state["started"] = False
    with contextlib.suppress(Exception):
        from joblib.externals.loky import get_reusable_executor

        get_reusable_executor(reuse=True).shutdown(wait=True, kill_workers=True)


def watched_backend(backend: str | None, prefer: str | None, parent_pid: int):
    """The backend to hand to joblib: where the work would go to loky's worker processes,
    a loky backend whose workers run :func:`start_worker` as loky's initializer, so each
    watches the parent from the moment it exists, before (and whether or not) it gets a
    task; any other backend (threads, Dask) unchanged."""
    from joblib.parallel import get_active_backend
    from joblib._parallel_backends import LokyBackend

    if backend is None:
        active, _n_jobs = get_active_backend(prefer=prefer)
    elif backend == "loky":
        active = LokyBackend()
    else:
        return backend
    if type(active) is not LokyBackend:
        return backend

    class WatchedLoky(LokyBackend):
        def configure(self, n_jobs=1, parallel=None, **kwargs):
            kwargs.update(initializer=start_worker, initargs=(parent_pid,))
            return super().configure(n_jobs=n_jobs, parallel=parallel, **kwargs)

    return WatchedLoky(nesting_level=active.nesting_level,
                       inner_max_num_threads=active.inner_max_num_threads,
                       **getattr(active, "backend_kwargs", {}))


def start_worker(parent_pid: int) -> None:
    """loky's initializer, run first in every worker process it starts: the worker exits at
    once if its parent is already gone (killed while the worker was starting), else it
    watches the parent from here on (:func:`quiet_worker`)."""
    if os.getppid() != parent_pid:
        os._exit(1)
    quiet_worker(parent_pid)


def _in_worker(parent_pid: int, func, *args):
    """func(*args) on a worker, after :func:`quiet_worker` (a no-op in the parent)."""
    quiet_worker(parent_pid)
    return func(*args)


def chunk_mapper(n_jobs: int):
    """``map_chunks(func, calls)`` for the Monte Carlo: its chunks on ``n_jobs`` workers,
    threads unless a backend is configured (the compiled kernel releases the GIL, and
    threads start in no time; worker processes take seconds to import and load it)."""
    def map_chunks(func, calls):
        calls = list(calls)
        return as_finished(func, calls, n_jobs, len(calls), None, prefer="threads")
    return map_chunks


def resolve_backend(backend: str | None, scheduler: str | None) -> tuple[str, str | None]:
    """(backend, scheduler address or None) from the options and the environment.

    ``--scheduler`` alone implies ``dask``; ``--scheduler`` with another backend is an error;
    ``$SECURETRACK_SCHEDULER`` is used only by the dask backend.
    """
    if backend is not None:
        backend = backend.strip().lower()
        if backend not in BACKENDS:
            raise UserError(f"--backend {backend!r}: must be one of {', '.join(BACKENDS)}")
    if scheduler is not None and not scheduler.strip():
        raise UserError("--scheduler: empty address (e.g. tcp://host:8786)")
    if backend is None:
        backend = "dask" if scheduler is not None else "loky"
    if backend != "dask":
        if scheduler is not None:
            raise UserError(f"--scheduler is only used by --backend dask (not {backend})")
        return backend, None
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UserError("--backend dask needs dask.distributed, which is not installed: "
                        f"{INSTALL_HINT}") from None
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV, "").strip() or None
    return backend, scheduler


@contextlib.contextmanager
def session(backend: str | None, scheduler: str | None, n_jobs: int,
            log=None) -> Iterator[int]:
    """Run the body on the chosen backend; yields the ``n_jobs`` to pass to joblib."""
    default = backend is None and scheduler is None
    backend, scheduler = resolve_backend(backend, scheduler)
    quiet_resource_tracker()
    if backend == "loky" and default:  # joblib's default: nothing to configure, and a run
        yield n_jobs                   # served from the cache never imports joblib (0.2 s)
        return
    from joblib import parallel_config

    if backend != "dask":
        with parallel_config(backend=backend):
            yield n_jobs
        return
    with _dask_client(scheduler, n_jobs, log) as client:
        token = _REMOTE.set(True)
        try:
            with parallel_config(backend="dask", client=client):
                yield -1  # the cluster decides how many tasks run at once
        finally:
            _REMOTE.reset(token)


@contextlib.contextmanager
def _dask_client(scheduler: str | None, n_jobs: int, log):
    import distributed

    cluster = None
    if scheduler is None:
        n_workers = workers_for(n_jobs)
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                           processes=True, host="127.0.0.1",
                                           dashboard_address=None)
        address = cluster.scheduler_address
    else:
        address = scheduler
        try:  # before Client(): a half-built Client hangs 10 s in __del__ on a bad scheme
            from distributed.comm import parse_address
            from distributed.comm.registry import get_backend

            get_backend(parse_address(address)[0])
        except (ValueError, TypeError) as exc:
            raise UserError(f"--scheduler {address}: not a scheduler address ({exc}); "
                            "expected e.g. tcp://host:8786") from None
    try:
        try:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT,
                                        set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler {address}: cannot reach the Dask scheduler within "
                            f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}: {exc}); start it with "
                            "'dask scheduler' and check the address") from None
        except ValueError as exc:  # e.g. an unknown protocol
            raise UserError(f"--scheduler {address}: not a scheduler address ({exc}); "
                            "expected e.g. tcp://host:8786") from None
        try:
            check_workers(client, address)
            if log is not None:
                n = len(client.scheduler_info(n_workers=-1)["workers"])
                where = "local cluster " if cluster is not None else "scheduler "
                log(f"dask: {where}{address}, {n} worker{'s' if n != 1 else ''}")
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def worker_version() -> str:
    """The securetrack version this process imports (run on every worker)."""
    from ..version import __version__

    return __version__


def check_workers(client, address: str) -> None:
    """Wait for a worker; refuse workers that cannot import securetrack or run another version."""
    from .. import version

    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
    except (OSError, TimeoutError):
        raise UserError(f"--scheduler {address}: no Dask worker connected within "
                        f"{WORKER_TIMEOUT:g} s; start some with 'dask worker {address}'") from None
    versions = client.run(worker_version, on_error="return")
    info = client.scheduler_info(n_workers=-1).get("workers", {})
    bad = []
    for worker, theirs in sorted(versions.items()):
        name = info.get(worker, {}).get("name")
        label = worker if name in (None, worker) else f"{worker} ({name})"
        if isinstance(theirs, BaseException):
            bad.append(f"{label}: cannot import securetrack ({theirs})")
        elif theirs != version.__version__:
            bad.append(f"{label}: securetrack {theirs}")
    if bad:
        raise UserError(f"--scheduler {address}: {len(bad)} of {len(versions)} workers do not "
                        f"run this securetrack {version.__version__}: {'; '.join(bad)}; "
                        f"install securetrack {version.__version__} on every worker")


def quiet_worker(parent_pid: int) -> None:
    """In a worker process, ignore SIGINT: Ctrl-C is the parent's to handle (it stops the
    workers), so a worker prints no KeyboardInterrupt traceback of its own. A worker that
    crashes prints no faulthandler dump either (loky enables it): the parent reports the
    death in one line. A worker whose parent dies exits (see :func:`_watch_parent`)."""
    import faulthandler
    import signal

    if os.getpid() == parent_pid:
        return
    faulthandler.disable()
    _watch_parent(parent_pid)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread (threading backend, Dask worker threads)
        pass


# --------------------------------------------------------------------------- dying helpers


class WorkerDied(UserError):
    """A worker process died (killed, e.g. by the out-of-memory killer, or crashed): one
    line, exit 3; finished slices are in the cache, a rerun resumes."""

    exit_code = 3


def is_worker_death(exc: BaseException) -> bool:
    """Whether ``exc`` says a worker process died under the running task: loky's
    TerminatedWorkerError / BrokenProcessPool (any BrokenExecutor) or Dask's KilledWorker."""
    from concurrent.futures import BrokenExecutor

    if isinstance(exc, BrokenExecutor):
        return True
    return type(exc).__name__ == "KilledWorker"


def death_detail(exc: BaseException) -> str:
    """'SIGKILL(-9)'-style exit codes from loky's message, else the exception's name."""
    match = re.search(r"exit codes of the workers are \{([^}]*)\}", str(exc))
    if match:
        return f"exit code {match.group(1)}"
    return type(exc).__name__


_QUIET = {"done": False}


def quiet_resource_tracker() -> None:
    """Keep the resource trackers of loky and multiprocessing off our stderr.

    A resource tracker is a helper process the parent starts for the workers' semaphores
    and shared-memory folders. When it dies (killed with the sweep's helpers, OOM), loky
    starts a new one, which then prints a KeyError traceback for every resource it never
    saw, and the parent warns "process died unexpectedly": 47 lines for one kill, none of
    them the user's business (the sweep itself is unaffected). The tracker's command line
    gets its stderr pointed at /dev/null, and the parent's warning is ignored.
    """
    if _QUIET["done"]:
        return
    _QUIET["done"] = True
    import multiprocessing.util as mp_util

    spawn = mp_util.spawnv_passfds

    def spawnv_passfds(path, args, passfds):
        args = list(args)
        if args and "resource_tracker import main" in str(args[-1]):
            args[-1] = ("import os; os.dup2(os.open(os.devnull, os.O_WRONLY), 2); "
                        + str(args[-1]))
        return spawn(path, args, passfds)

    mp_util.spawnv_passfds = spawnv_passfds
    warnings.filterwarnings("ignore", message="resource_tracker: process died unexpectedly")
    # joblib, when a run stops on an error (a dead worker, a full disk): the error is the line
    warnings.filterwarnings("ignore", message=r"\d+ tasks which were still being processed")


#: Seconds between two looks of a worker's watchdog at its parent.
WATCHDOG_PERIOD = 0.5
_WATCHDOG = {"pid": None}


def _watch_parent(parent_pid: int) -> None:
    """Start (once per process) a daemon thread that ends this worker as soon as its parent
    is gone, whatever killed the parent (kill -9, OOM killer): loky's own workers would
    otherwise finish their task, then wait for more work until loky's idle timeout (seen:
    two workers of a killed sweep alive 20 minutes later, 190 MB each). Started by loky's
    initializer (:func:`start_worker`) in each loky worker it starts, and again by the first task
    (a no-op then). Only for a direct child of the parent: a Dask worker (child of a
    nanny, or on another host) is left to Dask."""
    import threading
    import time

    if _WATCHDOG["pid"] == os.getpid() or os.getppid() != parent_pid:
        return
    _WATCHDOG["pid"] = os.getpid()

    def watch() -> None:
        while os.getppid() == parent_pid:  # re-parented (to init or a subreaper) once it dies
            time.sleep(WATCHDOG_PERIOD)
        os._exit(1)

    threading.Thread(target=watch, name="securetrack-parent-watchdog", daemon=True).start()
