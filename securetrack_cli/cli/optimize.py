"""``securetrack optimize``: the optimal policy past the grid, its certificate, the regime
boundaries and (``--robust``) the robust policies, to HDF5."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import UserError
from ..workflows import parallel
from .console import (
    BACKEND_HELP,
    SCHEDULER_HELP,
    check_jobs,
    interruptible,
    load,
    log,
    out,
    output_path,
    progress_bar,
    recorded_scenario,
    slice_cache,
)
from .text import optimize_lines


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
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    robust_interval: Optional[str] = typer.Option(None, "--robust", metavar="LOW:HIGH", help="Also the robust policies for alpha known only to lie in [LOW, HIGH] (minimax regret and worst case, per D; issue 13), written to /optimize/robust."),
) -> None:
    """The optimal policy at every (D, alpha) past the grid, its certificate and the regime boundaries."""
    from ..policy.regimes import regime_names
    from ..store.common import Provenance, atomic_h5, prepare_output
    from ..store.optimize import write_optimize
    from ..store.sweep import read_sweep
    from ..workflows.optimize import result_arrays, result_attrs, run_optimize

    sweep_data = read_sweep(sweep_file) if sweep_file is not None else None
    if config is None and sweep_data is not None:
        scenario = recorded_scenario(sweep_data.info)
    else:
        scenario = load(config)
    path = output_path(output, scenario.name, "-optimize")
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    interval = None
    if robust_interval is not None:
        from ..workflows import defences

        interval = defences.parse_interval(robust_interval)  # a bad option fails now
        if scenario.system().n_selectable != 2:
            raise UserError("--robust: robust policies are computed for two selectable "
                            "sensors (p, q) only")
    prepare_output(path)
    start = time.perf_counter()
    bar, update = progress_bar(quiet, "optimize")
    with parallel.session(backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_optimize(scenario, sweep=sweep_data, cache=cache, n_jobs=n_jobs,
                                  progress=update)
        finally:
            if bar is not None:
                bar.stop()
    arrays, bounds, samples = result_arrays(result)
    names = regime_names(result.n_sensors)
    robust_result = None
    if interval is not None:  # J*(alpha) from this optimiser, at any alpha of the interval
        from ..policy.search import optimise_slice
        from ..workflows.optimize import evaluator_for

        ev = evaluator_for(scenario)

        def optimum_for(d, j):
            def at(a):
                o = optimise_slice(ev.at(d, a), 2)
                return float(o.x[0]), float(o.x[1]), float(o.J)
            return at

        robust_result = defences.compute_robust(
            scenario, *interval, sweep_data, log=lambda line: out.print(line, markup=False),
            optimum_for=None if sweep_data is not None else optimum_for)
    prov = Provenance(scenario.to_yaml(), scenario.config_sha256(), scenario.physics_sha256())
    with atomic_h5(path, prov) as f:
        write_optimize(f, result.wait, result.alpha, arrays, bounds, names,
                       result_attrs(result, scenario), samples)
        if robust_result is not None:
            from ..store.robust import write_robust

            write_robust(f, robust_result["wait"], interval[0], interval[1],
                         robust_result["robust"], robust_result["worst_case"],
                         robust_result["curves"])
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in optimize_lines(result.wait, result.alpha, arrays, bounds, names):
            out.print(line)
    n_tasks = result.n_cached + result.n_computed
    source = ("all from cache" if result.n_computed == 0 else
              f"{result.n_computed} computed, {result.n_cached} from cache")
    out.print(f"wrote {path}  ({len(result.wait) * len(result.alpha)} slices and "
              f"{len(result.boundaries)} boundaries, {n_tasks} tasks: {source}; {elapsed:.1f} s)")
