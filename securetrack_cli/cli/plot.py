"""``securetrack plot``: every figure a result file supports, from the file alone."""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from ..errors import UserError
from .console import choices, input_path, out
from .show import has_optimum, read_defences


def plot(
    file: Path = typer.Argument(..., help="A securetrack HDF5 file (sweep and/or simulate)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output directory (default: <stem>-plots/ next to FILE)."),
    fmt: str = typer.Option("png", "--format", metavar="png|pdf|svg", autocompletion=choices("png", "pdf", "svg"), help="Image format: png, pdf or svg."),
    dpi: int = typer.Option(150, "--dpi", help="Resolution [dots per inch] (raster parts)."),
    alpha: Optional[List[float]] = typer.Option(None, "--alpha", help="Sweep: draw the J(p, q) heatmaps at this alpha (repeatable; default 3-4 values over the transition region)."),
    paper_scale: bool = typer.Option(False, "--paper-scale", help="Sweep: draw J*/20 on the p*, q* axis as in the paper's Fig. 2."),
    simulate_file: Optional[Path] = typer.Option(None, "--simulate", help="Detect: a simulate file of the same scenario (and seed) whose Monte Carlo share of runs with an alarm is drawn on the exact curves."),
) -> None:
    """Draw the figures of a result file (read only, never recomputed): one image each."""
    import contextlib
    import tempfile

    file = input_path(file)

    from ..plots.optimize import robust_figures
    from ..plots.simulate import defence_figures, simulate_figures
    from ..plots.sweep import sweep_figures
    from ..policy.regimes import sweep_regimes
    from ..store.common import (DETECT_GROUP, SIMULATE_GROUP, SWEEP_GROUP, open_result,
                                prepare_directory, probe_readable)
    from ..store.simulate import read_simulate
    from ..store.sweep import read_sweep

    # checked here, not by a typer choice: this typer's usage errors bypass main()'s exit 2
    if fmt not in ("png", "pdf", "svg"):
        raise UserError(f"--format {fmt!r}: must be one of png, pdf, svg")
    if dpi <= 0:
        raise UserError(f"--dpi {dpi}: must be a positive number of dots per inch")
    probe_readable(file)  # a file that crashes libhdf5 is one line, not a segfault
    with open_result(file) as (_f, info):
        groups = info.groups
    from .text import names_of_file

    words = names_of_file(info)  # the scenario's own names on every axis and legend
    alphas = list(alpha) if alpha else None
    if simulate_file is not None and DETECT_GROUP not in groups:
        raise UserError(f"{file}: --simulate draws the Monte Carlo share on a detect file's "
                        "curves, but the file has no /detect group")
    if alphas is not None and SWEEP_GROUP not in groups:
        raise UserError(f"{file}: --alpha selects sweep heatmaps, but the file has no /sweep group")
    figures = {}
    try:
        if SWEEP_GROUP in groups:
            s = read_sweep(file)
            figures.update(sweep_figures(s.alpha, s.wait, s.p, s.q, s.J, s.p_star, s.q_star,
                                         s.J_star, regime=sweep_regimes(s.p_star, s.q_star),
                                         alphas=alphas, paper_scale=paper_scale, words=words))
        if has_optimum(file, info):
            figures.update(_optimize_plots(file, groups, words))
        if SIMULATE_GROUP in groups:
            sim = read_simulate(file)
            figures.update(simulate_figures(sim.time, sim.reference, sim.policies,
                                            sim.alpha, sim.wait, words))
        rob, dfc = read_defences(file, info)
        if dfc is not None:
            figures.update(defence_figures(sim.time, dfc.alpha_true, dfc.adaptive, words))
        if rob is not None:
            figures.update(robust_figures(rob, words))
        if DETECT_GROUP in groups:
            figures.update(_detect_plots(file, simulate_file))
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


def _optimize_plots(file, groups, words) -> dict:
    """The optimize figures of a file (none if it has no /optimize group)."""
    from ..plots.optimize import optimize_figures
    from ..store.common import OPTIMIZE_GROUP
    from ..store.optimize import read_optimize

    if OPTIMIZE_GROUP not in groups:
        return {}
    o = read_optimize(file)
    return optimize_figures(
        o.alpha, o.wait, o.policy, o.J_star, o.usage, o.regime, o.x_grid, o.regime_names,
        o.boundaries["wait"], o.boundaries["alpha"], o.boundaries["regime_above"],
        grid_markers=str(o.attrs.get("start_grid", "")).startswith("sweep"),
        boundary_brackets=np.stack([o.boundaries["alpha_lo"], o.boundaries["alpha_hi"]], -1),
        boundary_points=tuple(o.boundaries[k] for k in ("x_below", "x_above", "J_below",
                                                         "J_above")),
        samples=o.samples, words=words)


def _detect_plots(file, simulate_file) -> dict:
    """The detect figures of a file, with a simulate file's Monte Carlo on top."""
    from ..plots.detect import detect_figures
    from ..store.detect import read_detect
    from ..store.integrity import read_simulate_integrity

    data = read_detect(file)
    mc = None
    if simulate_file is not None:
        mc = read_simulate_integrity(input_path(simulate_file))
        if not mc.detection:
            raise UserError(f"{simulate_file}: holds no detection figures (simulate a scenario "
                            "with simulation.detector)")
    return detect_figures(data, mc)
