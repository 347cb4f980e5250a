"""The options several commands share, defined once (typer's ``Option``/``Argument``);
each call gives a fresh definition, with the command's own default in its help. What an
option's value may be is checked by :mod:`securetrack_cli.workflows.options`."""
from __future__ import annotations

import typer

from .console import choices

#: The image formats ``plot`` writes.
FORMATS = ("png", "pdf", "svg")
#: The fixed names ``--policy`` completes (a scenario's own sensor names work too).
POLICY_NAMES = ("optimal", "gps", "camera", "periodic", "adaptive", "robust", "game")

BACKEND_HELP = ("Where the work runs: loky (local processes, the default), threading, or dask "
                "(a Dask cluster: --scheduler, else $SECURETRACK_SCHEDULER, else a local one "
                "with --jobs workers).")
SCHEDULER_HELP = "Dask scheduler address, e.g. tcp://host:8786 (implies --backend dask)."


def config(help_text: str = "Scenario YAML (default: the paper's Fig. 2)."):
    return typer.Argument(None, help=help_text)


def output(default_file: str):
    return typer.Option(None, "-o", "--output", help=f"Output HDF5 (default {default_file}).")


def jobs():
    return typer.Option(-1, "-j", "--jobs",
                        help="Parallel workers (-1: all cores; a small sweep starts them "
                             "only once its work is seen to be worth their start-up).")


def cache_dir(use: str = "Cache directory"):
    return typer.Option(None, "--cache-dir",
                        help=f"{use} (else $SECURETRACK_CACHE_DIR, else results/.cache).")


def no_cache():
    return typer.Option(False, "--no-cache", help="Neither read nor write the cache.")


def quiet(what: str = "No progress bar."):
    return typer.Option(False, "-q", "--quiet", help=what)


def backend():
    return typer.Option(None, "--backend", metavar="loky|threading|dask", help=BACKEND_HELP)


def scheduler():
    return typer.Option(None, "--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP)


def policy(help_text: str):
    return typer.Option(None, "--policy", autocompletion=choices(*POLICY_NAMES),
                        help=help_text)


def alpha(help_text: str = "Attack probability in [0, 1] (default: simulation.alpha)."):
    return typer.Option(None, "--alpha", help=help_text)


def wait(help_text: str = "Camera wait D >= 0 [steps] (default: simulation.wait)."):
    return typer.Option(None, "--wait", help=help_text)


def robust(help_text: str):
    return typer.Option(None, "--robust", metavar="LOW:HIGH", help=help_text)


def sweep_file(help_text: str):
    return typer.Option(None, "--sweep", help=help_text)


def optimize_file(help_text: str):
    return typer.Option(None, "--optimize", help=help_text)
