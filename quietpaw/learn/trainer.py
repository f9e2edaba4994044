"""One training iteration of Alg. 1 (paper Sec. III-D): collect, update the PID multipliers, PPO-Lagrangian update.

`Trainer` owns the networks, the optimizer, the multipliers and the rollout storage, and
steps a `TaskEnv` (`quietpaw.task.env.Go2Env`); it writes no files (the `Runner` does), so
benchmarks reuse it. Networks, storage and update live on `TrainConfig.device`; the
environment takes and returns CPU tensors, moved at one place (`collect`). The PID
multipliers, the per-env statistics and the RNG (action noise, minibatch order) stay on the
CPU, so a seed draws the same numbers on any device.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Protocol

import numpy as np
import torch

from quietpaw.config import ConfigError
from quietpaw.policy.actor_critic import ActorCritic
from quietpaw.policy.conditioning import CONDITIONINGS
from quietpaw.policy.config import DEVICE, TrainConfig
from quietpaw.learn.lagrange import PIDLagrangian, lambda_cap
from quietpaw.policy.methods import get_method
from quietpaw.learn.ppo_lagrangian import UPDATE_METRICS, PPOLagrangian, kl_target
from quietpaw.learn.storage import RolloutStorage, bootstrap
from quietpaw.task.curriculum import commanded_reference, gait_reward_scale, gait_term_scales

if TYPE_CHECKING:
    from quietpaw.task.env import StepResult

EPSILON_BINS = tuple((i / 5, (i + 1) / 5) for i in range(5))  # per-bin cost columns: [0, 0.2), ..., [0.8, 1]
EPISODE_WINDOW = 100  # finished episodes kept for the rolling episode statistics


def bin_name(lo: float, hi: float) -> str:
    return f"cost_eps{lo:.1f}-{hi:.1f}"


# The metrics of one iteration (`Trainer.iterate`), in metrics.csv order after its iteration columns.
METRICS = ("reward_per_step", "episode_return", "cost_per_step", "episode_cost", "cost_violation", "lagrange_mean",
           "lagrange_max", "tracking_error", "gait_reward_scale", *UPDATE_METRICS, "diverged", "collect_fps",
           "update_fps", "fps", *(bin_name(lo, hi) for lo, hi in EPSILON_BINS))


class TaskEnv(Protocol):
    """What `Trainer` needs of an environment: N environments stepped together, CPU tensors in and out."""

    num_envs: int
    num_obs: int  # actor observation width
    num_critic_obs: int  # critic (privileged) observation width
    num_actions: int

    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset all environments; the first (actor, critic) observations."""

    def step(self, actions: torch.Tensor) -> StepResult:
        """One policy step of actions [N, num_actions]; info holds "tracking_error", "diverged",
        "episode" (means over the episodes that ended) and "episode_cost" (NaN where none ended)."""

    def set_gait_reward_scales(self, scales: dict[str, float]) -> None:
        """The gait-reward curriculum's multiplier of each gait term for the coming iteration."""

    def set_commanded_reference(self, on: bool) -> None:
        """Whether the walked-speed cost reference reads the commanded speed in the coming iteration."""

    def set_epsilon(self, epsilon: np.ndarray) -> None:
        """Each environment's constraint level [N] (NaN where none), for the command curriculum."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


def learner_device(name: str) -> torch.device:
    """The torch device `name` ("cpu", "cuda", "cuda:K"); ConfigError when it is a GPU this machine lacks."""
    if DEVICE.fullmatch(name) is None:
        raise ConfigError(f"device = {name!r}: expected 'cpu', 'cuda' or 'cuda:K'")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            why = "this torch has no CUDA support" if torch.version.cuda is None else "no GPU is visible"
            raise ConfigError(f"device = {name!r}: CUDA is not available ({why}); train with --device cpu")
        if (device.index or 0) >= torch.cuda.device_count():
            raise ConfigError(f"device = {name!r}: only {torch.cuda.device_count()} GPU(s) visible")
    return device


def assign_epsilon(cfg: TrainConfig) -> torch.Tensor:
    """Constraint level of each environment [num_envs].

    uniform: eps_i = i / (N - 1), spread over [0, 1] (paper Sec. III-D);
    fixed: cfg.epsilon everywhere (one Oracle SafeRL policy);
    none: NaN (the method has no constraint level; no network or controller reads it).
    """
    assignment, n = get_method(cfg.method).epsilon_assignment, cfg.num_envs
    if assignment == "uniform":
        return torch.linspace(0.0, 1.0, n)
    if assignment == "fixed":
        return torch.full((n,), float(cfg.epsilon))
    return torch.full((n,), float("nan"))


class Trainer:
    """PPO-Lagrangian on `env` (cfg.num_envs environments) for the method of `cfg`, on cfg.device."""

    def __init__(self, cfg: TrainConfig, env: TaskEnv) -> None:
        if env.num_envs != cfg.num_envs:
            raise ValueError(f"env has {env.num_envs} environments, config expects num_envs = {cfg.num_envs}")
        self.device = learner_device(cfg.device)
        torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)
        self.cfg, self.env = cfg, env
        self.method = get_method(cfg.method)
        self.epsilon = assign_epsilon(cfg)  # [N] on the CPU; the storage holds the device copy
        env.set_epsilon(self.epsilon.numpy())
        self.model = ActorCritic(CONDITIONINGS[self.method.conditioning], env.num_obs, env.num_critic_obs,
                                 env.num_actions, cfg.network, cfg.ppo.init_action_std,
                                 cfg.ppo.normalize_observations).to(self.device)
        self.ppo = PPOLagrangian(self.model, cfg.ppo)
        self.lagrange = None
        if self.method.constrained:
            self.lagrange = PIDLagrangian(cfg.lagrange, self.epsilon[:1] if self.method.shared_lagrange
                                          else self.epsilon, self.cost_level)
        self.storage = RolloutStorage(cfg.ppo.num_steps, cfg.num_envs, env.num_obs, env.num_critic_obs,
                                      env.num_actions, self.epsilon, self.device)
        self.generator = torch.Generator().manual_seed(cfg.seed)  # action noise and minibatch order
        self.obs, self.critic_obs = (o.to(self.device) for o in env.reset())
        self.episode_returns: deque[float] = deque(maxlen=EPISODE_WINDOW)
        self.episode_costs: deque[float] = deque(maxlen=EPISODE_WINDOW)
        self.episode_return = torch.zeros(cfg.num_envs)

    def cost_level(self, mean_cost: torch.Tensor) -> torch.Tensor:
        """The normalized (for the acoustic cost: dB-linear, unclipped) level of mean per-step costs."""
        return torch.from_numpy(self.cfg.env.cost.level(mean_cost.double().numpy())).float()

    def current_lagrange(self) -> torch.Tensor:
        """lambda_i [N] (a shared multiplier repeated; zeros for unconstrained methods)."""
        if self.lagrange is None:
            return torch.zeros(self.cfg.num_envs)
        return self.lagrange.lagrange.expand(self.cfg.num_envs)

    def cost_scale(self) -> torch.Tensor:
        """Each env's factor on its cost advantages [N]: d level / dJ at its smoothed cost J_i with
        `lagrange.level_gradient` (a shared multiplier's J for all), else ones."""
        if self.lagrange is None or not self.cfg.lagrange.level_gradient:
            return torch.ones(self.cfg.num_envs)
        slope = self.cfg.env.cost.level_slope(self.lagrange.cost.double().numpy())
        return torch.from_numpy(slope).float().expand(self.cfg.num_envs)

    def update_lagrange(self, env_cost: torch.Tensor, iteration: int) -> torch.Tensor:
        """One PID step on each env's mean per-step cost [N] (their mean, if shared), under the
        cap's schedule at `iteration`; lambda_i [N]."""
        if self.lagrange is not None:
            cap = lambda_cap(self.cfg.lagrange, iteration, self.cfg.iterations)
            self.lagrange.update(env_cost.mean(0, keepdim=True) if self.method.shared_lagrange else env_cost, cap)
        return self.current_lagrange()

    @torch.inference_mode()
    def collect(self) -> dict:
        """Fill the storage with num_steps steps of every env (sampled actions) and compute GAE.
        Returns rollout statistics; "env_cost" [N] is each env's mean per-step cost c_t."""
        cfg, env, model, st, device = self.cfg, self.env, self.model, self.storage, self.device
        st.clear()
        env_cost = torch.zeros(cfg.num_envs)
        reward_sum = tracking_sum = 0.0
        diverged = 0
        episode_sums: dict[str, float] = {}
        episode_count = 0
        for _ in range(cfg.ppo.num_steps):
            obs_n, critic_obs_n = model.normalize(self.obs, self.critic_obs, update=True)
            dist = model.distribution(obs_n, st.epsilon)
            noise = torch.randn(dist.mean.shape, generator=self.generator).to(device)
            actions = dist.mean + dist.stddev * noise
            log_probs = dist.log_prob(actions).sum(-1)
            reward_value, cost_value = model.values(critic_obs_n, st.epsilon)
            s = env.step(actions.cpu())  # the one boundary: CPU tensors out and back
            reward, cost, done, time_out = (t.to(device) for t in (s.reward, s.cost, s.done, s.time_out))
            if self.method.takes_cost_weight:
                reward = reward - cfg.cost_weight * cost
            reward, cost = bootstrap(reward, cost, reward_value, cost_value, time_out, done & ~time_out,
                                     cfg.ppo.gamma, cfg.ppo.fall_cost)
            st.add(obs_n, critic_obs_n, actions, log_probs, dist.mean, dist.stddev, reward, cost, done, time_out,
                   reward_value, cost_value)
            self.obs, self.critic_obs = s.obs.to(device), s.critic_obs.to(device)

            env_cost += s.cost
            reward_sum += float(s.reward.mean())
            tracking_sum += float(s.info["tracking_error"].mean())
            diverged += int(s.info["diverged"])
            self.episode_return += s.reward
            if bool(s.done.any()):
                ended = int(s.done.sum())
                for key, value in s.info["episode"].items():
                    episode_sums[key] = episode_sums.get(key, 0.0) + value * ended
                episode_count += ended
                self.episode_returns.extend(self.episode_return[s.done].tolist())
                self.episode_return[s.done] = 0.0
                ended_cost = s.info["episode_cost"]
                self.episode_costs.extend(ended_cost[~torch.isnan(ended_cost)].tolist())
        obs_n, critic_obs_n = model.normalize(self.obs, self.critic_obs, update=False)
        last_reward_value, last_cost_value = model.values(critic_obs_n, st.epsilon)
        st.compute_returns(last_reward_value, last_cost_value, cfg.ppo.gamma, cfg.ppo.gae_lambda)
        steps = cfg.ppo.num_steps
        return {"env_cost": env_cost / steps, "reward_per_step": reward_sum / steps,
                "tracking_error": tracking_sum / steps, "diverged": diverged,
                "episode": {k: v / episode_count for k, v in episode_sums.items()}}

    def iterate(self, iteration: int) -> dict[str, float]:
        """Run iteration `iteration` (0-based) of cfg.iterations; returns its metrics (floats) and,
        under "episode", the env's means over the episodes that ended during the rollout."""
        cfg = self.cfg
        scale = gait_reward_scale(cfg.curriculum, iteration, cfg.iterations)
        self.env.set_gait_reward_scales(gait_term_scales(cfg.curriculum, iteration, cfg.iterations))
        self.env.set_commanded_reference(commanded_reference(cfg.curriculum, iteration, cfg.iterations))
        self.ppo.desired_kl = kl_target(cfg.ppo, iteration, cfg.iterations)
        t0 = time.perf_counter()
        rollout = self.collect()
        t1 = time.perf_counter()
        env_cost = rollout["env_cost"]
        lagrange = self.update_lagrange(env_cost, iteration)
        losses = self.ppo.update(self.storage, lagrange.to(self.device), self.generator,
                                 self.cost_scale().to(self.device))
        t2 = time.perf_counter()

        samples = cfg.num_envs * cfg.ppo.num_steps
        violation = self.lagrange.violation() if self.lagrange is not None else torch.zeros(1)
        nan = float("nan")
        metrics = {
            "reward_per_step": rollout["reward_per_step"],
            "episode_return": sum(self.episode_returns) / len(self.episode_returns) if self.episode_returns else nan,
            "cost_per_step": float(env_cost.mean()),
            "episode_cost": sum(self.episode_costs) / len(self.episode_costs) if self.episode_costs else nan,
            "cost_violation": float(violation.mean()),
            "lagrange_mean": float(lagrange.mean()),
            "lagrange_max": float(lagrange.max()),
            "tracking_error": rollout["tracking_error"],
            "gait_reward_scale": scale,
            "diverged": rollout["diverged"],
            **losses,
            "collect_s": t1 - t0,
            "update_s": t2 - t1,
            "collect_fps": samples / (t1 - t0),
            "update_fps": samples / (t2 - t1),
            "fps": samples / (t2 - t0),
            "episode": rollout["episode"],
        }
        for lo, hi in EPSILON_BINS:
            below = self.epsilon <= hi if hi == 1.0 else self.epsilon < hi
            inside = (self.epsilon >= lo) & below
            # the bin's normalized cost: c_hat of its environments' mean per-step cost
            metrics[bin_name(lo, hi)] = (float(cfg.env.cost.normalized(float(env_cost[inside].mean())))
                                         if bool(inside.any()) else nan)
        return metrics

    def state_dict(self) -> dict:
        return {"model": self.model.state_dict(), "ppo": self.ppo.state_dict(),
                "lagrange": self.lagrange.state_dict() if self.lagrange is not None else None,
                "generator": self.generator.get_state(), "env": self.env.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.ppo.load_state_dict(state["ppo"])
        if self.lagrange is not None:
            self.lagrange.load_state_dict(state["lagrange"])
        self.generator.set_state(state["generator"])
        if "env" in state:  # checkpoints written before the curriculum was saved restart it
            self.env.load_state_dict(state["env"])
