"""Command-line edge: parse, call, print, map errors to exit codes.

User errors (:class:`UserError`, bad options) exit 2 with one line on stderr; Ctrl-C
exits 130; anything unexpected prints one line asking to rerun with ``--debug`` (which
shows the traceback) and exits 1.
"""
from __future__ import annotations

import functools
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

from . import __version__, parallel
from .errors import UserError

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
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
    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:.2f} slices/s" if speed else "-- slices/s", style="cyan")


def _progress(quiet: bool, what: str):
    """A rich progress bar on stderr; a no-op when quiet or not a terminal-less caller."""
    if quiet:
        return None, (lambda done, total: None)
    bar = Progress(TextColumn(f"[bold]{what}"), BarColumn(), MofNCompleteColumn(),
                   _RateColumn(), TimeElapsedColumn(), TextColumn("left"),
                   TimeRemainingColumn(), console=err, transient=False)
    task = bar.add_task(what, total=None)

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return bar, update


def _load(config: Optional[Path]):
    from .config import default_scenario, load_config

    return load_config(config) if config is not None else default_scenario()


def _output_path(option: Optional[Path], name: str, suffix: str = "") -> Path:
    if option is not None:
        return option
    if "/" in name or "\\" in name or name.startswith(".") or not name:
        raise UserError(f"name {name!r}: cannot be used as a file name (no path separators, "
                        "no leading dot); pass -o")
    return Path("results") / f"{name}{suffix}.h5"


def _cache(no_cache: bool, cache_dir: Optional[Path]):
    from .store import SliceCache, resolve_cache_dir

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
) -> None:
    """Evaluate the bound J_est(p, q) over the p-q grid for every (D, alpha); write HDF5."""
    from .store import Provenance, atomic_h5, prepare_output, write_sweep
    from .sweep import run_sweep

    scenario = _load(config)
    path = _output_path(output, scenario.name)
    cache = _cache(no_cache, cache_dir)
    n_jobs = _jobs(jobs)
    parallel.resolve_backend(backend, scheduler)  # a bad option fails now
    prepare_output(path)  # a bad -o fails now, not after the whole sweep
    start = time.perf_counter()
    bar, update = _progress(quiet, "sweep")
    with parallel.session(backend, scheduler, n_jobs, log=_log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_sweep(scenario, cache=cache, n_jobs=n_jobs, force=force, progress=update,
                               notice=_notice)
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
    out.print(f"wrote {path}  ({result.J.size} points in "
              f"{len(result.wait) * len(result.alpha)} slices: {source}; {elapsed:.1f} s)")


NAMED_POLICIES = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "periodic": (1.0, 1.0)}


def _parse_policy(text: str) -> tuple[str, tuple[float, float] | None]:
    """'optimal' -> (label, None); 'gps' | 'camera' | 'periodic' | 'p=0.3,q=0.7' -> (label, (p, q))."""
    t = text.strip().lower().replace(" ", "")
    if t == "optimal":
        return "optimal", None
    if t in NAMED_POLICIES:
        return t, NAMED_POLICIES[t]
    parts = dict(kv.split("=", 1) for kv in t.split(",") if "=" in kv)
    if set(parts) != {"p", "q"} or t.count(",") != 1:
        raise UserError(f"--policy {text!r}: unknown policy; use optimal, gps, camera, "
                        "periodic or p=<0..1>,q=<0..1>")
    try:
        p, q = float(parts["p"]), float(parts["q"])
    except ValueError:
        raise UserError(f"--policy {text!r}: p and q must be numbers") from None
    if not (0 <= p <= 1 and 0 <= q <= 1):
        raise UserError(f"--policy {text!r}: p and q must be in [0, 1]")
    if p + q == 0:
        raise UserError(f"--policy {text!r}: p = q = 0 has no unique stationary distribution")
    return f"p={p:g},q={q:g}", (p, q)


@app.command()
def simulate(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the paper's)."),
    policy: Optional[List[str]] = typer.Option(None, "--policy", help="optimal | gps | camera | periodic | p=0.3,q=0.7 (repeatable; default: optimal, gps, camera)."),
    alpha: float = typer.Option(..., "--alpha", help="Attack probability in [0, 1]."),
    wait: int = typer.Option(..., "--wait", help="Camera wait D >= 0 [steps]."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Monte Carlo runs (default: simulation.runs)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed (default: simulation.seed)."),
    sweep_file: Optional[Path] = typer.Option(None, "--sweep", help="Sweep file to take (p*, q*) from."),
    plant: Optional[str] = typer.Option(None, "--plant", help="linear | nonlinear (default: simulation.plant)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Sweep cache for 'optimal' without --sweep."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-simulate.h5)."),
    jobs: int = typer.Option(-1, "-j", "--jobs", help="Parallel workers (-1: all cores)."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar."),
    backend: Optional[str] = typer.Option(None, "--backend", metavar="loky|threading|dask", help=_BACKEND_HELP),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP),
) -> None:
    """Monte Carlo closed-loop LQG tracking of the circle under GPS denial of service."""
    import dataclasses

    from .simulate import SimulationInputs, run_policies, summarize
    from .store import Provenance, atomic_h5, read_sweep, write_simulate
    from .sweep import optimum_from_sweep, slice_optimum

    if not 0.0 <= alpha <= 1.0:
        raise UserError(f"--alpha {alpha:g}: must be in [0, 1]")
    if wait < 0:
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
    sim = scenario.simulation
    overrides = {k: v for k, v in (("runs", runs), ("seed", seed), ("plant", plant)) if v is not None}
    if overrides:
        scenario = scenario.with_updates(simulation=dataclasses.replace(sim, **overrides))
        sim = scenario.simulation
    path = _output_path(output, scenario.name, "-simulate")
    specs = [_parse_policy(t) for t in (policy or ["optimal", "gps", "camera"])]
    from . import kernel

    kernel.ensure_compiled(_notice)  # the bound (J_bound, optimal) needs the solver
    policies: dict[str, tuple[float, float]] = {}
    for label, pq in specs:
        if pq is None:
            if sweep_file is not None:
                ps, qs, js = optimum_from_sweep(read_sweep(sweep_file), scenario, wait, alpha)
            else:
                ps, qs, js = slice_optimum(scenario, wait, alpha, _cache(False, cache_dir))
            if not np.isfinite(js) or np.isnan(ps):
                raise UserError(f"alpha = {alpha:g}, D = {wait}: no optimal policy exists "
                                "(the bound is infinite for every (p, q) of the grid)")
            pq = (ps, qs)
        policies[label] = pq
    inputs = SimulationInputs.from_scenario(scenario)
    bar, update = _progress(quiet, "simulate")
    done = [0]

    def step(k: int) -> None:
        done[0] += k
        update(done[0], sim.runs)

    with parallel.session(backend, scheduler, n_jobs, log=_log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            result = run_policies(inputs, policies, alpha, wait, sim.runs, sim.seed, sim.plant,
                                  n_jobs=n_jobs, progress=step)
        finally:
            if bar is not None:
                bar.stop()
    attrs = dict(alpha=float(alpha), wait=int(wait), runs=int(sim.runs),
                 steps=int(inputs.steps), seed=int(sim.seed), plant=sim.plant,
                 sample_time=float(inputs.sample_time))
    pols = {label: dict(p=r.p, q=r.q, J_bound=r.J_bound, position=r.position, error=r.error,
                        trace_cov=r.trace_cov, sensor=r.sensor, attack=r.attack, cost=r.cost)
            for label, r in result.policies.items()}
    prov = Provenance(scenario.to_yaml(), scenario.config_sha256(), scenario.physics_sha256())
    with atomic_h5(path, prov) as f:
        write_simulate(f, result.time, result.reference, attrs, pols)
    out.print(f"alpha = {alpha:g}, D = {wait}, {sim.runs} runs x {inputs.steps} steps, "
              f"{sim.plant} plant, seed {sim.seed}", markup=False)
    out.print(f"{'policy':<14} {'p':>5} {'q':>5} {'RMS [m]':>8} {'RMS>10s':>8} "
              f"{'cost (95% CI)':>26} {'tr(Pi) ss':>16} {'J_bound':>9}", markup=False)
    for row in summarize(result):
        lo, hi = row["cost_ci95"]
        out.print(f"{row['policy']:<14} {row['p']:>5.2f} {row['q']:>5.2f} "
                  f"{row['rms_error']:>8.3f} {row['rms_error_settled']:>8.3f} "
                  f"{row['cost_mean']:>9.2f} [{lo:>7.2f}, {hi:>7.2f}] "
                  f"{row['trace_cov_ss']:>9.3f}+-{row['trace_cov_ss_se']:<5.3f} "
                  f"{row['J_bound']:>9.3f}" + (f"  ({row['diverged_runs']} runs diverged)"
                                                if row["diverged_runs"] else ""), markup=False)
    out.print(f"wrote {path}", markup=False)


@app.command()
@_interruptible
def validate(config: Path = typer.Argument(..., help="Scenario YAML to check.")) -> None:
    """Check a scenario file and print the resolved scenario."""
    scenario = _load(config)
    out.print(scenario.to_yaml(), end="", markup=False)
    out.print(f"# {config}: ok ({len(scenario.wait)} D x {len(scenario.alpha)} alpha x "
              f"{len(scenario.p)} p x {len(scenario.q)} q)", markup=False)


@app.command()
@_interruptible
def show(file: Path = typer.Argument(..., help="A securetrack HDF5 file."),
         check: bool = typer.Option(False, "--check", help="Verify every checksum too.")) -> None:
    """Summarise a result file: scenario, grids, optima, provenance."""
    import yaml

    from .store import (SIMULATE_GROUP, SWEEP_GROUP, open_result, read_sweep, verify_file,
                        verify_provenance)

    with open_result(file) as (f, info):
        sim_attrs = dict(f[SIMULATE_GROUP].attrs) if SIMULATE_GROUP in f else None
        policies = ({k: dict(v.attrs) for k, v in f[SIMULATE_GROUP].items()
                     if hasattr(v, "keys")} if sim_attrs is not None else {})
    # read (and verify) the data before printing anything: nothing from a damaged file
    s = read_sweep(file) if SWEEP_GROUP in info.groups else None
    try:
        cfg = yaml.safe_load(info.config_yaml)
    except yaml.YAMLError:
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not "
                        "valid YAML)") from None
    if not isinstance(cfg, dict):
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not a "
                        "mapping)")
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
    if sim_attrs is not None:
        out.print("simulate   " + ", ".join(f"{k}={_fmt(v)}" for k, v in sim_attrs.items()),
                  markup=False)
        for label, attrs in policies.items():
            out.print(f"  {label:<14} " + ", ".join(f"{k}={_fmt(v)}" for k, v in attrs.items()),
                      markup=False)
    if check:
        names = verify_file(file)
        verify_provenance(info)
        from .config import parse_config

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
        out.print(f"checksums  ok ({len(names)} datasets)", markup=False)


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
    fmt: str = typer.Option("png", "--format", metavar="png|pdf|svg", help="Image format: png, pdf or svg."),
    dpi: int = typer.Option(150, "--dpi", help="Resolution [dots per inch] (raster parts)."),
    alpha: Optional[List[float]] = typer.Option(None, "--alpha", help="Sweep: draw the J(p, q) heatmaps at this alpha (repeatable; default 3-4 values over the transition region)."),
    paper_scale: bool = typer.Option(False, "--paper-scale", help="Sweep: draw J*/20 on the p*, q* axis as in the paper's Fig. 2."),
) -> None:
    """Draw the figures of a result file (read only, never recomputed): one image each."""
    import contextlib
    import tempfile

    from . import plots
    from .store import (SIMULATE_GROUP, SWEEP_GROUP, open_result, prepare_directory,
                        read_simulate, read_sweep)

    # checked here, not by a typer choice: this typer's usage errors bypass main()'s exit 2
    if fmt not in ("png", "pdf", "svg"):
        raise UserError(f"--format {fmt!r}: must be one of png, pdf, svg")
    if dpi <= 0:
        raise UserError(f"--dpi {dpi}: must be a positive number of dots per inch")
    with open_result(file) as (_f, info):
        groups = info.groups
    alphas = list(alpha) if alpha else None
    if alphas is not None and SWEEP_GROUP not in groups:
        raise UserError(f"{file}: --alpha selects sweep heatmaps, but the file has no /sweep group")
    figures = {}
    try:
        if SWEEP_GROUP in groups:
            s = read_sweep(file)
            figures.update(plots.sweep_figures(s.alpha, s.wait, s.p, s.q, s.J, s.p_star,
                                               s.q_star, s.J_star, alphas=alphas,
                                               paper_scale=paper_scale))
        if SIMULATE_GROUP in groups:
            sim = read_simulate(file)
            figures.update(plots.simulate_figures(sim.time, sim.reference, sim.policies,
                                                  sim.alpha, sim.wait))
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


def main(argv: Optional[List[str]] = None) -> int:
    """Console entry point; returns the exit code."""
    args = sys.argv[1:] if argv is None else argv
    try:
        rv = app(args=args, prog_name="securetrack", standalone_mode=False)
        return int(rv) if isinstance(rv, int) else 0
    except _EXIT as exc:
        return exc.exit_code
    except _CLICK_ERROR as exc:
        exc.show()
        return exc.exit_code
    except (_Interrupted, KeyboardInterrupt, *_ABORT):
        err.print(_INTERRUPTED)
        return 130
    except UserError as exc:
        err.print(f"error: {exc}")
        return exc.exit_code
    except Exception as exc:  # noqa: BLE001 - the one place unexpected errors are mapped
        if _STATE["debug"] or "--debug" in args:
            raise
        err.print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the "
                  "traceback and please report it)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
