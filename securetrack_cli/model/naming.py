"""The words a person reads about a scenario: its sensors', states' and regimes' names,
units, titles and the column headers of the printed tables.

Every printed table and every figure takes its words from one :class:`Names`, made by
``Scenario.names()`` from the scenario's own sensor and state names (``sensors[].name``,
``plant.states``, ``plant.units``, ``simulation.reference.states``). :data:`PAPER_NAMES`
is the paper's scenario (the quadrotor of Section V-A with its GPS and camera, positions
in metres); its words are the paper's.
"""
from __future__ import annotations

from dataclasses import dataclass

#: Column headers of the simulate table (the README gives their symbols: tr(Π_k) of
#: eq. (18) averaged after the settling time, the bound J_est(p, q) of eq. (22)).
TRACE_STEADY = "mean tr P (steady)"
BOUND = "bound"


@dataclass(frozen=True)
class Names:
    """The names of one scenario.

    ``sensors``: the selectable sensors S1, S2, ... in order; ``states``: the reference
    states (the 2 or 3 that track the circle, empty if none); ``units``: one unit per
    reference state ('' shows none); ``state_units``: the unit of every state ('' none);
    ``vehicle``: the word for the vehicle in titles ('' for a plant of the user's);
    ``paper``: the paper's own scenario (its words as in the paper).
    """

    sensors: tuple[str, ...] = ("gps", "camera")
    states: tuple[str, ...] = ("x", "y", "z")
    units: tuple[str, ...] = ("m", "m", "m")
    state_units: tuple[str, ...] = ()
    vehicle: str = "UAV"
    paper: bool = True

    # ---- sensors
    @property
    def s1(self) -> str:
        return self.sensors[0]

    @property
    def s2(self) -> str:
        return self.sensors[1] if len(self.sensors) > 1 else "S2"

    def sensor_word(self, i: int) -> str:
        """How a sentence names selectable sensor ``i``: 'GPS' and 'camera' for the paper."""
        if self.paper:
            return ("GPS", "camera")[i]
        return self.sensors[i]

    def transition(self, i: int, j: int) -> str:
        """'gps → vo_camera': the switch from selectable sensor i to j."""
        return f"{self.sensor_word(i)} → {self.sensor_word(j)}"

    def p_label(self) -> str:
        """'p (gps → vo_camera)'."""
        return f"p ({self.transition(0, 1)})"

    def q_label(self) -> str:
        return f"q ({self.transition(1, 0)})"

    def regime_names(self) -> dict[int, str]:
        """The regime codes of two selectable sensors (policy.regimes) in the sensors' words."""
        return {1: f"all-{self.sensor_word(0)} (p* = 0)", 2: f"all-{self.sensor_word(1)} (q* = 0)",
                3: "mixed"}

    # ---- states and units
    def state_label(self, k: int) -> str:
        """Axis label of reference state k: 'north [m]', or 'north' without a unit."""
        name = self.states[k] if k < len(self.states) else f"reference state {k + 1}"
        unit = self.units[k] if k < len(self.units) else ""
        return f"{name} [{unit}]" if unit else name

    def view_title(self) -> str:
        """'top view (x-y)', 'top view (north-east)'."""
        return f"top view ({self.states[0]}-{self.states[1]})"

    def position_unit(self) -> str:
        """The unit of the reference states when they share one, else ''."""
        units = set(self.units[:len(self.states)])
        return units.pop() if len(units) == 1 and len(self.units) >= len(self.states) else ""

    def j_unit(self) -> str:
        """The unit of J = tr(Π) (a sum of the states' error variances), for an axis: '-'
        for the paper (its figures), 'm²' when every state has one unit, the sum of the
        squared units ('m² + (m/s)²') when they differ, 'mixed units' when some state has
        none; '' when no state has a unit."""
        if self.paper:
            return "-"
        units = self.state_units
        if not units or not any(units):
            return ""
        if not all(units):
            return "mixed units"
        seen: list[str] = []
        for u in units:
            if u not in seen:
                seen.append(u)
        return " + ".join(f"{u}²" if u.isalnum() else f"({u})²" for u in seen)

    def with_unit(self, label: str, unit: str) -> str:
        """'label [unit]', or the label alone without a unit."""
        return f"{label} [{unit}]" if unit else label

    # ---- titles
    def title(self, what: str) -> str:
        """'UAV trajectories' for the quadrotor, 'Trajectories' otherwise."""
        return f"{self.vehicle} {what}" if self.vehicle else what[:1].upper() + what[1:]


#: The paper's scenario.
PAPER_NAMES = Names()


def names_of(sensors, states=(), units=(), state_units=(), quadrotor: bool = False,
             paper: bool = False) -> Names:
    """The :class:`Names` of a scenario; the paper's words when ``paper``."""
    if paper:
        return PAPER_NAMES
    return Names(sensors=tuple(sensors), states=tuple(states), units=tuple(units),
                 state_units=tuple(state_units), vehicle="UAV" if quadrotor else "",
                 paper=False)
