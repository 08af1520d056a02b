"""Issue 19's rule audit: the semantic navigator with one tuned rule switched off, against
the navigator as shipped, on the same missions (the held-out sets of
`semnav.experiments.reproduce`, or a 2D table's cells).

    python scripts/rule_audit.py run --rules reference,skip --table heldout --trials 10
    python scripts/rule_audit.py compare --table heldout --trials 10

Each rule names the config that switches it off (`ABLATIONS`) and the plans on which it
can act at all (a rule of facades cannot fire on a plan that never goes round a building);
an ablation runs only those missions, and is compared with the reference's records of the
same missions. Records go to `runs/rule_audit/<table>/<rule>/<trial key>.json`, one per
mission, so a killed run resumes. One worker: cells run one after another in this process.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from semnav.experiments.conditions import condition_missions, condition_scene
from semnav.experiments.reproduce import ReproduceConfig, table_trials
from semnav.experiments.runner import run_missions
from semnav.maps.distortions import parse_distortions
from semnav.maps.plan import Plan
from semnav.nav.navigator import NavigatorConfig, SemanticNavigator, default_models
from semnav.vocabulary import (ALONG_BUILDING, AROUND_BUILDING, ENTER_INTERSECTION, EXIT_INTERSECTION, ROAD)

OUT = Path("runs/rule_audit")


def _goals(plan: Plan) -> list[str]:
    return [s.goal for s in plan.steps]


def _rounds_building(plan: Plan) -> bool:
    """The plan goes along a facade, round its corner and along the next (rounding_senses)."""
    g = [plan.steps[0].start] + _goals(plan)
    return any(g[k:k + 3] == [ALONG_BUILDING, AROUND_BUILDING, ALONG_BUILDING] for k in range(len(g) - 2))


@dataclass(frozen=True)
class Ablation:
    """A rule, the navigator config without it, and the plans on which it can act."""

    what: str
    off: Callable[[NavigatorConfig], NavigatorConfig]
    acts_on: Callable[[Plan], bool] = lambda plan: True


def _cursor(**kw):
    return lambda c: replace(c, cursor=replace(c.cursor, **kw))


def _facade(**kw):
    return lambda c: replace(c, facade=replace(c.facade, **kw))


ABLATIONS: dict[str, Ablation] = {
    "reference": Ablation("the navigator as shipped", lambda c: c),
    "skip": Ablation("SKIP: a later step's goal counts past a missed road", _cursor(skip_ahead=0),
                     lambda p: ROAD in _goals(p)[:-1]),
    "heading_gate": Ablation("bridge/junction entries count only while travelling near the bearing",
                             _cursor(heading_tolerance=None)),
    "returned_too_soon": Ablation("a corner read again < 2 s after rounding it is that corner",
                                  _cursor(return_dwell=0.0), lambda p: AROUND_BUILDING in _goals(p)),
    "undo_bend": Ablation("UNDO_BEND: a crossing with < 3 open arms was a road bend",
                          _cursor(junction_arms=0), lambda p: EXIT_INTERSECTION in _goals(p)),
    "passed_final_unnamed": Ablation("PASSED_FINAL_UNNAMED: 6 s beyond the final region ends the plan",
                                     _cursor(beyond_time=None)),
    "facade_identify": Ablation("FACADE_BEYOND_CORNER and BACKTRACK: which facade the robot met",
                                _facade(identify=False), _rounds_building),
    "backtrack": Ablation("BACKTRACK: go back to the plan's first facade for up to 15 s",
                          _facade(backtrack_time=None), _rounds_building),
    "rounding": Ablation("CORNER_BEHIND / FINAL_FACADE / ROUNDED_TOO_FAR (all rounding rules)",
                         _facade(max_rounding=None), lambda p: _rounds_building(p) and _goals(p)[-1] == ALONG_BUILDING),
    "rounded_too_far": Ablation("ROUNDED_TOO_FAR only (a half turn cannot be exceeded)",
                                _facade(max_rounding=np.pi),
                                lambda p: _rounds_building(p) and _goals(p)[-1] == ALONG_BUILDING),
    "facade_middle": Ablation("settling ends level with a final facade's middle", _facade(middle=False),
                              lambda p: _goals(p)[-1] == ALONG_BUILDING),
    "facade_steer": Ablation("steer along the wall in the plan's sense", _facade(steer=False), _rounds_building),
    "facade_guard": Ablation("turn round a robot travelling against the sense", _facade(guard=False),
                             _rounds_building),
    "open_way": Ablation("hand the policy the open way nearest the bearing on roads and cores",
                         lambda c: replace(c, steering=replace(c.steering, open_way=False))),
    "lost_watchdog": Ablation("give up after 60 s in an unrelated behaviour (off: 1e9 s)",
                              lambda c: replace(c, watchdog=replace(c.watchdog, lost_time=1e9))),
}


def trial_groups(table: str, trials: int, conditions: tuple[str, ...] = ()) -> dict[tuple, list]:
    """The semantic trials of `table` (of its `conditions` only, if any), by cell (missions
    of one cell run in one batch)."""
    groups: dict[tuple, list] = {}
    for t in table_trials(table, ReproduceConfig(trials=trials, methods=("semantic",))):
        if not conditions or t.condition in conditions:
            groups.setdefault(t.cell, []).append(t)
    return groups


def run(rule: str, table: str, trials: int, conditions: tuple[str, ...] = (), missions_of: str = "") -> None:
    """Run `rule`'s ablation on the missions it can act on (those of rule `missions_of`, if
    given: the reference on just the missions that an ablation runs)."""
    ablation = ABLATIONS[rule]
    config = ablation.off(NavigatorConfig())
    acts_on = ABLATIONS[missions_of or rule].acts_on
    classifier, policies = default_models()
    out = OUT / table / rule
    out.mkdir(parents=True, exist_ok=True)
    t_start, n_run = time.time(), 0
    for cell, group in trial_groups(table, trials, conditions).items():
        t0 = group[0]
        missions = condition_missions(t0.town, t0.clutter, t0.plan, t0.seed, trials)
        todo = [t for t in group if acts_on(missions[t.index].plan) and not (out / f"{t.key}.json").exists()]
        if not todo:
            continue
        world, omap, dynamic = condition_scene(t0.town, t0.clutter)
        results = run_missions(world, [missions[t.index] for t in todo],
                               lambda: SemanticNavigator(classifier, policies, config),
                               parse_distortions(t0.distortion), seed=t0.seed, omap=omap, progress=False,
                               mission_keys=[t.index for t in todo], dynamic=dynamic)
        for t, r in zip(todo, results):
            (out / f"{t.key}.json").write_text(json.dumps(r.summary()))
        n_run += len(todo)
        print(f"{rule} {cell[1]} {cell[2]}: {sum(r.success for r in results)}/{len(todo)} "
              f"({n_run} missions, {time.time() - t_start:.0f} s)", flush=True)


def mcnemar_p(lost: int, gained: int) -> float:
    """Two-sided exact McNemar (sign) test on the discordant pairs."""
    n = lost + gained
    if n == 0:
        return 1.0
    k = min(lost, gained)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)


def compare(table: str, trials: int) -> list[dict]:
    """Per rule: on the missions it ran, the reference's successes and the ablation's, the
    missions lost and gained by switching the rule off, the sign test, and per task."""
    keys = {t.key: t for group in trial_groups(table, trials).values() for t in group}
    ref = {k: json.loads(p.read_text()) for k in keys if (p := OUT / table / "reference" / f"{k}.json").exists()}
    rows = []
    for rule in ABLATIONS:
        if rule == "reference" or not (OUT / table / rule).exists():
            continue
        abl = {k: json.loads(p.read_text()) for k in keys if (p := OUT / table / rule / f"{k}.json").exists()}
        common = [k for k in abl if k in ref]
        lost = sum(ref[k]["success"] and not abl[k]["success"] for k in common)
        gained = sum(abl[k]["success"] and not ref[k]["success"] for k in common)
        lost_as: dict[str, int] = {}  # the ablation's failure reasons on the missions it lost
        for k in common:
            if ref[k]["success"] and not abl[k]["success"]:
                lost_as[abl[k]["reason"]] = lost_as.get(abl[k]["reason"], 0) + 1
        tasks: dict[str, list[int]] = {}
        for k in common:
            cell = f"{keys[k].plan}/{ref[k]['task']}" if table == "heldout" else f"{keys[k].condition} {keys[k].plan}"
            row = tasks.setdefault(cell, [0, 0, 0])  # per task on the held-out sets, per cell on a table
            row[0] += ref[k]["success"]
            row[1] += abl[k]["success"]
            row[2] += 1
        rows.append({"rule": rule, "what": ABLATIONS[rule].what, "n": len(common),
                     "with": sum(ref[k]["success"] for k in common), "without": sum(abl[k]["success"] for k in common),
                     "lost": lost, "gained": gained, "p": mcnemar_p(lost, gained), "lost_as": lost_as,
                     "by_task": tasks})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=("run", "compare"))
    parser.add_argument("--rules", default="reference", help=f"comma-separated, of {', '.join(ABLATIONS)}")
    parser.add_argument("--table", default="heldout", help="heldout, table1, table2 or table3")
    parser.add_argument("--trials", type=int, default=10, help="missions per cell")
    parser.add_argument("--conditions", default="", help="comma-separated conditions of the table (default: all)")
    parser.add_argument("--missions-of", default="", help="run only the missions this rule can act on")
    args = parser.parse_args()
    if args.action == "run":
        for rule in args.rules.split(","):
            run(rule, args.table, args.trials, tuple(c for c in args.conditions.split(",") if c), args.missions_of)
        return
    rows = compare(args.table, args.trials)
    (OUT / args.table / "compare.json").write_text(json.dumps(rows, indent=1))
    for r in rows:
        tasks = ", ".join(f"{t} {a}/{b} of {n}" for t, (a, b, n) in sorted(r["by_task"].items()))
        print(f"{r['rule']}: with {r['with']}/{r['n']}, without {r['without']}/{r['n']} "
              f"(lost {r['lost']}, gained {r['gained']}, p={r['p']:.3f}; lost as {r['lost_as']}); {tasks}")


if __name__ == "__main__":
    main()
