"""The car's chassis on uneven ground: it rests on its four wheel contact points, so it
pitches and rolls with the terrain and the deck, and the LiDAR mounted on it tilts with it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from semnav.sim.car import CarConfig, CarState


def chassis_frames(states: Sequence[CarState], cfg: CarConfig, surface_height) -> tuple[np.ndarray, np.ndarray]:
    """(origins (N, 3), rotations (N, 3, 3)) of N chassis resting on their wheels: each
    origin is the centre on the ground plane through the contacts, each rotation's columns
    the body's forward, left and up axes in the world frame. `surface_height(xy (M, 2))`
    gives the ground (or deck) height; it is called once for all the cars' wheels."""
    pose = np.array([(s.x, s.y, s.yaw) for s in states], np.float64).reshape(-1, 3)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    f = np.column_stack([c, s]) * (cfg.wheelbase / 2)
    left = np.column_stack([-s, c]) * (cfg.track / 2)
    p = pose[:, :2]
    # Wheels front-left, front-right, rear-left, rear-right (as `semnav.sim.car.wheel_points`).
    wheels = np.stack([p + f + left, p + f - left, p - f + left, p - f - left], axis=1)
    z = np.asarray(surface_height(wheels.reshape(-1, 2)), np.float64).reshape(-1, 4)
    front, rear = (z[:, 0] + z[:, 1]) / 2, (z[:, 2] + z[:, 3]) / 2
    left_z, right_z = (z[:, 0] + z[:, 2]) / 2, (z[:, 1] + z[:, 3]) / 2
    fwd = np.column_stack([c * cfg.wheelbase, s * cfg.wheelbase, front - rear])
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    lat = np.column_stack([-s * cfg.track, c * cfg.track, left_z - right_z])
    up = np.cross(fwd, lat)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    lat = np.cross(up, fwd)
    origins = np.column_stack([p, z.mean(axis=1)])
    return origins, np.stack([fwd, lat, up], axis=2)


def chassis_frame(state: CarState, cfg: CarConfig, surface_height) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), rotation (3, 3)) of one chassis (see `chassis_frames`)."""
    origins, rotations = chassis_frames([state], cfg, surface_height)
    return origins[0], rotations[0]
