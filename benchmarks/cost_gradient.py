"""How hard each speed's noise constraint pushes in one PPO-Lagrangian batch (docs/training.md,
"Cost gradient per speed").

Loads a run's checkpoint, holds its environments at fixed speeds (epsilon spread over [0, 1] at every
speed), collects one rollout with the trainer's own collector and prints, per speed, the mean per-step
cost J and the spread (std) of the cost advantages after the batch standardization of eq. (8): raw
(`lagrange.level_gradient` off) and times d level / dJ (on). Equal spreads mean every speed's
constraint pushes equally hard in dB.

    python benchmarks/cost_gradient.py runs/cncp-flat-s0 --envs 256
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from quietpaw.cli import run_script
from quietpaw.config import from_dict
from quietpaw.policy.checkpoint import load_checkpoint
from quietpaw.policy.config import TrainConfig
from quietpaw.learn.ppo_lagrangian import standardize
from quietpaw.learn.trainer import Trainer
from quietpaw.task.env import Go2Env

SPEEDS = (0.5, 1.0, 1.5, 2.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", help="run directory (its last.pt)")
    p.add_argument("--envs", type=int, default=256, help="environments, split evenly over the speeds")
    p.add_argument("--warmup", type=int, default=2, help="rollouts collected before the measured one")
    args = p.parse_args()
    if args.envs < len(SPEEDS) or args.warmup < 0:
        raise ValueError(f"--envs {args.envs} --warmup {args.warmup}: expected at least {len(SPEEDS)} envs (one per "
                         f"speed) and warm-up rollouts >= 0")
    ckpt = load_checkpoint(f"{args.run}/last.pt")
    saved = from_dict(TrainConfig, ckpt["config"])
    cfg = dataclasses.replace(saved, num_envs=args.envs, torch_threads=2, physics_threads=2,
                              env=dataclasses.replace(saved.env, randomization=dataclasses.replace(
                                  saved.env.randomization, enabled=False)))
    env = Go2Env(cfg.env, cfg.num_envs, seed=1, num_threads=2)
    try:
        trainer = Trainer(cfg, env)
        trainer.model.load_state_dict(ckpt["trainer"]["model"])  # networks and normalizers only
        per_speed = args.envs // len(SPEEDS)
        vx = np.repeat(SPEEDS, per_speed)
        env.fix_commands(vx)
        for _ in range(args.warmup):
            trainer.collect()
        rollout = trainer.collect()
    finally:
        env.close()
    j = rollout["env_cost"].double()
    a_c = trainer.storage.cost_advantages.double()
    raw = standardize(a_c)
    scaled = standardize(a_c * torch.from_numpy(cfg.env.cost.level_slope(j.numpy())))
    print(f"{args.run} (iteration {ckpt['iteration']}), {args.envs} envs, one rollout of {cfg.ppo.num_steps} steps")
    print("speed  J (E/E_ref)  level dB  std A_c raw  std A_c level-scaled")
    for k, s in enumerate(SPEEDS):
        cols = slice(k * per_speed, (k + 1) * per_speed)
        jm = float(j[cols].mean())
        print(f"{s:5.1f}  {jm:11.4f}  {10 * np.log10(jm):8.1f}  {float(raw[:, cols].std()):11.3f}  "
              f"{float(scaled[:, cols].std()):20.3f}")


if __name__ == "__main__":
    run_script(main, "cost_gradient.py")
