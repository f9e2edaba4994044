"""Calibration of the acoustic cost's normalization (SPEC Sec. 2): the loud reference E_ref and the knob's reach.

`c_hat = clip(1 + (10/dL) log10(E_bar / E_ref), 0, 1)` needs a loud reference energy E_ref.
`measure_reference` rolls a named reference out with the acoustic cost and returns its mean
step energy E_bar:

- a policy (a run or shipped policy directory) at epsilon 1 and the fastest evaluated speed
  (2.25 m/s), deterministic actions, no randomization: the unconstrained gait at its loudest;
- `trot`: a scripted vigorous trot in place (open-loop joint targets, 3 Hz), a reference that
  needs no trained policy.

`knob_table` then says, for a policy at epsilon 1 over the evaluated speeds, each speed's level
in dB below E_ref and the epsilon below which its constraint starts to bind (its c_hat).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from quietpaw.config import ConfigError
from quietpaw.evaluation.rollout_grid import DEFAULT_SPEEDS, GridConfig, plan_run, rollout_grid
from quietpaw.robots.go2 import JOINT_NAMES, NUM_JOINTS
from quietpaw.task.config import EnvConfig
from quietpaw.task.cost import CostConfig
from quietpaw.task.env import Go2Env

TROT = "trot"
TROT_AMPLITUDE = 2.0  # action amplitude of the vigorous scripted trot (benchmarks/fidelity.py's)
TROT_FREQUENCY_HZ = 3.0


def trot_actions(t: np.ndarray, amplitude: float, freq: float = 2.0) -> np.ndarray:
    """Diagonal-pair trot as actions (steps, NUM_JOINTS) in `JOINT_NAMES` order: thighs swing, calves
    fold while a foot is in the air; FL with RR, FR with RL."""
    a = np.zeros((t.size, NUM_JOINTS))
    phase = 2 * np.pi * freq * t
    for leg, sign in (("FL", 1), ("FR", -1), ("RL", -1), ("RR", 1)):
        swing = sign * np.sin(phase)
        lift = np.maximum(swing, 0.0)
        a[:, JOINT_NAMES.index(f"{leg}_thigh_joint")] = amplitude * (0.5 * swing - lift)
        a[:, JOINT_NAMES.index(f"{leg}_calf_joint")] = amplitude * 2.0 * lift
    return a


@dataclass(frozen=True)
class Reference:
    """A measured loud reference: its mean step energy E_bar (the acoustic cost's units)."""

    name: str  # "trot" or the policy directory
    vx: float  # commanded speed, m/s (0 for the trot)
    energy: float  # E_bar, mean of E_t over the episodes
    episodes: int
    seconds: float  # length of each episode, s


def measure_trot(seconds: float = 10.0, settle_s: float = 2.0, env_cfg: EnvConfig | None = None) -> Reference:
    """E_bar of the scripted vigorous trot in place on flat ground, after `settle_s`."""
    cfg = dataclasses.replace((env_cfg or EnvConfig()).evaluation(), terrain="flat",
                              cost=CostConfig(), episode_length_s=seconds + settle_s + 1.0)
    env = Go2Env(cfg, 1, seed=0, num_threads=1)
    try:
        env.reset()
        env.fix_commands(0.0)
        steps = int(round((seconds + settle_s) / env.dt))
        actions = trot_actions(np.arange(steps) * env.dt, TROT_AMPLITUDE, TROT_FREQUENCY_HZ)
        settle = int(round(settle_s / env.dt))
        total = 0.0
        for k, a in enumerate(actions):
            step = env.step(torch.as_tensor(a[None], dtype=torch.float32))
            if bool(step.done[0]):
                raise ConfigError("the scripted trot fell; it cannot serve as the reference")
            if k >= settle:
                total += float(step.cost[0])
    finally:
        env.close()
    return Reference(TROT, 0.0, total / (steps - settle) * cfg.cost.e_ref, 1, seconds)


def _policy_levels(run: str | os.PathLike, speeds: Sequence[float], episodes: int, duration_s: float,
                   epsilon: float = 1.0) -> tuple[list[float], float]:
    """Mean step energies E_bar of a policy at `epsilon` per speed (acoustic cost) and the fall rate."""
    grid = GridConfig(epsilons=(epsilon,), speeds=tuple(speeds), episodes=episodes, duration_s=duration_s,
                      audio=False, cost_form="acoustic", terrain="flat")
    plan = plan_run(run, grid)
    if plan.policy.method.conditioned:
        plan = dataclasses.replace(plan, epsilons=(epsilon,))
    cells = rollout_grid(plan, grid)
    energies = [10 ** (c["cost_db"] / 10) * float(plan.env.cost.reference_energy(v)) for c, v in zip(cells, speeds)]
    return energies, float(np.mean([c["fall_rate"] for c in cells]))


def measure_policy(run: str | os.PathLike, vx: float = max(DEFAULT_SPEEDS), episodes: int = 4,
                   duration_s: float = 20.0) -> Reference:
    """E_bar of a policy at epsilon 1 and forward speed `vx` (m/s) with the acoustic cost."""
    (energy,), falls = _policy_levels(run, (vx,), episodes, duration_s)
    if falls > 0:
        raise ConfigError(f"{run} fell in {falls:.0%} of its episodes at {vx:g} m/s; choose a reference that walks")
    return Reference(str(run), float(vx), energy, episodes, duration_s)


def knob_table(run: str | os.PathLike, e_ref: float, delta_l_db: float, speeds: Sequence[float] = DEFAULT_SPEEDS,
               episodes: int = 2, duration_s: float = 10.0) -> list[dict]:
    """Per speed: the policy's epsilon-1 energy, its level in dB re `e_ref`, and its c_hat under
    (`e_ref`, `delta_l_db`): the epsilon below which that speed's constraint binds."""
    cost = CostConfig(e_ref=e_ref, delta_l_db=delta_l_db)
    energies, _ = _policy_levels(run, speeds, episodes, duration_s)
    return [{"vx": float(v), "energy": e, "db_re_ref": 10 * math.log10(e / e_ref),
             "binds_below_epsilon": float(cost.normalized(e / e_ref))} for v, e in zip(speeds, energies)]
