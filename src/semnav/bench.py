"""`semnav bench NAME`: speed and memory benchmarks, each against a plain reference
implementation measured in the same run. `--json` prints one JSON object."""

from __future__ import annotations

import importlib
import importlib.util
import json

# name -> "module:function"; each function takes quick: bool and returns a dict.
BENCHES: dict[str, str] = {
    "lidar": "semnav.sensors.bench:bench_lidar",
    "sim": "semnav.sim.bench:bench_sim",
    "classify": "semnav.perception.bench:bench_classify",
    "train": "semnav.policy.bench:bench_train",
    "pc2scan": "semnav.sensors.bench:bench_pc2scan",
    "lidar3d": "semnav.sim3d.bench:bench_lidar3d",
    "sim3d": "semnav.sim3d.bench:bench_sim3d",
    "safety": "semnav.nav.bench:bench_safety",
}


def _available() -> list[str]:
    out = []
    for name, target in BENCHES.items():
        module = target.split(":")[0]
        if importlib.util.find_spec(module) is not None:
            out.append(name)
    return out


def register(sub) -> None:
    p = sub.add_parser("bench", help="speed benchmarks (JSON with --json)",
                       description="Benchmarks that compare a fast path with its reference implementation.")
    p.add_argument("name", choices=_available(), help="what to benchmark")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="a short run (for smoke tests)")
    p.set_defaults(func=run)


def run(args) -> int:
    module, fn = BENCHES[args.name].split(":")
    result = getattr(importlib.import_module(module), fn)(quick=args.quick)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:28s} {v}")
    return 0
