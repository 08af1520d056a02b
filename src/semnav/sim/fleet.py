"""What a mission runner drives: a fleet of robots in one simulated world, one mission
each, stepped together (issue 19, point 2).

The 2D `semnav.sim.batch.BatchSim` and the 3D `semnav.sim3d.sim.Sim3DFleet` (cars forked
from one `Sim3D`) both satisfy `Fleet`, so that one runner
(`semnav.experiments.runner.run_fleet`) and one judge serve both simulators.

| frame field | shape       | unit    | meaning                                              |
|-------------|-------------|---------|------------------------------------------------------|
| pose        | (N, 3)      | m, rad  | true x, y, yaw, world frame (for the judge; a method sees it only if it declares `uses_true_pose`) |
| velocity    | (N, 2)      | m/s     | world-frame velocity (odometry)                      |
| scan        | (N, n_beams)| m       | the ScanSpec scan; all NaN for a robot not sensed    |
| behaviour   | (N,)        | id      | ground-truth vocabulary id at the robot              |
| collided    | (N,)        | bool    | footprint touched an obstacle, or began to touch a moving agent while closing on it |
| in_hazard   | (N,)        | bool    | footprint (the car: a wheel) over water              |
| safety_scan | (N, n_bins) or None | m | a denser scan for the safety filter, where the simulator gives one |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class FleetFrame:
    """What every robot of a fleet is and senses at one control step (see the table above)."""

    pose: np.ndarray
    velocity: np.ndarray
    scan: np.ndarray
    behaviour: np.ndarray
    collided: np.ndarray
    in_hazard: np.ndarray
    safety_scan: np.ndarray | None = None


@runtime_checkable
class Fleet(Protocol):
    """N robots, one mission each: `start` them at their poses, then `advance` every
    control period. A robot not `moving` (its mission is over) holds still and is not
    stepped; a robot not sensed (`sense` False: its method never reads the scan) may be
    given an all-NaN scan instead of a simulated one."""

    @property
    def dt(self) -> float:
        """Control period (s)."""
        ...

    def start(self, poses: np.ndarray) -> FleetFrame:
        """Place robot i at `poses[i]` (x m, y m, yaw rad), at rest; the first frame."""
        ...

    def advance(self, accel: np.ndarray, moving: np.ndarray, sense: np.ndarray | None = None) -> FleetFrame:
        """Apply the world-frame accelerations `accel` (N, 2) m/s^2 for one period to the
        robots with `moving` (N,) True; the next frame."""
        ...
