"""The three commissioned usage lines, run exactly as written in a fresh directory, as real
processes through the installed console script:

    securetrack sweep config.yaml
    securetrack simulate --policy optimal
    securetrack plot results.h5

config.yaml is a tiny scenario named ``results``, so the sweep writes results/results.h5
(sweep's default output, results/<name>.h5) and ``plot results.h5`` finds it there.
``simulate --policy optimal`` runs the built-in paper scenario at its defaults (alpha = 0.2,
D = 0, 100 runs x 600 steps): a few seconds.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from securetrack_cli.scenario.load import default_scenario, load_config
from securetrack_cli.bound.reference import j_est_reference
from securetrack_cli.store.files import read_simulate, read_sweep

from clikit import run, run_process

CONFIG = """\
name: results
wait: [0, 1]
alpha: [0.2, 0.8]
grid:
  p: {start: 0.0, stop: 1.0, step: 0.25}
  q: {start: 0.0, stop: 1.0, step: 0.25}
"""


def _run(line: str, cwd: Path) -> tuple[str, str]:
    """``line`` run through the console script (clikit.console_script) in ``cwd``: its
    (stdout, stderr), after checking that it succeeded."""
    args = line.split()
    assert args[0] == "securetrack"
    rc, out, err = run_process(*args[1:], console=True, cwd=cwd, timeout=600,
                               stdin=subprocess.DEVNULL)
    assert rc == 0, (line, out, err)
    assert "Traceback" not in err
    return out, err


@pytest.mark.slow
def test_the_three_usage_lines_in_a_fresh_directory(tmp_path):
    (tmp_path / "config.yaml").write_text(CONFIG, encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]

    # 1. the sweep: a valid file whose J agrees with the plain reference solver and whose
    #    optima are the paper's (Fig. 2: all-GPS at alpha = 0.2, all-camera at 0.8, D = 0)
    out, _err = _run("securetrack sweep config.yaml", tmp_path)
    assert "wrote results/results.h5" in out
    s = read_sweep(tmp_path / "results" / "results.h5")  # verifies every checksum
    problem = load_config(tmp_path / "config.yaml").system()
    for i, k, ip, iq in [(0, 0, 1, 2), (1, 1, 3, 1)]:
        want = j_est_reference(problem, s.p[ip], s.q[iq], s.alpha[k], int(s.wait[i]))
        assert s.J[i, k, ip, iq] == pytest.approx(want, rel=1e-6)
    assert (s.p_star[0, 0], s.q_star[0, 0]) == (0.0, 1.0)
    assert (s.p_star[0, 1], s.q_star[0, 1]) == (1.0, 0.0)

    # 2. the simulation on the built-in scenario: alpha = 0.2, D = 0, optimal = all-GPS
    out, _err = _run("securetrack simulate --policy optimal", tmp_path)
    assert out.startswith("alpha = 0.2, D = 0, 100 runs x 600 steps")
    sim = read_simulate(tmp_path / "results" / "paper-fig2-simulate.h5")
    assert (sim.alpha, sim.wait, sim.runs, sim.steps) == (0.2, 0, 100, 600)
    opt = sim.policies["optimal"]
    assert (opt.p, opt.q) == (0.0, 1.0)
    j_ref = j_est_reference(default_scenario().system(), 0.0, 1.0, 0.2, 0)
    assert opt.J_bound == pytest.approx(j_ref, rel=1e-6)
    settled = opt.trace_cov[:, sim.time >= 10.0].mean()
    assert settled == pytest.approx(j_ref, rel=0.03)  # the bound holds within MC error
    assert np.mean(opt.attack) == pytest.approx(0.2, abs=0.01)  # 60000 draws

    # 3. the plot of "results.h5": found in results/, figures beside it
    out, err = _run("securetrack plot results.h5", tmp_path)
    assert "reading results/results.h5" in err
    written = [Path(line) for line in out.split()]
    plots = tmp_path / "results" / "results-plots"
    assert {tmp_path / p for p in written} == set(plots.iterdir())
    names = {p.name for p in written}
    assert {"fig2-D0.png", "fig2-D1.png", "optimal-cost.png", "regime-map.png"} <= names
    assert any(n.startswith("heatmap-D0-alpha") for n in names)
    for p in plots.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = matplotlib.image.imread(p)
        assert img.ndim == 3 and min(img.shape[:2]) > 200
        assert img[..., :3].std() > 0.05  # something is drawn, not a blank canvas


# --------------------------------------------------------------------------- results/ lookup

TINY = CONFIG.replace("wait: [0, 1]", "wait: [0]").replace("[0.2, 0.8]", "[0.2]")


def test_a_bare_name_is_looked_up_in_results(isolated, capsys):
    Path("config.yaml").write_text(TINY)
    assert run(capsys, "sweep", "config.yaml", "-q", "-j", "1")[0] == 0
    rc, out, err = run(capsys, "show", "results.h5")
    assert rc == 0 and "file       results/results.h5" in out
    assert err.strip() == "results.h5: not in the current directory; reading results/results.h5"


def test_a_file_here_wins_and_paths_are_taken_as_given(isolated, capsys):
    Path("config.yaml").write_text(TINY)
    assert run(capsys, "sweep", "config.yaml", "-q", "-j", "1")[0] == 0
    Path("other.yaml").write_text(TINY.replace("name: results", "name: other"))
    assert run(capsys, "sweep", "other.yaml", "-q", "-j", "1", "-o", "results.h5")[0] == 0
    rc, out, err = run(capsys, "show", "results.h5")  # the one here, not results/results.h5
    assert rc == 0 and "scenario   other" in out and err == ""
    rc, out, err = run(capsys, "show", "sub/results.h5")  # a path is never redirected
    assert rc == 2 and err.strip() == "error: sub/results.h5: no such file"
    rc, out, err = run(capsys, "show", "missing.h5")
    assert rc == 2 and err.strip() == "error: missing.h5: no such file"
