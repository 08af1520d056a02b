"""`semnav reproduce`: the paper's experiments (Tables I-III), run as seeded sweeps of
missions and written beside the paper's own numbers.

- table1: the suburban town, the twelve distortions of Table I, short and long plans, the
  semantic method and the waypoint baseline;
- table2: generalisation: suburban, urban and rural, each with 30 deg perspective skew;
- table3: clutter: original, static and dynamic, with 30 deg perspective skew.

Every cell runs `trials` missions (default 50); mission i of a cell is the same for both
methods and for every distortion (its start and plan are drawn from (seed, i)), so the
methods face identical missions. Results go to `<out>/trials/<key>.json` one trial at a
time, so a killed sweep resumes where it stopped.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

from semnav.artifacts import atomic_path
from semnav.experiments import paper
from semnav.experiments.conditions import PLANS, SKEW30, condition_missions, condition_scene
from semnav.experiments.stats import wilson_interval
from semnav.experiments.sweep import Trial, run_sweep

METHODS = ("semantic", "baseline")  # what the tables compare (semnav.experiments.methods names them all)

# Where navigator rules are tuned, and where they are judged (issues 19 and 20). A rule is
# measured on VALIDATION (town, town seed, mission seed) and kept only if it also helps on
# the held-out sets, on which no rule or model was tuned; the tables' own missions (town
# seed 0, mission seed 0) are reported, never traced to add a rule.
VALIDATION = (("suburban", 0, 1), ("urban", 8, 1))
HELDOUT_TOWNS = (("suburban", 5), ("suburban", 9), ("urban", 3), ("rural", 3), ("varied", 40), ("varied", 77))
HELDOUT_MISSION_SEEDS = (7, 123)
HELDOUT_DISTORTIONS = ("none", "rotation:30", "translation:7", "skew:30")


@dataclass(frozen=True)
class ReproduceConfig:
    """What a reproduction run does."""

    trials: int = 50  # missions per cell (the paper ran 12 short and 10 long)
    seed: int = 0  # mission seed
    workers: int | None = None  # local processes (default: all cores)
    backend: str = "process"  # "process" or "ray"
    ray_address: str | None = None  # a Ray cluster; None: the one RAY_ADDRESS names, else a local Ray
    methods: tuple[str, ...] = METHODS
    chunk: int = 25  # missions stepped together in one batch simulator


def table_trials(table: str, cfg: ReproduceConfig) -> list[Trial]:
    from semnav.maps.distortions import TABLE1_CONDITIONS

    trials = []

    def add(condition: str, town: str, distortion: str, clutter: str, seed: int | None = None) -> None:
        for plan in PLANS:
            for method in cfg.methods:
                for i in range(cfg.trials):
                    trials.append(Trial(table, condition, plan, method, i, cfg.seed if seed is None else seed, town,
                                        distortion, clutter))

    if table == "table1":
        for d in TABLE1_CONDITIONS:
            add(d.name, "suburban", d.name, "original")
    elif table == "table2":
        for town in ("suburban", "urban", "rural"):
            add(town, town, SKEW30, "original")
    elif table == "table3":
        for clutter in ("original", "static", "dynamic"):
            add(clutter, "suburban", SKEW30, clutter)
    elif table == "heldout":
        for town, town_seed in HELDOUT_TOWNS:
            for mission_seed in HELDOUT_MISSION_SEEDS:
                for d in HELDOUT_DISTORTIONS:
                    add(f"{town}:{town_seed} m{mission_seed} {d}", f"{town}:{town_seed}", d, "original", mission_seed)
    else:
        raise ValueError(f"unknown table {table!r}")
    return trials


# --- running a chunk of trials (in a worker process) ------------------------------------------

def run_trial_batch(batch: list[Trial]) -> list[dict]:
    """Run a chunk of trials of one cell; returns one JSON-able record per trial."""
    from semnav.experiments.methods import method_factory
    from semnav.experiments.runner import run_missions
    from semnav.maps.distortions import parse_distortions

    t0 = batch[0]
    world, omap, dynamic = condition_scene(t0.town, t0.clutter)
    n_needed = max(t.index for t in batch) + 1
    all_missions = condition_missions(t0.town, t0.clutter, t0.plan, t0.seed, n_needed)
    missions = [all_missions[t.index] for t in batch]
    results = run_missions(world, missions, method_factory(t0.method), parse_distortions(t0.distortion),
                           seed=t0.seed, omap=omap, progress=False, mission_keys=[t.index for t in batch],
                           dynamic=dynamic)
    return [r.summary() for r in results]


# --- tables -----------------------------------------------------------------------------------

def cell_stats(records: list[dict]) -> dict:
    """Success rate (judged by place), trial count, Wilson 95% interval, failure reasons,
    success per task (bridge, building, intersection; long) and the secondary
    behaviour-label measure (`label_success`: the plan's labels passed in order, which
    the wrong facade of the right building passes) of one cell."""
    n = len(records)
    k = sum(bool(r["success"]) for r in records)
    lo, hi = wilson_interval(k, n)
    reasons: dict[str, int] = {}
    by_task: dict[str, dict] = {}
    for r in records:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
        task = by_task.setdefault(r["task"], {"success": 0, "n": 0})
        task["success"] += bool(r["success"])
        task["n"] += 1
    labels = [bool(r["label_success"]) for r in records if "label_success" in r]
    return {"success": k / n if n else float("nan"), "n": n, "ci95": [lo, hi], "reasons": reasons,
            "by_task": {t: {"success": v["success"] / v["n"], "n": v["n"]} for t, v in sorted(by_task.items())},
            "label_success": sum(labels) / len(labels) if labels else None}


def cell_notes(rows: list[dict], keys: list[str]) -> list[str]:
    """Markdown lines: per cell, the failure reasons, success per task and the label measure."""
    lines = ["", "Per cell: failure reasons; success per task; the secondary behaviour-label measure "
             "(labels passed in order, not judged by place):", ""]
    for row in rows:
        for k in keys:
            cell = row["cells"][k]
            reasons = ", ".join(f"{r}: {n}" for r, n in sorted(cell["reasons"].items()))
            tasks = ", ".join(f"{t} {v['success']:.2f} (n={v['n']})" for t, v in cell.get("by_task", {}).items())
            label = "" if cell.get("label_success") is None else f"; label measure {cell['label_success']:.2f}"
            lines.append(f"- {row['condition']} {k}: {reasons}; {tasks}{label}")
    return lines


def aggregate(table: str, trials: list[Trial], results: dict[str, dict]) -> list[dict]:
    """One row per condition with, for each (plan, method), the success rate, trial count,
    Wilson interval and failure reasons, and the paper's number where it has one."""
    rows = []
    conditions = list(dict.fromkeys(t.condition for t in trials))
    for cond in conditions:
        row = {"condition": cond, "cells": {}}
        for plan in PLANS:
            for method in dict.fromkeys(t.method for t in trials):
                recs = [results[t.key] for t in trials
                        if t.condition == cond and t.plan == plan and t.method == method and t.key in results]
                cell = cell_stats(recs)
                cell["paper"] = _paper_number(table, cond, plan, method)
                row["cells"][f"{method}/{plan}"] = cell
        rows.append(row)
    return rows


def _paper_number(table: str, cond: str, plan: str, method: str) -> float | None:
    if table == "heldout":
        return None
    if table == "table1":
        ours_s, base_s, ours_l, base_l = paper.TABLE1[cond]
        return {("semantic", "short"): ours_s, ("baseline", "short"): base_s,
                ("semantic", "long"): ours_l, ("baseline", "long"): base_l}[method, plan]
    source = paper.TABLE2 if table == "table2" else paper.TABLE3
    if method != "semantic" or cond not in source:
        return None  # the paper reports only its own method there
    return source[cond][PLANS.index(plan)]


def write_table(table: str, rows: list[dict], out: Path, meta: dict) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0]["cells"]) if rows else []
    header = ["condition"] + [f"{k} (ours)" for k in keys] + [f"{k} (paper)" for k in keys]
    md = [f"# {table}: mission success rate", "",
          f"{meta['trials']} trials per cell, seed {meta['seed']}; success judged by place (the route's regions "
          f"of the true map in order, stopped in the final one: semnav.experiments.judge); 95% Wilson interval "
          f"in brackets; paper's number in the right-hand columns (-: not reported).", "",
          "| condition | " + " | ".join(f"{k}" for k in keys) + " | " + " | ".join(f"paper {k}" for k in keys) + " |",
          "|---" * (1 + 2 * len(keys)) + "|"]
    csv_rows = []
    for row in rows:
        cells = [row["cells"][k] for k in keys]
        ours = [f"{c['success']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] (n={c['n']})" for c in cells]
        theirs = ["-" if c["paper"] is None else f"{c['paper']:.2f}" for c in cells]
        md.append(f"| {row['condition']} | " + " | ".join(ours) + " | " + " | ".join(theirs) + " |")
        csv_rows.append([row["condition"]] + [f"{c['success']:.4f}" for c in cells] + theirs)
    md += cell_notes(rows, keys)
    return write_table_files(out / table, md, [header] + csv_rows, {"table": table, **meta, "rows": rows})


def write_table_files(prefix: Path, md: list[str], csv_rows: list[list[str]], payload: dict) -> list[Path]:
    """PREFIX.md, .csv and .json, each written atomically (a killed run leaves the old
    file or none, never half a table)."""
    table_csv = io.StringIO()
    csv.writer(table_csv).writerows(csv_rows)
    paths = [prefix.with_name(f"{prefix.name}.{ext}") for ext in ("md", "csv", "json")]
    for path, text in zip(paths, ("\n".join(md) + "\n", table_csv.getvalue(), json.dumps(payload, indent=1))):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    return paths


def reproduce_table(table: str, cfg: ReproduceConfig, out: Path, progress: bool = True) -> list[dict]:
    trials = table_trials(table, cfg)
    results = run_sweep(trials, run_trial_batch, out / "trials", workers=cfg.workers, backend=cfg.backend,
                        ray_address=cfg.ray_address, chunk=cfg.chunk, progress=progress)
    rows = aggregate(table, trials, results)
    seed = list(HELDOUT_MISSION_SEEDS) if table == "heldout" else cfg.seed  # the held-out sets fix their own
    from semnav.experiments.records import run_record

    write_table(table, rows, out, {"trials": cfg.trials, "seed": seed, "methods": list(cfg.methods),
                                   "run": run_record("disk", reproduce=cfg)})
    return rows

