"""The command-line edge: parse the options, call a workflow, print, map errors to exit codes.

One module per command (``sweep``, ``simulate``, ``optimize``, ``validate``/``schema``,
``show``, ``plot``), each thin; :mod:`.console` holds what they share and :mod:`.text` the
tables. User errors (:class:`UserError`, bad options) exit 2 with one line on stderr;
Ctrl-C exits 130; anything unexpected prints one line asking to rerun with ``--debug``
(which shows the traceback) and exits 1.
"""
from __future__ import annotations

import errno
import sys
from typing import List, Optional

import typer

from ..version import __version__
from ..errors import UserError, missing_dependency
from ..workflows import parallel
from . import detect, game, optimize, plot, show, simulate, stealth, study, sweep, validate
from .console import KEPT_IN_CACHE, Interrupted, err

app = typer.Typer(add_completion=True, no_args_is_help=True, rich_markup_mode=None,
                  help="Optimal GPS/camera sensor selection for a UAV under GPS denial of "
                       "service (Katewa et al., eqs. 1-24).")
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


app.command()(sweep.sweep)
app.command()(simulate.simulate)
app.command()(detect.detect)
app.command()(optimize.optimize)
app.command()(validate.validate)
app.command()(validate.schema)
app.command()(show.show)
app.command()(plot.plot)
app.command()(study.study)
app.command()(game.game)
app.command()(stealth.stealth)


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
    except Interrupted as exc:
        err.print(str(exc) or KEPT_IN_CACHE)
        return 130
    except (KeyboardInterrupt, *_ABORT):
        err.print(KEPT_IN_CACHE)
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
