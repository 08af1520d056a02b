"""The interface every navigation method implements, so that one mission runner and one
judge serve the semantic navigator and the waypoint baseline alike.

A method is reset with the overhead map it is given (maybe distorted), the plan and the
robot's starting yaw, then asked each control step (10 Hz) for a world-frame
acceleration. Its `status` says whether it thinks it is still going, has arrived or has
given up; the runner stops on done or failed, but success is judged by the simulator's
ground truth, never by the method's claim.

| observation field | shape  | unit  | who may read it                                     |
|-------------------|--------|-------|-----------------------------------------------------|
| scan              | (36,)  | m     | every method (ScanSpec: beam i at i*10 deg CCW)     |
| velocity          | (2,)   | m/s   | every method (world frame, from odometry)           |
| yaw               | ()     | rad   | every method (world frame, compass/odometry)        |
| t                 | ()     | s     | every method (time since the mission started)       |
| pose              | (3,)   | m,rad | only methods with `uses_true_pose = True` (baseline) |
| safety_scan       | (n,)   | m     | every method, where the sensor gives a denser scan for the safety filter (the 3D car: 180 bins of 2 deg), else None |

The runner fills `pose` only for a method that declares `uses_true_pose`, so the semantic
method cannot read its metric position by accident. A method may declare `uses_scan =
False` (the baseline does: it drives the true pose to the map's waypoints); a runner may
then skip simulating its LiDAR and hand it an all-NaN scan (the 3D runner does, because
ray casting is most of a 3D step). Without the attribute a method is taken to read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan


class Status(str, Enum):
    """A method's own view of its mission."""

    RUNNING = "running"
    DONE = "done"  # it believes it is in the plan's final behaviour and has stopped
    FAILED = "failed"  # it gave up (no path on the map, lost the plan, ...)


@dataclass(frozen=True)
class Observation:
    """What a method sees at one control step (see the table in the module docstring)."""

    scan: np.ndarray
    velocity: np.ndarray
    yaw: float
    t: float
    pose: np.ndarray | None = None
    safety_scan: np.ndarray | None = None


@runtime_checkable
class Method(Protocol):
    """A navigation method: `reset` once per mission, then `act` every step."""

    name: str
    uses_true_pose: bool

    def reset(self, overhead_map: OverheadMap, plan: Plan, start_yaw: float) -> None:
        """Start a mission on `overhead_map` (what the commander drew, maybe distorted)
        following `plan`, with the robot facing `start_yaw` (rad, world frame)."""
        ...

    def act(self, observation: Observation) -> np.ndarray:
        """The (2,) world-frame acceleration command (m/s^2) for this step."""
        ...

    @property
    def status(self) -> Status:
        ...

    # Optional: a static `act_batch(methods, observations) -> (N, 2)` on the method's class
    # that gives exactly what calling `act` on each would, batched (the runner uses it when
    # present: the semantic navigator classifies all scans and runs each policy once).

    @property
    def info(self) -> dict:
        """Anything worth recording about the method's state (current subgoal, ...)."""
        ...
