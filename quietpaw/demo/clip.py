"""Demo clips of the noise knob (paper Sec. IV-D, Fig. 1: the same policy loud at epsilon 1, quiet at 0).

`record_clips` rolls the policy out once per epsilon, all in one batched `Go2Env` at one
forward-speed command, with deterministic actions and the evaluation environment (no domain
randomization, no observation noise). Every `frame_every` policy steps it keeps what a video
frame needs: the simulation state (qpos, for rendering afterwards), the measured forward speed,
and a live noise meter: the normalized cost c_hat of the steps in the last `window_s` (SPEC
Sec. 2) and the simulated microphone's L_Aeq over the same window (`quietpaw.audio.synth`).
The rollout continues after a fall (the environment resets itself); the time of the first fall
is kept so the frames can say so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from quietpaw.audio.synth import ContactLog, empty_log_arrays, get_surface, level_timeline, step_log_arrays
from quietpaw.config import ConfigError
from quietpaw.policy.load import LoadedPolicy
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env
from quietpaw.task.kinematics import quat_rotate_inverse
from quietpaw.validate import positive, positive_int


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
        positive("clip seconds", self.seconds, "a positive number of seconds")
        positive_int("clip frame_every", self.frame_every)
        positive("clip window_s", self.window_s, "a positive number of seconds")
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
    cost: np.ndarray  # (F,) normalized cost c_hat of the window's steps
    level_db: np.ndarray  # (F,) simulated microphone's L_Aeq over the window, dB(A) (background included)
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
        batch, scratch = env.engine.batch, None  # type: ignore[attr-defined]  # the MuJoCo CPU engine's batch
        subs = env.engine.decimation
        cost = np.zeros((steps, n))
        speed = np.zeros((steps, n))
        log = empty_log_arrays(n, steps * subs)
        qpos: list[list[np.ndarray]] = []
        fell_at: list[float | None] = [None] * n
        for k in range(steps):
            result = env.step(policy.act(obs, eps))
            obs = result.obs
            sub, state, span = env.last_substeps, env.engine.state(), slice(k * subs, (k + 1) * subs)
            cost[k] = result.cost.numpy()
            speed[k] = quat_rotate_inverse(state.base_quat, state.base_lin_vel)[:, 0]
            # the trunk moves ~3 cm per step: its position is held over the substeps
            base = np.broadcast_to(state.base_pos[:, None], (n, subs, 3))
            for key, value in step_log_arrays(env.last_events, sub.foot_pos, base).items():
                log[key][:, span] = value
            for i in np.flatnonzero(result.info["fell"].numpy()).tolist():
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
            cost=env_cfg.cost.normalized(trailing_mean(cost[:, i], frame_steps, window)),
            level_db=np.asarray(level_timeline(contact_log, cfg.surface, ends_s=frame_steps * dt,
                                               window_s=cfg.window_s)),
            fell_at_s=fell_at[i]))
    return Recording(clips, model)


def trailing_mean(values: np.ndarray, ends: np.ndarray, window: int) -> np.ndarray:
    """Mean of values[max(0, e - window):e] for each end index e (>= 1)."""
    total = np.concatenate([[0.0], np.cumsum(values)])
    starts = np.maximum(ends - window, 0)
    return (total[ends] - total[starts]) / (ends - starts)

