"""Constraint conditioning (paper Sec. III-B, III-C, IV-A baselines): how epsilon enters the networks.

- cncp: actor input [obs, eps]; critics V_f(s, eps) = xi_f(s) . w_f(eps), eq. (6).
- conc: eps appended once to the actor's and the critics' inputs, plain MLP critics.
- rc (R&C): eps repeated 10 times, then appended, actor and critics.
- none (Oracle SafeRL, Oracle MORL, PPO): networks never see eps.

Only the observation part is normalized; epsilon is appended raw (it already lies in [0, 1]).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from quietpaw.policy.config import NetworkConfig
from quietpaw.policy.networks import MLPCritic, SuccessorFeatureCritic


def append_epsilon(x: torch.Tensor, epsilon: torch.Tensor, copies: int) -> torch.Tensor:
    """[x, eps, ..., eps] with `copies` copies of each row's eps: [B, D] , [B] -> [B, D + copies]."""
    if copies == 0:
        return x
    return torch.cat([x, epsilon.unsqueeze(-1).expand(-1, copies)], dim=-1)


class ConcatCritic(nn.Module):
    """A plain MLP critic on [obs, eps x copies] (CONC: 1 copy, R&C: 10, unconditioned: 0)."""

    def __init__(self, obs_dim: int, copies: int, net: NetworkConfig) -> None:
        super().__init__()
        self.copies = copies
        self.mlp = MLPCritic(obs_dim + copies, net.critic_hidden, net.activation)

    def forward(self, obs: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
        return self.mlp(append_epsilon(obs, epsilon, self.copies))


@dataclass(frozen=True)
class Conditioning:
    """How one method feeds epsilon to its actor and critics."""

    name: str
    actor_copies: int  # copies of eps appended to the actor's observation
    critic_copies: int  # copies of eps appended to a plain critic's observation
    successor_features: bool  # critics are xi(s) . w(eps) instead of plain MLPs

    def actor_input(self, obs: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
        """The actor's input from (normalized) observations [B, D] and epsilon [B]."""
        return append_epsilon(obs, epsilon, self.actor_copies)

    def actor_input_dim(self, num_obs: int) -> int:
        return num_obs + self.actor_copies

    def make_critic(self, num_critic_obs: int, net: NetworkConfig) -> nn.Module:
        """A critic module called as critic(obs [B, D], epsilon [B]) -> values [B]."""
        if self.successor_features:
            return SuccessorFeatureCritic(num_critic_obs, net.critic_hidden, net.epsilon_hidden,
                                          net.sf_dim, net.activation)
        return ConcatCritic(num_critic_obs, self.critic_copies, net)


CONDITIONINGS: dict[str, Conditioning] = {
    c.name: c
    for c in (
        Conditioning("sf", actor_copies=1, critic_copies=0, successor_features=True),
        Conditioning("concat", actor_copies=1, critic_copies=1, successor_features=False),
        Conditioning("repeat", actor_copies=10, critic_copies=10, successor_features=False),
        Conditioning("none", actor_copies=0, critic_copies=0, successor_features=False),
    )
}
