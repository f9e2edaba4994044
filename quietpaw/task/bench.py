"""Throughput of the task step against the bare physics it runs on (SPEC Sec. 6).

`bench_env` times full task steps (physics, sensors, observations, rewards, noise cost,
resets) and bare `Batch.step(nstep=decimation)` calls on the same compiled model and the
same batch, tracking the same random joint targets, in alternating blocks within one
run, so machine noise hits both alike.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env


def bench_env(cfg: EnvConfig, num_envs: int, steps: int, num_threads: int | None = None, blocks: int = 5,
              seed: int = 0) -> dict:
    """Policy steps per second of the task and of the bare physics, and their ratio."""
    if steps < blocks:
        raise ValueError(f"steps must be >= blocks ({blocks}), got {steps}")
    env = Go2Env(cfg, num_envs, seed=seed, num_threads=num_threads)
    env.reset()
    rng = torch.Generator().manual_seed(seed)
    per_block = steps // blocks
    actions = [torch.randn(num_envs, env.num_actions, generator=rng) * 0.5 for _ in range(per_block)]
    for a in actions[:5]:  # warm-up
        env.step(a)
    batch = env.engine.batch  # type: ignore[attr-defined]  # the MuJoCo CPU engine's batch
    ctrl = batch.bind("ctrl")
    # the bare physics tracks the same joint targets as the task, written straight to ctrl
    targets = [env.default_joint_pos + env.action_scale * np.clip(a.numpy(), -cfg.clip_actions, cfg.clip_actions)
               for a in actions]
    t_env = t_raw = 0.0
    for _ in range(blocks):
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        t1 = time.perf_counter()
        for q in targets:
            ctrl[:, env.engine.index.actuator] = q  # type: ignore[attr-defined]
            batch.step(nstep=cfg.sim.decimation)
        t2 = time.perf_counter()
        t_env += t1 - t0
        t_raw += t2 - t1
    n = blocks * per_block * num_envs
    result = {
        "scene": cfg.sim.scene,
        "terrain": cfg.terrain,
        "num_envs": num_envs,
        "steps": blocks * per_block,
        "threads": batch.nthread,
        "env_steps_per_s": n / t_env,
        "raw_steps_per_s": n / t_raw,
        "ratio": t_raw / t_env,
        "diverged": env.diverged_total,
    }
    env.close()
    return result
