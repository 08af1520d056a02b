"""Collisions judged in 3D (issue 8, part 3): the car's body, an oriented box resting on
its wheels, against the scene's obstacle triangles (buildings, railings, fences, clutter;
never the ground, deck or water surface it drives on), against moving agents, and its
wheels against water.

Box-triangle overlap is the separating axis test of Akenine-Moller ("Fast 3D
triangle-box overlap testing", 2001): 13 axes (3 box faces, the triangle's normal, 9
edge cross products), vectorised over candidate triangles found with an STRtree of the
triangles' plan-view bounding boxes. The test finds surfaces crossing the box; a body
fully inside a building's walls is not reported, which cannot happen to a car that
moves at most 0.25 m per 10 Hz step and is stopped at the wall.

Moving agents are vertical cylinders standing on the same ground as the car and taller
than its ground clearance, so the footprint rectangle against each disk is the exact 3D
test there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

from semnav.sim3d.scene import Scene3D
from semnav.sim.car import CarConfig, CarState, footprint, wheel_points
from semnav.sim3d.chassis import chassis_frame
from semnav.world.clutter import closing_on


def box_triangle_overlap(center: np.ndarray, axes: np.ndarray, half: np.ndarray,
                         triangles: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """(T,) True where each triangle (T, 3, 3) overlaps the oriented box with `center`
    (3,), unit axes as the columns of `axes` (3, 3) and half extents `half` (3,)."""
    if len(triangles) == 0:
        return np.zeros(0, dtype=bool)
    p = (np.asarray(triangles, np.float64) - center) @ axes  # (T, 3 vertices, 3) in the box frame
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)  # (T, 3 edges, 3)
    t = len(p)
    box_axes = np.broadcast_to(np.eye(3), (t, 3, 3))
    normal = np.cross(e[:, 0], e[:, 1])[:, None]
    cross = np.cross(np.eye(3)[None, :, None, :], e[:, None, :, :]).reshape(t, 9, 3)
    test = np.concatenate([box_axes, normal, cross], axis=1)  # (T, 13, 3)
    proj = np.einsum("tkc,tvc->tkv", test, p)
    radius = np.abs(test) @ half
    separated = (proj.min(axis=2) > radius + eps) | (proj.max(axis=2) < -radius - eps)
    return ~separated.any(axis=1)


def reference_box_triangle_overlap(center, axes, half, triangle, samples: int = 40) -> bool:
    """Plain check for tests: does any point sampled on the triangle (barycentric grid)
    lie inside the box? Misses only grazing contacts thinner than the sampling step."""
    tri = np.asarray(triangle, np.float64)
    u, v = np.meshgrid(np.linspace(0, 1, samples), np.linspace(0, 1, samples))
    keep = u + v <= 1
    pts = tri[0] + u[keep, None] * (tri[1] - tri[0]) + v[keep, None] * (tri[2] - tri[0])
    local = (pts - center) @ axes
    return bool(np.any(np.all(np.abs(local) <= half, axis=1)))


class CollisionChecker:
    """Collisions of one car with one scene."""

    def __init__(self, scene: Scene3D, car: CarConfig) -> None:
        self.scene = scene
        self.car = car
        ids = scene.obstacle_faces
        self.triangles = scene.triangles[ids]
        lo = self.triangles[:, :, :2].min(axis=1)
        hi = self.triangles[:, :, :2].max(axis=1)
        self.tree = shapely.STRtree(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        self.kinds = scene.face_kind[ids]

    def body_box(self, state: CarState, frame: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre, axes, half extents) of the car body resting on its wheels; `frame`: the
        chassis frame of `state` if already known (`semnav.sim3d.chassis.chassis_frames`)."""
        origin, rot = frame if frame is not None else chassis_frame(state, self.car, self.scene.surface_height)
        zc = (self.car.ground_clearance + self.car.height) / 2
        half = np.array([self.car.length / 2, self.car.width / 2, (self.car.height - self.car.ground_clearance) / 2])
        return origin + rot[:, 2] * zc, rot, half

    def obstacle_hits(self, state: CarState, frame: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Indices (into the scene's obstacle faces) of the triangles the body overlaps
        (`frame`: as in `body_box`)."""
        center, axes, half = self.body_box(state, frame)
        corners = footprint(state, self.car)
        cand = self.tree.query(shapely.Polygon(corners))
        if len(cand) == 0:
            return cand
        return cand[box_triangle_overlap(center, axes, half, self.triangles[cand])]

    def obstacle_contacts(self, states: Sequence[CarState], frames: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """(N,) True where car i's body overlaps an obstacle triangle, i.e.
        `obstacle_hits(states[i], (origins[i], rotations[i])).size > 0`, with `frames` the
        cars' chassis frames (origins (N, 3), rotations (N, 3, 3)): every footprint in one
        STRtree query, so that a fleet pays one call instead of one per car."""
        origins, rotations = frames
        out = np.zeros(len(states), dtype=bool)
        if not len(states):
            return out
        car, cand = self.tree.query(shapely.polygons(np.array([footprint(s, self.car) for s in states])))
        for i in np.unique(car):
            center, axes, half = self.body_box(states[i], (origins[i], rotations[i]))
            out[i] = box_triangle_overlap(center, axes, half, self.triangles[cand[car == i]]).any()
        return out

    def agent_contacts(self, state: CarState, disks: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """((K,) whether the footprint touches each agent disk (K, 3: x, y, radius), (K,)
        whether the car closes on it: `semnav.world.clutter.closing_on`)."""
        if disks is None or len(disks) == 0:
            return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
        c, s = np.cos(state.yaw), np.sin(state.yaw)
        d = disks[:, :2] - (state.x, state.y)
        local = np.column_stack([d @ (c, s), d @ (-s, c)])
        half = np.array([self.car.length / 2, self.car.width / 2])
        nearest = np.clip(local, -half, half)
        touching = np.linalg.norm(local - nearest, axis=1) < disks[:, 2]
        return touching, closing_on(state.velocity(self.car)[None, :], d[None])[0]

    def hits_agents(self, state: CarState, disks: np.ndarray | None) -> bool:
        """Does the footprint touch an agent disk (K, 3: x, y, radius) that the car closes on?"""
        touching, closing = self.agent_contacts(state, disks)
        return bool(np.any(touching & closing))

    def in_water(self, state: CarState) -> bool:
        """Is any wheel over water (a hazard, not a deck)?"""
        return bool(self.scene.world.in_hazard(wheel_points(state, self.car)).any())

    def in_water_many(self, states: Sequence[CarState]) -> np.ndarray:
        """(N,) `in_water` of many cars, their wheels tested in one call."""
        if not len(states):
            return np.zeros(0, dtype=bool)
        wheels = np.concatenate([wheel_points(s, self.car) for s in states])
        return self.scene.world.in_hazard(wheels).reshape(len(states), -1).any(axis=1)
