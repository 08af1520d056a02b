"""Learning curves of DGPPO runs: episode return, cost, success and unsafe fraction."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from semnav.errors import SemnavError

PANELS = (("rollout/episode_return", "episode return"), ("rollout/cost", "mean cost h"),
          ("rollout/success", "success fraction"), ("rollout/unsafe", "unsafe fraction"))


def _read(run: Path) -> dict[str, np.ndarray]:
    path = run / "metrics.csv"
    if not path.is_file():
        raise SemnavError(f"{path} is missing: {run} is not a training run folder")
    try:
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise ValueError("no rows")
        return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    except (ValueError, TypeError, KeyError, UnicodeDecodeError, csv.Error) as e:
        raise SemnavError(f"{path} is not a metrics table ({' '.join(str(e).split())})") from None


def _smooth(y: np.ndarray, k: int = 5) -> np.ndarray:
    """Moving average over k iterations (nan-aware: iterations with no finished episode)."""
    y = np.asarray(y, dtype=float)
    out = np.empty_like(y)
    for i in range(len(y)):
        w = y[max(0, i - k + 1): i + 1]
        w = w[np.isfinite(w)]
        out[i] = w.mean() if len(w) else np.nan
    return out


def plot_learning_curves(runs: list[Path], out: Path) -> Path:
    """One PNG with a panel per metric against environment steps, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.4))
    for run in runs:
        data = _read(Path(run))
        missing = [k for k in ("env_steps", *(key for key, _ in PANELS)) if k not in data]
        if missing:
            raise SemnavError(f"{Path(run) / 'metrics.csv'} lacks the column(s) {', '.join(missing)}")
        x = data["env_steps"] / 1e6
        for ax, (key, title) in zip(axes, PANELS):
            ax.plot(x, _smooth(data[key]), label=Path(run).name)
            ax.set_title(title)
            ax.set_xlabel("environment steps (millions)")
            ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("DGPPO transition policies (stochastic rollouts, 45 deg bearing noise, 5-iteration mean)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
