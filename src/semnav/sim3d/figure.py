"""Figure: a 3D scene around the car, its LiDAR point cloud, and the scan made from it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely

from semnav.sensors.cloud import height_above_ground
from semnav.sim3d.lidar import AGENT_KIND
from semnav.sim3d.scene import FACE_KIND_ID, FACE_KINDS, crop_scene
from semnav.sim3d.sim import Sim3D, Sim3DConfig
from semnav.sim.car import footprint

KIND_COLOURS = {"ground": "#b9c7a3", "water": "#4f86c6", "deck": "#555555", "building": "#c9a27e",
                "railing": "#5a3d2b", "fence": "#7a6a53", "clutter": "#d95f02", "agent": "#e7298a"}


def bridge_approach_pose(sim: Sim3D, back: float = 8.0) -> tuple[float, float, float]:
    """(x, y, yaw) on the road `back` m before the first deck, facing along it."""
    deck = sim.scene.decks[0]
    p = deck.start - deck.axis * back
    return float(p[0]), float(p[1]), math.atan2(deck.axis[1], deck.axis[0])


def save_scene_figure(path: str | Path, town: str = "rural", seed: int = 0, radius: float = 28.0,
                      cfg: Sim3DConfig = Sim3DConfig()) -> Path:
    """Three panels: the mesh around the car (coloured by kind) with the car; the point
    cloud in the sensor frame, in-band points marked; and the 36-beam scan beside the
    in-band points seen from above."""
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from semnav.world.towns import make_town

    world = make_town(town, seed)
    sim = Sim3D(world, cfg)
    x, y, yaw = bridge_approach_pose(sim)
    step = sim.reset(x, y, yaw)
    local = crop_scene(sim.scene, np.array([x, y]), radius)

    fig = plt.figure(figsize=(17, 5.8))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    # Matplotlib does not clip 3D polygons at the axes: keep whole faces inside the view
    # box, and redraw the water (a few huge triangles) cut to the box.
    tri = local.vertices[local.faces].astype(float)
    inside = np.all(np.abs(tri[:, :, :2] - (x, y)) <= radius, axis=(1, 2)) & (local.face_kind != FACE_KIND_ID["water"])
    tri, kinds_shown = list(tri[inside]), list(local.face_kind[inside])
    view = shapely.box(x - radius, y - radius, x + radius, y + radius)
    for river, level in sim.scene.waters:
        for t in shapely.get_parts(shapely.constrained_delaunay_triangles(river.intersection(view))):
            tri.append(np.column_stack([np.asarray(t.exterior.coords)[:3], np.full(3, level)]))
            kinds_shown.append(FACE_KIND_ID["water"])
    colours = [KIND_COLOURS[FACE_KINDS[k]] for k in kinds_shown]
    corners = footprint(step.state, cfg.car)
    z0 = sim.scene.surface_height(corners)
    lo, hi = z0 + cfg.car.ground_clearance, z0 + cfg.car.height
    car = [np.column_stack([corners, hi])] + [np.array([[*corners[i], lo[i]], [*corners[j], lo[j]],
                                                        [*corners[j], hi[j]], [*corners[i], hi[i]]])
                                               for i, j in ((0, 1), (1, 2), (2, 3), (3, 0))]
    # One collection, so that matplotlib depth-sorts every face against every other.
    ax.add_collection3d(Poly3DCollection(tri + car, facecolors=colours + ["#1b9e77"] * len(car),
                                         edgecolors="none", alpha=0.9))
    ax.set_xlim(x - radius, x + radius)
    ax.set_ylim(y - radius, y + radius)
    ax.set_zlim(-6.0, 12.0)
    ax.set_box_aspect((1, 1, 0.5))
    ax.view_init(elev=45, azim=math.degrees(yaw) - 150)
    ax.set_title(f"{town} (seed {seed}): 3D scene near a bridge\n(car in green; deck over water)")
    for k in ("building", "railing", "fence", "deck", "water", "ground"):
        ax.plot([], [], "s", color=KIND_COLOURS[k], label=k)
    ax.legend(loc="upper left", fontsize=7)

    pts, kinds = step.cloud.points, step.cloud.kinds
    conv = cfg.lidar.scan_conversion(cfg.spec)
    planar = np.hypot(pts[:, 0], pts[:, 1])
    height = pts[:, 2] if conv.ground is None else height_above_ground(pts, conv.ground)
    band = (height >= conv.min_height) & (height <= conv.max_height) & (planar <= cfg.spec.range_max)
    ax2 = fig.add_subplot(1, 3, 2, projection="3d")
    far = planar <= 25
    sc = ax2.scatter(pts[far & ~band, 0], pts[far & ~band, 1], pts[far & ~band, 2], c=pts[far & ~band, 2],
                     cmap="viridis", s=0.6, vmin=-4, vmax=3)
    ax2.scatter(pts[band, 0], pts[band, 1], pts[band, 2], c="red", s=1.2, label="in height band")
    ax2.set_box_aspect((1, 1, 0.35))
    ax2.view_init(elev=28, azim=-140)
    ax2.set_xlabel("x forward (m)")
    ax2.set_ylabel("y left (m)")
    ax2.set_zlabel("z (m)")
    fig.colorbar(sc, ax=ax2, shrink=0.55, label="height in sensor frame (m)")
    ax2.legend(loc="upper left", fontsize=7)
    ax2.set_title(f"{cfg.lidar.pattern} point cloud, sensor frame ({len(pts)} returns)\n"
                  f"band {cfg.lidar.band[0]:g}-{cfg.lidar.band[1]:g} m above ground in red")

    ax3 = fig.add_subplot(1, 3, 3)
    ax3.scatter(pts[band, 0], pts[band, 1], s=1.0, c="red", label="in-band points")
    angles = cfg.spec.angles
    r = step.scan
    for a, rr in zip(angles, r):
        ax3.plot([0, rr * math.cos(a)], [0, rr * math.sin(a)], color="#377eb8", lw=0.8)
    ax3.plot(r * np.cos(angles), r * np.sin(angles), "o", color="#377eb8", ms=3, label="36-beam scan")
    hit_agent = (kinds == AGENT_KIND).any()
    ax3.add_patch(plt.Rectangle((-cfg.car.length / 2, -cfg.car.width / 2), cfg.car.length, cfg.car.width,
                                color="#1b9e77", alpha=0.8))
    ax3.set_aspect("equal")
    lim = cfg.spec.range_max + 1
    ax3.set_xlim(-lim, lim)
    ax3.set_ylim(-lim, lim)
    ax3.set_xlabel("x forward (m)")
    ax3.set_ylabel("y left (m)")
    ax3.legend(loc="lower left", fontsize=7)
    ax3.set_title("scan by pointcloud_to_laserscan semantics (body frame)" + (" + agents" if hit_agent else ""))
    fig.text(0.01, 0.01, f"semnav sim3d figure --town {town} --seed {seed}; deck rises "
             f"{sim.scene.decks[0].z_end - sim.scene.decks[0].z_start:+.2f} m end to end, camber "
             f"{sim.scene.decks[0].camber:.2f} m; faces {len(sim.scene.faces)}", fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path



