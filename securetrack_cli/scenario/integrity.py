"""The integrity-attack keys of ``simulation``: the spoofer (``simulation.spoof``) and the
residual detector with its reaction (``simulation.detector``), as frozen configs.

They are simulation settings only: neither enters ``physics_dict`` (the bound, the sweep
and its cache keys do not see them); both enter ``to_dict`` (the recorded config and its
hash) when they are given.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .reader import Reader, describe, fmt


@dataclass(frozen=True)
class SpoofConfig:
    """simulation.spoof: ``sensor`` (a sensor name), ``kind`` (bias | ramp | replay |
    flip | stealthy), the corrupted ``states`` (names among those the sensor measures), ``start`` and
    ``stop`` [s] (None: the end), ``bias`` / ``rate`` (one number per corrupted state, or
    empty when not given), ``replay_from`` [s] (None when not given), ``level`` (stealthy's
    accepted alarm probability per step; None when not given)."""

    sensor: str
    kind: str
    states: tuple[str, ...]
    start: float = 0.0
    stop: float | None = None
    bias: tuple[float, ...] = ()
    rate: tuple[float, ...] = ()
    replay_from: float | None = None
    level: float | None = None


@dataclass(frozen=True)
class DetectorConfig:
    """simulation.detector: ``type`` (none | chi2 | cusum), the tested ``sensors``,
    chi2's ``false_alarm`` level, cusum's ``drift`` k and ``threshold`` h, ``on_alarm``
    (none | reject | switch) and switch's ``hold`` [s]."""

    type: str = "none"
    sensors: tuple[str, ...] = ()
    false_alarm: float = 0.01
    drift: float = 0.5
    threshold: float = 5.0
    on_alarm: str = "none"
    hold: float = 5.0


def measured_names(sensor, states: tuple[str, ...]) -> tuple[str, ...]:
    """The state names a sensor's rows read (its C is a selection), in row order."""
    return tuple(states[int(np.flatnonzero(row)[0])] for row in np.asarray(sensor.c))


def spoof(r: Reader, value: Any, sensors, states: tuple[str, ...],
          duration: float) -> SpoofConfig | None:
    """Key ``simulation.spoof`` (None when absent) for the scenario's ``sensors``
    (:class:`model.system.Sensor`, file order) on the plant's ``states``."""
    if value is None:
        return None
    key = "simulation.spoof"
    m = r.mapping(value, key)
    names = [s.name for s in sensors]
    sensor = r.name(m["sensor"], f"{key}.sensor", "sensor")
    if sensor not in names:
        r.fail(f"{key}.sensor", f"unknown sensor '{sensor}' (the scenario's sensors: "
                                f"{', '.join(names)})")
    kind = r.enum(m["kind"], f"{key}.kind")
    own = measured_names(sensors[names.index(sensor)], states)
    chosen = own
    if m.get("states") is not None:
        v = m["states"]
        if not isinstance(v, list):
            r.fail(f"{key}.states", f"must be a list of state names, got {describe(v)}")
        chosen = r.state_list(v, f"{key}.states", states, what="spoofed state")
        outside = [s for s in chosen if s not in own]
        if outside:
            r.fail(f"{key}.states", f"'{outside[0]}' is not measured by '{sensor}' (it "
                                    f"measures {', '.join(own)})")
    start = r.nonnegative(m["start"], f"{key}.start") if m.get("start") is not None else 0.0
    if start >= duration:
        r.fail(f"{key}.start", f"{fmt(start)} s is not before the end of the flight "
                               f"(simulation.duration = {fmt(duration)} s)")
    stop = None
    if m.get("stop") is not None:
        stop = r.number(m["stop"], f"{key}.stop")
        if stop <= start:
            r.fail(f"{key}.stop", f"must be after start ({fmt(start)} s), got {fmt(stop)}")
    vectors = {}
    for name, needed_by in (("bias", "bias"), ("rate", "ramp")):
        vectors[name] = ()
        if m.get(name) is not None:
            vectors[name] = r.vector(m[name], f"{key}.{name}", len(chosen), "any")
        elif kind == needed_by:
            r.fail(key, f"kind {kind} needs '{name}' (one number per corrupted state: "
                        f"{', '.join(chosen)})")
    replay_from = None
    if m.get("replay_from") is not None:
        replay_from = r.nonnegative(m["replay_from"], f"{key}.replay_from")
        if replay_from >= start:
            r.fail(f"{key}.replay_from", f"must be before start ({fmt(start)} s): the "
                                         f"recording is played back from start on, got "
                                         f"{fmt(replay_from)}")
    elif kind == "replay":
        r.fail(key, "kind replay needs 'replay_from' (the time the recording starts [s])")
    level = None
    if m.get("level") is not None:
        level = r.number(m["level"], f"{key}.level")
        if not 0.0 < level < 1.0:
            r.fail(f"{key}.level", f"must be in (0, 1), got {fmt(level)}")
    elif kind == "stealthy":
        r.fail(key, "kind stealthy needs 'level' (the per-step alarm probability it "
                    "accepts, e.g. 0.02 against a detector at 0.01)")
    return SpoofConfig(sensor=sensor, kind=kind, states=tuple(chosen), start=start, stop=stop,
                       bias=vectors["bias"], rate=vectors["rate"], replay_from=replay_from,
                       level=level)


def check_stealthy(r: Reader, sp: SpoofConfig | None, dc: DetectorConfig | None, sensors,
                   plant: str, estimator: str) -> None:
    """The stealthy spoof's needs: a level above the detector's false-alarm level, the
    spoofed sensor tested (else no level bounds it), the linear plant and the Kalman
    filter (its push is computed on that closed loop)."""
    if sp is None or sp.kind != "stealthy":
        return
    key = "simulation.spoof"
    dc = dc or DetectorConfig()
    tested = dc.sensors or tuple(s.name for s in sensors if not s.always_on)
    if sp.level <= dc.false_alarm:
        r.fail(f"{key}.level", f"{fmt(sp.level)} is not above the detector's false-alarm "
                               f"level ({fmt(dc.false_alarm)}): a stealthy spoof accepts "
                               "more alarms than no spoof")
    if sp.sensor not in tested:
        r.fail(f"{key}.sensor", f"'{sp.sensor}' is not tested by the detector "
                                f"(simulation.detector.sensors: {', '.join(tested)}): no "
                                "level bounds a spoof of it")
    if plant != "linear" or estimator != "kf":
        r.fail(f"{key}.kind", "stealthy pushes along the linear closed loop: it needs "
                              "simulation.plant linear and simulation.estimator kf")


def detector(r: Reader, value: Any, sensors) -> DetectorConfig | None:
    """Key ``simulation.detector`` (None when absent) for the scenario's ``sensors``."""
    if value is None:
        return None
    key = "simulation.detector"
    m = r.mapping(value, key)
    d = DetectorConfig()
    names = [s.name for s in sensors]
    selectable = [s.name for s in sensors if not s.always_on]
    kind = r.enum(m["type"], f"{key}.type") if "type" in m else d.type
    tested = tuple(selectable)
    if m.get("sensors") is not None:
        v = m["sensors"]
        if not isinstance(v, list) or not v:
            r.fail(f"{key}.sensors", f"must be a non-empty list of sensor names, got "
                                     f"{describe(v)}")
        seen: list[str] = []
        for i, s in enumerate(v):
            s = r.name(s, f"{key}.sensors[{i}]", "sensor")
            if s not in names:
                r.fail(f"{key}.sensors[{i}]", f"unknown sensor '{s}' (the scenario's "
                                              f"sensors: {', '.join(names)})")
            if s in seen:
                r.fail(f"{key}.sensors[{i}]", f"duplicate sensor '{s}'")
            seen.append(s)
        tested = tuple(seen)
    level = d.false_alarm
    if "false_alarm" in m:
        level = r.number(m["false_alarm"], f"{key}.false_alarm")
        if not 0.0 < level < 1.0:
            r.fail(f"{key}.false_alarm", f"must be in (0, 1), got {fmt(level)}")
    drift = r.nonnegative(m["drift"], f"{key}.drift") if "drift" in m else d.drift
    threshold = r.positive(m["threshold"], f"{key}.threshold") if "threshold" in m \
        else d.threshold
    on_alarm = r.enum(m["on_alarm"], f"{key}.on_alarm") if "on_alarm" in m else d.on_alarm
    hold = r.positive(m["hold"], f"{key}.hold") if "hold" in m else d.hold
    if kind == "none" and on_alarm != "none":
        r.fail(f"{key}.on_alarm", f"{on_alarm} reacts to alarms, and type none raises none: "
                                  "use type chi2 or cusum")
    if on_alarm == "switch" and not [s for s in selectable if s not in tested]:
        r.fail(f"{key}.on_alarm", "switch flies a selectable sensor that is not tested "
                                  f"after an alarm; every one ({', '.join(selectable)}) is in "
                                  "detector.sensors")
    return DetectorConfig(type=kind, sensors=tested, false_alarm=level, drift=drift,
                          threshold=threshold, on_alarm=on_alarm, hold=hold)


def integrity_dict(spoof_config: SpoofConfig | None,
                   detector_config: DetectorConfig | None) -> dict[str, Any]:
    """The keys ``spoof`` and ``detector`` of ``simulation`` in the YAML schema, only the
    ones given (a config without them has neither in its dictionary nor hash)."""
    out: dict[str, Any] = {}
    sp = spoof_config
    if sp is not None:
        out["spoof"] = {"sensor": sp.sensor, "kind": sp.kind, "states": list(sp.states),
                        "start": float(sp.start),
                        "stop": None if sp.stop is None else float(sp.stop)}
        if sp.bias:
            out["spoof"]["bias"] = [float(x) for x in sp.bias]
        if sp.rate:
            out["spoof"]["rate"] = [float(x) for x in sp.rate]
        if sp.replay_from is not None:
            out["spoof"]["replay_from"] = float(sp.replay_from)
        if sp.level is not None:
            out["spoof"]["level"] = float(sp.level)
    dc = detector_config
    if dc is not None:
        out["detector"] = {"type": dc.type, "sensors": list(dc.sensors),
                           "false_alarm": float(dc.false_alarm), "drift": float(dc.drift),
                           "threshold": float(dc.threshold), "on_alarm": dc.on_alarm,
                           "hold": float(dc.hold)}
    return out
