"""The mission runner (DESIGN.md section 3): one loop for every simulator and method.

`run_fleet(fleet, omap, missions, methods, given)` drives one robot per mission in a
`semnav.sim.fleet.Fleet` (the 2D `BatchSim`, or the 3D `Sim3DFleet` of cars forked from
one `Sim3D`), all stepped together:

1. each method is reset with the map and plan it is given (`given_map_and_plan`: the
   overhead map of the true world distorted around the mission's landmarks, seeded per
   mission, and the plan redrawn on it, as a commander working from that map would write
   it);
2. every step, each method still going is asked for an acceleration, seeing scan,
   velocity, yaw and time (and the true pose only if it declares `uses_true_pose`);
   methods with a batched `act_batch` answer for all robots in one call;
3. a mission ends on a collision or water, when the method reports done or failed, or at
   its time limit; it is judged by ground truth alone (`semnav.experiments.judge`):
   collision-free, the route's regions of the true map visited in order, stopped inside
   the final one, within time.

`run_missions(world, missions, make_method, ...)` is the 2D entry point (the tables, the
held-out sets, `semnav mission` and `semnav missions`); `semnav.experiments.transfer`
runs the same loop on the 3D fleet.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from tqdm import tqdm

from semnav.experiments.judge import REASONS, JudgeConfig, judge
from semnav.maps.distortions import Distortion, DistortionConfig, Warp, distort_map, distortion_name
from semnav.maps.missions import Mission
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan, check_plan_on_map
from semnav.nav.method import Method, Observation, Status
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.dynamics import RobotConfig
from semnav.sim.fleet import Fleet
from semnav.vocabulary import BEHAVIOURS
from semnav.world.clutter import DynamicAgents
from semnav.world.model import World


@dataclass(frozen=True)
class RunConfig:
    """The simulated robot and sensor the 2D missions run with."""

    robot: RobotConfig = RobotConfig()
    spec: ScanSpec = ScanSpec()
    distortion: DistortionConfig = DistortionConfig()
    judge: JudgeConfig = JudgeConfig()


@dataclass
class MissionResult:
    """A judged mission: outcome, and what happened (one row per control step)."""

    mission: Mission
    method: str
    distortion: str
    success: bool
    reason: str  # one of semnav.experiments.judge.REASONS
    detail: str  # a sentence on why, e.g. "ended in segment 12 (building_side of building-3), ..."
    duration: float  # s until the mission ended
    visited: int  # how many of the route's segments were reached in order
    final_segment: int  # the true-map segment the robot ended in (-1: none)
    label_success: bool  # the secondary measure: the plan's behaviour labels passed in order
    passed: int  # how many of the plan's behaviours were reached in order
    trajectory: np.ndarray  # (T, 3) x, y, yaw, true world frame
    behaviours: np.ndarray  # (T,) ground-truth behaviour ids
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t s, kind, detail)
    given_plan: Plan | None = None  # the plan as drawn on the (distorted) map
    given_map: OverheadMap | None = None
    warp: Warp | None = None
    method_info: dict = field(default_factory=dict)

    @property
    def path_length(self) -> float:
        """Metres driven (the sum of the steps between recorded positions)."""
        steps = np.hypot(*np.diff(self.trajectory[:, :2].astype(np.float64), axis=0).T)
        return sum(float(d) for d in steps)

    def summary(self) -> dict:
        return {"task": self.mission.task, "kind": self.mission.kind, "method": self.method,
                "distortion": self.distortion, "success": self.success, "reason": self.reason,
                "detail": self.detail, "duration_s": round(self.duration, 2), "visited": self.visited,
                "route_length": len(self.mission.route), "final_segment": self.final_segment,
                "label_success": self.label_success, "passed": self.passed,
                "plan_length": len(self.mission.plan.behaviours)}


def given_map_and_plan(omap: OverheadMap, mission: Mission, distortions: Sequence[Distortion], seed: int,
                       key: int, cfg: DistortionConfig = DistortionConfig()) -> tuple[OverheadMap, Plan, Warp]:
    """(the map the commander is given, the plan drawn on it, the warp that made it) for
    `mission`: `omap` distorted by `distortions` around the mission's landmarks, seeded by
    (`seed`, `key`), so that a mission draws the same map whichever batch, method or
    simulator runs it."""
    dmap, warp = distort_map(omap, distortions, mission.landmarks, np.random.default_rng([seed, key, 7]), cfg)
    if dmap is omap:
        return omap, mission.plan, warp
    behaviours = omap.resolve_behaviours(list(mission.route))
    return dmap, Plan.from_route(dmap, list(mission.route), behaviours), warp


def run_fleet(fleet: Fleet, omap: OverheadMap, missions: Sequence[Mission], methods: Sequence[Method],
              given: Sequence[tuple[OverheadMap, Plan, Warp]], distortion: str = "none",
              judge_cfg: JudgeConfig = JudgeConfig(), progress: bool = False, keep_maps: bool = False,
              trajectory_dtype: type = np.float64) -> list[MissionResult]:
    """Drive `methods[i]` on `missions[i]` with one robot of `fleet` each, all in lockstep,
    and judge every mission on `omap` (the true map of the missions' routes). `given[i]`
    is what method i is reset with (see `given_map_and_plan`); `distortion` names it in
    the results. `trajectory_dtype`: the precision trajectories are recorded in (float32
    halves the memory of large 2D sweeps). `keep_maps` keeps each given map and warp on
    its result (for figures)."""
    for m in missions:
        check_plan_on_map(m.plan, omap)
    n = len(missions)
    frame = fleet.start(np.array([m.start for m in missions], dtype=float).reshape(n, 3))
    for method, (dmap, plan, _), m in zip(methods, given, missions):
        method.reset(dmap, plan, float(m.start[2]))
    dt = fleet.dt
    limits = np.array([m.time_limit for m in missions])
    steps_max = int(np.ceil(limits.max() / dt)) + 1 if n else 0
    active = np.ones(n, dtype=bool)
    traj = np.zeros((steps_max + 1, n, 3), dtype=trajectory_dtype)
    beh = np.zeros((steps_max + 1, n), dtype=np.int8)
    length = np.zeros(n, dtype=np.int64)
    collided = np.zeros(n, dtype=bool)
    hazard = np.zeros(n, dtype=bool)
    speed = np.zeros(n)
    timed_out = np.zeros(n, dtype=bool)
    events: list[list[tuple[float, str, str]]] = [[] for _ in range(n)]
    accel = np.zeros((n, 2))
    sense = np.array([getattr(m, "uses_scan", True) for m in methods], dtype=bool)
    act_batch = getattr(type(methods[0]), "act_batch", None) if n else None
    bar = tqdm(total=n, desc=f"missions {distortion}", disable=not progress, unit="mission")
    for step in range(steps_max + 1):
        t = step * dt
        idx = np.flatnonzero(active)
        traj[step, idx] = frame.pose[idx]
        beh[step, idx] = frame.behaviour[idx]
        length[idx] = step + 1
        speed[idx] = np.linalg.norm(frame.velocity[idx], axis=1)
        for i in idx:
            if step > 0 and beh[step, i] != beh[step - 1, i]:
                events[i].append((t, "behaviour", BEHAVIOURS[beh[step, i]]))
        hit, wet = frame.collided & active, frame.in_hazard & active
        collided |= hit
        hazard |= wet
        for i in np.flatnonzero(hit | wet):
            where = f"at ({frame.pose[i, 0]:.1f}, {frame.pose[i, 1]:.1f})"
            events[i].append((t, "collision" if hit[i] else "hazard", where))
        over = active & (t >= limits)
        timed_out |= over & ~hit & ~wet
        ending = hit | wet | over
        accel[:] = 0.0
        going = np.flatnonzero(active & ~ending)
        observations = [Observation(frame.scan[i].copy(), frame.velocity[i].copy(), float(frame.pose[i, 2]), t,
                                    frame.pose[i].copy() if methods[i].uses_true_pose else None,
                                    None if frame.safety_scan is None else frame.safety_scan[i].copy())
                        for i in going]
        if act_batch is not None and len(going):
            accel[going] = act_batch([methods[i] for i in going], observations)
        else:
            for i, o in zip(going, observations):
                accel[i] = methods[i].act(o)
        for i in going:
            if methods[i].status is not Status.RUNNING:
                events[i].append((t, "status", methods[i].status.value))
                ending[i] = True
        for i in np.flatnonzero(over):
            events[i].append((t, "timeout", f"{limits[i]:.0f} s"))
        newly = np.flatnonzero(active & ending)
        active &= ~ending
        bar.update(len(newly))
        if not active.any():
            break
        frame = fleet.advance(accel, active, sense)
    bar.close()
    results = []
    for i, m in enumerate(missions):
        T = int(length[i])
        v = judge(omap, m.route, m.plan.behaviours, traj[:T, i, :2], float(speed[i]), beh[:T, i],
                  bool(collided[i]), bool(hazard[i]), methods[i].status is Status.FAILED, bool(timed_out[i]),
                  judge_cfg)
        dmap, plan, warp = given[i]
        results.append(MissionResult(m, methods[i].name, distortion, v.success, v.reason, v.detail,
                                     (T - 1) * dt, v.visited, v.final_segment, v.label_success, v.passed,
                                     traj[:T, i].copy(), beh[:T, i].copy(), events[i], plan,
                                     dmap if keep_maps else None, warp if keep_maps else None,
                                     dict(methods[i].info)))
    return results


def run_missions(world: World, missions: Sequence[Mission], make_method: Callable[[], Method],
                 distortions: Sequence[Distortion] = (), seed: int = 0, cfg: RunConfig = RunConfig(),
                 omap: OverheadMap | None = None, progress: bool = True, keep_maps: bool = False,
                 mission_keys: Sequence[int] | None = None, dynamic: DynamicAgents | None = None) -> list[MissionResult]:
    """Run `make_method()` on every mission of `world` (all at once in one 2D BatchSim)
    with the map distorted by `distortions` around each mission's landmarks; returns
    judged results in mission order.

    `omap` is the commander's map of the world (default: traced from `world`; pass the
    clean world's map when `world` carries clutter the map does not show).
    `mission_keys` (default 0..n-1) seed each mission's distortion together with `seed`,
    so a mission draws the same distorted map whichever batch it runs in. `dynamic` adds
    moving agents to the world. `keep_maps` keeps each given map and warp on its result
    (for figures)."""
    omap = omap or OverheadMap.from_world(world)
    n = len(missions)
    keys = list(range(n)) if mission_keys is None else [int(k) for k in mission_keys]
    if len(keys) != n:
        raise ValueError(f"{len(keys)} mission keys for {n} missions")
    methods = [make_method() for _ in range(n)]
    given = [given_map_and_plan(omap, m, distortions, seed, k, cfg.distortion) for k, m in zip(keys, missions)]
    fleet = BatchSim([world], np.zeros(n, dtype=np.int64), cfg.robot, cfg.spec, dynamic=[dynamic])
    return run_fleet(fleet, omap, missions, methods, given, distortion_name(distortions), cfg.judge, progress,
                     keep_maps, trajectory_dtype=np.float32)


def success_rate(results: Sequence[MissionResult]) -> float:
    return float(np.mean([r.success for r in results])) if results else float("nan")


def label_success_rate(results: Sequence[MissionResult]) -> float:
    """The secondary behaviour-sequence measure (labels passed in order), for comparison."""
    return float(np.mean([r.label_success for r in results])) if results else float("nan")


def reason_counts(results: Sequence[MissionResult]) -> dict[str, int]:
    return {k: sum(r.reason == k for r in results) for k in REASONS if any(r.reason == k for r in results)}
