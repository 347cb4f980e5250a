"""The one error type for user errors (exit code 2 at the CLI edge), and the one message
for an installation that lacks a dependency."""
from __future__ import annotations

import sys

#: Top-level modules of the install requirements (pyproject.toml) and of what typer brings.
DEPENDENCIES = ("numpy", "scipy", "typer", "click", "rich", "yaml", "h5py", "joblib",
                "matplotlib", "numba")


class UserError(Exception):
    """A problem with the user's input (config, file, option), reported in one line."""

    exit_code = 2


def missing_dependency(exc: BaseException) -> str | None:
    """The one-line message for an ImportError of a required package, else None."""
    if not isinstance(exc, ModuleNotFoundError):
        return None
    top = (exc.name or "").split(".")[0]
    if top not in DEPENDENCIES:
        return None
    return (f"error: the package '{top}' that securetrack needs is not installed for "
            f"{sys.executable}: install securetrack with its dependencies "
            "(`pip install .` in the source tree) and run it from that environment")
