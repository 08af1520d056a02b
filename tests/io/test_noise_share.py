"""Saying so when the model does not know the data (issue 16, point 3): `semnav replay
--json`, `perception eval` and the ROS 2 node report `noise_share` (scans outside every
learned cluster) and `unknown_share`; replay warns on stderr above 30 % noise. Known
answers from a classifier whose noise flags are set by hand, and the shipped model checked
against its own per-scan flags."""

import json
import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from semnav.cli import main
from semnav.io.replay import NOISE_WARN_SHARE
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOURS

SPEC = ScanSpec()


class FlaggedClassifier:
    """BehaviorClassifier's interface; scan i is noise where `noise[i]`, and unknown (no
    cluster near) where `unknown[i]`; otherwise road."""

    def __init__(self, noise, unknown) -> None:
        self.spec = SPEC
        self.noise, self.unknown = np.asarray(noise, bool), np.asarray(unknown, bool)
        self.i = 0

    def predict(self, scans):
        scans = np.asarray(scans)
        if scans.ndim == 1:  # one scan at a time, as the navigator calls it
            i, self.i = self.i, self.i + 1
            u = bool(self.unknown[i])
            return NS(label="unknown" if u else "road", behaviour=-1 if u else BEHAVIOURS.index("road"),
                      confidence=0.0 if self.noise[i] else 0.9, cluster=-1 if u else 0, noise=bool(self.noise[i]))
        n = len(scans)
        u = self.unknown[:n]
        return NS(label=np.where(u, "unknown", "road").astype(object),
                  behaviour=np.where(u, -1, BEHAVIOURS.index("road")), confidence=np.where(self.noise[:n], 0.0, 0.9),
                  cluster=np.where(u, -1, 0), noise=self.noise[:n])


def recording(path, n: int) -> str:
    rng = np.random.default_rng(1)
    np.savez(path, scans=rng.uniform(1, 15, (n, 36)).astype(np.float32), pose=np.full((n, 3), np.nan, np.float32),
             step=np.arange(n), time=0.1 * np.arange(n), robot=np.zeros(n, np.int16),
             manifest=np.array(json.dumps({"source": "rosbag", "scan_spec": SPEC.to_dict()})))
    return str(path)


@pytest.mark.parametrize("noisy,warned", [(12, True), (6, False)])  # 40 % and 20 % of 30 scans
def test_replay_reports_noise_and_unknown_shares_and_warns_above_30_percent(tmp_path, capsys, monkeypatch,
                                                                           noisy, warned):
    import semnav.io.commands as commands

    n = 30
    noise = np.arange(n) < noisy
    unknown = np.arange(n) < noisy // 2  # half the noise scans are also too far from any cluster
    monkeypatch.setattr(commands, "_classifier", lambda model: FlaggedClassifier(noise, unknown))
    rec = recording(tmp_path / "rec.npz", n)
    assert main(["replay", rec, "--out", str(tmp_path / "r.png"), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["noise_share"] == pytest.approx(noisy / n)
    assert summary["unknown_share"] == pytest.approx((noisy // 2) / n)
    err = captured.err.strip().splitlines()
    assert (noisy / n > NOISE_WARN_SHARE) == warned
    if warned:
        assert len(err) == 1 and err[0].startswith("semnav: warning: 40% of the scans lie outside every cluster")
    else:
        assert err == []


def test_replay_noise_share_is_the_shipped_models_own(tmp_path, capsys):
    from semnav.perception.classifier import BehaviorClassifier, default_model_path

    if not (default_model_path() / "manifest.json").is_file():
        pytest.skip("no shipped perception model")
    rec = recording(tmp_path / "rec.npz", 40)
    assert main(["replay", rec, "--out", str(tmp_path / "r.png"), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    pred = BehaviorClassifier.load_default().predict(np.load(rec)["scans"])
    assert summary["noise_share"] == pytest.approx(np.mean(pred.noise))
    assert summary["unknown_share"] == pytest.approx(np.mean(pred.behaviour < 0))
    assert ("semnav: warning:" in captured.err) == (summary["noise_share"] > NOISE_WARN_SHARE)


def test_perception_eval_reports_noise_and_unknown_shares():
    from semnav.perception.evaluate import evaluate_scans

    n = 20
    noise, unknown = np.arange(n) % 4 == 0, np.arange(n) % 5 == 0
    truth = np.full(n, BEHAVIOURS.index("road"))
    _, m = evaluate_scans(FlaggedClassifier(noise, unknown), np.zeros((n, 36)), truth)
    assert m["noise_share"] == pytest.approx(0.25) and m["unknown_share"] == pytest.approx(0.2)
    assert m["unknown_share"] == m["unlabeled_share"] and m["recall"]["road"] == pytest.approx(0.8)


def test_ros2_node_diagnostics_report_noise_and_unknown_shares():
    from semnav.io.ros2_node import NavigatorLoop, NodeParams

    n = 10
    noise, unknown = np.arange(n) < 4, np.arange(n) < 1

    class Navigator:
        def __init__(self) -> None:
            self.classifier = FlaggedClassifier(noise, unknown)

        def reset(self, overhead_map, plan, start_yaw=0.0):
            pass

        def step(self, scan, yaw, velocity):
            pred = self.classifier.predict(scan)
            return np.zeros(2), {"behaviour": pred.label, "confidence": pred.confidence, "subgoal": 0,
                                 "status": "running"}

    def header(t):
        return NS(stamp=NS(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id="base_link")

    def odom(t):
        return NS(header=header(t), child_frame_id="base_link",
                  pose=NS(pose=NS(position=NS(x=0.0, y=0.0, z=0.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))),
                  twist=NS(twist=NS(linear=NS(x=0.5, y=0.0, z=0.0), angular=NS(x=0.0, y=0.0, z=0.0))))

    loop = NavigatorLoop(Navigator(), NodeParams(warmup_steps=0))
    loop.start_plan([("road", "road", 0.0)])  # any plan of one step: the navigator here ignores it
    for i in range(n):
        t = 10.0 + 0.1 * i
        loop.on_odometry(odom(t))
        loop.on_scan(NS(header=header(t), angle_min=-math.pi, angle_increment=2 * math.pi / 360, range_min=0.1,
                        range_max=30.0, ranges=[4.0] * 360))
    d = loop.diagnostics()
    assert d["values"]["noise_share"] == pytest.approx(0.4) and d["values"]["unknown_share"] == pytest.approx(0.1)
    assert d["level"] == 1 and "noise share 40%" in d["message"]  # above 30 %, as replay warns
