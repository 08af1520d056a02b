"""The car's chassis on uneven ground: it rests on its four wheel contact points, so it
pitches and rolls with the terrain and the deck, and the LiDAR mounted on it tilts with it."""

from __future__ import annotations

import math

import numpy as np

from semnav.sim.car import CarConfig, CarState, wheel_points


def chassis_frame(state: CarState, cfg: CarConfig, surface_height) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), rotation (3, 3)) of the chassis resting on its wheels: the origin is
    the centre on the ground plane through the contacts, the rotation's columns the
    body's forward, left and up axes in the world frame. `surface_height(xy (N, 2))`
    gives the ground (or deck) height."""
    w = wheel_points(state, cfg)
    z = surface_height(w)
    front, rear = (z[0] + z[1]) / 2, (z[2] + z[3]) / 2
    left, right = (z[0] + z[2]) / 2, (z[1] + z[3]) / 2
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    fwd = np.array([c * cfg.wheelbase, s * cfg.wheelbase, front - rear])
    fwd /= np.linalg.norm(fwd)
    lat = np.array([-s * cfg.track, c * cfg.track, left - right])
    up = np.cross(fwd, lat)
    up /= np.linalg.norm(up)
    lat = np.cross(up, fwd)
    origin = np.array([state.x, state.y, float(z.mean())])
    return origin, np.column_stack([fwd, lat, up])
