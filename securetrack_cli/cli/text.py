"""The tables the commands print (and ``show`` prints again from a file)."""
from __future__ import annotations

import numpy as np


def optima_table(wait, alpha, p_star, q_star, j_star) -> list[str]:
    """Rows where the optimal policy changes along alpha (and the last), per D."""
    lines = [f"{'D':>3} {'alpha':>6} {'p*':>5} {'q*':>5} {'J*':>12}"]
    for i, d in enumerate(wait):
        prev = None
        for k, a in enumerate(alpha):
            pol = (p_star[i, k], q_star[i, k])
            if pol != prev or k == len(alpha) - 1:
                lines.append(f"{int(d):>3} {a:>6.3f} {p_star[i, k]:>5.2f} {q_star[i, k]:>5.2f} "
                             f"{j_star[i, k]:>12.6g}")
            prev = pol
    return lines


def optimize_lines(data) -> list[str]:
    """The optimum where its regime changes along alpha, the boundaries, the grid's gap, of
    an :class:`~securetrack_cli.data.optimize.OptimizeData`."""
    from ..policy.box import constraint_name, coordinate_names
    from ..workflows.optimize import grid_gap

    wait, alpha, bounds, names = data.wait, data.alpha, data.boundaries, data.regime_names
    x, j, reg = data.x, data.J_star, data.regime
    n = data.n_sensors
    two = n == 2
    head = f"{'D':>3} {'alpha':>6} " + (f"{'p*':>9} {'q*':>9}" if two else
                                        " ".join(f"{'use S' + str(s + 1):>8}" for s in range(n)))
    lines = [head + f" {'J*':>14}  regime; bounds it sits on (J's inward slope there)"]
    rel, dx = grid_gap(data)
    for i, d in enumerate(wait):
        for k, a in enumerate(alpha):
            if k == 0 or reg[i, k] != reg[i, k - 1] or k == len(alpha) - 1:
                vals = (f"{x[i, k, 0]:>9.6f} {x[i, k, 1]:>9.6f}" if two else
                        " ".join(f"{u:>8.4f}" for u in data.usage[i, k]))
                act = [f"{constraint_name(n, c, data.active[i, k, c] == 2)} "
                       + (f"({data.multiplier[i, k, c]:.3g})"
                          if data.multiplier[i, k, c] != 0 else "(J flat in it)")
                       for c in np.flatnonzero(data.active[i, k])]
                lines.append(f"{int(d):>3} {a:>6.3f} {vals} {j[i, k]:>14.10g}  "
                             f"{names.get(int(reg[i, k]), reg[i, k])}"
                             + (f"; {', '.join(act)}" if act else ""))
                grad = data.gradient
                if np.all(np.isfinite(grad[i, k])):
                    lines.append(f"{'':>11}gradient: " + ", ".join(
                        f"dJ/d{c} = {v + 0.0:.6g}" for c, v in
                        zip(coordinate_names(n) + ["alpha"], grad[i, k])))
        rows = np.flatnonzero(bounds["wait"] == d)
        for r in rows:
            method = str(bounds["method"][r])
            if method == "bisection":
                lines.append(f"    boundary alpha = {bounds['alpha'][r]:.7f} "
                             f"[{bounds['alpha_lo'][r]:.7f}, {bounds['alpha_hi'][r]:.7f}]: "
                             f"{names.get(int(bounds['regime_below'][r]))} -> "
                             f"{names.get(int(bounds['regime_above'][r]))}")
            else:
                lines.append(f"    boundary alpha = {bounds['alpha'][r]:.10f} ({method}; "
                             f"regimes certified at {bounds['alpha_lo'][r]:.10f}, "
                             f"{bounds['alpha_hi'][r]:.10f}): "
                             f"{names.get(int(bounds['regime_below'][r]))} -> "
                             f"{names.get(int(bounds['regime_above'][r]))}")
        lines.append(f"    grid optimum vs refined: max J_grid/J* - 1 = {rel[i]:.3g}, "
                     f"max |{'p, q' if two else 'u'}_grid - {'p*, q*' if two else 'u*'}| = "
                     f"{dx[i]:.3g}")
    return lines


def robust_lines(wait, low, high, rob: dict, wc: dict) -> list[str]:
    """The text block of ``show`` (and of the command) for /optimize/robust; a coordinate
    J does not depend on is printed as free, at its tie-rule value."""
    from ..model.chain import free_coordinates

    def cell(v, free, width):
        return f"{f'{v:g} (free)' if free else f'{v:.4f}':>{width}}"

    lines = [f"robust     alpha in [{low:g}, {high:g}]",
             f"  {'D':>3} {'minimax regret (p, q)':>22} {'regret':>8} {'alpha_worst':>11}   "
             f"{'worst case (p, q)':>18} {'J_worst':>9}"]
    rf = free_coordinates(rob['p'], rob['q'])
    wf = free_coordinates(wc['p'], wc['q'])
    for i, d in enumerate(np.asarray(wait)):
        lines.append(f"  {int(d):>3} {cell(rob['p'][i], rf[0][i], 10)} "
                     f"{cell(rob['q'][i], rf[1][i], 10)}  "
                     f"{rob['regret'][i]:>7.2%} {rob['alpha_worst'][i]:>11.4f}   "
                     f"{cell(wc['p'][i], wf[0][i], 8)} {cell(wc['q'][i], wf[1][i], 8)}  "
                     f"{wc['J_worst'][i]:>9.4f}")
    return lines


def reach_limited_lines(data) -> list[str]:
    """The text block of ``optimize --reach-limit`` (and of ``show``) for
    /optimize/reach_limited: per D, the rows where the chosen policy changes along alpha
    (and the last), its J_est price over J* and its reach next to P*'s."""
    from ..model.naming import BOUND

    rl = data.reach_limited
    a = rl.attrs
    two = data.n_sensors == 2
    weighed = (f"the (p, q) grid of step {rl.step:g}" if two else
               f"P* moved toward each sensor alone in steps of {rl.step:g}")
    lines = [f"reach limit {rl.limit:g} m: the least {BOUND} with steady stealthy reach <= the "
             f"limit (level {rl.level:g}, {a.get('runs')} runs, seed {a.get('seed')}; "
             f"P* and {weighed})",
             f"  {'D':>3} {'alpha':>6} " + (f"{'p':>5} {'q':>5}" if two else
                                            f"{'policy (rows)':<24}")
             + f" {'J':>12} {'price':>8} {'reach [m]':>11} {'P* reach [m]':>12} {'tried':>5}"]
    if a.get("unbounded"):
        lines.insert(1, f"  unbounded where the spoofed sensor is used: {a['unbounded']}")
    with np.errstate(invalid="ignore", divide="ignore"):
        price = rl.J / data.J_star - 1
    for i, d in enumerate(data.wait):
        prev = None
        for k, al in enumerate(data.alpha):
            pol = tuple(np.round(rl.policy[i, k].ravel(), 12))
            if pol != prev or k == len(data.alpha) - 1:
                over = "  (above the limit: the least reach)" if rl.reach[i, k] > rl.limit \
                    else ""
                rows = "; ".join(" ".join(f"{v:.3g}" for v in row) for row in rl.policy[i, k])
                what = f"{rl.p[i, k]:>5.3g} {rl.q[i, k]:>5.3g}" if two else f"{rows:<24}"
                lines.append(f"  {int(d):>3} {al:>6.3f} {what} "
                             f"{rl.J[i, k]:>12.6g} {price[i, k]:>+8.1%} "
                             f"{rl.reach[i, k]:>11.4g} {rl.reach_star[i, k]:>12.4g} "
                             f"{int(rl.evaluated[i, k]):>5}{over}")
            prev = pol
    return lines


def names_of_file(info):
    """The :class:`~securetrack_cli.model.naming.Names` of the scenario a result records
    (its ``config`` attribute); neutral names if it cannot be read."""
    import yaml

    from ..errors import UserError
    from ..model.naming import Names
    from ..scenario.load import parse_config

    try:
        return parse_config(yaml.safe_load(info.config_yaml), "config attribute").names()
    except (UserError, yaml.YAMLError, TypeError, ValueError):
        # a damaged config: the tables and figures still come, in neutral words
        return Names(sensors=("S1", "S2"), states=(), units=(), vehicle="", paper=False)


def robust_block(rob) -> list[str]:
    """:func:`robust_lines` of a :class:`~securetrack_cli.data.optimize.RobustData`."""
    return robust_lines(rob.wait, rob.low, rob.high,
                        dict(p=rob.p, q=rob.q, regret=rob.regret, alpha_worst=rob.alpha_worst),
                        dict(p=rob.worst_p, q=rob.worst_q, J_worst=rob.J_worst))


def simulate_lines(data, schedule=(), names=None, flight=("hover", "kf")) -> list[str]:
    """What ``simulate`` prints after the Monte Carlo: the run (with the controller and
    estimator ``flight`` when they are not hover + kf), the attacker's schedule, per
    policy the RMS position error, the cost with its 95 % interval, the steady mean
    tr(Pi_k) over t >= simulation.settle next to the bound J_est(p, q) of eq. (22) ("not
    settled" where the window's mean still moves), and with a schedule the mean tr(Pi_k)
    per segment. ``names``: the scenario's words (default: from ``data.info``)."""
    from ..api import summarize
    from ..model.naming import BOUND, TRACE_STEADY
    from ..scenario.load import recorded_settle
    from ..workflows.defences import segment_means

    names = names_of_file(data.info) if names is None else names
    rms = names.with_unit("RMS", names.position_unit())
    settle = recorded_settle("" if data.info is None else data.info.config_yaml)

    how = "" if tuple(flight) == ("hover", "kf") else f", {flight[0]} + {flight[1]}"
    lines = [f"alpha = {data.alpha:g}, D = {data.wait}, {data.runs} runs x {data.steps} steps, "
             f"{data.plant} plant{how}, seed {data.seed}; steady: t >= {settle:g} s"]
    if schedule:
        lines.append("attack schedule: " + ", ".join(f"alpha {a:g} from {t:g} s"
                                                     for t, a in schedule)
                     + f" (alpha = {data.alpha:g} is the fixed policies' design alpha)")
    lines.append(f"{'policy':<14} {'p':>5} {'q':>5} {rms:>8} {'RMS>' + format(settle, 'g') + 's':>8} "
                 f"{'cost (95% CI)':>26} {TRACE_STEADY:>18} {BOUND:>9}")
    for row in summarize(data, settle):
        lo, hi = row["cost_ci95"]
        notes = []
        if row["settled"] is False:
            notes.append("not settled: the mean still moves, not comparable with the bound")
        if row["diverged_runs"]:
            notes.append(f"{row['diverged_runs']} runs diverged")
        lines.append(f"{row['policy']:<14} {row['p']:>5.2f} {row['q']:>5.2f} "
                     f"{row['rms_error']:>8.3f} {row['rms_error_settled']:>8.3f} "
                     f"{row['cost_mean']:>9.2f} [{lo:>7.2f}, {hi:>7.2f}] "
                     f"{row['trace_cov_ss']:>11.3f}+-{row['trace_cov_ss_se']:<5.3f} "
                     f"{row['J_bound']:>9.3f}" + (f"  ({'; '.join(notes)})" if notes else ""))
    if schedule:
        lines.append(f"mean tr P per schedule segment (from {settle:g} s into it):")
        for label, r in data.policies.items():
            segs = segment_means(data.time, r.trace_cov, schedule, settle)
            lines.append(f"  {label:<14} " + "  ".join(f"[{t0:g}, {t1:g}) s a={a:g}: {m:.3f}"
                                                       for t0, t1, a, m in segs))
    return lines


def integrity_lines(data, scenario) -> list[str]:
    """Per policy under an integrity attack (``simulate``): the detector's false-alarm
    rate before the spoof, the share of runs with a detection, the median detection time
    and the median max_deviation (the spoofer's largest drag despite the reaction); "not
    tested" where the policy flew no tested sensor (:func:`detection_summary`)."""
    detection = {label: run.detection for label, run in data.policies.items()
                 if run.detection is not None}
    if not detection:
        return []
    sim = scenario.simulation
    sp, dc = sim.spoof, sim.detector
    what = "no spoof" if sp is None else (
        f"spoof: {sp.kind} on {sp.sensor} {', '.join(sp.states)} from {sp.start:g} s")
    how = "detector: none" if dc is None or dc.type == "none" else (
        f"detector: {dc.type} on {', '.join(dc.sensors)}, on alarm {dc.on_alarm}")
    unit = names_of_file(data.info).position_unit()
    dev = "median max dev" + (f" [{unit}]" if unit else "")
    lines = [f"{what}; {how}",
             f"{'policy':<14} {'false alarms':>12} {'detected':>10} {'median t_det [s]':>17} "
             f"{dev:>19}"]
    start = spoof_step(data, scenario)
    for label, found in detection.items():
        row = detection_summary(found, start)
        alarms = (f"{row['false_alarm_rate']:>12.4f}" if row["tested_before_start"]
                  else f"{'not tested':>12}")
        if row["tested_after_start"]:
            after = (f"{row['detected']:>10.1%} {row['median_detection_time']:>17.2f}")
        else:
            after = f"{'not tested':>10} {'':>17}"
        lines.append(f"{label:<14} {alarms} {after} {row['median_max_deviation']:>19.2f}")
    return lines


def spoof_step(data, scenario) -> int | None:
    """The spoof's first step in a simulate result of ``scenario`` (None: no spoof)."""
    sp = scenario.simulation.spoof
    return None if sp is None else int(round(sp.start / data.sample_time))


def detection_summary(detection, start: int | None = None) -> dict:
    """The printed figures of one policy's :class:`~securetrack_cli.data.simulate.Detection`:
    false-alarm rate, share of runs with a detection, median detection time [s] and median
    max_deviation [m] (NaN without), and whether a tested sensor measured at any step
    before and from the spoof's first step ``start`` on (None: no spoof, every step is
    before it); the figures of a part never tested are NaN."""
    det = np.asarray(detection.detection_time)
    measured = np.isfinite(np.asarray(detection.statistic))
    first = measured.shape[1] if start is None else min(int(start), measured.shape[1])
    before, after = bool(measured[:, :first].any()), bool(measured[:, first:].any())
    hit = np.isfinite(det)
    dev = np.asarray(detection.max_deviation)
    finite = dev[np.isfinite(dev)]
    nan = float("nan")
    return dict(false_alarm_rate=float(detection.false_alarm_rate) if before else nan,
                detected=float(hit.mean()) if det.size and after else nan,
                median_detection_time=float(np.median(det[hit])) if hit.any() else nan,
                median_max_deviation=float(np.median(finite)) if finite.size else nan,
                tested_before_start=before, tested_after_start=after)


#: The times after the spoof's start at which ``detect`` reports its figures [s].
DETECT_MARKS = (1.0, 5.0, 10.0)


def detect_rows(data) -> dict:
    """Per policy of a detect file: P(detect by start + m) and the deviation then, for m in
    :data:`DETECT_MARKS` (what ``detect`` prints and ``show --json`` carries); ``tested``
    False (and P(detect) NaN) for a policy that flies no tested sensor after the start."""
    start = float(data.attrs.get("start", 0.0))
    idx = [min(int(np.searchsorted(data.time, start + m - 1e-9)), data.time.size - 1)
           for m in DETECT_MARKS]
    return {str(label): {"after_start": list(DETECT_MARKS),
                         "tested": bool(np.all(np.isfinite(data.p_detect[i]))),
                         "p_detect": [float(data.p_detect[i, k]) for k in idx],
                         "deviation": [float(data.deviation[i, k]) for k in idx]}
            for i, label in enumerate(data.policy)}


def detect_lines(data) -> list[str]:
    """What ``detect`` prints: the ARL0 and per policy P(detect) by 1, 5, 10 s after the
    start and the deviation then (without a reaction to the alarms)."""
    start = float(data.attrs.get("start", 0.0))
    unit = names_of_file(data.info).position_unit()
    unit = f" [{unit}]" if unit else ""
    lines = [f"detector {data.attrs.get('detector')}: ARL0 = {data.arl0:.1f} tested steps; "
             f"spoof from {start:g} s; {data.attrs.get('paths')} mode paths; deviation "
             "without a reaction",
             f"{'policy':<14} " + " ".join(f"{'P(det by +' + format(m, 'g') + ' s)':>16}"
                                           for m in DETECT_MARKS)
             + " " + " ".join(f"{'dev +' + format(m, 'g') + ' s' + unit:>14}"
                              for m in DETECT_MARKS)]
    for label, row in detect_rows(data).items():
        cells = (" ".join(f"{v:>16.4f}" for v in row["p_detect"]) if row["tested"]
                 else f"{'not tested (flies no tested sensor)':>50}")
        lines.append(f"{label:<14} " + cells
                     + " " + " ".join(f"{v:>14.2f}" for v in row["deviation"]))
    return lines


def describe_scenario(scenario) -> list[str]:
    """Lines summarising a scenario's resolved plant, sensors and attacker (``validate``)."""
    plant = scenario.plant()
    kind = ("the quadrotor (model)" if scenario.is_quadrotor
            else f"linear ({scenario.plant_config.time} time)")
    lines = [f"plant: {kind}, {_count(plant.n_states, 'state')}, "
             f"{_count(plant.b.shape[1], 'input')}, sample time {_fmt(plant.sample_time)} s"]
    system = scenario.system()
    waits = ", ".join(str(d) for d in scenario.wait)
    order = {i: f"S{k + 1}" for k, i in enumerate(system.selectable)}
    lines.append(f"sensors ({len(system.sensors)}):")
    for i, sen in enumerate(system.sensors):
        names = [plant.states[j] for j in np.argmax(sen.c, axis=1)]
        role = order.get(i, "always on")
        if role == "S2":
            wait = f"wait: the wait axis D = {waits}"
        elif role == "always on":
            wait = "every step"
        else:
            wait = f"wait {int(sen.wait)}"
        lines.append(f"  {sen.name} [{role}]: measures {', '.join(names)} "
                     f"({_count(sen.rows, 'row')});"
                     f" noise {matrix_summary(sen.noise)}; jam {sen.jam}; {wait}")
    attack = system.attack
    text = f"attack: {attack.model}"
    if attack.model == "bursty":
        c = attack.memory
        text += (f", correlation c = {_fmt(c)} (P(jammed next | jammed) = alpha + {_fmt(c)}"
                 f" (1 - alpha), mean burst at alpha = 0.5: "
                 f"{_fmt(1.0 / (1.0 - (0.5 + 0.5 * c)))} steps)")
    else:
        text += " (jammed i.i.d. with probability alpha)"
    if any(sen.jam == "noise" for sen in system.sensors):
        text += f", inflation {_fmt(attack.inflation)}"
    jammed = [sen.name for sen in system.sensors if sen.jam != "none"]
    text += f"; jams {', '.join(jammed) if jammed else 'no sensor'}"
    lines.append(text)
    jammer = scenario.strategic
    if jammer is not None:  # the strategic jammer of `game`
        budget = ", ".join(_fmt(b) for b in jammer.budget)
        text = f"game: a strategic {jammer.family} jammer, budget {budget}"
        if jammer.correlation is not None:
            text += (f", correlation in [{_fmt(jammer.correlation[0])}, "
                     f"{_fmt(jammer.correlation[1])}]")
        if jammer.cost is not None:
            text += f", cost {_fmt(jammer.cost)} per jammed step"
        lines.append(text)
    states = scenario.simulation.states
    lines.append(f"simulate: the circle on {', '.join(states)}" if states else
                 "simulate: needs simulation.reference.states (2 or 3 state names)")
    return lines


def _count(k: int, what: str) -> str:
    return f"{k} {what}{'' if k == 1 else 's'}"


def matrix_summary(m: np.ndarray) -> str:
    """'s I', 'diag [..]' or 'full b x b, eigenvalues lo .. hi'."""
    d = np.diag(m)
    if np.array_equal(m, np.diag(d)):
        if np.all(d == d[0]):
            return f"{_fmt(d[0])} I"
        return "diag [" + ", ".join(_fmt(x) for x in d) + "]"
    lam = np.linalg.eigvalsh(m)
    return f"full {m.shape[0]} x {m.shape[0]}, eigenvalues {_fmt(lam[0])} .. {_fmt(lam[-1])}"


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def study_rows(data) -> list[dict]:
    """Per point and D: the point's values, the regime of the optimum at each alpha
    (compressed to its changes) and the J* range; the rows of ``show``'s study table."""
    rows = []
    n_points = int(np.prod(data.shape))
    names = data.regime_names
    for flat in range(n_points):
        idx = np.unravel_index(flat, data.shape)
        for i, d in enumerate(data.wait):
            reg = data.regime[idx + (i,)]
            spans, start = [], 0
            for k in range(1, len(data.alpha) + 1):
                if k == len(data.alpha) or reg[k] != reg[start]:
                    spans.append({"alpha_from": float(data.alpha[start]),
                                  "alpha_to": float(data.alpha[k - 1]),
                                  "regime": names.get(int(reg[start]), str(int(reg[start])))})
                    start = k
            j = data.J_star[idx + (i,)]
            rows.append({"point": flat, "values": data.point_values(flat), "wait": int(d),
                         "regimes": spans, "J_star_min": float(np.nanmin(j)) if
                         np.isfinite(j).any() else float("inf"),
                         "J_star_max": float(np.nanmax(np.where(np.isfinite(j), j, -np.inf)))
                         if np.isfinite(j).any() else float("inf")})
    return rows


def break_even_rows(data) -> list[dict]:
    """The break-even values of a study, one dict each: the parameter, the other
    parameters' values, D, alpha, the value (its bracket), the regimes and the method."""
    b, names = data.break_even, data.regime_names
    out = []
    for r in range(len(b["value"])):
        path = data.parameters[int(b["parameter"][r])]
        others = {k: v for k, v in data.point_values(int(b["point"][r])).items() if k != path}
        out.append({"parameter": path, "others": others, "wait": int(b["wait"][r]),
                    "alpha": float(b["alpha"][r]), "value": float(b["value"][r]),
                    "value_lo": float(b["value_lo"][r]), "value_hi": float(b["value_hi"][r]),
                    "regime_below": names.get(int(b["regime_below"][r])),
                    "regime_above": names.get(int(b["regime_above"][r])),
                    "method": str(b["method"][r])})
    return out


def study_lines(data) -> list[str]:
    """The table of a :class:`~securetrack_cli.data.study.StudyData`: per point and D the
    regimes over alpha, then the break-even values."""
    lines = []
    for row in study_rows(data):
        vals = ", ".join(f"{k} = {v:g}" for k, v in row["values"].items())
        spans = "; ".join(f"{s['regime']} alpha {s['alpha_from']:g}-{s['alpha_to']:g}"
                          for s in row["regimes"])
        lines.append(f"{vals}  D {row['wait']}: J* {row['J_star_min']:.6g}.."
                     f"{row['J_star_max']:.6g}; {spans}")
    rows = break_even_rows(data)
    if rows:
        lines.append("break-even (where the optimal policy's regime changes between two "
                     "values of a parameter):")
    for r in rows:
        others = "".join(f", {k} = {v:g}" for k, v in r["others"].items())
        if r["method"] == "grid":
            where = f"between {r['value_lo']:g} and {r['value_hi']:g}"
        else:
            where = (f"{r['value']:.10g} ({r['method']}; regimes at {r['value_lo']:.10g}, "
                     f"{r['value_hi']:.10g})")
        lines.append(f"  {r['parameter']} = {where}  at D {r['wait']}, alpha "
                     f"{r['alpha']:g}{others}: {r['regime_below']} -> {r['regime_above']}")
    sim = data.simulation
    if sim is not None:
        lines.append(f"Monte Carlo of the optimal policy ({sim['runs']} runs, seed "
                     f"{sim['seed']}, alpha {sim['alpha']:g}, D {sim['wait']}):")
        for flat in range(int(np.prod(data.shape))):
            idx = np.unravel_index(flat, data.shape)
            vals = ", ".join(f"{k} = {v:g}" for k, v in data.point_values(flat).items())
            lines.append(f"  {vals}: RMS error {sim['rms_error'][idx]:.4g} (settled "
                         f"{sim['rms_error_settled'][idx]:.4g}), mean tr(Pi) "
                         f"{sim['trace_cov_ss'][idx]:.4g} +- {sim['trace_cov_ss_se'][idx]:.2g}"
                         f" vs J_bound {sim['J_bound'][idx]:.4g}")
    return lines


def game_rows(data) -> list[dict]:
    """Per (budget, D), what ``game`` prints and ``show --json`` carries."""
    rows = []
    for b, budget in enumerate(data.budget):
        for i, d in enumerate(data.wait):
            rows.append({
                "budget": float(budget), "wait": int(d),
                "V_lead": float(data.V_lead[b, i]), "V_follow": float(data.V_follow[b, i]),
                "saddle": bool(data.saddle[b, i]),
                "policy": [float(v) for v in data.policy[b, i]],
                "alpha_best": float(data.alpha_best[b, i]),
                "correlation_best": float(data.correlation_best[b, i]),
                "certified": bool(data.certified[b, i]),
                "follower_policy": [float(v) for v in data.follower_policy[b, i]],
                "follower_alpha": float(data.follower_alpha[b, i]),
                "follower_correlation": float(data.follower_correlation[b, i]),
                "iid_policy": [float(v) for v in data.iid_policy[b, i]],
                "J_iid_policy": float(data.J_iid_policy[b, i]),
            })
    return rows


def game_lines(data) -> list[str]:
    """What ``game`` prints: the jammer, then per (budget, D) both values, the saddle
    flag, the leader policy and the jammer's best response, and the i.i.d.-optimal
    policy's payoff against its best jammer."""
    fam = data.family + (f", correlation in [{data.correlation[0]:g}, "
                         f"{data.correlation[1]:g}]" if data.family == "bursty" else "")
    cost = f", cost {data.cost:g} per jammed step" if data.cost else ""
    lines = [f"jammer: {fam}{cost}",
             f"{'budget':>6} {'D':>3} {'V_lead':>11} {'V_follow':>11} {'saddle':>6} "
             f"{'p':>7} {'q':>7} {'alpha*':>7} {'corr*':>6} {'cert':>4} {'J_iid_policy':>12} "
             f"{'worse':>8}"]
    for r in game_rows(data):
        with np.errstate(invalid="ignore", divide="ignore"):
            worse = r["J_iid_policy"] / r["V_lead"] - 1.0
        lines.append(f"{r['budget']:>6g} {r['wait']:>3} {r['V_lead']:>11.5g} "
                     f"{r['V_follow']:>11.5g} {'yes' if r['saddle'] else 'no':>6} "
                     f"{r['policy'][0]:>7.4f} {r['policy'][1]:>7.4f} {r['alpha_best']:>7.4f} "
                     f"{r['correlation_best']:>6.3f} {'ok' if r['certified'] else 'no':>4} "
                     f"{r['J_iid_policy']:>12.5g} {worse:>+8.1%}")
    return lines


def stealth_rows(data) -> dict:
    """Per policy of a stealth file: J_est, the steady reach (the mean at the last time)
    and the 95th percentile there (what ``stealth`` prints and ``show --json`` carries)."""
    return {str(label): {"J": float(data.J[i]), "reach_steady": float(data.reach_steady[i]),
                         "reach_p95_end": float(data.reach_p95[i, -1])}
            for i, label in enumerate(data.policy)}


def stealth_lines(data) -> list[str]:
    """What ``stealth`` prints: the attack and test, per policy J_est (the bound) and the
    reach, and with a frontier its Pareto policies and the one chosen at the reach limit."""
    from ..model.naming import BOUND

    a = data.attrs
    lines = [f"stealthy spoof of {a.get('sensor')} ({a.get('rows')}) from {a.get('start', 0):g} s "
             f"at level {a.get('level'):g} against chi2 at {a.get('false_alarm'):g} on "
             f"{a.get('tested') or 'nothing'}; alpha = {a.get('alpha'):g}, D = {a.get('wait')}, "
             f"{a.get('runs')} mode paths"]
    if a.get("unbounded"):
        lines.append(f"reach unbounded: {a['unbounded']}")
    lines.append(f"{'policy':<16} {BOUND:>12} {'steady reach [m]':>17} "
                 f"{'p95 at end [m]':>15}")
    for label, row in stealth_rows(data).items():
        lines.append(f"{label:<16} {_fmt(row['J']):>12} {row['reach_steady']:>17.4g} "
                     f"{row['reach_p95_end']:>15.4g}")
    fr = data.frontier
    if fr is not None:
        lines.append(f"frontier over {fr.p.size} (p, q) policies (the {BOUND} against the "
                     "steady reach):")
        lines.append(f"{'p':>6} {'q':>6} {BOUND:>12} {'steady reach [m]':>17}")
        for i in fr.pareto:
            lines.append(f"{fr.p[i]:>6.3f} {fr.q[i]:>6.3f} {_fmt(fr.J[i]):>12} "
                         f"{fr.reach_steady[i]:>17.4g}")
        if fr.chosen >= 0:
            c = int(fr.chosen)
            fits = fr.reach_steady[c] <= fr.reach_limit
            lines.append(f"reach limit {fr.reach_limit:g} m: p = {fr.p[c]:.3f}, q = "
                         f"{fr.q[c]:.3f}, {BOUND} = {_fmt(fr.J[c])}, reach "
                         f"{fr.reach_steady[c]:.4g} m" + ("" if fits else
                                                           " (no policy meets the limit: "
                                                           "the least reach)"))
    return lines
