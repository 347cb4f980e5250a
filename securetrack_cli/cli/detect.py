"""``securetrack detect``: the exact detection figures of the scenario's spoof and
detector on the linear plant, to HDF5 (``/detect``)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..errors import UserError
from .console import choices, input_path, load, notice, out, output_path


def detect(
    config: Optional[Path] = typer.Argument(None, help="Scenario YAML with simulation.detector (and simulation.spoof)."),
    policy: Optional[List[str]] = typer.Option(None, "--policy", autocompletion=choices("optimal", "gps", "camera", "periodic", "adaptive", "robust"), help="As simulate's --policy (repeatable; default: optimal, gps, camera)."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Attack probability in [0, 1] (default: simulation.alpha)."),
    wait: Optional[int] = typer.Option(None, "--wait", help="Camera wait D >= 0 [steps] (default: simulation.wait)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output HDF5 (default results/<name>-detect.h5)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Sweep cache for 'optimal'."),
) -> None:
    """Exact P(detect by t), ARL0 and the spoof's deviation, on the linear plant."""
    from ..bound.kernels.compile import ensure_compiled
    from ..bound.solve import prepare
    from ..simulation.montecarlo import SIMULATION
    from ..store.common import begin_run, prepare_output
    from ..store.save import save
    from ..workflows.detect import check_detect, run_detect
    from ..workflows.simulate import DEFAULT_POLICIES, prepare_simulation, settings
    from .console import slice_cache
    from .text import detect_lines

    begin_run()
    if alpha is not None and not 0.0 <= alpha <= 1.0:
        raise UserError(f"--alpha {alpha:g}: must be in [0, 1]")
    if wait is not None and wait < 0:
        raise UserError(f"--wait {wait}: the camera wait D must be >= 0")
    scenario = settings(load(config), alpha=alpha, wait=wait, plant="linear")
    check_detect(scenario)
    path = output_path(output, scenario.name, "-detect")
    prepare_output(path)
    policies = policy or DEFAULT_POLICIES
    prepare_simulation(scenario, policies, plant="linear")
    prepare(scenario.system(), notice)
    ensure_compiled(SIMULATION, notice)
    data = run_detect(scenario, policies, cache=slice_cache(False, cache_dir),
                      log=lambda line: out.print(line, markup=False))
    save(data, path)
    for line in detect_lines(data):
        out.print(line, markup=False)
    out.print(f"wrote {path}", markup=False)
