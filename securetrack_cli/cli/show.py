"""``securetrack show``: what a result file holds, as text or one JSON document."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

from ..errors import UserError
from .console import input_path, interruptible, out
from .text import (integrity_lines, optima_table, optimize_lines, reach_limited_lines,
                   robust_block,
                   simulate_lines)


@interruptible()
def show(file: Path = typer.Argument(..., help="A securetrack HDF5 file."),
         check: bool = typer.Option(False, "--check", help="Verify every checksum too."),
         as_json: bool = typer.Option(False, "--json", help="Print one JSON document (for scripts): provenance, the optimum for every (D, alpha), simulate summaries.")) -> None:
    """Summarise a result file: scenario, grids, optima, provenance."""
    import yaml

    from ..store.common import probe_readable
    from ..store.files import read_file

    file = input_path(file)
    probe_readable(file)  # a file that crashes libhdf5 is one line, not a segfault
    # read (and verify) the data before printing anything: nothing from a damaged file
    found = read_file(file, check=check)
    info = found.info
    try:
        cfg = yaml.safe_load(info.config_yaml)
    except yaml.YAMLError:
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not "
                        "valid YAML)") from None
    if not isinstance(cfg, dict):
        raise UserError(f"{file}: damaged securetrack file (the 'config' attribute is not a "
                        "mapping)")
    scenario = _recorded(cfg)
    if as_json:  # everything verified and read first: one whole document or an error
        names = _check_file(found, cfg) if check else None
        typer.echo(json.dumps(_show_document(file, found, cfg, names), indent=2,
                              allow_nan=False))
        return
    out.print(f"file       {file}", markup=False)
    out.print(f"scenario   {cfg.get('name', '?')}", markup=False)
    out.print(f"version    securetrack {info.version}", markup=False)
    out.print(f"created    {info.created}", markup=False)
    out.print(f"config     sha256 {info.config_sha256}", markup=False)
    s, opt, sim, det = found.sweep, found.optimize, found.simulate, found.detect
    if s is not None:
        out.print(f"sweep      D {list(map(int, s.wait))}, {len(s.alpha)} alpha "
                  f"[{s.alpha.min():g}, {s.alpha.max():g}], p {len(s.p)} x q {len(s.q)} "
                  f"({s.J.size} points, {int(np.isinf(s.J).sum())} divergent)", markup=False)
        for line in optima_table(s.wait, s.alpha, s.p_star, s.q_star, s.J_star):
            out.print("  " + line, markup=False)
    if opt is not None:
        out.print(f"optimize   D {list(map(int, opt.wait))}, {len(opt.alpha)} alpha "
                  f"[{opt.alpha.min():g}, {opt.alpha.max():g}], {opt.n_sensors} sensors, "
                  f"{len(opt.boundaries['alpha'])} boundaries "
                  f"({len(opt.samples['alpha'])} optima between axis points); start: "
                  f"{opt.attrs.get('start_grid', '?')}; search: "
                  f"{opt.attrs.get('search', 'pattern')}; boundaries: "
                  f"{opt.attrs.get('boundaries', 'bisection')}", markup=False)
        for line in optimize_lines(opt):
            out.print("  " + line, markup=False)
        if opt.robust is not None:
            for line in robust_block(opt.robust):
                out.print(line, markup=False)
        if opt.reach_limited is not None:
            for line in reach_limited_lines(opt):
                out.print(line, markup=False)
    if sim is not None:  # the table simulate printed when it wrote the file
        settings = None if scenario is None else scenario.simulation
        schedule = () if settings is None else settings.attack_schedule
        flight = ("hover", "kf") if settings is None else (settings.controller,
                                                            settings.estimator)
        out.print("simulate", markup=False)
        lines = simulate_lines(sim, schedule, flight=flight)
        if scenario is not None:
            lines += integrity_lines(sim, scenario)
        for line in lines:
            out.print("  " + line, markup=False)
        _show_defences(sim)
    if det is not None:
        from .text import detect_lines

        for i, line in enumerate(detect_lines(det)):
            out.print(("detect     " if i == 0 else "  ") + line, markup=False)
    if found.study is not None:
        from .text import study_lines

        st = found.study
        out.print(f"study      {', '.join(st.parameters)}{' (paired)' if st.paired else ''}: "
                  f"{int(np.prod(st.shape))} points, D {list(map(int, st.wait))}, "
                  f"{len(st.alpha)} alpha, {len(st.break_even['value'])} break-even values",
                  markup=False)
        for line in study_lines(st):
            out.print("  " + line, markup=False)
    if found.game is not None:
        from .text import game_lines

        for i, line in enumerate(game_lines(found.game)):
            out.print(("game       " if i == 0 else "  ") + line, markup=False)
    if found.stealth is not None:
        from .text import stealth_lines

        for i, line in enumerate(stealth_lines(found.stealth)):
            out.print(("stealth    " if i == 0 else "  ") + line, markup=False)
    if check:
        names = _check_file(found, cfg)
        out.print(f"checksums  ok ({len(names)} datasets)", markup=False)


def _recorded(cfg: dict):
    """The scenario a file records, or None if its config no longer reads as one."""
    from ..scenario.load import parse_config

    try:
        return parse_config(cfg, "config attribute")
    except UserError:
        return None


def _check_file(found, cfg: dict) -> tuple[str, ...]:
    """show --check: every dataset's checksum (verified as the file was read), the
    provenance, the config hashes."""
    from ..store.common import verify_provenance

    info = found.info
    file = info.path
    verify_provenance(info)
    recorded = _recorded(cfg)
    if recorded is None or recorded.config_sha256() != info.config_sha256:
        raise UserError(f"{file}: the 'config' attribute does not match config_sha256: "
                        "the file is damaged")
    if recorded.physics_sha256() != info.physics_sha256:
        raise UserError(f"{file}: the 'config' attribute does not match physics_sha256: "
                        "the file is damaged")
    return found.checked


def _plain(value):
    """JSON-ready: numpy scalars and arrays to Python; NaN and +-inf to None (null)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def _show_document(file: Path, found, cfg: dict, checked: list[str] | None) -> dict:
    """What ``show --json`` prints (see docs/files.md, "show --json")."""
    from .. import api

    info, s, opt, sim = found.info, found.sweep, found.optimize, found.simulate
    doc: dict = {
        "file": str(file),
        "scenario": cfg.get("name"),
        "provenance": {"securetrack_version": info.version, "created": info.created,
                       "config_sha256": info.config_sha256,
                       "physics_sha256": info.physics_sha256},
        "groups": list(info.groups),
    }
    if s is not None:
        doc["sweep"] = {
            "wait": s.wait, "alpha": s.alpha, "n_p": len(s.p), "n_q": len(s.q),
            "p_range": [s.p.min(), s.p.max()], "q_range": [s.q.min(), s.q.max()],
            "points": int(s.J.size), "divergent": int(np.isinf(s.J).sum()),
            "tol": s.tol, "max_iter": s.max_iter,
            "optima": [{"wait": d, "alpha": a, "p_star": s.p_star[i, k],
                        "q_star": s.q_star[i, k], "J_star": s.J_star[i, k]}
                       for i, d in enumerate(s.wait) for k, a in enumerate(s.alpha)],
        }
    if opt is not None:
        n = opt.n_sensors
        doc["optimize"] = {
            "wait": opt.wait, "alpha": opt.alpha, "n_sensors": n,
            "search": str(opt.attrs.get("search", "pattern")),
            "boundary_method": str(opt.attrs.get("boundaries", "bisection")),
            "optima": [{"wait": d, "alpha": a, "policy": opt.policy[i, k],
                        "usage": opt.usage[i, k], "J_star": opt.J_star[i, k],
                        "gradient": opt.gradient[i, k],
                        **({"p_star": opt.policy[i, k, 0, 1], "q_star": opt.policy[i, k, 1, 0]}
                           if n == 2 else {})}
                       for i, d in enumerate(opt.wait) for k, a in enumerate(opt.alpha)],
            "boundaries": [{"wait": w, "alpha": a, "method": m} for w, a, m in
                           zip(opt.boundaries["wait"], opt.boundaries["alpha"],
                               opt.boundaries["method"])],
        }
        if opt.robust is not None:
            doc["robust"] = _robust_document(opt.robust)
        if opt.reach_limited is not None:
            doc["reach_limited"] = _reach_limited_document(opt)
    if sim is not None:
        doc["simulate"] = {
            "alpha": sim.alpha, "wait": sim.wait, "runs": sim.runs, "steps": sim.steps,
            "seed": sim.seed, "plant": sim.plant, "sample_time": sim.sample_time,
            "policies": {row["policy"]: {k: v for k, v in row.items() if k != "policy"}
                         for row in api.summarize(sim)},
        }
        detection = {label: run.detection for label, run in sim.policies.items()
                     if run.detection is not None}
        if detection:  # the integrity figures simulate printed
            from .text import detection_summary, spoof_step

            recorded = _recorded(cfg)
            start = None if recorded is None else spoof_step(sim, recorded)
            doc["simulate"]["detection"] = {label: detection_summary(d, start)
                                            for label, d in detection.items()}
        doc.update(_defences_document(sim))
    if found.detect is not None:
        doc["detect"] = _detect_document(found.detect)
    if found.study is not None:
        from .text import break_even_rows, study_rows

        st = found.study
        doc["study"] = {"parameters": list(st.parameters), "paired": st.paired,
                        "values": st.values, "wait": st.wait, "alpha": st.alpha,
                        "points": study_rows(st), "break_even": break_even_rows(st),
                        "simulation": st.simulation}
    if found.game is not None:
        from .text import game_rows

        g = found.game
        doc["game"] = {"family": g.family, "correlation": g.correlation, "cost": g.cost,
                       "budget": g.budget, "wait": g.wait, "budget_sweep": g.budget_sweep,
                       "games": game_rows(g)}
    if found.stealth is not None:
        doc["stealth"] = _stealth_document(found.stealth)
    doc["config"] = cfg
    if checked is not None:
        doc["checked"] = {"ok": True, "datasets": len(checked)}
    return _plain(doc)


def _stealth_document(data) -> dict:
    """show --json's ``stealth`` block: what ``show`` prints of a stealth file."""
    from .text import stealth_rows

    doc = {"attrs": dict(data.attrs), "time": data.time, "policies": stealth_rows(data)}
    fr = data.frontier
    if fr is not None:
        doc["frontier"] = {
            "grid": [{"p": fr.p[i], "q": fr.q[i], "J": fr.J[i],
                      "reach_steady": fr.reach_steady[i]} for i in range(fr.p.size)],
            "pareto": [int(i) for i in fr.pareto],
            "chosen": None if fr.chosen < 0 else {
                "index": int(fr.chosen), "reach_limit": fr.reach_limit, "p": fr.p[fr.chosen],
                "q": fr.q[fr.chosen], "J": fr.J[fr.chosen],
                "reach_steady": fr.reach_steady[fr.chosen]}}
    return doc


def _detect_document(det) -> dict:
    """show --json's ``detect`` block: what ``show`` prints of a detect file."""
    from .text import detect_rows

    return {"detector": det.attrs.get("detector"), "arl0": float(det.arl0),
            "start": float(det.attrs.get("start", 0.0)), "paths": det.attrs.get("paths"),
            "policies": detect_rows(det)}


def _robust_document(rob) -> dict:
    """show --json's ``robust`` block: the interval and, per D, the minimax-regret and the
    worst-case policy, each with ``free``: the coordinates J does not depend on (set by
    the tie rule)."""
    from ..model.chain import free_coordinates

    def free(p, q):
        fp, fq = free_coordinates(p, q)
        return [name for name, f in (("p", fp), ("q", fq)) if f]

    return {"low": rob.low, "high": rob.high,
            "policies": [{"wait": d, "minimax_regret": {"p": rob.p[i], "q": rob.q[i],
                                                        "regret": rob.regret[i],
                                                        "alpha_worst": rob.alpha_worst[i],
                                                        "free": free(rob.p[i], rob.q[i])},
                          "worst_case": {"p": rob.worst_p[i], "q": rob.worst_q[i],
                                         "J_worst": rob.J_worst[i],
                                         "free": free(rob.worst_p[i], rob.worst_q[i])}}
                         for i, d in enumerate(np.asarray(rob.wait))]}


def _reach_limited_document(opt) -> dict:
    """show --json's ``reach_limited`` block: the limit, the level, the flight, and per (D,
    alpha) the chosen policy (``p``, ``q`` too for two sensors), its J and reach, P*'s J
    and reach."""
    rl = opt.reach_limited
    two = opt.n_sensors == 2
    return {"reach_limit": rl.limit, "level": rl.level, "step": rl.step,
            **{k: v for k, v in rl.attrs.items()},
            "policies": [{"wait": d, "alpha": a, "policy": rl.policy[i, k],
                          **({"p": rl.p[i, k], "q": rl.q[i, k]} if two else {}),
                          "J": rl.J[i, k], "reach": rl.reach[i, k],
                          "within": bool(rl.reach[i, k] <= rl.limit),
                          "J_star": opt.J_star[i, k], "reach_star": rl.reach_star[i, k],
                          "evaluated": rl.evaluated[i, k]}
                         for i, d in enumerate(opt.wait) for k, a in enumerate(opt.alpha)]}


def _defences_document(sim) -> dict:
    """show --json's blocks of what :func:`_show_defences` prints: ``attacker`` (the true
    alpha's pieces) and ``adaptive`` (per label, the estimate's and the policy's means)."""
    doc: dict = {}
    if sim.alpha_true is not None:
        at = sim.alpha_true
        starts = np.concatenate([[0], np.flatnonzero(np.diff(at)) + 1])
        doc["attacker"] = [{"from_step": k, "alpha": at[k]} for k in starts]
    adaptive = {label: run.adaptive for label, run in sim.policies.items()
                if run.adaptive is not None}
    if adaptive:
        doc["adaptive"] = {label: {"alpha_hat_mean": a.alpha_hat.mean(),
                                   "alpha_hat_last": a.alpha_hat[:, -1].mean(),
                                   "p_mean": a.policy[..., 0].mean(),
                                   "q_mean": a.policy[..., 1].mean()}
                           for label, a in adaptive.items()}
    return doc


def _show_defences(sim) -> None:
    if sim.alpha_true is not None:
        at = sim.alpha_true
        change = np.flatnonzero(np.diff(at)) + 1
        segs = ", ".join(f"{at[k]:g} from step {k}" for k in np.concatenate([[0], change]))
        out.print(f"  attacker   alpha {segs}", markup=False)
    for label, run in sim.policies.items():
        if run.adaptive is None:
            continue
        ah, pol = run.adaptive.alpha_hat, run.adaptive.policy
        who = "adaptive" if label == "adaptive" else f"{label} (adaptive)"
        out.print(f"  {who}: alpha_hat mean {ah.mean():.4f} (last step "
                  f"{ah[:, -1].mean():.4f}), mean p {pol[..., 0].mean():.4f}, "
                  f"mean q {pol[..., 1].mean():.4f}", markup=False)
