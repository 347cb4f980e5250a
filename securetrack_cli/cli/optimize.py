"""``securetrack optimize``: the optimal policy past the grid, its certificate, the regime
boundaries and (``--robust``) the robust policies, to HDF5."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..workflows import parallel
from . import options
from .console import (cache_words, input_path, interruptible, load, notice, out,
                      output_path, recorded_scenario, run_tracked, save_result, slice_cache)
from .text import optimize_lines, reach_limited_lines, robust_block


@interruptible()
def optimize(
    config: Optional[Path] = options.config("Scenario YAML (default: the --sweep file's scenario, else the paper's Fig. 2)."),
    sweep_file: Optional[Path] = options.sweep_file("Sweep file whose p-q slices are the start grids (same physics; it must hold every (D, alpha))."),
    output: Optional[Path] = options.output("results/<name>-optimize.h5"),
    jobs: int = options.jobs(),
    backend: Optional[str] = options.backend(),
    scheduler: Optional[str] = options.scheduler(),
    cache_dir: Optional[Path] = options.cache_dir(),
    no_cache: bool = options.no_cache(),
    quiet: bool = options.quiet("No progress bar and no table of optima."),
    search: str = typer.Option("auto", "--search", metavar="auto|gradient|pattern", help="How each optimum is refined from its starts: gradient: projected quasi-Newton descent on the exact gradient of the bound (any number of sensors: (p, q), or each row's simplex of the switching matrix); pattern: pattern search; auto: gradient where the derivatives are compiled (every scenario shipped), else pattern."),
    boundary_method: str = typer.Option("exact", "--boundaries", metavar="exact|bisection", help="How the regime boundaries are located: exact: roots of the derivative conditions or crossings of two local minima, to 1e-12, each certified by the regime on both sides (a change it cannot certify, and every change of three or more sensors, is bisected); bisection: on the regime, to 1e-6."),
    with_gradient: bool = typer.Option(False, "--gradient", help="Also write the exact derivatives of J at every optimum (/optimize/gradient; always with the gradient search or exact boundaries)."),
    robust_interval: Optional[str] = options.robust("Also the robust policies for alpha known only to lie in [LOW, HIGH] (minimax regret and worst case, per D), written to /optimize/robust."),
    reach_limit: Optional[float] = typer.Option(None, "--reach-limit", metavar="R", help="Also, per (D, alpha), the policy of least J_est whose clairvoyant stealthy steady reach is at most R [m] (else the least reach), among P* and the (p, q) grid of stealth --frontier (three or more sensors: P* moved toward each sensor alone by 0.25, 0.5, 0.75, 1), against the scenario's simulation.spoof (with its level) and simulation.detector, on simulation.runs runs of simulation.duration; written to /optimize/reach_limited. Policies are tried in increasing J and a policy's runs stop once their mean exceeds R; each reach costs about 0.15 s CPU per 25 runs of 60 s, cached."),
) -> None:
    """The optimal policy at every (D, alpha) past the grid, its certificate and the regime boundaries."""
    from ..store.common import prepare_output, probe_readable
    from ..store.files import read_sweep
    from ..workflows.optimize import plan_optimize
    from ..workflows.reach_limit import plan_reach_limit
    from ..workflows.options import check_jobs, parse_interval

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
    n_jobs = check_jobs(jobs, flags=True)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    interval = None if robust_interval is None else parse_interval(robust_interval)
    # what has no meaning for the scenario is refused now, before any work
    plan = plan_optimize(scenario, sweep_data, interval, search, boundary_method,
                         True if with_gradient else None, flags=True)
    limit = None if reach_limit is None else plan_reach_limit(scenario, reach_limit, flags=True)
    prepare_output(path)
    start = time.perf_counter()
    data, tally = run_tracked(
        "optimize", "tasks", quiet, backend, scheduler, n_jobs,
        lambda n_jobs, tally: _optimize(plan, limit, cache=cache, n_jobs=n_jobs,
                                        progress=tally))
    save_result(data, path)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in optimize_lines(data):
            out.print(line)
        if data.robust is not None:  # the table show prints of /optimize/robust
            for line in robust_block(data.robust):
                out.print(line, markup=False)
        if data.reach_limited is not None:
            for line in reach_limited_lines(data):
                out.print(line, markup=False)
    source = cache_words(tally)
    out.print(f"wrote {path}  ({len(data.wait) * len(data.alpha)} slices and "
              f"{len(data.boundaries['alpha'])} boundaries, {tally.total} tasks: {source}; "
              f"{elapsed:.1f} s)")


def _optimize(plan, limit, *, cache, n_jobs: int, progress):
    """The optimize run of ``plan`` and, with a reach ``limit``, its reach-limited policies,
    on one progress tally."""
    from ..workflows.optimize import run_optimize
    from ..workflows.reach_limit import with_reach_limit

    log = lambda line: out.print(line, markup=False)  # noqa: E731
    data = run_optimize(plan, cache=cache, n_jobs=n_jobs, progress=progress, notice=notice,
                        log=log)
    return data if limit is None else with_reach_limit(data, limit, cache=cache,
                                                       n_jobs=n_jobs, progress=progress,
                                                       log=log)
