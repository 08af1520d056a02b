"""Matplotlib drawings of worlds: obstacles, water, and regions coloured by behaviour."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from shapely.plotting import plot_polygon  # noqa: E402

from semnav.vocabulary import BEHAVIOURS  # noqa: E402
from semnav.world.model import REGION_KINDS, World  # noqa: E402

# One colour per behaviour, fixed so that every figure in semnav reads the same.
BEHAVIOUR_COLOURS: dict[str, str] = {
    "approach_bridge": "#9ecae1",
    "on_bridge": "#3182bd",
    "exit_bridge": "#08519c",
    "along_building": "#fdae6b",
    "around_building": "#e6550d",
    "past_building": "#fdd0a2",
    "enter_intersection": "#a1d99b",
    "in_intersection": "#31a354",
    "exit_intersection": "#006d2c",
    "open_space": "#f0f0f0",
    "road": "#bdbdbd",
}
_KIND_COLOUR = {
    "bridge_end": "#6baed6",
    "intersection_arm": "#74c476",
}


def _polygon_patch(ax, geom, color: str, alpha: float = 1.0) -> None:
    for poly in getattr(geom, "geoms", [geom]):
        if poly.geom_type == "Polygon" and not poly.is_empty:
            plot_polygon(poly, ax=ax, add_points=False, facecolor=color, edgecolor="none", alpha=alpha)


def draw_world(ax, world: World, regions: bool = True, alpha: float = 1.0) -> None:
    """Draw `world` on `ax`: regions (coloured by behaviour), water, obstacles."""
    if regions:
        for kind in reversed(list(REGION_KINDS)):
            behaviour = REGION_KINDS[kind]
            colour = _KIND_COLOUR.get(kind) or BEHAVIOUR_COLOURS[behaviour]
            for r in world.regions:
                if r.kind == kind:
                    _polygon_patch(ax, r.geometry, colour, alpha)
    for h in world.hazards:
        _polygon_patch(ax, h.geometry, "#4a90d9", 0.85 * alpha)
    for o in world.obstacles:
        draw_obstacle(ax, o.geometry, "#444444" if o.kind != "clutter" else "#b2182b", alpha)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")


def draw_obstacle(ax, geom, fill: str = "#444444", alpha: float = 1.0) -> None:
    """An obstacle: a polygon filled (buildings, clutter), a line drawn (railings, fences);
    each part of a multi-part geometry alike."""
    for g in getattr(geom, "geoms", [geom]):
        if g.geom_type == "Polygon":
            x, y = g.exterior.xy
            ax.fill(x, y, color=fill, alpha=alpha, lw=0.5)
        else:
            x, y = g.xy
            ax.plot(x, y, color="#222222", lw=0.8, alpha=alpha)


def behaviour_legend(ax) -> None:
    handles = [Patch(color=BEHAVIOUR_COLOURS[b], label=b) for b in BEHAVIOURS if b not in ("approach_bridge", "exit_bridge", "enter_intersection", "exit_intersection")]
    handles += [Patch(color=_KIND_COLOUR["bridge_end"], label="approach / exit bridge (by heading)"),
                Patch(color=_KIND_COLOUR["intersection_arm"], label="enter / exit intersection (by heading)"),
                Patch(color="#4a90d9", label="water")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)


def save_world_figure(world: World, path: str, title: str | None = None) -> None:
    fig, ax = plt.subplots(figsize=(10, 8))
    draw_world(ax, world)
    behaviour_legend(ax)
    ax.set_title(title or f"{world.name} (seed {world.seed}) coloured by ground-truth behaviour")
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
