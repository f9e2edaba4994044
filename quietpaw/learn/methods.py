"""The trained methods as data (paper Sec. III-D and IV-A baselines): CNCP, CONC, R&C, SafeRL, MORL, PPO.

A method fixes how epsilon conditions the networks, whether PID Lagrange multipliers
constrain the cost, how epsilon is assigned to the N environments and whether the cost
is folded into the reward (MORL's r - w c).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch

from quietpaw.config import ConfigError
from quietpaw.learn.conditioning import CONDITIONINGS, Conditioning
from quietpaw.learn import METHOD_NAMES
from quietpaw.learn.config import TrainConfig


@dataclass(frozen=True)
class Method:
    name: str
    conditioning: Conditioning
    constrained: bool  # PID Lagrange multipliers; otherwise lambda = 0
    shared_lagrange: bool  # one multiplier on the mean cost of all envs (one epsilon), else one per env
    epsilon_assignment: Literal["uniform", "fixed", "none"]
    cost_in_reward: bool  # train on r - cost_weight * c (MORL scalarization)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("cncp", CONDITIONINGS["sf"], True, False, "uniform", False),
        Method("conc", CONDITIONINGS["concat"], True, False, "uniform", False),
        Method("rc", CONDITIONINGS["repeat"], True, False, "uniform", False),
        # one PPO-Lagrangian policy for one epsilon: the classic single multiplier (Stooke et al.)
        Method("saferl", CONDITIONINGS["none"], True, True, "fixed", False),
        Method("morl", CONDITIONINGS["none"], False, False, "none", True),
        Method("ppo", CONDITIONINGS["none"], False, False, "none", False),
    )
}
assert tuple(METHODS) == METHOD_NAMES


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise ConfigError(f"method = {name!r}: expected one of {list(METHODS)}")
    return METHODS[name]


def assign_epsilon(cfg: TrainConfig) -> torch.Tensor:
    """Constraint level of each environment [num_envs].

    uniform: eps_i = i / (N - 1), spread over [0, 1] (paper Sec. III-D);
    fixed: cfg.epsilon everywhere (one Oracle SafeRL policy);
    none: NaN (the method has no constraint level; no network or controller reads it).
    """
    method = get_method(cfg.method)
    n = cfg.num_envs
    if method.epsilon_assignment == "uniform":
        return torch.linspace(0.0, 1.0, n)
    if method.epsilon_assignment == "fixed":
        return torch.full((n,), float(cfg.epsilon))
    return torch.full((n,), float("nan"))
