"""A figure in the shape of the paper's Fig. 1: the true map and the (distorted) map the
methods were given, overlaid, with each method's trajectory, the start, the goal and the
baseline's waypoints."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from semnav.artifacts import atomic_path  # noqa: E402
from semnav.maps.overhead import OverheadMap  # noqa: E402
from semnav.maps.planner import waypoints_for  # noqa: E402
from semnav.experiments.runner import MissionResult  # noqa: E402
from semnav.world.model import World  # noqa: E402
from semnav.world.plot import BEHAVIOUR_COLOURS, draw_world  # noqa: E402

METHOD_COLOURS = {"baseline": "#d62728", "semantic": "#1f77b4"}


def _outline(ax, omap: OverheadMap, segments: Sequence[int], **kw) -> None:
    for sid in segments:
        x, y = omap.segments[sid].geometry.exterior.xy
        ax.plot(x, y, **kw)


def draw_mission(ax, world: World, results: Sequence[MissionResult], margin: float = 25.0) -> None:
    """Draw one mission's results (same mission, one per method) on `ax`."""
    r0 = results[0]
    mission = r0.mission
    draw_world(ax, world, alpha=0.55)
    given = r0.given_map
    true_map = OverheadMap.from_world(world)
    _outline(ax, true_map, mission.route, color="#444444", lw=1.0, ls="--")
    if given is not None and given is not true_map:
        _outline(ax, given, mission.route, color="#ff7f0e", lw=1.6)
        for o in given.obstacles:
            for g in getattr(o.geometry, "geoms", [o.geometry]):
                xy = np.asarray(g.exterior.coords if g.geom_type == "Polygon" else g.coords)
                ax.plot(xy[:, 0], xy[:, 1], color="#ff7f0e", lw=0.6, alpha=0.7)
        wps = waypoints_for(given, list(mission.route), np.asarray(mission.start[:2]))
    else:
        wps = waypoints_for(true_map, list(mission.route), np.asarray(mission.start[:2]))
    ax.plot(wps[:, 0], wps[:, 1], "x", color="#ff7f0e" if given is not None else "#444444", ms=7, mew=2)
    pts = [wps]
    for r in results:
        tr = r.trajectory
        colour = METHOD_COLOURS.get(r.method, "#2ca02c")
        ax.plot(tr[:, 0], tr[:, 1], color=colour, lw=2.0)
        ax.plot(tr[-1, 0], tr[-1, 1], "X" if not r.success else "o", color=colour, ms=9, mec="k")
        pts.append(tr[:, :2])
    ax.plot(*mission.start[:2], "^", color="#2ca02c", ms=11, mec="k")
    ax.plot(*mission.goal, "*", color="#ffd700", ms=16, mec="k")
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def save_mission_figure(world: World, results: Sequence[MissionResult], path: str | Path,
                        title: str | None = None) -> None:
    """Fig. 1 style: true map, the given (distorted) map's route segments and obstacles in
    orange, trajectories per method, start (triangle), goal (star), waypoints (x)."""
    fig, ax = plt.subplots(figsize=(9, 8))
    draw_mission(ax, world, results)
    r0 = results[0]
    outcome = ", ".join(f"{r.method}: {'success' if r.success else r.reason}" for r in results)
    ax.set_title(title or f"{world.name}: {r0.mission.task} mission, map distortion {r0.distortion}\n{outcome}",
                 fontsize=10)
    handles = [Line2D([], [], color="#444444", ls="--", label="route segments, true map"),
               Line2D([], [], color="#ff7f0e", label="route segments and walls, given map"),
               Line2D([], [], color="#ff7f0e", marker="x", ls="", label="baseline waypoints and goal (given map)"),
               Line2D([], [], color="#2ca02c", marker="^", ls="", mec="k", label="start"),
               Line2D([], [], color="#ffd700", marker="*", ls="", mec="k", ms=12, label="goal (true map)")]
    handles += [Line2D([], [], color=METHOD_COLOURS.get(r.method, "#2ca02c"), lw=2, label=f"{r.method} trajectory")
                for r in results]
    handles += [Patch(color=BEHAVIOUR_COLOURS[b], label=b) for b in ("on_bridge", "in_intersection", "along_building",
                                                                       "around_building", "past_building", "road")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png", bbox_inches="tight")
    plt.close(fig)
