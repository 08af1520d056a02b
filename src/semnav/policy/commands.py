"""`semnav policy ...`: train, resume, evaluate, export and plot transition policies."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from semnav.artifacts import atomic_path
from semnav.cliutil import float_in, fraction, int_in
from semnav.errors import ConfigError

# Issue 17: bounds sized to the project machine (2 cores, 23 GB): past them a run takes
# days or exhausts memory. Evaluation steps every episode at once, so episodes are robots.
MAX_ITERATIONS = 1_000_000
MAX_ENVS = 4096
MAX_STEPS = 10_000
MAX_EPISODES = 10_000
MAX_SEED = 1_000_000  # pools are drawn from seeds 100000 * (seed + 1) + i (int64 throughout)
MAX_THREADS = 64
MAX_AGENTS = 100
MAX_MINUTES = 100_000.0
seed_arg = int_in(0, MAX_SEED, "seed")
degrees = float_in(0.0, 180.0, "degrees")


def register(sub) -> None:
    p = sub.add_parser("policy", help="transition policies: train (DGPPO), eval, export, plot")
    ps = p.add_subparsers(dest="policy_cmd", required=True)

    t = ps.add_parser("train", help="train one landmark policy with DGPPO (checkpoints; --resume continues)")
    t.add_argument("--landmark", required=True, choices=("bridge", "building", "intersection"))
    t.add_argument("--iterations", type=int_in(1, MAX_ITERATIONS), default=300,
                   help=f"policy updates, 1 to {MAX_ITERATIONS:,} (default 300)")
    t.add_argument("--out", required=True, help="run folder (checkpoint, metrics.csv, config.json)")
    t.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    t.add_argument("--seed", type=seed_arg, default=0, help=f"training seed, 0 to {MAX_SEED:,} (default 0)")
    t.add_argument("--envs", type=int_in(1, MAX_ENVS), default=64, help=f"parallel robots, 1 to {MAX_ENVS}")
    t.add_argument("--steps", type=int_in(1, MAX_STEPS), default=64,
                   help=f"steps per robot per iteration, 1 to {MAX_STEPS:,}")
    t.add_argument("--minutes", type=float_in(0.01, MAX_MINUTES, "minutes"), default=None,
                   help=f"wall-clock budget, 0.01 to {MAX_MINUTES:,.0f} min (stops at a checkpoint)")
    t.add_argument("--threads", type=int_in(1, MAX_THREADS), default=1, help=f"CPU threads, 1 to {MAX_THREADS}")
    t.add_argument("--label-noise", type=fraction, default=0.0, help="probability of a random observed label per step")
    t.add_argument("--bearing-noise", type=degrees, default=45.0,
                   help="deg, max bearing error during training, 0 to 180 (default 45)")
    t.add_argument("--observed-labels", choices=("truth", "learned"), default="truth",
                   help="C_t the policy observes: the labeller's, or the shipped perception model's "
                        "(as at deployment); rewards always use the truth")
    t.add_argument("--moving-agents", type=int_in(0, MAX_AGENTS), default=0,
                   help=f"pedestrians walking each training world's roads, 0 to {MAX_AGENTS}")
    t.add_argument("--spawn-speed", type=float_in(0.0, 10.0, "speed"), default=1.0,
                   help="m/s, episodes start at a speed drawn from U(0, x) along the initial heading (0 to 10)")
    t.add_argument("--spawn-yaw-noise", type=degrees, default=20.0,
                   help="deg, episodes start heading along the bearing + U(-x, x): 90 includes arriving "
                        "at a turn straight on, as a robot does from the previous plan step")
    t.add_argument("--agent", choices=("disk", "car"), default="disk",
                   help="the robot trained: the 0.3 m double-integrator disk, or the car (kinematic bicycle "
                        "behind the tracking controller, 3.8 x 1.7 m box; semnav.sim.car)")
    t.add_argument("--init-from", default=None, metavar="POLICY",
                   help="start from this policy folder's actor (e.g. the disk's policy, to fine-tune for the car)")
    t.add_argument("--export", default=None, help="after training, export the policy into this folder")
    t.set_defaults(func=_train)

    e = ps.add_parser("eval", help="success / collision rates on held-out randomised episodes")
    e.add_argument("--landmark", required=True, choices=("bridge", "building", "intersection"))
    e.add_argument("--policy", default=None, help="policy folder or run folder (default: the shipped one)")
    e.add_argument("--episodes", type=int_in(1, MAX_EPISODES), default=200,
                   help=f"episodes, all stepped at once: 1 to {MAX_EPISODES:,} (default 200)")
    e.add_argument("--bearing-error", type=degrees, default=0.0, help="deg, episodes get U(-x, x); 0 to 180")
    e.add_argument("--seed", type=seed_arg, default=0, help=f"evaluation seed, 0 to {MAX_SEED:,} (default 0)")
    e.add_argument("--transitions", nargs="+", default=None, metavar="FROM:TO",
                   help="only these transitions (e.g. road:open_space; connector pairs allowed)")
    e.add_argument("--scenario", default=None, choices=("bridge", "building", "intersection"),
                   help="scenario worlds to pose them in (default: the landmark's)")
    e.add_argument("--observed-labels", choices=("truth", "learned"), default="truth",
                   help="C_t the policy observes (success is always judged on the truth)")
    e.add_argument("--moving-agents", type=int_in(0, MAX_AGENTS), default=0,
                   help=f"pedestrians walking each evaluation world's roads, 0 to {MAX_AGENTS}")
    e.add_argument("--agent", choices=("policy", "disk", "car"), default="policy",
                   help="the robot evaluated: the one the policy was trained for (default), the disk, or the car")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=_eval)

    x = ps.add_parser("export", help="export a run folder's checkpoint as a shippable policy folder")
    x.add_argument("--run", required=True)
    x.add_argument("--out", required=True)
    x.add_argument("--command", default=None, help="the command that trained it (recorded in the manifest)")
    x.set_defaults(func=_export)

    r = ps.add_parser("report", help="evaluate policies at several bearing errors; markdown + CSV + JSON table")
    r.add_argument("--landmarks", nargs="+", default=["bridge", "building", "intersection"])
    r.add_argument("--policies", nargs="+", default=None, help="policy or run folders, one per landmark "
                   "(default: the shipped ones)")
    r.add_argument("--episodes", type=int_in(1, MAX_EPISODES), default=200,
                   help=f"episodes per cell, 1 to {MAX_EPISODES:,} (default 200)")
    r.add_argument("--bearing-errors", type=degrees, nargs="+", default=[0.0, 30.0], help="deg, each 0 to 180")
    r.add_argument("--seed", type=seed_arg, default=0, help=f"evaluation seed, 0 to {MAX_SEED:,} (default 0)")
    r.add_argument("--out", required=True, help="folder for eval.md, eval.csv, eval.json")
    r.set_defaults(func=_report)

    g = ps.add_parser("plot", help="learning curves (reward, cost, unsafe fraction) of run folders as PNG")
    g.add_argument("runs", nargs="+")
    g.add_argument("--out", required=True, help="PNG file")
    g.set_defaults(func=_plot)


def _train(args: argparse.Namespace) -> int:
    from semnav.policy.dgppo import DGPPOConfig, train
    from semnav.policy.env import EnvConfig
    from semnav.policy.inference import TransitionPolicy
    from semnav.sim.car import CarConfig

    init = TransitionPolicy.load_any(args.init_from) if args.init_from else None
    if init is not None and init.landmark != args.landmark:
        raise ConfigError(f"--init-from {args.init_from} is a {init.landmark} policy, not {args.landmark}")
    cfg = DGPPOConfig(iterations=args.iterations, n_envs=args.envs, n_steps=args.steps, seed=args.seed,
                      minutes=args.minutes, torch_threads=args.threads, init_from=args.init_from,
                      env=EnvConfig(landmark=args.landmark, label_noise=args.label_noise,
                                    bearing_noise_deg=args.bearing_noise, observed_labels=args.observed_labels,
                                    moving_agents=args.moving_agents, spawn_speed_max=args.spawn_speed,
                                    spawn_yaw_noise_deg=args.spawn_yaw_noise,
                                    car=CarConfig() if args.agent == "car" else None))
    command = "semnav " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if args.resume and not (Path(args.out) / "checkpoint" / "state.json").is_file():
        raise ConfigError(f"--resume: {args.out} holds no checkpoint (checkpoint/state.json) to continue from; "
                          "leave --resume off to start a new run")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise ConfigError(f"--out {args.out} is a file; give a run folder")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with (Path(args.out) / "command.txt").open("a") as f:  # the first line trained it; later ones resumed it
        f.write(command + "\n")
    trainer = train(cfg, args.out, resume=args.resume, init_actor=init.actor.state_dict() if init else None)
    print(json.dumps({"iteration": trainer.iteration, "env_steps": trainer.env_steps,
                      "wall_s": round(trainer.wall, 1), "out": str(args.out)}))
    if args.export:
        from semnav.policy.inference import export_policy

        export_policy(args.out, args.export, command=command)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from semnav.policy.inference import TransitionPolicy, evaluate

    from semnav.vocabulary import behaviour_id

    policy = TransitionPolicy.load_any(args.policy) if args.policy else TransitionPolicy.load_default(args.landmark)
    overrides = {"observed_labels": args.observed_labels, "moving_agents": args.moving_agents}
    if args.agent != "policy":
        from semnav.sim.car import CarConfig

        overrides["car"] = CarConfig() if args.agent == "car" else None
    if args.transitions:
        try:
            pairs = tuple((behaviour_id(a), behaviour_id(b)) for a, b in (t.split(":") for t in args.transitions))
        except ValueError as err:
            raise ConfigError(f"--transitions takes FROM:TO behaviour names: {err}") from None
        overrides["transitions"] = pairs
    result = evaluate(policy, args.scenario or args.landmark, episodes=args.episodes,
                      bearing_error_deg=args.bearing_error, seed=args.seed, progress=not args.json,
                      env_overrides=overrides)
    if args.json:
        print(json.dumps(result))
    else:
        where = f" in {args.scenario} worlds" if args.scenario else ""
        print(f"{args.landmark} policy{where}: success {result['success']:.3f}  collision {result['collision']:.3f}  "
              f"timeout {result['timeout']:.3f}  ({result['episodes']} episodes, bearing error "
              f"<= {args.bearing_error:g} deg)")
        for name, s in result["per_transition"].items():
            print(f"  {name:40s} success {s['success']:.2f} collision {s['collision']:.2f} (n={s['n']})")
    return 0


def _export(args: argparse.Namespace) -> int:
    from semnav.policy.inference import export_policy

    command = args.command
    if command is None and (Path(args.run) / "command.txt").is_file():
        command = (Path(args.run) / "command.txt").read_text().strip()
    export_policy(args.run, args.out, command=command)
    print(args.out)
    return 0


def _report(args: argparse.Namespace) -> int:
    import csv

    from semnav.policy.inference import TransitionPolicy, evaluate

    if args.policies is not None and len(args.policies) != len(args.landmarks):
        raise ConfigError("give one --policies folder per --landmarks entry")
    out = Path(args.out)
    policies = [TransitionPolicy.load_any(args.policies[k]) if args.policies else TransitionPolicy.load_default(lm)
                for k, lm in enumerate(args.landmarks)]  # every folder checked before any work or output
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for landmark, policy in zip(args.landmarks, policies):
        for err in args.bearing_errors:
            res = evaluate(policy, landmark, episodes=args.episodes, bearing_error_deg=err, seed=args.seed,
                           progress=True)
            rows.append(res)
            print(f"{landmark} bearing error <= {err:g} deg: success {res['success']:.3f} "
                  f"collision {res['collision']:.3f}", file=sys.stderr)
    cols = ["landmark", "bearing_error_deg", "episodes", "success", "collision", "timeout"]
    with atomic_path(out / "eval.json") as tmp:
        tmp.write_text(json.dumps(rows, indent=2) + "\n")
    with atomic_path(out / "eval.csv") as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([r[c] for c in cols])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(f"{r[c]:.3f}" if isinstance(r[c], float) and c != "bearing_error_deg" else str(r[c])
                                for c in cols) + " |" for r in rows]
    command = "semnav " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    with atomic_path(out / "eval.md") as tmp:
        tmp.write_text(f"Held-out episodes (worlds from seeds >= 10,000,000), deterministic policy, "
                       f"bearing error U(-x, x) per episode.\n\nCommand: `{command}`\n\n"
                       + "\n".join(lines) + "\n")
    print((out / "eval.md").read_text())
    return 0


def _plot(args: argparse.Namespace) -> int:
    from semnav.policy.plots import plot_learning_curves

    with atomic_path(args.out) as tmp:
        plot_learning_curves([Path(r) for r in args.runs], tmp)
    print(args.out)
    return 0
