"""Figures of the perception pipeline, as PNG: the VAE loss curve, scans beside their
reconstructions (polar, as the paper's Fig. 3) and the normalised confusion matrix (Fig. 5)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from semnav.artifacts import atomic_path  # noqa: E402
from semnav.sensors.scan import ScanSpec  # noqa: E402


def _save(fig, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def loss_curve(history: dict[str, list[float]], path: str | Path, title: str = "VAE training") -> None:
    guided = any(v > 0 for v in history.get("train/ce", []))
    fig, axes = plt.subplots(1, 3 if guided else 2, figsize=(13.5 if guided else 9, 3.4))
    epochs = np.arange(1, len(history["train/mse"]) + 1)
    for split in ("train", "val"):
        axes[0].plot(epochs, history[f"{split}/mse"], marker="o", label=f"{split} MSE")
        axes[1].plot(epochs, history[f"{split}/kl"], marker="o", label=f"{split} KL")
        if guided:
            axes[2].plot(epochs, history[f"{split}/ce"], marker="o", label=f"{split} label CE")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("reconstruction MSE (normalised range$^2$)")
    axes[1].set_ylabel("KL to N(0, I) (nats)")
    if guided:
        axes[2].set_ylabel("label-guidance cross-entropy (nats)")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.legend()
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    _save(fig, path)


def reconstructions(scans: np.ndarray, recon: np.ndarray, titles: list[str], spec: ScanSpec,
                    path: str | Path) -> None:
    """Polar plots of scans (metres) with their reconstructions, one panel per scan; the
    robot faces up (beam 0)."""
    n = len(scans)
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, subplot_kw={"projection": "polar"}, figsize=(3.2 * cols, 3.3 * rows))
    theta = np.append(spec.angles, spec.angles[0])
    for ax, s, r, t in zip(np.ravel(axes), scans, recon, titles):
        ax.plot(theta, np.append(s, s[0]), color="k", lw=1.4, label="scan")
        ax.plot(theta, np.append(r, r[0]), color="tab:red", lw=1.2, ls="--", label="reconstruction")
        ax.set_theta_zero_location("N")
        ax.set_ylim(0, spec.range_max)
        ax.set_title(t, fontsize=9)
        ax.tick_params(labelsize=6)
        ax.set_rlabel_position(67.5)
        ax.set_thetagrids(range(0, 360, 90), ["front", "left", "back", "right"], fontsize=7)
    fig.subplots_adjust(hspace=0.45, wspace=0.3)
    for ax in np.ravel(axes)[n:]:
        ax.set_visible(False)
    np.ravel(axes)[0].legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.25, -0.2))
    _save(fig, path)


def confusion_figure(matrix: np.ndarray, rows: list[str], cols: list[str], path: str | Path, title: str) -> None:
    fig, ax = plt.subplots(figsize=(8.5, 7))
    im = ax.imshow(matrix, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            if matrix[i, j] >= 0.005:
                ax.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=6.5,
                        color="white" if matrix[i, j] > 0.5 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("ground truth")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.04)
    _save(fig, path)
