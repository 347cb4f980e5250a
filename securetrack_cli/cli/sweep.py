"""``securetrack sweep``: the bound over the p-q grid for every (D, alpha), to HDF5."""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import UserError
from ..workflows import parallel
from . import options
from .console import (cache_words, err, interruptible, load, log, notice, out, output_path,
                      run_tracked, save_result, slice_cache)
from .text import optima_table


@interruptible()
def sweep(
    config: Optional[Path] = options.config(),
    output: Optional[Path] = options.output("results/<name>.h5"),
    jobs: int = options.jobs(),
    force: bool = typer.Option(False, "--force", help="Recompute every slice and refresh the cache."),
    no_cache: bool = options.no_cache(),
    cache_dir: Optional[Path] = options.cache_dir(),
    quiet: bool = options.quiet("No progress bar and no table of optima."),
    backend: Optional[str] = options.backend(),
    scheduler: Optional[str] = options.scheduler(),
    yes: bool = typer.Option(False, "--yes", help="Start a very large sweep (more than 1e8 points or four hours of work at the measured speed) without asking."),
) -> None:
    """Evaluate the bound J_est(p, q) over the p-q grid for every (D, alpha); write HDF5."""
    from ..store.common import begin_run, prepare_output
    from ..workflows.options import check_jobs
    from ..workflows.sweep import check_sweep, run_sweep

    begin_run()
    scenario = load(config)
    check_sweep(scenario)  # a scenario the p-q sweep has no meaning for: refused now
    path = output_path(output, scenario.name)
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs, flags=True)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    prepare_output(path)  # a bad -o fails now, not after the whole sweep
    _confirm_size(scenario, cache, force, n_jobs, yes, quiet)
    start = time.perf_counter()
    data, tally = run_tracked(
        "sweep", "slices", quiet, backend, scheduler, n_jobs,
        lambda n_jobs, tally: run_sweep(scenario, cache=cache, n_jobs=n_jobs, force=force,
                                        progress=tally, log=log(quiet), notice=notice))
    save_result(data, path)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in optima_table(data.wait, data.alpha, data.p_star, data.q_star, data.J_star):
            out.print(line)
    source = cache_words(tally)
    if tally.worker_deaths:
        source += (f"; {tally.worker_deaths} worker process"
                   f"{'es' if tally.worker_deaths > 1 else ''} died, "
                   "their slices were computed again")
    out.print(f"wrote {path}  ({data.J.size} points in "
              f"{len(data.wait) * len(data.alpha)} slices: {source}; {elapsed:.1f} s)")


def _confirm_size(scenario, cache, force: bool, n_jobs: int, yes: bool, quiet: bool) -> None:
    """Say up front how long a very large sweep, or one of slow points, would take (at the
    measured speed); a large one starts only with --yes or a 'y' at the terminal."""
    from ..workflows import sweep as sw

    points = sw.points_to_compute(scenario, cache, force)
    if not points or not sw.needs_estimate(scenario, points):
        return
    workers = parallel.workers_for(n_jobs)
    est = sw.estimate_sweep(scenario, points, workers, notice=notice)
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
