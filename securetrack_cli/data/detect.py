"""The exact detection figures of ``securetrack detect``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .provenance import ResultFile


@dataclass(frozen=True, eq=False)
class DetectData:
    """``time`` (steps,) [s]; ``policy`` (labels); ``p_detect`` (policies, steps): the
    probability that an alarm at or after the spoof's start has come by time t; ``arl0``
    the in-control mean tested steps to a false alarm; ``deviation`` (policies, steps) the
    noise-free position deviation the spoof causes; ``roc``: ``threshold`` (m,),
    ``false_alarm`` (m,), ``p_detect`` (policies, m); ``attrs``: the detector, its level or
    (drift, threshold), the spoof's start [s], the mode paths, seed, alpha, D, roc_time."""

    info: ResultFile
    time: np.ndarray
    policy: tuple[str, ...]
    p_detect: np.ndarray
    arl0: float
    deviation: np.ndarray
    attrs: dict
    roc: dict
