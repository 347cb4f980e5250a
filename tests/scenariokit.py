"""The command-by-scenario table of tests/test_every_scenario.py, and flying it.

* The table: SCENARIOS (the repository's configs on coarse grids: two values of alpha, one
  or two of D, p and q in steps of 0.25, three short Monte Carlo runs, and a bursty
  variant of the paper's), CELLS (every command, each simulate policy a cell of its own)
  and :func:`expected` (runs, or a fragment of its one-line refusal).
* :func:`fly` runs every cell that runs on a scenario once, in one directory: sweep,
  optimize, optimize --robust, ONE simulate flying every policy that runs there (from
  the sweep file where there is one; and `optimal` once more alone, through the sweep
  cache), detect, the trajectory flight, the game (at budget GAME_BUDGET), the stealthy
  reach's frontier and optimize's reach-limited policies (a stealthy S1); then ``show``
  and ``show --json`` of every file and ``plot`` of one file of each kind, keeping what
  each printed, every figure drawn and what would make one of each kind misread (a
  :class:`Flight`). tests/conftest.py's ``flights`` flies each scenario once per
  session, for the table's tests and for tests/test_own_scenario.py (the fixed-wing).
* :func:`cell_args` and :class:`Counter`: one refused cell alone, and the calls of the
  functions that compute, to show that a refusal computes nothing.

Where a sweep exists, optimize starts from it and the robust policies are its grid's (the
continuous forms and the optimiser's own start grid have their own tests). ``detect``
runs with a bias on S1's first measured state and a chi2 detector added (the shipped
configs have no detector, which detect refuses).
"""
from __future__ import annotations

import contextlib
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.figure
import pytest
import yaml

from clikit import isolate
from figurecheck import figure_faults

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

COARSE = {"alpha": [0.2, 0.3], "grid": {"p": {"start": 0.0, "stop": 1.0, "step": 0.25},
                                         "q": {"start": 0.0, "stop": 1.0, "step": 0.25}}}
SHORT = {"runs": 3, "duration": 6.0}

#: scenario -> (file in configs/, changes, wait values)
#: (two values of D where a second one reaches other code: the paper's D = 0 and 1 kernels,
#: gaps in the D axis, a camera slower than the rest; one elsewhere, since every D costs
#: an optimisation and a row of figures; the fixed-wing flies 12 s, past the settling
#: time, so its tracking-error figure starts there: tests/test_own_scenario.py)
SCENARIOS = {
    "paper-fig2": ("paper-fig2.yaml", {}, [0, 1]),
    "quick": ("quick.yaml", {}, [0]),
    "realistic": ("realistic.yaml", {}, [0, 2]),
    "three-sensors": ("three-sensors.yaml", {}, [0, 2]),
    "paper bursty": ("paper-fig2.yaml", {"attack": {"model": "bursty", "correlation": 0.5}},
                     [0]),
    "nonlinear-demo": ("nonlinear-demo.yaml", {}, [0]),
    "fixed-wing": ("fixed-wing.yaml", {"simulation": {"duration": 12.0}}, [0]),
}
POLICIES = ("optimal", "gps", "camera", "periodic", "p=0.3,q=0.6", "adaptive", "robust")
#: Policies flown beside POLICIES where they are other words: the fixed-wing's S2 by its
#: own name (`camera` is accepted for it too).
OWN_WORDS = {"fixed-wing": ("vo_camera",)}
ROBUST = "0.2:0.3"
#: The trajectory controller and the EKF (with --policy gps): the nonlinear plant only.
FLIGHT = "simulate --controller trajectory --estimator ekf"
#: The strategic jammer's budget of the `game` cell (the shipped configs have no
#: attack.strategic).
GAME_BUDGET = "0.3"
#: The stealthy reach's cells: S1 spoofed by a stealthy spoofer at this level, a chi2
#: detector (:func:`with_stealthy`), the trade-off at this limit [m].
STEALTH = "stealth --frontier"
REACH_LIMIT = "optimize --reach-limit"
LEVEL, LIMIT = "0.02", "5"
CELLS = ("sweep", "optimize", "optimize --robust",
         *(f"simulate --policy {p}" for p in POLICIES), "detect", FLIGHT, "game", STEALTH,
         REACH_LIMIT)
#: The scenarios whose simulation.plant is nonlinear (the others refuse FLIGHT).
NONLINEAR = ("nonlinear-demo",)
LINEAR_PLANT = "needs the nonlinear plant"

TWO_ONLY = "(p, q) policies are for two selectable sensors"
#: What each cell does on a scenario with three selectable sensors (all others run).
REFUSED_FOR_THREE = {
    "sweep": "the p-q sweep needs exactly two selectable sensors",
    "optimize --robust": "--robust: robust policies are (p, q) policies of two",
    "simulate --policy periodic": TWO_ONLY,
    "simulate --policy p=0.3,q=0.6": TWO_ONLY,
    "simulate --policy adaptive": "--policy adaptive: the adaptive policy flies (p, q) of two",
    "simulate --policy robust": "--policy robust: the robust policy flies (p, q) of two",
    "game": "the game's policy is a (p, q) policy of two selectable sensors",
    STEALTH: "--frontier: the (p, q) grid is for two selectable sensors",
}
#: What the stealthy cells say on a nonlinear plant (its stealthy spoof is refused where
#: the scenario is read).
STEALTH_LINEAR = "stealthy pushes along the linear closed loop"

#: `optimal` alone without --sweep: the one slice through the sweep cache (the one
#: simulate takes it, and the robust policy, from the sweep file)
FROM_CACHE = "simulate --policy optimal"
#: The file each command writes; the simulate policies' cells are one command.
OUTPUT = {"sweep": "sweep.h5", "optimize": "optimize.h5",
          "optimize --robust": "optimize_robust.h5", "simulate": "simulate.h5",
          FROM_CACHE: "optimal.h5", "detect": "detect.h5", FLIGHT: "flight.h5",
          "game": "game.h5", STEALTH: "stealth.h5", REACH_LIMIT: "optimize_reach.h5"}
#: The files plotted: one of each kind (the optimize file with its robust group, and with
#: its reach-limited policies).
PLOTTED = ("sweep.h5", "optimize_robust.h5", "simulate.h5", "detect.h5", "game.h5",
           "stealth.h5", "optimize_reach.h5")
#: The scenarios whose figures a flight keeps (tests/test_own_scenario.py reads their
#: words); the others' are dropped once written.
FIGURES_KEPT = ("fixed-wing",)


def expected(scenario: str, cell: str) -> str | None:
    """None: the cell runs; else a fragment of its one-line refusal."""
    if cell == FLIGHT:
        return None if scenario in NONLINEAR else LINEAR_PLANT
    if cell in (STEALTH, REACH_LIMIT) and scenario in NONLINEAR:
        return STEALTH_LINEAR
    return REFUSED_FOR_THREE.get(cell) if scenario == "three-sensors" else None


def runs(scenario: str) -> list[str]:
    """The cells that run on ``scenario``."""
    return [c for c in CELLS if expected(scenario, c) is None]


def refused() -> list[tuple[str, str]]:
    """Every (scenario, cell) of the table that is refused."""
    return [(s, c) for s in SCENARIOS for c in CELLS if expected(s, c) is not None]


def command_of(cell: str) -> str:
    """The command of the flight that runs ``cell`` (every simulate policy: "simulate")."""
    return "simulate" if cell.startswith("simulate --policy") else cell


def _merge(data: dict, changes: dict) -> None:
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            _merge(data[key], value)
        else:
            data[key] = value


def write_config(directory: Path, name: str) -> Path:
    """The scenario ``name`` of the table as a YAML file in ``directory``."""
    file, changes, wait = SCENARIOS[name]
    data = yaml.safe_load((CONFIGS / file).read_text(encoding="utf-8"))
    data.update(COARSE, wait=wait)
    data["name"] = name.replace(" ", "-")
    sim = data.setdefault("simulation", {})
    sim.update(SHORT)
    sim.pop("alpha", None)
    sim.pop("wait", None)
    _merge(data, changes)
    path = directory / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def with_spoof(cfg: Path) -> Path:
    """The scenario with a bias on S1's first measured state and a chi2 detector (detect
    needs a detector; the other cells fly the scenario as shipped)."""
    from securetrack_cli.scenario.integrity import measured_names
    from securetrack_cli.scenario.load import load_config

    sc = load_config(cfg)
    system = sc.system()
    s1 = system.sensors[system.selectable[0]]
    data = yaml.safe_load(cfg.read_text(encoding="utf-8"))
    data["simulation"].update(
        spoof={"sensor": s1.name, "kind": "bias",
               "states": [measured_names(s1, sc.plant().states)[0]], "start": 2.0,
               "bias": [3.0]},
        detector={"type": "chi2"})
    path = cfg.with_name(cfg.stem + "-spoofed.yaml")
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def with_stealthy(cfg: Path) -> Path:
    """The scenario with a stealthy spoofer on every row of S1 (at LEVEL) and a chi2
    detector, for the stealthy reach's cells."""
    from securetrack_cli.scenario.load import load_config

    system = load_config(cfg).system()
    data = yaml.safe_load(cfg.read_text(encoding="utf-8"))
    data["simulation"].update(
        spoof={"sensor": system.sensors[system.selectable[0]].name, "kind": "stealthy",
               "level": float(LEVEL)},
        detector={"type": "chi2"})
    path = cfg.with_name(cfg.stem + "-stealthy.yaml")
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def policy_label(cfg: Path, policy: str) -> str:
    """The name ``policy`` carries in the simulate file: `gps` and `camera` are S1's and
    S2's own names."""
    from securetrack_cli.scenario.load import load_config

    system = load_config(cfg).system()
    s1, s2 = (system.sensors[i].name for i in system.selectable[:2])
    return {"gps": s1, "camera": s2}.get(policy, policy)


def cell_args(cell: str, cfg: Path) -> list:
    """The command line of ``cell`` alone on ``cfg`` (no sweep file beside it)."""
    out = OUTPUT.get(cell, f"{cell.split()[-1]}.h5")
    if cell == "detect":
        return ["detect", with_spoof(cfg), "--policy", "gps", "-o", out]
    if cell == "sweep":
        return ["sweep", cfg, "-o", out, "-j", "1"]
    if cell == "optimize":
        return ["optimize", cfg, "-o", out, "-j", "1"]
    if cell == "optimize --robust":
        return ["optimize", cfg, "--robust", ROBUST, "-o", out, "-j", "1"]
    if cell == FLIGHT:
        return ["simulate", cfg, "--policy", "gps", *cell.split()[1:], "-o", out, "-j", "1"]
    if cell == "game":
        return ["game", cfg, "--budget", GAME_BUDGET, "-o", out, "-j", "1"]
    if cell == STEALTH:
        return ["stealth", with_stealthy(cfg), "--policy", "gps", "--frontier",
                "--reach-limit", LIMIT, "-o", out, "-j", "1"]
    if cell == REACH_LIMIT:
        return ["optimize", with_stealthy(cfg), "--reach-limit", LIMIT, "-o", out, "-j", "1"]
    policy = cell.split()[-1]
    robust = ["--robust", ROBUST] if policy == "robust" else []
    return ["simulate", cfg, "--policy", policy, *robust, "-o", out, "-j", "1"]


class Counter:
    """Counts the calls of the functions that compute (the bound, the Monte Carlo, the
    kernels' compilation), wrapping them in place."""

    TARGETS = (("securetrack_cli.bound.solve", "j_est_matrices"),
               ("securetrack_cli.bound.solve", "_paper_points"),
               ("securetrack_cli.simulation.montecarlo", "run_policies"),
               ("securetrack_cli.bound.kernels.compile", "ensure_compiled"))

    def __init__(self, monkeypatch):
        import importlib

        self.calls = 0
        for module, name in self.TARGETS:
            mod = importlib.import_module(module)
            original = getattr(mod, name)

            def counted(*args, _original=original, **kwargs):
                self.calls += 1
                return _original(*args, **kwargs)

            monkeypatch.setattr(mod, name, counted)


@dataclass(frozen=True)
class Ran:
    """One command line and what it did: exit code, stdout, stderr."""

    args: tuple
    rc: int
    out: str
    err: str


@dataclass
class Flight:
    """A scenario flown: its config, the commands run (by name, see OUTPUT), ``show`` and
    ``show --json`` of every file written, ``plot`` of PLOTTED, and on FIGURES_KEPT every
    figure drawn (by its name in the plot directory, e.g. "trajectories")."""

    scenario: str
    directory: Path
    config: Path
    commands: dict[str, Ran] = field(default_factory=dict)
    shown: dict[str, tuple[Ran, Ran]] = field(default_factory=dict)
    plotted: dict[str, Ran] = field(default_factory=dict)
    figures: dict[str, matplotlib.figure.Figure] = field(default_factory=dict)
    #: one figure of each kind drawn (by its name): what would make it misread
    #: (tests/figurecheck.py)
    faults: dict[str, list[str]] = field(default_factory=dict)

    def ran(self, cell: str) -> Ran:
        return self.commands[command_of(cell)]

    def written(self) -> list[str]:
        """The files the commands wrote (exit 0), in the order they ran."""
        return [OUTPUT[name] for name, r in self.commands.items()
                if r.rc == 0 and (self.directory / OUTPUT[name]).is_file()]

    def json(self, file: str) -> dict:
        return json.loads(self.shown[file][1].out)


def run_cli(*args) -> Ran:
    """The CLI in this process with its streams captured (no capsys: a flight outlives a
    test)."""
    from securetrack_cli import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return Ran(tuple(str(a) for a in args), rc, out.getvalue(), err.getvalue())


def _commands(scenario: str, cfg: Path) -> dict[str, list]:
    """The command line of each command that runs on ``scenario`` (by name, see OUTPUT)."""
    cells = runs(scenario)
    start = ["--sweep", OUTPUT["sweep"]] if "sweep" in cells else []
    policies = [c.split()[-1] for c in cells if c.startswith("simulate --policy")]
    policies += OWN_WORDS.get(scenario, ())
    robust = ["--robust", ROBUST] if "robust" in policies else []
    commands = {
        "sweep": ["sweep", cfg, "-j", "1"],
        "optimize": ["optimize", cfg, *start, "-j", "1"],
        "optimize --robust": ["optimize", cfg, "--robust", ROBUST, *start, "-j", "1"],
        "simulate": ["simulate", cfg, *(a for p in policies for a in ("--policy", p)),
                     *robust, *start, "-j", "1"],
        FROM_CACHE: ["simulate", cfg, "--policy", "optimal", "-j", "1"],
        "detect": ["detect", with_spoof(cfg), "--policy", "gps"],
        FLIGHT: ["simulate", cfg, "--policy", "gps", *FLIGHT.split()[1:], "-j", "1"],
        "game": ["game", cfg, "--budget", GAME_BUDGET, "-j", "1"],
        STEALTH: ["stealth", with_stealthy(cfg), "--policy", "gps", "--frontier",
                  "--reach-limit", LIMIT, "-j", "1"],
        REACH_LIMIT: ["optimize", with_stealthy(cfg), "--reach-limit", LIMIT, *start,
                      "-j", "1"],
    }
    wanted = {command_of(c) for c in cells} | ({FROM_CACHE} if start else set())
    return {name: [*args, "-o", OUTPUT[name]] for name, args in commands.items()
            if name in wanted}


def fly(scenario: str, directory: Path) -> Flight:
    """Every cell that runs on ``scenario``, in ``directory`` (its own cache there), then
    show, show --json and plot; a command that fails is recorded, not raised."""
    with pytest.MonkeyPatch.context() as mp:
        isolate(mp, directory)
        mp.setenv("SECURETRACK_CACHE_DIR", str(directory / "cache"))
        cfg = write_config(directory, scenario)
        flight = Flight(scenario, directory, cfg)
        save = matplotlib.figure.Figure.savefig

        def keep(fig, fname, *args, **kwargs):  # plot writes each figure once, as .NAME.*
            name = Path(str(fname)).name.split(".")[1]
            if scenario in FIGURES_KEPT:
                flight.figures[name] = fig
            fig.set_dpi(kwargs.get("dpi", fig.dpi))  # laid out as saved: its extents, read
            done = save(fig, fname, *args, **kwargs)  # after the save, are the image's
            kind = re.sub(r"\d+(\.\d+)?", "#", name)  # heatmap-D#-alpha#: one of each kind
            if kind not in {re.sub(r"\d+(\.\d+)?", "#", n) for n in flight.faults}:
                flight.faults[name] = figure_faults(fig, drawn=True)
            return done

        mp.setattr(matplotlib.figure.Figure, "savefig", keep)
        for name, args in _commands(scenario, cfg).items():
            flight.commands[name] = run_cli(*args)
        for file in flight.written():
            flight.shown[file] = (run_cli("show", file), run_cli("show", file, "--json"))
        for file in (f for f in PLOTTED if f in flight.written()):
            flight.plotted[file] = run_cli("plot", file, "-o", Path("plots") / Path(file).stem)
    return flight
