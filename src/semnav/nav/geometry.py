"""What a scan shows the navigator, beyond its behaviour label: the wall beside the robot,
the open directions around it and whether it is level with a facade's middle.

Every function takes contracted ranges (semnav.sensors.scan.ScanSpec.contract: finite, in
[0, range_max]) in the body frame of ScanSpec, beam i at `spec.angles[i]`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.sensors.scan import ScanSpec


def wrap(angle):
    """Angles (rad) wrapped into (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(angle)))


def nearest_wall(ranges: np.ndarray, spec: ScanSpec, max_range: float) -> tuple[int, float] | None:
    """(beam, range m) of the nearest return closer than `max_range` (m), or None: beside a
    straight wall, the foot of the perpendicular to it."""
    hit = ranges < min(max_range, 0.99 * spec.range_max)
    if not hit.any():
        return None
    k = int(np.flatnonzero(hit)[np.argmin(ranges[hit])])
    return k, float(ranges[k])


@dataclass(frozen=True)
class Wall:
    """The nearest wall beside the robot, in the world frame."""

    direction: float  # rad, from the robot to the wall's nearest point (the foot of the perpendicular)
    distance: float  # m

    def way_along(self, sense: int) -> float:
        """rad: the way along the wall in `sense` (+1 counter-clockwise round the building,
        the building on the robot's left; -1 clockwise)."""
        return self.direction - sense * np.pi / 2


def wall_beside(ranges: np.ndarray, spec: ScanSpec, yaw: float, max_range: float) -> Wall | None:
    """The nearest wall within `max_range` (m) of a robot at `yaw` (rad), or None."""
    wall = nearest_wall(ranges, spec, max_range)
    return None if wall is None else Wall(yaw + spec.angles[wall[0]], wall[1])


def open_directions(open_beams: np.ndarray, min_beams: int = 2) -> int:
    """How many separate directions a scan sees open: the circular runs of at least
    `min_beams` True in a (n_beams,) mask of long returns (a single beam is a glimpse
    through a gap in a fence). Inside a fenced road 2 (ahead and behind), at a T junction
    3, at a crossroads 4; also 2 at a road's bend."""
    open_beams = np.asarray(open_beams, dtype=bool)
    if open_beams.all():
        return 1
    starts = np.flatnonzero(open_beams & ~np.roll(open_beams, 1))
    if len(starts) == 0:
        return 0
    closed = np.flatnonzero(~open_beams)
    ends = closed[np.searchsorted(closed, starts) % len(closed)]  # first closed beam after each start
    return int(np.sum((ends - starts) % len(open_beams) >= min_beams))


def past_facade_middle(scan: np.ndarray, spec: ScanSpec, max_offset: float = 6.0, band: float = 0.75,
                       min_extent: float = 4.0, min_ahead: float = 3.0) -> bool:
    """True when the robot is level with or past the middle of the wall beside it. The
    nearest return within 60 deg of either side (and `max_offset` m) is the foot of the
    perpendicular to a straight wall, whatever the robot's heading; the returns within
    `band` (m) of the line through it, perpendicular to that beam, are the wall. Past the
    middle: they reach no further ahead along it than behind. False when no wall at
    least `min_extent` (m) long is beside the robot (a corner's point is none), and when
    the wall ends less than `min_ahead` (m) ahead: a robot that close to a corner is at
    the end of a facade (the plan's cursor ran ahead on a flicker), not at the middle of
    one."""
    ranges = spec.sanitize(scan)
    angles = wrap(spec.angles)
    hit = ranges < 0.99 * spec.range_max
    side = hit & (np.abs(np.abs(angles) - np.pi / 2) <= np.deg2rad(60.0)) & (ranges <= max_offset)
    if not side.any():
        return False
    foot = int(np.flatnonzero(side)[np.argmin(ranges[side])])
    normal = np.array([np.cos(angles[foot]), np.sin(angles[foot])])
    along = np.array([normal[1], -normal[0]]) * np.sign(normal[1])  # the wall's direction, forward-pointing
    points = ranges[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    wall = hit & (np.abs(points @ normal - ranges[foot]) <= band)
    s = points[wall] @ along
    if s.max() - s.min() < min_extent or s.max() < min_ahead:
        return False  # no wall, or one that ends beside the robot: not where to stop
    return float(s.max()) <= float(-s.min())
