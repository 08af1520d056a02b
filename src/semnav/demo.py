"""`semnav demo`: the whole story on the shipped models, with no arguments, in under a minute.

One "cross the bridge" mission in the suburban town, given on an overhead map rotated 30
degrees around the bridge. The waypoint baseline plans a metric path on that map and
follows it with pure pursuit; the semantic navigator follows the plan's behaviours
(approach -> on -> exit bridge -> road) from its LiDAR alone. Both are judged by ground
truth and drawn as in the paper's Fig. 1.
"""

from __future__ import annotations

import time
from pathlib import Path

DEMO_DISTORTION = "rotation:30"
DEMO_SEED = 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="one bridge crossing on a map rotated 30 deg, both methods",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--out", default="out/demo", help="folder for the figure (default out/demo)")
    p.add_argument("--distortion", default=DEMO_DISTORTION,
                   help=f"map distortion, e.g. none, rotation:45, skew:30 (default {DEMO_DISTORTION})")
    p.set_defaults(func=run)


def run(args) -> int:
    from semnav.experiments.figures import run_methods
    from semnav.experiments.mission_figure import save_mission_figure
    from semnav.maps.distortions import parse_distortions
    from semnav.maps.missions import sample_missions
    from semnav.maps.overhead import OverheadMap
    from semnav.world.towns import make_town

    t0 = time.perf_counter()
    parse_distortions(args.distortion)  # a bad --distortion fails before any work
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = make_town("suburban", DEMO_SEED)
    omap = OverheadMap.from_world(world)
    mission = sample_missions(world, "short", 1, DEMO_SEED, omap=omap, task="bridge")[0]
    print(f"mission: cross the bridge in suburban, plan {' -> '.join(mission.plan.behaviours)}")
    print(f"overhead map distorted by {args.distortion} around the bridge")
    results = run_methods(world, omap, mission, args.distortion, seed=DEMO_SEED)
    for r in results:
        outcome = "SUCCESS" if r.success else f"FAILED ({r.reason}: {r.detail})"
        print(f"  {r.method:9s} {outcome} after {r.duration:.1f} s; route regions visited in order: "
              f"{r.visited}/{len(mission.route)}")
    path = out / "demo_bridge.png"
    save_mission_figure(world, results, path)
    print(f"wrote {path} in {time.perf_counter() - t0:.0f} s")
    return 0
