"""The bearing the navigator hands its policy, and the facade guard (paper section III-A:
the policy is conditioned on the bearing between consecutive places).

The plan's bearing joins centroids of a map that may be rotated, skewed or out of date, so
on some steps the scan knows the way better:

- **open way** (`open_way_bearing`): on steps that start on a road or in a junction's core
  (`SteeringConfig.steer_from`), the open beam (one that reads at least `open_range`)
  nearest the plan's bearing, among those within `max_turn` of the direction of travel.
  The road leads to the next landmark, and centroid bearings can point across a road that
  bends on its way there, or back along it, where the policy alone turned round; in a
  junction's core a bearing between two arms (a rotated map) sent the policy down the
  wrong one.
- **along the facade** (`along_wall_bearing`): round a building the plan names a facade,
  not a label. The sense in which its bearings turn round the corner (clockwise or not,
  `semnav.nav.cursor.rounding_senses`) survives every map distortion, so on building steps
  the policy is handed the way along the wall beside the robot in that sense, turned
  toward the wall when farther than `standoff` and away when closer.
- **facade guard** (`facade_guard`): a robot travelling along that wall against the sense
  is turned round, whatever the policy asks (the learned policy follows its momentum more
  than its bearing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError
from semnav.maps.plan import PlanStep
from semnav.nav.geometry import Wall, wrap
from semnav.nav.smoothing import TravelAverage
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import ALONG_BUILDING, AROUND_BUILDING, BEHAVIOURS, IN_INTERSECTION, PAST_BUILDING, ROAD

FACADE_GOALS = (ALONG_BUILDING, AROUND_BUILDING)  # step goals while a robot goes round a building
BUILDING_BEHAVIOURS = (PAST_BUILDING, ALONG_BUILDING, AROUND_BUILDING)


@dataclass(frozen=True)
class SteeringConfig:
    """Where the policy is handed the open way nearest the plan's bearing."""

    open_way: bool = True  # on steered steps, hand the policy the open way nearest the bearing (False: the plan's)
    steer_from: tuple[str, ...] = (ROAD, IN_INTERSECTION)  # steered: the steps that start in these
    open_range: float = 12.0  # m; a beam at least this long sees an open way
    max_turn: float = np.deg2rad(100.0)  # rad; open beams further than this from the direction of travel
    #                        are the way back, never taken
    min_speed: float = 0.15  # m/s; slower (averaged) has no direction of travel to steer from

    def __post_init__(self) -> None:
        unknown = set(self.steer_from) - set(BEHAVIOURS)
        if unknown:
            raise ConfigError(f"SteeringConfig.steer_from names unknown behaviours {sorted(unknown)}")
        if self.open_range <= 0 or not 0 < self.max_turn <= np.pi or self.min_speed < 0:
            raise ConfigError("SteeringConfig needs open_range > 0 m, max_turn in (0, pi] rad and min_speed >= 0 m/s, "
                              f"got {self.open_range}, {self.max_turn}, {self.min_speed}")


@dataclass(frozen=True)
class FacadeConfig:
    """Going round a building to the facade the plan names: the steering along its wall,
    the guard, and the cursor's rules that read which facade the robot is on."""

    steer: bool = True  # on building steps, steer along the wall beside the robot in the plan's sense
    wall_range: float = 6.0  # m; a return this close on a building step is the wall to follow
    standoff: float = 2.0  # m from the wall the steering holds (the middle of a facade's 4 m band)
    gain: float = np.deg2rad(20.0)  # rad per metre off the standoff, turned toward or away from the wall
    guard: bool = True  # a robot travelling along that wall against the sense is turned round ...
    turn_accel: float = 2.0  # m/s^2 ... accelerated at this along the wall, whatever the policy asks
    identify: bool = True  # a facade reached before the plan's corner whose way along matches the bearing
    #                        beyond that corner is the facade beyond it (the robot met the building there)
    backtrack_time: float | None = 15.0  # s a robot that met the building beyond the plan's first facade
    #                        spends going back to it before it goes on from where it is (None: never back)
    rounded_corner: float = np.deg2rad(60.0)  # rad round past the first facade that put the plan's corner behind
    max_rounding: float | None = np.deg2rad(135.0)  # rad round a final building past its first facade
    #                        (one corner: a quarter turn) beyond which the robot stops (None: no rounding rules)
    middle: bool = True  # along a final facade, settling also ends level with the middle of the wall
    #                        the scan shows beside the robot (short facades end in a corner) ...
    middle_min_ahead: float = 3.0  # m ... if at least this much wall is still ahead: closer to its end is
    #                        the end of a facade the cursor reached early, not a middle to stop at

    def __post_init__(self) -> None:
        if self.wall_range <= 0 or self.standoff < 0 or self.gain < 0 or self.turn_accel <= 0:
            raise ConfigError("FacadeConfig needs wall_range > 0 m, standoff >= 0 m, gain >= 0 rad/m and "
                              f"turn_accel > 0 m/s^2, got {self.wall_range}, {self.standoff}, {self.gain}, "
                              f"{self.turn_accel}")
        if self.backtrack_time is not None and self.backtrack_time <= 0:
            raise ConfigError(f"FacadeConfig.backtrack_time must be > 0 s or None, got {self.backtrack_time}")
        if self.max_rounding is not None and not 0 < self.rounded_corner <= self.max_rounding:
            raise ConfigError("FacadeConfig needs 0 < rounded_corner <= max_rounding (rad), got "
                              f"{self.rounded_corner}, {self.max_rounding}")


def open_way_bearing(ranges: np.ndarray, spec: ScanSpec, yaw: float, heading: float, bearing: float,
                     config: SteeringConfig) -> float | None:
    """rad, world frame: the open beam nearest `bearing` among those within `max_turn` of
    `heading` (the direction of travel), or None when no such beam is open."""
    beams = yaw + spec.angles
    open_ahead = (np.abs(wrap(beams - heading)) <= config.max_turn) & (ranges >= config.open_range)
    if not open_ahead.any():
        return None
    candidates = beams[open_ahead]
    return float(wrap(candidates[np.argmax(np.cos(candidates - bearing))]))


def along_wall_bearing(wall: Wall, sense: int, config: FacadeConfig) -> float:
    """rad, world frame: the way along `wall` in `sense`, turned toward the wall by `gain`
    per metre farther than `standoff` and away per metre closer (at most 45 deg)."""
    offset = np.clip(config.gain * (wall.distance - config.standoff), -np.pi / 4, np.pi / 4)
    return float(wrap(wall.direction - sense * (np.pi / 2 - offset)))


class Steering:
    """The bearing handed to the policy on a plan step."""

    def __init__(self, spec: ScanSpec, steering: SteeringConfig, facade: FacadeConfig) -> None:
        self.spec, self.config, self.facade = spec, steering, facade

    def bearing(self, step: PlanStep, sense: int, ranges: np.ndarray, yaw: float, wall: Wall | None,
                travel: TravelAverage) -> tuple[float, float | None]:
        """(bearing rad, wall tangent rad or None) for `step`: along the wall beside the
        robot on building steps the plan rounds in `sense` (0: none), where the tangent is
        the way along it in that sense, for the guard; else the open way nearest the plan's
        bearing on steered steps while the robot travels; else the plan's bearing."""
        bearing = float(step.bearing)
        if self.facade.steer and sense and step.goal in FACADE_GOALS and step.start in BUILDING_BEHAVIOURS:
            if wall is None:
                return bearing, None
            return along_wall_bearing(wall, sense, self.facade), float(wrap(wall.way_along(sense)))
        cfg = self.config
        if not cfg.open_way or step.start not in cfg.steer_from or travel.speed() < cfg.min_speed:
            return bearing, None
        way = open_way_bearing(ranges, self.spec, yaw, travel.heading(), bearing, cfg)
        return (bearing if way is None else way), None


def facade_guard(velocity: np.ndarray, wall_tangent: float, turn_accel: float) -> np.ndarray | None:
    """The command (m/s^2, world frame) that turns round a robot travelling against
    `wall_tangent` (rad, the way along the wall in the plan's sense), or None when it
    travels with it."""
    way = np.array([np.cos(wall_tangent), np.sin(wall_tangent)])
    return turn_accel * way if float(velocity @ way) < 0.0 else None
