"""``securetrack optimize``: the optimal policy past the grid, its certificate, the regime
boundaries and (``--robust``) the robust policies, to HDF5."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..workflows import parallel
from .console import (BACKEND_HELP, SCHEDULER_HELP, check_jobs, input_path, interruptible,
                      load, log, notice, out, output_path, progress_bar, recorded_scenario,
                      slice_cache)
from .text import optimize_lines, robust_block


@interruptible
def optimize(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the --sweep file's scenario, else the paper's Fig. 2)."),
    sweep_file: Optional[Path] = typer.Option(None, "--sweep", help="Sweep file whose p-q slices are the start grids (same physics; it must hold every (D, alpha))."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-optimize.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Cache directory (else $SECURETRACK_CACHE_DIR, else results/.cache)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Neither read nor write the cache."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar and no table of optima."),
    search: str = typer.Option("auto", "--search", metavar="auto|gradient|pattern", help="How each optimum is refined from its starts: gradient: projected quasi-Newton descent on the exact gradient of the bound (two sensors); pattern: pattern search (any number of sensors); auto: gradient where the derivatives are compiled (two sensors of the paper's structure), else pattern."),
    boundary_method: str = typer.Option("exact", "--boundaries", metavar="exact|bisection", help="How the regime boundaries are located: exact: roots of the derivative conditions or crossings of two local minima, to 1e-12, each certified by the class on both sides (a change it cannot certify, and every change of three or more sensors, is bisected); bisection: on the class, to 1e-6."),
    with_gradient: bool = typer.Option(False, "--gradient", help="Also write the exact derivatives of J at every optimum (/optimize/gradient; always with the gradient search or exact boundaries)."),
    robust_interval: Optional[str] = typer.Option(None, "--robust", metavar="LOW:HIGH", help="Also the robust policies for alpha known only to lie in [LOW, HIGH] (minimax regret and worst case, per D), written to /optimize/robust."),
) -> None:
    """The optimal policy at every (D, alpha) past the grid, its certificate and the regime boundaries."""
    from ..store.common import prepare_output, probe_readable
    from ..store.save import save
    from ..store.sweep import read_sweep
    from ..workflows import defences
    from ..workflows.optimize import (check_methods, check_optimize, optimize_data,
                                      run_optimize)

    sweep_data = None
    if sweep_file is not None:
        sweep_file = input_path(sweep_file)
        probe_readable(sweep_file)  # a file that crashes libhdf5 is one line, not a segfault
        sweep_data = read_sweep(sweep_file)
    if config is None and sweep_data is not None:
        scenario = recorded_scenario(sweep_data.info)
    else:
        scenario = load(config)
    path = output_path(output, scenario.name, "-optimize")
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    interval = None if robust_interval is None else defences.parse_interval(robust_interval)
    check_optimize(scenario, sweep_data, interval)  # what has no meaning: refused now
    check_methods(scenario, search, boundary_method)
    prepare_output(path)
    start = time.perf_counter()
    bar, update = progress_bar(quiet, "optimize", unit="tasks")
    with parallel.session(backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_optimize(scenario, sweep=sweep_data, cache=cache, n_jobs=n_jobs,
                                  progress=update, boundaries=boundary_method,
                                  gradient=True if with_gradient else None, search=search,
                                  notice=notice)
        finally:
            if bar is not None:
                bar.stop()
    data = optimize_data(scenario, result)
    robust = None
    if interval is not None:
        robust = defences.robust_data(scenario, *interval, sweep_data,
                                      log=lambda line: out.print(line, markup=False))
    save(data, path, robust)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in optimize_lines(data.wait, data.alpha, data.arrays, data.boundaries,
                                   data.regime_names):
            out.print(line)
        if robust is not None:  # the table show prints of /optimize/robust
            for line in robust_block(robust):
                out.print(line, markup=False)
    n_tasks = result.n_cached + result.n_computed
    source = ("all from cache" if result.n_computed == 0 else
              f"{result.n_computed} computed, {result.n_cached} from cache")
    out.print(f"wrote {path}  ({len(result.wait) * len(result.alpha)} slices and "
              f"{len(result.boundaries)} boundaries, {n_tasks} tasks: {source}; {elapsed:.1f} s)")
