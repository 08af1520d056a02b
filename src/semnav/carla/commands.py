"""`semnav carla drive`: run a plan on a CARLA server (needs the carla extra and a server)."""

from __future__ import annotations

import json
from pathlib import Path

from semnav.cliutil import non_negative_int, positive_int


def register(sub) -> None:
    from semnav.experiments.methods import method_names

    p = sub.add_parser("carla", help="drive a CARLA ego vehicle with a semnav method (docs/CARLA.md)",
                       description="Connect to a running CARLA server (0.9.15/0.9.16), spawn an ego car with a "
                                   "32-channel LiDAR and drive a plan with the semantic navigator or the baseline.")
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    q = what.add_parser("drive", help="drive one plan")
    q.add_argument("--host", default="localhost", help="CARLA server host (default localhost)")
    q.add_argument("--port", type=positive_int, default=2000, help="CARLA RPC port (default 2000)")
    q.add_argument("--town", default=None, help="map to load, e.g. Town03 (default: keep the loaded map)")
    q.add_argument("--spawn-index", type=non_negative_int, default=0, help="map spawn point (default 0)")
    q.add_argument("--plan", required=True, help="plan JSON (semnav plan format)")
    q.add_argument("--map", default=None, help="overhead map GeoJSON in CARLA's ENU frame (the baseline needs it)")
    q.add_argument("--method", choices=method_names("car"), default="semantic",
                   help="method for the car (default semantic)")
    q.add_argument("--steps", type=positive_int, default=3000, help="most ticks at 10 Hz (default 3000)")
    q.add_argument("--log", default=None, help="write the per-tick log here (JSON lines)")
    q.set_defaults(func=run)


def run(args) -> int:
    from semnav.carla.client import CarlaConfig, CarlaRunner
    from semnav.artifacts import atomic_path, check_writable
    from semnav.maps.overhead import load_map
    from semnav.maps.plan import load_plan
    from semnav.experiments.methods import method_factory

    if args.log:
        check_writable(args.log)
    plan = load_plan(args.plan)
    omap = load_map(args.map) if args.map else None
    cfg = CarlaConfig(host=args.host, port=args.port, town=args.town, spawn_index=args.spawn_index)
    log = CarlaRunner(method_factory(args.method, "car")(), cfg).run(plan, omap, max_steps=args.steps,
                                                              on_step=lambda r: print(
                                                                  f"t={r['t']:6.1f}s {r['status']:8s} "
                                                                  f"v={r['speed']:4.2f} {r['info']}", flush=True))
    if args.log:
        with atomic_path(args.log) as tmp:
            Path(tmp).write_text("\n".join(json.dumps(r) for r in log) + "\n")
    print(f"{len(log)} ticks, final status {log[-1]['status'] if log else 'none'}")
    return 0
