"""Replay (a recorded run through the live classifier, Fig. 8-style figure) and ONNX export,
on a tiny perception model trained here in a few seconds."""

import json
import math

import numpy as np
import pytest

from semnav.cli import main
from semnav.errors import SemnavError
from semnav.io.replay import classify_run, load_run, reconstruction, run_breaks, segments
from semnav.sensors.scan import ScanSpec

perception = pytest.importorskip("semnav.perception.train", reason="the perception package is not built yet")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def town_run(tmp_path_factory):
    """`semnav collect` output: 2 robots x 150 steps in the suburban town."""
    out = tmp_path_factory.mktemp("run") / "run.npz"
    assert main(["collect", "--town", "suburban", "--seed", "0", "--robots", "2", "--steps", "150",
                 "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    from semnav.perception.config import ClusterConfig, PerceptionConfig, VAEConfig
    from semnav.sim.collect import collect
    from semnav.world.towns import make_town

    data = collect(make_town("suburban", 1), 16, 150, 0, progress=False)
    cfg = PerceptionConfig(vae=VAEConfig(epochs=2, channels=(8, 8), hidden=32, latent_dim=4),
                           cluster=ClusterConfig(fit_points=1500, min_cluster_size=15, min_samples=5))
    folder = tmp_path_factory.mktemp("model") / "tiny"
    return folder, perception.train_perception(cfg, folder, data=data, progress=False)


# --- replay: pure parts ------------------------------------------------------------------

class FixedClassifier:
    """Stands in for BehaviorClassifier: one given label per scan."""

    def __init__(self, labels) -> None:
        self.labels = np.asarray(labels, dtype=object)

    def predict(self, scans):
        from types import SimpleNamespace

        return SimpleNamespace(label=self.labels[: len(scans)], confidence=np.ones(len(scans)),
                               noise=np.zeros(len(scans), bool))


def test_smoother_restarts_at_a_respawn():
    from semnav.perception.classifier import BehaviourSmoother

    labels = ["road", "road", "road", "on_bridge", "on_bridge"]
    scans = np.zeros((5, 36))
    no_break = classify_run(scans, FixedClassifier(labels), BehaviourSmoother(window=5, method="mode"),
                            np.array([True, False, False, False, False]))
    assert list(no_break["smoothed"]) == ["road"] * 5  # 3 road outvote 2 on_bridge
    broken = classify_run(scans, FixedClassifier(labels), BehaviourSmoother(window=5, method="mode"),
                          np.array([True, False, False, True, False]))
    assert list(broken["smoothed"]) == ["road"] * 3 + ["on_bridge"] * 2
    assert list(broken["raw"]) == labels


def test_run_breaks_and_segments():
    pose = np.array([[0, 0, 0], [0.1, 0, 0], [50, 0, 0], [50.2, 0, 0], [np.nan, np.nan, np.nan]], float)
    np.testing.assert_array_equal(run_breaks(pose), [True, False, True, False, False])
    assert segments(np.array(["a", "a", "b", "a"], dtype=object)) == [(0, 2, "a"), (2, 3, "b"), (3, 4, "a")]


def test_reconstruction_places_returns_in_the_world():
    spec = ScanSpec()
    scans = np.full((2, 36), spec.range_max)
    scans[0, 9] = 3.0  # 90 deg left of forward
    pose = np.array([[1.0, 2.0, math.pi / 2], [np.nan, np.nan, np.nan]])
    pts = reconstruction(scans, pose, spec.range_max, spec.angles, every=1)
    np.testing.assert_allclose(pts, [[-2.0, 2.0]], atol=1e-12)  # facing north, left is west


def test_load_run_selects_a_robot_in_step_order(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(path, scans=np.arange(8 * 36, dtype=np.float32).reshape(8, 36), robot=np.array([0, 1] * 4),
             step=np.array([1, 1, 0, 0, 3, 3, 2, 2]), pose=np.zeros((8, 3)), manifest=np.array("{}"))
    run = load_run(path, robot=1)
    assert run.scans[:, 0].tolist() == [3 * 36, 1 * 36, 7 * 36, 5 * 36]
    np.testing.assert_allclose(run.time, [0.0, 0.1, 0.2, 0.3])
    assert run.truth is None
    with pytest.raises(SemnavError, match="robots present: \\[0, 1\\]"):
        load_run(path, robot=2)


def test_replay_of_a_file_that_is_not_a_recording(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz")
    assert main(["replay", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert "corrupt or not an npz" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


# --- replay through the classifier ---------------------------------------------------------

def test_replay_command_draws_the_run(town_run, tiny_model, tmp_path, capsys):
    folder, _ = tiny_model
    out = tmp_path / "replay.png"
    assert main(["replay", str(town_run), "--model", str(folder), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert summary["scans"] == 150 and summary["figure"] == str(out)
    assert 0.0 <= summary["accuracy_smoothed"] <= 1.0 and sum(summary["share"].values()) == pytest.approx(1.0)
    assert summary["smoother"]["window"] >= 1


def test_replay_matches_the_live_classifier_scan_by_scan(town_run, tiny_model):
    from semnav.perception.classifier import BehaviourSmoother

    _, clf = tiny_model
    run = load_run(town_run, robot=1)
    result = classify_run(run.scans, clf, BehaviourSmoother(), run_breaks(run.pose))
    live, smoother = [], BehaviourSmoother()
    for scan, new in zip(run.scans, run_breaks(run.pose)):
        if new:
            smoother.reset()
        live.append(smoother.update(clf.predict(scan).label))  # one scan at a time, as on the robot
    assert list(result["smoothed"]) == live


def test_replay_without_poses_still_draws_the_timeline(tiny_model, tmp_path):
    folder, _ = tiny_model
    rec = tmp_path / "ingested.npz"
    scans = np.random.default_rng(0).uniform(1, 15, (30, 36)).astype(np.float32)
    np.savez(rec, scans=scans, pose=np.full((30, 3), np.nan, np.float32), step=np.arange(30),
             time=0.1 * np.arange(30), robot=np.zeros(30, np.int16), manifest=np.array('{"source": "rosbag"}'))
    assert main(["replay", str(rec), "--model", str(folder)]) == 0
    assert (tmp_path / "ingested.replay.png").read_bytes()[:8] == PNG_MAGIC


def test_replay_with_the_shipped_model(town_run, tmp_path):
    from semnav.perception.classifier import default_model_path

    if not (default_model_path() / "manifest.json").is_file():
        pytest.skip("no shipped perception model yet (src/semnav/models/perception is empty)")
    assert main(["replay", str(town_run), "--out", str(tmp_path / "shipped.png")]) == 0


# --- ONNX export ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def policy_checkpoint(tmp_path_factory):
    from semnav.policy.dgppo import DGPPOConfig, Trainer

    out = tmp_path_factory.mktemp("policy")
    Trainer(DGPPOConfig(seed=3), out, progress=False).save_checkpoint()
    return out


def test_onnx_encoder_and_actor_match_torch_and_the_live_encoder(tiny_model, policy_checkpoint, tmp_path, capsys):
    pytest.importorskip("onnx", reason="the optional 'onnx' extra is not installed")
    ort = pytest.importorskip("onnxruntime", reason="the optional 'onnx' extra is not installed")
    from semnav.io.export import encoder_example, load_policy

    folder, clf = tiny_model
    policy = load_policy(policy_checkpoint)
    actor = f"actor_{policy.landmark}"
    out = tmp_path / "onnx"
    assert main(["export", "onnx", "--out", str(out), "--model", str(folder), "--policy", str(policy_checkpoint)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["networks"]) == {"encoder", "classifier", actor} and manifest["missing"] == {}
    assert manifest["networks"]["encoder"]["max_abs_error_vs_torch"] < 1e-4

    scans = encoder_example(clf.spec, n=50, seed=7)
    enc = ort.InferenceSession(str(out / "encoder.onnx"), providers=["CPUExecutionProvider"])
    got = enc.run(None, {"ranges": scans})[0]
    np.testing.assert_allclose(got, clf.embed(scans), atol=1e-4)  # the numpy path the classifier uses live

    obs = np.random.default_rng(2).uniform(-3, 3, (20, manifest["networks"][actor]["input"][1][1])).astype(np.float32)
    act = ort.InferenceSession(str(out / f"{actor}.onnx"), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(act.run(None, {"observation": obs})[0], policy.act_body(obs), atol=1e-5)
    assert "encoder.onnx" in capsys.readouterr().out


def test_onnx_export_says_what_is_missing(tiny_model, tmp_path):
    pytest.importorskip("onnxruntime", reason="the optional 'onnx' extra is not installed")
    from semnav.io.export import export_onnx

    _, clf = tiny_model
    manifest = export_onnx(tmp_path / "enc_only", clf, policies={})
    assert set(manifest["networks"]) == {"encoder", "classifier"} and "actor" in manifest["missing"]
    with pytest.raises(SemnavError, match="nothing to export"):
        export_onnx(tmp_path / "none", None, None)
    assert not (tmp_path / "none").exists()


def test_bad_policy_folder(tmp_path):
    from semnav.io.export import load_policy

    with pytest.raises(SemnavError, match="does not exist"):
        load_policy(tmp_path / "none")
    with pytest.raises(SemnavError, match="manifest.json is missing"):
        load_policy(tmp_path)



def test_replay_refuses_scans_of_another_scanspec(tiny_model, tmp_path, capsys):
    folder, _ = tiny_model
    rec = tmp_path / "far.npz"
    spec = {**ScanSpec().to_dict(), "range_max": 30.0}
    np.savez(rec, scans=np.full((5, 36), 20.0, np.float32), pose=np.zeros((5, 3)), step=np.arange(5),
             robot=np.zeros(5, np.int16), manifest=np.array(json.dumps({"scan_spec": spec})))
    assert main(["replay", str(rec), "--model", str(folder), "--out", str(tmp_path / "far.png")]) == 2
    assert "'range_max': 30.0" in capsys.readouterr().err
    assert not (tmp_path / "far.png").exists()


def test_staged_folder_gives_artifacts_the_usual_modes(tmp_path):
    """mkdtemp folders are 0700 and safetensors files 0600; a finished artifact (package
    data, read by other users) must have the modes the umask gives any other file."""
    import os

    from safetensors.numpy import save_file

    from semnav.artifacts import staged_folder

    umask = os.umask(0)
    os.umask(umask)
    with staged_folder(tmp_path / "model") as tmp:
        save_file({"w": np.zeros(3, dtype=np.float32)}, str(tmp / "w.safetensors"))
        (tmp / "sub").mkdir(mode=0o700)
        (tmp / "sub" / "notes.txt").write_text("x")
    out = tmp_path / "model"
    assert (out.stat().st_mode & 0o777) == 0o777 & ~umask
    assert ((out / "sub").stat().st_mode & 0o777) == 0o777 & ~umask
    for f in (out / "w.safetensors", out / "sub" / "notes.txt"):
        assert (f.stat().st_mode & 0o777) == 0o666 & ~umask
