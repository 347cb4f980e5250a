"""``securetrack detect``: the exact detection figures of the residual detector under the
scenario's spoof on the linear plant, no Monte Carlo of the noise: per policy the mode
paths of simulate's runs (common random numbers: run i's draws), the spoof's
deterministic effect on the innovations along each (superposition,
:func:`simulation.detection.spoof_response`), the first-alarm probability along each path
(noncentral chi2 products, or Brook and Evans' chain for the cusum) averaged over the
paths, and the detector's in-control ARL0. The deviation is the spoof's without a
reaction: a scenario with ``simulation.detector.on_alarm`` reject or switch is refused
(simulate flies the reaction). A policy that flies no tested sensor from the spoof's
start on on any path is not tested: its P(detect) is NaN."""
from __future__ import annotations

import numpy as np

from ..data.detect import DetectData
from ..data.provenance import result_info
from ..errors import UserError

#: The ROC's detection probability is taken this long after the spoof's start [s].
ROC_AFTER = 10.0


def check_detect(scenario) -> None:
    """Refuse, before any work, what detect cannot compute (one line, UserError):
    called by :func:`plan_detect`."""
    sim = scenario.simulation
    dc = sim.detector
    if dc is None or dc.type == "none":
        raise UserError(f"{scenario.name}: detect needs simulation.detector with type chi2 "
                        "or cusum")
    if dc.on_alarm != "none":
        raise UserError(f"{scenario.name}: simulation.detector.on_alarm: {dc.on_alarm}: detect "
                        "computes the spoof's deviation without a reaction; set on_alarm: "
                        f"none for detect (the first alarm does not depend on it), simulate "
                        f"flies {dc.on_alarm}")
    if sim.spoof is not None and sim.spoof.kind in ("replay", "flip"):
        raise UserError(f"{scenario.name}: simulation.spoof.kind {sim.spoof.kind}: its effect "
                        "on the innovations depends on the noise (no exact figure); use "
                        "simulate")
    if sim.spoof is not None and sim.spoof.kind == "stealthy":
        raise UserError(f"{scenario.name}: simulation.spoof.kind stealthy: its shift is "
                        "the noncentrality of its level at every step; use simulate (its "
                        "alarms) or stealth (its reach)")


def policy_modes(inputs, layout, policy, alpha: float, draws, alpha_true=None) -> np.ndarray:
    """The mode path (runs, steps) simulate flies for ``policy`` on ``draws``."""
    from ..model import chain
    from ..simulation.inputs import as_policy, mode_paths_compiled, scheduled_attack

    if hasattr(policy, "sample") or alpha_true is not None:
        memory = float(inputs.system.attack.memory)
        attack = (draws.attack(alpha, memory) if alpha_true is None
                  else scheduled_attack(draws.u_attack, alpha_true, memory))
        if hasattr(policy, "sample"):
            return policy.sample(attack, draws.u_switch, layout)[0]
        sensor, phase = chain.sample_phases(as_policy(policy, inputs.system.n_selectable),
                                            layout.waits, draws.u_switch)
        return layout.modes(sensor, phase, attack)
    return mode_paths_compiled(inputs, layout, as_policy(policy, inputs.system.n_selectable),
                               alpha, draws)[0]


def plan_detect(scenario, policies, *, sweep=None, optimize=None, flags: bool = False):
    """The :class:`~.simulate.SimulationPlan` of ``detect``: the checks of simulate and of
    :func:`check_detect`, for a scenario whose options are applied on the linear plant."""
    from .simulate import plan_simulation

    check_detect(scenario)
    return plan_simulation(scenario, policies, sweep=sweep, optimize=optimize, flags=flags)


def run_detect(plan, *, cache=None, log=None) -> DetectData:
    """The figures of ``/detect`` for every policy of ``plan`` (:func:`plan_detect`) at
    the scenario's simulation.alpha and .wait, over simulation.runs mode paths."""
    from ..policy.adaptive import alpha_schedule
    from ..simulation import detection
    from ..simulation.inputs import SensorLayout, draw_runs
    from ..simulation.spoof import Integrity
    from .simulate import resolve_policies

    scenario, inputs, tracker = plan.scenario, plan.inputs, plan.tracker
    sim = scenario.simulation
    pq = resolve_policies(plan, cache=cache, log=log)
    layout = SensorLayout.build(inputs.system, sim.wait)
    integ = Integrity.from_scenario(scenario, inputs)
    det = integ.detector
    steps = inputs.steps
    start = 0 if integ.spoof is None else integ.spoof.start
    alpha_true = None
    if sim.attack_schedule:
        alpha_true = alpha_schedule(sim.attack_schedule, steps, inputs.sample_time)
    draws = draw_runs(sim.seed, sim.runs, range(sim.runs), inputs.A.shape[0], layout.b_max,
                      steps)
    k_roc = min(steps - 1, start + int(round(ROC_AFTER / inputs.sample_time)))
    rows = sum(inputs.system.sensors[i].rows for i in det.sensors)
    if det.kind == "chi2":
        roc_x = np.logspace(-4, np.log10(0.3), 12)          # levels
        roc_rate = roc_x.copy()
    else:
        roc_x = np.linspace(1.0, 8.0, 8)                     # thresholds h
        roc_rate = np.array([1.0 / detection.cusum_arl0(det.drift, h, rows) for h in roc_x])
    p_detect, deviation, roc = [], [], []
    for label, pol in pq.items():
        modes = policy_modes(inputs, layout, pol, sim.alpha, draws, alpha_true)
        resp = detection.spoof_response(inputs, tracker, modes, layout, integ)
        if det.kind == "chi2":
            first = detection.chi2_first_alarm(resp["lam"], resp["rows"], det.level, start)
        else:
            first = detection.cusum_first_alarm(resp["shift"], det.drift, det.threshold,
                                                start)
        tested = bool(np.any(resp["rows"][:, start:] > 0))
        p_detect.append(first.mean(axis=0) if tested else np.full(steps, np.nan))
        if not tested:
            roc.append(np.full(roc_x.size, np.nan))
        elif det.kind == "chi2":
            roc.append([detection.chi2_first_alarm(resp["lam"][:, :k_roc + 1],
                                                   resp["rows"][:, :k_roc + 1], a,
                                                   start)[:, -1].mean() for a in roc_x])
        else:
            roc.append([detection.cusum_first_alarm(resp["shift"][:, :k_roc + 1], det.drift,
                                                    h, start)[:, -1].mean() for h in roc_x])
        deviation.append(resp["deviation"][:, :steps].mean(axis=0))
    arl0 = (detection.chi2_arl0(det.level) if det.kind == "chi2"
            else detection.cusum_arl0(det.drift, det.threshold, rows))
    attrs = dict(detector=det.kind, start=float(start * inputs.sample_time),
                 paths=int(sim.runs), seed=int(sim.seed), alpha=float(sim.alpha),
                 wait=int(sim.wait), roc_time=float(k_roc * inputs.sample_time))
    if det.kind == "chi2":
        attrs["false_alarm"] = float(det.level)
    else:
        attrs.update(drift=float(det.drift), threshold=float(det.threshold))
    return DetectData(info=result_info(scenario, "detect"),
                      time=np.arange(steps) * inputs.sample_time, policy=tuple(pq),
                      p_detect=np.array(p_detect), arl0=float(arl0),
                      deviation=np.array(deviation), attrs=attrs,
                      roc=dict(threshold=roc_x, false_alarm=roc_rate, p_detect=np.array(roc)))

