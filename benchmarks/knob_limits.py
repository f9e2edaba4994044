"""What limits the noise knob of a CNCP policy (docs/benchmarks.md, "What limits the knob").

Two measurements on scene_mjx, deterministic actions, no randomization:

1. The acoustic cost's three terms (SPEC Sec. 2: touchdown impact, force above the stance
   share, sliding) at epsilon 0 and 1 per speed: the share of each in the step energy and its
   own level in dB re E_ref, over 8 s after a 2 s settle, 4 environments per epsilon.
2. With --gait: the same policy at 1 m/s under other gait commands (gait frequency and swing
   height, the commands the gait clock reads), mic dB(A) and level at epsilon 0 and 1. If the
   commands moved the noise more than epsilon does, they would be the knob's limit.

    python benchmarks/knob_limits.py policies/cncp-flat/policy.pt --speeds 0.5 1.0 1.5 --gait
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from quietpaw.cli import run_script
from quietpaw.evaluate.rollout_grid import GridConfig, RunPlan, rollout_grid
from quietpaw.learn.policy import load_policy
from quietpaw.task import cost as cost_mod
from quietpaw.task.env import Go2Env

EPSILONS = (0.0, 1.0)
ENVS_PER_EPSILON = 4
SETTLE_STEPS, MEASURED_STEPS = 100, 400  # 2 s and 8 s at 50 Hz
GAIT_FREQUENCIES = (2.0, 3.0, 4.0)  # Hz, the training range and its middle
SWING_HEIGHTS = (0.06, 0.12)  # m, the ends of the training range


def cost_terms(policy, vx: float) -> dict[float, dict[str, float]]:
    """Per epsilon: each term's mean energy per policy step in units of E_ref."""
    cfg = policy.config.env.evaluation()
    eps = np.repeat(EPSILONS, ENVS_PER_EPSILON)
    env = Go2Env(cfg, eps.size, seed=3, num_threads=1)
    sums = {name: np.zeros(eps.size) for name in ("impact", "force", "slide")}
    try:
        obs, _ = env.reset()
        env.fix_commands(vx)
        eps_input = torch.from_numpy(eps.astype(np.float32))
        for t in range(SETTLE_STEPS + MEASURED_STEPS):
            obs = env.step(policy.act(obs, eps_input)).obs
            if t >= SETTLE_STEPS:
                ev = env.last_events  # slide_speed is 0 off contact, so "in contact" everywhere changes nothing
                terms = cost_mod.substep_energy_terms(cfg.cost, ev, np.ones(ev.slide_speed.shape), cfg.sim.timestep_s)
                for name, value in terms.items():
                    sums[name] += value.sum(axis=(1, 2))
    finally:
        env.close()
    scale = MEASURED_STEPS * cfg.cost.e_ref
    return {e: {name: float(v[eps == e].mean()) / scale for name, v in sums.items()} for e in EPSILONS}


def gait_sweep(policy) -> list[tuple[float, float, list[dict]]]:
    """(frequency, swing height, cells at epsilon 0 and 1) at 1 m/s, 2 episodes of 10 s each."""
    grid = GridConfig(epsilons=EPSILONS, speeds=(1.0,), episodes=2, duration_s=10.0, physics_threads=1)
    out = []
    for freq in GAIT_FREQUENCIES:
        for swing in SWING_HEIGHTS:
            env = policy.config.env.evaluation()
            env.episode_length_s = 10.0
            env.commands = dataclasses.replace(env.commands, gait_frequency=(freq, freq), swing_height=(swing, swing))
            out.append((freq, swing, rollout_grid(RunPlan("gait", Path("."), policy, EPSILONS, (1.0,), env), grid)))
    return out


def db(x: float) -> str:
    return f"{10 * np.log10(x):.1f}" if x > 0 else "-inf"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="a checkpoint file (policies/cncp-flat/policy.pt, RUN/best.pt)")
    p.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 1.5], help="forward speeds (m/s)")
    p.add_argument("--gait", action="store_true", help="also sweep the gait commands at 1 m/s")
    args = p.parse_args()
    bad = [v for v in args.speeds if not 0 < v <= 3]
    if bad:
        raise ValueError(f"--speeds {bad}: expected speeds in (0, 3] m/s")
    policy = load_policy(args.policy)
    if not policy.method.conditioned:
        raise ValueError(f"{args.policy}: method {policy.method.name} has no epsilon input (expected cncp, conc or rc)")
    print(f"{args.policy}: the cost's terms, dB re E_ref (share of the step energy)")
    print("| vx (m/s) | epsilon | level | impact | force | slide |")
    print("|---|---|---|---|---|---|")
    for vx in args.speeds:
        for e, terms in cost_terms(policy, vx).items():
            total = sum(terms.values())
            print(f"| {vx:g} | {e:g} | {db(total)} | " + " | ".join(
                f"{db(v)} ({100 * v / total:.0f} %)" for v in terms.values()) + " |")
    if args.gait:
        print("\nGait commands at 1 m/s: mic dB(A) / level dB re E_ref / tracking error m/s")
        print("| frequency (Hz) | swing height (m) | epsilon 0 | epsilon 1 |")
        print("|---|---|---|---|")
        for freq, swing, cells in gait_sweep(policy):
            print(f"| {freq:g} | {swing:g} | " + " | ".join(
                f"{c['db_a']:.1f} / {c['cost_db']:.1f} / {c['tracking_error']:.3f}" for c in cells) + " |")


if __name__ == "__main__":
    run_script(main, "knob_limits.py")
