"""`semnav bench lidar`: the grid ray caster against the brute-force reference; `semnav bench pc2scan`:
the vectorised point cloud -> scan against its per-point loop."""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_ranges, reference_pointcloud_to_ranges
from semnav.sensors.raycast import RayCaster, reference_scan
from semnav.sensors.scan import ScanSpec


def _robots_on_roads(world, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = world.bounds
    pts = np.zeros((0, 2))
    while len(pts) < n:
        cand = rng.uniform([xmin, ymin], [xmax, ymax], size=(4 * n, 2))
        pts = np.vstack([pts, cand[world.clearance_ok(cand, 0.3)]])
    return pts[:n], rng.uniform(-np.pi, np.pi, n)


def bench_lidar(quick: bool = False) -> dict:
    from semnav.world.clutter import with_static_clutter
    from semnav.world.towns import make_town

    world = with_static_clutter(make_town("suburban", 0), 60, seed=0)
    spec = ScanSpec()
    robots = 256
    origins, yaws = _robots_on_roads(world, robots, seed=0)
    caster = RayCaster(world.segments, spec, bounds=world.bounds)
    caster.scan(origins, yaws)  # compile
    repeats = 20 if quick else 400
    t0 = time.perf_counter()
    for _ in range(repeats):
        fast = caster.scan(origins, yaws)
    fast_s = (time.perf_counter() - t0) / repeats
    ref_robots = 32 if quick else 128
    t0 = time.perf_counter()
    ref = reference_scan(world.segments, origins[:ref_robots], yaws[:ref_robots], spec)
    ref_s = (time.perf_counter() - t0) / ref_robots * robots
    return {
        "scans_per_s": robots / fast_s,
        "reference_scans_per_s": robots / ref_s,
        "ratio": ref_s / fast_s,
        "max_abs_diff_m": float(np.abs(fast[:ref_robots] - ref).max()),
        "robots": robots,
        "beams": spec.n_beams,
        "segments": int(len(world.segments)),
        "world": "suburban seed 0 + 60 clutter boxes",
        "cpu_count": os.cpu_count(),
    }


def _cloud(n: int, seed: int) -> np.ndarray:
    """A MID360-like cloud: points on walls and ground around the sensor, x, y, z, intensity."""
    rng = np.random.default_rng(seed)
    bearing = rng.uniform(-np.pi, np.pi, n)
    elevation = rng.uniform(np.radians(-7), np.radians(52), n)
    dist = rng.uniform(0.5, 25.0, n)
    xyz = np.column_stack([dist * np.cos(elevation) * np.cos(bearing), dist * np.cos(elevation) * np.sin(bearing),
                           np.clip(dist * np.sin(elevation), -0.6, None)])
    return np.column_stack([xyz, rng.uniform(0, 255, n)]).astype(np.float32)


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _ms_per_call(fn, repeats: int) -> float:
    fn()  # warm-up
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeats)
    return 1e3 * best


def bench_pc2scan(quick: bool = False) -> dict:
    """Milliseconds per 20,000-point cloud, fast path and reference loop in the same run
    (best of three rounds each); checks they agree."""
    points = 2_000 if quick else 20_000
    spec = ScanSpec()
    cfg = PointCloudToScanConfig.for_spec(spec, min_height=-0.3, max_height=1.0)
    cloud = _cloud(points, seed=0)
    fast = pointcloud_to_ranges(cloud, cfg)
    ref = reference_pointcloud_to_ranges(cloud, cfg)
    if not np.allclose(fast, ref, rtol=1e-12, atol=0):
        raise RuntimeError("fast and reference point cloud -> scan disagree")
    fast_ms = _ms_per_call(lambda: pointcloud_to_ranges(cloud, cfg), 20 if quick else 200)
    ref_ms = _ms_per_call(lambda: reference_pointcloud_to_ranges(cloud, cfg), 1 if quick else 3)
    return {
        "bench": "pc2scan",
        "points": points,
        "beams": spec.n_beams,
        "ms_per_cloud": round(fast_ms, 4),
        "reference_ms_per_cloud": round(ref_ms, 3),
        "ratio": round(ref_ms / fast_ms, 1),
        "target_ms": 2.0,
        "meets_target": bool(fast_ms <= 2.0) if not quick else None,
        "machine": f"{_cpu_name()}, {os.cpu_count()} cores, numpy {np.__version__}",
        "quick": quick,
    }
