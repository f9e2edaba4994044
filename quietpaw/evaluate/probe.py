"""A fixed evaluation during training (paper Sec. IV-B protocol, small): what "best checkpoint" means.

The training distribution moves (the command curriculum widens the speed range, the gait
rewards decay), so a score taken from training rollouts favours easy stretches of the
curriculum. `probe` rolls the current policy out on a small fixed grid instead: the same
cells, the same initial states, deterministic actions, no randomization, every time. Its
score is what `best.pt` minimizes:

    score = mean tracking error (m/s) + mean violation max(0, c_hat - eps) + fall rate

over the cells (epsilon x vx, `TrainConfig.probe`); unconditioned methods are probed at their
own epsilon (saferl) or at none (morl, ppo: no violation term). The runner probes at every
checkpoint (`quietpaw.learn.runner`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np

from quietpaw.evaluate.rollout_grid import GridConfig, RunPlan, rollout_grid, run_epsilons
from quietpaw.learn.config import ProbeConfig
from quietpaw.learn.policy import LoadedPolicy


def probe(policy: LoadedPolicy, cfg: ProbeConfig = ProbeConfig(), physics_threads: int = 2) -> dict[str, float]:
    """Roll `policy` out on the fixed grid (one episode per cell); its metrics and score."""
    policy = dataclasses.replace(policy, module=copy.deepcopy(policy.module).cpu().eval())  # the env's device
    grid = GridConfig(epsilons=cfg.epsilons if policy.method.conditioned else None, speeds=cfg.speeds, episodes=1,
                      duration_s=cfg.duration_s, settle_s=cfg.settle_s, audio=False, seed=cfg.seed,
                      physics_threads=physics_threads)
    env = dataclasses.replace(policy.config.env.evaluation(), episode_length_s=cfg.duration_s)
    plan = RunPlan("probe", Path("."), policy, run_epsilons(policy, grid, "probe"), grid.speeds, env)
    cells = rollout_grid(plan, grid)
    tracking = np.array([c["tracking_error"] for c in cells])
    falls = float(np.mean([c["fall_rate"] for c in cells]))
    violation = np.array([c["violation"] for c in cells])
    tracking_mean = float(np.nanmean(tracking)) if np.isfinite(tracking).any() else 1.0 + max(cfg.speeds)
    violation_mean = float(np.nanmean(violation)) if np.isfinite(violation).any() else 0.0
    return {"probe_tracking_error": tracking_mean, "probe_violation": violation_mean, "probe_fall_rate": falls,
            "probe_cost": float(np.mean([c["cost"] for c in cells])),
            "probe_score": tracking_mean + violation_mean + falls if math.isfinite(tracking_mean) else math.inf}
