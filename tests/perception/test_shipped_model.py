"""The shipped default perception model, the `semnav perception` commands and the
classify benchmark (issue 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semnav.cli import main
from semnav.perception.classifier import BehaviorClassifier, default_classifier, default_model_path
from semnav.perception.dataset import collect_scans
from semnav.perception.evaluate import evaluate_scans


@pytest.fixture(scope="module")
def shipped():
    return default_classifier()


def test_shipped_model_is_small_complete_and_rebuildable(shipped):
    folder = default_model_path()
    files = {p.name: p.stat().st_size for p in folder.iterdir() if p.is_file()}
    assert {"manifest.json", "vae.safetensors", "clusters.npz", "label_map.json"} <= set(files)
    assert sum(files.values()) < 5e6
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["command"].startswith("semnav perception train")
    assert manifest["clusters"]["n_clusters"] == shipped.clusters.n_clusters >= 11
    assert manifest["model"] in ("vae", "autoencoder")
    assert BehaviorClassifier.load_default().clusters.n_clusters == shipped.clusters.n_clusters


def test_shipped_model_recognises_held_out_behaviours(shipped):
    data = collect_scans("suburban", (100,), 16, 250, collect_seed=11, progress=False)
    _, m = evaluate_scans(shipped, data["scans"], data["behaviour"])
    assert m["macro_recall"] > 0.6
    assert m["non_adjacent_share"] < 0.05
    for b in ("on_bridge", "along_building", "in_intersection", "open_space"):
        if m["support"][b] >= 50:
            assert m["recall"][b] > 0.7, (b, m["recall"][b])


def test_bench_classify_quick(shipped):
    from semnav.perception.bench import bench_classify

    r = bench_classify(quick=True)
    assert r["cluster_agreement_with_hdbscan"] == 1.0
    assert r["single_scan_us_fast"] < r["single_scan_us_reference"]
    assert r["batch_scans_per_s_fast"] > 0


def test_cli_train_and_eval_tiny(tmp_path, capsys):
    out = tmp_path / "m"
    rc = main(["perception", "train", "--out", str(out), "--seeds", "0", "--robots", "6", "--steps", "150",
               "--epochs", "1", "--fit-points", "800", "--min-cluster-size", "10", "--min-samples", "5",
               "--no-progress"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["n_clusters"] >= 2 and 0 <= summary["noise_share"] < 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert "--robots 6" in manifest["command"] and "--vae-from" not in manifest["command"]
    ev = tmp_path / "ev"
    rc = main(["perception", "eval", "--model", str(out), "--out", str(ev), "--robots", "2", "--steps", "80",
               "--no-progress"])
    assert rc == 0
    result = json.loads((ev / "eval.json").read_text())
    assert set(result["sets"]) == {"suburban_unseen", "urban", "rural"}
    for name in result["sets"]:
        assert (ev / f"confusion_{name}.png").stat().st_size > 1000
        cm = json.loads((ev / f"confusion_{name}.json").read_text())
        rows = np.array(cm["normalised"])
        assert rows.shape == (11, 12) and cm["columns"][-1] == "unlabeled"
        assert np.allclose(rows.sum(axis=1)[np.array(cm["counts"]).sum(axis=1) > 0], 1.0, atol=1e-4)
    assert (ev / "eval.md").read_text().startswith("| set |")


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["perception", "eval", "--model", str(tmp_path / "missing"), "--out", str(tmp_path / "e")]) == 2
    assert "missing" in capsys.readouterr().err
