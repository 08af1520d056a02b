"""`semnav mission` (run and draw one mission) and `semnav missions` (success rates over
many seeded missions and distortions, e.g. the baseline's Table I)."""

from __future__ import annotations

from semnav.artifacts import check_writable
from semnav.cliutil import int_in, seed_int
from semnav.world.commands import pose_triple

MAX_MISSIONS = 1000  # missions a command samples: a cell of 1,000 takes about 5 minutes here
mission_count = int_in(1, MAX_MISSIONS, "mission_count")
mission_index = int_in(0, MAX_MISSIONS - 1, "mission_index")


def register(sub) -> None:
    from semnav.experiments.methods import method_names
    from semnav.world.towns import TOWNS

    methods = method_names("disk")

    p = sub.add_parser("mission", help="run one mission with one or more methods and draw it (Fig. 1 style)",
                       description="Sample a seeded mission in a town (or take a plan file and a start pose), "
                                   "distort the overhead map around its landmarks, run each method in the true "
                                   "world and judge it by ground truth. Draws the true and given maps, the "
                                   "trajectories, start, goal and the baseline's waypoints.")
    p.add_argument("--town", choices=TOWNS, default="suburban", help="town (default suburban)")
    p.add_argument("--world", default=None, metavar="FILE.geojson",
                   help="run in this world file instead of --town/--seed (`semnav world --out` writes one)")
    p.add_argument("--seed", type=seed_int, default=0, help="town seed (default 0)")
    p.add_argument("--method", action="append", choices=methods, default=None,
                   help="method to run (repeatable; default baseline)")
    p.add_argument("--distortion", default="none", help="none, KIND:AMOUNT or several joined by + (e.g. rotation:30)")
    p.add_argument("--kind", choices=("short", "long"), default="short", help="mission length (default short)")
    p.add_argument("--task", choices=("bridge", "building", "intersection"), help="short mission's landmark kind")
    p.add_argument("--index", type=mission_index, default=0,
                   help=f"which of the seeded missions, 0 to {MAX_MISSIONS - 1} (default 0)")
    p.add_argument("--mission-seed", type=seed_int, default=0, help="mission sampling seed (default 0)")
    p.add_argument("--plan", metavar="FILE.yaml", help="run this plan (from `semnav plan`) instead of a sampled one")
    p.add_argument("--start", type=pose_triple, metavar="X,Y,YAW_DEG", help="start pose for --plan")
    p.add_argument("--out", metavar="FILE.png", help="figure to write")
    p.add_argument("--json", metavar="FILE.json",
                   help="write the results (trajectory, behaviours, events) and the run record (configs, model "
                        "hashes, library versions)")
    p.set_defaults(func=run_mission_cmd)

    q = sub.add_parser("missions", help="success rate of a method over many seeded missions and distortions",
                       description="Run N seeded missions per (distortion, plan length) and write the success "
                                   "rates and failure reasons as markdown, CSV and JSON. --distortion table1 runs "
                                   "the paper's twelve Table I conditions.")
    q.add_argument("--town", choices=TOWNS, default="suburban", help="town (default suburban)")
    q.add_argument("--world", default=None, metavar="FILE.geojson",
                   help="run in this world file instead of --town/--seed (`semnav world --out` writes one)")
    q.add_argument("--seed", type=seed_int, default=0, help="town seed (default 0)")
    q.add_argument("--method", choices=methods, default="baseline", help="method (default baseline)")
    q.add_argument("--distortion", action="append", default=None,
                   help="none, KIND:AMOUNT, a + composition, or table1 (repeatable; default none)")
    q.add_argument("--kind", action="append", choices=("short", "long"), default=None,
                   help="plan length (repeatable; default both)")
    q.add_argument("--trials", type=mission_count, default=50,
                   help=f"missions per cell, 1 to {MAX_MISSIONS} (default 50)")
    q.add_argument("--mission-seed", type=seed_int, default=0, help="mission sampling seed (default 0)")
    q.add_argument("--out", required=True, metavar="PREFIX", help="writes PREFIX.md, PREFIX.csv, PREFIX.json")
    q.set_defaults(func=run_missions_cmd)


def _world(args):
    """The world a command runs in: the --world file, else the town --town at --seed."""
    if args.world:
        from semnav.world.geojson import load_world

        return load_world(args.world)
    from semnav.world.towns import make_town

    return make_town(args.town, args.seed)


def _command_line() -> str:
    """The command as typed, for the outputs' records."""
    import shlex
    import sys

    return "semnav " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _mission_from_plan(args, world, omap):
    import numpy as np

    from semnav.errors import ConfigError
    from semnav.maps.missions import Mission, MissionConfig, route_length
    from semnav.maps.plan import check_plan_on_map, load_plan

    if args.start is None:
        raise ConfigError("--plan needs --start X,Y,YAW_DEG")
    plan = load_plan(args.plan)
    check_plan_on_map(plan, omap)
    if not plan.route:
        raise ConfigError(f"plan {args.plan} has no segment route; make it with `semnav plan` on this town's map")
    x, y, yaw = args.start
    if omap.segment_at(np.array([x, y]))[0] < 0:
        raise ConfigError(f"start ({x:g}, {y:g}) is outside every segment of map {omap.name}")
    cfg = MissionConfig()
    limit = cfg.time_slack + route_length(omap, plan.route, np.array([x, y])) / cfg.nominal_speed
    goal = omap.segments[plan.route[-1]].label_point
    return Mission("custom", "plan", (x, y, float(np.deg2rad(yaw))), tuple(plan.route), plan,
                   (float(goal[0]), float(goal[1])), float(limit), 0)


def run_mission_cmd(args) -> int:
    import json

    from semnav.artifacts import atomic_path
    from semnav.errors import ConfigError
    from semnav.maps.distortions import parse_distortions
    from semnav.maps.missions import sample_missions
    from semnav.maps.overhead import OverheadMap
    from semnav.experiments.methods import method_factory
    from semnav.experiments.runner import run_missions

    for path in (args.out, args.json):
        if path:
            check_writable(path)
    distortions = parse_distortions(args.distortion)
    methods = args.method or ["baseline"]
    factories = [method_factory(m) for m in methods]
    world = _world(args)
    omap = OverheadMap.from_world(world)
    if args.plan:
        mission = _mission_from_plan(args, world, omap)
    else:
        if args.task and args.kind == "long":
            raise ConfigError("--task picks a short mission's landmark; it does not apply to --kind long")
        mission = sample_missions(world, args.kind, args.index + 1, args.mission_seed, omap=omap,
                                  task=args.task)[args.index]
    results = [run_missions(world, [mission], f, distortions, seed=args.mission_seed, omap=omap,
                            progress=False, keep_maps=True, mission_keys=[args.index])[0] for f in factories]
    for r in results:
        print(f"{r.method}: {'success' if r.success else 'failed'} ({r.reason}{': ' + r.detail if r.detail else ''}) "
              f"in {r.duration:.1f} s; plan {' -> '.join(mission.plan.behaviours)}")
    if args.out:
        from semnav.experiments.mission_figure import save_mission_figure
        save_mission_figure(world, results, args.out)
        print(f"wrote {args.out}")
    if args.json:
        from semnav.experiments.records import run_record

        data = {"command": _command_line(), "run": run_record(),
                "results": [dict(r.summary(), trajectory=r.trajectory.round(3).tolist(),
                                 behaviours=r.behaviours.tolist(), events=r.events, plan=mission.plan.to_dict(),
                                 given_plan=r.given_plan.to_dict()) for r in results]}
        with atomic_path(args.json) as tmp:
            tmp.write_text(json.dumps(data))
        print(f"wrote {args.json}")
    return 0


def run_missions_cmd(args) -> int:
    import json
    import platform
    import sys
    import time
    from pathlib import Path

    from semnav.artifacts import atomic_path
    from semnav.experiments.records import run_record
    from semnav.maps.distortions import TABLE1_CONDITIONS, distortion_name, parse_distortions
    from semnav.maps.missions import sample_missions
    from semnav.maps.overhead import OverheadMap
    from semnav.experiments.methods import method_factory
    from semnav.experiments.runner import label_success_rate, reason_counts, run_missions, success_rate

    prefix = Path(args.out)
    for suffix in (".md", ".csv", ".json"):
        check_writable(prefix.with_name(prefix.name + suffix))
    conditions = []
    for text in args.distortion or ["none"]:
        conditions += [(d,) for d in TABLE1_CONDITIONS] if text == "table1" else [parse_distortions(text)]
    kinds = args.kind or ["short", "long"]
    factory = method_factory(args.method)
    world = _world(args)
    omap = OverheadMap.from_world(world)
    missions = {k: sample_missions(world, k, args.trials, args.mission_seed, omap=omap) for k in kinds}
    rows = []
    t0, cpu0 = time.time(), time.process_time()
    for cond in conditions:
        row = {"distortion": distortion_name(cond)}
        for k in kinds:
            res = run_missions(world, missions[k], factory, cond, seed=args.mission_seed, omap=omap,
                               progress=sys.stderr.isatty())
            tasks = sorted({r.mission.task for r in res})
            row[k] = {"success": success_rate(res), "n": len(res), "reasons": reason_counts(res),
                      "by_task": {t: success_rate([r for r in res if r.mission.task == t]) for t in tasks},
                      "label_success": label_success_rate(res)}
        rows.append(row)
        print(f"{row['distortion']:>16s}  " + "  ".join(f"{k} {row[k]['success']:.2f}" for k in kinds), flush=True)
    elapsed, cpu = time.time() - t0, time.process_time() - cpu0
    command = _command_line()
    meta = {"command": command, "run": run_record(), "method": args.method, "town": args.world or args.town,
            "town_seed": None if args.world else args.seed,
            "mission_seed": args.mission_seed, "trials": args.trials, "elapsed_s": round(elapsed, 1), "cpu_s": round(cpu, 1),
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "python": platform.python_version()}
    where = f"world {args.world}" if args.world else f"{args.town} (seed {args.seed})"
    md = [f"# {args.method}: mission success rate, {where}", "",
          f"{args.trials} seeded missions per cell (mission seed {args.mission_seed}); produced by `{command}` "
          f"in {elapsed:.0f} s wall, {cpu:.0f} s CPU (one process) on {meta['machine']}. Short missions cycle "
          "bridge, building and intersection tasks. Success is judged by place (the route's regions in order, "
          "stopped in the final one); success per task and the behaviour-label measure are in the JSON.", "",
          "| distortion | " + " | ".join(f"{k} plan" for k in kinds) + " | failures |",
          "|---" * (len(kinds) + 2) + "|"]
    for row in rows:
        fails = "; ".join(f"{k}: " + ", ".join(f"{r} {n}" for r, n in row[k]["reasons"].items() if r != "success")
                          for k in kinds if any(r != "success" for r in row[k]["reasons"])) or "-"
        md.append(f"| {row['distortion']} | " + " | ".join(f"{row[k]['success']:.2f}" for k in kinds) + f" | {fails} |")
    csv = ["distortion," + ",".join(f"{k}_success,{k}_n" for k in kinds)]
    csv += [row["distortion"] + "," + ",".join(f"{row[k]['success']:.4f},{row[k]['n']}" for k in kinds) for row in rows]
    for suffix, text in ((".md", "\n".join(md) + "\n"), (".csv", "\n".join(csv) + "\n"),
                         (".json", json.dumps({"meta": meta, "rows": rows}, indent=1))):
        with atomic_path(prefix.with_name(prefix.name + suffix)) as tmp:
            tmp.write_text(text)
    print(f"wrote {prefix}.md, .csv, .json")
    return 0
