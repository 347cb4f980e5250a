"""Every command on every scenario: each cell of the command-by-scenario table either runs
(exit 0) or is refused in one line naming the option, before anything is computed (exit 2);
no cell ends in an internal error. The README's table of what runs on which scenario is
this test's expectation table, rendered (so the two cannot drift apart).

The scenarios are the repository's configs on coarse grids (two values of alpha, one or
two of D, p and q in steps of 0.25, three short Monte Carlo runs) and a bursty variant of
the paper's.
Where a sweep exists, optimize starts from it and robust policies are its grid's (the
continuous forms and the optimizer's own start grid have their own tests). ``detect`` runs
on each scenario with a bias on S1's first measured state and a chi2 detector added (the
shipped configs have no detector, which detect refuses).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from clikit import run

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
README = ROOT / "README.md"

COARSE = {"alpha": [0.2, 0.3], "grid": {"p": {"start": 0.0, "stop": 1.0, "step": 0.25},
                                         "q": {"start": 0.0, "stop": 1.0, "step": 0.25}}}
SHORT = {"runs": 3, "duration": 6.0}

#: scenario -> (file in configs/, changes, wait values)
#: (two values of D where a second one reaches other code: the paper's D = 0 and 1 kernels,
#: gaps in the D axis, a camera slower than the rest; one elsewhere, since every D costs
#: an optimization and a row of figures)
SCENARIOS = {
    "paper-fig2": ("paper-fig2.yaml", {}, [0, 1]),
    "quick": ("quick.yaml", {}, [0]),
    "realistic": ("realistic.yaml", {}, [0, 2]),
    "three-sensors": ("three-sensors.yaml", {}, [0, 2]),
    "paper bursty": ("paper-fig2.yaml", {"attack": {"model": "bursty", "correlation": 0.5}},
                     [0]),
    "nonlinear-demo": ("nonlinear-demo.yaml", {}, [0]),
    "fixed-wing": ("fixed-wing.yaml", {}, [0]),
}
POLICIES = ("optimal", "gps", "camera", "periodic", "p=0.3,q=0.6", "adaptive", "robust")
#: The trajectory controller and the EKF (with --policy gps): the nonlinear plant only.
FLIGHT = "simulate --controller trajectory --estimator ekf"
CELLS = ("sweep", "optimize", "optimize --boundaries exact", "optimize --robust",
         *(f"simulate --policy {p}" for p in POLICIES), "detect", FLIGHT)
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
}


def expected(scenario: str, cell: str) -> str | None:
    """None: the cell runs; else a fragment of its one-line refusal."""
    if cell == FLIGHT:
        return None if scenario in NONLINEAR else LINEAR_PLANT
    return REFUSED_FOR_THREE.get(cell) if scenario == "three-sensors" else None


def _write_config(tmp: Path, name: str) -> Path:
    file, changes, wait = SCENARIOS[name]
    data = yaml.safe_load((CONFIGS / file).read_text(encoding="utf-8"))
    data.update(COARSE, wait=wait, **changes)
    data["name"] = name.replace(" ", "-")
    sim = data.setdefault("simulation", {})
    sim.update(SHORT)
    sim.pop("alpha", None)
    sim.pop("wait", None)
    path = tmp / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


class _Counter:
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


def _with_spoof(cfg: Path) -> Path:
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


def _cell_args(cell: str, cfg: Path, have_sweep: bool) -> list:
    out = f"{cell.replace(' ', '_').replace('--', '').replace('=', '').replace(',', '')}.h5"
    if cell == "detect":
        return ["detect", _with_spoof(cfg), "--policy", "gps", "-o", "detect.h5"]
    if cell == "sweep":
        return ["sweep", cfg, "-o", "sweep.h5"]
    start = ["--sweep", "sweep.h5"] if have_sweep else []
    if cell == "optimize":
        return ["optimize", cfg, "-o", "optimize.h5", *start]
    if cell == "optimize --boundaries exact":  # the slices from the cache, new boundaries
        return ["optimize", cfg, "--boundaries", "exact", "-o", out, *start]
    if cell == "optimize --robust":  # the sweep grid's answer where a sweep exists (fast)
        return ["optimize", cfg, "--robust", "0.2:0.3", "-o", out, *start]
    if cell == FLIGHT:
        return ["simulate", cfg, "--policy", "gps", *cell.split()[1:], "-o", out]
    policy = cell.split()[-1]
    args = ["simulate", cfg, "--policy", policy, "-o", out]
    if policy == "robust":
        args += ["--robust", "0.2:0.3"] + (["--sweep", "sweep.h5"] if have_sweep else [])
    return args


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_command_on_every_scenario(scenario, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SECURETRACK_CACHE_DIR", str(tmp_path / "cache"))
    cfg = _write_config(tmp_path, scenario)
    counter = _Counter(monkeypatch)
    written = []
    for cell in CELLS:
        args = _cell_args(cell, cfg, Path("sweep.h5").exists())
        before = counter.calls
        rc, out, err = run(capsys, *args, *([] if cell == "detect" else ["-q", "-j", "1"]))
        want = expected(scenario, cell)
        where = f"{scenario} / {cell}"
        assert rc in (0, 2), f"{where}: exit {rc}: {err}"
        assert "internal error" not in err and "Traceback" not in err, f"{where}: {err}"
        if want is None:
            assert rc == 0, f"{where}: {err}"
            written.append(Path(args[args.index("-o") + 1]))
        else:
            assert rc == 2 and len(err.strip().splitlines()) == 1, f"{where}: {err}"
            assert want in err, f"{where}: {err}"
            assert counter.calls == before, f"{where}: computed before refusing"
            assert not Path(args[args.index("-o") + 1]).exists()
    for file in written:  # every file from every scenario: show, show --json (and plot below)
        rc, out, err = run(capsys, "show", file)
        assert rc == 0 and out.startswith(f"file       {file}"), f"{scenario} / show {file}: {err}"
        rc, out, err = run(capsys, "show", file, "--json")
        assert rc == 0, f"{scenario} / show --json {file}: {err}"
        doc = json.loads(out)
        assert doc["scenario"] == cfg.stem and doc["groups"], doc
    drawn = [f for f in written if f.stem in ("sweep", "optimize_robust",
                                              "simulate_policy_optimal",
                                              "simulate_policy_adaptive")]
    assert drawn, written
    for file in drawn:  # one file of each kind
        rc, out, err = run(capsys, "plot", file, "-o", tmp_path / "plots" / file.stem)
        assert rc == 0 and out.strip(), f"{scenario} / plot {file}: {err}"
        assert all(Path(line).is_file() for line in out.split())


def test_the_api_on_every_scenario(tmp_path, monkeypatch):
    """The API functions take every scenario they mean something for, and refuse the rest
    with the same one-line UserError, before computing."""
    import securetrack_cli as st

    monkeypatch.chdir(tmp_path)
    three = st.load_scenario(str(_write_config(tmp_path, "three-sensors")))
    bursty = st.load_scenario(str(_write_config(tmp_path, "paper bursty")))
    counter = _Counter(monkeypatch)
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


def test_the_readme_table_is_this_tests_expectation():
    text = (ROOT / "docs" / "commands.md").read_text(encoding="utf-8")
    begin, end = "<!-- what runs on which scenario -->", "<!-- end of what runs -->"
    assert begin in text and end in text
    table = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert table == _table(), "README table differs; it should read:\n" + _table()
