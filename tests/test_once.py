"""A command does each thing once: ``show`` and ``plot`` open their file once (the crash
probe's child aside), ``simulate`` and ``detect`` build the Monte Carlo's inputs and solve
the tracker's LQR once, whatever policies they fly."""
from __future__ import annotations

import h5py
import pytest

from clikit import GRID, run

CONFIG = ("name: once\nwait: [0]\nalpha: [0.2, 0.5]\n" + GRID
          + "simulation:\n  runs: 3\n  duration: 3.0\n"
          "  spoof: {sensor: gps, kind: bias, states: [x], start: 1.0, bias: [2.0]}\n"
          "  detector: {type: chi2}\n")


class Count:
    """Counts the calls of ``owner.name`` (a function or classmethod) that ``which(*args)``
    picks (default: all), calling through."""

    def __init__(self, monkeypatch, owner, name, which=lambda *args: True):
        self.calls = 0
        original = getattr(owner, name)

        def counted(*args, **kwargs):
            self.calls += which(*args)
            return original(*args, **kwargs)

        if isinstance(owner.__dict__.get(name), classmethod):
            monkeypatch.setattr(owner, name, classmethod(
                lambda cls, *a, **k: counted(*a, **k)))
        else:
            monkeypatch.setattr(owner, name, counted)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One simulate and one optimize file (made once for the module)."""
    from securetrack_cli.cli import main

    here = tmp_path_factory.mktemp("once")
    cfg = here / "once.yaml"
    cfg.write_text(CONFIG)
    for args in (["simulate", cfg, "--policy", "optimal", "--policy", "gps", "-o",
                  here / "sim.h5"],
                 ["optimize", cfg, "-o", here / "opt.h5", "--robust", "0.2:0.5"]):
        assert main([str(a) for a in args] + ["-q", "-j", "1", "--cache-dir",
                                              str(here / "cache")]) == 0
    return here


@pytest.fixture
def files(made, isolated):
    """The test runs beside the module's files, in a directory of its own."""
    for name in ("once.yaml", "sim.h5", "opt.h5"):
        (isolated / name).write_bytes((made / name).read_bytes())
    return isolated / "once.yaml"


@pytest.mark.parametrize("args", [["show"], ["show", "--check"], ["show", "--json"],
                                  ["plot"]])
@pytest.mark.parametrize("name", ["sim.h5", "opt.h5"])
def test_reading_commands_open_their_file_once(files, capsys, monkeypatch, args, name):
    opens = Count(monkeypatch, h5py, "File")
    rc, out, err = run(capsys, args[0], name, *args[1:])
    assert rc == 0, err
    assert opens.calls == 1, f"{' '.join(args)} {name} opened it {opens.calls} times"


@pytest.mark.parametrize("command", ["simulate", "detect"])
def test_the_inputs_and_the_tracker_are_made_once(files, capsys, monkeypatch, command):
    from securetrack_cli.simulation import inputs, tracker

    made = Count(monkeypatch, inputs.SimulationInputs, "from_scenario")
    # the quadrotor's 12 states (the Monte Carlo kernel's warm-up flies a plant of its own)
    lqr = Count(monkeypatch, tracker, "lqr_steady_state", lambda a, *rest: a.shape[0] == 12)
    rc, out, err = run(capsys, command, files, "--policy", "optimal", "--policy", "gps",
                       "--policy", "camera", "-o", f"{command}-again.h5",
                       *(["-q", "-j", "1"] if command == "simulate" else []))
    assert rc == 0, err
    assert (made.calls, lqr.calls) == (1, 1), (made.calls, lqr.calls)
