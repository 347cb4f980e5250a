"""What every command shares: the two consoles, progress bars, one-line notices, Ctrl-C,
and where result files are read from and written to."""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Optional

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from ..errors import UserError

# soft_wrap: a long message stays ONE line (rich would otherwise wrap it at the terminal
# width, 80 columns when not a terminal); markup=False: brackets in paths or messages are
# printed, not eaten as rich markup.
err = Console(stderr=True, highlight=False, soft_wrap=True, markup=False)
out = Console(highlight=False, soft_wrap=True, markup=False)


def notice(message: str) -> None:
    """One line on stderr about something slow that is about to happen (even with -q)."""
    err.print(message)


class Interrupted(Exception):
    """Ctrl-C inside a command, re-raised as an ordinary exception so that typer/click do
    not swallow it (newer typer turns KeyboardInterrupt into a silent exit 130)."""


def _is_interrupt(exc: BaseException) -> bool:
    """Ctrl-C, also when it arrived inside a compiled function: CPython then raises
    SystemError ("returned a result with an exception set") caused by the interrupt."""
    seen = 0
    while exc is not None and seen < 8:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


#: What a command interrupted by Ctrl-C says it kept (exit 130): the cached tasks, never a
#: half-written file.
KEPT_IN_CACHE = "interrupted: finished slices are kept in the cache; rerun to resume"
NOTHING_WRITTEN = ("interrupted: nothing was written (finished slices are kept in the "
                   "cache); rerun")
FIGURES_KEPT = "interrupted: the figures listed are complete; rerun for the rest"


def interruptible(message: str = KEPT_IN_CACHE):
    """Every long command's Ctrl-C: exit 130 with ``message``, also when the interrupt
    arrived inside compiled code."""
    def wrap(func):
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            try:
                return func(*args, **kwargs)
            except KeyboardInterrupt:
                raise Interrupted(message) from None
            except SystemError as exc:
                if _is_interrupt(exc):
                    raise Interrupted(message) from None
                raise
        return wrapper
    return wrap


class RateColumn(ProgressColumn):
    def __init__(self, unit: str):
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:.2f} {self.unit}/s" if speed else f"-- {self.unit}/s",
                    style="cyan")


def progress_bar(quiet: bool, what: str, unit: str = "slices"):
    """A rich progress bar on stderr counting ``unit`` (sweep: slices, simulate: Monte Carlo
    runs); a no-op when quiet."""
    if quiet:
        return None, (lambda done, total: None)
    bar = Progress(TextColumn(f"[bold]{what}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn(unit), RateColumn(unit), TextColumn("elapsed"),
                   TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=err, transient=False)
    task = bar.add_task(what, total=None)

    def update(done: int, total: int) -> None:
        bar.start()  # on the first call (a no-op after): nothing is drawn before the work
        bar.update(task, completed=done, total=total)

    return bar, update


def run_tracked(what: str, unit: str, quiet: bool, backend, scheduler, n_jobs: int, work):
    """``work(n_jobs, progress)`` in the parallel session of ``backend``/``scheduler``, with
    the command's progress bar counting ``unit``: (its result, the
    :class:`~securetrack_cli.workflows.tasks.Progress` tally of computed and cached tasks)."""
    from ..workflows import parallel
    from ..workflows.tasks import Progress as Tally

    bar, update = progress_bar(quiet, what, unit=unit)
    tally = Tally(update)
    with parallel.session(backend, scheduler, n_jobs, log=log(quiet)) as n_jobs:
        if bar is not None:
            bar.start()
        try:
            data = work(n_jobs, tally)
        finally:
            if bar is not None:
                bar.stop()
    return data, tally


def cache_words(tally) -> str:
    """How a command's tasks were got: 'all from cache' or 'N computed, M from cache'."""
    return ("all from cache" if tally.computed == 0 else
            f"{tally.computed} computed, {tally.cached} from cache")


def load(config: Optional[Path]):
    from ..scenario.load import default_scenario, load_config

    return load_config(config) if config is not None else default_scenario()


#: Where sweep and simulate write without -o (results/<name>.h5).
RESULTS_DIR = Path("results")


def output_path(option: Optional[Path], name: str, suffix: str = "") -> Path:
    if option is not None:
        return option
    if "/" in name or "\\" in name or name.startswith(".") or not name:
        raise UserError(f"name {name!r}: cannot be used as a file name (no path separators, "
                        "no leading dot); pass -o")
    return RESULTS_DIR / f"{name}{suffix}.h5"


def save_result(data, path: Path) -> None:
    """Write a result object to ``path`` (:func:`store.files.save`); one line on stderr when
    it replaces a file that was there."""
    from ..store.files import save

    existed = Path(path).exists()
    save(data, path)
    if existed:
        err.print(f"{path}: replaced the file that was there")


def input_path(file: Path) -> Path:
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


def slice_cache(no_cache: bool, cache_dir: Optional[Path]):
    from ..store.cache import SliceCache, resolve_cache_dir

    if no_cache:
        return None
    return SliceCache(resolve_cache_dir(cache_dir),
                      on_damaged=lambda msg: err.print(f"warning: {msg}"))


def log(quiet: bool):
    return None if quiet else (lambda msg: err.print(msg))


def choices(*values: str):
    """Shell completion (--install-completion) of an option's fixed values."""
    def complete(incomplete: str) -> list[str]:
        return [v for v in values if v.startswith(incomplete)]
    return complete


def recorded_scenario(info):
    """The scenario recorded in a result file's ``config`` attribute."""
    import yaml

    from ..scenario.load import parse_config

    try:
        data = yaml.safe_load(info.config_yaml)
    except yaml.YAMLError:
        raise UserError(f"{info.path}: damaged securetrack file (the 'config' attribute is "
                        "not valid YAML)") from None
    return parse_config(data, f"{info.path}: config attribute")
