"""``cndsc tune``: tune, evaluate on training and held-out plants, write the run folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cndsc.config import load_config, load_raw
from cndsc.util import interrupt
from cndsc.studies.tune.evaluate import check_sets, run_task, sampled_overrides, simulate_plant
from cndsc.studies.tune.fast import RolloutObjective
from cndsc.studies.tune.optimise import log_stderr, tune
from cndsc.studies.tune.plants import draw_plants
from cndsc.studies.tune.report import active_bounds, report_md, tuned_toml
from cndsc.studies.tune.spec import HOLDOUT_STREAM, TRAIN_STREAM, gain_overrides, gain_vector, parse_tune, with_gains

__all__ = ["run", "simulate_plant"]

def run(preset, config_file, sets: list[str], params_flag: str | None, train: int, holdout: int,
        seed: int, out: Path, log=log_stderr, workers: int = 1, scheduler: str | None = None,
        sample_rate: float | None = None) -> dict:
    """`cndsc tune`: tune, then write DIR/tuned.toml, DIR/report.md and DIR/tune.json.
    Plants are evaluated on ``workers`` local processes or the dask ``scheduler``."""
    from cndsc.studies.sweep_exec import executor

    cfg = load_config(preset, config_file, sets)
    raw = load_raw(preset, config_file, sets)
    spec = parse_tune(raw.get("tune"), cfg, params_flag)
    rate = float(sample_rate if sample_rate is not None else cfg.sampled.sample_rate)
    check = check_sets(cfg)  # the exact-model check's integrator (the plants'; the tuning is RK4)
    train_plants = draw_plants(preset, config_file, [*sets, *check], seed, TRAIN_STREAM, train)
    holdout_plants = draw_plants(preset, config_file, [*sets, *check], seed, HOLDOUT_STREAM, holdout)
    p0 = gain_vector(cfg, spec.params)
    amplitude = float(np.max(np.abs(cfg.reference.amplitude)))
    limit = list(np.broadcast_to(np.asarray(cfg.plant.motor.voltage_limit, float), (cfg.n,)))
    log(f"tuning {', '.join(spec.params)} ({len(p0)} values) of {cfg.controller.kind} on {train} plants, "
        f"horizon {spec.horizon:g} s, RK4 step {spec.step:g} s, voltage limit "
        f"{', '.join(f'{u:g}' for u in limit) + ' V' if any(limit) else 'none'}, "
        f"voltage weight {spec.voltage_weight:g}")
    pool = executor(workers, scheduler)
    try:
        pool.start()
        with interrupt.watch():  # Ctrl-C inside CasADi's calls stops the tuning
            result = tune(lambda h: RolloutObjective(train_plants, spec, h, pool, amplitude), p0, spec, log)
        tuned_cfg = with_gains(cfg, spec.params, result.p)
        paper_gains, tuned_gains = gain_overrides(cfg, spec.params), gain_overrides(tuned_cfg, spec.params)
        # the tuned gains first, so that a failure in the evaluation below loses nothing
        out.mkdir(parents=True, exist_ok=True)
        description = (f"Gains tuned by `cndsc tune` from {preset or config_file} "
                       f"(seed {seed}, {train} training plants); see report.md")
        from cndsc.util.files import atomic_write_text, save_json

        atomic_write_text(out / "tuned.toml", tuned_toml(tuned_cfg, description, raw))
        log(f"evaluating the start and tuned gains on {train} training and {holdout} held-out plants "
            f"(continuous, and sampled at {rate:g} Hz in float32)"
            + (f"; continuous runs with {', '.join(check)} (a URDF arm: CVODES on the virtual machine "
               f"takes minutes a run)" if check else ""))
        rows = _evaluate(pool, spec, train_plants, holdout_plants, result,
                         {"start": paper_gains, "tuned": tuned_gains}, rate)
    except BaseException:
        pool.close(interrupted=True)
        raise
    pool.close()
    doc = dict(preset=preset, config=str(config_file) if config_file else None, sets=list(sets),
               seed=seed, train=train, holdout=holdout, params=list(spec.params), names=result.names,
               start=result.p0.tolist(), tuned=result.p.tolist(), lower=spec.lower.tolist(),
               upper=spec.upper.tolist(), horizon=spec.horizon, horizons=result.horizons, step=spec.step,
               voltage_weight=spec.voltage_weight, smoothing=spec.smoothing, voltage_limit=limit,
               current_limit=list(spec.current_limit), voltage_margin=spec.voltage_margin, sample_rate=rate,
               workers=workers if scheduler is None else scheduler, check_sets=check,
               cost_start=result.cost0, cost_tuned=result.cost, message=result.message,
               seconds=result.seconds, history=result.history, plants=rows)
    doc["active"] = active_bounds(doc)
    over = [r["plant"] + (" (sampled)" if key == "tuned_sampled" else "") for r in rows
            for key in ("tuned", "tuned_sampled")
            if any(0 < lim < u for u, lim in zip(r[key]["max_abs_voltage"], r["voltage_limit"]))]
    doc["over_limit"] = over
    if over:
        log(f"warning: the tuned gains ask for more than plant.motor.voltage_limit on {', '.join(over)}; "
            f"raise tune.voltage_margin (now {spec.voltage_margin:g}) or train on more plants")
    save_json(out / "tune.json", doc)
    atomic_write_text(out / "report.md", report_md(doc, cfg))
    return doc


def _evaluate(pool, spec, train_plants, holdout_plants, result, gains: dict, rate: float) -> list[dict]:
    """One row per plant: each gain set's exact-model metrics and cost over the horizon,
    and the tuned gains' sampled run (tasks spread over the pool)."""
    from tqdm import tqdm

    tasks, where, rows = [], [], {}
    for group, plants in (("train", train_plants), ("holdout", holdout_plants)):
        for j, plant in enumerate(plants):
            lim = np.broadcast_to(np.asarray(plant.cfg.plant.motor.voltage_limit, float), (plant.cfg.n,))
            rows[group, j] = dict(plant=plant.label, group=group, drawn=plant.drawn, voltage_limit=lim.tolist())
            if group == "train":  # the tuning model's cost (RK4, smoothed), as the tuner saw it
                for name, parts in (("start", result.parts0), ("tuned", result.parts)):
                    rows[group, j][f"model_cost_{name}"] = (None if parts[j] is None
                                                            else float(parts[j][0] + parts[j][1]))
            for name, g in gains.items():
                tasks.append((plant, g, {}))
                where.append((group, j, name))
                if name == "tuned":  # the drive's step: what the tuned gains will run as
                    tasks.append((plant, g, sampled_overrides(rate)))
                    where.append((group, j, "tuned_sampled"))
    bar = tqdm(total=len(tasks), unit="run", desc="evaluate", disable=None)
    for k, r in pool.results(run_task, (tasks, spec), range(len(tasks))):
        group, j, key = where[k]
        rows[group, j][key] = r
        if key in gains:
            rows[group, j][f"cost_{key}"] = r.pop("cost")
        bar.update(1)
    bar.close()
    return [rows[key] for key in sorted(rows, key=lambda gk: (gk[0] != "train", gk[1]))]
