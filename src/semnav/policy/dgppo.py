"""DGPPO for one robot: PPO whose update is constrained by a learned discrete graph CBF.

Zhang, So, Black, Fan, "Discrete GCBF Proximal Policy Optimization for Multi-agent Safe
Optimal Control", ICLR 2025 (paper sections cited as [DGPPO sec. N]; the equations below follow
the official MIT-REALM/dgppo code as summarised in the project's notes, sections 1a-1d).

One iteration:
1. roll out the stochastic policy (rollout.collect), keeping terminated and truncated apart;
2. task value target Q_l by GAE on the reward;                           [DGPPO sec. 4, notes 1a]
3. constraint value target Q_h: lambda-return of the discounted max of future cost
   B(h, V') = max(h, (1 - gamma) h + gamma V');                          [DGPPO sec. 4, notes 1b]
4. discrete CBF condition on each transition:
   D_t = (Vh(x_{t+1}) - Vh(x_t)) / dt + alpha Vh(x_t) <= 0;              [DGPPO sec. 3-4, notes 1c]
5. advantage A = 1[D_t <= 0] * A_l - nu * relu(D_t + eps): the task advantage where the
   condition holds, only the push to reduce the violation where it does not;
6. PPO clipped surrogate on A, L2 losses on Vl and Vh, three Adam optimisers with global
   gradient-norm clipping.
Deviation from the reference, to halve the simulation cost on a CPU: Vh is fitted on the
stochastic rollout rather than on a second, deterministic one (notes 0.2).

Training is cut into segments of `checkpoint_every` iterations. Each segment draws its
worlds and reseeds every generator from (seed, segment), and ends with a checkpoint, so a run
killed at any moment and resumed from its last checkpoint ends bit-identical to one never
interrupted.
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numba
import numpy as np
import torch
from safetensors.torch import save_file

from semnav.artifacts import ArtifactError, artifact_file, atomic_path, load_safetensors, one_line, staged_folder
from semnav.errors import ConfigError
from semnav.policy.env import EnvConfig, TransitionVecEnv, make_pool
from semnav.policy.networks import Actor, Critic
from semnav.policy.observation import agent_dim
from semnav.policy.rollout import Carry, collect, gae, max_backup_target


@dataclass(frozen=True)
class DGPPOConfig:
    """Hyperparameters of one training run (saved with every checkpoint)."""

    iterations: int = 400  # policy updates
    n_envs: int = 64  # parallel robots
    n_steps: int = 64  # steps per robot per iteration (batch = n_envs * n_steps)
    pool_size: int = 96  # pre-generated scenario worlds
    worlds_per_segment: int = 32  # worlds the robots are spread over within one segment
    checkpoint_every: int = 10  # iterations per segment (new worlds, reseed, checkpoint)
    gamma: float = 0.99  # discount per step (0.1 s)
    gae_lambda: float = 0.95  # lambda of GAE and of the Vh lambda-return
    clip: float = 0.2  # PPO ratio clip
    epochs: int = 3  # passes over each batch
    minibatches: int = 2  # minibatches per pass
    lr_actor: float = 3e-4  # Adam step size of the policy
    lr_critic: float = 1e-3  # Adam step size of Vl and Vh
    max_grad_norm: float = 2.0  # global gradient-norm clip per network (notes 1d)
    entropy_coef: float = 0.001  # entropy bonus weight
    alpha: float = 3.0  # 1/s, class-kappa gain of the discrete CBF (alpha * dt = 0.3, as in DGPPO)
    cbf_eps: float = 0.01  # margin added to the violation D (notes 1c)
    cbf_weight: float = 1.0  # nu at the start; doubled at 50 % and again at 75 % of iterations
    width: int = 64  # hidden width of every network
    seed: int = 0  # seeds worlds, spawns, noise and network initialisation
    torch_threads: int = 1  # CPU threads for torch (the machine is shared)
    minutes: float | None = None  # wall-clock budget; training stops at the first segment end past it
    init_from: str | None = None  # policy folder whose actor starts the run (fine-tuning); None = random
    env: EnvConfig = field(default_factory=EnvConfig)

    def __post_init__(self) -> None:
        for name in ("iterations", "n_envs", "n_steps", "pool_size", "worlds_per_segment", "checkpoint_every",
                     "epochs", "minibatches"):
            if getattr(self, name) < 1:
                raise ConfigError(f"DGPPOConfig.{name} must be a positive integer, got {getattr(self, name)}")
        if (self.n_envs * self.n_steps) % self.minibatches:
            raise ConfigError("n_envs * n_steps must be divisible by minibatches")

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> DGPPOConfig:
        from semnav.policy.tasks import TaskConfig
        from semnav.sensors.scan import ScanSpec
        from semnav.sim.car import CarConfig
        from semnav.sim.dynamics import RobotConfig

        e = dict(d["env"])
        e["robot"], e["spec"], e["tasks"] = RobotConfig(**e["robot"]), ScanSpec(**e["spec"]), TaskConfig(**e["tasks"])
        e["car"] = CarConfig(**e["car"]) if e.get("car") else None
        if e.get("transitions") is not None:
            e["transitions"] = tuple(tuple(p) for p in e["transitions"])
        top = {f.name: d[f.name] for f in fields(DGPPOConfig) if f.name in d and f.name != "env"}
        return DGPPOConfig(**top, env=EnvConfig(**e))


def cbf_weight(cfg: DGPPOConfig, iteration: int) -> float:
    """nu(step): piecewise constant, x2 at 50 % and x4 at 75 % of training (notes 1c)."""
    frac = iteration / cfg.iterations
    return cfg.cbf_weight * (4.0 if frac >= 0.75 else 2.0 if frac >= 0.5 else 1.0)


def advantages(rollout, cfg: DGPPOConfig, dt: float, iteration: int) -> dict[str, np.ndarray]:
    """Targets and the constrained advantage of one rollout, all from pre-update networks."""
    done = rollout.terminated | rollout.truncated
    # Task: GAE, A_l = sum_k (gamma lam)^k delta_{t+k}; Q_l = A_l + Vl.      [notes 1a]
    adv_l, q_l = gae(rollout.rewards, rollout.values, rollout.next_values, rollout.terminated,
                     rollout.truncated, cfg.gamma, cfg.gae_lambda)
    # Constraint: Q_h = lambda-return of max(h, (1-gamma) h + gamma Vh').    [notes 1b]
    q_h = max_backup_target(rollout.h, rollout.vh, rollout.next_vh, done, cfg.gamma, cfg.gae_lambda)
    # Discrete CBF condition: D = (Vh(x_{t+1}) - Vh(x_t)) / dt + alpha Vh(x_t).  [DGPPO sec. 4, notes 1c]
    d = (rollout.next_vh - rollout.vh) / dt + cfg.alpha * rollout.vh
    adv = constrained_advantage(adv_l, d, cfg.cbf_eps, cbf_weight(cfg, iteration))
    return {"adv": adv, "q_l": q_l, "q_h": q_h, "safe": d <= 0.0}


def constrained_advantage(adv_l: np.ndarray, d: np.ndarray, eps: float, nu: float) -> np.ndarray:
    """A = 1[D <= 0] * normalise(A_l) - nu * relu(D + eps)  (reward convention: larger is better;
    the reference's cost form is A_cost = safe * A_l + nu * A_cbf with A = -A_cost).  [notes 1c]"""
    a_l = (adv_l - adv_l.mean()) / (adv_l.std() + 1e-8)
    safe = d <= 0.0
    return safe * a_l - nu * np.maximum(d + eps, 0.0)


class Trainer:
    """Runs DGPPO for one landmark and writes checkpoints and metrics into `out`."""

    def __init__(self, cfg: DGPPOConfig, out: str | Path, progress: bool = True) -> None:
        self.cfg, self.out, self.progress = cfg, Path(out), progress
        torch.set_num_threads(cfg.torch_threads)
        # The ray caster's numba kernels are parallel; on a shared 2-core machine their thread
        # hand-offs cost ~100x the work for the few robots of one world (measured), so run
        # them on the calling thread too.
        numba.set_num_threads(min(cfg.torch_threads, numba.config.NUMBA_NUM_THREADS))
        torch.manual_seed(cfg.seed)
        adim = agent_dim(cfg.env.spec)
        self.actor = Actor(adim, cfg.width)
        self.vl = Critic(adim, cfg.width)
        self.vh = Critic(adim, cfg.width)
        self.opts = {
            "actor": torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor, eps=1e-5),
            "vl": torch.optim.Adam(self.vl.parameters(), lr=cfg.lr_critic, eps=1e-5),
            "vh": torch.optim.Adam(self.vh.parameters(), lr=cfg.lr_critic, eps=1e-5),
        }
        self.iteration = 0
        self.env_steps = 0
        self.wall = 0.0  # s of training so far, across resumes
        self.pool = None

    # -- checkpoints --------------------------------------------------------------------
    def _nets(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor, "vl": self.vl, "vh": self.vh}

    def save_checkpoint(self) -> None:
        tensors = {}
        for name, net in self._nets().items():
            for k, v in net.state_dict().items():
                tensors[f"net.{name}.{k}"] = v.detach().clone().contiguous()
            state = self.opts[name].state_dict()["state"]
            for pid, st in state.items():
                for k, v in st.items():
                    tensors[f"opt.{name}.{pid}.{k}"] = torch.as_tensor(v).detach().clone().contiguous()
        meta = {"iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall,
                "config": self.cfg.to_dict()}
        with staged_folder(self.out / "checkpoint") as tmp:
            save_file(tensors, str(tmp / "state.safetensors"))
            (tmp / "state.json").write_text(json.dumps(meta, indent=2) + "\n")

    def load_checkpoint(self) -> bool:
        folder = self.out / "checkpoint"
        if not (folder / "state.json").is_file():
            return False
        try:
            meta = json.loads(artifact_file(folder, "state.json").read_text())
            if not isinstance(meta, dict):
                raise ValueError("state.json is not a JSON object")
        except (OSError, json.JSONDecodeError, UnicodeDecodeError, ValueError, RecursionError) as e:
            raise ArtifactError(f"checkpoint {folder} is corrupt: {one_line(e)}") from e
        # Issue 17: every tensor finite, every network tensor of the shape this config builds.
        shapes = {f"net.{name}.{k}": tuple(v.shape) for name, net in self._nets().items()
                  for k, v in net.state_dict().items()}
        arrays = load_safetensors(artifact_file(folder, "state.safetensors"), shapes, extra_ok=True,
                                  shapes_from=f"the config of {self.out}")
        tensors = {k: torch.from_numpy(v) for k, v in arrays.items()}
        for name, net in self._nets().items():
            prefix = f"net.{name}."
            net.load_state_dict({k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)})
            opt = self.opts[name]
            sd = opt.state_dict()
            state: dict[int, dict] = {}
            for k, v in tensors.items():
                if k.startswith(f"opt.{name}."):
                    _, _, pid, key = k.split(".", 3)
                    state.setdefault(int(pid), {})[key] = v
            sd["state"] = state
            try:
                opt.load_state_dict(sd)
            except (ValueError, KeyError, RuntimeError) as e:
                raise ArtifactError(f"checkpoint {folder}: optimizer state of {name} does not fit: "
                                    f"{one_line(e)}") from e
        try:
            self.iteration, self.env_steps, self.wall = meta["iteration"], meta["env_steps"], meta["wall_s"]
        except KeyError as e:
            raise ArtifactError(f"checkpoint {folder}/state.json lacks {e}") from e
        return True

    # -- metrics ------------------------------------------------------------------------
    METRICS = ("iteration", "env_steps", "wall_s", "rollout/episode_return", "rollout/success", "rollout/unsafe",
               "rollout/episodes", "rollout/cost", "train/safe_fraction", "train/loss_pi", "train/loss_vl",
               "train/loss_vh", "train/approx_kl", "train/std")

    def _metrics_path(self) -> Path:
        return self.out / "metrics.csv"

    def _trim_metrics(self) -> None:
        """Drop rows past the checkpoint (written after it, by a run that was then killed)."""
        path = self._metrics_path()
        if not path.is_file():
            return
        try:
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= self.iteration]
        except (ValueError, KeyError, TypeError, UnicodeDecodeError, csv.Error) as e:
            raise ArtifactError(f"{path} is not a metrics table ({one_line(e)}); move it aside to resume") from e
        with atomic_path(path) as tmp, tmp.open("w", newline="") as f:  # a kill here keeps the old table
            w = csv.DictWriter(f, fieldnames=self.METRICS)
            w.writeheader()
            w.writerows(rows)

    def _log(self, row: dict) -> None:
        path = self._metrics_path()
        new = not path.is_file()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.METRICS)
            if new:
                w.writeheader()
            w.writerow(row)

    # -- training -----------------------------------------------------------------------
    def train(self, resume: bool = False) -> dict:
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        if resume and self.load_checkpoint():
            self._trim_metrics()
        elif self._metrics_path().exists():
            self._metrics_path().unlink()
        with atomic_path(self.out / "config.json") as tmp:
            tmp.write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        seeds = np.arange(cfg.pool_size) + 100_000 * (cfg.seed + 1)
        self.pool = make_pool(cfg.env, seeds, progress=self.progress)
        from tqdm import tqdm

        bar = tqdm(total=cfg.iterations, initial=self.iteration, desc=f"dgppo {cfg.env.landmark}",
                   disable=not self.progress)
        while self.iteration < cfg.iterations:
            if cfg.minutes is not None and self.wall >= 60.0 * cfg.minutes:
                break
            t0 = time.perf_counter()
            self._segment(bar)
            self.wall += time.perf_counter() - t0
            self.save_checkpoint()
        bar.close()
        return {"iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall}

    def _segment(self, bar) -> None:
        cfg = self.cfg
        segment = self.iteration // cfg.checkpoint_every
        rng = np.random.default_rng([cfg.seed, segment])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        pick = rng.choice(len(self.pool), size=min(cfg.worlds_per_segment, len(self.pool)), replace=False)
        env = TransitionVecEnv(cfg.env, [self.pool[i] for i in pick], cfg.n_envs, rng)
        obs, h = env.reset()
        carry = Carry(obs, h, np.zeros(cfg.n_envs))
        end = min(cfg.iterations, (segment + 1) * cfg.checkpoint_every)
        seg_t0 = time.perf_counter()
        while self.iteration < end:
            rollout, carry = collect(env, carry, self.actor, self.vl, self.vh, cfg.n_steps, gen)
            stats = self.update(rollout, gen)
            self.iteration += 1
            self.env_steps += cfg.n_envs * cfg.n_steps
            ep = max(rollout.episodes, 1)
            row = {"iteration": self.iteration, "env_steps": self.env_steps,
                   "wall_s": round(self.wall + time.perf_counter() - seg_t0, 2),
                   "rollout/episode_return": rollout.episode_return,
                   "rollout/success": rollout.successes / ep, "rollout/unsafe": rollout.unsafe / ep,
                   "rollout/episodes": rollout.episodes, "rollout/cost": float(rollout.h.mean()), **stats}
            self._log(row)
            bar.update(1)
            bar.set_postfix(success=f"{row['rollout/success']:.2f}", unsafe=f"{row['rollout/unsafe']:.2f}")

    def update(self, rollout, gen: torch.Generator) -> dict:
        """PPO-clip epochs over one rollout with the DGPPO advantage."""
        cfg = self.cfg
        tg = advantages(rollout, cfg, cfg.env.robot.dt, self.iteration)
        obs, act, logp_old = _flat(rollout.obs), _flat(rollout.actions), _flat(rollout.logp)
        adv, q_l, q_h = _flat(tg["adv"]), _flat(tg["q_l"]), _flat(tg["q_h"])
        n = len(obs)
        mb = n // cfg.minibatches
        losses = {"pi": [], "vl": [], "vh": [], "kl": []}
        for _ in range(cfg.epochs):
            perm = torch.randperm(n, generator=gen)
            for k in range(cfg.minibatches):
                idx = perm[k * mb:(k + 1) * mb]
                # Task value: L = 1/2 (Vl(x) - Q_l)^2                                 [notes 1a]
                loss_vl = 0.5 * ((self.vl(obs[idx]) - q_l[idx]) ** 2).mean()
                self._step("vl", self.vl, loss_vl)
                # Constraint value: L = 1/2 (Vh(x) - Q_h)^2                           [notes 1b]
                loss_vh = 0.5 * ((self.vh(obs[idx]) - q_h[idx]) ** 2).mean()
                self._step("vh", self.vh, loss_vh)
                # Policy: ratio = exp(log pi - log pi_old);
                # L = -mean(min(ratio A, clip(ratio, 1-c, 1+c) A)) - c_H H             [notes 1c]
                dist = self.actor.dist(obs[idx])
                logp = dist.log_prob(act[idx]).sum(-1)
                log_ratio = logp - logp_old[idx]
                ratio = log_ratio.exp()
                a = adv[idx]
                loss_pi = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
                loss_pi = loss_pi - cfg.entropy_coef * dist.entropy().sum(-1).mean()
                self._step("actor", self.actor, loss_pi)
                with torch.no_grad():
                    losses["kl"].append(float(((ratio - 1) - log_ratio).mean()))
                losses["pi"].append(float(loss_pi.detach()))
                losses["vl"].append(float(loss_vl.detach()))
                losses["vh"].append(float(loss_vh.detach()))
        return {"train/safe_fraction": float(tg["safe"].mean()), "train/loss_pi": np.mean(losses["pi"]),
                "train/loss_vl": np.mean(losses["vl"]), "train/loss_vh": np.mean(losses["vh"]),
                "train/approx_kl": np.mean(losses["kl"]),
                "train/std": float(self.actor.log_std.detach().exp().mean())}

    def _step(self, name: str, net: torch.nn.Module, loss: torch.Tensor) -> None:
        opt = self.opts[name]
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), self.cfg.max_grad_norm)
        opt.step()


def _flat(x: np.ndarray) -> torch.Tensor:
    """(T, N, ...) -> (T * N, ...) float32 tensor."""
    x = np.asarray(x)
    return torch.as_tensor(x.reshape(-1, *x.shape[2:]), dtype=torch.float32)


def train(cfg: DGPPOConfig, out: str | Path, resume: bool = False, progress: bool = True,
          init_actor: dict[str, torch.Tensor] | None = None) -> Trainer:
    """Train (or resume) into `out`; returns the trainer, whose actor is the policy.
    `init_actor`: the actor's starting weights (state dict) for a new run, e.g. the policy
    of another agent to fine-tune (`cfg.init_from` names where they came from)."""
    os.makedirs(out, exist_ok=True)
    trainer = Trainer(cfg, out, progress)
    if init_actor is not None and not (resume and (Path(out) / "checkpoint" / "state.json").is_file()):
        trainer.actor.load_state_dict(init_actor)
    trainer.train(resume=resume)
    return trainer
