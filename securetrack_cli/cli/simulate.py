"""``securetrack simulate``: Monte Carlo closed-loop tracking under jamming, to HDF5."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..errors import UserError
from ..workflows import parallel
from .console import (
    BACKEND_HELP,
    SCHEDULER_HELP,
    check_jobs,
    choices,
    input_path,
    load,
    log,
    notice,
    out,
    output_path,
    progress_bar,
    slice_cache,
)


def _check_simulable(scenario, plant: Optional[str]) -> None:
    """One-line usage errors a general scenario can meet in simulate, before any work:
    no LQR for (A, B, Q, R), --plant nonlinear on a generic plant."""
    from ..simulation.inputs import SimulationInputs
    from ..simulation.tracker import Tracker

    try:
        inputs = SimulationInputs.from_scenario(scenario)
        Tracker.build(inputs)   # the LQR of eq. (9) must exist
    except ValueError as exc:   # (numpy's LinAlgError is a ValueError)
        raise UserError(f"{scenario.name}: cannot simulate this scenario: {exc}") from None
    if (plant or scenario.simulation.plant) == "nonlinear" and inputs.params is None:
        raise UserError("--plant nonlinear: the nonlinear dynamics (eqs. 25-26) exist only for "
                        "the quadrotor; this scenario's `plant` is a linear model "
                        "(use --plant linear)")


def _ensure_solver(scenario) -> None:
    """Compile (or load) the bound kernel the scenario needs, with one line on stderr
    first if it must be compiled (the first run after an install)."""
    from ..bound.solve import prepare

    prepare(scenario.system(), notice)


def simulate(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the paper's)."),
    policy: Optional[List[str]] = typer.Option(None, "--policy", autocompletion=choices("optimal", "gps", "camera", "periodic", "adaptive", "robust"), help="optimal | gps | camera | periodic | adaptive | robust | p=0.3,q=0.7 | P=[[...],...] (an N x N switching matrix; repeatable; default: optimal, gps, camera, or optimal alone for more than two sensors)."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Attack probability in [0, 1] (default: simulation.alpha, 0.2; with simulation.attack_schedule: the design alpha of the fixed policies, default the schedule's time average)."),
    wait: Optional[int] = typer.Option(None, "--wait", help="Camera wait D >= 0 [steps] (default: simulation.wait, 0)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Monte Carlo runs (default: simulation.runs)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed (default: simulation.seed)."),
    sweep_file: Optional[Path] = typer.Option(None, "--sweep", help="Sweep file to take (p*, q*) from."),
    plant: Optional[str] = typer.Option(None, "--plant", autocompletion=choices("linear", "nonlinear"), help="linear | nonlinear (default: simulation.plant)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Sweep cache for 'optimal' without --sweep."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-simulate.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP),
    robust_interval: Optional[str] = typer.Option(None, "--robust", metavar="LOW:HIGH", help="Interval of alpha for --policy robust (default: simulation.robust)."),
    optimize_file: Optional[Path] = typer.Option(None, "--optimize", help="Optimize file whose optimum P* (at this alpha and D) is --policy optimal (same physics); any number of sensors."),
) -> None:
    """Monte Carlo closed-loop LQG tracking of the circle under GPS denial of service."""
    from .. import api
    from ..store.common import begin_run, prepare_output, probe_readable

    if robust_interval is not None:
        from ..workflows import defences

        defences.parse_interval(robust_interval)  # a bad option fails now
    begin_run()
    if alpha is not None and not 0.0 <= alpha <= 1.0:
        raise UserError(f"--alpha {alpha:g}: must be in [0, 1]")
    if wait is not None and wait < 0:
        raise UserError(f"--wait {wait}: the camera wait D must be >= 0")
    if runs is not None and runs <= 0:
        raise UserError(f"--runs {runs}: must be positive")
    if seed is not None and seed < 0:
        raise UserError(f"--seed {seed}: must be a non-negative integer")
    if plant is not None and plant not in ("linear", "nonlinear"):
        raise UserError(f"--plant {plant!r}: must be linear or nonlinear")
    n_jobs = check_jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    scenario = load(config)
    path = output_path(output, scenario.name, "-simulate")
    prepare_output(path)  # a bad -o fails now, not after the Monte Carlo
    _check_simulable(scenario, plant)
    if sweep_file is not None:
        sweep_file = input_path(sweep_file)
        probe_readable(sweep_file)  # a file that crashes libhdf5 is one line, not a segfault
    _ensure_solver(scenario)  # the bound (J_bound, optimal) needs it: say so if it compiles
    bar, update = progress_bar(quiet, "simulate", unit="runs")
    # threads by default: the compiled Monte Carlo kernel releases the GIL, and threads
    # need no worker start-up (processes: --backend loky)
    sim_backend = backend if (backend is not None or scheduler is not None) else "threading"
    with parallel.session(sim_backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        try:  # the bar starts with the Monte Carlo, after the policies are resolved
            # alpha, wait, runs, seed, plant: None -> the scenario's simulation.* keys; the
            # values used are recorded in the file's config
            data = api.run_simulation(
                scenario, policies=policy or api.DEFAULT_POLICIES, alpha=alpha, wait=wait,
                runs=runs, seed=seed, plant=plant,
                sweep=sweep_file,
                cache=slice_cache(False, cache_dir), n_jobs=n_jobs, progress=update,
                robust=robust_interval, log=lambda line: out.print(line, markup=False),
                optimize=input_path(optimize_file) if optimize_file is not None else None)
        finally:
            if bar is not None and bar.live.is_started:
                bar.stop()
    api.save(data, path)
    out.print(f"alpha = {data.alpha:g}, D = {data.wait}, {data.runs} runs x {data.steps} steps, "
              f"{data.plant} plant, seed {data.seed}", markup=False)
    schedule = scenario.simulation.attack_schedule
    if schedule:
        out.print("attack schedule: " + ", ".join(f"alpha {a:g} from {t:g} s" for t, a in schedule)
                  + f" (alpha = {data.alpha:g} is the fixed policies' design alpha)", markup=False)
    out.print(f"{'policy':<14} {'p':>5} {'q':>5} {'RMS [m]':>8} {'RMS>10s':>8} "
              f"{'cost (95% CI)':>26} {'tr(Pi) ss':>16} {'J_bound':>9}", markup=False)
    for row in api.summarize(data):
        lo, hi = row["cost_ci95"]
        out.print(f"{row['policy']:<14} {row['p']:>5.2f} {row['q']:>5.2f} "
                  f"{row['rms_error']:>8.3f} {row['rms_error_settled']:>8.3f} "
                  f"{row['cost_mean']:>9.2f} [{lo:>7.2f}, {hi:>7.2f}] "
                  f"{row['trace_cov_ss']:>9.3f}+-{row['trace_cov_ss_se']:<5.3f} "
                  f"{row['J_bound']:>9.3f}" + (f"  ({row['diverged_runs']} runs diverged)"
                                                if row["diverged_runs"] else ""), markup=False)
    if schedule:
        from ..workflows import defences

        out.print("mean tr(Pi) per schedule segment (from 10 s into it):", markup=False)
        for label, r in data.policies.items():
            segs = defences.segment_means(data.time, r["trace_cov"], schedule)
            out.print(f"  {label:<14} " + "  ".join(f"[{t0:g}, {t1:g}) s a={a:g}: {m:.3f}"
                                                    for t0, t1, a, m in segs), markup=False)
    out.print(f"wrote {path}", markup=False)
