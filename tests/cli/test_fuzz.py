"""The command line against a corpus of bad files and arguments (issue 17, point 6).

Every case must end with exit status 2, exactly one line on stderr, no traceback, and no
output file (nor a temp file) written, neither beside the output nor beside the inputs.
Most cases run `semnav.cli.main` in-process; the few that used to kill the process
(a NaN weight reaching numba: SIGSEGV) run in a subprocess.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from corrupt import PERCEPTION_CASES, POLICY, POLICY_CASES, broken_copy

from semnav.cli import main
from semnav.perception.classifier import default_model_path

BIG = str(10 ** 12)


def sq(x0, y0, x1, y1):
    return {"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}


def feature(geometry, **props):
    return {"type": "Feature", "geometry": geometry, "properties": props}


def collection(*features, **extra):
    return {"type": "FeatureCollection", "features": list(features), **extra}


WALK = feature(sq(0, 0, 50, 50), layer="walkable")

# name -> file content (str, bytes, a JSON document, or a callable that writes the file)
WORLD_FILES = {
    "not-json": "{not json",
    "binary": bytes(range(256)) * 8,
    "empty": "",
    "latin1": '{"type": "FeatureCollection", "name": "Gen\xe8ve", "features": []}'.encode("latin-1"),
    "deep-nesting": "[" * 100_000 + "]" * 100_000,
    "json-list": [1, 2, 3],
    "not-a-collection": {"type": "Feature"},
    "no-features": {"type": "FeatureCollection"},
    "features-object": {"type": "FeatureCollection", "features": {"a": 1}},
    "feature-int": collection(5, WALK),
    "feature-list": collection([1, 2], WALK),
    "feature-null": collection(None, WALK),
    "properties-list": collection({"type": "Feature", "geometry": sq(0, 0, 1, 1), "properties": [1]}),
    "collection-properties-list": collection(WALK, properties=[1]),
    "unknown-layer": collection(feature(sq(0, 0, 1, 1), layer="lava"), WALK),
    "unknown-geometry-type": collection(feature({"type": "Blob", "coordinates": [0, 0]}, layer="walkable")),
    "geometry-string": collection(feature("POLYGON ((0 0, 1 0, 1 1, 0 0))", layer="walkable")),
    "geometry-no-coordinates": collection(feature({"type": "Polygon"}, layer="walkable")),
    "coordinates-strings": collection(feature({"type": "Polygon", "coordinates": [[["a", "b"]] * 4]},
                                              layer="walkable")),
    "ring-too-short": collection(feature({"type": "Polygon", "coordinates": [[[0, 0], [1, 1]]]}, layer="walkable")),
    "nan-coordinates": collection(feature(sq(0, 0, float("nan"), 50), layer="walkable")),
    "inf-coordinates": collection(feature(sq(0, 0, float("inf"), 50), layer="walkable")),
    "1e308-coordinates": collection(feature(sq(0, 0, 1e308, 50), layer="walkable")),
    "walkable-1000-km-away": collection(feature(sq(1e6, 1e6, 1e6 + 50, 1e6 + 50), layer="walkable"),
                                        feature(sq(0, 0, 10, 10), layer="region", kind="road")),
    "bowtie-polygon": collection(feature({"type": "Polygon", "coordinates": [[[0, 0], [10, 10], [10, 0], [0, 10],
                                                                               [0, 0]]]}, layer="walkable")),
    "point-as-walkable": collection(feature({"type": "Point", "coordinates": [0, 0]}, layer="walkable")),
    "no-walkable": collection(feature(sq(0, 0, 1, 1), layer="obstacle", kind="building")),
    "unknown-obstacle-kind": collection(feature(sq(0, 0, 1, 1), layer="obstacle", kind="dragon"), WALK),
    "anchor-nan": collection(feature(sq(0, 0, 10, 10), layer="region", kind="bridge_end", anchor=[float("nan"), 0]),
                             WALK),
    "anchor-strings": collection(feature(sq(0, 0, 10, 10), layer="region", kind="bridge_end", anchor=["a", 0]),
                                 WALK),
    "anchor-missing": collection(feature(sq(0, 0, 10, 10), layer="region", kind="intersection_arm"), WALK),
    "building-index-bogus": collection(feature(sq(0, 0, 10, 10), layer="field", entrance=[0, 0],
                                               building_index=999), WALK),
    "entrance-bool": collection(feature(sq(0, 0, 10, 10), layer="field", entrance=[True, 0]), WALK),
    "regions-not-overlayable": "overlay",  # the urban 5 town as drawn before issue 17 (see below)
}

MAP_SEG = feature(sq(0, 0, 10, 10), kind="road")
MAP_FILES = {
    "not-json": "{",
    "binary": bytes(range(256)) * 8,
    "empty": "",
    "json-list": [],
    "no-segments": collection(),
    "feature-int": collection(5),
    "features-object": {"type": "FeatureCollection", "features": {"a": 1}},
    "nan-segment": collection(feature(sq(0, 0, float("nan"), 10), kind="road")),
    "1e308-segment": collection(feature(sq(0, 0, 1e308, 10), kind="road")),
    "unknown-geometry": collection(feature({"type": "Blob", "coordinates": []}, kind="road")),
    "anchor-nan": collection(MAP_SEG, feature(sq(10, 0, 20, 10), kind="bridge_end", anchor=[float("nan"), 1])),
    "anchor-strings": collection(MAP_SEG, feature(sq(10, 0, 20, 10), kind="bridge_end", anchor=["x", 1])),
    "mixed-ids": collection(feature(sq(0, 0, 10, 10), kind="road", id="a"), feature(sq(10, 0, 20, 10), kind="road",
                                                                                 id=1)),
    "unknown-kind": collection(feature(sq(0, 0, 10, 10), kind="lava")),
    "properties-list": collection({"type": "Feature", "geometry": sq(0, 0, 1, 1), "properties": [1]}),
}


def _recording(n=30, **override):
    rng = np.random.default_rng(0)
    arrays = {"scans": rng.uniform(0, 15, (n, 36)).astype(np.float32), "pose": np.zeros((n, 3), np.float32),
              "velocity": np.zeros((n, 2), np.float32), "robot": np.zeros(n, np.int16),
              "step": np.arange(n, dtype=np.int32), "behaviour": np.zeros(n, np.int8),
              "manifest": np.array(json.dumps({"format": "semnav-scans/1"}))}
    arrays.update(override)
    return {k: v for k, v in arrays.items() if v is not None}


def _npz(arrays):
    def write(path: Path):
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)
    return write


def _truncated_npz(path: Path):
    _npz(_recording(2000))(path)
    path.write_bytes(path.read_bytes()[:-300])


RECORDINGS = {
    "valid": _npz(_recording()),  # for the cases whose other input is at fault (not in the corpus itself)
    "zero-bytes": b"",
    "truncated": _truncated_npz,
    "binary": bytes(range(256)) * 16,
    "text": "scans,pose\n1,2\n",
    "single-npy": lambda p: p.write_bytes(_npy_bytes()),
    "no-scans": _npz({"pose": np.zeros((3, 3))}),
    "scans-1d": _npz(_recording(scans=np.zeros(36, np.float32))),
    "scans-empty": _npz(_recording(scans=np.zeros((0, 36), np.float32))),
    "scans-strings": _npz(_recording(scans=np.full((30, 36), "x"))),
    "pose-short": _npz(_recording(pose=np.zeros((5, 3)))),
    "pose-2-columns": _npz(_recording(pose=np.zeros((30, 2)))),
    "step-floats": _npz(_recording(step=np.linspace(0, 1, 30))),
    "manifest-not-json": _npz(_recording(manifest=np.array("{oops"))),
    "manifest-list": _npz(_recording(manifest=np.array("[1, 2]"))),
    "manifest-array": _npz(_recording(manifest=np.arange(3))),
    "pickled-objects": lambda p: np.savez(p, scans=np.array([{"a": 1}] * 3, dtype=object)),
}


def _npy_bytes() -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.zeros((3, 36)))
    return buf.getvalue()


def _write(path: Path, content) -> None:
    if callable(content):
        content(path)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_text(json.dumps(content))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Every bad input, written once, in a folder whose listing the cases check is unchanged."""
    root = tmp_path_factory.mktemp("bad_inputs")
    for name, content in WORLD_FILES.items():
        if content == "overlay":
            from worlds import raw_town

            from semnav.world.geojson import world_to_geojson

            content = world_to_geojson(raw_town("urban", 5))
        _write(root / f"world-{name}.geojson", content)
    for name, content in MAP_FILES.items():
        _write(root / f"map-{name}.geojson", content)
    for name, content in RECORDINGS.items():
        _write(root / f"rec-{name}.npz", content)
    (root / "a-folder.geojson").mkdir()
    (root / "a-folder.npz").mkdir()
    (root / "empty-run").mkdir()
    for case, name, breaker, _ in PERCEPTION_CASES:
        broken_copy(default_model_path(), root / "models" / case, name, breaker)
    for case, name, breaker, _ in POLICY_CASES:
        broken_copy(POLICY, root / "policies" / case, name, breaker)
    (root / "garbage.bag").write_bytes(bytes(range(256)) * 12)
    (root / "empty.bag").write_bytes(b"")
    (root / "ros2-no-metadata").mkdir()
    for name, scan, extra in (("kitti-truncated-bin", b"\x00" * 1001, {}),
                              ("kitti-bad-poses", np.ones((10, 4), np.float32).tobytes(), {"poses.txt": "garbage\n"}),
                              ("kitti-bad-times", np.ones((10, 4), np.float32).tobytes(), {"times.txt": "a b\n"})):
        (root / name / "velodyne").mkdir(parents=True)
        (root / name / "velodyne" / "000000.bin").write_bytes(scan)
        for file, text in extra.items():
            (root / name / file).write_text(text)
    run = root / "run-bad-metrics"
    run.mkdir()
    (run / "metrics.csv").write_text("iteration,env_steps\n1,abc\n")
    run = root / "run-bad-checkpoint"
    (run / "checkpoint").mkdir(parents=True)
    (run / "checkpoint" / "state.json").write_text('{"iteration": 3}')
    (run / "checkpoint" / "state.safetensors").write_bytes(b"\x00" * 64)
    return root


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


ARGUMENT_CASES = {
    # huge, negative, non-finite and malformed counts and numbers
    "world-clutter-huge": ["world", "--town", "suburban", "--clutter", BIG, "--out", "{out}.geojson"],
    "world-seed-negative": ["world", "--town", "suburban", "--seed", "-1", "--out", "{out}.geojson"],
    "world-seed-nan": ["world", "--town", "suburban", "--seed", "nan"],
    "world-seed-2^64": ["world", "--town", "suburban", "--seed", str(2 ** 64)],
    "world-unknown-town": ["world", "--town", "atlantis"],
    "world-town-and-load": ["world", "--town", "suburban", "--load", "x.geojson"],
    "world-out-folder-missing": ["world", "--town", "suburban", "--out", "{out}/deeper/w.geojson"],
    "world-out-is-a-folder": ["world", "--town", "suburban", "--out", "{inputs}/a-folder.geojson"],
    "collect-robots-huge": ["collect", "--robots", BIG, "--out", "{out}.npz"],
    "collect-steps-huge": ["collect", "--steps", BIG, "--out", "{out}.npz"],
    "collect-robots-times-steps": ["collect", "--robots", "4096", "--steps", "1000000", "--out", "{out}.npz"],
    "collect-robots-zero": ["collect", "--robots", "0", "--out", "{out}.npz"],
    "collect-steps-float": ["collect", "--steps", "1.5", "--out", "{out}.npz"],
    "map-seed-huge": ["map", "build", "--town", "suburban", "--seed", str(10 ** 30), "--out", "{out}.geojson"],
    "map-distortion-nan": ["map", "build", "--town", "suburban", "--distortion", "rotation:nan",
                           "--out", "{out}.geojson"],
    "map-distortion-inf": ["map", "build", "--town", "suburban", "--distortion", "scale:inf", "--out", "{out}.geojson"],
    "map-distortion-1e308": ["map", "build", "--town", "suburban", "--distortion", "translation:1e308",
                             "--out", "{out}.geojson"],
    "map-distortion-unknown": ["map", "build", "--town", "suburban", "--distortion", "wobble:3",
                               "--out", "{out}.geojson"],
    "map-distortion-no-amount": ["map", "build", "--town", "suburban", "--distortion", "rotation",
                                 "--out", "{out}.geojson"],
    "map-unknown-landmark": ["map", "build", "--town", "suburban", "--distortion", "rotation:10", "--landmark",
                             "nowhere", "--out", "{out}.geojson", "--figure", "{out}.png"],
    "plan-start-nan": ["plan", "--map", "m.geojson", "--start", "nan,0", "--goal", "1,1", "--out", "{out}.yaml"],
    "plan-start-three-numbers": ["plan", "--map", "m.geojson", "--start", "1,2,nan", "--goal", "1,1",
                                 "--out", "{out}.yaml"],
    "plan-goal-inf": ["plan", "--map", "m.geojson", "--start", "0,0", "--goal", "inf,1", "--out", "{out}.yaml"],
    "plan-goal-1e308": ["plan", "--map", "m.geojson", "--start", "0,0", "--goal", "1e308,1", "--out", "{out}.yaml"],
    "plan-goal-words": ["plan", "--map", "m.geojson", "--start", "0,0", "--goal", "north,east",
                        "--out", "{out}.yaml"],
    "plan-map-missing": ["plan", "--map", "{out}-nothing.geojson", "--start", "0,0", "--goal", "1,1",
                         "--out", "{out}.yaml"],
    "perception-train-robots-huge": ["perception", "train", "--out", "{out}", "--robots", BIG],
    "perception-train-steps-huge": ["perception", "train", "--out", "{out}", "--steps", BIG],
    "perception-train-scans-product": ["perception", "train", "--out", "{out}", "--robots", "1024", "--steps",
                                       "100000"],
    "perception-train-epochs-zero": ["perception", "train", "--out", "{out}", "--epochs", "0"],
    "perception-train-latent-huge": ["perception", "train", "--out", "{out}", "--latent", "1000000"],
    "perception-train-fit-points-huge": ["perception", "train", "--out", "{out}", "--fit-points", BIG],
    "perception-train-many-seeds": ["perception", "train", "--out", "{out}", "--seeds", *map(str, range(101))],
    "perception-train-min-cluster-1": ["perception", "train", "--out", "{out}", "--min-cluster-size", "1"],
    "perception-train-unknown-town": ["perception", "train", "--out", "{out}", "--towns", "atlantis"],
    "perception-train-beta-nan": ["perception", "train", "--out", "{out}", "--beta", "nan"],
    "perception-train-label-prior-2": ["perception", "train", "--out", "{out}", "--label-prior", "2"],
    "perception-eval-robots-huge": ["perception", "eval", "--out", "{out}", "--robots", BIG],
    "perception-eval-model-missing": ["perception", "eval", "--out", "{out}", "--model", "{out}-none"],
    "perception-eval-model-is-a-file": ["perception", "eval", "--out", "{out}", "--model",
                                        "{inputs}/world-empty.geojson"],
    "perception-sweep-too-many": ["perception", "sweep", "--out", "{out}", "--min-cluster-size",
                                  *map(str, range(2, 42)), "--min-samples", *map(str, range(1, 31))],
    "policy-train-iterations-huge": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--iterations", BIG],
    "policy-train-minutes-negative": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--minutes", "-1"],
    "policy-train-minutes-nan": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--minutes", "nan"],
    "policy-train-envs-huge": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--envs", BIG],
    "policy-train-bearing-nan": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--bearing-noise",
                                 "nan"],
    "policy-train-seed-negative": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--seed", "-5"],
    "policy-train-threads-zero": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--threads", "0"],
    "policy-train-resume-empty-folder": ["policy", "train", "--landmark", "bridge", "--out", "{inputs}/empty-run",
                                         "--resume"],
    "policy-train-resume-nothing": ["policy", "train", "--landmark", "bridge", "--out", "{out}", "--resume"],
    "policy-eval-episodes-huge": ["policy", "eval", "--landmark", "bridge", "--episodes", BIG],
    "policy-eval-bearing-inf": ["policy", "eval", "--landmark", "bridge", "--bearing-error", "inf"],
    "policy-eval-seed-negative": ["policy", "eval", "--landmark", "bridge", "--seed", "-1"],
    "policy-eval-bad-transition": ["policy", "eval", "--landmark", "bridge", "--transitions", "lava:road",
                                   "--episodes", "1"],
    "policy-eval-transition-three-parts": ["policy", "eval", "--landmark", "bridge", "--transitions", "a:b:c",
                                           "--episodes", "1"],
    "policy-eval-policy-missing": ["policy", "eval", "--landmark", "bridge", "--policy", "{out}-none"],
    "policy-export-empty-run": ["policy", "export", "--run", "{inputs}/empty-run", "--out", "{out}"],
    "policy-export-bad-checkpoint": ["policy", "export", "--run", "{inputs}/run-bad-checkpoint", "--out", "{out}"],
    "policy-report-episodes-zero": ["policy", "report", "--episodes", "0", "--out", "{out}"],
    "policy-report-policy-count": ["policy", "report", "--landmarks", "bridge", "--policies", "a", "b",
                                   "--out", "{out}"],
    "policy-report-bad-policy": ["policy", "report", "--landmarks", "bridge", "--policies",
                                 "{inputs}/policies/actor-nan-weight", "--out", "{out}"],
    "policy-plot-no-run": ["policy", "plot", "{out}-none", "--out", "{out}.png"],
    "policy-plot-bad-metrics": ["policy", "plot", "{inputs}/run-bad-metrics", "--out", "{out}.png"],
    "replay-missing": ["replay", "{out}-none.npz", "--out", "{out}.png"],
    "replay-robot-huge": ["replay", "x.npz", "--robot", BIG],
    "replay-steps-zero": ["replay", "x.npz", "--steps", "0"],
    "replay-window-huge": ["replay", "x.npz", "--smooth-window", BIG],
    "replay-bad-model": ["replay", "{inputs}/rec-valid.npz", "--model", "{inputs}/models/clusters-tree-cycle",
                         "--out", "{out}.png"],
    "export-rosbag-steps-huge": ["export", "rosbag", "x.npz", "--out", "{out}.bag", "--steps", BIG],
    "export-onnx-bad-model": ["export", "onnx", "--out", "{out}", "--model", "{inputs}/models/vae-nan-weight"],
    "ingest-kitti-missing": ["ingest", "kitti", "{out}-none", "--out", "{out}.npz", "--min-height", "-1",
                             "--max-height", "1"],
    "ingest-kitti-height-nan": ["ingest", "kitti", "{out}-none", "--out", "{out}.npz", "--min-height", "nan",
                                "--max-height", "1"],
    "ingest-rosbag-missing": ["ingest", "rosbag", "{out}-none", "--lidar-topic", "/scan", "--out", "{out}.npz"],
    "ingest-rosbag-rate-negative": ["ingest", "rosbag", "{out}-none", "--lidar-topic", "/scan", "--out",
                                    "{out}.npz", "--rate", "-1"],
    "ingest-rosbag-garbage": ["ingest", "rosbag", "{inputs}/garbage.bag", "--lidar-topic", "/scan", "--out",
                              "{out}.npz"],
    "ingest-rosbag-empty": ["ingest", "rosbag", "{inputs}/empty.bag", "--lidar-topic", "/scan", "--out", "{out}.npz"],
    "ingest-rosbag-no-metadata": ["ingest", "rosbag", "{inputs}/ros2-no-metadata", "--lidar-topic", "/scan",
                                  "--out", "{out}.npz"],
    "ingest-kitti-truncated-bin": ["ingest", "kitti", "{inputs}/kitti-truncated-bin", "--out", "{out}.npz",
                                   "--min-height", "-1", "--max-height", "1"],
    "ingest-kitti-bad-poses": ["ingest", "kitti", "{inputs}/kitti-bad-poses", "--out", "{out}.npz",
                               "--min-height", "-1", "--max-height", "1"],
    "ingest-kitti-bad-times": ["ingest", "kitti", "{inputs}/kitti-bad-times", "--out", "{out}.npz",
                               "--min-height", "-1", "--max-height", "1"],
    "ingest-kitti-no-scans": ["ingest", "kitti", "{inputs}/ros2-no-metadata", "--out", "{out}.npz",
                              "--min-height", "-1", "--max-height", "1"],
    "transfer-trials-huge": ["reproduce", "transfer", "--out", "{out}", "--trials", BIG],
    "transfer-no-tables": ["reproduce", "transfer", "--out", "{out}", "--tables", ","],
    "transfer-unknown-method": ["reproduce", "transfer", "--out", "{out}", "--methods", "teleport"],
    "transfer-workers-zero": ["reproduce", "transfer", "--out", "{out}", "--workers", "0"],
    "sim3d-figure-seed-negative": ["sim3d", "figure", "--seed", "-1", "--out", "{out}.png"],
    "sim3d-figure-out-folder-missing": ["sim3d", "figure", "--out", "{out}/deeper/f.png"],
    "bench-unknown": ["bench", "nosuch"],
    "no-command": [],
    "unknown-command": ["teleport"],
}

CASES = dict(ARGUMENT_CASES)
for _name in WORLD_FILES:
    _w = f"{{inputs}}/world-{_name}.geojson"
    CASES[f"world-load-{_name}"] = ["world", "--load", _w, "--out", "{out}.geojson", "--figure", "{out}.png"]
    CASES[f"map-build-{_name}"] = ["map", "build", "--world", _w, "--out", "{out}.geojson"]
    CASES[f"collect-world-{_name}"] = ["collect", "--world", _w, "--robots", "1", "--steps", "1",
                                       "--out", "{out}.npz"]
CASES["world-load-a-folder"] = ["world", "--load", "{inputs}/a-folder.geojson"]
CASES["map-build-a-folder"] = ["map", "build", "--world", "{inputs}/a-folder.geojson", "--out", "{out}.geojson"]
for _name in [*MAP_FILES, "a-folder"]:
    _m = f"{{inputs}}/map-{_name}.geojson" if _name != "a-folder" else "{inputs}/a-folder.geojson"
    CASES[f"plan-map-{_name}"] = ["plan", "--map", _m, "--start", "1,1", "--goal", "5,5", "--out", "{out}.yaml",
                                  "--path", "{out}.csv"]
for _name in [*(r for r in RECORDINGS if r != "valid"), "a-folder"]:
    _r = f"{{inputs}}/rec-{_name}.npz" if _name != "a-folder" else "{inputs}/a-folder.npz"
    CASES[f"replay-{_name}"] = ["replay", _r, "--out", "{out}.png"]
    CASES[f"export-rosbag-{_name}"] = ["export", "rosbag", _r, "--out", "{out}.bag", "--format", "ros1"]
for _case, *_ in PERCEPTION_CASES:
    CASES[f"perception-eval-{_case}"] = ["perception", "eval", "--model", f"{{inputs}}/models/{_case}",
                                         "--out", "{out}"]
for _case, *_ in POLICY_CASES:
    CASES[f"policy-eval-{_case}"] = ["policy", "eval", "--landmark", "bridge", "--policy",
                                     f"{{inputs}}/policies/{_case}", "--episodes", "1"]


def _argv(template: list[str], inputs: Path, out: Path) -> list[str]:
    return [a.replace("{inputs}", str(inputs)).replace("{out}", str(out)) for a in template]


def _check_refused(code, err: str, out_dir: Path, inputs: Path, before: set[str]) -> None:
    lines = err.strip().splitlines()
    assert code == 2, f"exit status {code}; stderr: {err}"
    assert len(lines) == 1, f"{len(lines)} lines on stderr: {err}"
    assert lines[0].startswith("semnav") and "Traceback" not in err, err
    assert not any(out_dir.iterdir()), f"output left behind: {sorted(p.name for p in out_dir.iterdir())}"
    assert _listing(inputs) == before, f"written beside the inputs: {_listing(inputs) - before}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_exit_2_and_no_output(name, inputs, tmp_path, capsys):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    before = _listing(inputs)
    try:
        code = main(_argv(CASES[name], inputs, out_dir / "o"))
    except SystemExit as e:  # argparse's own exit (its error() prints one line)
        code = e.code
    captured = capsys.readouterr()
    _check_refused(code, captured.err, out_dir, inputs, before)


def test_disk_full_at_the_final_write_is_one_line_and_leaves_no_temp_file(tmp_path, capsys, monkeypatch):
    import semnav.artifacts

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(semnav.artifacts.os, "replace", full)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code = main(["world", "--scenario", "bridge", "--out", str(out_dir / "w.geojson")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "No space left on device" in err, err
    assert not any(out_dir.iterdir())


# The cases that used to end in SIGSEGV or a traceback from deep inside a library, in a
# separate process (a crash there fails this test instead of killing the test run).
SUBPROCESS_CASES = {
    "perception-nan-weight": ["replay", "{inputs}/rec-valid.npz", "--model",
                              "{inputs}/models/vae-nan-weight"],
    "perception-eval-inf-weight": ["perception", "eval", "--model", "{inputs}/models/vae-inf-weight",
                                   "--out", "{out}"],
    "policy-nan-weight": ["policy", "eval", "--landmark", "bridge", "--policy", "{inputs}/policies/actor-nan-weight",
                          "--episodes", "1"],
    "world-nan-coordinates": ["map", "build", "--world", "{inputs}/world-nan-coordinates.geojson",
                              "--out", "{out}.geojson"],
}


@pytest.mark.parametrize("name", sorted(SUBPROCESS_CASES))
def test_bad_input_in_a_subprocess(name, inputs, tmp_path):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    before = _listing(inputs)
    res = subprocess.run([sys.executable, "-m", "semnav.cli", *_argv(SUBPROCESS_CASES[name], inputs, out_dir / "o")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode >= 0, f"killed by signal {-res.returncode}"
    _check_refused(res.returncode, res.stderr, out_dir, inputs, before)


def test_the_corpus_is_large_and_every_class_is_present():
    assert len(CASES) + len(SUBPROCESS_CASES) >= 200
    for prefix in ("world-load-", "map-build-", "plan-map-", "replay-", "export-rosbag-", "perception-eval-",
                   "policy-eval-", "collect-"):
        assert sum(n.startswith(prefix) for n in CASES) >= 3, prefix



def test_the_same_commands_accept_good_inputs(inputs, tmp_path, capsys):
    """Controls: the corpus is refused for what is wrong in it, not for a shared mistake."""
    world = tmp_path / "w.geojson"
    assert main(["world", "--scenario", "bridge", "--seed", "3", "--out", str(world)]) == 0
    assert main(["world", "--load", str(world)]) == 0
    assert main(["map", "build", "--world", str(world), "--out", str(tmp_path / "m.geojson")]) == 0
    assert main(["replay", str(inputs / "rec-valid.npz"), "--out", str(tmp_path / "r.png")]) == 0
    assert (tmp_path / "r.png").stat().st_size > 0
    capsys.readouterr()


KILLED_WRITER = """
import os, sys, time
from semnav.artifacts import atomic_path, staged_folder
with atomic_path(sys.argv[1]) as tmp, staged_folder(sys.argv[2]) as folder:
    tmp.write_text("half")
    (folder / "manifest.json").write_text("{}")
    print("writing", flush=True)
    time.sleep(60)
"""


def test_no_temp_file_survives_a_kill(tmp_path):
    """A writer killed with SIGKILL leaves its hidden temp file and staging folder; the next
    write of the same output removes them (their writer's pid is gone), never a live one's."""
    import signal

    out, model = tmp_path / "table.json", tmp_path / "model"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(out), str(model)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 2 and all(name.startswith((".table.json.", ".model.")) for name in left), left
    mine = tmp_path / f".table.json.{os.getpid()}.live.json"  # a live writer's file stays
    mine.write_text("in progress")
    from semnav.artifacts import atomic_path, staged_folder

    with atomic_path(out) as tmp:
        tmp.write_text("{}")
    with staged_folder(model) as folder:
        (folder / "manifest.json").write_text("{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine.name, "model", "table.json"])
