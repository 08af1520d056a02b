"""Vectorised transition environment: N robots in a pool of randomised landmark scenarios,
each asked to move from its start behaviour C_s into its goal behaviour C_g.

Observation and action (one row per robot; layout in `semnav.policy.observation`):

| name        | shape        | meaning                                                   | bounds   |
|-------------|--------------|-----------------------------------------------------------|----------|
| observation | (N, obs_dim) | body-frame velocity, bearing, one-hot C_t/C_s/C_g, scan, 8 obstacle nodes | [-1, 1] |
| action      | (N, 2)       | body-frame (forward, left) acceleration / accel_max        | clipped to [-1, 1] |

Reward (paper III-D.2), weights in `EnvConfig`:
R = R_theta + B_goal + B_stay - P_wrong - P_vel, with R_theta = w_theta * (v . b) / speed_max
until C_g is first reached (b the unit true bearing), B_goal once on entering C_g, B_stay every
step in C_g, P_wrong on each entry into a behaviour that is neither C_s nor C_g, and
P_vel = w_vel * |v|^2 / speed_max^2 inside C_g.

Cost h (DGPPO section 2 of /tmp notes; positive = unsafe): from the smallest clearance d
between a LiDAR return and the robot's footprint (the disk's radius, or the car's box along
that beam), h_raw = (safety_margin - d) / cost_scale, shifted by -0.5 (safe) or +0.5 (unsafe) and
clipped to [-1, 1]; a collided or in-water state has h = 1.

Episode end: *terminated* on success (ground-truth C_g held for `hold_steps`) or when unsafe
(collision or water); *truncated* at `max_steps`. Done robots are reset at once; the state they
reached is returned in `StepResult.final_obs` / `final_h` for the value bootstrap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import shapely

from semnav.errors import ConfigError
from semnav.policy.observation import body_to_world, build_observation, obs_dim
from semnav.policy.tasks import Task, TaskConfig, landmark_transitions, pose_tasks
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.car import CarConfig, body_extent
from semnav.sim.dynamics import RobotConfig
from semnav.vocabulary import N_BEHAVIOURS
from semnav.world.clutter import DynamicAgents, make_dynamic_agents, with_static_clutter
from semnav.world.model import World
from semnav.world.scenarios import make_scenario

# A learned classifier hook: (scan (N, n_beams) m, yaw (N,) rad) -> (N,) behaviour ids.
Classifier = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EnvConfig:
    """Training/evaluation environment of one landmark policy."""

    landmark: str = "bridge"  # bridge | building | intersection
    transitions: tuple[tuple[int, int], ...] | None = None  # (C_s, C_g) ids; None = all of the landmark
    max_steps: int = 250  # steps (x dt = 0.1 s) before truncation
    hold_steps: int = 3  # steps C_g must hold for success
    clutter: int = 8  # static clutter boxes per world
    moving_agents: int = 0  # pedestrians walking the world's roads (semnav.world.clutter)
    bearing_noise_deg: float = 45.0  # deg, the observed bearing is off by U(-x, x) per episode
    label_noise: float = 0.0  # probability per step that the observed C_t is a random behaviour
    observed_labels: str = "truth"  # C_t from "truth" (the labeller) or "learned" (the shipped
    #                                 perception model, as the navigator sees it); rewards use truth
    spawn_speed_max: float = 1.0  # m/s, initial speed along the heading drawn from U(0, x)
    spawn_yaw_noise_deg: float = 20.0  # deg, initial heading = bearing + U(-x, x)
    w_theta: float = 0.05  # R_theta weight per step (kept below (1-gamma) * b_goal so the goal pays)
    b_goal: float = 10.0  # one-time bonus on entering C_g
    b_stay: float = 0.5  # bonus per step in C_g
    p_wrong: float = 5.0  # penalty on entering a behaviour that is neither C_s nor C_g
    w_vel: float = 0.1  # P_vel weight per step in C_g, times (|v| / speed_max)^2
    safety_margin: float = 0.2  # m beyond the robot radius where the cost turns positive
    cost_scale: float = 2.0  # m over which the cost rises from -1 to the boundary
    robot: RobotConfig = field(default_factory=RobotConfig)
    car: CarConfig | None = None  # the agent: None for the disk robot (`robot`), else this car
    spec: ScanSpec = field(default_factory=ScanSpec)
    tasks: TaskConfig = field(default_factory=TaskConfig)
    spawn_tries: int = 20  # spawn points tried per reset until the car's box touches nothing

    def __post_init__(self) -> None:
        if not 0.0 <= self.label_noise <= 1.0:
            raise ConfigError(f"label_noise must be a probability in [0, 1], got {self.label_noise}")
        if self.observed_labels not in ("truth", "learned"):
            raise ConfigError(f"observed_labels must be 'truth' or 'learned', got {self.observed_labels!r}")
        if self.moving_agents < 0 or self.clutter < 0:
            raise ConfigError("clutter and moving_agents must be >= 0")
        if self.max_steps < 1 or self.hold_steps < 1:
            raise ConfigError("max_steps and hold_steps must be positive numbers of steps")

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def agent(self) -> str:
        return "disk" if self.car is None else "car"

    @property
    def speed_max(self) -> float:
        """m/s, the agent's top speed (the observation's velocity scale)."""
        return self.robot.speed_max if self.car is None else self.car.speed_max

    def footprint_extent(self) -> np.ndarray:
        """(n_beams,) m from the LiDAR (the agent's centre) to the footprint's edge along each beam."""
        if self.car is None:
            return np.full(self.spec.n_beams, self.robot.radius)
        return body_extent(self.spec.angles, self.car.length / 2, self.car.width / 2)


@dataclass
class PosedWorld:
    """A pool entry: a (cluttered) scenario world and the tasks it poses, by transition."""

    world: World
    tasks: dict[tuple[int, int], list[Task]]
    dynamic: DynamicAgents | None = None  # moving agents, when the config asks for them


def make_pool(cfg: EnvConfig, seeds: list[int] | np.ndarray, progress: bool = False) -> list[PosedWorld]:
    """Generate scenario worlds (clutter included) and pose the landmark's transitions in them;
    worlds that pose none of the wanted transitions are skipped."""
    from tqdm import tqdm

    wanted = set(cfg.transitions or landmark_transitions(cfg.landmark))
    pool = []
    for seed in tqdm(list(seeds), desc=f"{cfg.landmark} worlds", disable=not progress):
        world = make_scenario(cfg.landmark, int(seed))
        if cfg.clutter:
            world = with_static_clutter(world, cfg.clutter, int(seed) + 1)
        by_pair: dict[tuple[int, int], list[Task]] = {}
        for task in pose_tasks(world, cfg.landmark, np.random.default_rng(int(seed)), cfg.tasks,
                               transitions=sorted(wanted)):
            if (task.start, task.goal) in wanted:
                by_pair.setdefault((task.start, task.goal), []).append(task)
        if by_pair:
            dynamic = (make_dynamic_agents(world, cfg.moving_agents, int(seed) + 2)
                       if cfg.moving_agents and world.routes else None)
            pool.append(PosedWorld(world, by_pair, dynamic))
    if not pool:
        raise ConfigError(f"no {cfg.landmark} world poses the transitions {sorted(wanted)}")
    return pool


@dataclass
class StepResult:
    obs: np.ndarray  # (N, obs_dim) float32, after auto-reset
    h: np.ndarray  # (N,) cost of the state in `obs`
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool
    success: np.ndarray  # (N,) bool, terminated by holding C_g
    unsafe: np.ndarray  # (N,) bool, terminated by collision or water
    final_obs: np.ndarray  # (N, obs_dim) state reached before any reset (== obs where not done)
    final_h: np.ndarray  # (N,) its cost


def learned_labels() -> Classifier:
    """The shipped perception model as a label hook (unknown scans give -1)."""
    from semnav.perception.classifier import default_classifier

    clf = default_classifier()
    return lambda scan, yaw: np.asarray(clf.predict(scan).behaviour, dtype=np.int64)


class TransitionVecEnv:
    """N robots over some worlds of a pool; robot i stays in world `world_of[i]` and draws a
    new transition there at every reset. All randomness comes from `rng`."""

    def __init__(self, cfg: EnvConfig, posed: list[PosedWorld], n_envs: int, rng: np.random.Generator,
                 classifier: Classifier | None = None, auto_reset: bool = True,
                 episode_specs: list[tuple[tuple[int, int], float]] | None = None,
                 world_of: np.ndarray | None = None) -> None:
        self.cfg, self.posed, self.n, self.rng = cfg, posed, n_envs, rng
        if classifier is None and cfg.observed_labels == "learned":
            classifier = learned_labels()
        self.classifier, self.auto_reset = classifier, auto_reset
        self._last_labels = np.full(n_envs, -1, dtype=np.int64)
        # For evaluation: a fixed (transition, bearing error rad) per robot, one episode each.
        self.episode_specs = episode_specs
        self.world_of = np.arange(n_envs) % len(posed) if world_of is None else np.asarray(world_of, np.int64)
        self.sim = BatchSim([p.world for p in posed], self.world_of, cfg.robot, cfg.spec,
                            dynamic=[p.dynamic for p in posed], car=cfg.car)
        self._extent = cfg.footprint_extent()
        self.obs_dim = obs_dim(cfg.spec)
        n = n_envs
        self.start = np.zeros(n, np.int64)
        self.goal_area = np.empty(n, dtype=object)  # the posed C_g piece: another piece with its label is not the goal
        self.goal = np.zeros(n, np.int64)
        self.bearing_true = np.zeros(n)
        self.bearing_obs = np.zeros(n)
        self.prev_label = np.zeros(n, np.int64)
        self.reached = np.zeros(n, bool)
        self.hold = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)

    # -- resets -------------------------------------------------------------------------
    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Reset every robot; returns (obs, h)."""
        self.sim.reset(np.zeros((self.n, 2)), np.zeros(self.n))
        self._reset_idx(np.arange(self.n))
        step = self.sim.sense()
        self.prev_label = step.behaviour.copy()
        return self._observe(step), self._cost(step)

    def _reset_idx(self, idx: np.ndarray) -> None:
        cfg = self.cfg
        for i in idx:
            tasks = self.posed[self.world_of[i]].tasks
            if self.episode_specs is not None:
                pair, err = self.episode_specs[i]
                options = tasks.get(pair) or [t for ts in tasks.values() for t in ts]
            else:
                pairs = sorted(tasks)
                pair = pairs[self.rng.integers(len(pairs))]
                options = tasks[pair]
                err = np.deg2rad(self.rng.uniform(-cfg.bearing_noise_deg, cfg.bearing_noise_deg))
            task = options[self.rng.integers(len(options))]
            self.start[i], self.goal[i] = task.start, task.goal
            self.goal_area[i] = task.goal_area
            self.bearing_true[i] = task.bearing
            self.bearing_obs[i] = task.bearing + err
            # The spawns have room for the disk; a car's box is tried at a few of them.
            for _ in range(1 if cfg.car is None else cfg.spawn_tries):
                pos = task.spawns[self.rng.integers(len(task.spawns))]
                yaw = task.bearing + np.deg2rad(self.rng.uniform(-cfg.spawn_yaw_noise_deg, cfg.spawn_yaw_noise_deg))
                self.sim.reset_robots(np.array([i]), pos[None], np.array([yaw]))
                if cfg.car is None or not self.sim.touching(np.array([i]))[0]:
                    break
            self.sim.launch(np.array([i]), self.rng.uniform(0.0, cfg.spawn_speed_max))
        self.reached[idx] = False
        self.hold[idx] = 0
        self.steps[idx] = 0
        self._last_labels[idx] = -1

    # -- sensing ------------------------------------------------------------------------
    def _labels(self, step) -> np.ndarray:
        if self.classifier is not None:
            labels = np.asarray(self.classifier(step.scan, self.sim.yaw), dtype=np.int64)
            # An `unknown` scan keeps the last label, as the navigator does (truth at a reset).
            last = np.where(self._last_labels >= 0, self._last_labels, step.behaviour)
            labels = np.where(labels >= 0, labels, last)
            self._last_labels = labels.copy()
        else:
            labels = step.behaviour.copy()
        if self.cfg.label_noise > 0:
            flip = self.rng.random(self.n) < self.cfg.label_noise
            labels[flip] = self.rng.integers(N_BEHAVIOURS, size=int(flip.sum()))
        return labels

    def _observe(self, step) -> np.ndarray:
        return build_observation(step.scan, self.sim.vel, self.sim.yaw, self._labels(step), self.start,
                                 self.goal, self.bearing_obs, self.cfg.spec, self.cfg.speed_max)

    def _cost(self, step) -> np.ndarray:
        """h(x) of DGPPO with a +-0.5 margin and clip to [-1, 1] (notes section 2)."""
        cfg = self.cfg
        d = (step.scan - self._extent).min(axis=1)
        raw = (cfg.safety_margin - d) / cfg.cost_scale
        h = np.clip(np.where(raw <= 0.0, raw - 0.5, raw + 0.5), -1.0, 1.0)
        return np.where(step.collided | step.in_hazard, 1.0, h)

    # -- stepping -----------------------------------------------------------------------
    def _in_goal_area(self) -> np.ndarray:
        """(N,) whether each robot is inside its task's C_g piece: the exit arm the bearing
        points to, not any arm that reads exit_intersection."""
        return shapely.contains_xy(self.goal_area, self.sim.pos[:, 0], self.sim.pos[:, 1])

    def step(self, action: np.ndarray) -> StepResult:
        cfg = self.cfg
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * cfg.robot.accel_max
        step = self.sim.step(body_to_world(a, self.sim.yaw))
        self.steps += 1
        gt = step.behaviour
        vel = self.sim.vel
        vmax = cfg.speed_max
        in_goal = (gt == self.goal) & self._in_goal_area()
        first = in_goal & ~self.reached
        b = np.stack([np.cos(self.bearing_true), np.sin(self.bearing_true)], axis=1)
        align = (vel * b).sum(axis=1) / vmax
        wrong_entry = (gt != self.start) & (gt != self.goal) & (gt != self.prev_label)
        speed2 = (vel ** 2).sum(axis=1) / vmax ** 2
        reward = (cfg.w_theta * align * ~self.reached + cfg.b_goal * first + cfg.b_stay * in_goal
                  - cfg.p_wrong * wrong_entry - cfg.w_vel * speed2 * in_goal)
        self.reached |= in_goal
        self.hold = np.where(in_goal, self.hold + 1, 0)
        self.prev_label = gt.copy()
        unsafe = step.collided | step.in_hazard
        success = (self.hold >= cfg.hold_steps) & ~unsafe
        terminated = success | unsafe
        truncated = (self.steps >= cfg.max_steps) & ~terminated
        obs = self._observe(step)
        h = self._cost(step)
        final_obs, final_h = obs, h
        done = np.flatnonzero(terminated | truncated)
        if self.auto_reset and len(done):
            final_obs, final_h = obs.copy(), h.copy()
            self._reset_idx(done)
            fresh = self.sim.sense()
            self.prev_label[done] = fresh.behaviour[done]
            obs[done] = self._observe(fresh)[done]
            h[done] = self._cost(fresh)[done]
        return StepResult(obs, h, reward, terminated, truncated, success, unsafe, final_obs, final_h)
