"""The real 2D LiDAR evaluation set (issue 16, point 4): public SLAM-corrected CARMEN logs
of four buildings, converted to the ScanSpec and labelled geometrically from a map of each
place by `scripts/label_real2d.py` (its docstring gives the rules; the source, licence and
citations are in `semnav/data/real2d/README.md`).

`evaluate_real(clf)` scores a classifier on every recording: macro recall over the
behaviours the labels contain, recall per behaviour, noise share (scans outside every
learned cluster), unknown share, and `bridge_share`, the share of scans given a bridge
behaviour (there is no bridge in any of these buildings).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from semnav.artifacts import load_npz
from semnav.errors import SemnavError
from semnav.vocabulary import BEHAVIOURS

RECORDINGS = ("intel", "aces", "csail", "fhw")
BRIDGE = [BEHAVIOURS.index(b) for b in ("approach_bridge", "on_bridge", "exit_bridge")]


@dataclass(frozen=True)
class RealRecording:
    """One labelled recording: raw REP-117 scans (N, n_beams) (NaN unseen or invalid), the
    beams its sensor covers (n_beams,), behaviour ids (N,) (-1 unlabelled), poses (N, 3)
    and its manifest."""

    name: str
    scans: np.ndarray
    seen: np.ndarray
    behaviour: np.ndarray
    pose: np.ndarray
    manifest: dict


def real_folder() -> Path:
    return Path(str(resources.files("semnav") / "data" / "real2d"))


def load_recording(name: str, folder: str | Path | None = None) -> RealRecording:
    folder = real_folder() if folder is None else Path(folder)
    path = folder / f"{name}.npz"
    if not path.is_file():
        raise SemnavError(f"no real recording {path}; rebuild the set with `python scripts/label_real2d.py`")
    a = load_npz(path)
    return RealRecording(name, np.asarray(a["scans"]), np.asarray(a["seen"], dtype=bool),
                         np.asarray(a["behaviour"], dtype=np.int64), np.asarray(a["pose"]),
                         json.loads(str(a["manifest"])))


def evaluate_real(clf, names: tuple[str, ...] = RECORDINGS, folder: str | Path | None = None) -> dict:
    """Per recording and over all of them: macro recall (behaviours present), recall per
    behaviour, noise_share, unknown_share, bridge_share, scans and labelled scans. The
    sensor's field of view goes to the classifier as its validity mask."""
    from semnav.perception.evaluate import confusion, metrics

    out: dict = {"model": clf.manifest.get("name", "?"), "recordings": {}}
    truth_all, pred_all, noise_all = [], [], []
    for name in names:
        rec = load_recording(name, folder)
        pred = clf.predict(rec.scans, np.broadcast_to(rec.seen, rec.scans.shape))
        lab = rec.behaviour >= 0
        m = metrics(confusion(rec.behaviour[lab], pred.behaviour[lab]))
        m.update(noise_share=float(np.mean(pred.noise)), bridge_share=float(np.mean(np.isin(pred.behaviour, BRIDGE))),
                 unknown_share=float(np.mean(pred.behaviour < 0)), labelled=int(lab.sum()),
                 all_scans=int(len(rec.scans)), description=rec.manifest.get("description", ""))
        out["recordings"][name] = m
        truth_all.append(rec.behaviour[lab])
        pred_all.append(pred.behaviour[lab])
        noise_all.append(pred.noise)
    pb = np.concatenate(pred_all)
    m = metrics(confusion(np.concatenate(truth_all), pb))
    m.update(noise_share=float(np.mean(np.concatenate(noise_all))), bridge_share=float(np.mean(np.isin(pb, BRIDGE))))
    out["all"] = m
    return out


def summary_lines(result: dict) -> list[str]:
    lines = []
    for name, m in [*result["recordings"].items(), ("all", result["all"])]:
        present = {b: r for b, r in m["recall"].items() if r is not None}
        per = ", ".join(f"{b} {r:.2f}" for b, r in present.items())
        lines.append(f"{name:8s} macro recall {m['macro_recall']:.3f}  noise {m['noise_share']:.3f}  "
                     f"bridge {m['bridge_share']:.3f}  ({m['scans']} labelled)  {per}")
    return lines
