"""Per-episode statistics of the task (paper Sec. III-A: the episode cost the constraint is on).

`EpisodeStatistics` sums each environment's cost, reward, tracking error and scaled reward
terms over its current episode. When episodes end it reports their means (`info["episode"]`
of `Go2Env.step`) and their mean per-step cost c_t, and feeds the command curriculum the
mean tracking kernel of those episodes (`CommandSampler.record_episodes`).
"""

from __future__ import annotations

import numpy as np

from quietpaw.task.commands import CommandSampler
from quietpaw.task.config import EnvConfig


class EpisodeStatistics:
    """Running sums over the current episode of N environments."""

    def __init__(self, cfg: EnvConfig, num_envs: int, reward_names: tuple[str, ...], sampler: CommandSampler):
        self.cfg, self.sampler = cfg, sampler
        self.cost = np.zeros(num_envs)
        self.reward = np.zeros(num_envs)
        self.tracking = np.zeros(num_envs)
        self.terms = {n: np.zeros(num_envs) for n in reward_names}

    def add(self, cost: np.ndarray, reward: np.ndarray, tracking: np.ndarray, scaled: dict[str, np.ndarray]) -> None:
        """One policy step: c_t, r_t, the tracking error (m/s) and the scaled reward terms, (N,) each."""
        self.cost += cost
        self.reward += reward
        self.tracking += tracking
        for n, v in self.terms.items():
            v += scaled[n]

    def end(self, ids: np.ndarray, steps: np.ndarray, fell: np.ndarray,
            stalled: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        """The episodes of environments `ids` ended after `steps` policy steps (`fell`: by a fall,
        `stalled`: by a stall): their means (cost c_hat, return, tracking error, length, fall and
        stall rates, each reward term per second, the curriculum's vx bound) and each one's mean
        c_t. Call `clear(ids)` afterwards."""
        cfg, dt = self.cfg, self.cfg.policy_dt
        mean_cost = self.cost[ids] / steps
        ep = {"cost": float(cfg.cost.normalized(mean_cost).mean()),
              "return": float(self.reward[ids].mean()),
              "tracking_error": float((self.tracking[ids] / steps).mean()),
              "length_s": float((steps * dt).mean()),
              "fall": float(fell.mean()),
              "stall": float(stalled.mean())}
        for n, v in self.terms.items():
            ep[f"rew/{n}"] = float((v[ids] / (steps * dt)).mean())
        if "tracking_lin_vel" in self.terms:  # command curriculum: mean kernel in [0, 1]
            self.sampler.record_episodes(ids, self.terms["tracking_lin_vel"][ids] /
                                         (steps * dt * cfg.rewards.tracking_lin_vel))
        ep["curriculum/vx_max"] = self.sampler.vx_range[1]
        return ep, mean_cost

    def clear(self, ids: np.ndarray) -> None:
        """New episodes start in environments `ids`."""
        for v in (self.cost, self.reward, self.tracking, *self.terms.values()):
            v[ids] = 0.0
