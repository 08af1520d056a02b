"""Drawing an overhead map: segments coloured by behaviour, centroids G_i, walls, water."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from shapely.plotting import plot_polygon  # noqa: E402

from semnav.artifacts import atomic_path  # noqa: E402
from semnav.maps.overhead import OverheadMap  # noqa: E402
from semnav.world.plot import BEHAVIOUR_COLOURS, _KIND_COLOUR, behaviour_legend, draw_obstacle  # noqa: E402


def draw_map(ax, omap: OverheadMap, centroids: bool = True, alpha: float = 1.0) -> None:
    for s in omap.segments:
        colour = _KIND_COLOUR.get(s.kind) or BEHAVIOUR_COLOURS[s.behaviour()]
        plot_polygon(s.geometry, ax=ax, add_points=False, facecolor=colour, edgecolor="white", lw=0.4, alpha=alpha)
        if centroids:
            ax.plot(*s.centroid, ".", color="k", ms=2)
    for w in omap.water:
        plot_polygon(w, ax=ax, add_points=False, facecolor="#4a90d9", edgecolor="none", alpha=0.85 * alpha)
    for o in omap.obstacles:
        draw_obstacle(ax, o.geometry, alpha=alpha)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")


def save_map_figure(omap: OverheadMap, path: str | Path) -> None:
    fig, ax = plt.subplots(figsize=(10, 8))
    draw_map(ax, omap)
    behaviour_legend(ax)
    ax.set_title(f"overhead map {omap.name}: {len(omap.segments)} segments (dots: centroids G_i)")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
