"""``securetrack sweep``: the bound over the p-q grid for every (D, alpha), to HDF5."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import UserError
from ..workflows import parallel
from .console import (BACKEND_HELP, SCHEDULER_HELP, check_jobs, err, interruptible, load, log,
                      notice, out, output_path, progress_bar, slice_cache)
from .text import optima_table


@interruptible
def sweep(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the paper's Fig. 2)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    force: bool = typer.Option(False, "--force", help="Recompute every slice and refresh the cache."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Neither read nor write the cache."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Cache directory (else $SECURETRACK_CACHE_DIR, else results/.cache)."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar and no table of optima."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP),
    yes: bool = typer.Option(False, "--yes", help="Start a very large sweep (more than 1e8 points or four hours of work at the measured speed) without asking."),
) -> None:
    """Evaluate the bound J_est(p, q) over the p-q grid for every (D, alpha); write HDF5."""
    from ..store.common import begin_run, prepare_output
    from ..store.save import save
    from ..workflows.sweep import check_sweep, run_sweep, sweep_data

    begin_run()
    scenario = load(config)
    check_sweep(scenario)  # a scenario the p-q sweep has no meaning for: refused now
    path = output_path(output, scenario.name)
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    prepare_output(path)  # a bad -o fails now, not after the whole sweep
    _confirm_size(scenario, cache, force, n_jobs, yes, quiet)
    start = time.perf_counter()
    bar, update = progress_bar(quiet, "sweep")
    with parallel.session(backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_sweep(scenario, cache=cache, n_jobs=n_jobs, force=force, progress=update,
                               log=log(quiet), notice=notice)
        finally:
            if bar is not None:
                bar.stop()
    save(sweep_data(scenario, result), path)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in optima_table(result.wait, result.alpha, result.p_star, result.q_star,
                                  result.J_star):
            out.print(line)
    source = ("all from cache" if result.n_computed == 0 else
              f"{result.n_computed} computed, {result.n_cached} from cache")
    if result.worker_deaths:
        source += (f"; {result.worker_deaths} worker process"
                   f"{'es' if result.worker_deaths > 1 else ''} died, "
                   "their slices were computed again")
    out.print(f"wrote {path}  ({result.J.size} points in "
              f"{len(result.wait) * len(result.alpha)} slices: {source}; {elapsed:.1f} s)")


def _confirm_size(scenario, cache, force: bool, n_jobs: int, yes: bool, quiet: bool) -> None:
    """Say up front how long a very large sweep, or one of slow points, would take (at the
    measured speed); a large one starts only with --yes or a 'y' at the terminal."""
    from ..workflows import sweep as sw

    points = sw.points_to_compute(scenario, cache, force)
    if not points or not sw.needs_estimate(scenario, points):
        return
    workers = n_jobs if n_jobs > 0 else (os.cpu_count() or 1)
    est = sw.estimate_sweep(scenario, points, workers)
    if est.slow_points:
        err.print(f"note: one point of this scenario takes about {est.seconds_per_point:.2g} s "
                  "(the cost grows with the state dimension of its largest independent block "
                  "and the number of sensor modes)")
    if not est.large:
        return
    what = f"this sweep is large: {est.describe()}"
    if yes:
        if not quiet:
            err.print(what)
        return
    if not sys.stdin.isatty():
        raise UserError(f"{what}; not started: pass --yes to run it (or shrink the grid)")
    err.print(f"{what}. Start it? [y/N] ", end="")
    answer = sys.stdin.readline().strip().lower()
    if answer not in ("y", "yes"):
        raise UserError("not started (answer was not 'y'); pass --yes to run it without asking")
