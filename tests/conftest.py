"""Session set-up and the shared fixtures.

* Parallel by default: ``pytest`` on the whole suite (no test paths given) runs on two
  pytest-xdist workers (``-n 2``), each test module on one worker (its module fixtures
  computed once; modules that share a session fixture name one ``xdist_group``). ``-n N``
  chooses, ``-n 0`` or ``-p no:xdist`` runs in this process, as does any run given test
  paths (``pytest tests/test_x.py``).
* The compiled kernels (the bound solver, its derivatives, the general solver, the Monte
  Carlo) are compiled before any test starts, two at a time in two processes: numba
  caches the machine code on disk beside each module, so the tests, their CLI
  subprocesses and loky workers only load it (a cold cache costs one compile of each,
  about 30 s of CPU, instead of one per process that first needs it).

``isolated`` runs a test in its own empty directory with none of securetrack's
environment variables; a module that runs the CLI opts in with
``pytestmark = pytest.mark.usefixtures("isolated")``.
"""
import os
import subprocess
import sys

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Hypothesis draws the same examples on every run (CI must not fail on a draw it never
# made before); HYPOTHESIS_PROFILE=explore searches afresh, with a new seed each run.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

#: workers of a whole-suite run
WORKERS = 2
#: the kernels compiled at the start (module, name), one process per group (a group in
#: order: the derivatives reuse the bound solver's compiled maps), the groups about equal
#: (with an empty cache here: 41 s for both against 29 s and 51 s with the integrity
#: loop in the second)
KERNEL_GROUPS = ((("securetrack_cli.bound.kernels.compile", "PAPER"),
                  ("securetrack_cli.bound.kernels.compile", "ADJOINT"),
                  ("securetrack_cli.simulation.plant", "RIGID_BODY"),
                  ("securetrack_cli.simulation.montecarlo", "INTEGRITY")),
                 (("securetrack_cli.bound.kernels.compile", "GENERAL"),
                  ("securetrack_cli.simulation.montecarlo", "SIMULATION"),
                  ("securetrack_cli.bound.kernels.compile", "GENERAL_ADJOINT")))
#: compiles (or loads) the kernels named by its arguments, "module:name" each
COMPILE = """\
import sys
from importlib import import_module
from securetrack_cli.bound.kernels.compile import ensure_compiled
for arg in sys.argv[1:]:
    module, name = arg.split(":")
    ensure_compiled(getattr(import_module(module), name))
"""


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """``-n 2 --dist loadgroup`` for a whole-suite run, unless told otherwise."""
    if hasattr(config, "workerinput"):  # a worker parses the command line, not our choice
        config.option.loadgroup = config.workerinput.get("loadgroup", config.option.loadgroup)
        return
    if not config.pluginmanager.has_plugin("xdist"):
        return
    whole_suite = config.args_source == pytest.Config.ArgsSource.TESTPATHS
    if config.option.numprocesses is None and whole_suite and not config.option.usepdb:
        config.option.numprocesses = WORKERS
    if config.option.numprocesses and config.option.dist == "no":
        config.option.dist = "loadgroup"


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """(xdist, in the run that starts the workers) tell each worker whether the tests go
    out by group: it sends each test's group only then."""
    node.workerinput["loadgroup"] = node.config.option.dist == "loadgroup"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Each module is one xdist group unless it names one (see the module docstring)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


def pytest_sessionstart(session):
    """Compile what numba's cache lacks, each group of KERNEL_GROUPS in a process of its
    own, all at once; every process of the run then loads the kernels from the cache
    (xdist starts its workers after this, in the process that ran it)."""
    if hasattr(session.config, "workerinput") or session.config.option.collectonly:
        return
    from importlib import import_module

    from clikit import env
    from securetrack_cli.bound.kernels.compile import is_compiled

    missing = [[f"{module}:{name}" for module, name in group
                if not is_compiled(getattr(import_module(module), name))]
               for group in KERNEL_GROUPS]
    procs = [subprocess.Popen([sys.executable, "-c", COMPILE, *group], env=env(),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for group in missing if group]
    for proc in procs:
        out, _ = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"compiling the kernels failed:\n{out}")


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
