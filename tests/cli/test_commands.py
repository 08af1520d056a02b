import json
import subprocess
import sys

import numpy as np
import pytest

from semnav.cli import main


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "semnav.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args, needle", [
    (["collect", "--town", "atlantis", "--out", "x.npz"], "invalid choice"),
    (["collect", "--robots", "-3", "--out", "x.npz"], "positive integer"),
    (["collect", "--out", "/nonexistent-dir/x.npz"], "does not exist"),
    (["world", "--load", "missing.geojson"], "no such file"),
])
def test_user_mistakes_are_one_line_and_exit_2(args, needle, tmp_path):
    out = run_cli(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_invalid_geojson_file_is_rejected_without_output(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0]}, "properties": {"layer": "walkable"}}]}))
    fig = tmp_path / "fig.png"
    assert main(["world", "--load", str(bad), "--figure", str(fig)]) == 2
    assert not fig.exists()


def test_collect_writes_npz_with_manifest(tmp_path):
    out = tmp_path / "scans.npz"
    assert main(["collect", "--town", "urban", "--robots", "3", "--steps", "40", "--out", str(out)]) == 0
    with np.load(out, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"]))
        assert data["scans"].shape == (120, 36)
        assert manifest["world"] == "urban" and manifest["scan_spec"]["n_beams"] == 36
    assert [p.name for p in tmp_path.iterdir()] == ["scans.npz"]  # no temporary left behind


def test_world_command_writes_geojson_and_figure(tmp_path):
    geo, fig = tmp_path / "w.geojson", tmp_path / "w.png"
    assert main(["world", "--scenario", "bridge", "--seed", "1", "--out", str(geo), "--figure", str(fig)]) == 0
    assert fig.stat().st_size > 10_000
    assert main(["world", "--load", str(geo)]) == 0


def test_bench_safety_quick_reports_agreement(capsys):
    assert main(["bench", "safety", "--json", "--quick"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["max_abs_diff_m_s2"] < 1e-9 and result["filtered_share"] > 0.0
    assert result["robots"] == 64 and result["beams"] == 36


def test_bench_lidar_quick_reports_agreement(capsys):
    assert main(["bench", "lidar", "--json", "--quick"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["max_abs_diff_m"] < 1e-9
    assert result["ratio"] > 1.0 and result["beams"] == 36
