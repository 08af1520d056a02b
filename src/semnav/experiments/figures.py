"""The paper's figures from runs of the shipped models.

- Fig. 1 style: one "cross the bridge" mission, both methods, on the aligned map and on a
  map rotated 30 degrees around the bridge;
- Fig. 8 style: a long mission of the semantic navigator, its trajectory coloured by the
  behaviour it recognised, with the recognised and true behaviour timelines beside it;
  and the same for the car with the 3D LiDAR (Table II's suburban long mission 0, 30 deg
  skew), when the sim3d extra is installed.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from semnav.vocabulary import BEHAVIOURS, BEHAVIOUR_ID

FIGURE_SEED = 0


def run_methods(world, omap, mission, distortion: str, methods=("semantic", "baseline"),
                seed: int = FIGURE_SEED) -> list:
    """One mission with each method in turn, on the map distorted by `distortion` (maps
    kept on the results, for figures)."""
    from semnav.experiments.methods import method_factory
    from semnav.experiments.runner import run_missions
    from semnav.maps.distortions import parse_distortions

    out = []
    for name in methods:
        out += run_missions(world, [mission], method_factory(name), parse_distortions(distortion),
                            seed=seed, omap=omap, progress=False, keep_maps=True, mission_keys=[0])
    return out


def recognised_timeline(result, dt: float = 0.1) -> np.ndarray:
    """(T,) behaviour ids the navigator acted on at each step, from its recorded changes."""
    changes = result.method_info.get("transitions", [])
    out = np.full(len(result.trajectory), -1, dtype=np.int64)
    for t, behaviour, _ in changes:
        out[int(round(t / dt)):] = BEHAVIOUR_ID[behaviour]
    return out


def save_recognition_figure(world, result, path: str | Path, title: str = "semantic navigator") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semnav.world.plot import BEHAVIOUR_COLOURS, draw_world

    rec = recognised_timeline(result)
    fig = plt.figure(figsize=(13, 6.5))
    ax = fig.add_axes([0.05, 0.08, 0.5, 0.85])
    draw_world(ax, world, alpha=0.35)
    xy = result.trajectory[:, :2]
    colours = [BEHAVIOUR_COLOURS[BEHAVIOURS[b]] if b >= 0 else "#000000" for b in rec]
    ax.scatter(xy[:, 0], xy[:, 1], c=colours, s=6, linewidths=0, zorder=5)
    pad = 20.0
    ax.set_xlim(xy[:, 0].min() - pad, xy[:, 0].max() + pad)
    ax.set_ylim(xy[:, 1].min() - pad, xy[:, 1].max() + pad)
    outcome = "success" if result.success else f"{result.reason}: {result.detail}"
    ax.set_title(f"{title}, {result.mission.kind} mission ({outcome})\ncoloured by recognised behaviour",
                 fontsize=10)
    tl = fig.add_axes([0.62, 0.08, 0.36, 0.85])
    t = np.arange(len(rec)) * 0.1
    for row, (name, ids) in enumerate((("recognised", rec), ("ground truth", result.behaviours.astype(int)))):
        for b in range(len(BEHAVIOURS)):
            mask = ids == b
            tl.scatter(np.full(mask.sum(), row), t[mask], c=BEHAVIOUR_COLOURS[BEHAVIOURS[b]], s=30, marker="s",
                       linewidths=0)
    tl.set_xticks([0, 1], ["recognised", "ground truth"])
    tl.set_xlim(-0.6, 1.6)
    tl.set_ylabel("time (s)")
    tl.invert_yaxis()
    from matplotlib.patches import Patch

    tl.legend(handles=[Patch(color=BEHAVIOUR_COLOURS[b], label=b) for b in BEHAVIOURS], fontsize=7,
              loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def make_figures(out: str | Path) -> list[Path]:
    from semnav.maps.missions import sample_missions
    from semnav.maps.overhead import OverheadMap
    from semnav.experiments.mission_figure import save_mission_figure
    from semnav.world.towns import make_town

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    world = make_town("suburban", 0)
    omap = OverheadMap.from_world(world)
    bridge = sample_missions(world, "short", 1, FIGURE_SEED, omap=omap, task="bridge")[0]
    paths = []
    for distortion, name in (("none", "fig1_aligned.png"), ("rotation:30", "fig1_rotated30.png")):
        results = run_methods(world, omap, bridge, distortion)
        save_mission_figure(world, results, out / name)
        paths.append(out / name)
    long_mission = sample_missions(world, "long", 1, FIGURE_SEED, omap=omap)[0]
    (result,) = run_methods(world, omap, long_mission, "none", methods=("semantic",))
    save_recognition_figure(world, result, out / "fig8_recognised.png")
    paths.append(out / "fig8_recognised.png")
    try:
        paths.append(make_3d_figure(out / "fig8_3d_recognised.png"))
    except ImportError:  # no sim3d extra: the 2D figures stand alone
        pass
    return paths


def make_3d_figure(path: str | Path, condition: str = "suburban", plan: str = "long", index: int = 0) -> Path:
    """One 3D transfer mission of the semantic method (the car, its 3D LiDAR), drawn as
    Fig. 8: the trajectory over the town coloured by the recognised behaviour, beside the
    recognised and true timelines."""
    from semnav.experiments.methods import semantic_car_navigator
    from semnav.experiments.transfer import (SKEW30, TRANSFER_SIM, car_given, car_missions, condition_simulator,
                                             condition_world, run_missions_3d)

    world, omap, _ = condition_world(condition)
    mission = car_missions(condition, plan, FIGURE_SEED, index + 1)[index]
    given = car_given(omap, mission, index, FIGURE_SEED)
    (row,) = run_missions_3d(condition_simulator(condition, TRANSFER_SIM), omap, [mission],
                             [semantic_car_navigator()], [given], [index], SKEW30, keep_tracks=True)
    result = SimpleNamespace(trajectory=row["trajectory"], method_info=row["method_info"],
                             behaviours=row["behaviours"], success=row["success"], reason=row["reason"],
                             detail=row["detail"], mission=mission)
    save_recognition_figure(world, result, path, title=f"car with a 3D LiDAR (32 channels), {condition}, 30 deg skew")
    return Path(path)
