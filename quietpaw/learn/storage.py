"""Rollout storage (paper Alg. 1, line 3): one iteration's transitions per environment, with GAE.

Tensors are [T, N, ...] (T policy steps, N environments) on the learner's device. Observations
are stored normalized, as the networks saw them, so the first PPO epoch starts at ratio 1.
Reward and cost each get their own GAE advantages and returns; `bootstrap` folds the values of
cut and ended episodes into a step's reward and cost before it is stored.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch


@dataclass
class Minibatch:
    """A flat minibatch of B samples."""

    obs: torch.Tensor  # [B, num_obs], normalized
    critic_obs: torch.Tensor  # [B, num_critic_obs], normalized
    epsilon: torch.Tensor  # [B]
    actions: torch.Tensor  # [B, num_actions]
    log_probs: torch.Tensor  # [B], under the rollout policy
    action_mean: torch.Tensor  # [B, num_actions]
    action_std: torch.Tensor  # [B, num_actions]
    advantages: torch.Tensor  # [B], the (normalized) Lagrangian advantage
    reward_returns: torch.Tensor  # [B]
    cost_returns: torch.Tensor  # [B]


class RolloutStorage:
    """Buffers for `num_steps` steps of `num_envs` environments."""

    def __init__(self, num_steps: int, num_envs: int, num_obs: int, num_critic_obs: int,
                 num_actions: int, epsilon: torch.Tensor, device: torch.device | str = "cpu") -> None:
        t, n = num_steps, num_envs
        self.num_steps, self.num_envs = t, n
        self.epsilon = epsilon.float().clone().to(device)  # [N], fixed per environment
        self.obs = torch.zeros(t, n, num_obs, device=device)
        self.critic_obs = torch.zeros(t, n, num_critic_obs, device=device)
        self.actions = torch.zeros(t, n, num_actions, device=device)
        self.log_probs = torch.zeros(t, n, device=device)
        self.action_mean = torch.zeros(t, n, num_actions, device=device)
        self.action_std = torch.zeros(t, n, num_actions, device=device)
        self.rewards = torch.zeros(t, n, device=device)
        self.costs = torch.zeros(t, n, device=device)
        self.dones = torch.zeros(t, n, dtype=torch.bool, device=device)
        self.time_outs = torch.zeros(t, n, dtype=torch.bool, device=device)
        self.reward_values = torch.zeros(t, n, device=device)
        self.cost_values = torch.zeros(t, n, device=device)
        self.reward_advantages = torch.zeros(t, n, device=device)
        self.cost_advantages = torch.zeros(t, n, device=device)
        self.reward_returns = torch.zeros(t, n, device=device)
        self.cost_returns = torch.zeros(t, n, device=device)
        self.step = 0

    def add(self, obs: torch.Tensor, critic_obs: torch.Tensor, actions: torch.Tensor,
            log_probs: torch.Tensor, action_mean: torch.Tensor, action_std: torch.Tensor,
            reward: torch.Tensor, cost: torch.Tensor, done: torch.Tensor, time_out: torch.Tensor,
            reward_value: torch.Tensor, cost_value: torch.Tensor) -> None:
        """Store one policy step of all environments (reward and cost already bootstrapped on time-outs)."""
        if self.step >= self.num_steps:
            raise RuntimeError(f"rollout storage is full ({self.num_steps} steps); call clear() first")
        k = self.step
        self.obs[k], self.critic_obs[k], self.actions[k] = obs, critic_obs, actions
        self.log_probs[k], self.action_mean[k], self.action_std[k] = log_probs, action_mean, action_std
        self.rewards[k], self.costs[k] = reward, cost
        self.dones[k], self.time_outs[k] = done, time_out
        self.reward_values[k], self.cost_values[k] = reward_value, cost_value
        self.step += 1

    def clear(self) -> None:
        self.step = 0

    def compute_returns(self, last_reward_value: torch.Tensor, last_cost_value: torch.Tensor,
                        gamma: float, gae_lambda: float) -> None:
        """GAE(gamma, lambda) advantages and returns for reward and for cost, given V(s_T) [N]."""
        self.reward_advantages, self.reward_returns = _gae(
            self.rewards, self.reward_values, last_reward_value, self.dones, gamma, gae_lambda)
        self.cost_advantages, self.cost_returns = _gae(
            self.costs, self.cost_values, last_cost_value, self.dones, gamma, gae_lambda)

    def minibatches(self, advantages: torch.Tensor, num_minibatches: int, num_epochs: int,
                    generator: torch.Generator | None = None) -> Iterator[Minibatch]:
        """`num_epochs` shuffled passes over all T*N samples, each in `num_minibatches` parts;
        `advantages` [T, N] is the per-sample advantage the actor loss uses."""
        total = self.num_steps * self.num_envs
        size = total // num_minibatches
        eps = self.epsilon.expand(self.num_steps, -1)
        flat = {
            "obs": self.obs.flatten(0, 1), "critic_obs": self.critic_obs.flatten(0, 1),
            "epsilon": eps.flatten(0, 1), "actions": self.actions.flatten(0, 1),
            "log_probs": self.log_probs.flatten(0, 1), "action_mean": self.action_mean.flatten(0, 1),
            "action_std": self.action_std.flatten(0, 1), "advantages": advantages.flatten(0, 1),
            "reward_returns": self.reward_returns.flatten(0, 1),
            "cost_returns": self.cost_returns.flatten(0, 1),
        }
        for _ in range(num_epochs):
            order = torch.randperm(total, generator=generator).to(self.epsilon.device)  # a CPU generator
            for m in range(num_minibatches):
                idx = order[m * size:(m + 1) * size]
                yield Minibatch(**{k: v[idx] for k, v in flat.items()})


def bootstrap(reward: torch.Tensor, cost: torch.Tensor, reward_value: torch.Tensor, cost_value: torch.Tensor,
              time_out: torch.Tensor, fell: torch.Tensor, gamma: float, fall_cost: float
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """The reward and cost [N] a step stores, given V_r(s_t), V_c(s_t) and its bool flags [N].

    A time-out cuts an episode that would go on: its step adds gamma V(s_t) to reward and
    cost, as if the episode continued with about the value of the state before the cut.
    A fall (any other end of an episode) enters an absorbing state of cost `fall_cost` per
    step forever after: its step's cost adds gamma fall_cost / (1 - gamma), its reward nothing.
    `compute_returns` then treats both as done (no V(s_{t+1}) across the end).
    """
    time_out, fell = time_out.float(), fell.float()
    fall_value = fall_cost / (1.0 - gamma)
    return (reward + gamma * reward_value * time_out,
            cost + gamma * (cost_value * time_out + fall_value * fell))


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """1 - Var(returns - values) / Var(returns): 1 for a critic that predicts its returns, <= 0 for one
    no better than their mean (NaN when the returns do not vary)."""
    var = returns.var()
    return float(1.0 - (returns - values).var() / var) if float(var) > 0 else float("nan")


def _gae(rewards: torch.Tensor, values: torch.Tensor, last_value: torch.Tensor, dones: torch.Tensor,
         gamma: float, gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """delta_t = r_t + gamma V(s_{t+1}) (1 - d_t) - V(s_t); A_t = delta_t + gamma lambda (1 - d_t) A_{t+1}."""
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(last_value)
    next_value = last_value
    for t in reversed(range(rewards.shape[0])):
        not_done = (~dones[t]).float()
        delta = rewards[t] + gamma * next_value * not_done - values[t]
        running = delta + gamma * gae_lambda * not_done * running
        advantages[t] = running
        next_value = values[t]
    return advantages, advantages + values
