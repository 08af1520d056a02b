"""The real 2D LiDAR evaluation set and `semnav perception eval --real` (issue 16, point 4)."""

from __future__ import annotations

import json

import numpy as np

from semnav.cli import main
from semnav.perception.real import BRIDGE, RECORDINGS, load_recording, real_folder


def test_real_set_is_small_licensed_and_labelled():
    folder = real_folder()
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    assert size < 20e6
    assert (folder / "raw" / "LICENSE-GPL-3.0").is_file() and (folder / "README.md").is_file()
    for name in RECORDINGS:
        rec = load_recording(name)
        assert rec.scans.shape == (len(rec.behaviour), 36) and rec.pose.shape == (len(rec.behaviour), 3)
        assert (rec.behaviour >= 0).sum() >= 300
        assert not np.isin(rec.behaviour, BRIDGE).any()  # no bridge in a building
        assert rec.seen.sum() == 19  # a 180-degree scanner: its rear beams are unseen ...
        assert np.isnan(rec.scans[:, ~rec.seen]).all()  # ... and NaN, never free space
        assert rec.manifest["labelling"]["script"] == "scripts/label_real2d.py"


def test_cli_eval_real_reports_recall_noise_and_bridges(tmp_path, capsys):
    assert main(["perception", "eval", "--real", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "real.json").read_text())
    assert set(result["recordings"]) == set(RECORDINGS)
    for m in [*result["recordings"].values(), result["all"]]:
        assert 0.0 <= m["noise_share"] <= 1.0 and 0.0 <= m["bridge_share"] <= 1.0
        assert 0.0 <= m["macro_recall"] <= 1.0
        assert m["recall"]["road"] is not None and m["recall"]["on_bridge"] is None
    assert "macro recall" in capsys.readouterr().out
