"""Training the perception model end to end: collect scans in simulation, train the conv
VAE, embed, fit HDBSCAN on a subsample, propose the label map from the ground-truth
majority, and write the model folder with its figures."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from semnav.artifacts import array_hash, staged_folder
from semnav.errors import SemnavError
from semnav.perception.classifier import BehaviorClassifier
from semnav.perception.clusters import ClusterModel
from semnav.perception.config import ClusterConfig, PerceptionConfig
from semnav.perception.dataset import draw_masks, fit_subsample, normalise, normalise_masked, training_scans
from semnav.perception.encoder import NumpyEncoder
from semnav.perception.evaluate import confusion, metrics
from semnav.perception.labelmap import LabelMap
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOURS, N_BEHAVIOURS


def prior_weights(behaviour: np.ndarray, idx: np.ndarray, label_prior: float) -> np.ndarray:
    """Per-behaviour vote weights for the label map: (natural share / share among the fit
    points) ** label_prior. The fit points are behaviour-balanced, so at 0 a cluster goes to
    the behaviour most of its fit points have, whatever its rarity (the best macro
    recall); at 1 the votes are re-weighted to how often each behaviour occurs in driving
    (the best accuracy: road, half of all driving, wins its boundary clusters back)."""
    return label_prior_weights(behaviour, behaviour[idx], label_prior)


def label_prior_weights(natural_labels: np.ndarray, fitted_labels: np.ndarray, label_prior: float) -> np.ndarray:
    """`prior_weights` from the behaviours of all scans and those of the fit points."""
    natural = np.bincount(natural_labels, minlength=N_BEHAVIOURS) / max(len(natural_labels), 1)
    fitted = np.bincount(fitted_labels, minlength=N_BEHAVIOURS) / max(len(fitted_labels), 1)
    ratio = np.where(fitted > 0, natural / np.maximum(fitted, 1e-12), 1.0)
    return ratio ** label_prior


def fit_clusters(z: np.ndarray, behaviour: np.ndarray, cfg: ClusterConfig,
                 fit_set: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[ClusterModel, LabelMap, dict]:
    """HDBSCAN on a subsample of float32-exact embeddings (duplicates removed: repeated
    identical scans, e.g. empty open ground, would give zero core distances), and the
    proposed label map. Returns the model, the map and fit statistics. `fit_set`: the
    fit points' own (embeddings, behaviours) when they are not rows of z (masked fit
    points, issue 16); `behaviour` then only gives the natural frequencies of the prior."""
    if fit_set is None:
        idx = fit_subsample(behaviour, cfg.fit_points, cfg.balance, cfg.seed)
        z_fit, y_fit = z[idx], behaviour[idx]
    else:
        z_fit, y_fit = fit_set
    _, first = np.unique(z_fit, axis=0, return_index=True)
    keep = np.sort(first)
    z_fit, y_fit = z_fit[keep], y_fit[keep]
    t0 = time.perf_counter()
    model, _ = ClusterModel.fit(z_fit, cfg)
    weights = label_prior_weights(behaviour, y_fit, cfg.label_prior)
    label_map = LabelMap.propose(model.labels, y_fit, model.n_clusters, weights)
    labels_used = sorted({r.label for r in label_map.rows})
    stats = {"fit_points": int(len(y_fit)), "fit_seconds": round(time.perf_counter() - t0, 2),
             "n_clusters": model.n_clusters, "noise_share": float(np.mean(model.labels < 0)),
             "label_purity": round(label_map.purity(), 4), "labels_covered": len(labels_used),
             "labels_missing": [b for b in BEHAVIOURS if b not in labels_used]}
    return model, label_map, stats


def embed_all(encoder: NumpyEncoder, x: np.ndarray, chunk: int = 65536, m: np.ndarray | None = None) -> np.ndarray:
    """Embeddings rounded to float32 (stored losslessly) and returned as float64; m: the
    validity masks of a mask-channel model (None: every beam seen)."""
    return np.concatenate([encoder(x[i:i + chunk], None if m is None else m[i:i + chunk])
                           for i in range(0, len(x), chunk)]).astype(np.float32).astype(np.float64)


def masked_fit_embeddings(encoder: NumpyEncoder, x: np.ndarray, valid: np.ndarray, behaviour: np.ndarray,
                          cfg: PerceptionConfig) -> tuple[np.ndarray, np.ndarray]:
    """The HDBSCAN fit set of a mask-channel model (issue 16): the behaviour-balanced
    subsample, a `masked_share` of it seen through a random field-of-view mask (the VAE's
    fov_min and dropout draws), the rest whole. Returns its (embeddings, behaviours)."""
    c, v = cfg.cluster, cfg.vae
    idx = fit_subsample(behaviour, c.fit_points, c.balance, c.seed)
    rng = np.random.default_rng([c.seed, 16])
    drawn = draw_masks(rng, len(idx), x.shape[1], 0.0, v.fov_min, v.dropout_max)
    masked = rng.random(len(idx)) < c.masked_share
    m = valid[idx] & np.where(masked[:, None], drawn, True)
    return embed_all(encoder, x[idx], m=m.astype(np.float64)), behaviour[idx]


def train_perception(cfg: PerceptionConfig, out: str | Path, spec: ScanSpec = ScanSpec(), command: str = "",
                     vae_from: str | Path | None = None, progress: bool = True,
                     data: dict[str, np.ndarray] | None = None) -> BehaviorClassifier:
    """Train and write a model folder at `out` (built aside, moved into place at the end).

    vae_from: reuse the VAE weights of an existing model folder (recluster only).
    data: training scans/behaviour to use instead of collecting them (tests)."""
    from semnav.perception import plots

    if data is None:
        data = training_scans(cfg.data, spec, progress)
    mask_channel = cfg.vae.mask_channel
    if mask_channel:
        x, valid = normalise_masked(data["scans"], spec)
        valid = valid.astype(bool)
    else:
        x, valid = normalise(data["scans"], spec), None
    y = np.asarray(data["behaviour"], dtype=np.int64)
    history = None
    if vae_from is not None:
        prev = BehaviorClassifier.load(vae_from)
        if prev.config.vae != cfg.vae or prev.spec != spec:
            raise SemnavError(f"--vae-from {vae_from}: its VAE config or ScanSpec differs from the one asked for")
        weights = prev.weights
        history = prev.manifest.get("vae_history")
    else:
        from semnav.perception.vae import state_arrays, train_vae

        model, history = train_vae(x, cfg.vae, progress=progress, labels=y, valid=valid)
        weights = state_arrays(model)
    encoder = NumpyEncoder(weights, spec.n_beams, cfg.vae)
    if mask_channel:
        fit_set = masked_fit_embeddings(encoder, x, valid, y, cfg)
        clusters, label_map, stats = fit_clusters(np.zeros((0, cfg.vae.latent_dim)), y, cfg.cluster, fit_set)
    else:
        z = embed_all(encoder, x)
        clusters, label_map, stats = fit_clusters(z, y, cfg.cluster)
    clf = BehaviorClassifier(spec, cfg, weights, clusters, label_map)
    counts = confusion(y, clf.predict(data["scans"]).behaviour)
    train_metrics = {k: v for k, v in metrics(counts).items() if k != "support"}
    with staged_folder(out) as tmp:
        clf.save(tmp, name=Path(out).name, command=command, vae_history=history,
                 training_data={"scans": int(len(x)), "hash": array_hash(data["scans"], y),
                                "behaviour_share": {b: float(np.mean(y == i)) for i, b in enumerate(BEHAVIOURS)}},
                 metrics={"vae_val_mse": history["val/mse"][-1] if history else None, "clusters": stats,
                          "train": train_metrics})
        if history:
            plots.loss_curve(history, tmp / "loss_curve.png", f"{cfg.vae.kind}, beta = {cfg.vae.beta}")
        _reconstruction_figure(weights, cfg, spec, data["scans"], y, tmp / "reconstructions.png")
    return BehaviorClassifier.load(out)


def _reconstruction_figure(weights: dict, cfg: PerceptionConfig, spec: ScanSpec, scans: np.ndarray,
                           y: np.ndarray, path: Path) -> None:
    """One scan per behaviour (the first of each) beside its reconstruction (needs torch)."""
    import torch

    from semnav.perception import plots
    from semnav.perception.vae import ConvVAE, load_state_arrays

    model = load_state_arrays(ConvVAE(spec.n_beams, cfg.vae), weights)
    rng = np.random.default_rng(0)
    pick = [int(rng.choice(np.flatnonzero(y == c))) for c in range(N_BEHAVIOURS) if (y == c).any()]
    x = torch.from_numpy(normalise(scans[pick], spec))
    with torch.inference_mode():
        recon, _, _ = model(x)
    plots.reconstructions(spec.sanitize(scans[pick]), recon.numpy() * spec.range_max,
                          [BEHAVIOURS[int(y[i])] for i in pick], spec, path)
