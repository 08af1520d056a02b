"""Held-out evaluation of a perception model (paper IV-B, Fig. 5): a row-normalised
confusion matrix over the eleven behaviours plus an `unlabeled` column, per-class recall,
macro recall, and the share of scans that land in a behaviour not adjacent in sequence to
the true one (semnav.vocabulary.are_adjacent): the mistakes that hurt navigation.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semnav.artifacts import atomic_path
from semnav.perception.classifier import BehaviorClassifier
from semnav.perception.dataset import collect_scans
from semnav.vocabulary import BEHAVIOURS, N_BEHAVIOURS, are_adjacent

COLUMNS = list(BEHAVIOURS) + ["unlabeled"]
# [i, j] is True when predicting j for truth i is a mistake into a non-adjacent behaviour.
NON_ADJACENT = np.array([[not are_adjacent(a, b) for b in BEHAVIOURS] for a in BEHAVIOURS])


@dataclass(frozen=True)
class HeldOutSet:
    """Scans of one held-out drive: a town and its seeds."""

    name: str
    town: str
    seeds: tuple[int, ...]


DEFAULT_SETS = (HeldOutSet("suburban_unseen", "suburban", (100, 101)),
                HeldOutSet("urban", "urban", (0, 1)),
                HeldOutSet("rural", "rural", (0, 1)))


def confusion(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """(11, 12) counts: rows ground truth, columns prediction (last column: unknown)."""
    truth = np.asarray(truth, dtype=np.int64)
    pred = np.where(np.asarray(pred) < 0, N_BEHAVIOURS, pred).astype(np.int64)
    counts = np.zeros((N_BEHAVIOURS, N_BEHAVIOURS + 1), dtype=np.int64)
    np.add.at(counts, (truth, pred), 1)
    return counts


def metrics(counts: np.ndarray) -> dict:
    """Recall per class (None where the class has no scans), macro recall over present
    classes, unknown share (`unlabeled_share`, also as `unknown_share`, the name replay and
    the ROS 2 node use) and non-adjacent mistake share of all scans."""
    support = counts.sum(axis=1)
    total = int(support.sum())
    recall = {b: (float(counts[i, i] / support[i]) if support[i] else None) for i, b in enumerate(BEHAVIOURS)}
    present = [r for r in recall.values() if r is not None]
    non_adjacent = int((counts[:, :N_BEHAVIOURS] * NON_ADJACENT).sum())
    return {"scans": total, "support": {b: int(s) for b, s in zip(BEHAVIOURS, support)}, "recall": recall,
            "macro_recall": float(np.mean(present)) if present else float("nan"),
            "accuracy": float(np.trace(counts[:, :N_BEHAVIOURS]) / max(total, 1)),
            "unlabeled_share": float(counts[:, N_BEHAVIOURS].sum() / max(total, 1)),
            "unknown_share": float(counts[:, N_BEHAVIOURS].sum() / max(total, 1)),
            "non_adjacent_share": float(non_adjacent / max(total, 1))}


def evaluate_scans(clf: BehaviorClassifier, scans: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, dict]:
    """Confusion counts and `metrics`, plus `noise_share` (issue 16): the share of scans
    outside every learned cluster (HDBSCAN noise; labelled by the fallback or unknown)."""
    pred = clf.predict(scans)
    counts = confusion(truth, pred.behaviour)
    return counts, {**metrics(counts), "noise_share": float(np.mean(pred.noise))}


class KnnCeiling:
    """A supervised reference, not the method: k-nearest-neighbour vote over raw normalised
    scans with their ground-truth labels (a behaviour-balanced subsample of the model's own
    training drives, drawn as the HDBSCAN subsample is).
    What it cannot separate from one scan, no clustering of one scan will: it estimates how
    much of the confusion is in the data (labels that the scan does not determine).

    Per field of view (issue 16): `predict(scans, fov)` votes among training scans seen
    through the same forward-facing sector (the unseen beams zeroed in both, so the
    distance is over the seen beams only): the ceiling of one scan of that sensor."""

    def __init__(self, clf: BehaviorClassifier, k: int = 5, points: int = 40000, progress: bool = True) -> None:
        from semnav.perception.dataset import fit_subsample, training_scans

        train = training_scans(clf.config.data, clf.spec, progress)
        idx = fit_subsample(train["behaviour"], points, balance=True, seed=0)
        self.spec, self.k = clf.spec, k
        self._scans, self._labels = train["scans"][idx], train["behaviour"][idx]
        self._knn: dict[float, object] = {}

    def _features(self, scans: np.ndarray, fov: float) -> np.ndarray:
        from semnav.perception.dataset import normalise, normalise_masked

        if fov >= 360.0:
            return normalise(scans, self.spec)
        x, _ = normalise_masked(scans, self.spec, self.spec.fov_mask(np.radians(fov)))
        return x

    def predict(self, scans: np.ndarray, fov: float = 360.0) -> np.ndarray:
        from sklearn.neighbors import KNeighborsClassifier

        if fov not in self._knn:
            self._knn[fov] = KNeighborsClassifier(self.k).fit(self._features(self._scans, fov), self._labels)
        return self._knn[fov].predict(self._features(scans, fov))


def fov_scans(scans: np.ndarray, spec, fov_deg: float) -> np.ndarray:
    """The scans a forward-facing sensor of `fov_deg` degrees gives: beams outside its field
    of view are NaN (REP-117 invalid; `semnav ingest` marks them so too)."""
    if fov_deg >= 360.0:
        return scans
    seen = spec.fov_mask(np.radians(fov_deg))
    return np.where(seen, scans, np.nan).astype(scans.dtype)


def dropout_scans(scans: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """`scans` with each beam lost (NaN: REP-117 "no reading") independently with
    probability `share` (issue 17: a driver's dropouts). Beams already NaN stay NaN."""
    if share <= 0.0:
        return scans
    lost = rng.random(scans.shape) < share
    return np.where(lost, np.nan, scans).astype(scans.dtype)


def set_name(name: str, fov_deg: float) -> str:
    """A held-out set's row name: `name` at 360 degrees (as before issue 16), else
    `name@<fov>deg`."""
    return name if fov_deg >= 360.0 else f"{name}@{fov_deg:g}deg"


def run_eval(clf: BehaviorClassifier, out: str | Path, sets: tuple[HeldOutSet, ...] = DEFAULT_SETS,
             robots: int = 32, steps: int = 500, ceiling: bool = False, progress: bool = True,
             fovs: tuple[float, ...] = (360.0,), sensor: bool = False, dropout: float = 0.0,
             dropout_seed: int = 0) -> dict:
    """Collect each held-out set, classify it, and write per set `confusion_<name>.png/json`
    and a summary `eval.json`, `eval.md`, `eval.csv` in `out`. With `ceiling`, each set is
    also scored by the supervised KnnCeiling reference (rows `<name>/knn_ceiling`).
    fovs: fields of view in degrees (issue 16): each set is also scored as a forward-facing
    sensor of that field of view would see it (rows `<name>@<fov>deg`), and `by_fov` holds
    the mean over sets of macro recall and noise share per field of view. sensor: collect
    the sets with the sensor model (semnav.sensors.sensor_model) instead of ideal scans.
    dropout: each beam of every scored scan is lost (NaN) with this probability (issue 17),
    drawn from a generator seeded by (dropout_seed, set, field of view). With `ceiling`, the
    supervised reference is scored at every field of view on the same scans (rows
    `<row>/knn_ceiling`; it is fitted on whole scans, so dropouts cost it too)."""
    from semnav.perception.plots import confusion_figure
    from semnav.sensors.sensor_model import SensorModelConfig

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"model": clf.manifest.get("name", "?"), "robots": robots, "steps": steps, "sensor_model": sensor,
               "fovs": list(fovs), "dropout": dropout, "dropout_seed": dropout_seed, "sets": {}}
    reference = KnnCeiling(clf, progress=progress) if ceiling else None
    for k, (s, fov) in enumerate((s, fov) for s in sets for fov in fovs):
        if fov == fovs[0]:
            data = collect_scans(s.town, s.seeds, robots, steps, collect_seed=7, spec=clf.spec, progress=progress,
                                 sensor=SensorModelConfig() if sensor else None)
        rng = np.random.default_rng([dropout_seed, k])
        scans = dropout_scans(fov_scans(data["scans"], clf.spec, fov), dropout, rng)
        counts, m = evaluate_scans(clf, scans, data["behaviour"])
        norm = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
        m.update(town=s.town, seeds=list(s.seeds), fov=fov)
        name = set_name(s.name, fov)
        summary["sets"][name] = m
        if reference is not None:
            km = metrics(confusion(data["behaviour"], reference.predict(scans, fov)))
            summary["sets"][f"{name}/knn_ceiling"] = {**km, "town": s.town, "seeds": list(s.seeds), "fov": fov,
                                                      "reference": True}
        stem = name.replace("@", "_")
        with atomic_path(out / f"confusion_{stem}.json") as tmp:
            tmp.write_text(json.dumps({"rows": list(BEHAVIOURS), "columns": COLUMNS, "counts": counts.tolist(),
                                       "normalised": np.round(norm, 5).tolist(), **m}, indent=1) + "\n")
        with atomic_path(out / f"confusion_{stem}.png") as tmp:
            confusion_figure(norm, list(BEHAVIOURS), COLUMNS, tmp,
                             f"{s.name} ({s.town} seeds {', '.join(map(str, s.seeds))}, {fov:g} deg): "
                             f"macro recall {m['macro_recall']:.3f}")
    summary["by_fov"] = {f"{fov:g}": {"macro_recall": float(np.mean([m["macro_recall"] for m in rows])),
                                      "noise_share": float(np.mean([m["noise_share"] for m in rows])),
                                      "sets": len(rows)}
                         for fov in fovs
                         if (rows := [m for m in summary["sets"].values() if m.get("fov") == fov and "noise_share" in m])}
    for fov, entry in summary["by_fov"].items():
        ref = [m["macro_recall"] for m in summary["sets"].values() if m.get("reference") and f"{m['fov']:g}" == fov]
        if ref:
            entry["knn_ceiling_macro_recall"] = float(np.mean(ref))
    with atomic_path(out / "eval.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1) + "\n")
    header = ["set", "scans", "macro_recall", "non_adjacent_share", "unlabeled_share", "noise_share", *BEHAVIOURS]
    rows = [[name, m["scans"], f"{m['macro_recall']:.4f}", f"{m['non_adjacent_share']:.4f}",
             f"{m['unlabeled_share']:.4f}", f"{m['noise_share']:.4f}" if "noise_share" in m else "",
             *("" if m["recall"][b] is None else f"{m['recall'][b]:.3f}"
                                              for b in BEHAVIOURS)]
            for name, m in summary["sets"].items()]
    with atomic_path(out / "eval.csv") as tmp, open(tmp, "w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(map(str, r)) + " |"
                                                                       for r in rows]
    with atomic_path(out / "eval.md") as tmp:
        tmp.write_text("\n".join(md) + "\n")
    return summary
