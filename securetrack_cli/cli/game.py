"""``securetrack game``: the game between the policy and a strategic jammer, to HDF5
(``/game``)."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..workflows import parallel
from . import options
from .console import (cache_words, interruptible, load, notice, out, output_path,
                      run_tracked, save_result, slice_cache)
from .text import game_lines


@interruptible()
def game(
    config: Optional[Path] = options.config("Scenario YAML with attack.strategic (default: the paper's Fig. 2)."),
    budget: Optional[str] = typer.Option(None, "--budget", metavar="B|LOW:HIGH:STEP", help="The jammer's budget, the largest share of steps it may jam (in [0, 1]), or a budget sweep LOW:HIGH:STEP; replaces attack.strategic.budget (the family is then the scenario's, else bernoulli)."),
    output: Optional[Path] = options.output("results/<name>-game.h5"),
    jobs: int = options.jobs(),
    backend: Optional[str] = options.backend(),
    scheduler: Optional[str] = options.scheduler(),
    cache_dir: Optional[Path] = options.cache_dir(),
    no_cache: bool = options.no_cache(),
    quiet: bool = options.quiet("No progress bar and no table."),
) -> None:
    """The policy against a strategic jammer: V_lead, V_follow, the saddle point, the best responses."""
    from ..store.common import prepare_output
    from ..workflows.game import plan_game, run_game
    from ..workflows.options import check_jobs

    scenario = load(config)
    # what has no meaning for the scenario is refused now, before any work
    plan = plan_game(scenario, budget, flags=True)
    path = output_path(output, scenario.name, "-game")
    cache = slice_cache(no_cache, cache_dir)
    n_jobs = check_jobs(jobs, flags=True)
    parallel.resolve_backend(backend, scheduler)
    prepare_output(path)
    start = time.perf_counter()
    data, tally = run_tracked(
        "game", "games", quiet, backend, scheduler, n_jobs,
        lambda n_jobs, tally: run_game(plan, cache=cache, n_jobs=n_jobs, progress=tally,
                                       notice=notice))
    save_result(data, path)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in game_lines(data):
            out.print(line, markup=False)
    source = cache_words(tally)
    out.print(f"wrote {path}  ({tally.total} games: {source}; {elapsed:.1f} s)",
              markup=False)
