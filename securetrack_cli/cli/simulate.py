"""``securetrack simulate``: Monte Carlo closed-loop tracking under jamming, to HDF5."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..workflows import parallel
from . import options
from .console import (NOTHING_WRITTEN, choices, input_path, interruptible, load, log, notice,
                      out, output_path, progress_bar, save_result, slice_cache)


@interruptible(NOTHING_WRITTEN)
def simulate(
    config: Optional[Path] = options.config("Scenario YAML (default: the paper's)."),
    policy: Optional[List[str]] = options.policy("optimal | the name of S1 or S2 (that sensor alone; gps and camera also mean S1 and S2) | periodic | adaptive | robust | game (the leader policy of attack.strategic; every policy then flies against the jammer's best response to it) | p=0.3,q=0.7 | P=[[...],...] (an N x N switching matrix; repeatable; default: optimal, S1 alone, S2 alone)."),
    alpha: Optional[float] = options.alpha("Attack probability in [0, 1] (default: the scenario's `simulation.alpha`; with simulation.attack_schedule: the design alpha of the fixed policies, default the schedule's time average)."),
    wait: Optional[int] = options.wait("Wait D >= 0 [steps] of S2 (the camera) (default: the scenario's `simulation.wait`)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Monte Carlo runs (default: the scenario's `simulation.runs`)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed (default: the scenario's `simulation.seed`)."),
    sweep_file: Optional[Path] = options.sweep_file("Sweep file to take (p*, q*) from."),
    plant: Optional[str] = typer.Option(None, "--plant", autocompletion=choices("linear", "nonlinear"), help="linear | nonlinear (default: the scenario's `simulation.plant`)."),
    controller: Optional[str] = typer.Option(None, "--controller", autocompletion=choices("hover", "trajectory"), help="hover | trajectory (the time-varying LQR along the flatness nominal; --plant nonlinear only) (default: simulation.controller, hover)."),
    estimator: Optional[str] = typer.Option(None, "--estimator", autocompletion=choices("kf", "ekf"), help="kf | ekf (the extended Kalman filter; --plant nonlinear only) (default: simulation.estimator, kf)."),
    cache_dir: Optional[Path] = options.cache_dir("Sweep cache for 'optimal' without --sweep"),
    output: Optional[Path] = options.output("results/<name>-simulate.h5"),
    jobs: int = options.jobs(),
    quiet: bool = options.quiet(),
    backend: Optional[str] = options.backend(),
    scheduler: Optional[str] = options.scheduler(),
    robust_interval: Optional[str] = options.robust("Interval of alpha for --policy robust (default: the scenario's `simulation.robust`)."),
    optimize_file: Optional[Path] = options.optimize_file("Optimize file whose optimum P* (at this alpha and D) is --policy optimal (same physics); any number of sensors."),
) -> None:
    """Monte Carlo closed-loop LQG tracking of the circle while the jammer attacks."""
    from ..bound.kernels.compile import ensure_compiled
    from ..bound.solve import ready
    from ..simulation.montecarlo import INTEGRITY, SIMULATION, guarded_flight
    from ..simulation.spoof import Integrity
    from ..simulation.plant import RIGID_BODY, uses_rigid_body
    from ..store.common import begin_run, prepare_output, probe_readable
    from ..workflows.options import check_jobs
    from ..workflows.simulate import (DEFAULT_POLICIES, plan_simulation, run_simulation,
                                      settings)
    from .text import integrity_lines, simulate_lines

    begin_run()
    n_jobs = check_jobs(jobs, flags=True)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    # alpha, wait, runs, seed, plant, controller, estimator: None -> the scenario's
    # simulation.* keys; the values used are recorded in the file's config
    scenario = settings(load(config), alpha=alpha, wait=wait, runs=runs, seed=seed, plant=plant,
                        controller=controller, estimator=estimator, flags=True)
    path = output_path(output, scenario.name, "-simulate")
    prepare_output(path)  # a bad -o fails now, not after the Monte Carlo
    files = []
    for option in (sweep_file, optimize_file):
        files.append(None if option is None else input_path(option))
        if option is not None:
            probe_readable(files[-1])  # a file that crashes libhdf5: one line, no segfault
    if uses_rigid_body(scenario.simulation.plant, scenario.simulation.controller):
        ensure_compiled(RIGID_BODY, notice)   # before the trajectory tracker is built
    # every policy checked against the scenario, the inputs and the tracker built, once
    plan = plan_simulation(scenario, policy or DEFAULT_POLICIES, robust=robust_interval,
                           sweep=files[0], optimize=files[1], flags=True,
                           alpha_given=alpha is not None)
    ready(scenario.system(), notice)  # the bound (J_bound, optimal) needs its kernel
    ensure_compiled(SIMULATION, notice)
    sim = scenario.simulation
    if guarded_flight(Integrity.from_scenario(plan.scenario, plan.inputs), sim.plant,
                      sim.estimator, plan.tracker):
        ensure_compiled(INTEGRITY, notice)   # the integrity closed loop's kernel
    bar, update = progress_bar(quiet, "simulate", unit="runs")
    # threads by default: the compiled Monte Carlo kernel releases the GIL, and threads
    # need no worker start-up (processes: --backend loky)
    sim_backend = backend if (backend is not None or scheduler is not None) else "threading"
    with parallel.session(sim_backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        try:  # the bar starts with the Monte Carlo, after the policies are resolved
            data = run_simulation(plan, cache=slice_cache(False, cache_dir), n_jobs=n_jobs,
                                  progress=update,
                                  log=lambda line: out.print(line, markup=False))
        finally:
            if bar is not None and bar.live.is_started:
                bar.stop()
    save_result(data, path)
    sim = scenario.simulation
    for line in simulate_lines(data, sim.attack_schedule,
                                flight=(sim.controller, sim.estimator)):
        out.print(line, markup=False)
    for line in integrity_lines(data, scenario):
        out.print(line, markup=False)
    out.print(f"wrote {path}", markup=False)
