"""The conditioned actor-critic (paper Sec. III-C, Alg. 1): pi(a | s, eps), V_r(s, eps), V_c(s, eps).

One module holds what a checkpoint must carry: the observation normalizers, the actor,
the reward critic and the cost critic, wired by the method's `Conditioning`.
"""

from __future__ import annotations

import torch
from torch import nn

from quietpaw.policy.conditioning import Conditioning
from quietpaw.policy.config import NetworkConfig
from quietpaw.policy.networks import Actor, ObservationNormalizer


class ActorCritic(nn.Module):
    """Actor and reward/cost critics; inputs are normalized by running statistics."""

    def __init__(self, conditioning: Conditioning, num_obs: int, num_critic_obs: int, num_actions: int,
                 net: NetworkConfig, init_action_std: float, normalize_observations: bool) -> None:
        super().__init__()
        self.conditioning = conditioning
        self.obs_normalizer = ObservationNormalizer(num_obs, normalize_observations)
        self.critic_obs_normalizer = ObservationNormalizer(num_critic_obs, normalize_observations)
        self.actor = Actor(conditioning.actor_input_dim(num_obs), num_actions, net.actor_hidden,
                           net.activation, init_action_std)
        self.reward_critic = conditioning.make_critic(num_critic_obs, net)
        self.cost_critic = conditioning.make_critic(num_critic_obs, net)

    def normalize(self, obs: torch.Tensor, critic_obs: torch.Tensor, update: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalized (obs, critic_obs); with `update`, first merge them into the statistics."""
        if update:
            self.obs_normalizer.update(obs)
            self.critic_obs_normalizer.update(critic_obs)
        return self.obs_normalizer(obs), self.critic_obs_normalizer(critic_obs)

    def distribution(self, obs_n: torch.Tensor, epsilon: torch.Tensor) -> torch.distributions.Normal:
        """pi(. | s, eps) for normalized observations [B, D] and epsilon [B]."""
        return self.actor.distribution(self.conditioning.actor_input(obs_n, epsilon))

    def values(self, critic_obs_n: torch.Tensor, epsilon: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(V_r, V_c), each [B], for normalized critic observations and epsilon [B]."""
        return self.reward_critic(critic_obs_n, epsilon), self.cost_critic(critic_obs_n, epsilon)
