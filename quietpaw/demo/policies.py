"""Which trained policy the user means (SPEC Sec. 1, job 3): the shipped one, a run, a checkpoint or an export.

`checkpoint_path` resolves a checkpoint file, a shipped policy directory (`policy.pt` beside
its `config.json`) or a training run directory (`last.pt`). `load_play_policy` also accepts
an exported directory (`policy.onnx` + `policy.json`, `quietpaw.deploy.contract`): it runs in
the default training environment, after checking that the export's pose, action scale, gains,
control period, observation layout and command defaults are that environment's.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from quietpaw.config import ConfigError, from_dict
from quietpaw.demo import SHIPPED_POLICY
from quietpaw.deploy.contract import JSON_FILE, ContractError, ExportedPolicy, PolicyContract, load_exported
from quietpaw.deploy.export import env_contract
from quietpaw.policy.load import LoadedPolicy, load_policy
from quietpaw.task.config import EnvConfig
from quietpaw.task.cost import CostConfig
from quietpaw.task.observations import ACTOR_TERMS

SHIPPED_CHECKPOINT = "policy.pt"
RUN_CHECKPOINT = "last.pt"
TRAIN_HINT = ("train one with `quietpaw train --method cncp --terrain flat` (writes runs/cncp-flat-s0) and pass "
              "--policy runs/cncp-flat-s0, or place its checkpoint at "
              f"{SHIPPED_POLICY / SHIPPED_CHECKPOINT} beside its config.json")

# obs [B, num_obs] (raw actor observation), epsilon [B] -> actions [B, NUM_JOINTS] (`quietpaw.robots.go2`)
Controller = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def checkpoint_path(path: str | os.PathLike) -> Path:
    """The checkpoint file meant by `path`: itself, DIR/policy.pt (shipped) or DIR/last.pt (a run)."""
    p = Path(path)
    if p.is_file():
        return p
    if p.is_dir():
        for name in (SHIPPED_CHECKPOINT, RUN_CHECKPOINT):
            if (p / name).is_file():
                return p / name
        raise FileNotFoundError(f"policy {p}: holds neither {SHIPPED_CHECKPOINT} (a shipped policy) nor "
                                f"{RUN_CHECKPOINT} (a training run); {TRAIN_HINT}")
    raise FileNotFoundError(f"policy {p} does not exist; {TRAIN_HINT}")


def load_conditioned(path: str | os.PathLike) -> LoadedPolicy:
    """The epsilon-conditioned policy (cncp, conc, rc) at `path`; ConfigError for any other method."""
    policy = load_policy(checkpoint_path(path))
    if not policy.method.conditioned:
        raise ConfigError(f"policy {policy.path} is a {policy.method.name} policy without an epsilon input; "
                          "the demo needs an epsilon-conditioned one (cncp, conc or rc)")
    return policy


@dataclass
class PlayPolicy:
    """A policy ready for `quietpaw play`: how to act, in which environment."""

    act: Controller
    env: EnvConfig  # evaluation config (no randomization, no observation noise)
    conditioned: bool  # takes epsilon (otherwise epsilon is ignored)
    description: str


def load_play_policy(path: str | os.PathLike) -> PlayPolicy:
    """A checkpoint, shipped policy or run directory (torch), or an exported directory (ONNX)."""
    p = Path(path)
    if p.is_dir() and (p / JSON_FILE).is_file():
        exported = load_exported(p)
        return PlayPolicy(ExportedController(exported), exported_env(exported.contract, p),
                          exported.contract.epsilon_range is not None,
                          f"exported {exported.contract.method} policy {p}")
    policy = load_policy(checkpoint_path(p))
    return PlayPolicy(policy.act, policy.config.env.evaluation(), policy.method.conditioned,
                      f"{policy.method.name} checkpoint {policy.path} (iteration {policy.iteration})")


class ExportedController:
    """An exported policy as a Controller: epsilon appended as the contract's copies, ONNX run."""

    def __init__(self, exported: ExportedPolicy) -> None:
        self.exported = exported
        self.copies = exported.contract.epsilon_copies

    def __call__(self, obs: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
        x = obs.numpy()
        if self.copies:
            x = np.concatenate([x, np.repeat(epsilon.numpy()[:, None], self.copies, axis=1)], axis=1)
        return torch.from_numpy(self.exported.act(x).astype(np.float32))


def exported_env(contract: PolicyContract, directory: Path) -> EnvConfig:
    """The evaluation environment an exported policy runs in: the default one, with the export's
    noise cost; ContractError naming the first field where the export does not fit it."""
    cfg = EnvConfig().evaluation()
    cfg.cost = from_dict(CostConfig, contract.noise_cost, "policy.json noise_cost")
    layout = tuple(ACTOR_TERMS) + ((("epsilon", contract.epsilon_copies),) if contract.epsilon_copies else ())
    expected = {"observation": layout, **env_contract(cfg)}  # what the export writes for this environment
    for name, want in expected.items():
        got = getattr(contract, name)
        if isinstance(got, tuple):  # the joint names and the observation layout
            same = got == tuple(want)
        else:
            want = np.asarray(want)
            same = np.shape(got) == np.shape(want) and np.allclose(got, want)
        if not same:
            raise ContractError(f"{directory / JSON_FILE}: {name} = {_show(got)} differs from the training "
                                f"environment's {_show(want)}; `quietpaw play` runs an exported policy in that "
                                "environment, so play its checkpoint instead")
    return cfg


def _show(value) -> str:
    return str(np.round(value, 4).tolist()) if isinstance(value, np.ndarray) else repr(value)
