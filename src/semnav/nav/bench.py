"""`semnav bench safety`: the vectorised LiDAR braking filter against a per-robot,
per-beam loop of the same projections."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from semnav.nav.safety import SafetyConfig, footprint_extent, safe_accelerations
from semnav.sensors.scan import ScanSpec


def reference_safe_acceleration(scan: np.ndarray, yaw: float, velocity: np.ndarray, accel: np.ndarray,
                                spec: ScanSpec, cfg: SafetyConfig) -> np.ndarray:
    """One robot, written out beam by beam: the plain form of `safe_accelerations`."""
    extent = footprint_extent(spec.angles, cfg)
    ranges = spec.sanitize(np.asarray(scan, dtype=np.float64))
    target = [velocity[0] + accel[0] * cfg.dt, velocity[1] + accel[1] * cfg.dt]
    changed = False
    for _ in range(cfg.passes):
        worst, worst_excess, worst_dir = -1, -math.inf, (0.0, 0.0)
        for i in range(spec.n_beams):
            angle = yaw + spec.angles[i]
            d = (math.cos(angle), math.sin(angle))
            limit = math.sqrt(2.0 * cfg.decel * max(ranges[i] - extent[i] - cfg.margin, 0.0))
            excess = d[0] * target[0] + d[1] * target[1] - limit
            if excess > worst_excess:
                worst, worst_excess, worst_dir = i, excess, d
        if worst_excess > 0.0:
            target = [target[0] - worst_excess * worst_dir[0], target[1] - worst_excess * worst_dir[1]]
            changed = True
    if not changed:
        return np.asarray(accel, dtype=np.float64)
    return np.clip([(target[0] - velocity[0]) / cfg.dt, (target[1] - velocity[1]) / cfg.dt],
                   -cfg.accel_max, cfg.accel_max)


def bench_safety(quick: bool = False) -> dict:
    from semnav.sensors.bench import _robots_on_roads
    from semnav.sim.batch import BatchSim
    from semnav.world.clutter import with_static_clutter
    from semnav.world.towns import make_town

    world = with_static_clutter(make_town("suburban", 0), 60, seed=0)
    spec, cfg = ScanSpec(), SafetyConfig()
    robots = 64
    pos, yaw = _robots_on_roads(world, robots, seed=1)
    scans = BatchSim([world], np.zeros(robots, dtype=np.int64)).reset(pos, yaw).scan
    rng = np.random.default_rng(0)
    velocity = rng.uniform(-2.0, 2.0, (robots, 2))
    accel = rng.uniform(-2.0, 2.0, (robots, 2))
    repeats = 20 if quick else 500
    t0 = time.perf_counter()
    for _ in range(repeats):
        fast = safe_accelerations(scans, yaw, velocity, accel, spec, cfg)
    fast_s = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    ref = np.stack([reference_safe_acceleration(scans[k], yaw[k], velocity[k], accel[k], spec, cfg)
                    for k in range(robots)])
    ref_s = time.perf_counter() - t0
    return {
        "robots_per_s": robots / fast_s,
        "reference_robots_per_s": robots / ref_s,
        "ratio": ref_s / fast_s,
        "us_per_step_64_robots": fast_s * 1e6,
        "max_abs_diff_m_s2": float(np.abs(fast - ref).max()),
        "filtered_share": float(np.mean(np.any(fast != accel, axis=1))),
        "robots": robots,
        "beams": spec.n_beams,
        "world": "suburban seed 0 + 60 clutter boxes, random velocities and commands",
        "cpu_count": os.cpu_count(),
    }
