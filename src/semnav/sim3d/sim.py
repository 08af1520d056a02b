"""The 3D simulator: one car with a 3D LiDAR in a 3D town.

| observation | shape | unit | meaning                                                     |
|-------------|-------|------|-------------------------------------------------------------|
| scan        | (36,) | m    | ScanSpec scan made from the point cloud (pointcloud_to_laserscan) |
| safety_scan | (180,)| m    | with `Sim3DConfig.safety_scan`: every ray's nearest in-band return per 2 deg bin |
| velocity    | (2,)  | m/s  | world-frame velocity of the car's centre                    |
| yaw         | ()    | rad  | body heading, world frame                                    |

| action | shape | unit   | meaning                                                        |
|--------|-------|--------|----------------------------------------------------------------|
| accel  | (2,)  | m/s^2  | world-frame acceleration asked for, clipped to +-2 per axis |

The tracking controller turns the acceleration into steering and throttle.

An episode ends (the caller's decision) on a collision: the body box touching an obstacle
triangle, or a contact with a moving agent that begins while the car closes on it
(`semnav.world.clutter.closing_on`), or a wheel over water. Ground-truth behaviour labels come
from the 2D world's labeller at the car's centre and heading.

Many cars in one scene (forks of one `Sim3D`) step together with `step_many`: every car's
rays in one Embree call, all clouds converted and labelled in one pass. `Sim3D.step`, one
car at a time, is the reference it is tested against (identical steps).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from semnav.errors import ConfigError
from semnav.sensors.scan import ScanSpec
from semnav.sim.car import CarConfig, CarState, ControllerConfig, TrackingController, step_bicycle
from semnav.sim.fleet import FleetFrame
from semnav.sim.labeller import GroundTruthLabeller
from semnav.sim3d.collision import CollisionChecker
from semnav.sim3d.lidar import Cloud, Lidar3D, LidarConfig, capture_many, clouds_to_scans_and_bins, safety_spec
from semnav.sim3d.scene import Scene3D, SceneConfig, build_scene
from semnav.sim3d.chassis import chassis_frame, chassis_frames
from semnav.world.clutter import DynamicAgents
from semnav.world.model import World

PEDESTRIAN_HEIGHT = 1.75  # m, agents narrower than CART_RADIUS
CART_HEIGHT = 1.3  # m, the wider agents (carts, small vehicles)
CART_RADIUS = 0.4  # m


@dataclass(frozen=True)
class Sim3DConfig:
    """Everything the 3D simulator is made of."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    car: CarConfig = field(default_factory=CarConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    spec: ScanSpec = field(default_factory=ScanSpec)
    backend: str = "embree"  # ray casting library: embree (default), open3d, numpy (reference)
    # Also give the dense scan a safety filter needs (`lidar.safety_spec`): the 36-beam scan
    # samples 4 deg in every 10, and a 0.6 m box between two beams stays unseen until it is
    # about 3 m away, nearer than a car at 2 m/s can stop. Needs every ray cast.
    safety_scan: bool = False

    def __post_init__(self) -> None:
        if self.safety_scan and self.lidar.scan_rays_only:
            raise ConfigError("Sim3DConfig.safety_scan needs every ray: set LidarConfig.scan_rays_only=False")

    def to_dict(self) -> dict:
        return {"scene": self.scene.to_dict(), "car": self.car.to_dict(), "controller": vars(self.controller),
                "lidar": self.lidar.to_dict(), "spec": self.spec.to_dict(), "backend": self.backend,
                "safety_scan": self.safety_scan}


@dataclass
class Step3D:
    """What one step produced."""

    scan: np.ndarray  # (n_beams,) float32 m
    cloud: Cloud  # sensor-frame points
    behaviour: int  # ground-truth behaviour id at the car's centre
    collided: bool  # body touched an obstacle or an agent
    in_water: bool  # a wheel is over water
    state: CarState
    velocity: np.ndarray  # (2,) m/s world frame
    t: float  # s since reset
    safety_scan: np.ndarray | None = None  # (n_bins,) float32 m, with Sim3DConfig.safety_scan


def agent_cylinders(disks: np.ndarray, scene: Scene3D) -> np.ndarray:
    """(K, 5) cylinders (x, y, radius, z_bottom, z_top) of agent disks (K, 3) standing on the ground."""
    if len(disks) == 0:
        return np.zeros((0, 5))
    z = scene.surface_height(disks[:, :2])
    h = np.where(disks[:, 2] < CART_RADIUS, PEDESTRIAN_HEIGHT, CART_HEIGHT)
    return np.column_stack([disks, z, z + h])


class Sim3D:
    """A car-like robot with a 3D LiDAR in the 3D scene of a 2D world."""

    def __init__(self, world: World, cfg: Sim3DConfig = Sim3DConfig(), dynamic: DynamicAgents | None = None,
                 seed: int = 0, scene: Scene3D | None = None) -> None:
        self.world = world
        self.cfg = cfg
        self.scene = scene if scene is not None else build_scene(world, cfg.scene)
        self.lidar = Lidar3D(self.scene, cfg.lidar, backend=cfg.backend, seed=seed, spec=cfg.spec)
        self.collision = CollisionChecker(self.scene, cfg.car)
        self.controller = TrackingController(cfg.car, cfg.controller)
        self.labeller = GroundTruthLabeller(world)
        self.dynamic = dynamic
        self.state = CarState(0.0, 0.0, 0.0)
        self.t = 0.0
        self.agent_contact = np.zeros(0, dtype=bool)  # (K,) touching each agent at the last observation

    def fork(self, seed: int) -> "Sim3D":
        """Another car in the same scene: shares the mesh, ray caster, collision index and
        labeller (read-only), has its own state, controller and LiDAR noise generator."""
        other = object.__new__(Sim3D)
        other.__dict__.update(self.__dict__)
        other.lidar = object.__new__(Lidar3D)
        other.lidar.__dict__.update(self.lidar.__dict__)
        other.lidar.rng = np.random.default_rng([seed, 3])
        other.controller = TrackingController(self.cfg.car, self.cfg.controller)
        other.state = CarState(0.0, 0.0, 0.0)
        other.t = 0.0
        other.agent_contact = np.zeros(0, dtype=bool)
        return other

    def disks(self) -> np.ndarray:
        return self.dynamic.disks(self.t) if self.dynamic is not None else np.zeros((0, 3))

    def reset(self, x: float, y: float, yaw: float) -> Step3D:
        self.state = CarState(float(x), float(y), float(yaw))
        self.controller.reset()
        self.t = 0.0
        self.lidar.frame = 0
        self.agent_contact = np.zeros(0, dtype=bool)
        return self.observe()

    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the LiDAR, mounted above the car's centre."""
        origin, rot = chassis_frame(self.state, self.cfg.car, self.scene.surface_height)
        return origin + rot[:, 2] * self.cfg.lidar.mount_height, rot

    def observe(self) -> Step3D:
        disks = self.disks()
        position, rot = self.sensor_pose()
        cloud = self.lidar.capture(position, rot, agent_cylinders(disks, self.scene))
        scans, bins = clouds_to_scans_and_bins([cloud], self.cfg.spec, self.cfg.lidar)
        scan, safety = scans[0], (bins[0] if self.cfg.safety_scan else None)
        s = self.state
        behaviour = int(self.labeller(np.array([[s.x, s.y]]), np.array([s.yaw]))[0])
        collided = self.collision.obstacle_hits(s).size > 0 or self.collides_with_agents(s, disks)
        return Step3D(scan, cloud, behaviour, bool(collided), self.collision.in_water(s), s,
                      s.velocity(self.cfg.car), self.t, safety)

    def collides_with_agents(self, state: CarState, disks: np.ndarray) -> bool:
        """Whether a contact with an agent begins now while the car closes on it (the agents
        never yield, and pass through a car they walk into); remembers the contacts."""
        touching, closing = self.collision.agent_contacts(state, disks)
        before = self.agent_contact if len(self.agent_contact) == len(touching) else np.zeros_like(touching)
        self.agent_contact = touching
        return bool(np.any(touching & ~before & closing))

    def step(self, accel: np.ndarray) -> Step3D:
        """Apply one world-frame acceleration command for one control period."""
        steer, a_long = self.controller.command(accel, self.state)
        self.state = step_bicycle(self.state, steer, a_long, self.cfg.car)
        self.t += self.cfg.car.dt
        return self.observe()


def observe_many(sims: Sequence[Sim3D], sense: Sequence[bool] | None = None) -> list[Step3D]:
    """`sim.observe()` for each of many forks of one Sim3D, their chassis placed in one
    pass (`chassis_frames`), their LiDARs cast together (`capture_many`), their clouds
    converted, their labels drawn and their collisions checked in one pass each. Step i
    equals `sims[i].observe()`.

    `sense[i]` False: car i's LiDAR is not simulated (for a method that never reads the
    scan, such as the waypoint baseline): its scan is all NaN (REP-117: no reading), its
    cloud empty, and its LiDAR's frame counter and noise generator are left as they were."""
    if not sims:
        return []
    cfg = sims[0].cfg
    scene = sims[0].scene
    if any(s.cfg != cfg or s.scene is not scene for s in sims):
        raise ConfigError("observe_many needs forks of one Sim3D (one scene, one config); step them one by one otherwise")
    sense = [True] * len(sims) if sense is None else [bool(v) for v in sense]
    if len(sense) != len(sims):
        raise ConfigError(f"observe_many got {len(sense)} sense flags for {len(sims)} cars")
    disks_at: dict[tuple[int, float], np.ndarray] = {}  # the agents at one time, drawn once
    disks = [disks_at.setdefault((id(s.dynamic), s.t), s.disks()) for s in sims]
    states = [s.state for s in sims]
    origins, rotations = chassis_frames(states, cfg.car, scene.surface_height)
    sensors = origins + rotations[:, :, 2] * cfg.lidar.mount_height
    sensed = [i for i, v in enumerate(sense) if v]
    clouds = [Cloud(np.zeros((0, 3)), np.zeros(0, np.int64))] * len(sims)
    scans = np.full((len(sims), cfg.spec.n_beams), np.nan, np.float32)
    safety = np.full((len(sims), safety_spec(cfg.spec, cfg.lidar).n_beams), np.nan, np.float32)
    if sensed:
        captured = capture_many([sims[i].lidar for i in sensed], sensors[sensed], rotations[sensed],
                                [agent_cylinders(disks[i], scene) for i in sensed])
        scans[sensed], safety[sensed] = clouds_to_scans_and_bins(captured, cfg.spec, cfg.lidar)
        for i, cloud in zip(sensed, captured):
            clouds[i] = cloud
    behaviours = sims[0].labeller(np.array([[st.x, st.y] for st in states]), np.array([st.yaw for st in states]))
    collision = sims[0].collision  # the forks share it
    contact = collision.obstacle_contacts(states, (origins, rotations))
    water = collision.in_water_many(states)
    out = []
    for k, (s, st, d, scan, cloud, b, hit, wet) in enumerate(zip(sims, states, disks, scans, clouds, behaviours,
                                                                  contact, water)):
        collided = hit or s.collides_with_agents(st, d)
        out.append(Step3D(scan, cloud, int(b), bool(collided), bool(wet), st, st.velocity(cfg.car), s.t,
                          safety[k] if cfg.safety_scan else None))
    return out


def step_many(sims: Sequence[Sim3D], accels: np.ndarray, sense: Sequence[bool] | None = None) -> list[Step3D]:
    """`sims[i].step(accels[i])` for each of many forks of one Sim3D, observed together
    (`observe_many`, with its `sense`): every sensed car's rays in one Embree call."""
    accels = np.asarray(accels, np.float64).reshape(len(sims), 2)
    for s, a in zip(sims, accels):
        steer, a_long = s.controller.command(a, s.state)
        s.state = step_bicycle(s.state, steer, a_long, s.cfg.car)
        s.t += s.cfg.car.dt
    return observe_many(sims, sense)


class Sim3DFleet:
    """Many cars in the scene of one `Sim3D` (its forks, one per seed), stepped together
    by `step_many`: the 3D simulator's side of the mission runner's interface
    (`semnav.sim.fleet.Fleet`). A car not moving keeps its last state and frame."""

    def __init__(self, sim: Sim3D, seeds: Sequence[int]) -> None:
        self.cars = [sim.fork(int(seed)) for seed in seeds]
        self._dt = sim.cfg.car.dt
        self.steps: list[Step3D] = []

    @property
    def dt(self) -> float:
        return self._dt

    def start(self, poses: np.ndarray) -> FleetFrame:
        poses = np.asarray(poses, dtype=np.float64).reshape(len(self.cars), 3)
        self.steps = [car.reset(*pose) for car, pose in zip(self.cars, poses)]
        return self._frame()

    def advance(self, accel: np.ndarray, moving: np.ndarray, sense: np.ndarray | None = None) -> FleetFrame:
        idx = np.flatnonzero(np.asarray(moving, dtype=bool))
        sense = np.ones(len(self.cars), dtype=bool) if sense is None else np.asarray(sense, dtype=bool)
        stepped = step_many([self.cars[i] for i in idx], np.asarray(accel, np.float64)[idx], sense[idx])
        for i, st in zip(idx, stepped):
            self.steps[i] = st
        return self._frame()

    def _frame(self) -> FleetFrame:
        steps = self.steps
        return FleetFrame(np.array([(st.state.x, st.state.y, st.state.yaw) for st in steps]),
                          np.array([st.velocity for st in steps]), np.array([st.scan for st in steps]),
                          np.array([st.behaviour for st in steps]), np.array([st.collided for st in steps]),
                          np.array([st.in_water for st in steps]),
                          np.array([st.safety_scan for st in steps]) if self.cars[0].cfg.safety_scan else None)
