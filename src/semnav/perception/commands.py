"""`semnav perception ...`: train, eval and sweep the behaviour vocabulary."""

from __future__ import annotations

import json
from pathlib import Path

from semnav.cliutil import fraction, int_in, non_negative_float, seed_int
from semnav.errors import ConfigError

# Issue 17: bounds sized to the project machine (2 cores, 23 GB); the scans of a training
# or evaluation drive are held in memory (10^7 scans of 36 beams: ~2 GB with their poses).
MAX_ROBOTS = 1024
MAX_STEPS = 100_000
MAX_SCANS = 10_000_000  # robots x steps x seeds (x towns)
MAX_SEEDS = 100  # seeds in one list
MAX_EPOCHS = 1000
MAX_LATENT = 256
MAX_FIT_POINTS = 200_000  # HDBSCAN on 200k points takes about an hour here
MAX_CLUSTER_PARAM = 10_000
MAX_SETTINGS = 1000  # sweep settings (the product of its lists)
robots_arg = int_in(1, MAX_ROBOTS, "robots")
steps_arg = int_in(1, MAX_STEPS, "steps")
cluster_arg = int_in(1, MAX_CLUSTER_PARAM, "cluster_parameter")


def register(sub) -> None:
    from semnav.perception.config import ClusterConfig, DataConfig, VAEConfig

    d, v, c = DataConfig(), VAEConfig(), ClusterConfig()
    p = sub.add_parser("perception", help="train / evaluate the learned behaviour vocabulary",
                       description="Conv VAE + HDBSCAN behaviour vocabulary (paper III-B, III-C, IV-B).")
    ps = p.add_subparsers(dest="perception_command", metavar="ACTION")
    ps.required = True

    t = ps.add_parser("train", help="collect scans, train the VAE, cluster, propose the label map",
                      description="Train a perception model folder end to end (a few minutes on a CPU).")
    t.add_argument("--out", required=True, help="model folder to write (replaced atomically)")
    t.add_argument("--towns", nargs="+", default=list(d.towns),
                   help="training towns, each driven at every seed (default %(default)s)")
    t.add_argument("--seeds", type=seed_int, nargs="+", default=list(d.seeds),
                   help=f"town seeds, at most {MAX_SEEDS}")
    t.add_argument("--robots", type=robots_arg, default=d.robots,
                   help=f"robots per seed, 1 to {MAX_ROBOTS} (default %(default)s)")
    t.add_argument("--steps", type=steps_arg, default=d.steps,
                   help=f"0.1 s steps per robot, 1 to {MAX_STEPS:,}; towns x seeds x robots x steps at most "
                        f"{MAX_SCANS:,} scans (default %(default)s)")
    t.add_argument("--epochs", type=int_in(1, MAX_EPOCHS), default=v.epochs,
                   help=f"VAE epochs, 1 to {MAX_EPOCHS} (default %(default)s)")
    t.add_argument("--beta", type=non_negative_float, default=v.beta,
                   help="KL weight; 0 = plain autoencoder (default %(default)s)")
    t.add_argument("--label-weight", type=non_negative_float, default=v.label_weight,
                   help="weight of the label-guidance cross-entropy on the latent; 0 = unsupervised "
                        "(default %(default)s)")
    t.add_argument("--latent", type=int_in(1, MAX_LATENT), default=v.latent_dim,
                   help=f"latent size, 1 to {MAX_LATENT} (default %(default)s)")
    t.add_argument("--fit-points", type=int_in(1, MAX_FIT_POINTS), default=c.fit_points,
                   help=f"embeddings HDBSCAN is fitted on, 1 to {MAX_FIT_POINTS:,} (default %(default)s)")
    t.add_argument("--no-balance", action="store_true", help="draw the HDBSCAN subsample uniformly")
    t.add_argument("--min-cluster-size", type=cluster_arg, default=c.min_cluster_size,
                   help=f"HDBSCAN min_cluster_size, 2 to {MAX_CLUSTER_PARAM:,} (default %(default)s)")
    t.add_argument("--min-samples", type=cluster_arg, default=c.min_samples,
                   help=f"HDBSCAN min_samples, 1 to {MAX_CLUSTER_PARAM:,} (default %(default)s)")
    t.add_argument("--selection", choices=("eom", "leaf"), default=c.cluster_selection_method)
    t.add_argument("--label-prior", type=fraction, default=c.label_prior,
                   help="label map votes: 0 = balanced majority (best macro recall), 1 = at natural "
                        "behaviour frequencies (best accuracy) (default %(default)s)")
    t.add_argument("--fallback-quantile", type=fraction, default=c.fallback_quantile,
                   help="noise fallback radius: this quantile of fitted core distances (default %(default)s)")
    t.add_argument("--fallback-factor", type=non_negative_float, default=c.fallback_factor,
                   help="... times this factor; inf = always fall back (default %(default)s)")
    t.add_argument("--vae-from", help="reuse the VAE of this model folder (recluster only)")
    t.add_argument("--mask", action="store_true",
                   help="field of view as data (issue 16): the encoder reads the validity mask as a second "
                        "channel, and training hides random sectors and beams (see --fov-min, --full-share, "
                        "--dropout-max)")
    t.add_argument("--full-share", type=fraction, default=v.full_share,
                   help="with --mask: share of training scans shown whole (default %(default)s)")
    t.add_argument("--fov-min", type=int_in(1, 360, "fov_min"), default=int(v.fov_min),
                   help="with --mask: narrowest field of view drawn, degrees (default %(default)s)")
    t.add_argument("--dropout-max", type=fraction, default=v.dropout_max,
                   help="with --mask: largest per-beam dropout probability drawn (default %(default)s)")
    t.add_argument("--masked-share", type=fraction, default=c.masked_share,
                   help="with --mask: share of the HDBSCAN fit points seen through a random field of view "
                        "(default %(default)s)")
    t.add_argument("--sensor-model", action="store_true",
                   help="collect the training scans with the sensor model (noise, dropouts, mixed pixels, beam "
                        "width, clutter, fence gaps, recesses, glass; semnav.sensors.sensor_model)")
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(func=_train)

    e = ps.add_parser("eval", help="confusion matrix and recall on held-out towns (PNG + JSON)",
                      description="Held-out evaluation: unseen suburban seeds, urban and rural towns.")
    e.add_argument("--model", help="model folder (default: the shipped model)")
    e.add_argument("--out", required=True, help="folder for confusion_*.png/json and eval.json/md/csv")
    e.add_argument("--suburban-seeds", type=seed_int, nargs="+", default=[100, 101],
                   help=f"unseen suburban seeds, at most {MAX_SEEDS}")
    e.add_argument("--town-seeds", type=seed_int, nargs="+", default=[0, 1],
                   help=f"urban and rural seeds, at most {MAX_SEEDS}")
    e.add_argument("--robots", type=robots_arg, default=32, help=f"robots per seed, 1 to {MAX_ROBOTS} (default 32)")
    e.add_argument("--steps", type=steps_arg, default=500,
                   help=f"0.1 s steps per robot, 1 to {MAX_STEPS:,}; seeds x robots x steps at most "
                        f"{MAX_SCANS:,} per set (default 500)")
    e.add_argument("--ceiling", action="store_true",
                   help="also score a supervised 5-NN on raw scans (an estimate of what one scan can tell), at "
                        "each --fov on the beams that sensor sees")
    e.add_argument("--fov", type=int_in(1, 360, "fov"), nargs="+", default=[360],
                   help="fields of view to score, degrees, a forward-facing sensor each (default 360)")
    e.add_argument("--sensor-model", action="store_true",
                   help="collect the held-out sets with the sensor model instead of ideal scans")
    e.add_argument("--dropout", type=fraction, default=0.0,
                   help="lose each beam of every scored scan (NaN, REP-117 'no reading') with this probability, "
                        "a driver's dropouts (issue 17) (default %(default)s)")
    e.add_argument("--dropout-seed", type=seed_int, default=0,
                   help="seed of the dropout draws (default %(default)s)")
    e.add_argument("--real", action="store_true",
                   help="score the real 2D LiDAR set instead (SLAM-corrected CARMEN logs of four buildings, "
                        "labelled geometrically: semnav/data/real2d/README.md); writes real.json in --out")
    e.add_argument("--no-progress", action="store_true")
    e.set_defaults(func=_eval)

    text = ("the classifier on scans made from 3D LiDAR clouds (32-channel and MID360-like) at the 2D drive's "
            "poses, macro recall against ground truth beside the 2D figure on the same poses (needs the sim3d extra)")
    e3 = ps.add_parser("eval3d", help=text, description=text)
    e3.add_argument("--model", help="model folder (default: the shipped model)")
    e3.add_argument("--towns", default="suburban,urban,rural",
                    help="comma-separated held-out sets (default all: suburban seeds 100, 101; urban and rural "
                         "seeds 0, 1, as eval)")
    e3.add_argument("--lidar", default="spinning32,mid360", help="comma-separated LiDAR patterns (default both)")
    e3.add_argument("--robots", type=int_in(1, 256, "robots"), default=32, help="robots per seed, 1 to 256 (default 32)")
    e3.add_argument("--steps", type=int_in(1, 5000, "steps"), default=500,
                    help="0.1 s steps per robot, 1 to 5,000 (default 500)")
    e3.add_argument("--every", type=int_in(1, 5000, "every"), default=5,
                    help="keep every N-th step's poses, 1 to 5,000 (default 5: 6,400 poses per set)")
    e3.add_argument("--out", help="also write the result as JSON to this file")
    e3.add_argument("--json", action="store_true", help="print one JSON object")
    e3.add_argument("--no-progress", action="store_true")
    e3.set_defaults(func=_eval3d)

    s = ps.add_parser("sweep", help="HDBSCAN parameter sweep on a model's embeddings (table)",
                      description="Refit clusters for each setting; report clusters, noise, purity, recall.")
    s.add_argument("--model", help="model folder whose VAE is reused (default: the shipped model)")
    s.add_argument("--out", required=True, help="folder for sweep.md/csv/json")
    s.add_argument("--min-cluster-size", type=cluster_arg, nargs="+", default=[10, 25, 50],
                   help=f"each 2 to {MAX_CLUSTER_PARAM:,}; at most {MAX_SETTINGS} settings in all")
    s.add_argument("--min-samples", type=cluster_arg, nargs="+", default=[5, 10],
                   help=f"each 1 to {MAX_CLUSTER_PARAM:,}")
    s.add_argument("--selection", choices=("eom", "leaf"), nargs="+", default=["leaf"])
    s.add_argument("--fallback-factor", type=non_negative_float, nargs="+", default=[1.0, 2.0, 4.0])
    s.add_argument("--robots", type=robots_arg, default=16, help=f"robots per held-out seed, 1 to {MAX_ROBOTS}")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_sweep)


def _sets(args):
    from semnav.perception.evaluate import HeldOutSet

    seeds = tuple(args.town_seeds)
    return (HeldOutSet("suburban_unseen", "suburban", tuple(args.suburban_seeds)),
            HeldOutSet("urban", "urban", seeds), HeldOutSet("rural", "rural", seeds))


def _model_path(args) -> Path:
    from semnav.perception.classifier import default_model_path

    return Path(args.model) if args.model else default_model_path()


def _check_sizes(*lists, scans: int | None = None, settings: int | None = None) -> None:
    for name, values in lists:
        if len(values) > MAX_SEEDS:
            raise ConfigError(f"{name} lists {len(values)} values; at most {MAX_SEEDS}")
    if scans is not None and scans > MAX_SCANS:
        raise ConfigError(f"that drive is {scans:,} scans; at most {MAX_SCANS:,} are held in memory "
                          "(fewer seeds, robots or steps)")
    if settings is not None and settings > MAX_SETTINGS:
        raise ConfigError(f"the sweep has {settings:,} settings; at most {MAX_SETTINGS}")


def _train(args) -> int:
    from semnav.perception.config import ClusterConfig, DataConfig, PerceptionConfig, VAEConfig
    from semnav.perception.train import train_perception

    _check_sizes(("--seeds", args.seeds), ("--towns", args.towns),
                 scans=len(args.towns) * len(args.seeds) * args.robots * args.steps)
    cfg = PerceptionConfig(
        DataConfig(towns=tuple(args.towns), seeds=tuple(args.seeds), robots=args.robots, steps=args.steps,
                   sensor_model=args.sensor_model),
        VAEConfig(epochs=args.epochs, beta=args.beta, latent_dim=args.latent, label_weight=args.label_weight,
                  mask_channel=args.mask, full_share=args.full_share, fov_min=float(args.fov_min),
                  dropout_max=args.dropout_max),
        ClusterConfig(fit_points=args.fit_points, balance=not args.no_balance, min_cluster_size=args.min_cluster_size,
                      min_samples=args.min_samples, cluster_selection_method=args.selection,
                      label_prior=args.label_prior,
                      fallback_quantile=args.fallback_quantile, fallback_factor=args.fallback_factor,
                      masked_share=args.masked_share if args.mask else 0.0))
    clf = train_perception(cfg, args.out, command=_train_command(args), vae_from=args.vae_from,
                           progress=not args.no_progress)
    m = clf.manifest["metrics"]
    print(json.dumps({"out": args.out, "model": clf.config.vae.kind, "vae_val_mse": m["vae_val_mse"],
                      **m["clusters"], "train_macro_recall": m["train"]["macro_recall"]}))
    return 0


def _train_command(args) -> str:
    """The full command that rebuilds this model (recorded in its manifest)."""
    parts = ["semnav perception train", f"--out {args.out}", "--towns " + " ".join(args.towns),
             "--seeds " + " ".join(map(str, args.seeds)), f"--robots {args.robots}", f"--steps {args.steps}",
             f"--epochs {args.epochs}", f"--beta {args.beta}", f"--label-weight {args.label_weight}", f"--latent {args.latent}",
             f"--fit-points {args.fit_points}", f"--min-cluster-size {args.min_cluster_size}",
             f"--min-samples {args.min_samples}", f"--selection {args.selection}",
             f"--label-prior {args.label_prior}",
             f"--fallback-quantile {args.fallback_quantile}", f"--fallback-factor {args.fallback_factor}"]
    if args.no_balance:
        parts.append("--no-balance")
    if args.mask:
        parts.append(f"--mask --full-share {args.full_share} --fov-min {args.fov_min} --dropout-max "
                     f"{args.dropout_max} --masked-share {args.masked_share}")
    if args.sensor_model:
        parts.append("--sensor-model")
    if args.vae_from:
        parts.append(f"--vae-from {args.vae_from}")
    return " ".join(parts)


def _eval(args) -> int:
    from semnav.perception.classifier import BehaviorClassifier
    from semnav.perception.evaluate import run_eval

    if args.real:
        return _eval_real(args)

    _check_sizes(("--suburban-seeds", args.suburban_seeds), ("--town-seeds", args.town_seeds),
                 scans=max(len(args.suburban_seeds), len(args.town_seeds)) * args.robots * args.steps)
    clf = BehaviorClassifier.load(_model_path(args))
    summary = run_eval(clf, args.out, _sets(args), args.robots, args.steps, ceiling=args.ceiling,
                       progress=not args.no_progress, fovs=tuple(float(f) for f in args.fov),
                       sensor=args.sensor_model, dropout=args.dropout, dropout_seed=args.dropout_seed)
    for name, m in summary["sets"].items():
        noise = f"  noise {m['noise_share']:.4f}" if "noise_share" in m else ""  # the kNN ceiling has none
        print(f"{name:24s} macro recall {m['macro_recall']:.3f}  non-adjacent {m['non_adjacent_share']:.4f}  "
              f"unlabeled {m['unlabeled_share']:.4f}{noise}  ({m['scans']} scans)")
    if len(args.fov) > 1:
        for fov, m in summary["by_fov"].items():
            ceiling = (f"  5-NN ceiling {m['knn_ceiling_macro_recall']:.3f}" if "knn_ceiling_macro_recall" in m
                       else "")
            print(f"mean over sets at {fov:>3s} deg: macro recall {m['macro_recall']:.3f}  "
                  f"noise {m['noise_share']:.4f}{ceiling}")
    print(f"written to {args.out}/eval.json, eval.md, eval.csv, confusion_*.png")
    return 0


def _eval_real(args) -> int:
    from semnav.artifacts import atomic_path
    from semnav.perception.classifier import BehaviorClassifier
    from semnav.perception.real import evaluate_real, summary_lines

    clf = BehaviorClassifier.load(_model_path(args))
    result = evaluate_real(clf)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with atomic_path(Path(args.out) / "real.json") as tmp:
        Path(tmp).write_text(json.dumps(result, indent=1) + "\n")
    print("\n".join(summary_lines(result)))
    print(f"written to {args.out}/real.json")
    return 0


def _eval3d(args) -> int:
    import sys

    from semnav.artifacts import atomic_path
    from semnav.perception.classifier import BehaviorClassifier
    from semnav.perception.eval3d import Perception3DConfig, evaluate_3d, summary_table
    from semnav.perception.evaluate import DEFAULT_SETS
    from semnav.sim3d.lidar import PATTERNS

    by_town = {s.town: s for s in DEFAULT_SETS}
    towns = [t.strip() for t in args.towns.split(",") if t.strip()]
    patterns = [p.strip() for p in args.lidar.split(",") if p.strip()]
    for t in towns:
        if t not in by_town:
            raise ConfigError(f"unknown town {t!r} in --towns; expected some of {', '.join(by_town)}")
    for p in patterns:
        if p not in PATTERNS:
            raise ConfigError(f"unknown LiDAR pattern {p!r} in --lidar; expected some of {', '.join(PATTERNS)}")
    if not towns or not patterns:
        raise ConfigError("--towns and --lidar must each name at least one entry")
    cfg = Perception3DConfig(sets=tuple(by_town[t] for t in towns), robots=args.robots, steps=args.steps,
                             every=args.every, patterns=tuple(patterns))
    clf = BehaviorClassifier.load(_model_path(args))
    result = evaluate_3d(clf, cfg, progress=not args.no_progress and sys.stderr.isatty())
    if args.out:
        with atomic_path(args.out) as tmp:
            Path(tmp).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result) if args.json else "\n".join(summary_table(result)))
    return 0


def _sweep(args) -> int:
    from semnav.perception.sweep import sweep

    _check_sizes(settings=len(args.min_cluster_size) * len(args.min_samples) * len(args.selection)
                 * len(args.fallback_factor))
    rows = sweep(_model_path(args), args.out, args.min_cluster_size, args.min_samples, args.selection,
                 args.fallback_factor, robots=args.robots, progress=not args.no_progress)
    print(f"{len(rows)} settings written to {args.out}/sweep.md, sweep.csv, sweep.json")
    return 0
