"""Writing a result object to its file: one entry point for every kind, used by the
commands and by :func:`securetrack_cli.api.save` alike (same bytes either way)."""
from __future__ import annotations

import os
from pathlib import Path

from .common import Provenance, atomic_h5
from .detect import DetectData, write_detect
from .integrity import write_simulate_integrity
from .optimize import OptimizeData, write_optimize
from .robust import RobustData, write_robust
from .simulate import SimulateData, write_simulate, write_simulate_defences
from .sweep import SweepData, write_sweep


def save(data, path: str | os.PathLike, robust: RobustData | None = None) -> Path:
    """Write ``data`` (SweepData, SimulateData, OptimizeData, or RobustData alone) to ``path``
    atomically (a good file at ``path`` is never replaced by a half-written one), with the
    provenance of ``data.info``; ``robust`` adds ``/optimize/robust`` to an optimize file.
    Returns the path."""
    if isinstance(data, DetectData):
        info = data.info
        with atomic_h5(Path(path), Provenance(info.config_yaml, info.config_sha256,
                                              info.physics_sha256)) as f:
            write_detect(f, data)
        return Path(path)
    if not isinstance(data, (SweepData, SimulateData, OptimizeData, RobustData)):
        raise TypeError(f"save: expected SweepData, SimulateData, OptimizeData or RobustData, "
                        f"got {type(data).__name__}")
    path = Path(path)
    info = data.info
    prov = Provenance(info.config_yaml, info.config_sha256, info.physics_sha256)
    with atomic_h5(path, prov) as f:
        if isinstance(data, SweepData):
            write_sweep(f, data.alpha, data.wait, data.p, data.q, data.J, data.p_star,
                        data.q_star, data.J_star, data.tol, data.max_iter)
        elif isinstance(data, SimulateData):
            attrs = dict(alpha=float(data.alpha), wait=int(data.wait), runs=int(data.runs),
                         steps=int(data.steps), seed=int(data.seed), plant=data.plant,
                         sample_time=float(data.sample_time))
            write_simulate(f, data.time, data.reference, attrs, data.policies)
            if data.alpha_true is not None or data.adaptive:
                write_simulate_defences(f, data.alpha_true, data.adaptive)
            if data.detection or data.spoof_offset is not None:
                write_simulate_integrity(f, data.spoof_offset, data.detection)
        elif isinstance(data, OptimizeData):
            write_optimize(f, data.wait, data.alpha, data.arrays, data.boundaries,
                           data.regime_names, data.attrs, data.samples)
        if isinstance(data, RobustData):
            robust = data
        if robust is not None:
            write_robust(f, robust.wait, robust.low, robust.high,
                         dict(p=robust.p, q=robust.q, regret=robust.regret,
                              alpha_worst=robust.alpha_worst),
                         dict(p=robust.worst_p, q=robust.worst_q, J_worst=robust.J_worst),
                         robust.curves)
    return path
