"""Session set-up: compile the bound kernels once, before any test (or subprocess) needs it.

numba caches the machine code on disk beside the module; compiling it here first means
subprocess tests with time limits load it from the cache instead of compiling it.
"""
import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Hypothesis draws the same examples on every run (CI must not fail on a draw it never
# made before); HYPOTHESIS_PROFILE=explore searches afresh, with a new seed each run.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernel():
    from securetrack_cli.bound.kernels import compile as jit

    jit.ensure_compiled(jit.PAPER)
    jit.ensure_compiled(jit.GENERAL)
