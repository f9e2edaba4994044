"""Demo clips of the noise knob (paper Sec. IV-D, Fig. 1: the same policy loud at epsilon 1, quiet at 0).

`record_clips` rolls the policy out once per epsilon, all in one batched `Go2Env` at one
forward-speed command, with deterministic actions and the evaluation environment (no domain
randomization, no observation noise). Every `frame_every` policy steps it keeps what a video
frame needs: the simulation state (qpos, for rendering afterwards), the measured forward speed,
and a live noise meter: the normalized cost (mean of the per-substep cost of Eq. (1)) and the
dB SPL proxy of the simulated microphone (`quietpaw.audio.synth`), both over the last
`window_s`. The rollout continues after a fall (the environment resets itself); the time of
the first fall is kept so the frames can say so.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from quietpaw.audio.spl import level_db, pressure
from quietpaw.audio.synth import ContactLog, get_surface, simulate_recording
from quietpaw.config import ConfigError
from quietpaw.learn.policy import LoadedPolicy
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env, quat_rotate_inverse


@dataclass(frozen=True)
class ClipConfig:
    """One clip per epsilon.

    seconds: simulated length of each clip (s).
    frame_every: keep one frame every this many policy steps (2 at 50 Hz: 25 frames per s).
    window_s: averaging window of the noise meter and of the shown speed (s).
    surface: floor of the simulated microphone, a name in `quietpaw.audio.synth.SURFACES`.
    seed: seed of the initial states.
    """

    seconds: float = 4.0
    frame_every: int = 2
    window_s: float = 0.5
    surface: str = "hard"
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.seconds) and self.seconds > 0):
            raise ConfigError(f"clip seconds = {self.seconds!r}: expected a positive number of seconds")
        if isinstance(self.frame_every, bool) or not isinstance(self.frame_every, int) or self.frame_every < 1:
            raise ConfigError(f"clip frame_every = {self.frame_every!r}: expected a positive integer")
        if not (math.isfinite(self.window_s) and self.window_s > 0):
            raise ConfigError(f"clip window_s = {self.window_s!r}: expected a positive number of seconds")
        get_surface(self.surface)


@dataclass
class Clip:
    """What the frames of one clip show; arrays have one entry per frame."""

    epsilon: float
    vx_command: float  # m/s
    fps: float  # frames per simulated second
    window_s: float  # averaging window of speed, cost and level, s
    time_s: np.ndarray  # (F,) simulated time at each frame
    qpos: np.ndarray  # (F, nq) simulation state to render
    speed: np.ndarray  # (F,) measured forward speed (body frame), mean over the window, m/s
    cost: np.ndarray  # (F,) normalized cost over the window
    level_db: np.ndarray  # (F,) dB SPL proxy over the window; NaN where the window is silent
    fell_at_s: float | None  # time of the first fall, None if it never fell

    @property
    def num_frames(self) -> int:
        return int(self.time_s.size)


@dataclass
class Recording:
    """The clips and the compiled model they were simulated with (to render them)."""

    clips: list[Clip]
    model: mujoco.MjModel


def record_clips(policy: LoadedPolicy, env_cfg: EnvConfig, epsilons: Sequence[float], vx: float,
                 cfg: ClipConfig = ClipConfig(), num_threads: int | None = 1,
                 on_step: Callable[[int], None] | None = None) -> Recording:
    """One clip per epsilon (in that order) at forward-speed command `vx` (m/s), and the model.

    `env_cfg` should be an evaluation config; its episode length is raised above the clip
    length so no time-out resets a clip. `on_step(1)` is called after every policy step.
    """
    if not epsilons or not all(0.0 <= e <= 1.0 for e in epsilons):
        raise ConfigError(f"clip epsilons {list(epsilons)}: expected one or more values in [0, 1]")
    steps = int(round(cfg.seconds / env_cfg.policy_dt))
    if steps < cfg.frame_every:
        raise ConfigError(f"clip seconds = {cfg.seconds:g}: shorter than one frame "
                          f"({cfg.frame_every} policy steps of {env_cfg.policy_dt:g} s)")
    env_cfg = env_cfg.evaluation()
    env_cfg.episode_length_s = cfg.seconds + 1.0
    n = len(epsilons)
    env = Go2Env(env_cfg, n, seed=cfg.seed, num_threads=num_threads)
    try:
        env.fix_commands(vx)
        obs, _ = env.reset()
        eps = torch.tensor([float(e) for e in epsilons], dtype=torch.float32)
        batch, scratch = env.engine.batch, None
        subs = env.engine.decimation
        cost = np.zeros((steps, n))
        speed = np.zeros((steps, n))
        log = {"impact_speed": np.zeros((n, steps * subs, 4)), "contact_force": np.zeros((n, steps * subs, 4)),
               "foot_pos": np.zeros((n, steps * subs, 4, 3)), "base_pos": np.zeros((n, steps * subs, 3))}
        qpos, fell_at = [], [None] * n
        for k in range(steps):
            result = env.step(policy.act(obs, eps))
            obs = result.obs
            sub, state, span = env.last_substeps, env.engine.state(), slice(k * subs, (k + 1) * subs)
            cost[k] = result.cost.numpy()
            speed[k] = quat_rotate_inverse(state.base_quat, state.base_lin_vel)[:, 0]
            log["impact_speed"][:, span] = env.last_impact_speed
            log["contact_force"][:, span] = sub.contact_force
            log["foot_pos"][:, span] = sub.foot_pos
            log["base_pos"][:, span] = state.base_pos[:, None]  # the trunk moves ~3 cm per step: held
            for i in np.flatnonzero(result.info["fell"].numpy()):
                if fell_at[i] is None:
                    fell_at[i] = (k + 1) * env.dt
            if (k + 1) % cfg.frame_every == 0:
                frame = []
                for i in range(n):
                    scratch = batch.get_data(i, scratch)
                    frame.append(scratch.qpos.copy())
                qpos.append(frame)
            if on_step:
                on_step(1)
        dt, physics_dt = env.dt, env.engine.physics_dt
        model = batch.get_model(0)
    finally:
        env.close()
    frame_steps = np.arange(cfg.frame_every, steps + 1, cfg.frame_every)  # policy steps done at each frame
    window = max(1, int(round(cfg.window_s / dt)))
    qpos_arr = np.array(qpos)  # (F, n, nq)
    clips = []
    for i, e in enumerate(epsilons):
        contact_log = ContactLog(dt=physics_dt, **{key: value[i] for key, value in log.items()})
        clips.append(Clip(
            epsilon=float(e), vx_command=float(vx), fps=1.0 / (dt * cfg.frame_every), window_s=cfg.window_s,
            time_s=frame_steps * dt, qpos=qpos_arr[:, i], speed=trailing_mean(speed[:, i], frame_steps, window),
            cost=trailing_mean(cost[:, i], frame_steps, window),
            level_db=trailing_levels_db(contact_log, cfg.surface, frame_steps * dt, cfg.window_s),
            fell_at_s=fell_at[i]))
    return Recording(clips, model)


def trailing_mean(values: np.ndarray, ends: np.ndarray, window: int) -> np.ndarray:
    """Mean of values[max(0, e - window):e] for each end index e (>= 1)."""
    total = np.concatenate([[0.0], np.cumsum(values)])
    starts = np.maximum(ends - window, 0)
    return (total[ends] - total[starts]) / (ends - starts)


def trailing_levels_db(log: ContactLog, surface: str, ends_s: np.ndarray, window_s: float) -> np.ndarray:
    """dB SPL proxy of the simulated microphone over [t - window_s, t] for each t in ends_s;
    NaN for a silent window (and everywhere if the whole rollout is silent)."""
    try:
        audio, calibration = simulate_recording(log, surface)
    except ValueError:  # no touchdown and no change of contact force at all: silence
        return np.full(ends_s.shape, np.nan)
    p2 = pressure(audio, calibration, "Z") ** 2
    fs = audio.sample_rate_hz
    total = np.concatenate([[0.0], np.cumsum(p2)])
    ends = np.clip(np.round(ends_s * fs).astype(int), 1, p2.size)
    starts = np.maximum(ends - max(1, int(round(window_s * fs))), 0)
    mean_square = (total[ends] - total[starts]) / (ends - starts)
    return np.array([level_db(ms) if ms > 0 else np.nan for ms in mean_square])
