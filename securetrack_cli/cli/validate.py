"""``securetrack validate`` and ``securetrack schema``: a scenario file checked and resolved,
and the JSON Schema of scenario files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from .console import interruptible, load, out
from .text import matrix_summary, describe_scenario

#: The discretised A and B are printed in full up to this many states.
SMALL_PLANT = 6


@interruptible()
def validate(config: Path = typer.Argument(..., help="Scenario YAML to check."),
             full: bool = typer.Option(False, "--full", help="Print the whole resolved scenario (every key, as YAML) and the summary as comments.")) -> None:
    """Check a scenario file and print what it resolves to and what each command will do."""
    from ..workflows.simulate import check_stabilisable

    scenario = load(config)
    check_stabilisable(scenario)  # simulate's tracker must exist: refused now, in words
    if scenario.study:  # every study point is a scenario of its own, checked like this one
        from ..scenario.load import study_points

        study_points(scenario, source=str(config))
    if full:
        out.print(scenario.to_yaml(), end="", markup=False)
        for line in describe_scenario(scenario):
            out.print(f"# {line}", markup=False)
        out.print(f"# {config}: ok ({len(scenario.wait)} D x {len(scenario.alpha)} alpha x "
                  f"{len(scenario.p)} p x {len(scenario.q)} q)", markup=False)
        return
    for line in scenario_summary(scenario):
        out.print(line, markup=False)
    out.print(f"{config}: ok (the whole resolved scenario: --full)", markup=False)


def scenario_summary(scenario) -> list[str]:
    """The resolved scenario in about 30 lines: the plant (its discretised A and B when
    small), the sensors, the attacker, the grid, and what each command will do."""
    from ..workflows.simulate import DEFAULT_POLICIES, policy_requests, selectable_names

    plant = scenario.plant()
    system = scenario.system()
    names = scenario.names()
    lines = [f"scenario {scenario.name}"]
    described = describe_scenario(scenario)
    lines.append(described[0])  # plant: kind, states, inputs, sample time
    units = names.state_units
    lines.append("  states: " + ", ".join(
        f"{x} [{units[i]}]" if i < len(units) and units[i] else x
        for i, x in enumerate(plant.states)))
    if plant.n_states <= SMALL_PLANT:
        lines += _matrix("A", plant.a) + _matrix("B", plant.b)
    lines += [x for x in described[1:] if not x.startswith("simulate:")]
    sim = scenario.simulation
    lines.append(f"noise: process W {matrix_summary(system.w)}, initial X0 "
                 f"{matrix_summary(np.asarray(scenario.initial, float))}; LQR weights Q "
                 f"{matrix_summary(sim.Q)}, R {matrix_summary(sim.R)}")
    n_points = len(scenario.wait) * len(scenario.alpha) * len(scenario.p) * len(scenario.q)
    lines.append(f"grid: D {_list(scenario.wait)}; alpha {_axis(scenario.alpha)}; "
                 f"p {_axis(scenario.p)}; q {_axis(scenario.q)}")
    lines.append(_detectability(scenario, plant, system))
    lines.append("what each command does with it:")
    n = system.n_selectable
    if n == 2:
        lines.append(f"  sweep: the bound J(p, q) at {n_points} points (every D, alpha, p, "
                     f"q), p = P({names.transition(0, 1)}), q = P({names.transition(1, 0)})")
    else:
        lines.append(f"  sweep: refused (the p-q sweep is for two selectable sensors; this "
                     f"scenario has {n}: {', '.join(selectable_names(system))})")
    lines.append(f"  optimize: the optimal policy at {len(scenario.wait) * len(scenario.alpha)}"
                 " (D, alpha) past the grid, and where its regime changes")
    if sim.states:
        labels = ", ".join(r.label for r in policy_requests(DEFAULT_POLICIES,
                                                            selectable_names(system)))
        start = sim.initial if isinstance(sim.initial, str) else _list(sim.initial)
        lines.append(f"  simulate: {sim.runs} runs of {sim.duration:g} s at alpha = "
                     f"{sim.alpha:g}, D = {sim.wait} ({labels} by default), the circle on "
                     f"{', '.join(sim.states)} (centre {_list(sim.center)}, radius "
                     f"{sim.radius:g}, {sim.period:g} s per lap), from {start}")
        if (sim.controller, sim.estimator) != ("hover", "kf"):
            lines.append(f"    flown by {sim.controller} + {sim.estimator} on the "
                         f"{sim.plant} plant")
        lines += _integrity(sim, dict(zip(plant.states, names.state_units)),
                            _detect_verdict(scenario))
    else:
        lines.append("  simulate: needs simulation.reference.states (2 or 3 state names)")
    if scenario.study:
        import math

        params = ", ".join(f"{p.path} ({len(p.values)} {'factors' if p.scale else 'values'})"
                           for p in scenario.study)
        lines.append(f"  study: optimize at {math.prod(len(p.values) for p in scenario.study)}"
                     f" points (the product of {params}; --zip pairs them), the break-even "
                     "values of each")
    return lines


def _detectability(scenario, plant, system) -> str:
    """Whether the filter flying each selectable sensor alone (with the always-on ones)
    sees every mode of the plant that does not decay by itself, naming the states it
    misses: a policy flying such a sensor alone has an unbounded error covariance."""
    from ..model.linalg import unstabilisable_states

    names = [s.name for s in system.sensors]
    always = [i for i in range(len(system.sensors)) if i not in system.selectable]
    parts = []
    for i in system.selectable:
        rows = np.vstack([np.asarray(system.sensors[j].c, float) for j in [i, *always]])
        missed = unstabilisable_states(plant.a.T, rows.T, plant.states)
        who = names[i] + (f" (with {', '.join(names[j] for j in always)})" if always else "")
        parts.append(f"{who} sees every unstable mode" if not missed
                     else f"{who} misses {', '.join(missed)}")
    return "detectable alone: " + "; ".join(parts)


def _detect_verdict(scenario) -> str:
    """What ``detect`` does with the scenario: its figures, or its one-line refusal."""
    from ..errors import UserError
    from ..workflows.detect import check_detect

    try:
        check_detect(scenario)
    except UserError as exc:
        why = str(exc).split(": ", 1)[-1]
        return f"refuses it ({why})"
    return "its exact detection figures"


def _integrity(sim, units: dict | None = None,
               detect: str = "its exact detection figures") -> list[str]:
    """The spoof and the detector, as simulate and detect will fly them: every parameter,
    the offsets and rates in the corrupted states' ``units`` {state: unit}; ``detect``:
    what detect does with them."""
    sp, dc = sim.spoof, sim.detector
    if sp is None and (dc is None or dc.type == "none"):
        return []
    units = units or {}
    lines = []
    if sp is not None:
        stop = "the end" if sp.stop is None else f"{sp.stop:g} s"
        text = (f"    spoof: {sp.kind} on {sp.sensor} {', '.join(sp.states)} from "
                f"{sp.start:g} s to {stop}")

        def each(values, per: str = "") -> str:
            return ", ".join(f"{state} {v:g}" + (f" {units[state]}{per}" if units.get(state)
                                                 else (" per s" if per else ""))
                             for state, v in zip(sp.states, values))
        if sp.kind == "bias":
            text += f"; bias {each(sp.bias)}"
        elif sp.kind == "ramp":
            text += f"; rate {each(sp.rate, '/s')} (offset 0 at {sp.start:g} s)"
        elif sp.kind == "replay":
            text += (f"; replays the readings from {sp.replay_from:g} s (lag "
                     f"{sp.start - sp.replay_from:g} s)")
        elif sp.kind == "stealthy":
            text += (f"; stealthy at level {sp.level:g} (each step's innovation shift at the "
                     "chi2 noncentrality of that alarm probability)")
        else:
            text += "; the innovation of the true readings reversed"
        lines.append(text)
    if dc is not None and dc.type != "none":
        test = (f"level {dc.false_alarm:g}" if dc.type == "chi2"
                else f"drift {dc.drift:g}, threshold {dc.threshold:g}")
        react = dc.on_alarm + (f" (hold {dc.hold:g} s)" if dc.on_alarm == "switch" else "")
        lines.append(f"    detector: {dc.type} on {', '.join(dc.sensors)} ({test}), on alarm "
                     f"{react}; detect: {detect}")
    return lines


def _matrix(name: str, m: np.ndarray) -> list[str]:
    rows = [" ".join(f"{x:>9.4g}" for x in row) for row in np.asarray(m)]
    head = f"  {name} (discretised) = "
    return [(head if i == 0 else " " * len(head)) + "[" + r + "]" for i, r in enumerate(rows)]


def _list(values) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in values) + "]"


def _axis(values) -> str:
    v = np.asarray(values, dtype=float)
    if v.size <= 4:
        return _list(v)
    return f"{v.size} values in [{v.min():g}, {v.max():g}]"


@interruptible()
def schema() -> None:
    """Print the JSON Schema of scenario files (for editors: yaml-language-server)."""
    import json

    from ..scenario.keys import json_schema

    out.print(json.dumps(json_schema(), indent=2), markup=False, highlight=False)
