"""3D validation cells: the semantic method on the car, on missions the tables do not use.

    python scripts/val3d.py dynamic:short,static:long,suburban:long:rotation:15 [--seed 1] [--n 10] [--out F.json]

Each cell is `condition:plan[:distortion]` (conditions of `semnav.experiments.transfer`;
the distortion defaults to the tables' 30 deg skew). The tables draw their missions with
seed 0; validation uses other seeds (1 by default), so that a change can be chosen here
and reported on the tables. Prints success and the judged reasons per cell; `--out`
writes every mission's reason as JSON.
"""

from __future__ import annotations

import argparse
import collections
import json
import time

from semnav.experiments import transfer as T
from semnav.experiments.methods import method_factory


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cells", help="comma-separated condition:plan[:distortion]")
    parser.add_argument("--seed", type=int, default=1, help="mission seed (the tables use 0)")
    parser.add_argument("--n", type=int, default=10, help="missions per cell")
    parser.add_argument("--out", help="JSON file for every mission's reason")
    args = parser.parse_args()
    if args.seed == 0:
        parser.error("mission seed 0 is the tables' own: validate on another")
    out = {}
    for cell in args.cells.split(","):
        condition, plan, *rest = cell.split(":", 2)
        distortion = rest[0] if rest else T.SKEW30
        start = time.time()
        _, omap, _ = T.condition_world(condition)
        missions = T.car_missions(condition, plan, args.seed, args.n)
        given = [T.car_given(omap, m, i, args.seed, distortion) for i, m in enumerate(missions)]
        make = method_factory("semantic", "car")
        rows = T.run_missions_3d(T.condition_simulator(condition, T.TRANSFER_SIM), omap, missions,
                                 [make() for _ in missions], given, list(range(args.n)), distortion)
        out[cell] = [r["reason"] for r in rows]
        reasons = dict(collections.Counter(out[cell]))
        print(f"{cell:32s} {sum(r['success'] for r in rows)}/{args.n}  {reasons}  {time.time() - start:.0f} s",
              flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
