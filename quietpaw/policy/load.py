"""The trained conditional policy pi(a | s, eps) (paper Sec. III-B, eq. (4)) loaded for evaluation and export."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from quietpaw.config import ConfigError, from_dict
from quietpaw.policy.actor_critic import ActorCritic
from quietpaw.policy.checkpoint import load_checkpoint, load_state
from quietpaw.policy.conditioning import CONDITIONINGS, Conditioning
from quietpaw.policy.config import TrainConfig
from quietpaw.policy.methods import Method, get_method
from quietpaw.policy.networks import Actor, ObservationNormalizer


class PolicyModule(nn.Module):
    """[raw observations [B, num_obs], epsilon [B, 1]] -> deterministic actions [B, NUM_JOINTS] (`quietpaw.robots.go2`).

    Normalization is inside, so the module (and an ONNX export of it) takes the env's raw
    actor observations. Unconditioned methods accept and ignore epsilon.
    """

    def __init__(self, normalizer: ObservationNormalizer, actor: Actor, conditioning: Conditioning) -> None:
        super().__init__()
        self.normalizer = normalizer
        self.actor = actor
        self.conditioning = conditioning

    def forward(self, obs: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
        return self.actor(self.conditioning.actor_input(self.normalizer(obs), epsilon[:, 0]))


@dataclass
class LoadedPolicy:
    """A checkpoint's actor, normalizer, method and config."""

    module: PolicyModule
    method: Method
    config: TrainConfig
    iteration: int  # training iterations completed when it was saved
    obs_layout: list[tuple[str, int]]  # actor observation terms in order (without epsilon)
    dt: float  # policy step (s)
    path: Path  # the checkpoint file

    @property
    def conditioning(self) -> Conditioning:
        """How epsilon enters the actor (the method's `policy.conditioning` entry)."""
        return self.module.conditioning

    @property
    def actor(self) -> Actor:
        return self.module.actor

    @property
    def normalizer(self) -> ObservationNormalizer:
        return self.module.normalizer

    @property
    def num_obs(self) -> int:
        """Width of the raw actor observation (without epsilon)."""
        return sum(size for _, size in self.obs_layout)

    @property
    def input_dim(self) -> int:
        """Width of the actor network's input: observation plus the method's epsilon copies."""
        return self.conditioning.actor_input_dim(self.num_obs)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, epsilon: torch.Tensor | float) -> torch.Tensor:
        """Deterministic actions (the Gaussian's mean) for raw obs [B, num_obs] and epsilon
        (a float, or [B]) in [0, 1]."""
        if obs.ndim != 2 or obs.shape[1] != self.num_obs:
            raise ConfigError(f"obs: expected shape [B, {self.num_obs}], got {tuple(obs.shape)}")
        eps = torch.as_tensor(epsilon, dtype=torch.float32).expand(obs.shape[0]).reshape(-1, 1)
        if not bool(((eps >= 0) & (eps <= 1)).all()):
            raise ConfigError(f"epsilon = {epsilon}: expected values in [0, 1]")
        return self.module(obs.float(), eps)


RUN_CHECKPOINTS = ("best", "last")  # the checkpoints a training run directory holds
SHIPPED_CHECKPOINT = "policy.pt"  # the single checkpoint of a shipped policy directory (policies/)


def policy_home(path: str | os.PathLike) -> Path | None:
    """The run or shipped policy directory that `path` (such a directory, or one of its checkpoints by
    name: best.pt, last.pt, policy.pt) stands for, or None for a checkpoint that lies anywhere else."""
    p = Path(path)
    if p.is_dir():
        return p
    names = (SHIPPED_CHECKPOINT, *(f"{c}.pt" for c in RUN_CHECKPOINTS))
    return p.parent if p.is_file() and p.name in names else None


def run_checkpoint(run_dir: str | os.PathLike, name: str) -> Path:
    """RUN/<name>.pt (name 'best' or 'last'); in a shipped policy directory, which holds only
    policy.pt and no run checkpoints, that file. The path may not exist."""
    run_dir = Path(run_dir)
    if (run_dir / SHIPPED_CHECKPOINT).is_file() and not any((run_dir / f"{c}.pt").is_file()
                                                            for c in RUN_CHECKPOINTS):
        return run_dir / SHIPPED_CHECKPOINT
    return run_dir / f"{name}.pt"


def load_policy(path: str | os.PathLike) -> LoadedPolicy:
    """The policy in a checkpoint file, or in a run directory's last.pt (the end of training;
    pass best.pt explicitly for the best-scoring checkpoint)."""
    path = Path(path)
    if path.is_dir():
        path = path / "last.pt"
    ckpt = load_checkpoint(path)
    cfg = from_dict(TrainConfig, ckpt["config"])
    method = get_method(ckpt["method"])
    conditioning = CONDITIONINGS[method.conditioning]
    model = ActorCritic(conditioning, ckpt["num_obs"], ckpt["num_critic_obs"], ckpt["num_actions"],
                        cfg.network, cfg.ppo.init_action_std, cfg.ppo.normalize_observations)
    load_state(model, ckpt["trainer"]["model"], path)
    module = PolicyModule(model.obs_normalizer, model.actor, conditioning).eval()
    return LoadedPolicy(module, method, cfg, int(ckpt["iteration"]),
                        [(str(n), int(s)) for n, s in ckpt["obs_layout"]], float(ckpt["dt"]), path)
