"""``securetrack plot``: every figure a result file supports, from the file alone."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from ..errors import UserError
from .console import FIGURES_KEPT, choices, input_path, interruptible, out
from .options import FORMATS


@interruptible(FIGURES_KEPT)
def plot(
    file: Path = typer.Argument(..., help="A securetrack HDF5 file (sweep, optimize, simulate, detect or study)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output directory (default: <stem>-plots/ next to FILE)."),
    fmt: str = typer.Option("png", "--format", metavar="png|pdf|svg", autocompletion=choices(*FORMATS), help="Image format: png, pdf or svg."),
    dpi: int = typer.Option(150, "--dpi", help="Resolution [dots per inch] (raster parts)."),
    alpha: Optional[List[float]] = typer.Option(None, "--alpha", help="Sweep: draw the J(p, q) heatmaps at this alpha (repeatable; default 3-4 values over the transition region)."),
    paper_scale: bool = typer.Option(False, "--paper-scale", help="Sweep: draw J*/20 on the p*, q* axis as in the paper's Fig. 2."),
    simulate_file: Optional[Path] = typer.Option(None, "--simulate", help="Detect: a simulate file of the same scenario (and seed) whose Monte Carlo share of runs with an alarm is drawn on the exact curves."),
) -> None:
    """Draw the figures of a result file (read only, never recomputed): one image each."""
    from ..plots.optimize import reach_limit_figures, robust_figures
    from ..plots.sweep import sweep_figures
    from ..policy.regimes import sweep_regimes
    from ..store.common import as_umask_says, prepare_directory, probe_readable
    from ..store.files import read_file
    from ..workflows.options import check_choice, check_dpi
    from .text import names_of_file

    file = input_path(file)
    # checked here, not by a typer choice: this typer's usage errors bypass main()'s exit 2
    check_choice(fmt, FORMATS, flags=True, name="format")
    check_dpi(dpi, flags=True)
    probe_readable(file)  # a file that crashes libhdf5 is one line, not a segfault
    found = read_file(file)
    words = names_of_file(found.info)  # the scenario's own names on every axis and legend
    alphas = list(alpha) if alpha else None
    if simulate_file is not None and found.detect is None:
        raise UserError(f"{file}: --simulate draws the Monte Carlo share on a detect file's "
                        "curves, but the file has no /detect group")
    if alphas is not None and found.sweep is None:
        raise UserError(f"{file}: --alpha selects sweep heatmaps, but the file has no /sweep group")
    figures = {}
    try:
        s = found.sweep
        if s is not None:
            figures.update(sweep_figures(s.alpha, s.wait, s.p, s.q, s.J, s.p_star, s.q_star,
                                         s.J_star, regime=sweep_regimes(s.p_star, s.q_star),
                                         alphas=alphas, paper_scale=paper_scale, words=words))
        if found.optimize is not None:
            figures.update(_optimize_plots(found.optimize, words))
            if found.optimize.robust is not None:
                figures.update(robust_figures(found.optimize.robust, words))
            if found.optimize.reach_limited is not None:
                figures.update(reach_limit_figures(found.optimize, words))
        sim = found.simulate
        if sim is not None:
            figures.update(_simulate_plots(sim, words))
        if found.detect is not None:
            figures.update(_detect_plots(found.detect, simulate_file, words))
        if found.study is not None:
            from ..plots.study import study_figures
            from ..scenario.study import parameter_label

            st = found.study
            figures.update(study_figures(st, {p: parameter_label(p, st.scale[p])
                                              for p in st.parameters}))
        if found.game is not None:
            from ..plots.game import game_figures

            figures.update(game_figures(found.game, words))
        if found.stealth is not None:
            from ..plots.stealth import stealth_figures

            figures.update(stealth_figures(found.stealth))
    except ValueError as exc:  # e.g. an --alpha the sweep does not hold (names the nearest)
        raise UserError(f"{file}: {exc}") from None
    directory = output if output is not None else file.parent / f"{file.stem}-plots"
    prepare_directory(directory)
    for name, fig in figures.items():
        target = directory / f"{name}.{fmt}"
        tmp = None
        try:  # write beside the target, rename when complete: never a half-written image
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
            as_umask_says(fd)
            os.close(fd)
            fig.savefig(tmp, format=fmt, dpi=dpi)
            os.replace(tmp, target)
        except OSError as exc:
            raise UserError(f"{target}: cannot write ({exc.strerror or exc})") from None
        finally:
            if tmp is not None and os.path.exists(tmp):
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
        out.print(str(target), markup=False)


def _simulate_plots(sim, words) -> dict:
    """The figures of a simulate file: the Monte Carlo's, steady from the recorded
    simulation.settle on, the spoof's start marked, and with a detector its statistic
    against its threshold per policy that flies a tested sensor."""
    from ..plots.integrity import integrity_figures
    from ..plots.simulate import defence_figures, simulate_figures
    from ..scenario.load import recorded_settle

    settle = recorded_settle(sim.info.config_yaml)
    scenario = _scenario_of(sim.info)
    integrity = None if scenario is None else scenario.simulation
    spoof = None if integrity is None or integrity.spoof is None else integrity.spoof.start
    figures = simulate_figures(sim.time, sim.reference, sim.policies, sim.alpha, sim.wait,
                               words, settle, spoof)
    figures.update(defence_figures(sim, words))
    dc = None if integrity is None else integrity.detector
    if dc is not None and any(run.detection is not None for run in sim.policies.values()):
        note = ("" if dc.type == "chi2" else
                f"the cusum alarms when a sum passes h = {dc.threshold:g}")
        figures.update(integrity_figures(sim, detector_thresholds(scenario), spoof,
                                         dc.hold if dc.on_alarm == "switch" else None,
                                         words, note))
    return figures


def _scenario_of(info):
    """The scenario a file records, or None where its config no longer reads as one."""
    from .console import recorded_scenario

    try:
        return recorded_scenario(info)
    except UserError:
        return None


def detector_thresholds(scenario) -> dict[str, float]:
    """The alarm thresholds of the scenario's detector on its statistic g_k, by legend
    label: chi2's chi2.ppf(1 - false_alarm, b) for the rows b of each tested sensor (and
    of all of them together); none for the cusum, whose alarm is on its sums."""
    from scipy import stats

    dc = scenario.simulation.detector
    if dc is None or dc.type != "chi2":
        return {}
    system = scenario.system()
    rows = {s.name: s.rows for s in system.sensors if s.name in dc.sensors}
    counts = sorted(set(rows.values()) | ({sum(rows.values())} if len(rows) > 1 else set()))
    return {f"threshold ({b} rows, level {dc.false_alarm:g})":
            float(stats.chi2.isf(dc.false_alarm, b)) for b in counts}


def _optimize_plots(o, words) -> dict:
    """The optimize figures of an :class:`~securetrack_cli.data.optimize.OptimizeData`."""
    from ..plots.optimize import optimize_figures

    return optimize_figures(
        o.alpha, o.wait, o.policy, o.J_star, o.usage, o.regime, o.x_grid, o.regime_names,
        o.boundaries["wait"], o.boundaries["alpha"], o.boundaries["regime_above"],
        grid_markers=str(o.attrs.get("start_grid", "")).startswith("sweep"),
        boundary_brackets=np.stack([o.boundaries["alpha_lo"], o.boundaries["alpha_hi"]], -1),
        boundary_points=tuple(o.boundaries[k] for k in ("x_below", "x_above", "J_below",
                                                         "J_above")),
        samples=o.samples, words=words)


def _detect_plots(data, simulate_file, words) -> dict:
    """The detect figures of a file, with a simulate file's Monte Carlo on top."""
    from ..plots.detect import detect_figures
    from ..store.files import read_simulate

    mc = None
    if simulate_file is not None:
        mc = read_simulate(input_path(simulate_file))
        if not any(run.detection is not None for run in mc.policies.values()):
            raise UserError(f"{simulate_file}: holds no detection figures (simulate a scenario "
                            "with simulation.detector)")
    return detect_figures(data, mc, words.position_unit(), words.sensors)
