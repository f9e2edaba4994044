"""Training throughput (paper Sec. IV-A set-up, sized for this machine): samples/s of collection and update."""

from __future__ import annotations

from quietpaw.policy.config import make_train_config
from quietpaw.policy.methods import get_method


def bench_train(num_envs: int = 1024, iterations: int = 3, method: str = "cncp", preset: str = "cpu",
                terrain: str = "flat", warmup: int = 1, torch_threads: int | None = None,
                physics_threads: int | None = None, device: str = "cpu") -> dict:
    """Run `warmup` + `iterations` real training iterations (no files written) and time them.

    Samples are policy steps of one environment (num_envs * num_steps per iteration).
    collect_fps: samples per second of rollout collection (policy inference + physics + task);
    update_fps: samples per second of the PPO-Lagrangian update (all epochs; on `device`);
    fps: samples per second end to end. Aggregates are over the timed (non-warm-up) iterations.
    A method that takes an epsilon (saferl) runs at 0.5, one that takes a cost weight (morl) at 0.1
    (their values do not change the timing).
    """
    from quietpaw.learn.trainer import Trainer
    from quietpaw.task.env import Go2Env

    if iterations < 1 or warmup < 0:
        raise ValueError(f"iterations = {iterations}, warmup = {warmup}: expected iterations >= 1, warmup >= 0")
    kind = get_method(method)
    cfg = make_train_config(method, terrain, preset=preset, num_envs=num_envs, iterations=warmup + iterations,
                            torch_threads=torch_threads, physics_threads=physics_threads, device=device,
                            epsilon=0.5 if kind.takes_epsilon else None,
                            cost_weight=0.1 if kind.takes_cost_weight else None)
    env = Go2Env(cfg.env, cfg.num_envs, seed=cfg.seed, num_threads=cfg.physics_threads)
    try:
        trainer = Trainer(cfg, env)
        per_iteration = []
        for k in range(warmup + iterations):
            m = trainer.iterate(k)
            if k >= warmup:
                per_iteration.append({key: m[key] for key in ("collect_s", "update_s", "collect_fps",
                                                              "update_fps", "fps")})
    finally:
        env.close()
    samples = cfg.num_envs * cfg.ppo.num_steps
    collect_s = sum(it["collect_s"] for it in per_iteration)
    update_s = sum(it["update_s"] for it in per_iteration)
    return {
        "method": method, "preset": preset, "device": device, "terrain": terrain, "num_envs": num_envs,
        "steps_per_env": cfg.ppo.num_steps, "samples_per_iteration": samples,
        "actor_hidden": list(cfg.network.actor_hidden), "critic_hidden": list(cfg.network.critic_hidden),
        "torch_threads": cfg.torch_threads, "physics_threads": cfg.physics_threads,
        "collect_fps": samples * iterations / collect_s, "update_fps": samples * iterations / update_s,
        "fps": samples * iterations / (collect_s + update_s), "per_iteration": per_iteration,
    }
