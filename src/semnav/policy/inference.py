"""The trained transition policy as the navigator uses it, plus export and evaluation.

A policy folder holds `manifest.json` (kind "transition_policy": landmark, transitions, the
environment and network config, ScanSpec, vocabulary, metrics, the command that trained it)
and `actor.safetensors`. `TransitionPolicy.act` is deterministic (the mean action).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from semnav.artifacts import (ArtifactError, artifact_file, load_safetensors, one_line, read_manifest, staged_folder,
                              write_manifest)
from semnav.errors import ConfigError, SemnavError
from semnav.policy.dgppo import DGPPOConfig
from semnav.policy.env import EnvConfig, TransitionVecEnv, make_pool
from semnav.policy.networks import Actor
from semnav.policy.observation import agent_dim, body_to_world, build_observation
from semnav.policy.tasks import LANDMARKS, describe, landmark_transitions
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOURS

KIND = "transition_policy"
FORMAT_VERSION = 1
MAX_WIDTH = 4096  # units per layer (and observation size) a loaded config may ask for; shipped: 64 (73)
EVAL_SEED_BASE = 10_000_000  # held-out worlds: training pools use seeds 100000 * (seed + 1) + i


AGENT_FOLDERS = {"disk": "policy", "car": "policy_car"}  # agent -> folder of its shipped policies


class TransitionPolicy:
    """A landmark's DGPPO actor: state -> world-frame acceleration, deterministic."""

    def __init__(self, actor: Actor, env_cfg: EnvConfig, manifest: dict | None = None) -> None:
        self.actor = actor.eval()
        self.env_cfg = env_cfg
        self.spec: ScanSpec = env_cfg.spec
        self.manifest = manifest or {}

    @property
    def landmark(self) -> str:
        return self.env_cfg.landmark

    @classmethod
    def load(cls, folder: str | Path) -> TransitionPolicy:
        """Load an exported policy folder (manifest.json + actor.safetensors), checked before
        use (issue 17): the manifest's kind, version and config, and every actor tensor's
        name, shape and finiteness. A bad folder raises an ArtifactError naming the file."""
        folder = Path(folder)
        manifest = read_manifest(folder, KIND, FORMAT_VERSION)
        cfg = _config(folder / "manifest.json", manifest.get("config"))
        actor = _actor(cfg, folder / "manifest.json")
        tensors = load_safetensors(artifact_file(folder, "actor.safetensors"), _shapes(actor),
                                   shapes_from="the config in manifest.json")
        actor.load_state_dict({k: torch.from_numpy(v) for k, v in tensors.items()})
        return cls(actor, cfg.env, manifest)

    @classmethod
    def load_default(cls, landmark: str, agent: str = "disk") -> TransitionPolicy:
        """The policy shipped for `agent` in semnav/models/policy/<landmark>/ (the disk
        robot) or semnav/models/policy_car/<landmark>/ (the car)."""
        if landmark not in LANDMARKS:
            raise ConfigError(f"unknown landmark {landmark!r}; expected one of {', '.join(LANDMARKS)}")
        if agent not in AGENT_FOLDERS:
            raise ConfigError(f"unknown agent {agent!r}; expected one of {', '.join(AGENT_FOLDERS)}")
        folder = resources.files("semnav") / "models" / AGENT_FOLDERS[agent] / landmark
        return cls.load(Path(str(folder)))

    @classmethod
    def load_any(cls, folder: str | Path) -> TransitionPolicy:
        """A policy folder, or a training run folder (its last checkpoint)."""
        folder = Path(folder)
        if (folder / "checkpoint" / "state.json").is_file():
            return cls._from_checkpoint(folder)
        return cls.load(folder)

    @classmethod
    def _from_checkpoint(cls, run: Path) -> TransitionPolicy:
        """The actor of a training run's last checkpoint, checked as `load` checks a policy."""
        run = Path(run)
        state = artifact_file(run, "checkpoint/state.json")
        try:
            meta = json.loads(state.read_text())
            if not isinstance(meta, dict):
                raise ValueError(f"expected a JSON object, got {type(meta).__name__}")
            info = {"config": meta["config"], "iteration": meta["iteration"], "env_steps": meta["env_steps"],
                    "wall_s": meta["wall_s"]}
        except (json.JSONDecodeError, UnicodeDecodeError, OSError, RecursionError, KeyError, ValueError) as e:
            raise ArtifactError(f"{state} is corrupt: {one_line(e)}") from e
        cfg = _config(state, info["config"])
        actor = _actor(cfg, state)
        prefix = "net.actor."
        shapes = {prefix + k: v for k, v in _shapes(actor).items()}
        path = artifact_file(run, "checkpoint/state.safetensors")
        tensors = load_safetensors(path, shapes, extra_ok=True, shapes_from="the config in state.json")
        actor.load_state_dict({k[len(prefix):]: torch.from_numpy(v) for k, v in tensors.items() if k in shapes})
        return cls(actor, cfg.env, info)

    def act(self, scan: np.ndarray, velocity: np.ndarray, yaw: np.ndarray, current: np.ndarray,
            start: np.ndarray, goal: np.ndarray, bearing: np.ndarray) -> np.ndarray:
        """(N, 2) float32 world-frame accelerations (m/s^2) for N robots.

        scan (N, n_beams) m (sanitised, ScanSpec of the manifest); velocity (N, 2) m/s world
        frame; yaw (N,) rad; current/start/goal (N,) behaviour ids; bearing (N,) rad world frame."""
        obs = build_observation(scan, velocity, yaw, current, start, goal, bearing, self.spec,
                                self.env_cfg.speed_max)
        return body_to_world(self.act_body(obs) * self.env_cfg.robot.accel_max, yaw).astype(np.float32)

    def act_body(self, obs: np.ndarray) -> np.ndarray:
        """Mean action (body frame, / accel_max, clipped to [-1, 1]) for packed observations."""
        with torch.inference_mode():
            mean, _ = self.actor(torch.as_tensor(obs, dtype=torch.float32))
        return np.clip(mean.numpy(), -1.0, 1.0)


def _config(where: Path, config) -> DGPPOConfig:
    try:
        if not isinstance(config, dict):
            raise TypeError(f"'config' must be an object, got {type(config).__name__}")
        return DGPPOConfig.from_dict(config)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise ArtifactError(f"{where} is corrupt: bad 'config' ({one_line(e)})") from e


def _actor(cfg: DGPPOConfig, where: Path) -> Actor:
    width = cfg.width
    if isinstance(width, bool) or not isinstance(width, int) or not 1 <= width <= MAX_WIDTH:
        raise ArtifactError(f"{where}: network width {width!r} is not an integer in [1, {MAX_WIDTH}]")
    try:
        dim = agent_dim(cfg.env.spec)
        if not 1 <= dim <= MAX_WIDTH:
            raise ValueError(f"an observation of {dim} numbers (ScanSpec {cfg.env.spec})")
        return Actor(dim, width)
    except (TypeError, ValueError, RuntimeError) as e:
        raise ArtifactError(f"{where}: its config builds no actor ({one_line(e)})") from e


def _shapes(actor: Actor) -> dict[str, tuple[int, ...]]:
    return {k: tuple(v.shape) for k, v in actor.state_dict().items()}


def export_policy(run: str | Path, out: str | Path, command: str | None = None,
                  metrics: dict | None = None) -> Path:
    """Write a policy folder from a run folder's last checkpoint (actor weights only)."""
    policy = TransitionPolicy._from_checkpoint(Path(run))
    with staged_folder(out) as tmp:
        save_file({k: v.contiguous() for k, v in policy.actor.state_dict().items()}, str(tmp / "actor.safetensors"))
        write_manifest(tmp, KIND, FORMAT_VERSION, landmark=policy.landmark,
                       transitions=[describe(p) for p in (policy.env_cfg.transitions
                                                          or landmark_transitions(policy.landmark))],
                       vocabulary=list(BEHAVIOURS), scan_spec=policy.spec.__dict__,
                       config=policy.manifest["config"], iteration=policy.manifest["iteration"],
                       env_steps=policy.manifest["env_steps"], train_wall_s=policy.manifest["wall_s"],
                       command=command, metrics=metrics or {})
    return Path(out)


def evaluate(policy: TransitionPolicy, landmark: str | None = None, episodes: int = 200,
             bearing_error_deg: float = 0.0, seed: int = 0, n_worlds: int = 50, progress: bool = False,
             env_overrides: dict | None = None) -> dict:
    """Run `episodes` held-out episodes (worlds from seeds EVAL_SEED_BASE + seed * 1000 + i,
    every posed transition in turn, bearing error U(-x, x) per episode) with the deterministic policy;
    success, collision and timeout rates overall and per transition. Same seed, same episodes."""
    import numba
    from tqdm import tqdm

    numba.set_num_threads(1)  # see Trainer.__init__: parallel kernels stall on a shared CPU
    landmark = landmark or policy.landmark
    cfg = policy.env_cfg
    cfg = EnvConfig(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, "landmark": landmark,
                       "label_noise": 0.0, "observed_labels": "truth", "moving_agents": 0,
                       **(env_overrides or {})})
    rng = np.random.default_rng([EVAL_SEED_BASE, seed])
    pool = make_pool(cfg, EVAL_SEED_BASE + seed * 1000 + np.arange(n_worlds))
    # Transitions in turn (every one the pool poses, equally often), each in the next world
    # that poses it, so that every transition is tested across many worlds.
    pairs = sorted({p for w in pool for p in w.tasks})
    posing = {p: [k for k, w in enumerate(pool) if p in w.tasks] for p in pairs}
    world_of = np.empty(episodes, np.int64)
    specs = []
    for i in range(episodes):
        pair = pairs[i % len(pairs)]
        world_of[i] = posing[pair][(i // len(pairs)) % len(posing[pair])]
        specs.append((pair, float(np.deg2rad(rng.uniform(-bearing_error_deg, bearing_error_deg)))))
    env = TransitionVecEnv(cfg, pool, episodes, rng, auto_reset=False, episode_specs=specs, world_of=world_of)
    obs, _ = env.reset()
    done = np.zeros(episodes, bool)
    success = np.zeros(episodes, bool)
    unsafe = np.zeros(episodes, bool)
    for _ in tqdm(range(cfg.max_steps), desc=f"eval {landmark}", disable=not progress):
        action = policy.act_body(obs)
        action[done] = 0.0
        res = env.step(action)
        new = (res.terminated | res.truncated) & ~done
        success |= new & res.success
        unsafe |= new & res.unsafe
        done |= new
        obs = res.obs
        if done.all():
            break
    per = {}
    pairs = [(int(env.start[i]), int(env.goal[i])) for i in range(episodes)]
    for pair in sorted(set(pairs)):
        m = np.array([p == pair for p in pairs])
        per[describe(pair)] = {"n": int(m.sum()), "success": float(success[m].mean()),
                               "collision": float(unsafe[m].mean())}
    return {"landmark": landmark, "episodes": episodes, "bearing_error_deg": bearing_error_deg, "seed": seed,
            "success": float(success.mean()), "collision": float(unsafe.mean()),
            "timeout": float((~success & ~unsafe).mean()), "per_transition": per}
