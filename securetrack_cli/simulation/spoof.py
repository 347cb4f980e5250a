"""The integrity attacker and the residual detector as numbers (Section VI's first item
of future work: integrity attacks such as GPS spoofing).

A spoofer corrupts some rows of one sensor's readings from step ``start`` to ``stop``:

* ``bias``: y + b on those rows;
* ``ramp``: y + rate (t_k - t_start) (Kerns et al., J. Field Robotics 2014, drag a UAV off
  by a slowly growing offset);
* ``replay``: the readings of those rows recorded ``lag`` steps earlier are played back;
* ``flip``: the innovation r = y - C x^ is replaced by -r on those rows (the optimal linear
  deception attack of Guo, Shi, Johansson and Shi, IEEE TCNS 2017), r being the innovation
  of a filter fed the true readings (the spoofer's own copy): -r keeps r's law, so a
  detector whose statistic is symmetric in r does not see a flip of all tested rows;
* ``stealthy``: the innovation of those rows shifted by v_k with v_k' S^-1 v_k = lam at
  every step (``level``: the alarm probability of the chi2 test at that noncentrality), in
  the direction that grows the deviation most (:mod:`stealthy`).

The detector tests the Kalman filter's innovations of some sensors (their rows of each
step's pattern, eq. 19's innovation covariance restricted to them): ``chi2`` alarms when
g_k = r_T' S_T^-1 r_T > chi2.ppf(1 - level, b_k) (b_k the tested rows measured at step k);
``cusum`` runs the two-sided tabular CUSUM C+ = max(0, C+ + z - k), C- = max(0, C- - z - k)
on each whitened row z of L_T^-1 r_T (S_T = L_T L_T') and alarms when one exceeds h (all
sums restart at 0 after an alarm). A reaction: ``reject`` skips the tested rows' update at
an alarmed step; ``switch`` flies selectable sensor ``switch_to`` for at least ``hold``
steps (to the end of its cycle) from the next step on, then the policy's own mode path
resumes where it is (a mode sampler, such as the adaptive policy, keeps the path it drew
from the jam observations it would have made).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SPOOF_KINDS = ("bias", "ramp", "replay", "flip", "stealthy")
DETECTOR_TYPES = ("none", "chi2", "cusum")
ON_ALARM = ("none", "reject", "switch")


def first_step(seconds: float, sample_time: float) -> int:
    """The first step k with k Ts >= seconds (up to rounding at 1e-9 of a step)."""
    return int(math.ceil(seconds / sample_time - 1e-9))


@dataclass(frozen=True, eq=False)
class Spoof:
    """sensor: its index in ``system.sensors``; rows: the corrupted rows of its C (indices,
    ascending); kind; start, stop: steps [start, stop) spoofed; bias, rate (len(rows),)
    (rate per second); lag: replay's steps between recording and playback; start_time [s];
    level: stealthy's accepted alarm probability per step; push: stealthy's direction
    rule (None: :mod:`stealthy`'s steering; see :class:`stealthy.StealthyLaw`)."""

    sensor: int
    rows: np.ndarray
    kind: str
    start: int
    stop: int
    start_time: float
    bias: np.ndarray
    rate: np.ndarray
    lag: int = 0
    level: float = 0.0
    push: object = None

    def __post_init__(self) -> None:
        if self.kind not in SPOOF_KINDS:
            raise ValueError(f"spoof kind must be one of {SPOOF_KINDS}, got {self.kind!r}")
        rows = np.asarray(self.rows, dtype=np.int64)
        object.__setattr__(self, "rows", rows)
        for name in ("bias", "rate"):
            v = np.zeros(rows.size) if getattr(self, name) is None or \
                np.size(getattr(self, name)) == 0 else np.asarray(getattr(self, name), float)
            if v.shape != rows.shape:
                raise ValueError(f"spoof {name} has shape {v.shape}, expected {rows.shape}")
            object.__setattr__(self, name, v)
        if not 0 <= self.start < self.stop:
            raise ValueError("need 0 <= start < stop")
        if self.kind == "replay" and not 0 < self.lag <= self.start:
            raise ValueError("replay needs 0 < lag <= start")
        if self.kind == "stealthy" and not 0 < self.level < 1:
            raise ValueError("stealthy needs a level in (0, 1)")

    def active(self, steps: int) -> np.ndarray:
        """(steps,) bool: the spoofed steps."""
        k = np.arange(steps)
        return (k >= self.start) & (k < self.stop)

    def offset(self, steps: int, sample_time: float) -> np.ndarray:
        """(steps, len(rows)) the offset added to the corrupted readings: 0 outside the
        window; bias b; ramp rate (k Ts - start_time); NaN for replay, flip and stealthy
        (their offset depends on the state, the noise or the modes)."""
        out = np.zeros((steps, self.rows.size))
        on = self.active(steps)
        if self.kind == "bias":
            out[on] = self.bias
        elif self.kind == "ramp":
            t = np.arange(steps) * sample_time - self.start_time
            out[on] = t[on, None] * self.rate[None, :]
        else:
            out[on] = np.nan
        return out


@dataclass(frozen=True, eq=False)
class Detector:
    """kind: none | chi2 | cusum; sensors: indices (``system.sensors``) whose rows are
    tested; level: chi2's per-test false-alarm probability; drift k and threshold h of
    the cusum; on_alarm: none | reject | switch; hold: switch's steps; switch_to: the
    selectable sensor (0-based among the selectable ones) flown after an alarm."""

    kind: str
    sensors: tuple[int, ...]
    level: float = 0.01
    drift: float = 0.5
    threshold: float = 5.0
    on_alarm: str = "none"
    hold: int = 50
    switch_to: int = 1

    def __post_init__(self) -> None:
        if self.kind not in DETECTOR_TYPES or self.on_alarm not in ON_ALARM:
            raise ValueError(f"detector {self.kind!r} / on_alarm {self.on_alarm!r}")
        object.__setattr__(self, "sensors", tuple(int(s) for s in self.sensors))

    def chi2_thresholds(self, b_max: int) -> np.ndarray:
        """(b_max + 1,) tau_b = chi2.ppf(1 - level, b) (tau_0 = inf: nothing to test)."""
        from scipy import stats

        out = np.full(b_max + 1, np.inf)
        b = np.arange(1, b_max + 1)
        out[1:] = stats.chi2.isf(self.level, b)
        return out


@dataclass(frozen=True, eq=False)
class Integrity:
    """What a simulation of integrity attacks adds: the spoofer (None: none) and the
    detector (its kind may be none: the statistic is then computed, nothing alarms)."""

    spoof: Spoof | None
    detector: Detector

    @classmethod
    def from_scenario(cls, scenario, inputs) -> "Integrity | None":
        """The spoofer and detector of ``scenario.simulation.spoof`` / ``.detector`` on the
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
            own = [inputs.plant.states[int(np.flatnonzero(row)[0])]  # its rows' states
                   for row in np.asarray(system.sensors[i].c)]
            rows = np.array([own.index(s) for s in sp.states], dtype=np.int64)
            order = np.argsort(rows)
            start = first_step(sp.start, dt)
            stop = steps if sp.stop is None else max(start + 1, first_step(sp.stop, dt))
            lag = 0 if sp.replay_from is None else max(
                1, int(round((sp.start - sp.replay_from) / dt)))
            spoof = Spoof(i, rows[order], sp.kind, min(start, steps - 1), stop, sp.start,
                          np.asarray(sp.bias)[order] if sp.bias else None,
                          np.asarray(sp.rate)[order] if sp.rate else None, min(lag, start),
                          0.0 if sp.level is None else float(sp.level))
        dc = sim.detector
        if dc is None:
            detector = Detector("none", tuple(system.selectable))
        else:
            tested = tuple(names.index(s) for s in dc.sensors)
            free = [j for j, i in enumerate(system.selectable) if i not in tested]
            detector = Detector(dc.type, tested, dc.false_alarm, dc.drift, dc.threshold,
                                dc.on_alarm, max(1, int(round(dc.hold / dt))),
                                free[0] if free else 0)
        return cls(spoof, detector)
