"""A torch-free forward pass of the VAE encoder mean, for live classification.

Activations are kept channels-last, (B, beams, C), so each circular convolution is one
gather (precomputed wrap-around indices) and one 2-D matmul over all scans and output
beams at once, in float64; one scan costs a handful of small numpy calls and a batch runs
as a few large GEMMs. It is tested to agree
with the torch encoder to float precision; the classifier uses only this path, both when it
is fitted and when it predicts, so its embeddings are the same numbers in both.
"""

from __future__ import annotations

import numpy as np
from threadpoolctl import ThreadpoolController

from semnav.perception.config import VAEConfig
from semnav.perception.vae import conv_lengths
from semnav.vocabulary import N_BEHAVIOURS

CHUNK = 128  # scans per forward pass in a large batch


def vae_shapes(n_beams: int, cfg: VAEConfig) -> dict[str, tuple[int, ...]]:
    """The shape of every tensor of a `ConvVAE(n_beams, cfg)` state_dict, computed without
    torch: what a model folder's vae.safetensors must hold (checked at load, issue 17)."""
    lengths = conv_lengths(n_beams, len(cfg.channels))
    shapes: dict[str, tuple[int, ...]] = {}
    c_in = 2 if cfg.mask_channel else 1
    for i, c in enumerate(cfg.channels):
        shapes[f"enc_convs.{i}.weight"], shapes[f"enc_convs.{i}.bias"] = (c, c_in, cfg.kernel), (c,)
        c_in = c
    flat = cfg.channels[-1] * lengths[-1]
    shapes.update({"enc_fc.weight": (cfg.hidden, flat), "enc_fc.bias": (cfg.hidden,),
                   "enc_out.weight": (2 * cfg.latent_dim, cfg.hidden), "enc_out.bias": (2 * cfg.latent_dim,),
                   "dec_fc.weight": (cfg.hidden, cfg.latent_dim), "dec_fc.bias": (cfg.hidden,),
                   "dec_fc2.weight": (flat, cfg.hidden), "dec_fc2.bias": (flat,)})
    rev = list(cfg.channels[::-1])
    for i, (a, b) in enumerate(zip(rev, rev[1:] + [1])):
        shapes[f"dec_convs.{i}.weight"], shapes[f"dec_convs.{i}.bias"] = (b, a, cfg.kernel), (b,)
    if cfg.label_weight > 0:
        shapes.update({"label_head.0.weight": (cfg.hidden, cfg.latent_dim), "label_head.0.bias": (cfg.hidden,),
                       "label_head.2.weight": (N_BEHAVIOURS, cfg.hidden), "label_head.2.bias": (N_BEHAVIOURS,)})
    return shapes


class NumpyEncoder:
    """z = mu(scan / range_max) from the VAE's safetensors weights (torch state_dict names).
    A mask-channel model (cfg.mask_channel, issue 16) reads (x * m, m) per beam."""

    def __init__(self, weights: dict[str, np.ndarray], n_beams: int, cfg: VAEConfig) -> None:
        self.latent_dim = cfg.latent_dim
        self.mask_channel = cfg.mask_channel
        lengths = conv_lengths(n_beams, len(cfg.channels))
        pad = cfg.kernel // 2
        self.layers = []
        length_in = n_beams
        for i, length_out in enumerate(lengths):
            w = np.asarray(weights[f"enc_convs.{i}.weight"], dtype=np.float64)  # (C_out, C_in, K)
            b = np.asarray(weights[f"enc_convs.{i}.bias"], dtype=np.float64)
            stride = 1 if i == 0 else 2
            # idx[o, k]: input beam read by output beam o at kernel tap k, wrapping around.
            idx = (np.arange(length_out)[:, None] * stride + np.arange(cfg.kernel)[None, :] - pad) % length_in
            # (K*C_in, C_out), matching the gathered windows' (tap, channel) order.
            self.layers.append((idx, np.ascontiguousarray(w.transpose(2, 1, 0).reshape(-1, w.shape[0])), b))
            length_in = length_out
        # torch flattens (C, L) channel-major; reorder the dense weights for (L, C) rows.
        fc = np.asarray(weights["enc_fc.weight"], dtype=np.float64)
        c_last = cfg.channels[-1]
        self.fc_w = np.ascontiguousarray(fc.reshape(len(fc), c_last, -1).transpose(0, 2, 1).reshape(len(fc), -1).T)
        self.fc_b = np.asarray(weights["enc_fc.bias"], dtype=np.float64)
        # Only the mean half of the output layer is needed for the embedding.
        self.out_w = np.ascontiguousarray(np.asarray(weights["enc_out.weight"], dtype=np.float64)[: cfg.latent_dim].T)
        self.out_b = np.asarray(weights["enc_out.bias"], dtype=np.float64)[: cfg.latent_dim]
        # Found once: a threadpoolctl controller costs ~0.5 ms to build, its limit() ~25 us.
        self._blas = ThreadpoolController()

    def __call__(self, x: np.ndarray, m: np.ndarray | None = None) -> np.ndarray:
        """x: (B, L) normalised scans -> (B, D) float64 embeddings; m: (B, L) validity
        mask in {0, 1} for a mask-channel model (None: every beam seen), ignored otherwise."""
        x = np.asarray(x, dtype=np.float64)
        if self.mask_channel:
            m = np.ones_like(x) if m is None else np.asarray(m, dtype=np.float64)
            x = np.stack([x * m, m], axis=-1)  # (B, L, 2)
        # One BLAS thread at every batch size, large batches in cache-sized chunks. Measured
        # on the 2-core project machine: a whole 12,800-scan batch ran at 4k scans/s
        # (memory-bound intermediates, BLAS threads fighting), 128-scan chunks on one thread
        # at 34k/s; and a live batch of 24 scans (the 3D missions' classifier call) took
        # 10.6 ms on two threads beside other jobs, 0.67 ms on one.
        with self._blas.limit(limits=1, user_api="blas"):
            if len(x) <= CHUNK:
                return self._forward(x)
            return np.concatenate([self._forward(x[i:i + CHUNK]) for i in range(0, len(x), CHUNK)])

    def _forward(self, x: np.ndarray) -> np.ndarray:
        h = x if x.ndim == 3 else x[:, :, None]  # (B, L, C)
        n = len(h)
        for idx, w, b in self.layers:
            cols = h[:, idx, :].reshape(n * idx.shape[0], -1)  # (B*L_out, K*C_in)
            h = np.maximum(cols @ w + b, 0.0).reshape(n, idx.shape[0], -1)  # (B, L_out, C_out)
        h = np.maximum(h.reshape(n, -1) @ self.fc_w + self.fc_b, 0.0)
        return h @ self.out_w + self.out_b
