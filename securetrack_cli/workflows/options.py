"""The checks of the options a command or an API call takes, one function per option.

Each returns the value in its plain type or raises a one-line
:class:`~securetrack_cli.errors.UserError` that names the option the way the caller spells
it: ``flags=True`` for the command line (``--alpha 1.5: must be in [0, 1]``), else the API's
keyword (``alpha = 1.5: must be in [0, 1]``). The CLI and the API both call these, and
nothing else checks an option.
"""
from __future__ import annotations

import math
import numbers
from typing import Sequence

from ..errors import UserError


def said(name: str, value, flags: bool) -> str:
    """How a message names an option and its value: ``--name value`` or ``name = value``."""
    if flags:
        shown = (f"{value:g}" if isinstance(value, float) else
                 repr(value) if isinstance(value, str) else value)
        return f"--{name.replace('_', '-')} {shown}"
    return f"{name} = {value!r}"


def _number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_alpha(value, flags: bool = False, name: str = "alpha") -> float:
    """An attack probability alpha in [0, 1]."""
    if not _number(value) or not 0.0 <= float(value) <= 1.0:
        raise UserError(f"{said(name, value, flags)}: must be in [0, 1]")
    return float(value)


def check_wait(value, flags: bool = False, name: str = "wait") -> int:
    """The camera wait D, an integer >= 0 [steps]."""
    if not _number(value) or not float(value).is_integer() or value < 0:
        raise UserError(f"{said(name, value, flags)}: the camera wait D must be an integer "
                        ">= 0")
    return int(value)


def check_runs(value, flags: bool = False, name: str = "runs") -> int:
    """A number of Monte Carlo runs, >= 1."""
    if not _number(value) or not float(value).is_integer() or value < 1:
        raise UserError(f"{said(name, value, flags)}: must be positive")
    return int(value)


def check_seed(value, flags: bool = False, name: str = "seed") -> int:
    """A random seed, an integer >= 0."""
    if not _number(value) or not float(value).is_integer() or value < 0:
        raise UserError(f"{said(name, value, flags)}: must be a non-negative integer")
    return int(value)


def check_jobs(value, flags: bool = False, name: str = "jobs") -> int:
    """Parallel workers: a positive number, or -1 for all cores."""
    if not _number(value) or not float(value).is_integer() or value == 0 or value < -1:
        raise UserError(f"{said(name, value, flags)}: must be a positive number of workers "
                        "or -1 (all cores)")
    return int(value)


def check_choice(value, allowed: Sequence[str], flags: bool = False, name: str = "") -> str:
    """One of ``allowed``."""
    if value not in allowed:
        raise UserError(f"{said(name, value, flags)}: must be "
                        + (" or ".join(allowed) if len(allowed) <= 2
                           else "one of " + ", ".join(allowed)))
    return str(value)


def parse_interval(text: str, flags: bool = True, name: str = "robust") -> tuple[float, float]:
    """'LOW:HIGH' -> (LOW, HIGH) with 0 <= LOW <= HIGH <= 1 (the robust interval)."""
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserError(f"{said(name, text, flags)}: expected LOW:HIGH, e.g. 0.1:0.85") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high <= 1.0):
        raise UserError(f"{said(name, text, flags)}: need 0 <= LOW <= HIGH <= 1")
    return low, high
