"""Command-line edge: parse, call, print, map errors to exit codes.

User errors (:class:`UserError`, bad options) exit 2 with one line on stderr; Ctrl-C
exits 130; anything unexpected prints one line asking to rerun with ``--debug`` (which
shows the traceback) and exits 1.
"""
from __future__ import annotations

import errno
import functools
import json
import os
import sys
import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn,
                           TextColumn, TimeElapsedColumn, TimeRemainingColumn)
from rich.text import Text

from ..workflows import parallel
from .. import __version__
from ..errors import UserError, missing_dependency

app = typer.Typer(add_completion=True, no_args_is_help=True, rich_markup_mode=None,
                  help="Optimal GPS/camera sensor selection for a UAV under GPS denial of "
                       "service (Katewa et al., eqs. 1-24).")
# soft_wrap: a long message stays ONE line (rich would otherwise wrap it at the terminal
# width, 80 columns when not a terminal); markup=False: brackets in paths or messages are
# printed, not eaten as rich markup.
err = Console(stderr=True, highlight=False, soft_wrap=True, markup=False)
out = Console(highlight=False, soft_wrap=True, markup=False)
_STATE = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"securetrack {__version__}")
        raise typer.Exit()


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks of unexpected errors."),
          version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    _STATE["debug"] = debug


# --------------------------------------------------------------------------- helpers


def _notice(message: str) -> None:
    """One line on stderr about something slow that is about to happen (even with -q)."""
    err.print(message)


class _Interrupted(Exception):
    """Ctrl-C inside a command, re-raised as an ordinary exception so that typer/click do
    not swallow it (newer typer turns KeyboardInterrupt into a silent exit 130)."""


def _interruptible(func):
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except KeyboardInterrupt:
            raise _Interrupted() from None
    return wrapper


class _RateColumn(ProgressColumn):
    def __init__(self, unit: str):
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:.2f} {self.unit}/s" if speed else f"-- {self.unit}/s",
                    style="cyan")


def _progress(quiet: bool, what: str, unit: str = "slices"):
    """A rich progress bar on stderr counting ``unit`` (sweep: slices, simulate: Monte Carlo
    runs); a no-op when quiet."""
    if quiet:
        return None, (lambda done, total: None)
    bar = Progress(TextColumn(f"[bold]{what}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn(unit), _RateColumn(unit), TimeElapsedColumn(), TextColumn("left"),
                   TimeRemainingColumn(), console=err, transient=False)
    task = bar.add_task(what, total=None)

    def update(done: int, total: int) -> None:
        bar.start()  # on the first call (a no-op after): nothing is drawn before the work
        bar.update(task, completed=done, total=total)

    return bar, update


def _load(config: Optional[Path]):
    from ..scenario.config import default_scenario, load_config

    return load_config(config) if config is not None else default_scenario()


#: Where sweep and simulate write without -o (results/<name>.h5).
RESULTS_DIR = Path("results")


def _output_path(option: Optional[Path], name: str, suffix: str = "") -> Path:
    if option is not None:
        return option
    if "/" in name or "\\" in name or name.startswith(".") or not name:
        raise UserError(f"name {name!r}: cannot be used as a file name (no path separators, "
                        "no leading dot); pass -o")
    return RESULTS_DIR / f"{name}{suffix}.h5"


def _input_path(file: Path) -> Path:
    """A result file to read. A bare name that is not in the current directory but is in
    results/ (where sweep and simulate write by default) means that file, so that
    ``securetrack sweep config.yaml`` (name: results) then ``securetrack plot results.h5``
    works as written; said on stderr. Anything else is taken as given."""
    if file.exists() or file.parent != Path(".") or file.is_absolute():
        return file
    alt = RESULTS_DIR / file
    if alt.is_file():
        err.print(f"{file}: not in the current directory; reading {alt}")
        return alt
    return file


def _cache(no_cache: bool, cache_dir: Optional[Path]):
    from ..store.common import SliceCache, resolve_cache_dir

    if no_cache:
        return None
    return SliceCache(resolve_cache_dir(cache_dir),
                      on_damaged=lambda msg: err.print(f"warning: {msg}"))


_BACKEND_HELP = ("Where the work runs: loky (local processes, the default), threading, or dask "
                 "(a Dask cluster: --scheduler, else $SECURETRACK_SCHEDULER, else a local one "
                 "with --jobs workers).")
_SCHEDULER_HELP = "Dask scheduler address, e.g. tcp://host:8786 (implies --backend dask)."


def _log(quiet: bool):
    return None if quiet else (lambda msg: err.print(msg))


def _jobs(jobs: int) -> int:
    if jobs == 0 or jobs < -1:
        raise UserError(f"--jobs {jobs}: must be a positive number of workers or -1 (all cores)")
    return jobs


def _optima_table(wait, alpha, p_star, q_star, j_star) -> list[str]:
    """Rows where the optimal policy changes along alpha (and the last), per D."""
    lines = [f"{'D':>3} {'alpha':>6} {'p*':>5} {'q*':>5} {'J*':>12}"]
    for i, d in enumerate(wait):
        prev = None
        for k, a in enumerate(alpha):
            pol = (p_star[i, k], q_star[i, k])
            if pol != prev or k == len(alpha) - 1:
                lines.append(f"{int(d):>3} {a:>6.3f} {p_star[i, k]:>5.2f} {q_star[i, k]:>5.2f} "
                             f"{j_star[i, k]:>12.6g}")
            prev = pol
    return lines


def _choices(*values: str):
    """Shell completion (--install-completion) of an option's fixed values."""
    def complete(incomplete: str) -> list[str]:
        return [v for v in values if v.startswith(incomplete)]
    return complete


# --------------------------------------------------------------------------- commands


@app.command()
@_interruptible
def sweep(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the paper's Fig. 2)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    force: bool = typer.Option(False, "--force", help="Recompute every slice and refresh the cache."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Neither read nor write the cache."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Cache directory (else $SECURETRACK_CACHE_DIR, else results/.cache)."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=_BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
    yes: bool = typer.Option(False, "--yes", help="Start a very large sweep (more than 1e8 points or four hours of work at the measured speed) without asking."),
) -> None:
    """Evaluate the bound J_est(p, q) over the p-q grid for every (D, alpha); write HDF5."""
    from ..store.common import Provenance, atomic_h5, begin_run, prepare_output, write_sweep
    from ..workflows.sweep import run_sweep

    begin_run()
    scenario = _load(config)
    path = _output_path(output, scenario.name)
    cache = _cache(no_cache, cache_dir)
    n_jobs = _jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    prepare_output(path)  # a bad -o fails now, not after the whole sweep
    _confirm_size(scenario, cache, force, n_jobs, yes, quiet)
    start = time.perf_counter()
    bar, update = _progress(quiet, "sweep")
    with parallel.session(backend, scheduler, n_jobs, log=_log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_sweep(scenario, cache=cache, n_jobs=n_jobs, force=force, progress=update,
                               log=_log(quiet), notice=_notice)
        finally:
            if bar is not None:
                bar.stop()
    prov = Provenance(scenario.to_yaml(), scenario.config_sha256(), scenario.physics_sha256())
    with atomic_h5(path, prov) as f:
        write_sweep(f, result.alpha, result.wait, result.p, result.q, result.J,
                    result.p_star, result.q_star, result.J_star, scenario.tol, scenario.max_iter)
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in _optima_table(result.wait, result.alpha, result.p_star, result.q_star,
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


def _check_simulable(scenario, plant: Optional[str]) -> None:
    """One-line usage errors a general scenario can meet in simulate, before any work:
    no LQR for (A, B, Q, R), --plant nonlinear on a generic plant."""
    from ..simulation.montecarlo import SimulationInputs, Tracker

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

    prepare(scenario.system(), _notice)


@app.command()
def simulate(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the paper's)."),
    policy: Optional[List[str]] = typer.Option(None, "--policy", autocompletion=_choices("optimal", "gps", "camera", "periodic", "adaptive", "robust"), help="optimal | gps | camera | periodic | adaptive | robust | p=0.3,q=0.7 | P=[[...],...] (an N x N switching matrix; repeatable; default: optimal, gps, camera, or optimal alone for more than two sensors)."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Attack probability in [0, 1] (default: simulation.alpha, 0.2; with simulation.attack_schedule: the design alpha of the fixed policies, default the schedule's time average)."),
    wait: Optional[int] = typer.Option(None, "--wait", help="Camera wait D >= 0 [steps] (default: simulation.wait, 0)."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Monte Carlo runs (default: simulation.runs)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed (default: simulation.seed)."),
    sweep_file: Optional[Path] = typer.Option(None, "--sweep", help="Sweep file to take (p*, q*) from."),
    plant: Optional[str] = typer.Option(None, "--plant", autocompletion=_choices("linear", "nonlinear"), help="linear | nonlinear (default: simulation.plant)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Sweep cache for 'optimal' without --sweep."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-simulate.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=_BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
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
    n_jobs = _jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    scenario = _load(config)
    path = _output_path(output, scenario.name, "-simulate")
    prepare_output(path)  # a bad -o fails now, not after the Monte Carlo
    _check_simulable(scenario, plant)
    if sweep_file is not None:
        sweep_file = _input_path(sweep_file)
        probe_readable(sweep_file)  # a file that crashes libhdf5 is one line, not a segfault
    _ensure_solver(scenario)  # the bound (J_bound, optimal) needs it: say so if it compiles
    bar, update = _progress(quiet, "simulate", unit="runs")
    # threads by default: the compiled Monte Carlo kernel releases the GIL, and threads
    # need no worker start-up (processes: --backend loky)
    sim_backend = backend if (backend is not None or scheduler is not None) else "threading"
    with parallel.session(sim_backend, scheduler, n_jobs, log=_log(quiet)) as n_jobs:
        try:  # the bar starts with the Monte Carlo, after the policies are resolved
            # alpha, wait, runs, seed, plant: None -> the scenario's simulation.* keys; the
            # values used are recorded in the file's config
            data = api.run_simulation(
                scenario, policies=policy or api.DEFAULT_POLICIES, alpha=alpha, wait=wait,
                runs=runs, seed=seed, plant=plant,
                sweep=sweep_file,
                cache=_cache(False, cache_dir), n_jobs=n_jobs, progress=update,
                robust=robust_interval, log=lambda line: out.print(line, markup=False),
                optimize=_input_path(optimize_file) if optimize_file is not None else None)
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


@app.command()
@_interruptible
def optimize(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the --sweep file's scenario, else the paper's Fig. 2)."),
    sweep_file: Optional[Path] = typer.Option(None, "--sweep", help="Sweep file whose p-q slices are the start grids (same physics; it must hold every (D, alpha))."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-optimize.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=_BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Cache directory (else $SECURETRACK_CACHE_DIR, else results/.cache)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Neither read nor write the cache."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    robust_interval: Optional[str] = typer.Option(None, "--robust", metavar="LOW:HIGH", help="Also the robust policies for alpha known only to lie in [LOW, HIGH] (minimax regret and worst case, per D; issue 13), written to /optimize/robust."),
) -> None:
    """The optimal policy at every (D, alpha) past the grid, its certificate and the regime boundaries."""
    from ..policy.regimes import regime_names
    from ..workflows.optimize import result_arrays, result_attrs, run_optimize
    from ..store.common import Provenance, atomic_h5, prepare_output, read_sweep, write_optimize

    sweep_data = read_sweep(sweep_file) if sweep_file is not None else None
    if config is None and sweep_data is not None:
        scenario = _recorded_scenario(sweep_data.info)
    else:
        scenario = _load(config)
    path = _output_path(output, scenario.name, "-optimize")
    cache = _cache(no_cache, cache_dir)
    n_jobs = _jobs(jobs)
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
    bar, update = _progress(quiet, "optimize")
    with parallel.session(backend, scheduler, n_jobs, log=_log(quiet)) as n_jobs:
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
            from ..store.common import write_robust

            write_robust(f, robust_result["wait"], interval[0], interval[1],
                         robust_result["robust"], robust_result["worst_case"],
                         robust_result["curves"])
    elapsed = time.perf_counter() - start
    if not quiet:
        for line in _optimize_lines(result.wait, result.alpha, arrays, bounds, names):
            out.print(line)
    n_tasks = result.n_cached + result.n_computed
    source = ("all from cache" if result.n_computed == 0 else
              f"{result.n_computed} computed, {result.n_cached} from cache")
    out.print(f"wrote {path}  ({len(result.wait) * len(result.alpha)} slices and "
              f"{len(result.boundaries)} boundaries, {n_tasks} tasks: {source}; {elapsed:.1f} s)")


def _recorded_scenario(info):
    """The scenario recorded in a result file's ``config`` attribute."""
    import yaml

    from ..scenario.config import parse_config

    try:
        data = yaml.safe_load(info.config_yaml)
    except yaml.YAMLError:
        raise UserError(f"{info.path}: damaged securetrack file (the 'config' attribute is "
                        "not valid YAML)") from None
    return parse_config(data, f"{info.path}: config attribute")


def _optimize_lines(wait, alpha, arrays, bounds, names) -> list[str]:
    """The optimum where its regime changes along alpha, the boundaries, the grid's gap."""
    from ..policy.box import constraint_name
    from ..workflows.optimize import grid_gap

    x, j, reg = arrays["x"], arrays["J_star"], arrays["regime"]
    n = arrays["policy"].shape[-1]
    two = n == 2
    head = f"{'D':>3} {'alpha':>6} " + (f"{'p*':>9} {'q*':>9}" if two else
                                        " ".join(f"{'use S' + str(s + 1):>8}" for s in range(n)))
    lines = [head + f" {'J*':>14}  regime; active constraints (KKT multiplier)"]
    rel, dx = grid_gap(j, arrays["J_grid"], x, arrays["x_grid"])
    for i, d in enumerate(wait):
        for k, a in enumerate(alpha):
            if k == 0 or reg[i, k] != reg[i, k - 1] or k == len(alpha) - 1:
                vals = (f"{x[i, k, 0]:>9.6f} {x[i, k, 1]:>9.6f}" if two else
                        " ".join(f"{u:>8.4f}" for u in arrays["usage"][i, k]))
                act = [f"{constraint_name(n, c, arrays['active'][i, k, c] == 2)} "
                       + (f"({arrays['multiplier'][i, k, c]:.3g})"
                          if arrays["multiplier"][i, k, c] != 0 else "(J flat in it)")
                       for c in np.flatnonzero(arrays["active"][i, k])]
                lines.append(f"{int(d):>3} {a:>6.3f} {vals} {j[i, k]:>14.10g}  "
                             f"{names.get(int(reg[i, k]), reg[i, k])}"
                             + (f"; {', '.join(act)}" if act else ""))
        rows = np.flatnonzero(bounds["wait"] == d)
        for r in rows:
            lines.append(f"    boundary alpha = {bounds['alpha'][r]:.7f} "
                         f"[{bounds['alpha_lo'][r]:.7f}, {bounds['alpha_hi'][r]:.7f}]: "
                         f"{names.get(int(bounds['regime_below'][r]))} -> "
                         f"{names.get(int(bounds['regime_above'][r]))}")
        lines.append(f"    grid optimum vs refined: max J_grid/J* - 1 = {rel[i]:.3g}, "
                     f"max |{'p, q' if two else 'u'}_grid - {'p*, q*' if two else 'u*'}| = "
                     f"{dx[i]:.3g}")
    return lines


@app.command()
@_interruptible
def validate(config: Path = typer.Argument(..., help="Scenario YAML to check.")) -> None:
    """Check a scenario file and print the resolved scenario."""
    scenario = _load(config)
    out.print(scenario.to_yaml(), end="", markup=False)
    for line in scenario.describe():
        out.print(f"# {line}", markup=False)
    out.print(f"# {config}: ok ({len(scenario.wait)} D x {len(scenario.alpha)} alpha x "
              f"{len(scenario.p)} p x {len(scenario.q)} q)", markup=False)


@app.command()
@_interruptible
def schema() -> None:
    """Print the JSON Schema of scenario files (for editors: yaml-language-server)."""
    import json

    from ..scenario.keys import json_schema

    out.print(json.dumps(json_schema(), indent=2), markup=False, highlight=False)


@app.command()
@_interruptible
def show(file: Path = typer.Argument(..., help="A securetrack HDF5 file."),
         check: bool = typer.Option(False, "--check", help="Verify every checksum too."),
         as_json: bool = typer.Option(False, "--json", help="Print one JSON document (for scripts): provenance, the optimum for every (D, alpha), simulate summaries.")) -> None:
    """Summarise a result file: scenario, grids, optima, provenance."""
    import yaml

    file = _input_path(file)

    from ..store.common import SIMULATE_GROUP, SWEEP_GROUP, open_result, probe_readable, read_sweep

    probe_readable(file)  # a file that crashes libhdf5 is one line, not a segfault
    with open_result(file) as (f, info):
        sim_attrs = dict(f[SIMULATE_GROUP].attrs) if SIMULATE_GROUP in f else None
        policies = ({k: dict(v.attrs) for k, v in f[SIMULATE_GROUP].items()
                     if hasattr(v, "keys")} if sim_attrs is not None else {})
    # read (and verify) the data before printing anything: nothing from a damaged file
    s = read_sweep(file) if SWEEP_GROUP in info.groups else None
    opt = _read_optimize_for_show(file, info)
    rob, dfc = _read_defences(file, info)
    try:
        cfg = yaml.safe_load(info.config_yaml)
    except yaml.YAMLError:
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not "
                        "valid YAML)") from None
    if not isinstance(cfg, dict):
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not a "
                        "mapping)")
    if as_json:  # everything verified and read first: one whole document or an error
        names = _check_file(file, info, cfg) if check else None
        # plain echo, not rich: nothing in the document is ever taken as markup or emoji
        typer.echo(json.dumps(_show_document(file, info, cfg, s, names, opt), indent=2,
                              allow_nan=False))
        return
    out.print(f"file       {file}", markup=False)
    out.print(f"scenario   {cfg.get('name', '?')}", markup=False)
    out.print(f"version    securetrack {info.version}", markup=False)
    out.print(f"created    {info.created}", markup=False)
    out.print(f"config     sha256 {info.config_sha256}", markup=False)
    if s is not None:
        out.print(f"sweep      D {list(map(int, s.wait))}, {len(s.alpha)} alpha "
                  f"[{s.alpha.min():g}, {s.alpha.max():g}], p {len(s.p)} x q {len(s.q)} "
                  f"({s.J.size} points, {int(np.isinf(s.J).sum())} divergent)", markup=False)
        for line in _optima_table(s.wait, s.alpha, s.p_star, s.q_star, s.J_star):
            out.print("  " + line, markup=False)
    if opt is not None:
        out.print(f"optimize   D {list(map(int, opt.wait))}, {len(opt.alpha)} alpha "
                  f"[{opt.alpha.min():g}, {opt.alpha.max():g}], {opt.n_sensors} sensors, "
                  f"{len(opt.boundaries['alpha'])} boundaries "
                  f"({len(opt.samples['alpha'])} optima between axis points); start: "
                  f"{opt.attrs.get('start_grid', '?')}", markup=False)
        for line in _optimize_lines(opt.wait, opt.alpha, opt.arrays, opt.boundaries,
                                    opt.regime_names):
            out.print("  " + line, markup=False)
    if sim_attrs is not None:
        out.print("simulate   " + ", ".join(f"{k}={_fmt(v)}" for k, v in sim_attrs.items()),
                  markup=False)
        for label, attrs in policies.items():
            out.print(f"  {label:<14} " + ", ".join(f"{k}={_fmt(v)}" for k, v in attrs.items()),
                      markup=False)
    _show_defences(rob, dfc)
    if check:
        names = _check_file(file, info, cfg)
        out.print(f"checksums  ok ({len(names)} datasets)", markup=False)


def _has_optimum(file, info) -> bool:
    """Does the file hold /optimize's optima (not only /optimize/robust)?"""
    from ..store.common import OPTIMIZE_GROUP, open_result

    if OPTIMIZE_GROUP not in info.groups:
        return False
    with open_result(file) as (f, _info):
        return "J_star" in f[OPTIMIZE_GROUP]


def _read_optimize_for_show(file, info):
    from ..store.common import read_optimize

    return read_optimize(file) if _has_optimum(file, info) else None


def _optimize_plots(file, groups) -> dict:
    """The optimize figures of a file (none if it has no /optimize group)."""
    from ..plots.optimize import optimize_figures
    from ..store.common import OPTIMIZE_GROUP, read_optimize

    if OPTIMIZE_GROUP not in groups:
        return {}
    o = read_optimize(file)
    return optimize_figures(
        o.alpha, o.wait, o.policy, o.J_star, o.usage, o.regime, o.x_grid, o.regime_names,
        o.boundaries["wait"], o.boundaries["alpha"], o.boundaries["regime_above"],
        grid_markers=str(o.attrs.get("start_grid", "")).startswith("sweep"),
        boundary_brackets=np.stack([o.boundaries["alpha_lo"], o.boundaries["alpha_hi"]], -1),
        boundary_points=tuple(o.boundaries[k] for k in ("x_below", "x_above", "J_below",
                                                         "J_above")),
        samples=o.samples)


def _check_file(file: Path, info, cfg: dict) -> list[str]:
    """show --check: every dataset's checksum, the provenance, the config hashes."""
    from ..scenario.config import parse_config
    from ..store.common import verify_file, verify_provenance

    names = verify_file(file)
    verify_provenance(info)
    try:
        recorded = parse_config(cfg, f"{file}: config attribute")
    except UserError:
        recorded = None
    if recorded is None or recorded.config_sha256() != info.config_sha256:
        raise UserError(f"{file}: the 'config' attribute does not match config_sha256: "
                        "the file is damaged")
    if recorded.physics_sha256() != info.physics_sha256:
        raise UserError(f"{file}: the 'config' attribute does not match physics_sha256: "
                        "the file is damaged")
    return names


def _plain(value):
    """JSON-ready: numpy scalars and arrays to Python; NaN and +-inf to None (null)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def _show_document(file: Path, info, cfg: dict, s, checked: list[str] | None,
                   opt=None) -> dict:
    """What ``show --json`` prints (see the README, "show --json")."""
    from .. import api
    from ..store.common import SIMULATE_GROUP

    doc: dict = {
        "file": str(file),
        "scenario": cfg.get("name"),
        "provenance": {"securetrack_version": info.version, "created": info.created,
                       "config_sha256": info.config_sha256,
                       "physics_sha256": info.physics_sha256},
        "groups": list(info.groups),
    }
    if s is not None:
        doc["sweep"] = {
            "wait": s.wait, "alpha": s.alpha, "n_p": len(s.p), "n_q": len(s.q),
            "p_range": [s.p.min(), s.p.max()], "q_range": [s.q.min(), s.q.max()],
            "points": int(s.J.size), "divergent": int(np.isinf(s.J).sum()),
            "tol": s.tol, "max_iter": s.max_iter,
            "optima": [{"wait": d, "alpha": a, "p_star": s.p_star[i, k],
                        "q_star": s.q_star[i, k], "J_star": s.J_star[i, k]}
                       for i, d in enumerate(s.wait) for k, a in enumerate(s.alpha)],
        }
    if opt is not None:
        n = opt.n_sensors
        doc["optimize"] = {
            "wait": opt.wait, "alpha": opt.alpha, "n_sensors": n,
            "optima": [{"wait": d, "alpha": a, "policy": opt.policy[i, k],
                        "usage": opt.usage[i, k], "J_star": opt.J_star[i, k],
                        **({"p_star": opt.policy[i, k, 0, 1], "q_star": opt.policy[i, k, 1, 0]}
                           if n == 2 else {})}
                       for i, d in enumerate(opt.wait) for k, a in enumerate(opt.alpha)],
            "boundaries": [{"wait": w, "alpha": a} for w, a in
                           zip(opt.boundaries["wait"], opt.boundaries["alpha"])],
        }
    if SIMULATE_GROUP in info.groups:
        sim = api.read_simulate(file)
        doc["simulate"] = {
            "alpha": sim.alpha, "wait": sim.wait, "runs": sim.runs, "steps": sim.steps,
            "seed": sim.seed, "plant": sim.plant, "sample_time": sim.sample_time,
            "policies": {row["policy"]: {k: v for k, v in row.items() if k != "policy"}
                         for row in api.summarize(sim)},
        }
    doc["config"] = cfg
    if checked is not None:
        doc["checked"] = {"ok": True, "datasets": len(checked)}
    return _plain(doc)


def _read_defences(file: Path, info):
    """/optimize/robust and the /simulate defence datasets (issue 13), read and verified."""
    from ..store.common import (OPTIMIZE_GROUP, SIMULATE_GROUP, open_result, read_robust,
                        read_simulate_defences)

    rob = dfc = None
    if OPTIMIZE_GROUP in info.groups:
        with open_result(file) as (f, _info):
            has = "robust" in f[OPTIMIZE_GROUP]
        rob = read_robust(file) if has else None
    if SIMULATE_GROUP in info.groups:
        dfc = read_simulate_defences(file)
    return rob, dfc


def _show_defences(rob, dfc) -> None:
    from ..workflows.defences import robust_lines

    if rob is not None:
        lines = robust_lines(rob.wait, rob.low, rob.high,
                             dict(p=rob.p, q=rob.q, regret=rob.regret, alpha_worst=rob.alpha_worst),
                             dict(p=rob.worst_p, q=rob.worst_q, J_worst=rob.J_worst))
        for line in lines:
            out.print(line, markup=False)
    if dfc is not None and dfc.alpha_true is not None:
        at = dfc.alpha_true
        change = np.flatnonzero(np.diff(at)) + 1
        segs = ", ".join(f"{at[k]:g} from step {k}" for k in np.concatenate([[0], change]))
        out.print(f"  attacker   alpha {segs}", markup=False)
    for label, d in (dfc.adaptive.items() if dfc is not None else ()):
        ah = d["alpha_hat"]
        out.print(f"  {label:<14} adaptive: alpha_hat mean {ah.mean():.4f} (last step "
                  f"{ah[:, -1].mean():.4f}), mean p {d['policy'][..., 0].mean():.4f}, "
                  f"mean q {d['policy'][..., 1].mean():.4f}", markup=False)


def _fmt(v) -> str:
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, (float, np.floating)):
        return f"{v:.6g}"
    return str(v)


@app.command()
def plot(
    file: Path = typer.Argument(..., help="A securetrack HDF5 file (sweep and/or simulate)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output directory (default: <stem>-plots/ next to FILE)."),
    fmt: str = typer.Option("png", "--format", metavar="png|pdf|svg", autocompletion=_choices("png", "pdf", "svg"), help="Image format: png, pdf or svg."),
    dpi: int = typer.Option(150, "--dpi", help="Resolution [dots per inch] (raster parts)."),
    alpha: Optional[List[float]] = typer.Option(None, "--alpha", help="Sweep: draw the J(p, q) heatmaps at this alpha (repeatable; default 3-4 values over the transition region)."),
    paper_scale: bool = typer.Option(False, "--paper-scale", help="Sweep: draw J*/20 on the p*, q* axis as in the paper's Fig. 2."),
) -> None:
    """Draw the figures of a result file (read only, never recomputed): one image each."""
    import contextlib
    import tempfile

    file = _input_path(file)

    from ..plots.optimize import robust_figures
    from ..plots.simulate import defence_figures, simulate_figures
    from ..plots.sweep import sweep_figures
    from ..policy.regimes import sweep_regimes
    from ..store.common import (SIMULATE_GROUP, SWEEP_GROUP, open_result, prepare_directory,
                        probe_readable, read_simulate, read_sweep)

    # checked here, not by a typer choice: this typer's usage errors bypass main()'s exit 2
    if fmt not in ("png", "pdf", "svg"):
        raise UserError(f"--format {fmt!r}: must be one of png, pdf, svg")
    if dpi <= 0:
        raise UserError(f"--dpi {dpi}: must be a positive number of dots per inch")
    probe_readable(file)  # a file that crashes libhdf5 is one line, not a segfault
    with open_result(file) as (_f, info):
        groups = info.groups
    alphas = list(alpha) if alpha else None
    if alphas is not None and SWEEP_GROUP not in groups:
        raise UserError(f"{file}: --alpha selects sweep heatmaps, but the file has no /sweep group")
    figures = {}
    try:
        if SWEEP_GROUP in groups:
            s = read_sweep(file)
            figures.update(sweep_figures(s.alpha, s.wait, s.p, s.q, s.J, s.p_star, s.q_star,
                                         s.J_star, regime=sweep_regimes(s.p_star, s.q_star),
                                         alphas=alphas, paper_scale=paper_scale))
        if _has_optimum(file, info):
            figures.update(_optimize_plots(file, groups))
        if SIMULATE_GROUP in groups:
            sim = read_simulate(file)
            figures.update(simulate_figures(sim.time, sim.reference, sim.policies,
                                            sim.alpha, sim.wait))
        rob, dfc = _read_defences(file, info)  # issue 13
        if dfc is not None:
            figures.update(defence_figures(sim.time, dfc.alpha_true, dfc.adaptive))
        if rob is not None:
            figures.update(robust_figures(rob))
    except ValueError as exc:  # e.g. an --alpha the sweep does not hold (names the nearest)
        raise UserError(f"{file}: {exc}") from None
    directory = output if output is not None else file.parent / f"{file.stem}-plots"
    prepare_directory(directory)
    for name, fig in figures.items():
        target = directory / f"{name}.{fmt}"
        tmp = None
        try:  # write beside the target, rename when complete: never a half-written image
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
            os.close(fd)
            fig.savefig(tmp, format=fmt, dpi=dpi)
            os.replace(tmp, target)
        except OSError as exc:
            raise UserError(f"{target}: cannot write ({exc.strerror or exc})") from None
        finally:
            if tmp is not None and os.path.exists(tmp):
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
        out.print(str(target), markup=False)


# --------------------------------------------------------------------------- entry point


def _exception_types(name: str) -> tuple[type, ...]:
    """``click.exceptions.<name>`` and the same class of the click copy vendored in newer
    typer (typer >= 0.2x raises its own classes, which are not click's)."""
    types = []
    for module in ("typer._click.exceptions", "click.exceptions"):  # either may be absent
        try:
            mod = __import__(module, fromlist=[name])
        except ImportError:
            continue
        if hasattr(mod, name):
            types.append(getattr(mod, name))
    if name in ("Exit", "Abort") and hasattr(typer, name):
        types.append(getattr(typer, name))
    return tuple(dict.fromkeys(types))


_EXIT = _exception_types("Exit")
_CLICK_ERROR = _exception_types("ClickException")
_ABORT = _exception_types("Abort")
_INTERRUPTED = "interrupted: finished slices are kept in the cache; rerun to resume"


_NO_SPACE = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def _ignore_sigxfsz() -> None:
    """A file-size limit (ulimit -f) then makes a write fail with EFBIG, reported as one
    "no space" line, instead of killing the process with SIGXFSZ (CPython's own default,
    made explicit here for embedders that restore the signal)."""
    import signal

    if hasattr(signal, "SIGXFSZ"):
        try:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass


def main(argv: Optional[List[str]] = None) -> int:
    """Console entry point; returns the exit code."""
    args = sys.argv[1:] if argv is None else argv
    _ignore_sigxfsz()
    try:
        rv = app(args=args, prog_name="securetrack", standalone_mode=False)
        return int(rv) if isinstance(rv, int) else 0
    except _EXIT as exc:
        return exc.exit_code
    except SystemExit as exc:  # typer's --show-completion / completion requests exit so
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except _CLICK_ERROR as exc:
        exc.show()
        return exc.exit_code
    except (_Interrupted, KeyboardInterrupt, *_ABORT):
        err.print(_INTERRUPTED)
        return 130
    except UserError as exc:
        err.print(f"error: {exc}")
        return exc.exit_code
    except OSError as exc:
        if exc.errno not in _NO_SPACE:
            return _internal(exc, args)
        err.print(f"error: {exc.filename or 'a file'}: no space left to write it "
                  f"({exc.strerror or exc}: disk full, quota or file-size limit reached)")
        return 2
    except Exception as exc:  # noqa: BLE001 - the one place unexpected errors are mapped
        message = missing_dependency(exc)  # e.g. numba imported only when slices compute
        if message is not None:
            err.print(message, markup=False)
            return 1
        if parallel.is_worker_death(exc):  # simulate (a sweep resubmits first)
            err.print(f"error: a worker process died ({parallel.death_detail(exc)}: killed, "
                      "e.g. by the out-of-memory killer, or crashed); nothing was written: "
                      "rerun")
            return parallel.WorkerDied.exit_code
        return _internal(exc, args)


def _internal(exc: Exception, args: List[str]) -> int:
    """One line for an unexpected error (called inside the except block: ``--debug``
    re-raises it with its traceback)."""
    if _STATE["debug"] or "--debug" in args:
        raise exc
    err.print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the "
              "traceback and please report it)")
    return 1


if __name__ == "__main__":
    sys.exit(main())
