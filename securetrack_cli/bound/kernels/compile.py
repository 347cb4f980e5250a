"""The compiled kernels: whether numba's on-disk cache holds one, and compiling (or loading)
it before the work starts, with one line for the user first when it must compile.

Every kernel is compiled in the parent process before any worker starts, so workers only
load numba's cache. Each kernel is described where it lives: :data:`PAPER` and
:data:`GENERAL` here, the Monte Carlo's in :mod:`securetrack_cli.simulation.montecarlo`. The first run after an install pays the compile time; the command
says so on stderr first (the seconds are measured on the project's machine).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Callable


@dataclass(frozen=True)
class Kernel:
    """A compiled kernel: ``module`` holds its numba entry point ``entry`` (whose cache
    is checked); ``warmup`` ("module:function") compiles it with the argument types the
    code passes (one compiled variant); ``what`` and ``seconds`` make the notice."""

    what: str
    module: str
    entry: str
    warmup: str
    seconds: int


PAPER = Kernel("the bound solver", "securetrack_cli.bound.kernels.paper", "solve_points",
               "securetrack_cli.bound.kernels.paper:warmup", 20)
ADJOINT = Kernel("the bound's derivatives", "securetrack_cli.bound.kernels.paper_adjoint",
                 "adjoint_points", "securetrack_cli.bound.kernels.paper:warmup_adjoint", 10)
GENERAL = Kernel("the general-scenario solver", "securetrack_cli.bound.kernels.general",
                 "solve_points", "securetrack_cli.bound.general:warmup", 25)
GENERAL_ADJOINT = Kernel("the general scenarios' derivatives",
                         "securetrack_cli.bound.kernels.general_adjoint", "adjoint_points",
                         "securetrack_cli.bound.general:warmup_adjoint", 5)
NOTICE = "compiling {what} once for this installation (about {seconds} s; later runs load it from numba's cache)..."


def notice_text(kernel: Kernel) -> str:
    """The line said before ``kernel`` is compiled."""
    return NOTICE.format(what=kernel.what, seconds=kernel.seconds)


def is_cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds the compiled ``dispatcher`` (an @njit function)
    for its source file, this numba and this CPU, i.e. the next call loads it (under a
    second) instead of compiling.

    Reads numba's cache index the way its dispatcher does (same stamp check: source file
    mtime and size; same key: CPU name and features, bytecode hash) without loading the
    machine code. Any surprise (another numba layout) answers True: no notice is better
    than a wrong one.
    """
    try:
        cache = dispatcher._cache
        codegen = dispatcher.targetctx.codegen()
        index = cache._cache_file._load_index()
        _, magic, code_hash = cache._index_key(None, codegen)
        return any(key[1] == magic and key[2] == code_hash for key in index)
    except Exception:  # noqa: BLE001 - numba internals: never fail a computation over this
        return True


def is_compiled(kernel: Kernel) -> bool:
    """Whether the next call of the kernel loads numba's on-disk cache instead of compiling."""
    return is_cached(getattr(import_module(kernel.module), kernel.entry))


def ensure_compiled(kernel: Kernel, notice: Callable[[str], None] | None = None) -> None:
    """Compile (or load) ``kernel`` now; ``notice(line)`` first if it must be compiled."""
    if notice is not None and not is_compiled(kernel):
        notice(notice_text(kernel))
    module, function = kernel.warmup.split(":")
    getattr(import_module(module), function)()
