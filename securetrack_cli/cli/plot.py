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
    file: Path = typer.Argument(..., help="A securetrack HDF5 file (sweep and/or simulate)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output directory (default: <stem>-plots/ next to FILE)."),
    fmt: str = typer.Option("png", "--format", metavar="png|pdf|svg", autocompletion=choices(*FORMATS), help="Image format: png, pdf or svg."),
    dpi: int = typer.Option(150, "--dpi", help="Resolution [dots per inch] (raster parts)."),
    alpha: Optional[List[float]] = typer.Option(None, "--alpha", help="Sweep: draw the J(p, q) heatmaps at this alpha (repeatable; default 3-4 values over the transition region)."),
    paper_scale: bool = typer.Option(False, "--paper-scale", help="Sweep: draw J*/20 on the p*, q* axis as in the paper's Fig. 2."),
    simulate_file: Optional[Path] = typer.Option(None, "--simulate", help="Detect: a simulate file of the same scenario (and seed) whose Monte Carlo share of runs with an alarm is drawn on the exact curves."),
) -> None:
    """Draw the figures of a result file (read only, never recomputed): one image each."""
    from ..plots.optimize import robust_figures
    from ..plots.simulate import defence_figures, simulate_figures
    from ..plots.sweep import sweep_figures
    from ..policy.regimes import sweep_regimes
    from ..store.common import prepare_directory, probe_readable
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
        sim = found.simulate
        if sim is not None:
            figures.update(simulate_figures(sim.time, sim.reference, sim.policies,
                                            sim.alpha, sim.wait, words))
            figures.update(defence_figures(sim, words))
        if found.detect is not None:
            figures.update(_detect_plots(found.detect, simulate_file))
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


def _detect_plots(data, simulate_file) -> dict:
    """The detect figures of a file, with a simulate file's Monte Carlo on top."""
    from ..plots.detect import detect_figures
    from ..store.files import read_simulate

    mc = None
    if simulate_file is not None:
        mc = read_simulate(input_path(simulate_file))
        if not any(run.detection is not None for run in mc.policies.values()):
            raise UserError(f"{simulate_file}: holds no detection figures (simulate a scenario "
                            "with simulation.detector)")
    return detect_figures(data, mc)
