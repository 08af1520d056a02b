"""`reproduce transfer`: the paper's Tables I, II and III run again in 3D, with a car-like
robot and a 3D LiDAR, on models trained in 2D only (issues 8 and 15; paper IV-C to IV-E).

Conditions:

- Table I, map distortions: the suburban town, the twelve distortions of the 2D Table I;
- Table II, generalisation (30 deg perspective skew on the map, as in the paper): the
  suburban (training), urban and rural towns;
- Table III, clutter (30 deg skew): the suburban town original, with static clutter boxes,
  and with static clutter plus moving agents (pedestrians and carts, as cylinders in 3D).
  Table III's "original" column and Table I's skew:30 row are Table II's suburban cell
  (the same missions).

Methods: the car's entries of the one registry, `semnav.experiments.methods.METHODS`:
`semantic`, the navigator on the disk robot's policies with the car's swept-arc safety
filter; `semantic-car`, the same navigator on the car's own policies (fine-tuned for the
car in the 2D simulator, `semnav/models/policy_car/`: better than the disk's on the car in
2D, worse in 3D, see docs/RESULTS.md); `baseline`, waypoints + pure pursuit on the true
pose.

What changes from the 2D runs is the robot and its senses, not the method: a kinematic
bicycle (`semnav.sim.car`) driven by the tracking controller from the method's
world-frame accelerations, a 32-channel LiDAR whose cloud is turned into the 36-beam
scan by pointcloud_to_laserscan semantics, 3D collisions, and deformed ground in rural.
The worlds and missions (`semnav.experiments.conditions`), the given maps, the mission
loop and the judge (`semnav.experiments.runner`, `semnav.experiments.judge`: the route's
regions of the true map in order, stopped in the final one) are the 2D tables' own; the
3D simulator enters as a `Sim3DFleet`. Only the starts differ: they need room for a car
(2.1 m of clearance instead of 1 m), so the missions are drawn for the car and differ
from the 2D tables'.

Trials are written one by one under `<out>/trials/` by `semnav.experiments.sweep`, so a
killed run resumes; the tables are written as markdown, CSV and JSON.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from semnav.errors import ConfigError
from semnav.experiments import paper as paper_tables
from semnav.experiments.conditions import PLANS, SKEW30, condition_missions, condition_scene
from semnav.experiments.methods import method_factory, semantic_models
from semnav.experiments.records import run_record
from semnav.experiments.reproduce import cell_notes, cell_stats, write_table_files
from semnav.experiments.runner import MissionResult, given_map_and_plan, run_fleet
from semnav.maps.distortions import TABLE1_CONDITIONS, DistortionConfig, parse_distortions
from semnav.maps.missions import Mission, MissionConfig
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan
from semnav.nav.method import Method
from semnav.sim3d.sim import Sim3D, Sim3DConfig, Sim3DFleet
from semnav.sim.car import ControllerConfig
from semnav.sim.dynamics import RobotConfig
from semnav.vocabulary import BEHAVIOURS

CAR_START_CLEARANCE = 2.1  # m: half the car's diagonal (1.9 m x 0.85 m) plus margin
CAR_MISSIONS = MissionConfig(start_clearance=CAR_START_CLEARANCE)
# The semantic method reads the 36-beam scan, and its safety filter the safety scan (every
# ray's nearest in-band return per 2 deg bin): the 36 beams' 2 deg windows leave a 0.6 m
# box unseen until it is about 3 m away (validation, dynamic clutter, mission seed 1: two of
# seven collisions were with boxes the scan first showed 1.2-1.6 m from the car).
# (Without the safety scan, `LidarConfig(scan_rays_only=True)` casts 40% of the rays for
# the same scans; the baseline, which reads no scan, has no LiDAR simulated.) The tracking
# controller emulates the 2D double integrator the policies were trained on, its 2 m/s
# speed clip included (the car could do 2.5 m/s: at that speed it was carried through the
# turns the disk's policies start late; validation missions, mission seed 1, long: suburban
# at rotation 15 5/10 -> 8/10, urban at skew 30 5/10 -> 8/10; rural short 7/10 -> 8/10).
TRANSFER_SIM = Sim3DConfig(controller=ControllerConfig(speed_limit=RobotConfig().speed_max), safety_scan=True)

# condition -> (town, clutter) of semnav.experiments.conditions
CONDITIONS: dict[str, tuple[str, str]] = {
    "suburban": ("suburban", "original"),
    "urban": ("urban", "original"),
    "rural": ("rural", "original"),
    "static": ("suburban", "static"),
    "dynamic": ("suburban", "dynamic"),
}
# table -> ((row label, condition, distortion of the given map), ...)
TABLES: dict[str, tuple[tuple[str, str, str], ...]] = {
    "table1": tuple((d.name, "suburban", d.name) for d in TABLE1_CONDITIONS),
    "table2": (("suburban", "suburban", SKEW30), ("urban", "urban", SKEW30), ("rural", "rural", SKEW30)),
    "table3": (("original", "suburban", SKEW30), ("static", "static", SKEW30), ("dynamic", "dynamic", SKEW30)),
}
TITLES = {"table1": "Table I (map distortions, suburban)", "table2": "Table II (generalisation to new towns)",
          "table3": "Table III (clutter)"}
SEMANTIC = ("semantic", "semantic-car")
# The paper's 3D (CARLA) numbers, semantic method only: {table: {row: (short, long)}}.
PAPER = {"table1": {d: (v[0], v[2]) for d, v in paper_tables.TABLE1.items()},
         "table2": {"suburban": (0.90, 0.70), "urban": (0.80, 0.70), "rural": (0.70, 0.60)},
         "table3": {"original": (0.90, 0.70), "static": (0.80, 0.70), "dynamic": (0.60, 0.40)}}


def cell_condition(condition: str, distortion: str) -> str:
    """The sweep's name for missions in `condition` on a map with `distortion`: the
    condition alone for the 30 deg skew (so the tables share those missions)."""
    return condition if distortion == SKEW30 else f"{condition}@{distortion}"


def condition_world(condition: str):
    """(true world, overhead map of the clean town, dynamic agents or None) of a transfer condition."""
    if condition not in CONDITIONS:
        raise ConfigError(f"unknown transfer condition {condition!r}; expected one of {', '.join(CONDITIONS)}")
    return condition_scene(*CONDITIONS[condition])


def car_missions(condition: str, plan: str, seed: int, n: int) -> tuple[Mission, ...]:
    """The condition's seeded missions, drawn with room for the car at the start."""
    condition_world(condition)  # an unknown condition fails here
    return condition_missions(*CONDITIONS[condition], plan, seed, n, CAR_MISSIONS)


@dataclass(frozen=True)
class TransferTrial:
    """One mission of one cell: condition (see CONDITIONS), plan length, method, index."""

    condition: str
    plan: str
    method: str
    index: int
    seed: int
    distortion: str = SKEW30


@lru_cache(maxsize=4)
def condition_simulator(condition: str, cfg: Sim3DConfig) -> Sim3D:
    """The 3D simulator of a condition's true world (with its moving agents), built once per process."""
    world, _, dynamic = condition_world(condition)
    return Sim3D(world, cfg, dynamic=dynamic)


def car_given(omap: OverheadMap, mission: Mission, index: int, seed: int, distortion: str = SKEW30,
              cfg: DistortionConfig = DistortionConfig()) -> tuple[OverheadMap, Plan]:
    """(given map, plan) of mission `index`: `given_map_and_plan` with the named distortion."""
    dmap, plan, _ = given_map_and_plan(omap, mission, parse_distortions(distortion), seed, index, cfg)
    return dmap, plan


def run_missions_3d(sim: Sim3D, omap: OverheadMap, missions: Sequence[Mission], methods: Sequence[Method],
                    given: Sequence[tuple[OverheadMap, Plan]], sim_seeds: Sequence[int],
                    distortion: str = SKEW30, keep_tracks: bool = False) -> list[dict]:
    """Drive many missions of one world in lockstep, one car each (a `Sim3DFleet` of forks
    of `sim`, sharing its scene and ray caster: all their rays in one Embree call per
    step), through the one mission runner (`semnav.experiments.runner.run_fleet`). `omap`:
    the true map of the missions' routes, for the judge. Returns the judged summaries (the
    2D runner's fields, plus the final true behaviour and the path length); with
    `keep_tracks`, each also holds the trajectory (T, 2), the true behaviours (T,) and the
    method's info (for figures)."""
    fleet = Sim3DFleet(sim, sim_seeds)
    results = run_fleet(fleet, omap, missions, methods, [(dmap, plan, None) for dmap, plan in given], distortion)
    return [_summary(r, keep_tracks) for r in results]


def run_mission_3d(sim: Sim3D, omap: OverheadMap, mission: Mission, method: Method, given_map: OverheadMap,
                   given_plan: Plan, sim_seed: int = 0, distortion: str = SKEW30) -> dict:
    """One mission of `run_missions_3d`."""
    return run_missions_3d(sim, omap, [mission], [method], [(given_map, given_plan)], [sim_seed], distortion)[0]


def _summary(r: MissionResult, keep_tracks: bool) -> dict:
    out = dict(r.summary(), final_behaviour=BEHAVIOURS[r.behaviours[-1]], path_m=round(r.path_length, 1))
    if keep_tracks:
        out.update(trajectory=r.trajectory[:, :2].copy(), behaviours=r.behaviours.astype(np.int64),
                   method_info=r.method_info)
    return out


def run_transfer_batch(batch: list, factories: Mapping[str, Callable[[], Method]] | None = None,
                       cfg: Sim3DConfig = TRANSFER_SIM) -> list[dict]:
    """Run sweep trials in this process; the trials of each cell run in lockstep."""
    cells: dict[tuple[str, str, str, int, str], list] = {}
    for trial in batch:
        cells.setdefault((trial.condition, trial.plan, trial.method, trial.seed, trial.distortion), []).append(trial)
    results: dict[int, dict] = {}
    for (condition, plan_kind, method_name, seed, distortion), trials in cells.items():
        _, omap, _ = condition_world(condition)
        n = max(t.index for t in trials) + 1
        missions = [car_missions(condition, plan_kind, seed, n)[t.index] for t in trials]
        make = (factories or {}).get(method_name) or method_factory(method_name, "car")
        given = [car_given(omap, m, t.index, seed, distortion) for m, t in zip(missions, trials)]
        rows = run_missions_3d(condition_simulator(condition, cfg), omap, missions, [make() for _ in trials], given,
                               [t.index for t in trials], distortion)
        if method_name in SEMANTIC and (factories is None or method_name not in factories):
            for r in rows:
                r["models"] = semantic_models("car" if method_name == "semantic-car" else "disk")[2]
        results.update({id(t): r for t, r in zip(trials, rows)})
    return [results[id(t)] for t in batch]


def run_transfer(methods: Sequence[str] | Mapping[str, Callable[[], Method]] = ("semantic", "baseline"),
                 tables: Sequence[str] = ("table1", "table2", "table3"), trials: int = 50, seed: int = 0,
                 workers: int | None = 1, out: str | Path = "results/transfer", cfg: Sim3DConfig = TRANSFER_SIM,
                 progress: bool = True) -> dict[str, list[dict]]:
    """Run the transfer tables; returns {table: rows} and writes `<out>/transfer_<table>.{md,csv,json}`.

    `methods`: names in METHODS, or a mapping name -> factory of `Method`s (module-level
    functions when workers > 1, since factories travel to worker processes). Each cell
    runs `trials` missions; both methods face the same missions."""
    from semnav.experiments.sweep import Trial, run_sweep

    for t in tables:
        if t not in TABLES:
            raise ConfigError(f"unknown table {t!r}; expected one of {', '.join(TABLES)}")
    if trials < 1:
        raise ConfigError(f"trials must be positive, got {trials}")
    factories = dict(methods) if isinstance(methods, Mapping) else {m: method_factory(m, "car") for m in methods}
    conditions = list(dict.fromkeys((c, d) for t in tables for _, c, d in TABLES[t]))
    sweep = [Trial("transfer", cell_condition(c, d), p, m, i, seed, CONDITIONS[c][0], d, CONDITIONS[c][1])
             for c, d in conditions for p in PLANS for m in factories for i in range(trials)]
    out = Path(out)
    runner = partial(_run_sweep_batch, factories=factories if isinstance(methods, Mapping) else None, cfg=cfg)
    results = run_sweep(sweep, runner, out / "trials", workers=workers, chunk=max(1, trials), progress=progress)
    tables_out = {}
    used = [results[t.key]["models"] for t in sweep if t.key in results and "models" in results[t.key]]
    distinct = [m for i, m in enumerate(used) if m not in used[:i]]
    for table in tables:
        rows = []
        for label, cond, distortion in TABLES[table]:
            row = {"condition": label, "cells": {}}
            for plan in PLANS:
                for m in factories:
                    name = cell_condition(cond, distortion)
                    recs = [results[t.key] for t in sweep
                            if t.condition == name and t.plan == plan and t.method == m and t.key in results]
                    cell = cell_stats(recs)
                    paper = PAPER[table].get(label)
                    cell["paper"] = paper[PLANS.index(plan)] if paper and m in SEMANTIC else None
                    sets = sorted({distinct.index(r["models"]) + 1 for r in recs if "models" in r})
                    if sets:
                        cell["model_sets"] = sets
                    row["cells"][f"{m}/{plan}"] = cell
            rows.append(row)
        write_transfer_table(table, rows, out, {"trials": trials, "seed": seed, "methods": list(factories),
                                                "models": distinct, "config": cfg.to_dict(),
                                                "run": run_record("car", missions=CAR_MISSIONS)})
        tables_out[table] = rows
    return tables_out


def _run_sweep_batch(batch: list, factories, cfg: Sim3DConfig) -> list[dict]:
    converted = [TransferTrial(t.condition.split("@")[0], t.plan, t.method, t.index, t.seed, t.distortion)
                 for t in batch]
    return run_transfer_batch(converted, factories, cfg)


def write_transfer_table(table: str, rows: list[dict], out: Path, meta: dict) -> list[Path]:
    """`<out>/transfer_<table>.md`, `.csv` and `.json`."""
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0]["cells"]) if rows else []
    given = ("the twelve map distortions of Table I in the suburban town" if table == "table1"
             else "30 deg perspective skew on the map")
    md = [f"# Transfer to 3D, {TITLES[table]}: mission success rate", "",
          f"Car-like robot (kinematic bicycle, 3.8 x 1.7 m) with a 32-channel 3D LiDAR; models trained in 2D only; "
          f"{given}. Success judged by place (semnav.experiments.judge). "
          f"{meta['trials']} trials per cell, seed {meta['seed']}; 95% Wilson interval in brackets; "
          f"the paper's CARLA number (semantic method only) in the "
          f"right-hand columns (-: not reported).", ""]
    several = len(meta.get("models", [])) > 1  # the shipped models changed between trials
    for k, models in enumerate(meta.get("models", []), start=1):
        md += [(f"Model set {k}" if several else "Semantic method's models") + " (manifest hash, policy iteration): "
               + ", ".join(f"{name} {m['manifest_sha256']}" + (f" it{m['iteration']}" if "iteration" in m else "")
                           for name, m in models.items()), ""]
    md += [
          "| condition | " + " | ".join(keys) + " | " + " | ".join(f"paper {k}" for k in keys) + " |",
          "|---" * (1 + 2 * len(keys)) + "|"]
    csv_rows = []
    for row in rows:
        cells = [row["cells"][k] for k in keys]
        ours = [f"{c['success']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}] (n={c['n']})"
                + (f" set {','.join(map(str, c['model_sets']))}" if several and c.get("model_sets") else "")
                for c in cells]
        theirs = ["-" if c["paper"] is None else f"{c['paper']:.2f}" for c in cells]
        md.append(f"| {row['condition']} | " + " | ".join(ours) + " | " + " | ".join(theirs) + " |")
        csv_rows.append([row["condition"]] + [f"{c['success']:.4f}" for c in cells] + [str(c["n"]) for c in cells]
                        + theirs)
    md += cell_notes(rows, keys)
    header = ["condition"] + keys + [f"n {k}" for k in keys] + [f"paper {k}" for k in keys]
    return write_table_files(out / f"transfer_{table}", md, [header] + csv_rows,
                             {"table": f"transfer_{table}", **meta, "rows": rows})
