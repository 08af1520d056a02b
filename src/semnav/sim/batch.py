"""The vectorised batch simulator: N robots with 2D LiDAR, each in one of several worlds,
with collision, hazard and ground-truth behaviour at every step.

The robots are one of two agents: the double-integrator disk (`RobotConfig`), or the car
(`CarConfig`: a kinematic bicycle behind the tracking controller that turns the
world-frame accelerations into steering and throttle, with a rectangle footprint and the
LiDAR above its centre, as in the 3D simulator). Both take the same accelerations.

The simulator knows nothing of learning: it takes accelerations and returns what the
robots sense (scan, velocity, yaw) and what is true (behaviour, collision, hazard).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.sensors.raycast import RayCaster
from semnav.sensors.scan import ScanSpec
from semnav.sim.car import CarConfig, CarFleet, ControllerConfig
from semnav.sim.dynamics import RobotConfig, step_double_integrator
from semnav.sim.fleet import FleetFrame
from semnav.sim.labeller import GroundTruthLabeller
from semnav.world.clutter import DynamicAgents, closing_on
from semnav.world.model import World


@dataclass
class SimStep:
    """What one step returns, one row per robot."""

    scan: np.ndarray  # (N, n_beams) m
    behaviour: np.ndarray  # (N,) ground-truth vocabulary id
    collided: np.ndarray  # (N,) bool: footprint touched an obstacle or a moving agent
    in_hazard: np.ndarray  # (N,) bool: footprint touched water


OUTLINE_SPACING = 0.2  # m between the car footprint's edge points checked for contact


class BatchSim:
    """N robots; robot i lives in `worlds[world_of[i]]`.

    Call `reset(pos, yaw)` then `step(accel)`; positions, velocities and yaws are the
    public arrays `pos`, `vel`, `yaw` (read them, set them through `reset`, `reset_robots`
    and `launch`). Robots keep moving after a collision: the caller decides whether to
    reset them (`reset_robots`). With `car`, every robot is that car (`CarFleet`)."""

    def __init__(self, worlds: list[World], world_of: np.ndarray, robot: RobotConfig = RobotConfig(),
                 spec: ScanSpec = ScanSpec(), dynamic: list[DynamicAgents | None] | None = None,
                 car: CarConfig | None = None, controller: ControllerConfig = ControllerConfig()) -> None:
        self.worlds = list(worlds)
        self.world_of = np.asarray(world_of, dtype=np.int64)
        if self.world_of.min(initial=0) < 0 or self.world_of.max(initial=0) >= len(self.worlds):
            raise ValueError("world_of holds an index outside the list of worlds")
        self.robot, self.spec = robot, spec
        self.casters = [RayCaster(w.segments, spec, bounds=w.bounds) for w in self.worlds]
        self.labellers = [GroundTruthLabeller(w) for w in self.worlds]
        self.dynamic = dynamic or [None] * len(self.worlds)
        self._groups = [np.flatnonzero(self.world_of == k) for k in range(len(self.worlds))]
        n = len(self.world_of)
        self.fleet = CarFleet(n, car, controller) if car is not None else None
        self.pos = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.yaw = np.zeros(n)
        self.t = 0.0
        # (robots of world k, its agents): in contact at the last sense (a contact counts once, as it begins)
        self._agent_contact = [np.zeros((len(g), 0 if d is None else len(d.paths)), dtype=bool)
                               for g, d in zip(self._groups, self.dynamic)]

    @property
    def dt(self) -> float:
        return self.fleet.car.dt if self.fleet is not None else self.robot.dt

    @property
    def speed_max(self) -> float:
        return self.fleet.car.speed_max if self.fleet is not None else self.robot.speed_max

    @property
    def n(self) -> int:
        return len(self.world_of)

    def reset(self, pos: np.ndarray, yaw: np.ndarray, vel: np.ndarray | None = None) -> SimStep:
        self.pos = np.array(pos, dtype=np.float64).reshape(self.n, 2)
        self.yaw = np.array(yaw, dtype=np.float64).reshape(self.n)
        self.vel = np.zeros((self.n, 2)) if vel is None else np.array(vel, dtype=np.float64).reshape(self.n, 2)
        if self.fleet is not None:
            speed = (self.vel * np.column_stack([np.cos(self.yaw), np.sin(self.yaw)])).sum(axis=1)
            self.fleet.place(np.arange(self.n), self.pos, self.yaw, speed)
            self._read_fleet()
        self.t = 0.0
        for contact in self._agent_contact:
            contact[:] = False
        return self.sense()

    def reset_robots(self, idx: np.ndarray, pos: np.ndarray, yaw: np.ndarray) -> None:
        self.pos[idx] = pos
        self.yaw[idx] = yaw
        self.vel[idx] = 0.0
        for group, contact in zip(self._groups, self._agent_contact):
            contact[np.isin(group, idx)] = False
        if self.fleet is not None:
            self.fleet.place(idx, self.pos[idx], self.yaw[idx])

    def launch(self, idx: np.ndarray, speed: np.ndarray | float) -> None:
        """Set robots `idx` moving along their heading at `speed` (m/s)."""
        idx = np.atleast_1d(idx)
        if self.fleet is not None:
            self.fleet.place(idx, self.pos[idx], self.yaw[idx], speed)
            self._read_fleet()
        else:
            heading = np.column_stack([np.cos(self.yaw[idx]), np.sin(self.yaw[idx])])
            self.vel[idx] = np.reshape(speed, (-1, 1)) * heading

    def step(self, accel: np.ndarray) -> SimStep:
        if self.fleet is not None:
            self.fleet.step(accel)
            self._read_fleet()
        else:
            self.pos, self.vel, self.yaw = step_double_integrator(self.pos, self.vel, self.yaw, accel, self.robot)
        self.t += self.dt
        return self.sense()

    # --- the mission runner's interface (semnav.sim.fleet.Fleet) ---------------------------

    def start(self, poses: np.ndarray) -> FleetFrame:
        """Every robot at rest at `poses` (N, 3: x, y, yaw); the first frame."""
        poses = np.asarray(poses, dtype=np.float64).reshape(self.n, 3)
        return self._frame(self.reset(poses[:, :2], poses[:, 2]))

    def advance(self, accel: np.ndarray, moving: np.ndarray, sense: np.ndarray | None = None) -> FleetFrame:
        """One period for the `moving` robots; the others are held still. `sense` is not
        used: a 2D scan costs little next to the step."""
        moving = np.asarray(moving, dtype=bool)
        held = np.flatnonzero(~moving)
        if self.fleet is not None:
            self.fleet.place(held, self.pos[held], self.yaw[held], 0.0)
            self._read_fleet()
        else:
            self.vel[held] = 0.0
        return self._frame(self.step(np.where(moving[:, None], accel, 0.0)))

    def _frame(self, step: SimStep) -> FleetFrame:
        return FleetFrame(np.column_stack([self.pos, self.yaw]), self.vel.copy(), step.scan, step.behaviour,
                          step.collided, step.in_hazard)

    def touching(self, idx: np.ndarray) -> np.ndarray:
        """(len(idx),) whether robots `idx` touch an obstacle, a moving agent or water now."""
        idx = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        out = np.zeros(len(idx), dtype=bool)
        for k in np.unique(self.world_of[idx]):
            mine = self.world_of[idx] == k
            disks = self.dynamic[k].disks(self.t) if self.dynamic[k] is not None else None
            contacts = self._disk_contacts if self.fleet is None else self._car_contacts
            hit, touch, _, wet = contacts(k, idx[mine], disks)
            out[mine] = hit | touch.any(axis=1) | wet
        return out

    def _read_fleet(self) -> None:
        self.pos, self.vel, self.yaw = self.fleet.pos, self.fleet.velocity(), self.fleet.yaw.copy()

    def sense(self) -> SimStep:
        n = self.n
        scan = np.empty((n, self.spec.n_beams))
        behaviour = np.empty(n, dtype=np.int64)
        collided = np.zeros(n, dtype=bool)
        hazard = np.zeros(n, dtype=bool)
        for k, idx in enumerate(self._groups):
            if len(idx) == 0:
                continue
            disks = self.dynamic[k].disks(self.t) if self.dynamic[k] is not None else None
            p = self.pos[idx]
            scan[idx] = self.casters[k].scan(p, self.yaw[idx], disks)
            behaviour[idx] = self.labellers[k](p, self.yaw[idx])
            contacts = self._disk_contacts if self.fleet is None else self._car_contacts
            hit, touch, closing, hazard[idx] = contacts(k, idx, disks)
            # A contact with an agent is the robot's collision when it begins while the robot
            # closes on the agent (the agents never yield, and pass through a robot they walk into).
            begins = touch & ~self._agent_contact[k]
            self._agent_contact[k] = touch
            collided[idx] = hit | (begins & closing).any(axis=1)
        return SimStep(scan, behaviour, collided, hazard)

    def _disk_contacts(self, k: int, idx: np.ndarray, disks: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """(the disk within its radius of a wall, (len(idx), K) touching each moving agent,
        closing on it (`semnav.world.clutter.closing_on`), over water)."""
        p = self.pos[idx]
        hit = self.casters[k].min_distance(p) < self.robot.radius
        touch = closing = np.zeros((len(idx), 0 if disks is None else len(disks)), dtype=bool)
        if disks is not None and len(disks):
            offsets = disks[None, :, :2] - p[:, None, :]
            touch = np.linalg.norm(offsets, axis=2) - disks[None, :, 2] < self.robot.radius
            closing = closing_on(self.vel[idx], offsets)
        return hit, touch, closing, self.worlds[k].in_hazard(p, self.robot.radius)

    def _car_contacts(self, k: int, idx: np.ndarray, disks: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """The rectangle footprint, as `_disk_contacts`: its edge within OUTLINE_SPACING / 2
        of a wall (so no wall crosses it unseen), each moving agent's disk overlapping the
        box and whether the car closes on it, an edge point over water."""
        edge = self.fleet.outline(OUTLINE_SPACING)[idx]  # (K, P, 2)
        flat = edge.reshape(-1, 2)
        hit = (self.casters[k].min_distance(flat) < OUTLINE_SPACING / 2).reshape(edge.shape[:2]).any(axis=1)
        touch = closing = np.zeros((len(idx), 0 if disks is None else len(disks)), dtype=bool)
        if disks is not None and len(disks):
            c, s = np.cos(self.yaw[idx])[:, None], np.sin(self.yaw[idx])[:, None]
            d = disks[None, :, :2] - self.pos[idx][:, None, :]
            along, across = c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]
            car = self.fleet.car
            outside = np.hypot(np.maximum(np.abs(along) - car.length / 2, 0.0),
                                np.maximum(np.abs(across) - car.width / 2, 0.0))  # 0 inside the box
            touch, closing = outside < disks[None, :, 2], closing_on(self.vel[idx], d)
        wet = self.worlds[k].in_hazard(flat).reshape(edge.shape[:2]).any(axis=1)
        return hit, touch, closing, wet
