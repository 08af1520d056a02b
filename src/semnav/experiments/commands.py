"""`semnav reproduce`: the paper's tables and figures from one command."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from semnav.cliutil import int_in, seed_int

MAX_TRIALS = 1000  # missions per cell: 1,000 per cell of Table I is about 4 hours here

TABLE_COMMANDS = ("table1", "table2", "table3", "heldout")


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's Tables I-III and figures",
                       description="Run the paper's experiments on the shipped models. Tables are written as "
                                   "markdown, CSV and JSON beside the paper's numbers, with the trial count and a "
                                   "Wilson 95%% interval per cell; a killed run resumes where it stopped.")
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    helps = {
        "table1": "Table I: twelve map distortions in suburban, short and long plans, both methods",
        "table2": "Table II: suburban, urban and rural with 30 deg perspective skew",
        "table3": "Table III: original, static and dynamic clutter with 30 deg perspective skew",
        "heldout": "the held-out towns and mission seeds no rule was tuned on (reproduce.HELDOUT_*), four "
                   "distortions, both methods; --seed is ignored (the held-out mission seeds are fixed)",
        "confusion": "Fig. 5: the perception model's confusion matrices on held-out towns",
        "figures": "Fig. 1-style trajectories and a Fig. 8-style trajectory coloured by recognised behaviour",
        "all": "everything above",
    }
    for name, text in helps.items():
        q = what.add_parser(name, help=text, description=text)
        q.add_argument("--out", default="results", help="output folder (default results/)")
        if name in TABLE_COMMANDS + ("all",):
            trials = 25 if name == "heldout" else 50
            q.add_argument("--trials", type=int_in(1, MAX_TRIALS, "trials"), default=trials,
                           help=f"missions per cell, 1 to {MAX_TRIALS} (default {trials})")
            q.add_argument("--seed", type=seed_int, default=0, help="mission seed (default 0)")
            q.add_argument("--workers", type=int_in(1, 64, "workers"), default=None,
                           help=f"local worker processes, 1 to 64 (default: all cores, {os.cpu_count()})")
            q.add_argument("--backend", choices=("process", "ray"), default="process",
                           help="process pool (default) or Ray tasks (optional extra semnav[ray])")
            q.add_argument("--ray-address", default=None,
                           help="Ray cluster address, e.g. auto or ray://HEAD:10001 (default: $RAY_ADDRESS, else "
                                "a local Ray)")
            q.add_argument("--methods", default="semantic,baseline",
                           help="comma-separated methods (default semantic,baseline)")
        q.set_defaults(func=run)
    register_transfer(what)


def register_transfer(what) -> None:
    """Add `transfer` to the `semnav reproduce` subcommands (when the sim3d extra is installed)."""
    try:
        import semnav.experiments.transfer  # noqa: F401  (needs the sim3d extra)
    except ImportError:
        return
    from semnav.experiments.methods import method_names

    text = ("Tables I, II and III again in 3D: a car-like robot with a 32-channel LiDAR, on models trained in 2D "
            "only (needs the sim3d extra)")
    q = what.add_parser("transfer", help=text, description=text)
    q.add_argument("--out", default="results/transfer", help="output folder (default results/transfer)")
    q.add_argument("--tables", default="table1,table2,table3",
                   help="comma-separated: table1, table2, table3 (default all three)")
    q.add_argument("--trials", type=int_in(1, MAX_TRIALS), default=50,
                   help=f"missions per cell, 1 to {MAX_TRIALS} (default 50; the paper ran 10)")
    q.add_argument("--seed", type=seed_int, default=0, help="mission seed, 0 to 2^63-1 (default 0)")
    q.add_argument("--workers", type=int_in(1, 64), default=None,
                   help=f"local worker processes, 1 to 64 (default: all cores, {os.cpu_count()})")
    q.add_argument("--methods", default="semantic,baseline",
                   help=f"comma-separated, of {', '.join(method_names('car'))} (default semantic,baseline; semantic-car is "
                        "the navigator on the car's own policies)")
    q.add_argument("--lidar", choices=("spinning32", "mid360"), default="spinning32", help="LiDAR pattern")
    q.set_defaults(func=run_transfer_command)


def run_transfer_command(args) -> int:
    from dataclasses import replace

    from semnav.sim3d.lidar import LidarConfig
    from semnav.errors import ConfigError
    from semnav.experiments.methods import method_factory
    from semnav.experiments.transfer import TRANSFER_SIM, run_transfer

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        method_factory(m, "car")  # unknown names fail here, before any work
    cfg = replace(TRANSFER_SIM, lidar=LidarConfig.preset(args.lidar))  # every ray: the safety scan reads them
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    if not methods or not tables:
        raise ConfigError("--methods and --tables must each name at least one entry")
    run_transfer(methods, tables, args.trials, args.seed, args.workers, Path(args.out), cfg,
                 progress=sys.stderr.isatty())
    for t in tables:
        print(Path(args.out) / f"transfer_{t}.md")
    return 0


def _config(args):
    from semnav.errors import ConfigError
    from semnav.experiments.methods import method_names
    from semnav.experiments.reproduce import ReproduceConfig

    known = method_names("disk")
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in known]
    if unknown or not methods:
        raise ConfigError(f"unknown method {unknown[0] if unknown else '(none)'}; expected some of {', '.join(known)}")
    return ReproduceConfig(trials=args.trials, seed=args.seed, workers=args.workers, backend=args.backend,
                           ray_address=args.ray_address, methods=methods)


def run(args) -> int:
    from semnav.experiments.reproduce import reproduce_table

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty()
    todo = [args.what] if args.what != "all" else [*TABLE_COMMANDS, "confusion", "figures"]
    for what in todo:
        t0 = time.perf_counter()
        if what in TABLE_COMMANDS:
            reproduce_table(what, _config(args), out, progress=progress)
            print(f"wrote {out / (what + '.md')} (.csv, .json) in {time.perf_counter() - t0:.0f} s")
            print((out / f"{what}.md").read_text())
        elif what == "confusion":
            from semnav.perception.classifier import default_classifier
            from semnav.perception.evaluate import run_eval

            summary = run_eval(default_classifier(), out / "confusion", progress=progress)
            for name, m in summary["sets"].items():
                print(f"{name:16s} macro recall {m['macro_recall']:.3f}  non-adjacent mistakes "
                      f"{100 * m['non_adjacent_share']:.1f}%")
            print(f"wrote {out / 'confusion'} in {time.perf_counter() - t0:.0f} s")
        elif what == "figures":
            from semnav.experiments.figures import make_figures

            for path in make_figures(out / "figures"):
                print(f"wrote {path}")
    return 0
