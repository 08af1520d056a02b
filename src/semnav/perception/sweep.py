"""The HDBSCAN parameter sweep behind the ClusterConfig defaults: for each setting, refit
the clusters on the model's own training embeddings (same VAE) and report clusters found,
noise share, label purity, and held-out macro recall and non-adjacent mistake share."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from semnav.artifacts import atomic_path
from semnav.perception.classifier import BehaviorClassifier
from semnav.perception.dataset import collect_scans, normalise, training_scans
from semnav.perception.evaluate import DEFAULT_SETS, HeldOutSet, evaluate_scans
from semnav.perception.train import embed_all, fit_clusters


def sweep(model: str | Path, out: str | Path, min_cluster_size: list[int], min_samples: list[int],
          selection: list[str], fallback_factor: list[float], sets: tuple[HeldOutSet, ...] = DEFAULT_SETS,
          robots: int = 16, steps: int = 500, progress: bool = True) -> list[dict]:
    base = BehaviorClassifier.load(model)
    cfg = base.config
    train = training_scans(cfg.data, base.spec, progress)
    z = embed_all(base.encoder, normalise(train["scans"], base.spec))
    y = train["behaviour"]
    held = {s.name: collect_scans(s.town, s.seeds, robots, steps, collect_seed=7, spec=base.spec, progress=progress)
            for s in sets}
    rows = []
    grid = list(itertools.product(min_cluster_size, min_samples, selection))
    for mcs, ms, sel in tqdm(grid, desc="sweep", disable=not progress):
        ccfg = dataclasses.replace(cfg.cluster, min_cluster_size=mcs, min_samples=ms, cluster_selection_method=sel)
        clusters, label_map, stats = fit_clusters(z, y, ccfg)
        for f in fallback_factor:
            clusters.fallback_radius = clusters.default_radius(ccfg.fallback_quantile, f)
            fcfg = dataclasses.replace(ccfg, fallback_factor=f)
            clf = BehaviorClassifier(base.spec, dataclasses.replace(cfg, cluster=fcfg), base.weights, clusters,
                                     label_map)
            row = {"min_cluster_size": mcs, "min_samples": ms, "selection": sel, "fallback_factor": f,
                   **{k: stats[k] for k in ("n_clusters", "noise_share", "label_purity", "labels_covered")}}
            for name, d in held.items():
                _, m = evaluate_scans(clf, d["scans"], d["behaviour"])
                row[f"{name}/macro_recall"] = round(m["macro_recall"], 4)
                row[f"{name}/non_adjacent"] = round(m["non_adjacent_share"], 4)
                row[f"{name}/unlabeled"] = round(m["unlabeled_share"], 4)
            rows.append(row)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    header = list(rows[0])
    with atomic_path(out / "sweep.json") as tmp:
        tmp.write_text(json.dumps({"model": str(model), "robots": robots, "steps": steps, "rows": rows}, indent=1))
    with atomic_path(out / "sweep.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, header)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(f"{v:.4f}" if isinstance(v, (float, np.floating)) else str(v)
                                       for v in r.values()) + " |")
    with atomic_path(out / "sweep.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return rows
