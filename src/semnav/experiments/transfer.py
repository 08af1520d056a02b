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

Methods (`METHODS`): `semantic`, the navigator on the disk robot's policies with the car's
swept-arc safety filter; `semantic-car`, the same navigator on the car's own policies
(fine-tuned for the car in the 2D simulator, `semnav/models/policy_car/`: better than the
disk's on the car in 2D, worse in 3D, see docs/RESULTS.md); `baseline`, waypoints + pure
pursuit on the true pose.

What changes from the 2D runs is the robot and its senses, not the method: a kinematic
bicycle (`semnav.sim.car`) driven by the tracking controller from the method's
world-frame accelerations, a 32-channel LiDAR whose cloud is turned into the 36-beam
scan by pointcloud_to_laserscan semantics, 3D collisions, and deformed ground in rural.
Methods are `semnav.nav.method.Method` objects, exactly those the 2D mission runner
drives; missions, map distortions and the judge are the 2D runner's
(`semnav.maps.missions.sample_missions`, `semnav.maps.distortions.distort_map`,
`semnav.experiments.judge.judge`: the route's regions of the true map in order, stopped
in the final one), except that starts need room for a car (2.1 m of clearance
instead of 1 m), so the missions are drawn for the car and differ from the 2D tables'.

Trials are written one by one under `<out>/trials/` by `semnav.experiments.sweep`, so a
killed run resumes; the tables are written as markdown, CSV and JSON.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from semnav.errors import ConfigError
from semnav.experiments import paper as paper_tables
from semnav.experiments.judge import judge
from semnav.experiments.records import run_record, shipped_models
from semnav.experiments.reproduce import cell_notes, cell_stats, write_table_files
from semnav.maps.distortions import TABLE1_CONDITIONS, DistortionConfig, distort_map, parse_distortions
from semnav.maps.missions import Mission, MissionConfig, sample_missions
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan, check_plan_on_map
from semnav.nav.method import Method, Observation, Status
from semnav.nav.safety import SafetyConfig
from semnav.sim3d.sim import Sim3D, Sim3DConfig
from semnav.sim.car import CarConfig
from semnav.vocabulary import BEHAVIOURS

SKEW30 = "skew:30"
PLANS = ("short", "long")
CLUTTER_BOXES = 120  # static clutter boxes (as in the 2D Table III)
DYNAMIC_AGENTS = 30  # moving agents (as in the 2D Table III)
EVAL_TOWN_SEED = 0  # the towns' seed (suburban seed 0 is the training town)
CAR_START_CLEARANCE = 2.1  # m: half the car's diagonal (1.9 m x 0.85 m) plus margin

# condition -> (town, clutter)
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
# name -> "module:function" making a fresh Method; importable by name in worker processes.
METHODS: dict[str, str] = {
    "semantic": "semnav.experiments.transfer:semantic_method",
    "semantic-car": "semnav.experiments.transfer:semantic_car_method",
    "baseline": "semnav.experiments.transfer:baseline_method",
}
SEMANTIC = ("semantic", "semantic-car")
# The paper's 3D (CARLA) numbers, semantic method only: {table: {row: (short, long)}}.
PAPER = {"table1": {d: (v[0], v[2]) for d, v in paper_tables.TABLE1.items()},
         "table2": {"suburban": (0.90, 0.70), "urban": (0.80, 0.70), "rural": (0.70, 0.60)},
         "table3": {"original": (0.90, 0.70), "static": (0.80, 0.70), "dynamic": (0.60, 0.40)}}


def cell_condition(condition: str, distortion: str) -> str:
    """The sweep's name for missions in `condition` on a map with `distortion`: the
    condition alone for the 30 deg skew (so the tables share those missions)."""
    return condition if distortion == SKEW30 else f"{condition}@{distortion}"


@lru_cache(maxsize=2)
def _semantic_models(agent: str = "car"):
    """(classifier, policies, fingerprint) for `agent` ("car": the car's policies, "disk":
    the disk robot's), loaded once per process, and which files they were."""
    from semnav.nav.navigator import default_models
    from semnav.policy.inference import TransitionPolicy

    fingerprint = shipped_models()  # read beside the loading: the files may be replaced later
    classifier, policies = default_models()
    if agent == "car":
        policies = {lm: TransitionPolicy.load_default(lm, agent="car") for lm in policies}
    return classifier, policies, fingerprint


def semantic_method() -> Method:
    """The semantic navigator on the disk robot's policies, with the car's swept-arc safety
    filter (what wins in 3D, docs/RESULTS.md)."""
    return _semantic("disk")


def semantic_car_method() -> Method:
    """The semantic navigator on the car's policies (fine-tuned for the car in 2D), with the
    car's swept-arc safety filter."""
    return _semantic("car")


CAR_SETTLE_OPEN = 2.0  # s the car drives on into a final road or open space (the disk: 4 s)


def _semantic(agent: str) -> Method:
    from semnav.nav.navigator import NavigatorConfig, SemanticNavigator, SettleConfig

    classifier, policies, _ = _semantic_models(agent)
    # The car is faster than the disk and brakes through its controller, so the disk's 4 s
    # of settling carried it past short final roads into the next junction; chosen on the
    # validation missions (urban, mission seed 1: 8/10 short against 5/10 at 4 s).
    return SemanticNavigator(classifier, policies, NavigatorConfig(safety=car_safety(CarConfig()),
                                                                   settle=SettleConfig(duration_open=CAR_SETTLE_OPEN)))


def car_safety(car: CarConfig) -> SafetyConfig:
    """The navigator's safety filter for a car: the swept-arc filter of `semnav.nav.safety`
    for its box, steering and controller, at its control period."""
    return SafetyConfig(car=car, dt=car.dt)


def baseline_method() -> Method:
    """The waypoint + pure pursuit baseline."""
    from semnav.nav.baseline import WaypointBaseline

    return WaypointBaseline()


def method_factory(name: str) -> Callable[[], Method]:
    if name not in METHODS:
        raise ConfigError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}")
    module, fn = METHODS[name].split(":")
    return getattr(importlib.import_module(module), fn)


@dataclass(frozen=True)
class TransferTrial:
    """One mission of one cell: condition (see CONDITIONS), plan length, method, index."""

    condition: str
    plan: str
    method: str
    index: int
    seed: int
    distortion: str = SKEW30


@lru_cache(maxsize=8)
def condition_world(condition: str):
    """(true world, overhead map of the clean town, dynamic agents or None)."""
    from semnav.world.clutter import make_dynamic_agents, with_static_clutter
    from semnav.world.towns import make_town

    if condition not in CONDITIONS:
        raise ConfigError(f"unknown transfer condition {condition!r}; expected one of {', '.join(CONDITIONS)}")
    town, clutter = CONDITIONS[condition]
    clean = make_town(town, EVAL_TOWN_SEED)
    world, dynamic = clean, None
    if clutter in ("static", "dynamic"):
        world = with_static_clutter(clean, CLUTTER_BOXES, seed=EVAL_TOWN_SEED)
    if clutter == "dynamic":
        dynamic = make_dynamic_agents(clean, DYNAMIC_AGENTS, seed=EVAL_TOWN_SEED)
    return world, OverheadMap.from_world(clean), dynamic


@lru_cache(maxsize=32)
def condition_missions(condition: str, plan: str, seed: int, n: int) -> tuple[Mission, ...]:
    world, omap, _ = condition_world(condition)
    cfg = MissionConfig(start_clearance=CAR_START_CLEARANCE)
    return tuple(sample_missions(world, plan, n, seed, cfg=cfg, omap=omap))


@lru_cache(maxsize=4)
def _simulator(condition: str, cfg: Sim3DConfig) -> Sim3D:
    world, _, dynamic = condition_world(condition)
    return Sim3D(world, cfg, dynamic=dynamic)


def given_map_and_plan(omap: OverheadMap, mission: Mission, index: int, seed: int,
                       cfg: DistortionConfig = DistortionConfig(), distortion: str = SKEW30
                       ) -> tuple[OverheadMap, Plan]:
    """The distorted map and the plan redrawn on it, seeded per mission as the 2D runner does."""
    rng = np.random.default_rng([seed, index, 7])
    dmap, _ = distort_map(omap, parse_distortions(distortion), mission.landmarks, rng, cfg)
    behaviours = omap.resolve_behaviours(list(mission.route))
    return dmap, Plan.from_route(dmap, list(mission.route), behaviours)


def run_mission_3d(sim: Sim3D, omap: OverheadMap, mission: Mission, method: Method, given_map: OverheadMap,
                   given_plan: Plan, sim_seed: int = 0, distortion: str = SKEW30) -> dict:
    """Drive one mission in 3D with the method given `given_map` and `given_plan` (drawn
    with `distortion`, recorded in the summary); `omap` is the true map the mission's route
    is on, for the judge. Returns the judged summary (the 2D runner's fields, plus the
    final behaviour and the path length)."""
    return run_missions_3d(sim, omap, [mission], [method], [(given_map, given_plan)], [sim_seed], distortion)[0]


def run_missions_3d(sim: Sim3D, omap: OverheadMap, missions: Sequence[Mission], methods: Sequence[Method],
                    given: Sequence[tuple[OverheadMap, Plan]], sim_seeds: Sequence[int],
                    distortion: str = SKEW30, keep_tracks: bool = False) -> list[dict]:
    """Drive many missions of one world in lockstep, one car each (forks of `sim`, sharing
    its scene and ray caster), so that methods with a batched `act_batch` (the semantic
    navigator) classify and act for all cars in one call per step, and the cars step
    together (`semnav.sim3d.sim.step_many`: all their rays in one Embree call). `omap`: the
    true map of the missions' routes, for the judge. `keep_tracks`: each summary also holds
    the trajectory (T, 2), the true behaviours (T,) and the method's info (for figures)."""
    from semnav.sim3d.sim import step_many

    n = len(missions)
    for m in missions:
        check_plan_on_map(m.plan, omap)
    sims = [sim.fork(seed) for seed in sim_seeds]
    steps = [s.reset(*m.start) for s, m in zip(sims, missions)]
    for method, (dmap, plan), m in zip(methods, given, missions):
        method.reset(dmap, plan, float(m.start[2]))
    dt = sim.cfg.car.dt
    behaviours = [[st.behaviour] for st in steps]
    positions = [[(st.state.x, st.state.y)] for st in steps]
    paths = [0.0] * n
    collided, hazard, timed_out = [False] * n, [False] * n, [False] * n
    active = list(range(n))
    act_batch = getattr(type(methods[0]), "act_batch", None) if n else None
    k = 0
    while active:
        t = k * dt
        going = []
        for i in active:
            st = steps[i]
            if st.collided or st.in_water:
                collided[i], hazard[i] = st.collided, st.in_water and not st.collided
            elif t >= missions[i].time_limit:
                timed_out[i] = True
            else:
                going.append(i)
        obs = []
        for i in going:
            st, method = steps[i], methods[i]
            pose = np.array([st.state.x, st.state.y, st.state.yaw]) if method.uses_true_pose else None
            obs.append(Observation(st.scan.astype(np.float32), st.velocity.copy(), float(st.state.yaw), t, pose))
        if act_batch is not None and going:
            accel = np.asarray(act_batch([methods[i] for i in going], obs), float).reshape(len(going), 2)
        else:
            accel = np.array([methods[i].act(o) for i, o in zip(going, obs)], float).reshape(len(going), 2)
        active = [i for i in going if methods[i].status is Status.RUNNING]
        a_run = np.array([a for i, a in zip(going, accel) if methods[i].status is Status.RUNNING]).reshape(-1, 2)
        before = [steps[i].state for i in active]
        # Every running car's rays in one Embree call (issue 15, point 5); identical to sims[i].step(a),
        # except that the LiDAR of a method that never reads the scan is not simulated.
        sense = [getattr(methods[i], "uses_scan", True) for i in active]
        for i, b, st in zip(active, before, step_many([sims[i] for i in active], a_run, sense)):
            steps[i] = st
            paths[i] += float(np.hypot(st.state.x - b.x, st.state.y - b.y))
            behaviours[i].append(st.behaviour)
            positions[i].append((st.state.x, st.state.y))
        k += 1
    out = []
    for i, m in enumerate(missions):
        v = judge(omap, m.route, m.plan.behaviours, np.asarray(positions[i]), float(np.linalg.norm(steps[i].velocity)),
                  np.asarray(behaviours[i]), collided[i], hazard[i], methods[i].status is Status.FAILED, timed_out[i])
        out.append({"task": m.task, "kind": m.kind, "method": methods[i].name, "distortion": distortion,
                    "success": v.success, "reason": v.reason, "detail": v.detail, "duration_s": round(steps[i].t, 2),
                    "visited": v.visited, "route_length": len(m.route), "final_segment": v.final_segment,
                    "label_success": v.label_success, "passed": v.passed, "plan_length": len(m.plan.behaviours),
                    "final_behaviour": BEHAVIOURS[behaviours[i][-1]], "path_m": round(paths[i], 1)})
        if keep_tracks:
            out[-1].update(trajectory=np.asarray(positions[i]), behaviours=np.asarray(behaviours[i]),
                           method_info=dict(methods[i].info))
    return out


def run_transfer_batch(batch: list, factories: Mapping[str, Callable[[], Method]] | None = None,
                       cfg: Sim3DConfig = Sim3DConfig()) -> list[dict]:
    """Run sweep trials in this process; the trials of each cell run in lockstep."""
    cells: dict[tuple[str, str, str, int, str], list] = {}
    for trial in batch:
        cells.setdefault((trial.condition, trial.plan, trial.method, trial.seed, trial.distortion), []).append(trial)
    results: dict[int, dict] = {}
    for (condition, plan_kind, method_name, seed, distortion), trials in cells.items():
        _, omap, _ = condition_world(condition)
        n = max(t.index for t in trials) + 1
        missions = [condition_missions(condition, plan_kind, seed, n)[t.index] for t in trials]
        make = (factories or {}).get(method_name) or method_factory(method_name)
        given = [given_map_and_plan(omap, m, t.index, seed, distortion=distortion) for m, t in zip(missions, trials)]
        rows = run_missions_3d(_simulator(condition, cfg), omap, missions, [make() for _ in trials], given,
                               [t.index for t in trials], distortion)
        if make in (semantic_method, semantic_car_method):
            for r in rows:
                r["models"] = _semantic_models("car" if make is semantic_car_method else "disk")[2]
        results.update({id(t): r for t, r in zip(trials, rows)})
    return [results[id(t)] for t in batch]


def run_transfer(methods: Sequence[str] | Mapping[str, Callable[[], Method]] = ("semantic", "baseline"),
                 tables: Sequence[str] = ("table1", "table2", "table3"), trials: int = 50, seed: int = 0,
                 workers: int | None = 1, out: str | Path = "results/transfer", cfg: Sim3DConfig = Sim3DConfig(),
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
    factories = dict(methods) if isinstance(methods, Mapping) else {m: method_factory(m) for m in methods}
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
                                                "models": distinct, "config": cfg.to_dict(), "run": run_record()})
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
