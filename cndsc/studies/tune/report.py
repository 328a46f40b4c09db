"""What ``cndsc tune`` writes besides tune.json: tuned.toml and report.md."""

from __future__ import annotations

import dataclasses

import numpy as np

from cndsc.config import Config, table_toml, to_toml

__all__ = ["tuned_toml", "report_md", "active_bounds"]


def tuned_toml(cfg: Config, description: str, raw: dict) -> str:
    """The resolved configuration with the tuned gains, plus the [sweep] and [tune]
    tables it came with (so the file also works for `cndsc sweep` and `cndsc tune`)."""
    text = to_toml(dataclasses.replace(cfg, description=description))
    for name in ("sweep", "tune"):
        if raw.get(name):
            text += "\n" + table_toml(name, raw[name])
    return text


def active_bounds(doc: dict, rel: float = 1e-3) -> list[dict]:
    """Tuned elements within ``rel`` (in log) of a bound: the box, not the cost, holds them."""
    out = []
    for name, v, lo, hi in zip(doc["names"], doc["tuned"], doc["lower"], doc["upper"]):
        for side, b in (("lower", lo), ("upper", hi)):
            if abs(np.log(v / b)) < rel:
                out.append(dict(name=name, bound=side, value=b))
    return out


def _fmt(v, scale=1.0, digits=3):
    return "fails" if v is None else f"{v * scale:.{digits}g}"


def _rms(m: dict) -> str:
    return ", ".join(f"{x * 1e3:.3g}" for x in m["rms_error_last_period"]) if m["success"] \
        else f"fails at {m['t_end']:.3g} s"


def _umax(m: dict, lim: list) -> str:
    if not m["success"] and not m.get("max_abs_voltage"):
        return "-"
    u = m["max_abs_voltage"]
    over = any(a > b > 0 for a, b in zip(u, lim))
    return ", ".join(f"{x:.4g}" for x in u) + (" **over**" if over else "")


def report_md(doc: dict, cfg: Config) -> str:
    """DIR/report.md from the tune.json document."""
    lines = [f"# `cndsc tune`: {doc['preset'] or doc['config']}", ""]
    cmd = "cndsc tune" + (f" --preset {doc['preset']}" if doc["preset"] else "") \
        + (f" --config {doc['config']}" if doc["config"] else "") \
        + "".join(f" --set {s}" for s in doc["sets"]) \
        + f" --params {','.join(doc['params'])} --train {doc['train']} --holdout {doc['holdout']} --seed {doc['seed']}" \
        + f" --sample-rate {doc['sample_rate']:g}"
    lim = doc["voltage_limit"]
    limit_text = (f"|u_j| ≤ {', '.join(f'{u:g}' for u in lim)} V (plant.motor.voltage_limit, applied by the plant "
                  f"and a hard constraint of the tuning: smooth grid maximum below {1 - doc['voltage_margin']:g} of it "
                  f"on every training plant, a quadratic penalty raised until it holds)") if any(lim) else "no voltage limit set (plant.motor.voltage_limit = 0)"
    if any(doc["current_limit"]):
        limit_text += f"; |i_j| ≤ {', '.join(f'{i:g}' for i in doc['current_limit'])} A (tune.current_limit)"
    lines += [f"`{cmd}`", "",
              f"Law `{cfg.controller.kind}`; cost J = ∫(|q − q_d|² + w|u|²) dt over {doc['horizon']:g} s, "
              f"w = {doc['voltage_weight']:g} rad²/V², mean over the plants (J below: the exact model's); tuning model: RK4 at "
              f"{doc['step']:g} s, compiled, smoothed (simulation.smoothing = {doc['smoothing']:g}); {limit_text}; "
              f"horizons {', '.join(f'{h:g}' for h in doc['horizons'])} s; "
              f"{len(doc['history'])} iterations in {doc['seconds']:.0f} s. Training plants draw from "
              f"default_rng([{doc['seed']}, 1, j]), held-out plants from default_rng([{doc['seed']}, 2, j]). "
              f"RMS error (last reference period) and max |u| (the command) come from the exact model over "
              f"{cfg.simulation.t_final:g} s with the voltage limit applied (`cndsc simulate --config tuned.toml` "
              f"with the plant's values{_check_text(doc)}); 'sampled' is the drive's step at {doc['sample_rate']:g} Hz "
              f"in float32.", "",
              "## Gains", "", "| gain | start | tuned | bounds | active |", "|---|---|---|---|---|"]
    active = {a["name"]: a["bound"] for a in doc.get("active", [])}
    for name, a, b, lo, hi in zip(doc["names"], doc["start"], doc["tuned"], doc["lower"], doc["upper"]):
        lines.append(f"| {name} | {a:.4g} | {b:.4g} | [{lo:g}, {hi:g}] | {active.get(name, '')} |")
    if active:
        lines += ["", "Active bounds (the tuned value sits on them): "
                  + ", ".join(f"{n} at its {s} bound" for n, s in active.items()) + "."]
    lines += ["", "## Cost and tracking", ""]
    lines += [f"| plants | gains | controller | mean J | completed {cfg.simulation.t_final:g} s | "
              "RMS e, median [mrad] (per joint) | RMS e, worst [mrad] | max abs u, worst [V] | within the limit |",
              "|---|---|---|---|---|---|---|---|---|"]
    for group in ("train", "holdout"):
        rows = [r for r in doc["plants"] if r["group"] == group]
        if not rows:
            continue
        for name, mode in (("start", ""), ("tuned", ""), ("tuned", "_sampled")):
            costs = [r[f"cost_{name}"] for r in rows]
            mean_j = None if any(c is None for c in costs) else float(np.mean(costs))
            ms = [r[name + mode] for r in rows]
            ok = [m for m in ms if m["success"]]
            within = sum(all(a <= b or b == 0 for a, b in zip(m["max_abs_voltage"], r["voltage_limit"]))
                         for m, r in zip(ms, rows) if m["success"])
            if ok:
                e = np.array([m["rms_error_last_period"] for m in ok]) * 1e3
                u = np.array([m["max_abs_voltage"] for m in ok])
                med = ", ".join(f"{x:.3g}" for x in np.median(e, axis=0))
                worst = ", ".join(f"{x:.3g}" for x in e.max(axis=0))
                umax = ", ".join(f"{x:.4g}" for x in u.max(axis=0))
            else:
                med = worst = umax = "-"
            lines.append(f"| {group} ({len(rows)}) | {name} | {'sampled' if mode else 'continuous'} | "
                         f"{_fmt(mean_j) if not mode else ''} | {len(ok)} of {len(rows)} | {med} | {worst} | "
                         f"{umax} | {within if any(lim) else '-'} of {len(rows)} |")
    lines += ["", "## Per plant", "",
              "RMS e [mrad] and max |u| [V] per joint; the limit per joint in the last column.", "",
              "| plant | J start | J tuned | RMS e start | RMS e tuned | RMS e tuned, sampled | max abs u start | "
              "max abs u tuned | max abs u tuned, sampled | limit [V] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["plants"]:
        lim_r = r["voltage_limit"]
        lines.append(f"| {r['plant']} | {_fmt(r['cost_start'])} | {_fmt(r['cost_tuned'])} | {_rms(r['start'])} | "
                     f"{_rms(r['tuned'])} | {_rms(r['tuned_sampled'])} | {_umax(r['start'], lim_r)} | "
                     f"{_umax(r['tuned'], lim_r)} | {_umax(r['tuned_sampled'], lim_r)} | "
                     f"{', '.join(f'{u:g}' for u in lim_r) if any(lim_r) else 'none'} |")
    if doc["message"]:
        lines += ["", f"Optimiser: {doc['message']}"]
    return "\n".join(lines) + "\n"


def _check_text(doc: dict) -> str:
    sets = doc.get("check_sets") or []
    return ", and " + ", ".join(f"`{s}`" for s in sets) if sets else ""
