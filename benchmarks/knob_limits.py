"""What limits the noise knob of a CNCP policy (docs/experiments/2026-12-15-stalls.md).

Two measurements on scene_mjx, deterministic actions, no randomization:

1. The acoustic cost's three terms (SPEC Sec. 2: touchdown impact, force above the stance
   share, sliding) at epsilon 0 and 1 per speed: the share of each in the step energy and its
   own level in dB re E_ref, over 8 s after a 2 s settle, 4 environments per epsilon.
2. With --gait: the same policy at 1 m/s under other gait commands (gait frequency and swing
   height, the commands the gait clock reads), mic dB(A) and level at epsilon 0 and 1. If the
   commands moved the noise more than epsilon does, they would be the knob's limit.
3. With --touchdown: how a foot arrives at 1 m/s, at epsilon 0 and 1: its height above the
   point where it touches down and its vertical speed over the last 60 ms (12 substeps) before
   every touchdown, averaged, and the trunk's vertical speed in those policy steps. A foot that
   still accelerates downwards into the floor lands at the speed its leg extends with.
4. With --reward: the reward's terms per second at 1 m/s, epsilon 0 and 1, with the gait terms at
   the scales the curriculum leaves them at the end of training: how much reward the quiet end
   gives up for its cost, and to which terms.
5. With --exploration: the touchdowns at 1 m/s with actions sampled from the policy's Gaussian,
   as training collects them, against its mean actions: touchdowns per second and foot, mean
   normal touchdown speed, and the impact term's level. What training optimizes is the former.

    python benchmarks/knob_limits.py policies/cncp-flat/policy.pt --speeds 0.5 1.0 1.5 \\
        --gait --touchdown --reward --exploration
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from quietpaw.cli import run_script
from quietpaw.evaluation.rollout_grid import GridConfig, RunPlan, rollout_grid
from quietpaw.policy.load import load_policy
from quietpaw.task import cost as cost_mod
from quietpaw.task.curriculum import gait_term_scales
from quietpaw.task.env import Go2Env

EPSILONS = (0.0, 1.0)
ENVS_PER_EPSILON = 4
SETTLE_STEPS, MEASURED_STEPS = 100, 400  # 2 s and 8 s at 50 Hz
GAIT_FREQUENCIES = (2.0, 3.0, 4.0)  # Hz, the training range and its middle
SWING_HEIGHTS = (0.06, 0.12)  # m, the ends of the training range
APPROACH_SUBSTEPS = 12  # the touchdown profile's window before each touchdown (60 ms at dt 5 ms)


def measured_steps(policy, vx: float, eps: np.ndarray, gait_scales: dict[str, float] | None = None,
                   sampled: bool = False):
    """Yield the env after each of the MEASURED_STEPS policy steps that follow a SETTLE_STEPS
    settle at forward command `vx`, one environment per entry of `eps` (the gait reward terms at
    `gait_scales`, default 1; with `sampled`, actions drawn from the policy's Gaussian, else its mean)."""
    env = Go2Env(policy.config.env.evaluation(), eps.size, seed=3, num_threads=1)
    generator = torch.Generator().manual_seed(3)
    std = policy.actor.log_std.detach().exp()
    try:
        if gait_scales is not None:
            env.set_gait_reward_scales(gait_scales)
        obs, _ = env.reset()
        env.fix_commands(vx)
        eps_input = torch.from_numpy(eps.astype(np.float32))
        for t in range(SETTLE_STEPS + MEASURED_STEPS):
            actions = policy.act(obs, eps_input)
            if sampled:
                actions = actions + std * torch.randn(actions.shape, generator=generator)
            obs = env.step(actions).obs
            if t >= SETTLE_STEPS:
                yield env
    finally:
        env.close()


def step_energy_terms(env: Go2Env) -> dict[str, np.ndarray]:
    """The acoustic cost's terms of the env's last policy step, summed over substeps and feet (N,)."""
    ev = env.last_events  # slide_speed is 0 off contact, so "in contact" everywhere changes nothing
    terms = cost_mod.substep_energy_terms(env.cfg.cost, ev, np.ones(ev.slide_speed.shape), env.cfg.sim.timestep_s)
    return {name: value.sum(axis=(1, 2)) for name, value in terms.items()}


def cost_terms(policy, vx: float) -> dict[float, dict[str, float]]:
    """Per epsilon: each term's mean energy per policy step in units of E_ref."""
    cfg = policy.config.env.evaluation()
    eps = np.repeat(EPSILONS, ENVS_PER_EPSILON)
    sums: dict[str, np.ndarray] = {}
    for env in measured_steps(policy, vx, eps):
        for name, value in step_energy_terms(env).items():
            sums[name] = sums.get(name, 0.0) + value
    scale = MEASURED_STEPS * cfg.cost.e_ref
    return {e: {name: float(v[eps == e].mean()) / scale for name, v in sums.items()} for e in EPSILONS}


def touchdown_profile(policy, vx: float = 1.0) -> dict[float, dict[str, np.ndarray | float]]:
    """Per epsilon, averaged over every touchdown with a full window before it: the foot's height
    above its touchdown point (m), its vertical speed and its horizontal speed (m/s) over the
    APPROACH_SUBSTEPS substeps before the touchdown substep and at it, the trunk's vertical speed
    in the touchdown's policy step (m/s), and the share of substeps a foot is in contact (duty
    factor). Flat ground only (z is the normal)."""
    eps = np.repeat(EPSILONS, ENVS_PER_EPSILON)
    height, vz, vt, contact, touchdown, trunk = [], [], [], [], [], []
    for env in measured_steps(policy, vx, eps):
        sub = env.last_substeps
        height.append(sub.foot_pos[..., 2])
        vz.append(sub.foot_vel[..., 2])
        vt.append(np.linalg.norm(sub.foot_vel[..., :2], axis=-1))
        contact.append(sub.contact)
        touchdown.append(env.last_events.touchdown)
        trunk.append(np.repeat(env.last_state.base_lin_vel[:, None, 2], sub.contact.shape[1], axis=1))
    height, vz, vt, contact, touchdown, trunk = (np.concatenate(a, axis=1)
                                                 for a in (height, vz, vt, contact, touchdown, trunk))
    n, k, foot = np.nonzero(touchdown)
    keep = k >= APPROACH_SUBSTEPS
    n, k, foot = n[keep], k[keep], foot[keep]
    window = k[:, None] + np.arange(-APPROACH_SUBSTEPS, 1)
    out = {}
    for e in EPSILONS:
        m = eps[n] == e
        rows = (n[m, None], window[m], foot[m, None])
        out[e] = {"height": (height[rows] - height[n[m], k[m], foot[m]][:, None]).mean(axis=0),
                  "vz": vz[rows].mean(axis=0), "vt": vt[rows].mean(axis=0), "trunk_vz": float(trunk[n[m], k[m]].mean()),
                  "duty": float(contact[eps == e].mean()), "touchdowns": int(m.sum())}
    return out


def reward_terms(policy, vx: float = 1.0) -> dict[float, dict[str, float]]:
    """Per epsilon: the reward r_t per second ("reward") and each scaled term per second, with the
    gait terms at their end-of-training curriculum scales, from the episode sums (an episode that
    ended during the measurement, by a fall, would restart them: refused)."""
    cfg = policy.config
    eps = np.repeat(EPSILONS, ENVS_PER_EPSILON)
    scales = gait_term_scales(cfg.curriculum, cfg.iterations, cfg.iterations)
    start = None
    for i, env in enumerate(measured_steps(policy, vx, eps, scales)):
        sums = {"reward": env.episodes.reward.copy(), **{n: v.copy() for n, v in env.episodes.terms.items()}}
        if i == 0:
            start, first_step = sums, env.episode_steps.copy()
    if np.any(env.episode_steps - first_step != MEASURED_STEPS - 1):
        raise ValueError(f"{policy.method.name} policy: an episode ended during the reward measurement (a fall)")
    seconds = (MEASURED_STEPS - 1) * cfg.env.policy_dt
    return {e: {n: float((v - start[n])[eps == e].mean()) / seconds for n, v in sums.items()} for e in EPSILONS}


def exploration(policy, vx: float = 1.0) -> dict[tuple[str, float], dict[str, float]]:
    """Per (actions, epsilon), actions "mean" or "sampled": touchdowns per second and foot, the mean
    normal touchdown speed u (m/s) and the impact term's level (dB re E_ref)."""
    cfg = policy.config.env.evaluation()
    eps = np.repeat(EPSILONS, ENVS_PER_EPSILON)
    seconds = MEASURED_STEPS * cfg.policy_dt
    out = {}
    for sampled in (False, True):
        count, speed, impact = np.zeros(eps.size), np.zeros(eps.size), np.zeros(eps.size)
        for env in measured_steps(policy, vx, eps, sampled=sampled):
            ev = env.last_events
            count += ev.touchdown.sum(axis=(1, 2))
            speed += np.where(ev.touchdown, ev.normal_speed, 0.0).sum(axis=(1, 2))
            impact += step_energy_terms(env)["impact"]
        for e in EPSILONS:
            m = eps == e
            out["sampled" if sampled else "mean", e] = {
                "touchdown_rate": float(count[m].sum()) / (m.sum() * 4 * seconds),
                "touchdown_speed": float(speed[m].sum() / max(count[m].sum(), 1)),
                "impact_db": 10 * np.log10(max(impact[m].mean(), 1e-30) / (MEASURED_STEPS * cfg.cost.e_ref))}
    return out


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
    p.add_argument("--touchdown", action="store_true", help="also profile the feet's approach to touchdown at 1 m/s")
    p.add_argument("--reward", action="store_true", help="also list the reward's terms at 1 m/s")
    p.add_argument("--exploration", action="store_true",
                   help="also compare touchdowns under sampled and mean actions at 1 m/s")
    args = p.parse_args()
    bad = [v for v in args.speeds if not 0 < v <= 3]
    if bad:
        raise ValueError(f"--speeds {bad}: expected speeds in (0, 3] m/s")
    policy = load_policy(args.policy)
    if not policy.method.conditioned:
        raise ValueError(f"{args.policy}: method {policy.method.name} has no epsilon input (expected cncp, conc or rc)")
    print(f"{args.policy}: the cost's terms, dB re E_ref (share of the step energy)")
    print("| vx (m/s) | epsilon | level | impact | force | slide | scuff |")
    print("|---|---|---|---|---|---|---|")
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
    if args.reward:
        terms = reward_terms(policy)
        print("\nReward per second at 1 m/s, the gait terms at their end-of-training scales "
              "(terms that are 0 left out)")
        print("| term | epsilon 0 | epsilon 1 |")
        print("|---|---|---|")
        for name in terms[EPSILONS[0]]:
            if any(abs(t[name]) > 5e-5 for t in terms.values()):
                print(f"| {name} | " + " | ".join(f"{t[name]:.4f}" for t in terms.values()) + " |")
    if args.exploration:
        print("\nTouchdowns at 1 m/s with the policy's mean actions and with actions sampled as in training")
        print("| actions | epsilon | touchdowns per s and foot | normal touchdown speed (m/s) "
              "| impact level (dB re E_ref) |")
        print("|---|---|---|---|---|")
        for (kind, e), r in exploration(policy).items():
            print(f"| {kind} | {e:g} | {r['touchdown_rate']:.2f} | {r['touchdown_speed']:.3f} | {r['impact_db']:.1f} |")
    if args.touchdown:
        profile = touchdown_profile(policy)
        dt_ms = policy.config.env.sim.timestep_s * 1e3
        print(f"\nApproach to touchdown at 1 m/s, the last {APPROACH_SUBSTEPS * dt_ms:.0f} ms (foot height above"
              f" its touchdown point in mm / vertical / horizontal speed in m/s, every {2 * dt_ms:.0f} ms; 0 ms: the"
              " touchdown substep)")
        print("| epsilon | touchdowns | duty | trunk vz (m/s) | " + " | ".join(
            f"-{dt_ms * i:.0f} ms" if i else "0 ms" for i in range(APPROACH_SUBSTEPS, -1, -2)) + " |")
        print("|---|---|---|---|" + "---|" * (APPROACH_SUBSTEPS // 2 + 1))
        for e, p_e in profile.items():
            print(f"| {e:g} | {p_e['touchdowns']} | {p_e['duty']:.2f} | {p_e['trunk_vz']:.2f} | " + " | ".join(
                f"{1e3 * h:.0f} / {v:.2f} / {t:.2f}" for h, v, t in zip(*(p_e[k][::2] for k in ("height", "vz", "vt"))))
                + " |")


if __name__ == "__main__":
    run_script(main, "knob_limits.py")
