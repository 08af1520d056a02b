"""Configuration of the perception pipeline: one dataclass per component (STYLE.md 1).

Every field carries its unit or meaning; the whole `PerceptionConfig` is written into the
model's manifest so that a model folder says how it was made.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from semnav.errors import ConfigError


@dataclass(frozen=True)
class DataConfig:
    """Which simulated drives the training scans come from (semnav.sim.collect)."""

    # Training towns, each driven at every seed: the paper's one environment with every
    # landmark (suburban), plus domain-randomised towns (semnav.world.towns, `varied`).
    towns: tuple[str, ...] = ("suburban", "varied")
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4, 5)  # town seeds driven for training
    robots: int = 48  # robots driven per seed
    steps: int = 600  # control steps (0.1 s) per robot and seed
    collect_seed: int = 0  # seed of the route follower, offset by the town seed
    # The sensor model of semnav.sensors.sensor_model (issue 16, point 2): each robot draws
    # range noise, dropouts, mixed pixels, beam width, clutter, fence gaps, facade recesses
    # and glass within SensorModelConfig's ranges. False: the simulator's ideal scans.
    sensor_model: bool = False

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ConfigError("DataConfig.seeds must name at least one town seed")
        from semnav.world.towns import TOWNS

        if not self.towns or any(t not in TOWNS for t in self.towns):
            raise ConfigError(f"DataConfig.towns must name towns among {', '.join(TOWNS)}, got {self.towns}")
        if self.robots <= 0 or self.steps <= 0:
            raise ConfigError(f"DataConfig.robots and .steps must be positive, got {self.robots}, {self.steps}")


@dataclass(frozen=True)
class VAEConfig:
    """The convolutional VAE (paper III-B) and its training."""

    latent_dim: int = 16  # D of the embedding (paper: 16, the smallest that reconstructs well)
    channels: tuple[int, ...] = (16, 32, 32)  # conv channels; layers after the first halve the beams
    kernel: int = 5  # beams per conv kernel (circular padding: a scan wraps around)
    hidden: int = 64  # units of the dense layer between the convs and the latent
    beta: float = 0.0  # weight of the KL term; 0 gives a plain (deterministic) autoencoder (see README)
    kl_warmup: float = 0.5  # share of training over which the KL weight ramps 0 -> beta (against collapse)
    label_weight: float = 0.01  # weight of a class-balanced cross-entropy from the latent mean to the
    #                            simulator's behaviour labels; 0 = purely unsupervised (the paper)
    epochs: int = 15  # passes over the training scans
    batch_size: int = 512  # scans per gradient step
    lr: float = 2e-3  # Adam learning rate
    seed: int = 0  # torch seed for initialisation, batching and the reparameterisation noise
    threads: int = 1  # torch CPU threads (the machine is shared)
    # Field of view as data (issue 16, point 1). With mask_channel the encoder reads two
    # channels per beam: the normalised range with invalid beams zeroed, and the validity
    # mask (1 seen, 0 not covered by the sensor or no reading); without it (the models
    # before issue 16) one channel of ranges in which an unseen beam reads range_max.
    mask_channel: bool = False
    # Training masks, drawn per scan and batch (only with mask_channel): a share of the scans
    # keeps its full circle; the others see a sector of fov_min..360 degrees around a uniform
    # heading; every scan then loses each beam with a probability drawn in [0, dropout_max].
    full_share: float = 0.3  # share of training scans shown with every beam
    fov_min: float = 180.0  # degrees, narrowest field of view drawn
    dropout_max: float = 0.1  # largest per-beam dropout probability drawn

    def __post_init__(self) -> None:
        if not 0.0 <= self.full_share <= 1.0:
            raise ConfigError(f"VAEConfig.full_share must be a share in [0, 1], got {self.full_share}")
        if not 0.0 < self.fov_min <= 360.0:
            raise ConfigError(f"VAEConfig.fov_min must be in (0, 360] degrees, got {self.fov_min}")
        if not 0.0 <= self.dropout_max < 1.0:
            raise ConfigError(f"VAEConfig.dropout_max must be in [0, 1), got {self.dropout_max}")
        if self.latent_dim <= 0 or self.hidden <= 0 or not self.channels:
            raise ConfigError("VAEConfig.latent_dim, .hidden and .channels must be positive")
        if self.kernel % 2 != 1:
            raise ConfigError(f"VAEConfig.kernel must be odd (centred circular padding), got {self.kernel}")
        if self.beta < 0:
            raise ConfigError(f"VAEConfig.beta must be >= 0, got {self.beta}")
        if not 0.0 <= self.kl_warmup <= 1.0:
            raise ConfigError(f"VAEConfig.kl_warmup must be a share of training in [0, 1], got {self.kl_warmup}")
        if self.epochs <= 0 or self.batch_size <= 0 or self.lr <= 0:
            raise ConfigError("VAEConfig.epochs, .batch_size and .lr must be positive")
        if not self.label_weight >= 0:
            raise ConfigError(f"VAEConfig.label_weight must be >= 0, got {self.label_weight}")

    @property
    def kind(self) -> str:
        """'autoencoder' when beta = 0 (no KL, no sampling), else 'vae'."""
        return "autoencoder" if self.beta == 0 else "vae"


@dataclass(frozen=True)
class ClusterConfig:
    """HDBSCAN over the embeddings (paper III-B) and the live classifier's noise fallback."""

    fit_points: int = 20000  # embeddings HDBSCAN is fitted on (a subsample of the training scans)
    balance: bool = True  # draw the subsample evenly over ground-truth behaviours (rare ones stay dense)
    min_cluster_size: int = 5  # HDBSCAN min_cluster_size (points)
    min_samples: int = 3  # HDBSCAN min_samples (points); approximate_predict looks at 2x this many
    cluster_selection_method: str = "leaf"  # 'eom' or 'leaf' (leaf gives many small, pure clusters)
    label_prior: float = 0.5  # how far the proposed label map leans from the majority over the
    #                          behaviour-balanced fit points (0) to the majority at the behaviours'
    #                          natural frequencies in driving (1); see the README
    fallback_quantile: float = 1.0  # a noise scan joins its nearest cluster when the distance to it is
    fallback_factor: float = 2.0  # below factor x this quantile of the clustered fit points' core distances
    seed: int = 0  # seed of the subsample
    # Share of the fit points embedded under a random training mask (VAEConfig's field of
    # view and dropout draws; mask-channel models only), so that scans of narrower sensors
    # find clusters of their own kind (issue 16); 0 fits full scans only.
    masked_share: float = 0.0

    def __post_init__(self) -> None:
        if self.cluster_selection_method not in ("eom", "leaf"):
            raise ConfigError(f"ClusterConfig.cluster_selection_method must be 'eom' or 'leaf', "
                              f"got {self.cluster_selection_method!r}")
        if self.min_cluster_size < 2 or self.min_samples < 1 or self.fit_points < self.min_cluster_size:
            raise ConfigError("ClusterConfig needs min_cluster_size >= 2, min_samples >= 1, "
                              "fit_points >= min_cluster_size")
        if not 0.0 <= self.label_prior <= 1.0:
            raise ConfigError(f"ClusterConfig.label_prior must be in [0, 1], got {self.label_prior}")
        if not 0.0 <= self.fallback_quantile <= 1.0:
            raise ConfigError(f"ClusterConfig.fallback_quantile must be in [0, 1], got {self.fallback_quantile}")
        if not 0.0 <= self.masked_share <= 1.0:
            raise ConfigError(f"ClusterConfig.masked_share must be a share in [0, 1], got {self.masked_share}")
        if not self.fallback_factor >= 0.0:
            raise ConfigError(f"ClusterConfig.fallback_factor must be >= 0 (inf: always fall back), "
                              f"got {self.fallback_factor}")


@dataclass(frozen=True)
class PerceptionConfig:
    """The whole perception model: data, VAE, clusters."""

    data: DataConfig = field(default_factory=DataConfig)
    vae: VAEConfig = field(default_factory=VAEConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PerceptionConfig":
        def tup(x: dict) -> dict:
            return {k: tuple(v) if isinstance(v, list) else v for k, v in x.items()}
        data = tup(d["data"])
        if "town" in data:  # models written before training towns became a list
            data["towns"] = (data.pop("town"),)
        # Models from before label guidance and label priors had neither.
        vae = {"label_weight": 0.0, **tup(d["vae"])}
        cluster = {"label_prior": 0.0, **tup(d["cluster"])}
        return cls(DataConfig(**data), VAEConfig(**vae), ClusterConfig(**cluster))
