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
from quietpaw.robots.go2 import DEFAULT_JOINT_POS, NUM_FEET, NUM_JOINTS, torque_limits
from quietpaw.sim import go2
from quietpaw.sim.engine import Engine, State, Substeps
from quietpaw.task import commands as C
from quietpaw.task import cost as cost_mod
from quietpaw.task import gait, observations, randomization, rewards
from quietpaw.task.config import EnvConfig
from quietpaw.task.episodes import EpisodeStatistics
from quietpaw.task.kinematics import Kinematics, feet_in_yaw_frame

_THIGHS = np.array([i for i, b in enumerate(go2.TOUCH_BODIES) if b == "base" or b.endswith("thigh")])
_HIPS = np.array([i for i, b in enumerate(go2.TOUCH_BODIES) if b.endswith("hip")])
STALL_SMOOTHING_S = 0.5  # time constant (s) of the trunk speed the stall test reads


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
        self.num_actions = NUM_JOINTS
        self.default_joint_pos = DEFAULT_JOINT_POS.copy()
        self.action_scale = cfg.joint_action_scale
        lo, hi = engine.joint_range.T
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * cfg.rewards.soft_joint_limit
        self.joint_lo, self.joint_hi = mid - half, mid + half
        self.torque_limit = torque_limits()
        self.reward_names = tuple(cfg.rewards.scales())
        self.gait_scales: dict[str, float] = {}
        self._fixed_command: np.ndarray | None = None
        self._noise = ({k: getattr(cfg.observation, k) for k in ("projected_gravity", "base_ang_vel", "joint_pos",
                                                                   "joint_vel")} if cfg.observation.noise else None)
        # per-environment task state
        self.commands = np.zeros((N, len(C.COMMAND_NAMES)))
        self.clock = np.zeros(N)
        self.foot_offsets = np.zeros((N, NUM_FEET))
        self.actions = np.zeros((N, NUM_JOINTS))
        self.last_actions = np.zeros((N, NUM_JOINTS))
        self.last_last_actions = np.zeros((N, NUM_JOINTS))
        self.last_joint_vel = np.zeros((N, NUM_JOINTS))
        self.prev_contact = np.zeros((N, NUM_FEET), dtype=bool)
        self.prev_foot_vel = np.zeros((N, NUM_FEET, 3))
        self.foot_force = np.zeros((N, NUM_FEET))
        self.episode_steps = np.zeros(N, dtype=np.int64)
        self.stall_speed = np.zeros(N)  # smoothed trunk speed along the velocity command (m/s)
        self.stall_time = np.zeros(N)  # how long it has stayed below the stall threshold (s)
        self.walked_speed = np.zeros(N)  # smoothed planar trunk speed (m/s), for cost reference "achieved"
        self.commanded_reference = False  # curriculum: reference "achieved" reads the commanded speed for now
        self.command_timer = np.zeros(N)
        self.push_timer = np.zeros(N)
        self.friction = np.full(N, engine.nominal_friction)
        self.payload = np.zeros(N)
        self.latency = np.zeros(N, dtype=np.int64)
        self.episodes = EpisodeStatistics(cfg, N, self.reward_names, self.commands_sampler)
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

    def set_gait_reward_scales(self, scales: dict[str, float]) -> None:
        """Curriculum: multiply each named gait reward term by its scale in [0, 1]."""
        for name, scale in scales.items():
            if not (name in rewards.TERMS and rewards.TERMS[name].gait):
                raise ValueError(f"gait reward scale for {name!r}: not a gait reward term")
            if not 0.0 <= scale <= 1.0:
                raise ValueError(f"gait reward scale of {name} must lie in [0, 1], got {scale}")
        self.gait_scales = {name: float(scale) for name, scale in scales.items()}

    def set_commanded_reference(self, on: bool) -> None:
        """Curriculum: the walked-speed cost reference ("achieved") reads the commanded speed while `on`
        (the trunk speed is still smoothed meanwhile, so switching off needs no warm-up)."""
        self.commanded_reference = bool(on)

    def set_epsilon(self, epsilon: np.ndarray) -> None:
        """Each environment's constraint level (N,; NaN where the method has none), for the command
        curriculum, which judges tracking on the environments `commands.curriculum_epsilon` names."""
        if np.shape(epsilon) != (self.num_envs,):
            raise ValueError(f"epsilon of shape {np.shape(epsilon)}: expected ({self.num_envs},)")
        self.commands_sampler.set_judged(epsilon)

    def fix_commands(self, vx, vy=0.0, yaw_rate=0.0) -> None:
        """Hold the environments at these velocity commands (evaluation), no resampling; each
        of vx, vy, yaw_rate is a number or one value per environment (N,)."""
        n = self.num_envs
        vx, vy, yaw_rate = (np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)) for v in (vx, vy, yaw_rate))
        self._fixed_command = self.commands_sampler.fixed(n, vx, vy, yaw_rate)
        self.commands[:] = self._fixed_command
        self._set_gait(np.arange(n))

    def step(self, actions: torch.Tensor) -> StepResult:
        """One policy step of every environment: simulate the actions, the noise cost of Eq. (1) from
        every substep, the rewards, episode ends (and their resets), interval events, observations."""
        cfg = self.cfg
        a, nan_actions = self._check_actions(actions)
        self.last_last_actions, self.last_actions, self.actions = self.last_actions, self.actions, a
        targets = self.default_joint_pos + self.action_scale * a
        sub, st = self._simulate(targets)
        diverged = sub.diverged
        kin = Kinematics.of(st, self.engine.ground_height)
        cost = self._noise_cost(sub, kin)
        self.clock += self.dt * self.commands[:, C.FREQ]
        reward, scaled = self._rewards(sub, st, kin, targets)
        tracking = np.linalg.norm(self.commands[:, C.VX:C.VY + 1] - kin.lin_vel_b[:, :2], axis=1)
        reward[diverged] = 0.0
        cost[diverged] = 0.0

        # -- terminations and episode statistics --------------------------------------
        self.episode_steps += 1
        fell = sub.body_touch[:, _THIGHS].any(1) | (kin.gravity_b[:, 2] > -np.cos(cfg.max_tilt))
        stalled = self._stalled(kin) & ~fell
        time_out = self.episode_steps >= self.max_episode_steps
        done = fell | stalled | time_out | diverged
        self.episodes.add(cost, reward, tracking, scaled)
        info = {"tracking_error": torch.from_numpy(tracking.astype(np.float32)),
                "forward_speed": torch.from_numpy(kin.lin_vel_b[:, 0].astype(np.float32)),  # trunk, body x (m/s)
                "diverged": int(diverged.sum()), "nan_actions": nan_actions, "episode": {}}
        episode_mean_cost = np.full(self.num_envs, np.nan)  # mean c_t of the episodes that ended
        ids = np.flatnonzero(done)
        if ids.size:
            info["episode"], episode_mean_cost[ids] = self.episodes.end(ids, self.episode_steps[ids], fell[ids],
                                                                        stalled[ids])
            self.diverged_total += int(diverged.sum())
            self._reset_envs(ids)
        # c_hat, the normalized episode cost epsilon is compared with, and the mean c_t it comes from
        info["episode_cost"] = torch.from_numpy(cfg.cost.normalized(episode_mean_cost).astype(np.float32))
        info["episode_mean_cost"] = torch.from_numpy(episode_mean_cost)
        info["fell"] = torch.from_numpy(fell & ~time_out)

        self._interval_events()
        obs, critic_obs = self._observe(self.engine.state()) if ids.size else self._observe(st, kin)
        return StepResult(obs, critic_obs, torch.from_numpy(reward.astype(np.float32)),
                          torch.from_numpy(cost.astype(np.float32)), torch.from_numpy(done),
                          torch.from_numpy(time_out & ~fell & ~stalled & ~diverged), info)

    def state_dict(self) -> dict:
        """What a resumed training run needs besides the networks: the command curriculum's progress."""
        return {"commands": self.commands_sampler.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.commands_sampler.load_state_dict(state["commands"])

    def close(self) -> None:
        self.engine.close()

    # -- internals ---------------------------------------------------------------------
    def _check_actions(self, actions: torch.Tensor) -> tuple[np.ndarray, int]:
        """The actions as float64 (N, NUM_JOINTS), non-finite entries zeroed and all clipped to +- clip_actions;
        and how many environments had a NaN or infinite action."""
        if isinstance(actions, torch.Tensor):
            actions = actions.detach().cpu().numpy()
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, NUM_JOINTS):
            raise ValueError(f"actions must have shape ({self.num_envs}, {NUM_JOINTS}), got {a.shape}")
        finite = np.isfinite(a)
        clip = self.cfg.clip_actions
        return np.clip(np.where(finite, a, 0.0), -clip, clip), int((~finite).any(axis=1).sum())

    def _stalled(self, kin: Kinematics) -> np.ndarray:
        """(N,) bool: the environments whose trunk has stayed below `stall_fraction` of a velocity
        command of at least `stall_min_speed` for `stall_s` (EnvConfig); none when stall_s is 0."""
        cfg = self.cfg
        if cfg.stall_s <= 0:
            return np.zeros(self.num_envs, dtype=bool)
        cmd = self.commands[:, C.VX:C.VY + 1]
        speed = np.linalg.norm(cmd, axis=1)
        along = np.nan_to_num((cmd * kin.lin_vel_b[:, :2]).sum(1) / np.maximum(speed, 1e-9))
        self.stall_speed += min(self.dt / STALL_SMOOTHING_S, 1.0) * (along - self.stall_speed)
        slow = (speed >= cfg.stall_min_speed) & (self.stall_speed < cfg.stall_fraction * speed)
        self.stall_time = np.where(slow, self.stall_time + self.dt, 0.0)
        return self.stall_time >= cfg.stall_s - 1e-9

    def _simulate(self, targets: np.ndarray) -> tuple[Substeps, State]:
        """Step the physics with joint targets (N, NUM_JOINTS); the substeps and the state after them, with the
        NaNs of diverged environments (reset at the end of this step) kept out of every statistic."""
        sub = self.engine.step(targets, self.latency if self.cfg.randomization.enabled else None)
        st = self.engine.state()
        if sub.diverged.any():
            st = _sanitize(st, sub.diverged)
            for arr in (sub.contact_force, sub.normal_force, sub.foot_vel, sub.foot_pos):
                arr[sub.diverged] = 0.0
        self.last_substeps, self.last_state = sub, st
        return sub, st

    def _noise_cost(self, sub: Substeps, kin: Kinematics) -> np.ndarray:
        """c_t (N,) of Eq. (1) (SPEC Sec. 2) from every substep's foot events."""
        events = cost_mod.foot_events(sub.contact, sub.foot_vel, sub.normal_force, self.prev_contact,
                                      self.prev_foot_vel, self.engine.mass + self.payload, sub.ground_normal)
        cost, substep_cost = cost_mod.step_cost(self.cfg.cost, events, sub.contact, sub.contact_force,
                                                self.engine.physics_dt, self._reference_speed(kin))
        self.prev_contact, self.prev_foot_vel = sub.contact[:, -1], sub.foot_vel[:, -1]
        self.last_events, self.last_substep_cost = events, substep_cost
        return cost

    def _reference_speed(self, kin: Kinematics) -> np.ndarray:
        """(N,) the planar speed (m/s) E_ref(v) reads: the commanded one, or for reference "achieved" the
        trunk's, smoothed over `cost.REFERENCE_SMOOTHING_S` from the commanded speed at the episode's start
        (the commanded one while the curriculum holds `commanded_reference`)."""
        commanded = np.hypot(self.commands[:, C.VX], self.commands[:, C.VY])
        if self.cfg.cost.reference != "achieved":
            return commanded
        walked = np.linalg.norm(kin.lin_vel_b[:, :2], axis=1)
        start = self.episode_steps == 0
        self.walked_speed[start] = commanded[start]
        self.walked_speed += min(self.dt / cost_mod.REFERENCE_SMOOTHING_S, 1.0) * (walked - self.walked_speed)
        return commanded if self.commanded_reference else self.walked_speed

    def _rewards(self, sub: Substeps, st: State, kin: Kinematics, targets: np.ndarray):
        """r_t (N,) and the scaled terms (`rewards.combine`) of this step."""
        cfg = self.cfg
        phases = gait.foot_phases(self.clock, self.foot_offsets)
        foot_pos = sub.foot_pos[:, -1]
        self.foot_force = sub.contact_force[:, -1]
        torques = np.clip(cfg.sim.kp * (targets - st.joint_pos) - cfg.sim.kd * st.joint_vel,
                          -self.torque_limit, self.torque_limit)
        inputs = rewards.RewardInputs(
            commands=self.commands, lin_vel_b=kin.lin_vel_b, ang_vel_b=st.base_ang_vel, gravity_b=kin.gravity_b,
            base_height=kin.base_height, foot_force=self.foot_force, foot_contact=sub.contact[:, -1],
            foot_vel_w=sub.foot_vel[:, -1], foot_height=foot_pos[..., 2] - self.engine.ground_height(foot_pos[..., :2]),
            foot_pos_yaw=feet_in_yaw_frame(st, foot_pos), phases=phases,
            desired_contact=gait.desired_contact(phases, self.commands[:, C.DURATION], cfg.kappa),
            joint_pos=st.joint_pos, joint_vel=st.joint_vel, joint_acc=(st.joint_vel - self.last_joint_vel) / self.dt,
            torques=torques, actions=self.actions, last_actions=self.last_actions,
            last_last_actions=self.last_last_actions, collision=sub.body_touch[:, _HIPS].sum(1),
            joint_lo=self.joint_lo, joint_hi=self.joint_hi,
        )
        self.last_joint_vel = st.joint_vel
        values = rewards.term_values(cfg.rewards, inputs, self.reward_names)
        return rewards.combine(cfg.rewards, values, self.dt, self.gait_scales)

    def _interval_events(self) -> None:
        """Timed events after the step: command resampling (unless commands are fixed), pushes (randomization)."""
        cfg = self.cfg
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

    def _observe(self, st: State, kin: Kinematics | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(actor, critic) observations of state `st` (`kin`: its kinematics, if already derived)."""
        if kin is None:
            kin = Kinematics.of(st, self.engine.ground_height)
        phases = gait.foot_phases(self.clock, self.foot_offsets)
        values = {
            "projected_gravity": kin.gravity_b, "base_ang_vel": st.base_ang_vel, "command": self.commands,
            "joint_pos": st.joint_pos - self.default_joint_pos, "joint_vel": st.joint_vel,
            "last_action": self.actions, "gait_clock": gait.clock_observation(phases),
            "base_lin_vel": kin.lin_vel_b, "foot_force": self.foot_force,
            "friction": self.friction, "payload": self.payload, "base_height": kin.base_height,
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
        if cfg.terrain == "rough":  # near the centre: a whole episode stays on the field
            xy = rng.uniform(-cfg.spawn_span_m, cfg.spawn_span_m, (k, 2))
        yaw = rng.uniform(-np.pi, np.pi, k)
        quat = np.stack([np.cos(yaw / 2), np.zeros(k), np.zeros(k), np.sin(yaw / 2)], axis=1)
        z = self.engine.ground_height(xy[:, None])[:, 0] + cfg.init_height
        joint_pos = self.default_joint_pos + rng.uniform(-0.1, 0.1, (k, NUM_JOINTS))
        lin_vel = np.zeros((k, 3))
        lin_vel[:, :2] = rng.uniform(-0.2, 0.2, (k, 2))
        self.engine.set_state(ids, State(np.column_stack([xy, z]), quat, lin_vel, np.zeros((k, 3)), joint_pos,
                                         np.zeros((k, NUM_JOINTS))))
        for arr in (self.actions, self.last_actions, self.last_last_actions, self.last_joint_vel,
                    self.prev_foot_vel, self.foot_force):
            arr[ids] = 0.0
        self.prev_contact[ids] = False
        self.episode_steps[ids] = 0
        self.stall_speed[ids] = 0.0
        self.stall_time[ids] = 0.0
        self.episodes.clear(ids)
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
