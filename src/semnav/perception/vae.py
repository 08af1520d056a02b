"""The convolutional VAE of paper III-B, in torch (training only; live encoding is numpy,
see `semnav.perception.encoder`).

Scans enter normalised by the range (r / range_max in [0, 1]). Every convolution pads
circularly because beam n-1 neighbours beam 0. The first conv keeps the beam count, each
later one halves it (stride 2); a dense layer then gives the mean and log-variance of a
`latent_dim`-dimensional Gaussian. The decoder mirrors it (nearest upsampling + circular
convs) and ends in a sigmoid, since normalised ranges lie in [0, 1].

Loss per batch: mean over beams and scans of the squared reconstruction error, plus
`beta` times the KL divergence to N(0, I) (summed over latent dimensions, averaged over
scans). With beta = 0 the model is a plain autoencoder: the encoder mean is used directly
and no noise is drawn. The KL weight ramps linearly from 0 to beta over the first
`kl_warmup` share of the gradient steps: with the full weight from the start, the
encoder collapses onto the prior before the decoder has learned to use the latent, and
the model sits at the mean scan (seen on small data sets).

Label guidance (`label_weight` > 0, simulation only): a small head reads the behaviour
from the latent mean, and its class-balanced cross-entropy joins the loss, so that scans
of different behaviours that reconstruct alike are pulled apart in the latent space the
clusters are found in. Balanced (each behaviour weighted by its inverse frequency) because
macro recall is the target and a bridge exit is ~1% of driving. The clusters and the label
map are still found and proposed exactly as without it; the head itself is never used to
classify.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from semnav.errors import ConfigError
from semnav.perception.config import VAEConfig
from semnav.vocabulary import N_BEHAVIOURS

LOGVAR_INIT = -6.0  # initial log-variance of the posterior


def conv_lengths(n_beams: int, layers: int) -> list[int]:
    """Beams after each conv layer: the first keeps n_beams, each later one halves it."""
    if n_beams % (2 ** (layers - 1)) != 0:
        raise ConfigError(f"{n_beams} beams cannot be halved {layers - 1} times; "
                          f"choose n_beams divisible by {2 ** (layers - 1)} or fewer conv layers")
    return [n_beams // (2 ** max(i, 0)) for i in range(layers)]


class ConvVAE(nn.Module):
    """Encoder f_phi: scan (B, L) in [0, 1] -> (mu, logvar) (B, D); decoder g_theta: z -> scan.

    With cfg.mask_channel the encoder also takes the validity mask m (B, L) in {0, 1} and
    reads the two channels (x * m, m): a beam the sensor did not see is 0 with mask 0, never
    free space (issue 16). The decoder always reconstructs the whole circle."""

    def __init__(self, n_beams: int, cfg: VAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        lengths = conv_lengths(n_beams, len(cfg.channels))
        pad = cfg.kernel // 2
        convs, c_in = [], 2 if cfg.mask_channel else 1
        for i, c in enumerate(cfg.channels):
            convs.append(nn.Conv1d(c_in, c, cfg.kernel, stride=1 if i == 0 else 2, padding=pad,
                                   padding_mode="circular"))
            c_in = c
        self.enc_convs = nn.ModuleList(convs)
        self.flat = cfg.channels[-1] * lengths[-1]
        self.last_length = lengths[-1]
        self.enc_fc = nn.Linear(self.flat, cfg.hidden)
        self.enc_out = nn.Linear(cfg.hidden, 2 * cfg.latent_dim)
        self.dec_fc = nn.Linear(cfg.latent_dim, cfg.hidden)
        self.dec_fc2 = nn.Linear(cfg.hidden, self.flat)
        rev = list(cfg.channels[::-1])
        self.dec_convs = nn.ModuleList(
            nn.Conv1d(a, b, cfg.kernel, padding=pad, padding_mode="circular")
            for a, b in zip(rev, rev[1:] + [1]))
        self.upsample = [i < len(rev) - 1 for i in range(len(rev))]
        if cfg.label_weight > 0:
            self.label_head = nn.Sequential(nn.Linear(cfg.latent_dim, cfg.hidden), nn.ReLU(),
                                            nn.Linear(cfg.hidden, N_BEHAVIOURS))
        # Start with a small posterior spread (sigma ~ 0.05): with sigma ~ 1 at
        # initialisation the sampled z is noise that swamps the still-small means, the
        # decoder learns to ignore z and outputs the mean scan (posterior collapse).
        with torch.no_grad():
            self.enc_out.bias[cfg.latent_dim:] = LOGVAR_INIT

    def encode(self, x: torch.Tensor, m: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        if self.cfg.mask_channel:
            m = torch.ones_like(x) if m is None else m
            h = torch.stack([x * m, m], dim=1)
        else:
            h = x.unsqueeze(1)
        for conv in self.enc_convs:
            h = torch.relu(conv(h))
        h = torch.relu(self.enc_fc(h.flatten(1)))
        mu, logvar = self.enc_out(h).chunk(2, dim=1)
        return mu, logvar

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.dec_fc2(torch.relu(self.dec_fc(z))))
        h = h.view(len(z), -1, self.last_length)
        for i, (conv, up) in enumerate(zip(self.dec_convs, self.upsample)):
            if up:
                h = h.repeat_interleave(2, dim=2)
            h = conv(h)
            h = torch.sigmoid(h) if i == len(self.dec_convs) - 1 else torch.relu(h)
        return h.squeeze(1)

    def forward(self, x: torch.Tensor, m: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        mu, logvar = self.encode(x, m)
        if self.cfg.beta > 0 and self.training:
            # Reparameterisation trick: z = mu + sigma * eps keeps the sample differentiable.
            z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        else:
            z = mu
        return self.decode(z), mu, logvar

    def loss(self, x: torch.Tensor, beta: float | None = None, labels: torch.Tensor | None = None,
             class_weight: torch.Tensor | None = None, m: torch.Tensor | None = None,
             target_valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(total, mse, kl, ce): mse averaged over beams and scans, kl summed over D and averaged
        over scans, ce the class-weighted cross-entropy of the label head (0 without labels);
        total = mse + beta * kl + label_weight * ce (beta defaults to the configured one).
        m: the input mask (mask-channel models); target_valid: the beams the recorded scan
        itself has (mse is averaged over those only: a dropout has nothing to reconstruct)."""
        beta = self.cfg.beta if beta is None else beta
        recon, mu, logvar = self(x, m)
        if target_valid is None:
            mse = torch.mean((recon - x) ** 2)
        else:
            mse = torch.sum(target_valid * (recon - x) ** 2) / torch.clamp(target_valid.sum(), min=1.0)
        kl = torch.mean(-0.5 * torch.sum(1 + logvar - mu ** 2 - logvar.exp(), dim=1))
        total = mse + beta * kl if self.cfg.beta > 0 else mse
        ce = torch.zeros(())
        if self.cfg.label_weight > 0 and labels is not None:
            ce = nn.functional.cross_entropy(self.label_head(mu), labels, weight=class_weight)
            total = total + self.cfg.label_weight * ce
        return total, mse, kl, ce


def balanced_class_weight(labels: np.ndarray) -> torch.Tensor:
    """Inverse-frequency weights over the vocabulary, mean 1 over the behaviours present."""
    counts = np.bincount(labels, minlength=N_BEHAVIOURS).astype(float)
    w = np.where(counts > 0, 1.0 / np.maximum(counts, 1.0), 0.0)
    return torch.tensor(w * (counts > 0).sum() / w.sum(), dtype=torch.float32)


def train_vae(x: np.ndarray, cfg: VAEConfig, val_share: float = 0.05, progress: bool = True,
              labels: np.ndarray | None = None,
              valid: np.ndarray | None = None) -> tuple[ConvVAE, dict[str, list[float]]]:
    """Train on normalised scans x (N, L) in [0, 1] (and their behaviour ids when
    cfg.label_weight > 0); returns the model (eval mode) and the per-epoch history of
    train/val total, mse, kl and ce.

    Mask-channel models (issue 16): `valid` (N, L) bool are the beams each recorded scan
    has (all when None); every batch draws fresh training masks (dataset.draw_masks) that
    hide further beams from the encoder, and the loss reconstructs every valid beam, the
    hidden ones included, so that a partial scan embeds where its whole circle does."""
    from semnav.perception.dataset import draw_masks

    if cfg.label_weight > 0:
        if labels is None or len(labels) != len(x):
            raise ConfigError("VAEConfig.label_weight > 0 needs one behaviour label per training scan")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    gen = np.random.default_rng(cfg.seed)
    x = np.asarray(x, dtype=np.float32)
    y = np.zeros(len(x), dtype=np.int64) if labels is None else np.asarray(labels, dtype=np.int64)
    order = gen.permutation(len(x))
    n_val = max(int(len(x) * val_share), 1) if len(x) > 20 else 0
    val, val_y = torch.from_numpy(x[order[:n_val]]), torch.from_numpy(y[order[:n_val]])
    train, train_y = torch.from_numpy(x[order[n_val:]]), torch.from_numpy(y[order[n_val:]])
    guided = labels is not None and cfg.label_weight > 0
    ok = np.ones(x.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    val_ok, train_ok = torch.from_numpy(ok[order[:n_val]]), torch.from_numpy(ok[order[n_val:]])
    mask_gen = np.random.default_rng([cfg.seed, 16])

    def masks(target: torch.Tensor) -> torch.Tensor | None:
        if not cfg.mask_channel:
            return None
        drawn = draw_masks(mask_gen, len(target), target.shape[1], cfg.full_share, cfg.fov_min, cfg.dropout_max)
        return (target & torch.from_numpy(drawn)).float()

    val_m = masks(val_ok)
    class_weight = balanced_class_weight(y[order[n_val:]]) if guided else None
    model = ConvVAE(x.shape[1], cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    keys = ("total", "mse", "kl", "ce")
    history: dict[str, list[float]] = {f"{s}/{k}": [] for s in ("train", "val") for k in keys}
    batches = max(len(train) // cfg.batch_size, 1)
    bar = tqdm(total=cfg.epochs * batches, desc="train VAE", unit="batch", disable=not progress)
    warmup_steps = cfg.kl_warmup * cfg.epochs * batches
    step = 0
    for _epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(len(train))
        sums = np.zeros(len(keys))
        for b in range(batches):
            idx = perm[b * cfg.batch_size:(b + 1) * cfg.batch_size]
            ramp = min(1.0, (step + 1) / warmup_steps) if warmup_steps > 0 else 1.0
            tv = train_ok[idx]
            losses = model.loss(train[idx], cfg.beta * ramp, train_y[idx] if guided else None, class_weight,
                                masks(tv), tv.float() if cfg.mask_channel else None)
            step += 1
            opt.zero_grad()
            losses[0].backward()
            opt.step()
            sums += [v.item() for v in losses]
            bar.update(1)
        sched.step()
        for k, v in zip(keys, sums / batches):
            history[f"train/{k}"].append(float(v))
        model.eval()
        with torch.inference_mode():
            vals = (model.loss(val, None, val_y if guided else None, class_weight, val_m,
                               val_ok.float() if cfg.mask_channel else None) if n_val
                    else (torch.tensor(np.nan),) * len(keys))
        for k, v in zip(keys, vals):
            history[f"val/{k}"].append(float(v))
        bar.set_postfix(mse=f"{history['train/mse'][-1]:.2e}", val=f"{history['val/mse'][-1]:.2e}")
    bar.close()
    model.eval()
    return model, history


def state_arrays(model: ConvVAE) -> dict[str, np.ndarray]:
    """The weights as float32 numpy arrays keyed by torch's state_dict names (for safetensors)."""
    return {k: v.detach().cpu().numpy().astype(np.float32).copy() for k, v in model.state_dict().items()}


def load_state_arrays(model: ConvVAE, arrays: dict[str, np.ndarray]) -> ConvVAE:
    model.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in arrays.items()})
    return model.eval()
