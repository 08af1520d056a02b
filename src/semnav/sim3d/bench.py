"""`semnav bench lidar3d`: 3D LiDAR ray casting speed, Embree against plain references
measured in the same run; `semnav bench sim3d`: many cars stepped together against the
same cars stepped one by one.

- small scene (the faces within 12 m of a point on a road): Embree against the numpy
  brute-force Moller-Trumbore caster, same rays, with their largest disagreement;
- full town: Embree rays/s with the HDL-32E-like pattern at its real 0.2 degree
  resolution, and Open3D's RaycastingScene on the same rays when open3d is installed;
- end to end: 3D simulator steps/s (ray cast, agents, scan, collisions, labels).
"""

from __future__ import annotations

import importlib.util
import os
import platform
import time

import numpy as np

from semnav.sim3d.lidar import BruteForceCaster, EmbreeCaster, LidarConfig, Open3DCaster, directions
from semnav.sim3d.scene import build_scene, crop_scene
from semnav.world.towns import make_town


def _rate(fn, n_rays: int, repeat: int) -> float:
    fn()  # warm up (Embree builds its BVH lazily on the first query)
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return n_rays * repeat / (time.perf_counter() - t0)


def bench_lidar3d(quick: bool = False) -> dict:
    """Points (rays) per second of the 3D LiDAR casters; see the module docstring."""
    world = make_town("rural", 0)
    scene = build_scene(world)
    route = world.routes[0]
    xy = np.asarray(route.interpolate(0.5, normalized=True).coords[0])
    z = float(scene.surface_height(xy[None])[0]) + 1.7
    origin = np.array([xy[0], xy[1], z])

    small = crop_scene(scene, xy, 12.0)
    dirs_small = directions(LidarConfig(h_resolution=2.0 if quick else 1.0))
    o_small = np.broadcast_to(origin, dirs_small.shape)
    embree_small, brute = EmbreeCaster(small), BruteForceCaster(small)
    t_e, f_e = embree_small.cast(o_small, dirs_small)
    t_b, f_b = brute.cast(o_small, dirs_small)
    both = np.isfinite(t_e) & np.isfinite(t_b)
    rate_small_e = _rate(lambda: embree_small.cast(o_small, dirs_small), len(dirs_small), 3 if quick else 10)
    rate_small_b = _rate(lambda: brute.cast(o_small, dirs_small), len(dirs_small), 1)

    full_cfg = LidarConfig(h_resolution=0.2)
    dirs = directions(full_cfg)
    o = np.broadcast_to(origin, dirs.shape)
    t0 = time.perf_counter()
    embree = EmbreeCaster(scene)
    embree.cast(o[:1], dirs[:1])
    build_embree = time.perf_counter() - t0
    rate_full_e = _rate(lambda: embree.cast(o, dirs), len(dirs), 2 if quick else 10)
    out = {
        "machine": f"{platform.machine()} {os.cpu_count()} cpus",
        "scene_faces": int(len(scene.faces)),
        "small_scene_faces": int(len(small.faces)),
        "small_rays": int(len(dirs_small)),
        "small_embree_rays_per_s": round(rate_small_e),
        "small_bruteforce_rays_per_s": round(rate_small_b),
        "small_speedup_embree_vs_bruteforce": round(rate_small_e / rate_small_b, 1),
        "small_hit_agreement": float(np.mean(np.isfinite(t_e) == np.isfinite(t_b))),
        "small_max_range_diff_m": float(np.abs(t_e[both] - t_b[both]).max()) if both.any() else 0.0,
        "full_rays_per_frame_hdl32_0.2deg": int(len(dirs)),
        "full_embree_rays_per_s": round(rate_full_e),
        "full_embree_build_s": round(build_embree, 4),
    }
    if importlib.util.find_spec("open3d") is not None:
        try:
            t0 = time.perf_counter()
            o3d_caster = Open3DCaster(scene)
            o3d_caster.cast(o[:1], dirs[:1])
            out["full_open3d_build_s"] = round(time.perf_counter() - t0, 4)
            rate_o3d = _rate(lambda: o3d_caster.cast(o, dirs), len(dirs), 2 if quick else 10)
            out["full_open3d_rays_per_s"] = round(rate_o3d)
            out["full_ratio_embree_vs_open3d"] = round(rate_full_e / rate_o3d, 2)
        except Exception as e:  # an Open3D wheel without its system libraries (libusb) imports badly
            out["full_open3d_error"] = f"{type(e).__name__}: {e}"

    from semnav.sim3d.sim import Sim3D

    sim = Sim3D(world)
    sim.reset(xy[0], xy[1], 0.0)
    steps = 20 if quick else 100
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(np.array([0.5, 0.0]))
    out["sim3d_steps_per_s"] = round(steps / (time.perf_counter() - t0), 1)
    out["sim3d_rays_per_step"] = int(len(directions(sim.cfg.lidar)))
    return out


def bench_sim3d(quick: bool = False) -> dict:
    """Car-steps/s of the 3D simulator for 1, 16 and 64 cars in the rural town (32-channel
    LiDAR, 11,520 rays per car and step): `step_many` (every car's rays in one Embree call,
    clouds converted in one pass) against `Sim3D.step` car by car, the same cars from the
    same starts in the same run, with the largest scan difference between the two; and
    `step_many` casting only the rays that can reach the scan (`scan_rays_only`, what the
    transfer runs: the same scans, bit for bit without noise; with noise, its own draws)."""
    from dataclasses import replace

    from semnav.sim3d.sim import Sim3D, Sim3DConfig, step_many

    world = make_town("rural", 0)
    base = Sim3D(world)
    lean = Sim3D(world, Sim3DConfig(lidar=replace(base.cfg.lidar, scan_rays_only=True)), scene=base.scene)
    starts = []
    for route in world.routes:  # spread along the roads, heading along them
        for f in np.linspace(0.05, 0.95, 8):
            a, b = (np.asarray(route.interpolate(f + d, normalized=True).coords[0]) for d in (0.0, 0.01))
            starts.append((a[0], a[1], float(np.arctan2(*(b - a)[::-1]))))
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cpus", "world": "rural seed 0",
           "rays_per_car_step": int(len(directions(base.cfg.lidar))), "cars": {}}
    for n in (1, 16, 64):
        steps = 2 if quick else max(5, 320 // n)
        accel = np.tile([0.5, 0.1], (n, 1))
        rates, scans = {}, {}
        for mode in ("batched", "one_by_one", "scan_rays"):
            sims = [(lean if mode == "scan_rays" else base).fork(i) for i in range(n)]
            for s, p in zip(sims, starts[:n] if n <= len(starts) else starts * (n // len(starts) + 1)):
                s.reset(*p)
            t0 = time.perf_counter()
            for _ in range(steps):
                got = [s.step(a) for s, a in zip(sims, accel)] if mode == "one_by_one" else step_many(sims, accel)
            rates[mode] = n * steps / (time.perf_counter() - t0)
            scans[mode] = np.stack([g.scan for g in got])
        out["cars"][str(n)] = {"steps": steps, "batched_car_steps_per_s": round(rates["batched"], 1),
                               "one_by_one_car_steps_per_s": round(rates["one_by_one"], 1),
                               "ratio": round(rates["batched"] / rates["one_by_one"], 2),
                               "scan_rays_car_steps_per_s": round(rates["scan_rays"], 1),
                               "scan_rays_ratio": round(rates["scan_rays"] / rates["one_by_one"], 2),
                               "max_scan_diff_m": float(np.abs(scans["batched"] - scans["one_by_one"]).max())}
    return out
