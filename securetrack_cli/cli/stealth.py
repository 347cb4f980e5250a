"""``securetrack stealth``: the clairvoyant stealthy reach of given policies (and the
trade-off with J_est over a (p, q) grid), to HDF5 (``/stealth``)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..workflows import parallel
from . import options
from .console import (NOTHING_WRITTEN, interruptible, load, log, notice, out, output_path,
                      progress_bar, save_result, slice_cache)


@interruptible(NOTHING_WRITTEN)
def stealth(
    config: Optional[Path] = options.config("Scenario YAML with simulation.spoof (the spoofed sensor and rows) and simulation.detector (the chi2 test)."),
    policy: Optional[List[str]] = options.policy("As simulate's --policy but adaptive (repeatable; default: optimal, S1 alone, S2 alone)."),
    level: Optional[float] = typer.Option(None, "--level", help="The per-step alarm probability the spoofer accepts, above detector.false_alarm (default: simulation.spoof.level)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Mode paths, simulate's runs (default: the scenario's `simulation.runs`)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed (default: the scenario's `simulation.seed`)."),
    alpha: Optional[float] = options.alpha(),
    wait: Optional[int] = options.wait(),
    frontier: bool = typer.Option(False, "--frontier", help="Also the trade-off over a (p, q) grid: J_est against the steady reach and its Pareto frontier."),
    reach_limit: Optional[float] = typer.Option(None, "--reach-limit", help="With --frontier: pick the grid policy of least J_est whose steady reach is at most this [m] (else the least reach)."),
    output: Optional[Path] = options.output("results/<name>-stealth.h5"),
    cache_dir: Optional[Path] = options.cache_dir("Cache of the reach and of the sweep slice for 'optimal'"),
    no_cache: bool = options.no_cache(),
    jobs: int = options.jobs(),
    quiet: bool = options.quiet(),
) -> None:
    """The largest deviation a spoofer causes while alarming at most --level per step."""
    from ..bound.kernels.compile import ensure_compiled
    from ..bound.solve import ready
    from ..simulation.montecarlo import SIMULATION
    from ..store.common import begin_run, prepare_output
    from ..workflows.options import check_jobs
    from ..workflows.simulate import DEFAULT_POLICIES, settings
    from ..workflows.stealth import plan_stealth, run_stealth
    from .text import stealth_lines

    begin_run()
    n_jobs = check_jobs(jobs, flags=True)
    scenario = settings(load(config), alpha=alpha, wait=wait, runs=runs, seed=seed,
                        flags=True)
    plan = plan_stealth(scenario, policy or DEFAULT_POLICIES, level=level, frontier=frontier,
                        reach_limit=reach_limit, flags=True)
    path = output_path(output, scenario.name, "-stealth")
    prepare_output(path)
    ready(scenario.system(), notice)
    ensure_compiled(SIMULATION, notice)   # the mode paths are simulate's
    bar, update = progress_bar(quiet, "stealth", unit="tasks")
    with parallel.session(None, None, n_jobs, log=log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            data = run_stealth(plan, cache=slice_cache(no_cache, cache_dir), n_jobs=n_jobs,
                               progress=update, log=lambda line: out.print(line, markup=False))
        finally:
            if bar is not None:
                bar.stop()
    save_result(data, path)
    for line in stealth_lines(data):
        out.print(line, markup=False)
    out.print(f"wrote {path}", markup=False)
