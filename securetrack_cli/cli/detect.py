"""``securetrack detect``: the exact detection figures of the scenario's spoof and
detector on the linear plant, to HDF5 (``/detect``)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

from . import options
from .console import (NOTHING_WRITTEN, interruptible, load, notice, out, output_path,
                      save_result, slice_cache)


@interruptible(NOTHING_WRITTEN)
def detect(
    config: Optional[Path] = options.config("Scenario YAML with simulation.detector (and simulation.spoof)."),
    policy: Optional[List[str]] = options.policy("As simulate's --policy (repeatable; default: optimal, gps, camera)."),
    alpha: Optional[float] = options.alpha(),
    wait: Optional[int] = options.wait(),
    output: Optional[Path] = options.output("results/<name>-detect.h5"),
    cache_dir: Optional[Path] = options.cache_dir("Sweep cache for 'optimal'"),
) -> None:
    """Exact P(detect by t), ARL0 and the spoof's deviation, on the linear plant."""
    from ..bound.kernels.compile import ensure_compiled
    from ..bound.solve import ready
    from ..simulation.montecarlo import SIMULATION
    from ..store.common import begin_run, prepare_output
    from ..workflows.detect import plan_detect, run_detect
    from ..workflows.simulate import DEFAULT_POLICIES, settings
    from .text import detect_lines

    begin_run()
    scenario = settings(load(config), alpha=alpha, wait=wait, plant="linear", flags=True)
    plan = plan_detect(scenario, policy or DEFAULT_POLICIES, flags=True)
    path = output_path(output, scenario.name, "-detect")
    prepare_output(path)
    ready(scenario.system(), notice)
    ensure_compiled(SIMULATION, notice)
    data = run_detect(plan, cache=slice_cache(False, cache_dir),
                      log=lambda line: out.print(line, markup=False))
    save_result(data, path)
    for line in detect_lines(data):
        out.print(line, markup=False)
    out.print(f"wrote {path}", markup=False)
