"""The Go2 noise-constrained locomotion task (paper Sec. III-A CMDP, Sec. IV-A set-up).

`Go2Env` turns a batch engine into the task the learner sees: velocity + gait command
tracking with the reward terms of `rewards`, the noise cost of Eq. (1) (`cost`) computed
from every physics substep, terminations, time-outs, command resampling, observation
noise and domain randomization. Everything is vectorised over environments; the only
per-step Python work is a fixed number of numpy operations on (N, ...) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from quietpaw.config import ConfigError
from quietpaw.sim import go2
from quietpaw.sim.engine import Engine, State, Substeps
from quietpaw.task import commands as C
from quietpaw.task import cost as cost_mod
from quietpaw.task import gait, observations, randomization, rewards
from quietpaw.task.config import EnvConfig

_THIGHS = np.array([i for i, b in enumerate(go2.TOUCH_BODIES) if b == "base" or b.endswith("thigh")])
_HIPS = np.array([i for i, b in enumerate(go2.TOUCH_BODIES) if b.endswith("hip")])


@dataclass
class StepResult:
    """One policy step for all environments (torch tensors, CPU)."""

    obs: torch.Tensor
    critic_obs: torch.Tensor
    reward: torch.Tensor
    cost: torch.Tensor
    done: torch.Tensor
    time_out: torch.Tensor
    info: dict


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate world vectors v (N, 3) into the frames of unit quaternions q (N, 4) wxyz."""
    w, xyz = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)


def yaw_of(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Go2Env:
    """N Go2 environments with the noise cost. See `quietpaw.task` docs for the layout."""

    def __init__(self, cfg: EnvConfig, num_envs: int, seed: int = 0, num_threads: int | None = None,
                 engine: Engine | None = None):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.cfg = cfg
        self.num_envs = N = int(num_envs)
        if engine is None:
            from quietpaw.sim.mujoco_batch import MujocoBatchEngine

            engine = MujocoBatchEngine(cfg.sim, N, cfg.terrain, cfg.rough, num_threads)
        self.engine = engine
        self.rng = np.random.default_rng(seed)
        self.dt = cfg.policy_dt
        self.max_episode_steps = int(round(cfg.episode_length_s / self.dt))
        self.commands_sampler = C.CommandSampler(cfg.commands, self.rng)
        self.obs_layout = list(observations.ACTOR_TERMS)
        self.critic_layout = self.obs_layout + list(observations.PRIVILEGED_TERMS)
        self.num_obs = sum(s for _, s in self.obs_layout)
        self.num_critic_obs = sum(s for _, s in self.critic_layout)
        self.num_actions = 12
        self.default_joint_pos = go2.DEFAULT_JOINT_POS.copy()
        self.action_scale = np.full(12, cfg.action_scale)
        self.action_scale[0::3] *= cfg.hip_scale
        lo, hi = engine.joint_range.T
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * cfg.rewards.soft_joint_limit
        self.joint_lo, self.joint_hi = mid - half, mid + half
        self.torque_limit = np.array([go2.TORQUE_LIMITS[n.split("_")[1]] for n in go2.JOINT_NAMES])
        self.reward_names = tuple(cfg.rewards.scales())
        self.gait_scale = 1.0
        self._fixed_command: np.ndarray | None = None
        self._noise = ({k: getattr(cfg.observation, k) for k in ("projected_gravity", "base_ang_vel", "joint_pos",
                                                                   "joint_vel")} if cfg.observation.noise else None)
        # per-environment task state
        self.commands = np.zeros((N, len(C.COMMAND_NAMES)))
        self.clock = np.zeros(N)
        self.foot_offsets = np.zeros((N, 4))
        self.actions = np.zeros((N, 12))
        self.last_actions = np.zeros((N, 12))
        self.last_last_actions = np.zeros((N, 12))
        self.last_joint_vel = np.zeros((N, 12))
        self.prev_contact = np.zeros((N, 4), dtype=bool)
        self.prev_foot_vel = np.zeros((N, 4, 3))
        self.foot_force = np.zeros((N, 4))
        self.episode_steps = np.zeros(N, dtype=np.int64)
        self.command_timer = np.zeros(N)
        self.push_timer = np.zeros(N)
        self.friction = np.full(N, engine.nominal_friction)
        self.payload = np.zeros(N)
        self.latency = np.zeros(N, dtype=np.int64)
        self._ep_cost = np.zeros(N)
        self._ep_reward = np.zeros(N)
        self._ep_tracking = np.zeros(N)
        self._ep_terms = {n: np.zeros(N) for n in self.reward_names}
        self.diverged_total = 0
        if cfg.randomization.enabled:
            static = randomization.sample_static(cfg.randomization, N, self.rng)
            self.friction, self.payload = static["friction"], static["payload"]
            engine.randomize(np.arange(N), static)
        self.last_substeps: Substeps | None = None
        self.last_events: cost_mod.FootEvents | None = None  # (N, S, 4) foot events, for logging and audio
        self.last_substep_cost: np.ndarray | None = None  # (N, S) per-substep parts of the cost
        self.last_state: State | None = None  # state after the last step, before its resets

    # -- public API --------------------------------------------------------------------
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every environment; the first observations (actor, critic)."""
        self._reset_envs(np.arange(self.num_envs))
        return self._observe(self.engine.state())

    def set_gait_reward_scale(self, scale: float) -> None:
        """Curriculum: multiply the gait reward terms by `scale` in [0, 1]."""
        if not 0.0 <= scale <= 1.0:
            raise ValueError(f"gait reward scale must lie in [0, 1], got {scale}")
        self.gait_scale = float(scale)

    def fix_commands(self, vx, vy=0.0, yaw_rate=0.0) -> None:
        """Hold the environments at these velocity commands (evaluation), no resampling; each
        of vx, vy, yaw_rate is a number or one value per environment (N,)."""
        n = self.num_envs
        vx, vy, yaw_rate = (np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for v in (vx, vy, yaw_rate))
        self._fixed_command = self.commands_sampler.fixed(n, vx, vy, yaw_rate)
        self.commands[:] = self._fixed_command
        self._set_gait(np.arange(n))

    def step(self, actions: torch.Tensor) -> StepResult:
        cfg = self.cfg
        a = np.asarray(actions.detach().cpu().numpy() if isinstance(actions, torch.Tensor) else actions, dtype=np.float64)
        if a.shape != (self.num_envs, 12):
            raise ValueError(f"actions must have shape ({self.num_envs}, 12), got {a.shape}")
        finite = np.isfinite(a)
        nan_actions = int((~finite).any(axis=1).sum())  # environments given a NaN or infinite action: zeroed
        a = np.clip(np.where(finite, a, 0.0), -cfg.clip_actions, cfg.clip_actions)
        self.last_last_actions, self.last_actions, self.actions = self.last_actions, self.actions, a
        targets = self.default_joint_pos + self.action_scale * a

        sub = self.engine.step(targets, self.latency if cfg.randomization.enabled else None)
        st = self.engine.state()
        diverged = sub.diverged
        if diverged.any():  # keep NaNs out of every statistic; these envs are reset below
            st = _sanitize(st, diverged)
            for arr in (sub.contact_force, sub.normal_force, sub.foot_vel, sub.foot_pos):
                arr[diverged] = 0.0

        # -- noise cost (SPEC Sec. 2) from every substep -----------------------------
        events = cost_mod.foot_events(sub.contact, sub.foot_vel, sub.normal_force, self.prev_contact,
                                      self.prev_foot_vel, self.engine.mass + self.payload, sub.ground_normal)
        cost, substep_cost = cost_mod.step_cost(cfg.cost, events, sub.contact, sub.contact_force,
                                                self.engine.physics_dt)
        self.prev_contact, self.prev_foot_vel = sub.contact[:, -1], sub.foot_vel[:, -1]
        self.last_substeps, self.last_events, self.last_substep_cost = sub, events, substep_cost
        self.last_state = st

        # -- gait clock --------------------------------------------------------------
        self.clock += self.dt * self.commands[:, C.FREQ]
        phases = gait.foot_phases(self.clock, self.foot_offsets)

        # -- rewards -----------------------------------------------------------------
        gravity_b = quat_rotate_inverse(st.base_quat, np.broadcast_to([0.0, 0.0, -1.0], (self.num_envs, 3)))
        lin_vel_b = quat_rotate_inverse(st.base_quat, st.base_lin_vel)
        foot_pos = sub.foot_pos[:, -1]
        ground_feet = self.engine.ground_height(foot_pos[..., :2])
        base_height = st.base_pos[:, 2] - self.engine.ground_height(st.base_pos[:, None, :2])[:, 0]
        yaw = yaw_of(st.base_quat)
        cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        rel = foot_pos[..., :2] - st.base_pos[:, None, :2]
        foot_pos_yaw = np.stack([cy * rel[..., 0] + sy * rel[..., 1], -sy * rel[..., 0] + cy * rel[..., 1]], -1)
        self.foot_force = sub.contact_force[:, -1]
        torques = np.clip(cfg.sim.kp * (targets - st.joint_pos) - cfg.sim.kd * st.joint_vel,
                          -self.torque_limit, self.torque_limit)
        inputs = rewards.RewardInputs(
            commands=self.commands, lin_vel_b=lin_vel_b, ang_vel_b=st.base_ang_vel, gravity_b=gravity_b,
            base_height=base_height, foot_force=self.foot_force, foot_contact=sub.contact[:, -1],
            foot_vel_w=sub.foot_vel[:, -1], foot_height=foot_pos[..., 2] - ground_feet, foot_pos_yaw=foot_pos_yaw,
            phases=phases, desired_contact=gait.desired_contact(phases, self.commands[:, C.DURATION], cfg.kappa),
            joint_pos=st.joint_pos, joint_vel=st.joint_vel, joint_acc=(st.joint_vel - self.last_joint_vel) / self.dt,
            torques=torques, actions=a, last_actions=self.last_actions, last_last_actions=self.last_last_actions,
            collision=sub.body_touch[:, _HIPS].sum(1), joint_lo=self.joint_lo, joint_hi=self.joint_hi,
        )
        values = rewards.term_values(cfg.rewards, inputs, self.reward_names)
        reward, scaled = rewards.combine(cfg.rewards, values, self.dt, self.gait_scale)
        self.last_joint_vel = st.joint_vel
        tracking = np.linalg.norm(self.commands[:, C.VX:C.VY + 1] - lin_vel_b[:, :2], axis=1)
        reward[diverged] = 0.0
        cost[diverged] = 0.0

        # -- terminations and episode statistics --------------------------------------
        self.episode_steps += 1
        fell = sub.body_touch[:, _THIGHS].any(1) | (gravity_b[:, 2] > -np.cos(cfg.max_tilt))
        time_out = self.episode_steps >= self.max_episode_steps
        done = fell | time_out | diverged
        self._ep_cost += cost
        self._ep_reward += reward
        self._ep_tracking += tracking
        for n in self.reward_names:
            self._ep_terms[n] += scaled[n]
        info = {"tracking_error": torch.from_numpy(tracking.astype(np.float32)),
                "diverged": int(diverged.sum()), "nan_actions": nan_actions, "episode": {}}
        episode_mean_cost = np.full(self.num_envs, np.nan)  # mean c_t of the episodes that ended
        ids = np.flatnonzero(done)
        if ids.size:
            steps = self.episode_steps[ids]
            episode_mean_cost[ids] = self._ep_cost[ids] / steps
            ep = {"cost": float(cfg.cost.normalized(episode_mean_cost[ids]).mean()),
                  "return": float(self._ep_reward[ids].mean()),
                  "tracking_error": float((self._ep_tracking[ids] / steps).mean()),
                  "length_s": float((steps * self.dt).mean()),
                  "fall": float(fell[ids].mean())}
            for n in self.reward_names:
                ep[f"rew/{n}"] = float((self._ep_terms[n][ids] / (steps * self.dt)).mean())
            if "tracking_lin_vel" in self._ep_terms:  # command curriculum: mean kernel in [0, 1]
                kernel = self._ep_terms["tracking_lin_vel"][ids] / (steps * self.dt * cfg.rewards.tracking_lin_vel)
                self.commands_sampler.record_episodes(kernel)
            ep["curriculum/vx_max"] = self.commands_sampler.vx_range[1]
            info["episode"] = ep
            self.diverged_total += int(diverged.sum())
            self._reset_envs(ids)
        # c_hat, the normalized episode cost epsilon is compared with, and the mean c_t it comes from
        info["episode_cost"] = torch.from_numpy(cfg.cost.normalized(episode_mean_cost).astype(np.float32))
        info["episode_mean_cost"] = torch.from_numpy(episode_mean_cost)
        info["fell"] = torch.from_numpy(fell & ~time_out)

        # -- commands and pushes ------------------------------------------------------
        self.command_timer -= self.dt
        if self._fixed_command is None:
            resample = np.flatnonzero(self.command_timer <= 0)
            if resample.size:
                self._sample_commands(resample)
        if cfg.randomization.enabled:
            self.push_timer -= self.dt
            push = np.flatnonzero(self.push_timer <= 0)
            if push.size:
                kick = np.zeros((push.size, 3))
                kick[:, :2] = self.rng.uniform(-1, 1, (push.size, 2)) * cfg.randomization.push_velocity
                self.engine.push(push, kick)
                self.push_timer[push] = cfg.randomization.push_interval_s

        obs, critic_obs = self._observe(self.engine.state() if ids.size else st, gravity_b if not ids.size else None)
        return StepResult(obs, critic_obs, torch.from_numpy(reward.astype(np.float32)),
                          torch.from_numpy(cost.astype(np.float32)), torch.from_numpy(done),
                          torch.from_numpy(time_out & ~fell & ~diverged), info)

    def state_dict(self) -> dict:
        """What a resumed training run needs besides the networks: the command curriculum's progress."""
        return {"commands": self.commands_sampler.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.commands_sampler.load_state_dict(state["commands"])

    def close(self) -> None:
        self.engine.close()

    # -- internals ---------------------------------------------------------------------
    def _observe(self, st: State, gravity_b: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        if gravity_b is None:
            gravity_b = quat_rotate_inverse(st.base_quat, np.broadcast_to([0.0, 0.0, -1.0], (self.num_envs, 3)))
        phases = gait.foot_phases(self.clock, self.foot_offsets)
        values = {
            "projected_gravity": gravity_b, "base_ang_vel": st.base_ang_vel, "command": self.commands,
            "joint_pos": st.joint_pos - self.default_joint_pos, "joint_vel": st.joint_vel,
            "last_action": self.actions, "gait_clock": gait.clock_observation(phases),
            "base_lin_vel": quat_rotate_inverse(st.base_quat, st.base_lin_vel), "foot_force": self.foot_force,
            "friction": self.friction, "payload": self.payload,
            "base_height": st.base_pos[:, 2] - self.engine.ground_height(st.base_pos[:, None, :2])[:, 0],
        }
        critic = observations.build(self.critic_layout, values)
        actor = critic[:, :self.num_obs]
        if self._noise:
            actor = observations.build(self.obs_layout, values, self._noise, self.rng)
        return torch.from_numpy(actor.astype(np.float32)), torch.from_numpy(critic.astype(np.float32))

    def _reset_envs(self, ids: np.ndarray) -> None:
        cfg, k, rng = self.cfg, ids.size, self.rng
        if cfg.randomization.enabled:
            params = randomization.sample_reset(cfg.randomization, k, rng, cfg.sim.decimation)
            self.latency[ids] = params.pop("latency")
            self.engine.randomize(ids, params)
            self.push_timer[ids] = rng.uniform(0, cfg.randomization.push_interval_s, k)
        xy = np.zeros((k, 2))
        if cfg.terrain == "rough":
            span = cfg.rough.size_m / 2 - 2.0
            xy = rng.uniform(-span, span, (k, 2))
        yaw = rng.uniform(-np.pi, np.pi, k)
        quat = np.stack([np.cos(yaw / 2), np.zeros(k), np.zeros(k), np.sin(yaw / 2)], axis=1)
        z = self.engine.ground_height(xy[:, None])[:, 0] + cfg.init_height
        joint_pos = self.default_joint_pos + rng.uniform(-0.1, 0.1, (k, 12))
        lin_vel = np.zeros((k, 3))
        lin_vel[:, :2] = rng.uniform(-0.2, 0.2, (k, 2))
        self.engine.set_state(ids, State(np.column_stack([xy, z]), quat, lin_vel, np.zeros((k, 3)), joint_pos,
                                         np.zeros((k, 12))))
        for arr in (self.actions, self.last_actions, self.last_last_actions, self.last_joint_vel,
                    self.prev_foot_vel, self.foot_force):
            arr[ids] = 0.0
        self.prev_contact[ids] = False
        self.episode_steps[ids] = 0
        self._ep_cost[ids] = self._ep_reward[ids] = self._ep_tracking[ids] = 0.0
        for v in self._ep_terms.values():
            v[ids] = 0.0
        self.clock[ids] = 0.0
        if self._fixed_command is None:
            self._sample_commands(ids)
        else:
            self.commands[ids] = self._fixed_command[ids]
            self._set_gait(ids)

    def _sample_commands(self, ids: np.ndarray) -> None:
        self.commands[ids] = self.commands_sampler.sample(ids.size)
        self.command_timer[ids] = self.cfg.commands.resample_s
        self._set_gait(ids)

    def _set_gait(self, ids: np.ndarray) -> None:
        c = self.commands[ids]
        self.foot_offsets[ids] = gait.foot_offsets(c[:, C.PHASE], c[:, C.OFFSET], c[:, C.BOUND])


def _sanitize(st: State, bad: np.ndarray) -> State:
    """Replace the state of diverged environments by a neutral one (they are reset)."""
    for name in ("base_pos", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel"):
        getattr(st, name)[bad] = 0.0
    st.base_quat[bad] = (1.0, 0.0, 0.0, 0.0)
    return st
