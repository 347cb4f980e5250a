"""Session set-up: compile the bound kernels once, before any test (or subprocess) needs it.

numba caches the machine code on disk beside the module; compiling it here first means
subprocess tests with time limits load it from the cache instead of compiling it.
"""
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernel():
    from securetrack_cli import kernel, mjls

    kernel.warmup()
    mjls.warmup()
