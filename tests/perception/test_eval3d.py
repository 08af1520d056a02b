"""`semnav perception eval3d` (issue 15, point 4): scans made from 3D clouds at the 2D
drive's poses, scored beside the 2D scans at the same poses."""

import json

import numpy as np
import pytest

pytest.importorskip("embreex", reason="3D LiDAR ray casting needs the sim3d extra (embreex)")

from semnav.cli import main  # noqa: E402
from semnav.perception.eval3d import VARIANTS, drive_poses, scans_3d  # noqa: E402
from semnav.sensors.scan import ScanSpec  # noqa: E402
from semnav.sim3d.lidar import LidarConfig  # noqa: E402
from semnav.sim3d.sim import Sim3D, Sim3DConfig  # noqa: E402
from semnav.world.towns import make_town  # noqa: E402


def test_3d_scans_read_like_the_2d_scans_at_the_same_poses():
    """In the rural town (swells, bumps, a sloped deck), the default conversion (band above
    the ground under each point, each beam its own 2 deg window) reads what the 2D scan
    reads at the same poses, to centimetres at the median; issue 8's (band in the sensor
    frame, nearest return over the whole 10 deg bin) does not, and lets ground returns set
    beams."""
    world = make_town("rural", 0)
    poses = drive_poses(world, robots=4, steps=200, seed=7, every=20, spec=ScanSpec())
    got = scans_3d(Sim3D(world, Sim3DConfig(lidar=LidarConfig.preset("spinning32"))), poses, batch=16)
    assert set(got) == set(VARIANTS) | {"surface_beams"}
    err = {v: np.abs(got[v] - poses.scans2d) for v in VARIANTS}
    assert np.median(err["ground_beam"]) < 0.1 and np.mean(err["ground_beam"] > 1.0) < 0.02
    assert np.mean(err["sensor_bin"] > 1.0) > 2 * np.mean(err["ground_beam"] > 1.0)
    assert got["surface_beams"]["ground_beam"].sum() < got["surface_beams"]["sensor_beam"].sum()


def test_eval3d_command_prints_one_json_object(capsys):
    assert main(["perception", "eval3d", "--towns", "urban", "--lidar", "mid360", "--robots", "2", "--steps", "20",
                 "--every", "10", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    row = out["sets"]["urban"]
    assert row["poses"] == 2 * 2 * 2 and 0.0 <= row["macro_recall_2d"] <= 1.0
    assert set(row["lidar"]["mid360"]) == set(VARIANTS)
    g = row["lidar"]["mid360"]["ground_beam"]
    assert g["gap_to_2d"] == pytest.approx(g["macro_recall"] - row["macro_recall_2d"])


@pytest.mark.parametrize("args,message", [(["--towns", "moon"], "unknown town"), (["--lidar", "hdl64"], "pattern")])
def test_eval3d_rejects_unknown_names(args, message, capsys):
    assert main(["perception", "eval3d", *args]) == 2
    assert message in capsys.readouterr().err
