"""The checks of the options a command or an API call takes, one function per option.

An option that sets a scenario key (``--alpha`` sets ``simulation.alpha``) is checked by
the code that checks that key in a file (:class:`~securetrack_cli.scenario.reader.Reader`,
:func:`~securetrack_cli.scenario.load.with_options`); the others here. Each raises a
one-line :class:`~securetrack_cli.errors.UserError` naming the option the way the caller
spells it: ``flags=True`` for the command line (``--alpha: must be in [0, 1], got 1.5``),
else the API's keyword (``alpha: must be in [0, 1], got 1.5``). The CLI and the API call
these, and nothing else checks an option.
"""
from __future__ import annotations

import math
from typing import Sequence

from ..errors import UserError
from ..scenario.keys import MAX_WAIT
from ..scenario.reader import Reader, describe


def spelled(name: str, flags: bool) -> str:
    """How a message names an option: ``--name`` on the command line, else ``name``."""
    return f"--{name.replace('_', '-')}" if flags else name


def spellings(names: Sequence[str], flags: bool) -> dict[str, str]:
    """{option: how a message names it} (:func:`spelled`)."""
    return {name: spelled(name, flags) for name in names}


def check_alpha(value, flags: bool = False, name: str = "alpha") -> float:
    """An attack probability alpha in [0, 1]."""
    return Reader("").probability(value, spelled(name, flags))


def check_wait(value, flags: bool = False, name: str = "wait") -> int:
    """The camera wait D, an integer >= 0 [steps]."""
    return Reader("").integer(value, spelled(name, flags), 0, MAX_WAIT)


def check_jobs(value, flags: bool = False, name: str = "jobs") -> int:
    """Parallel workers: a positive number, or -1 for all cores."""
    jobs = Reader("").integer(value, spelled(name, flags), -1)
    if jobs == 0:
        raise UserError(f"{spelled(name, flags)}: must be a positive number of workers or "
                        "-1 (all cores), got 0")
    return jobs


def check_dpi(value, flags: bool = False, name: str = "dpi") -> int:
    """A figure's resolution, a positive number of dots per inch."""
    return Reader("").integer(value, spelled(name, flags), 1)


def check_choice(value, allowed: Sequence[str], flags: bool = False, name: str = "") -> str:
    """One of ``allowed``."""
    if value not in allowed:
        what = " or ".join(allowed) if len(allowed) <= 2 else "one of " + ", ".join(allowed)
        raise UserError(f"{spelled(name, flags)}: must be {what}, got {describe(value)}")
    return str(value)


def parse_interval(text: str, flags: bool = True, name: str = "robust") -> tuple[float, float]:
    """'LOW:HIGH' -> (LOW, HIGH) with 0 <= LOW <= HIGH <= 1 (the robust interval)."""
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserError(f"{spelled(name, flags)}: expected LOW:HIGH, e.g. 0.1:0.85, got "
                        f"{describe(text)}") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high <= 1.0):
        raise UserError(f"{spelled(name, flags)}: need 0 <= LOW <= HIGH <= 1, got "
                        f"{describe(text)}")
    return low, high
