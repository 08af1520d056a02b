"""`semnav map` (build, distort, save the overhead map) and `semnav plan` (plan a route on
a map and write the plan a robot is given)."""

from __future__ import annotations

from semnav.artifacts import atomic_path, check_writable
from semnav.cliutil import seed_int
from semnav.world.commands import xy_pair
from semnav.world.model import MAX_EXTENT


def register(sub) -> None:
    from semnav.world.towns import TOWNS

    p = sub.add_parser("map", help="build the overhead map of a town (GeoJSON), optionally distorted",
                       description="Build the segmented overhead map a commander would trace of a town or a "
                                   "world file: behaviour-labelled segments with centroids and adjacency, walls, "
                                   "fences, buildings and water. Optionally distort it around landmarks.")
    p.add_argument("action", choices=("build",), help="what to do")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--town", choices=TOWNS, help="a generated town")
    src.add_argument("--world", metavar="FILE.geojson", help="a world GeoJSON file")
    p.add_argument("--seed", type=seed_int, default=0, help="town seed, 0 to 2^63-1 (default 0)")
    p.add_argument("--distortion", default="none",
                   help="none, KIND:AMOUNT (rotation:30, scale:0.5, translation:5, skew:15) or several joined by +")
    p.add_argument("--landmark", action="append", default=None, metavar="ID",
                   help="landmark to distort around (repeatable; default: every landmark)")
    p.add_argument("--distortion-seed", type=seed_int, default=0,
                   help="seed for rotation sign, translation direction, skew axis (default 0)")
    p.add_argument("--out", required=True, metavar="FILE.geojson", help="where to write the map")
    p.add_argument("--figure", metavar="FILE.png", help="also draw the map")
    p.set_defaults(func=run_map)

    q = sub.add_parser("plan", help="plan a route on an overhead map and write the plan (JSON or YAML)",
                       description="Find the route through the map's segment graph from START to GOAL and write "
                                   "the plan: (C_s, C_g) behaviour pairs with the bearing from G_s to G_g, plus "
                                   "the segment route the waypoint baseline plans its metric path on.")
    q.add_argument("--map", required=True, metavar="FILE.geojson", help="an overhead map (semnav map build)")
    q.add_argument("--start", required=True, type=xy_pair, metavar="X,Y",
                   help=f"start point, m (finite, within +-{MAX_EXTENT:g})")
    q.add_argument("--goal", required=True, type=xy_pair, metavar="X,Y",
                   help=f"goal point, m (finite, within +-{MAX_EXTENT:g})")
    q.add_argument("--out", required=True, metavar="FILE.yaml", help="plan file (.yaml, .yml or .json)")
    q.add_argument("--path", metavar="FILE.csv", help="also write the baseline's metric reference path (x,y per line)")
    q.set_defaults(func=run_plan)


def run_map(args) -> int:
    import numpy as np

    from semnav.errors import ConfigError
    from semnav.maps.distortions import distort_map, parse_distortions
    from semnav.maps.overhead import OverheadMap, save_map
    from semnav.world.towns import make_town

    check_writable(args.out)
    if args.figure:
        check_writable(args.figure)
    distortions = parse_distortions(args.distortion)
    if args.town:
        world = make_town(args.town, args.seed)
    else:
        from semnav.world.geojson import load_world
        world = load_world(args.world)
    omap = OverheadMap.from_world(world)
    if distortions:
        landmarks = args.landmark or sorted(omap.landmarks)
        unknown = [lm for lm in landmarks if lm not in omap.landmarks]
        if unknown:
            raise ConfigError(f"unknown landmark {unknown[0]!r}; the map has {', '.join(sorted(omap.landmarks))}")
        omap, _ = distort_map(omap, distortions, landmarks, np.random.default_rng(args.distortion_seed))
    save_map(omap, args.out)
    print(f"wrote {args.out}: {len(omap.segments)} segments, {len(omap.obstacles)} obstacles, "
          f"{len(omap.landmarks)} landmarks")
    if args.figure:
        from semnav.maps.plot import save_map_figure
        with atomic_path(args.figure) as tmp:
            save_map_figure(omap, tmp)
        print(f"wrote {args.figure}")
    return 0


def run_plan(args) -> int:
    import numpy as np

    from semnav.maps.overhead import load_map
    from semnav.maps.plan import save_plan
    from semnav.maps.planner import plan_route

    check_writable(args.out)
    if args.path:
        check_writable(args.path)
    omap = load_map(args.map)
    planned = plan_route(omap, np.asarray(args.start), np.asarray(args.goal), with_path=bool(args.path))
    save_plan(planned.plan, args.out)
    for k, s in enumerate(planned.plan.steps, start=1):
        print(f"step {k}: {s.start} -> {s.goal}  bearing {np.rad2deg(s.bearing):7.1f} deg")
    print(f"wrote {args.out}")
    if args.path:
        with atomic_path(args.path) as tmp:
            np.savetxt(tmp, planned.path, delimiter=",", fmt="%.3f", header="x,y", comments="")
        print(f"wrote {args.path} ({len(planned.path)} points)")
    return 0
