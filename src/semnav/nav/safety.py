"""A LiDAR braking-distance safety filter: a discrete-time control barrier function on
each beam, applied to the acceleration a policy asks for.

For beam i, pointing along the world-frame unit vector d_i with range r_i, the clearance
is c_i = r_i - e_i - margin, e_i being the footprint's extent along the beam: the radius
of a disk robot, or min(L / |cos a_i|, W / |sin a_i|) for a box of half-length L and
half-width W (a car), a_i the beam's angle from forward. Moving towards that return at speed v . d_i, the robot
can still stop before it if

    h_i(v) = c_i - max(0, v . d_i)^2 / (2 b) >= 0,

b being the deceleration it can count on. h_i >= 0 is the velocity half-space
v . d_i <= u_i = sqrt(2 b max(c_i, 0)). The filter takes the velocity the command
would reach at the next step, v' = v + a dt, projects it onto the beams' half-spaces
(the most violated first, a few passes: each pass is one exact projection), and returns
the acceleration that reaches the projected v'. Commands that keep every h_i >= 0 pass
unchanged, so the learned policy keeps control wherever it is safe.

The learned policy's own barrier (DGPPO's constraint value) is trained for the states its
training visited; this filter is the last word in the ones it did not (a behaviour read
wrongly, a plan step out of its training distribution). It sees only the scan, the yaw
and the velocity, like the rest of the navigator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.sensors.scan import ScanSpec


@dataclass(frozen=True)
class SafetyConfig:
    """The robot and margins the braking filter assumes."""

    radius: float = 0.3  # m, the robot's disk (RobotConfig.radius) ...
    box: tuple[float, float] | None = None  # m, ... or a box footprint: (half-length, half-width)
    margin: float = 0.2  # m kept between the disk and any return
    decel: float = 1.5  # m/s^2 counted on for braking (below the 2 m/s^2 per-axis limit)
    accel_max: float = 2.0  # m/s^2 per axis, the robot's clip
    passes: int = 3  # projections onto the most violated beam's half-space
    dt: float = 0.1  # s, control period


def safe_accelerations(scans: np.ndarray, yaw: np.ndarray, velocity: np.ndarray, accel: np.ndarray,
                       spec: ScanSpec, cfg: SafetyConfig = SafetyConfig()) -> np.ndarray:
    """(N, 2) accelerations closest (beam by beam) to `accel` that keep every beam's
    braking barrier non-negative at the next step. `scans` (N, n_beams) sanitised ranges
    in metres, `yaw` (N,) rad, `velocity` and `accel` (N, 2) world frame."""
    scans = np.asarray(scans, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    angles = yaw[:, None] + spec.angles[None, :]
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (N, B, 2)
    clearance = spec.sanitize(scans) - footprint_extent(spec.angles, cfg)[None, :] - cfg.margin
    limit = np.sqrt(2.0 * cfg.decel * np.maximum(clearance, 0.0))  # (N, B) m/s towards each return
    target = velocity + accel * cfg.dt
    rows = np.arange(len(target))
    changed = np.zeros(len(target), dtype=bool)
    for _ in range(cfg.passes):
        excess = np.einsum("nbk,nk->nb", directions, target) - limit
        worst = np.argmax(excess, axis=1)
        over = np.maximum(excess[rows, worst], 0.0)
        target -= over[:, None] * directions[rows, worst]
        changed |= over > 0
    filtered = np.clip((target - velocity) / cfg.dt, -cfg.accel_max, cfg.accel_max)
    return np.where(changed[:, None], filtered, accel)


def footprint_extent(angles: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """Distance (m) from the robot's centre to the edge of its footprint along each body-frame
    angle: the disk's radius, or where the ray leaves the box."""
    if cfg.box is None:
        return np.full(len(angles), cfg.radius)
    half_length, half_width = cfg.box
    with np.errstate(divide="ignore"):
        return np.minimum(half_length / np.abs(np.cos(angles)), half_width / np.abs(np.sin(angles)))
