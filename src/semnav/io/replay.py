"""Replay a recorded run through the live classifier (issue 7, part 4) and draw it as the
paper's Fig. 8: the trajectory over a reconstruction of the surroundings (scan end points
placed by the recorded poses), coloured by behaviour, with the behaviour timeline beside it.

The classifier and smoother are the live system's: the shipped default perception model
unless another is given, and `BehaviourSmoother` with the navigator's smoothing
(`semnav.nav.navigator.NavigatorConfig`).
Scans are fed one at a time in step order, as a robot would see them; the smoother starts
afresh wherever the recording jumps (a simulated robot respawned), as a new run would.

The validity mask (issue 16) travels with the scans: a beam the recording says its sensor
did not see (a per-scan `valid` array, or the manifest's `unseen_beams`, the beams outside
the field of view that `semnav ingest` lists) is read back as NaN, REP-117's "no reading",
so that the classifier's scan contract marks it invalid: a mask-channel model reads it
through its mask, never as the free space (range_max) the stored, sanitised scan holds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from semnav.artifacts import load_npz
from semnav.errors import SemnavError
from semnav.vocabulary import BEHAVIOURS

JUMP = 5.0  # m between consecutive poses that marks a new run (a respawn), not motion
# Issue 16: above this share of noise scans (outside every learned cluster, labelled by the
# nearest-cluster fallback or "unknown"), `semnav replay` warns and the ROS 2 node's
# diagnostics turn WARN: the recording is unlike anything the model was fitted on.
NOISE_WARN_SHARE = 0.3


@dataclass
class Run:
    """One robot's recording, in step order."""

    scans: np.ndarray  # (T, n_beams) m
    pose: np.ndarray  # (T, 3) x, y, yaw; NaN where unknown
    velocity: np.ndarray  # (T, 2) m/s, world frame; NaN where unknown
    time: np.ndarray  # (T,) s
    truth: np.ndarray | None  # (T,) ground-truth behaviour ids, where recorded
    manifest: dict
    valid: np.ndarray | None = None  # (T, n_beams) bool, beams the sensor saw (None: all)


def load_run(path: str | Path, robot: int = 0) -> Run:
    """Robot `robot`'s rows of a `semnav collect` or `semnav ingest` file."""
    data = load_npz(path)
    if "scans" not in data:
        raise SemnavError(f"{path} has no 'scans' array: not a semnav recording (arrays: {sorted(data)})")
    _check_recording(path, data)
    try:
        manifest = json.loads(str(data["manifest"])) if "manifest" in data else {}
    except (json.JSONDecodeError, RecursionError) as e:
        raise SemnavError(f"{path}: its manifest is not JSON ({' '.join(str(e).split())})") from None
    if not isinstance(manifest, dict):
        raise SemnavError(f"{path}: its manifest is not a JSON object")
    n = len(data["scans"])
    robots = data["robot"] if "robot" in data else np.zeros(n, dtype=np.int64)
    rows = np.flatnonzero(robots == robot)
    if rows.size == 0:
        raise SemnavError(f"{path} has no rows for robot {robot}; robots present: {np.unique(robots).tolist()}")
    step = data["step"][rows] if "step" in data else np.arange(rows.size)
    rows = rows[np.argsort(step, kind="stable")]
    if "time" in data and np.isfinite(data["time"][rows]).all():
        time = np.asarray(data["time"][rows], dtype=np.float64)
    else:
        dt = manifest.get("robot", {}).get("dt", 0.1)  # s; collect records its RobotConfig
        time = np.asarray(data["step"][rows] if "step" in data else np.arange(rows.size), dtype=np.float64) * dt
    pose = data["pose"][rows].astype(np.float64) if "pose" in data else np.full((rows.size, 3), np.nan)
    velocity = data["velocity"][rows].astype(np.float64) if "velocity" in data else np.full((rows.size, 2), np.nan)
    truth = data["behaviour"][rows].astype(np.int64) if "behaviour" in data else None
    valid = recorded_validity(path, data, manifest, rows)
    scans = data["scans"][rows]
    if valid is not None:
        scans = np.where(valid, scans, np.nan).astype(np.float32 if scans.dtype.kind != "f" else scans.dtype)
    return Run(scans, pose, velocity, time, truth, manifest, valid)


def recorded_validity(path, data: dict[str, np.ndarray], manifest: dict, rows: np.ndarray) -> np.ndarray | None:
    """(len(rows), n_beams) bool, the beams the recording's sensor saw: its `valid` array
    where it has one, AND the beams outside the manifest's `unseen_beams`; None when it
    records neither (every beam seen, as a simulated recording)."""
    n_beams = data["scans"].shape[1]
    valid = None
    if "valid" in data:
        valid = np.asarray(data["valid"][rows], dtype=bool)
    unseen = manifest.get("unseen_beams")
    if unseen:
        if not isinstance(unseen, list) or not all(isinstance(b, int) and not isinstance(b, bool)
                                                   and 0 <= b < n_beams for b in unseen):
            raise SemnavError(f"{path}: the manifest's 'unseen_beams' must list beam indices 0..{n_beams - 1}, "
                              f"got {str(unseen)[:80]}")
        covered = np.ones(n_beams, dtype=bool)
        covered[unseen] = False
        valid = np.broadcast_to(covered, (len(rows), n_beams)) if valid is None else valid & covered
    return None if valid is None else np.ascontiguousarray(valid)


# array -> (trailing shape, dtype kinds) a recording's arrays must have; each has one row per scan.
RECORDING_ARRAYS = {"scans": (None, "fiu"), "pose": ((3,), "fiu"), "velocity": ((2,), "fiu"), "time": ((), "fiu"),
                    "step": ((), "iu"), "robot": ((), "iu"), "behaviour": ((), "iu"), "valid": ("beams", "b")}


def _check_recording(path, data: dict[str, np.ndarray]) -> None:
    """Refuse a recording whose arrays cannot be read row by row (issue 17): wrong rank,
    kind or length. Non-finite ranges are legal (REP-117); the classifier sanitises them."""
    scans = data["scans"]
    if scans.ndim != 2 or scans.shape[0] == 0 or scans.shape[1] == 0 or scans.dtype.kind not in "fiu":
        raise SemnavError(f"{path}: 'scans' must be a non-empty (N, beams) array of numbers, got "
                          f"{scans.dtype} {scans.shape}")
    for name, (trailing, kinds) in RECORDING_ARRAYS.items():
        if name == "scans" or name not in data:
            continue
        a = data[name]
        trailing = scans.shape[1:] if trailing == "beams" else trailing
        if a.dtype.kind not in kinds or a.shape[:1] != scans.shape[:1] or a.shape[1:] != trailing:
            want = (len(scans),) + trailing
            kind = {"iu": "integers", "b": "booleans"}.get(kinds, "numbers")
            raise SemnavError(f"{path}: '{name}' must be {want} {kind} (one row per scan), got {a.dtype} {a.shape}")
    if "manifest" in data and (data["manifest"].shape != () or data["manifest"].dtype.kind not in "US"):
        raise SemnavError(f"{path}: 'manifest' must be one JSON string")


def run_breaks(pose: np.ndarray) -> np.ndarray:
    """(T,) bool, True where a new run starts (the first step and every jump > JUMP m)."""
    step = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1)
    return np.concatenate([[True], np.nan_to_num(step, nan=0.0) > JUMP])


def classify_run(scans: np.ndarray, classifier, smoother, breaks: np.ndarray,
                 valid: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Raw and smoothed labels of each scan, fed in order; `smoother.reset()` at breaks.
    The encoder and clusters run batched (they have no memory), the smoother per step.
    valid: (T, n_beams) bool, beams the sensor saw, passed to the classifier (None: the
    readings say; `load_run` has already written unseen beams as NaN)."""
    scans = np.asarray(scans)
    pred = classifier.predict(scans) if valid is None else classifier.predict(scans, valid)
    smoothed = []
    for label, new_run in zip(pred.label, breaks):
        if new_run:
            smoother.reset()
        smoothed.append(smoother.update(str(label)))
    return {"raw": np.asarray(pred.label, dtype=object), "smoothed": np.asarray(smoothed, dtype=object),
            "confidence": np.asarray(pred.confidence, dtype=np.float64),
            "noise": np.asarray(pred.noise, dtype=bool)}


def reconstruction(scans: np.ndarray, pose: np.ndarray, range_max: float, angles: np.ndarray,
                   every: int = 5) -> np.ndarray:
    """(P, 2) world points of the scan returns (beams short of range_max) of every
    `every`-th posed scan: the map the figure draws the trajectory on."""
    idx = np.flatnonzero(np.isfinite(pose[:, 0]))[::every]
    r = np.asarray(scans[idx], dtype=np.float64)
    hit = r < range_max - 1e-6
    a = pose[idx, 2:3] + angles[None, :]
    x = pose[idx, 0:1] + r * np.cos(a)
    y = pose[idx, 1:2] + r * np.sin(a)
    return np.column_stack([x[hit], y[hit]])


def segments(labels: np.ndarray) -> list[tuple[int, int, str]]:
    """Runs of equal labels as (start, end exclusive, label)."""
    out, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((start, i, str(labels[start])))
            start = i
    return out


def draw_replay(run: Run, result: dict[str, np.ndarray], path: str | Path, range_max: float,
                angles: np.ndarray, title: str) -> None:
    """Trajectory coloured by the smoothed behaviour over the scan reconstruction (left),
    behaviour timeline (right: smoothed and raw prediction, ground truth where known)."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Patch

    from semnav.world.plot import BEHAVIOUR_COLOURS

    colours = {**BEHAVIOUR_COLOURS, "unknown": "#000000"}
    fig, (ax, axt) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.1, 1.4]})
    smoothed = result["smoothed"]
    posed = np.isfinite(run.pose[:, 0])
    if posed.any():
        pts = reconstruction(run.scans, run.pose, range_max, angles)
        ax.scatter(pts[:, 0], pts[:, 1], s=0.8, c="#3c3c3c", alpha=0.45, linewidths=0, rasterized=True)
        breaks = run_breaks(run.pose)
        xy = run.pose[:, :2]
        keep = posed[1:] & posed[:-1] & ~breaks[1:]
        segs = np.stack([xy[:-1], xy[1:]], axis=1)[keep]
        cols = [colours[s] for s in smoothed[1:][keep]]
        # A black underlay keeps the pale behaviours (open_space, road) visible on white.
        ax.add_collection(LineCollection(segs, colors="k", linewidths=4.2, capstyle="round"))
        ax.add_collection(LineCollection(segs, colors=cols, linewidths=3.0, capstyle="round"))
        ax.plot(*xy[np.flatnonzero(posed)[0]], "k^", ms=9, label="start")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    else:
        ax.text(0.5, 0.5, "no poses recorded\n(no odometry)", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title("trajectory by behaviour (smoothed)")

    names = list(BEHAVIOURS) + ["unknown"]
    ypos = {n: i for i, n in enumerate(names)}
    t = run.time - run.time[0]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
    for lo, hi, label in segments(smoothed):
        axt.barh(ypos[label], t[hi - 1] - t[lo] + dt, left=t[lo], height=0.8, color=colours[label],
                 edgecolor="none")
    axt.scatter(t, [ypos[str(x)] for x in result["raw"]], s=2, c="k", alpha=0.35, label="raw prediction")
    if run.truth is not None:
        axt.step(t, run.truth, where="post", color="#d62728", lw=1.0, label="ground truth")
    axt.set_yticks(range(len(names)), names)
    axt.set_ylim(-0.7, len(names) - 0.3)
    axt.set_xlabel("time (s)")
    axt.set_title("behaviour timeline (bars: smoothed)")
    axt.grid(axis="x", alpha=0.3)
    handles = [Patch(color=colours[n], label=n) for n in names if (smoothed == n).any()]
    axt.legend(handles=handles + axt.get_legend_handles_labels()[0], loc="upper left",
               bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=130, format="png")
    plt.close(fig)


def summarise(run: Run, result: dict[str, np.ndarray]) -> dict:
    """Shares of each smoothed behaviour, segment count, accuracy against ground truth, and
    how much of the run the model knows (issue 16): `noise_share`, the share of scans outside
    every learned cluster (HDBSCAN noise: their label is the nearest cluster's fallback, or
    unknown), and `unknown_share`, the share whose raw label is unknown."""
    smoothed = result["smoothed"]
    out = {
        "scans": int(len(smoothed)),
        "segments": len(segments(smoothed)),
        "share": {n: float(np.mean(smoothed == n)) for n in sorted(set(smoothed.tolist()))},
        "mean_confidence": float(np.mean(result["confidence"])),
        "noise_share": float(np.mean(result["noise"])),
        "unknown_share": float(np.mean(result["raw"] == "unknown")),
    }
    if run.truth is not None:
        truth = np.asarray(BEHAVIOURS, dtype=object)[run.truth]
        out["accuracy_smoothed"] = float(np.mean(smoothed == truth))
        out["accuracy_raw"] = float(np.mean(result["raw"] == truth))
    return out
