"""The integrity keys of a scenario as numbers (:mod:`simulation.spoof`), and the
per-policy detection figures simulate prints."""
from __future__ import annotations

import numpy as np

from ..scenario.integrity import measured_names
from ..simulation.spoof import Detector, Integrity, Spoof, first_step


def integrity_for(scenario, inputs) -> Integrity | None:
    """The :class:`Integrity` of ``scenario.simulation.spoof`` / ``.detector`` on the
    time axis of ``inputs`` (None when neither is given: the jammer alone)."""
    sim = scenario.simulation
    if sim.spoof is None and sim.detector is None:
        return None
    system = inputs.system
    names = [s.name for s in system.sensors]
    dt, steps = inputs.sample_time, inputs.steps
    spoof = None
    if sim.spoof is not None:
        sp = sim.spoof
        i = names.index(sp.sensor)
        own = measured_names(system.sensors[i], inputs.plant.states)
        rows = np.array([own.index(s) for s in sp.states], dtype=np.int64)
        order = np.argsort(rows)
        start = first_step(sp.start, dt)
        stop = steps if sp.stop is None else max(start + 1, first_step(sp.stop, dt))
        lag = 0 if sp.replay_from is None else max(1, int(round((sp.start - sp.replay_from) / dt)))
        spoof = Spoof(i, rows[order], sp.kind, min(start, steps - 1), stop, sp.start,
                      np.asarray(sp.bias)[order] if sp.bias else None,
                      np.asarray(sp.rate)[order] if sp.rate else None, min(lag, start))
    dc = sim.detector
    if dc is None:
        detector = Detector("none", tuple(system.selectable))
    else:
        tested = tuple(names.index(s) for s in dc.sensors)
        free = [j for j, i in enumerate(system.selectable) if i not in tested]
        detector = Detector(dc.type, tested, dc.false_alarm, dc.drift, dc.threshold,
                            dc.on_alarm, max(1, int(round(dc.hold / dt))),
                            free[0] if free else 0)
    return Integrity(spoof, detector)


def summary(detection) -> dict:
    """The printed figures of one policy's :class:`~securetrack_cli.data.simulate.Detection`:
    false-alarm rate, share of runs with a detection, median detection time [s] and median
    max_deviation [m] (NaN without)."""
    det = np.asarray(detection.detection_time)
    hit = np.isfinite(det)
    dev = np.asarray(detection.max_deviation)
    finite = dev[np.isfinite(dev)]
    return dict(false_alarm_rate=float(detection.false_alarm_rate),
                detected=float(hit.mean()) if det.size else float("nan"),
                median_detection_time=float(np.median(det[hit])) if hit.any() else float("nan"),
                median_max_deviation=float(np.median(finite)) if finite.size else float("nan"))
