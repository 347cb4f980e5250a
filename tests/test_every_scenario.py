"""Every command on every scenario: each cell of the command-by-scenario table either runs
(exit 0, its file written, each simulate policy in the file) or is refused in one line
naming the option, before anything is computed (exit 2); no cell ends in an internal
error. Every file written shows as text and as JSON, and one file of each kind plots. The
table of what runs on which scenario (docs/commands.md) is this test's expectation table, rendered
(so the two cannot drift apart).

The table and how a scenario is flown (every cell that runs there once, the simulate
policies in one run): tests/scenariokit.py; each scenario is flown once per session
(tests/conftest.py's ``flights``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clikit import run
from scenariokit import (CELLS, FLIGHT, FROM_CACHE, OUTPUT, PLOTTED, SCENARIOS, Counter, cell_args,
                         command_of, expected, policy_label, refused, runs, write_config)

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ROOT / "docs" / "commands.md"

#: the flights are shared with tests/test_own_scenario.py: one worker flies them
pytestmark = pytest.mark.xdist_group("flights")


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_cell_that_runs_there_runs(scenario, flights):
    flight = flights(scenario)
    for cell in runs(scenario):
        ran = flight.ran(cell)
        where = f"{scenario} / {cell}: {' '.join(ran.args)}"
        assert ran.rc == 0, f"{where}: exit {ran.rc}: {ran.err}"
        assert "internal error" not in ran.err and "Traceback" not in ran.err, where
        assert (flight.directory / OUTPUT[command_of(cell)]).is_file(), where
        if cell.startswith("simulate --policy"):  # its row in the one simulate file
            label = policy_label(flight.config, cell.split()[-1])
            assert label in flight.json("simulate.h5")["simulate"]["policies"], where
    if FROM_CACHE in flight.commands:  # the optimum of the slice: the file's, the cache's
        ran = flight.commands[FROM_CACHE]
        assert ran.rc == 0, f"{scenario} / {FROM_CACHE}: {ran.err}"
        alone = flight.json(OUTPUT[FROM_CACHE])["simulate"]["policies"]["optimal"]
        assert alone == flight.json("simulate.h5")["simulate"]["policies"]["optimal"]
    if FLIGHT in runs(scenario):
        flown = flight.json(OUTPUT[FLIGHT])["config"]["simulation"]
        assert (flown["controller"], flown["estimator"]) == ("trajectory", "ekf"), flown


@pytest.mark.parametrize("scenario, cell", refused())
def test_a_refused_cell_is_one_line_before_computing(scenario, cell, isolated, capsys,
                                                     monkeypatch):
    cfg = write_config(isolated, scenario)
    args = cell_args(cell, cfg)
    counter = Counter(monkeypatch)
    rc, out, err = run(capsys, *args)
    where = f"{scenario} / {cell}"
    assert rc == 2 and len(err.strip().splitlines()) == 1, f"{where}: {err}"
    assert "internal error" not in err and "Traceback" not in err, f"{where}: {err}"
    assert expected(scenario, cell) in err, f"{where}: {err}"
    assert counter.calls == 0, f"{where}: computed before refusing"
    assert not Path(args[args.index("-o") + 1]).exists()


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_file_shows_as_text_and_json(scenario, flights):
    flight = flights(scenario)
    assert flight.shown.keys() == {OUTPUT[name] for name in flight.commands}
    for file, (text, doc) in flight.shown.items():
        assert text.rc == 0 and text.out.startswith(f"file       {file}"), \
            f"{scenario} / show {file}: {text.err}"
        assert doc.rc == 0, f"{scenario} / show --json {file}: {doc.err}"
        got = flight.json(file)
        assert got["scenario"] == flight.config.stem and got["groups"], got


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_one_file_of_each_kind_plots(scenario, flights):
    flight = flights(scenario)
    assert flight.plotted.keys() == {f for f in PLOTTED if f in flight.shown}
    assert "simulate.h5" in flight.plotted
    for file, ran in flight.plotted.items():
        assert ran.rc == 0 and ran.out.strip(), f"{scenario} / plot {file}: {ran.err}"
        drawn = ran.out.split()
        assert all((flight.directory / line).is_file() for line in drawn), drawn


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_figure_reads_true(scenario, flights):
    """No offset on an axis, no repeated ticks, nothing outside the canvas, one title per
    panel, every legend entry drawn (tests/figurecheck.py), in every figure of the flight."""
    flight = flights(scenario)
    assert {"trajectories", "covariance", "detect_roc"} <= set(flight.faults)
    bad = {name: faults for name, faults in flight.faults.items() if faults}
    assert not bad, f"{scenario}: {bad}"


def test_the_api_on_every_scenario(tmp_path, monkeypatch):
    """The API functions take every scenario they mean something for, and refuse the rest
    with the same one-line UserError, before computing."""
    import securetrack_cli as st

    monkeypatch.chdir(tmp_path)
    three = st.load_scenario(str(write_config(tmp_path, "three-sensors")))
    bursty = st.load_scenario(str(write_config(tmp_path, "paper bursty")))
    counter = Counter(monkeypatch)
    for call in (lambda: st.j_est(0.5, 0.5, alpha=0.3, wait=0, scenario=three),
                 lambda: st.j_est_grid([0.5], [0.5], alpha=0.3, wait=0, scenario=three),
                 lambda: st.run_sweep(three),
                 lambda: st.run_optimize(three, robust="0.2:0.3"),
                 lambda: st.run_simulation(three, policies=["periodic"]),
                 lambda: st.run_simulation(three, policies=["adaptive"])):
        with pytest.raises(st.UserError, match="two selectable sensors|(p, q) of two"):
            call()
    assert counter.calls == 0
    P = np.array([[0.5, 0.25, 0.25], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5]])
    j3 = st.j_est_policies(P, alpha=0.3, wait=0, scenario=three)
    assert np.isfinite(j3) and j3 > 0
    pq = np.array([[0.7, 0.3], [0.6, 0.4]])  # p = 0.3, q = 0.6
    assert st.j_est_policies(pq, alpha=0.3, wait=1, scenario=bursty) == pytest.approx(
        st.j_est(0.3, 0.6, alpha=0.3, wait=1, scenario=bursty), rel=1e-12)


def _table(scenarios=SCENARIOS) -> str:
    head = "| scenario | " + " | ".join(f"`{c}`" for c in CELLS) + " |"
    rule = "|---" * (len(CELLS) + 1) + "|"
    rows = [f"| {name} | " + " | ".join("yes" if expected(name, c) is None else "refused"
                                        for c in CELLS) + " |" for name in scenarios]
    return "\n".join([head, rule, *rows])


def test_the_commands_page_table_is_this_tests_expectation():
    text = COMMANDS.read_text(encoding="utf-8")
    begin, end = "<!-- what runs on which scenario -->", "<!-- end of what runs -->"
    assert begin in text and end in text
    table = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert table == _table(), "docs/commands.md's table differs; it should read:\n" + _table()
