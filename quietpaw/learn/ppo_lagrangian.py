"""PPO-Lagrangian update (paper Sec. III-D, eqs. (7)-(10), Alg. 1 lines 4-11).

Given one iteration's rollout and each environment's multiplier lambda_i:

    A_t^i  = (A_r - lambda_i A_c) / (1 + lambda_i)                       eq. (8)
    L^i    = E[min(eta_t A_t^i, clip(eta_t, 1 - e, 1 + e) A_t^i)]          eq. (10)
    L_actor = (1/N) sum_i L^i  = the mean over all samples (every env has T)  eq. (9)
    L_critic(theta_f) = E[(V_f(s, eps) - J_f)^2], f in {r, c}                eq. (7)

Loss minimized: -L_actor + value_coef (L_r + L_c) - entropy_coef H[pi].

Scales. A_r and A_c are each standardized over the whole batch (zero mean, unit std)
before eq. (8), so lambda weighs the two objectives in the same units whatever the cost's
scale: lambda 1 means equal weight, lambda_max 3 leaves the reward 1/4. Normalizing only
the combined advantage (as before the acoustic cost) let the cost's raw scale set the
trade-off: on the acoustic cost the per-step cost is ~6x the per-step reward and its
advantages larger still, so a multiplier of 1.1 already made standing still the best
answer at epsilon 0 (docs/training.md, "Advantage scales"). Each env's A_c is first
multiplied by d level / dJ at its smoothed cost J_i (`LagrangeConfig.level_gradient`): the
constraint is on the level c_hat = 1 + (10/dL) log10(E_bar / E_ref), whose gradient is
(10 / (dL ln 10)) grad(E_bar) / E_bar, so the gradient of eq. (8)'s constraint term is A_c / J_i
up to a constant. Raw A_c scale with the gait's energy (E ~ v^2.9): in a batch of the
policy trained without it, the 2 m/s envs' standardized A_c spread 6.4x as wide as the 0.5 and
1 m/s envs' (1.84 against 0.28 and 0.29; 0.77 against 1.42 and 0.83 with it,
`benchmarks/cost_gradient.py`), and that policy's knob grew with speed (3.9 dB(A) at 1 m/s,
6.9 at 2 m/s) and inverted at 0.5 m/s (docs/training.md, "Cost gradient per speed"). Unconstrained methods (ppo,
morl) pass lambda = 0, so A = the standardized A_r, as before; their cost critic is still
trained, for logging.
Gradient norms are clipped per network (actor, reward critic, cost critic): cost returns
are up to ~100x larger than reward returns, and one global clip would let the cost
critic's gradient shrink the actor's step. The explained variance of each critic (of its
rollout values, on the returns they led to) says how far eq. (7) has come.
"""

from __future__ import annotations

import torch
from torch import nn

from quietpaw.policy.actor_critic import ActorCritic
from quietpaw.policy.config import PPOConfig
from quietpaw.learn.lagrange import window_progress
from quietpaw.learn.storage import RolloutStorage, explained_variance

# What `update` reports (means over minibatches, then the diagnostics), in metrics.csv order.
LOSS_METRICS = ("surrogate_loss", "value_loss_reward", "value_loss_cost", "entropy", "kl", "clip_fraction")
UPDATE_METRICS = (*LOSS_METRICS, "learning_rate", "action_std", "explained_variance_reward",
                  "explained_variance_cost")


def standardize(advantages: torch.Tensor) -> torch.Tensor:
    """Zero mean, unit standard deviation over the whole batch."""
    return (advantages - advantages.mean()) / (advantages.std() + 1e-8)


def lagrangian_advantage(reward_advantages: torch.Tensor, cost_advantages: torch.Tensor,
                         lagrange: torch.Tensor) -> torch.Tensor:
    """Eq. (8) for advantages [T, N] and each environment's own multiplier lambda [N]."""
    lam = lagrange[None, :]
    return (reward_advantages - lam * cost_advantages) / (1.0 + lam)


def gaussian_kl(mean_old: torch.Tensor, std_old: torch.Tensor, mean_new: torch.Tensor,
                std_new: torch.Tensor) -> torch.Tensor:
    """KL(old || new) of diagonal Gaussians, summed over action dimensions: [B]."""
    return (torch.log(std_new / std_old)
            + (std_old.square() + (mean_old - mean_new).square()) / (2.0 * std_new.square())
            - 0.5).sum(-1)


def kl_target(cfg: PPOConfig, iteration: int, iterations: int) -> float:
    """The adaptive schedule's KL target at `iteration` (0-based) of a run of `iterations`:
    cfg.desired_kl until kl_anneal[0] * iterations, geometric to cfg.desired_kl_end at kl_anneal[1] *
    iterations, then desired_kl_end (desired_kl throughout when desired_kl_end is None)."""
    if cfg.desired_kl_end is None:
        return cfg.desired_kl
    return cfg.desired_kl * (cfg.desired_kl_end / cfg.desired_kl) ** window_progress(cfg.kl_anneal, iteration,
                                                                                      iterations)


class PPOLagrangian:
    """Adam on actor and both critics with the clipped-surrogate Lagrangian objective."""

    def __init__(self, model: ActorCritic, cfg: PPOConfig) -> None:
        self.model = model
        self.cfg = cfg
        self.desired_kl = cfg.desired_kl  # the adaptive schedule's target now (`kl_target`, set per iteration)
        self.learning_rate = cfg.learning_rate
        self.optimizer = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
        self.networks: tuple[nn.Module, ...] = (model.actor, model.reward_critic, model.cost_critic)

    def update(self, storage: RolloutStorage, lagrange: torch.Tensor, generator: torch.Generator | None = None,
               cost_scale: torch.Tensor | None = None) -> dict[str, float]:
        """One PPO-Lagrangian update on `storage` (returns computed); lagrange: lambda_i [N]; cost_scale:
        each env's factor on its cost advantages before they are standardized [N] (default ones).
        Returns `UPDATE_METRICS`: the means over minibatches of the loss terms, and diagnostics."""
        cfg, model = self.cfg, self.model
        cost_advantages = storage.cost_advantages if cost_scale is None else storage.cost_advantages * cost_scale
        advantages = lagrangian_advantage(standardize(storage.reward_advantages), standardize(cost_advantages),
                                          lagrange)

        totals = dict.fromkeys(LOSS_METRICS, 0.0)
        count = 0
        for mb in storage.minibatches(advantages, cfg.num_minibatches, cfg.num_epochs, generator):
            dist = model.distribution(mb.obs, mb.epsilon)
            log_probs = dist.log_prob(mb.actions).sum(-1)
            entropy = dist.entropy().sum(-1).mean()
            with torch.no_grad():
                kl = gaussian_kl(mb.action_mean, mb.action_std, dist.mean, dist.stddev).mean()
            if cfg.schedule == "adaptive":
                self._adapt_learning_rate(float(kl))

            # eqs. (9)-(10): clipped surrogate with eta = pi_theta / pi_theta_old, mean over samples
            ratio = torch.exp(log_probs - mb.log_probs)
            surrogate = torch.min(ratio * mb.advantages,
                                  ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip) * mb.advantages).mean()

            # eq. (7): both critics regress the returns under each sample's own epsilon
            reward_value, cost_value = model.values(mb.critic_obs, mb.epsilon)
            value_loss_reward = (reward_value - mb.reward_returns).square().mean()
            value_loss_cost = (cost_value - mb.cost_returns).square().mean()

            loss = (-surrogate + cfg.value_coef * (value_loss_reward + value_loss_cost)
                    - cfg.entropy_coef * entropy)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            for net in self.networks:
                nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
            self.optimizer.step()

            totals["surrogate_loss"] -= surrogate.item()
            totals["value_loss_reward"] += value_loss_reward.item()
            totals["value_loss_cost"] += value_loss_cost.item()
            totals["entropy"] += entropy.item()
            totals["kl"] += kl.item()
            totals["clip_fraction"] += ((ratio - 1.0).abs() > cfg.clip).float().mean().item()
            count += 1
        metrics = {k: v / count for k, v in totals.items()}
        metrics["learning_rate"] = self.learning_rate
        metrics["action_std"] = model.actor.log_std.exp().mean().item()
        metrics["explained_variance_reward"] = explained_variance(storage.reward_values, storage.reward_returns)
        metrics["explained_variance_cost"] = explained_variance(storage.cost_values, storage.cost_returns)
        return metrics

    def _adapt_learning_rate(self, kl: float) -> None:
        """Adaptive-KL schedule: step size / 1.5 above 2x the target KL, x 1.5 below half of it."""
        cfg = self.cfg
        if kl > 2.0 * self.desired_kl:
            self.learning_rate = max(cfg.min_learning_rate, self.learning_rate / 1.5)
        elif 0.0 < kl < 0.5 * self.desired_kl:
            self.learning_rate = min(cfg.max_learning_rate, self.learning_rate * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "learning_rate": self.learning_rate}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.learning_rate = float(state["learning_rate"])
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
