"""Session set-up and the shared fixtures.

The bound kernels are compiled once, before any test (or subprocess) needs them: numba
caches the machine code on disk beside the module, so subprocess tests with time limits
load it from the cache instead of compiling it.

``isolated`` runs a test in its own empty directory with none of securetrack's
environment variables; a module that runs the CLI opts in with
``pytestmark = pytest.mark.usefixtures("isolated")``.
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


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """The test runs in ``tmp_path`` (returned), as a user in a fresh directory would: no
    $SECURETRACK_CACHE_DIR (the cache is ./results/.cache unless a test says otherwise),
    no $SECURETRACK_SCHEDULER (local workers), and --debug off (clikit.isolate)."""
    from clikit import isolate

    isolate(monkeypatch, tmp_path)
    return tmp_path


@pytest.fixture(scope="session")
def flights(tmp_path_factory):
    """``flights(scenario)``: the scenario of the every-scenario table flown once per session
    (scenariokit.fly: every command that runs there, each file shown and plotted)."""
    from scenariokit import fly

    flown = {}

    def flight(scenario: str):
        if scenario not in flown:
            directory = tmp_path_factory.mktemp(scenario.replace(" ", "-"))
            flown[scenario] = fly(scenario, directory)
        return flown[scenario]

    return flight
