"""``securetrack study``: the optimal policy over a scenario's ``study`` section (its
parameters over their values), the regime maps and the break-even values, to HDF5."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..workflows import parallel
from . import options
from .console import (cache_words, interruptible, load, notice, out, output_path,
                      run_tracked, save_result, slice_cache)
from .text import study_lines


@interruptible()
def study(
    config: Optional[Path] = options.config("Scenario YAML with a study section (study: {PATH: VALUES})."),
    output: Optional[Path] = options.output("results/<name>-study.h5"),
    paired: bool = typer.Option(False, "--zip", help="Pair the parameters' i-th values (lists of equal length) instead of taking their product."),
    simulate: Optional[int] = typer.Option(None, "--simulate", metavar="RUNS", help="Also fly the optimal policy RUNS times at every point (at simulation.alpha and simulation.wait, the same seeds at every point): tracking error and mean tr(Pi) beside J_bound."),
    sweep: bool = typer.Option(False, "--sweep", help="The whole p-q sweep of every point (two selectable sensors; the sweep's cache), its cube written to /study/J, the optima the grid's (eq. 24) instead of optimize's."),
    jobs: int = options.jobs(),
    backend: Optional[str] = options.backend(),
    scheduler: Optional[str] = options.scheduler(),
    cache_dir: Optional[Path] = options.cache_dir(),
    no_cache: bool = options.no_cache(),
    quiet: bool = options.quiet("No progress bar and no table."),
    search: str = typer.Option("auto", "--search", metavar="auto|gradient|pattern", help="How each optimum is refined (as optimize --search)."),
    boundary_method: str = typer.Option("exact", "--boundaries", metavar="exact|bisection", help="How the regime boundaries in alpha are located (as optimize --boundaries)."),
) -> None:
    """The optimal policy at every (D, alpha) of every study point, its regimes and the break-even values of each parameter."""
    from ..store.common import prepare_output
    from ..workflows.options import check_jobs
    from ..workflows.study import plan_study, run_study

    scenario = load(config)
    path = output_path(output, scenario.name, "-study")
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs, flags=True)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    # every point built and checked, what has no meaning refused: before any work
    plan = plan_study(scenario, paired, search, boundary_method, simulate, flags=True,
                      source=str(config) if config is not None else None, sweep=sweep)
    prepare_output(path)
    start = time.perf_counter()
    data, tally = run_tracked(
        "study", "tasks", quiet, backend, scheduler, n_jobs,
        lambda n_jobs, tally: run_study(plan, cache=cache, n_jobs=n_jobs, progress=tally,
                                        notice=notice))
    save_result(data, path)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in study_lines(data):
            out.print(line, markup=False)
    source = cache_words(tally)
    out.print(f"wrote {path}  ({len(plan.points)} points, {len(data.break_even['value'])} "
              f"break-even values, {tally.total} tasks: {source}; {elapsed:.1f} s)")
