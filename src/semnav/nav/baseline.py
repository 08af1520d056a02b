"""Waypoint navigation baseline: A* on the overhead map, then pure pursuit with the true
pose (paper section IV-C: "a map-derived cost function to generate a reference trajectory
... a pure pursuit controller to follow a sequence of metric waypoints").

The reference path is planned on the map the commander gave (maybe distorted): through
the gates between the plan's consecutive segments to the final segment's label point
(`semnav.maps.planner.metric_path`). The controller then drives the true world, using
the robot's true metric pose, which is exactly what makes it fail when the map is wrong.

Pure pursuit for a point robot with world-frame acceleration control: the commanded
velocity points at the lookahead point, the path point `lookahead` metres ahead of the
closest one (Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm", CMU
1992). Speed is regulated as in Nav2's Regulated Pure Pursuit (Macenski et al. 2023):
slowed on tight curvature and on the approach to the goal. Parameter names follow Nav2.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from semnav.maps.costmap import CostmapConfig
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan
from semnav.maps.planner import metric_path
from semnav.nav.method import Observation, Status


@dataclass(frozen=True)
class PurePursuitConfig:
    """Regulated pure pursuit, Nav2 parameter names where they apply."""

    desired_linear_vel: float = 1.5  # m/s cruise speed
    lookahead_dist: float = 2.0  # m, lookahead when not velocity-scaled
    min_lookahead_dist: float = 1.5  # m
    max_lookahead_dist: float = 4.0  # m
    lookahead_time: float = 1.5  # s, lookahead = speed * lookahead_time, clipped to [min, max]
    use_velocity_scaled_lookahead_dist: bool = True
    use_regulated_linear_velocity_scaling: bool = True
    regulated_linear_scaling_min_radius: float = 3.0  # m, below this turning radius the speed is cut
    regulated_linear_scaling_min_speed: float = 0.5  # m/s, the cut never goes below this
    approach_velocity_scaling_dist: float = 3.0  # m from the goal where slowing starts
    min_approach_linear_velocity: float = 0.15  # m/s
    xy_goal_tolerance: float = 0.5  # m, goal reached within this (Nav2 goal checker)
    stopped_speed: float = 0.1  # m/s, below this at the goal the robot counts as stopped
    response_time: float = 0.4  # s, time constant of the velocity tracking (accel = dv / response_time)
    decel: float = 1.0  # m/s^2 used to plan the stop at the goal (below accel_max for margin)
    smoothing_window: int = 5  # path points averaged to take the zig-zag out of an 8-connected grid path
    search_window: int = 40  # path points ahead of the last closest one searched for the new closest

    def to_dict(self) -> dict:
        return asdict(self)


def smooth_path(path: np.ndarray, window: int) -> np.ndarray:
    """Moving average of a polyline, end points kept."""
    if len(path) <= window or window <= 1:
        return path
    kernel = np.ones(window) / window
    pad = window // 2
    padded = np.vstack([np.repeat(path[:1], pad, axis=0), path, np.repeat(path[-1:], pad, axis=0)])
    out = np.column_stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(2)])
    out[0], out[-1] = path[0], path[-1]
    return out


class WaypointBaseline:
    """The waypoint + pure pursuit baseline as a `semnav.nav.method.Method`."""

    name = "baseline"
    uses_true_pose = True
    uses_scan = False  # it follows the map's waypoints on the true pose; it has no obstacle avoidance

    def __init__(self, cfg: PurePursuitConfig = PurePursuitConfig(), costmap: CostmapConfig = CostmapConfig()) -> None:
        self.cfg, self.costmap = cfg, costmap
        self.path = np.zeros((0, 2))
        self.waypoints = np.zeros((0, 2))
        self._status = Status.RUNNING
        self._reason = ""

    def reset(self, overhead_map: OverheadMap, plan: Plan, start_yaw: float) -> None:
        self.map, self.plan = overhead_map, plan
        self.route = plan.route or [s for s in plan.segments if s is not None]
        self.path = np.zeros((0, 2))
        self.waypoints = np.zeros((0, 2))
        self._s = np.zeros(0)
        self._index = 0
        self._status, self._reason = Status.RUNNING, ""
        if len(self.route) < 2 or len(self.route) < len(plan.segments):
            self._status, self._reason = Status.FAILED, "plan carries no segment ids to plan a metric path on"

    def _plan(self, xy: np.ndarray) -> None:
        self.waypoints, path = metric_path(self.map, self.route, xy, self.costmap)
        if len(path) == 0:
            self._status, self._reason = Status.FAILED, "no path on the map"
            return
        self.path = smooth_path(np.vstack([xy[None], path]), self.cfg.smoothing_window)
        self._s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])

    def act(self, observation: Observation) -> np.ndarray:
        if observation.pose is None:
            raise ValueError("the waypoint baseline needs the true pose in its observation")
        x, y = float(observation.pose[0]), float(observation.pose[1])
        vx, vy = float(observation.velocity[0]), float(observation.velocity[1])
        c = self.cfg
        if self._status is Status.RUNNING and len(self.path) == 0:
            self._plan(np.array([x, y]))
        if self._status is not Status.RUNNING:
            return np.array([-vx, -vy]) / c.response_time  # brake and stand
        # Scalars in plain Python from here: this runs once per robot per step.
        w = self.path[self._index: self._index + c.search_window]
        self._index += int(np.argmin((w[:, 0] - x) ** 2 + (w[:, 1] - y) ** 2))
        speed = math.hypot(vx, vy)
        look = min(max(speed * c.lookahead_time, c.min_lookahead_dist), c.max_lookahead_dist) \
            if c.use_velocity_scaled_lookahead_dist else c.lookahead_dist
        ahead = min(int(np.searchsorted(self._s, self._s[self._index] + look)), len(self.path) - 1)
        tx, ty = self.path[ahead]
        px, py = self.path[self._index]
        gx, gy = self.path[-1]
        remaining = float(self._s[-1] - self._s[self._index]) + math.hypot(px - x, py - y)
        to_goal = math.hypot(gx - x, gy - y)
        if to_goal < c.xy_goal_tolerance and speed < c.stopped_speed:
            self._status = Status.DONE
            return np.array([-vx, -vy]) / c.response_time
        v = c.desired_linear_vel
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        if c.use_regulated_linear_velocity_scaling and dist > 1e-6 and speed > 1e-3:
            # curvature of the arc from the current heading to the lookahead point
            sin_alpha = (vx * dy - vy * dx) / (speed * dist)
            curvature = 2.0 * abs(sin_alpha) / dist
            if curvature > 1.0 / c.regulated_linear_scaling_min_radius:
                v = max(c.regulated_linear_scaling_min_speed, v / (curvature * c.regulated_linear_scaling_min_radius))
        if remaining < c.approach_velocity_scaling_dist:
            v = max(c.min_approach_linear_velocity, v * remaining / c.approach_velocity_scaling_dist)
        # never faster than what can still stop (at decel) short of the goal
        v = min(v, math.sqrt(2.0 * c.decel * max(to_goal - 0.5 * c.xy_goal_tolerance, 0.0)))
        ux, uy = (dx / dist, dy / dist) if dist > 1e-6 else (0.0, 0.0)
        return np.array([v * ux - vx, v * uy - vy]) / c.response_time

    @property
    def status(self) -> Status:
        return self._status

    @property
    def info(self) -> dict:
        return {"path_index": self._index, "path_points": len(self.path), "reason": self._reason}
