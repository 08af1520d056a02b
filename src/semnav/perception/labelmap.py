"""The label map of paper III-C: each HDBSCAN cluster -> one vocabulary label (many-to-one).

In simulation the map is proposed from the ground-truth majority of each cluster's fitted
members; for real data a person edits the JSON file, and the edited file is what the
classifier uses. The file is a list of {cluster, label, support, purity}; `label` may also
be "unknown" to silence a cluster that means nothing useful.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semnav.errors import SemnavError
from semnav.vocabulary import BEHAVIOUR_ID, BEHAVIOURS, N_BEHAVIOURS

UNKNOWN = "unknown"
UNKNOWN_ID = -1
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ClusterLabel:
    """One row of the label map."""

    cluster: int  # HDBSCAN cluster id (0..n_clusters-1)
    label: str  # a vocabulary behaviour, or "unknown"
    support: int  # fitted points in the cluster
    purity: float  # share of those points whose ground truth is `label` (NaN for real data)


class LabelMap:
    """cluster id -> behaviour id (-1 for unknown), with the rows it was built from."""

    def __init__(self, rows: list[ClusterLabel], n_clusters: int, source: str = "label map") -> None:
        ids = sorted(r.cluster for r in rows)
        if ids != list(range(n_clusters)):
            missing = sorted(set(range(n_clusters)) - set(ids))
            extra = sorted(set(ids) - set(range(n_clusters)) | {i for i in ids if ids.count(i) > 1})
            raise SemnavError(f"{source} must list each of the model's {n_clusters} clusters once; "
                              f"missing {missing}, unexpected or repeated {extra}")
        for r in rows:
            if r.label != UNKNOWN and r.label not in BEHAVIOUR_ID:
                raise SemnavError(f"{source}: cluster {r.cluster} has unknown label {r.label!r}; "
                                  f"expected one of {', '.join(BEHAVIOURS)} or {UNKNOWN!r}")
        self.rows = sorted(rows, key=lambda r: r.cluster)
        # Index n_clusters (the last entry) is what cluster -1 (noise) maps to.
        self.table = np.array([BEHAVIOUR_ID.get(r.label, UNKNOWN_ID) for r in self.rows] + [UNKNOWN_ID],
                              dtype=np.int64)

    @classmethod
    def propose(cls, cluster: np.ndarray, behaviour: np.ndarray, n_clusters: int,
                weights: np.ndarray | None = None) -> "LabelMap":
        """Majority ground-truth behaviour of each cluster's members (cluster -1 ignored),
        each member of behaviour b counting weights[b] (default 1); purity is the winner's
        weighted share."""
        cluster = np.asarray(cluster, dtype=np.int64)
        behaviour = np.asarray(behaviour, dtype=np.int64)
        w = np.ones(N_BEHAVIOURS) if weights is None else np.asarray(weights, dtype=float)
        keep = cluster >= 0
        counts = np.zeros((n_clusters, N_BEHAVIOURS), dtype=np.int64)
        np.add.at(counts, (cluster[keep], behaviour[keep]), 1)
        weighted = counts * w
        rows = []
        for c in range(n_clusters):
            total = int(counts[c].sum())
            best = int(np.argmax(weighted[c]))
            rows.append(ClusterLabel(c, BEHAVIOURS[best] if total else UNKNOWN, total,
                                     round(float(weighted[c, best] / weighted[c].sum()), 4) if total else 0.0))
        return cls(rows, n_clusters, "proposed label map")

    def __call__(self, cluster: np.ndarray) -> np.ndarray:
        """Behaviour ids (-1 unknown) of cluster ids (-1 noise)."""
        return self.table[np.where(np.asarray(cluster) < 0, len(self.rows), cluster)]

    def to_json(self) -> dict:
        return {"format_version": FORMAT_VERSION,
                "help": "Edit 'label' to relabel a cluster: one of the vocabulary behaviours or 'unknown'. "
                        "support = fitted scans in the cluster, purity = share of them whose ground truth "
                        "is the proposed label.",
                "vocabulary": list(BEHAVIOURS),
                "clusters": [{"cluster": r.cluster, "label": r.label, "support": r.support, "purity": r.purity}
                             for r in self.rows]}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path, n_clusters: int) -> "LabelMap":
        path = Path(path)
        if not path.is_file():
            raise SemnavError(f"{path} is missing")
        try:
            doc = json.loads(path.read_text())
            rows = [ClusterLabel(int(e["cluster"]), str(e["label"]), int(e.get("support", 0)),
                                 float(e.get("purity", float("nan")))) for e in doc["clusters"]]
        except (json.JSONDecodeError, UnicodeDecodeError, OSError, KeyError, TypeError, ValueError,
                AttributeError, RecursionError) as e:
            raise SemnavError(f"{path} is corrupt or not a label map: {' '.join(str(e).split())}") from e
        return cls(rows, n_clusters, str(path))

    def purity(self) -> float:
        """Support-weighted mean purity over the clusters."""
        support = np.array([r.support for r in self.rows], dtype=float)
        purity = np.array([r.purity for r in self.rows], dtype=float)
        return float((support * purity).sum() / max(support.sum(), 1.0))
