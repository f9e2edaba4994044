"""Configuration of the Go2 noise-aware locomotion task (paper Sec. III-A, IV-A) as data.

`EnvConfig` gathers the typed term configs: simulation, terrain, commands, observations,
rewards, the noise cost and domain randomization. It is saved with every run. It also
says what a deployed policy must be driven with (`joint_action_scale`, `command_defaults`,
`policy_dt`); the environment and the export (`quietpaw.deploy.export`) both read them here.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.robots.go2 import JOINT_PARTS, NUM_JOINTS, action_scale_fault
from quietpaw.sim.go2 import SimConfig
from quietpaw.sim.terrain import TerrainConfig, check_kind
from quietpaw.task.commands import CommandConfig, CommandSampler
from quietpaw.task.cost import CostConfig
from quietpaw.task.observations import ObservationConfig
from quietpaw.task.randomization import RandomizationConfig
from quietpaw.task.rewards import RewardConfig
from quietpaw.validate import at_least, in_range, positive, require

SPAWN_MARGIN_M = 1.0  # rough ground: what stays between the farthest a robot can walk and the field's edge (m)


@dataclass
class EnvConfig:
    """The whole task.

    terrain: "flat" or "rough" (shape of rough ground in `rough`).
    episode_length_s: episode time limit (s) (paper framework: 20 s).
    action_scale: joint target = default + action_scale * action (rad per unit action);
        hips use action_scale * hip_scale.  clip_actions: actions clipped to +- this.
    kappa: smoothing width of the desired-contact indicator (phase units).
    init_height: trunk height above ground at reset (m). At the default pose the feet
        touch the ground with the trunk at 0.32 m, so the robot drops about 2 cm onto them.
    max_tilt: episode ends when the trunk's up axis leans more than this from vertical (rad).
    stall_s, stall_fraction, stall_min_speed: a stall ends the episode like a fall (training
        only: `evaluation()` switches it off, so evaluation sees a standing policy as it is). An
        environment stalls when, under a velocity command of at least stall_min_speed (m/s),
        the trunk's speed along the command (smoothed over 0.5 s) stays below stall_fraction
        of the command for stall_s (s). Standing is silent, so a strict epsilon would learn
        it; ended with the fall cost (`PPOConfig.fall_cost`) it is the loudest choice instead,
        and the harder the multiplier presses, the more it costs. stall_s 0 switches it off.
    """

    terrain: str = "flat"
    episode_length_s: float = 20.0
    action_scale: float = 0.25
    hip_scale: float = 0.5
    clip_actions: float = 10.0
    kappa: float = 0.07
    init_height: float = 0.34
    max_tilt: float = 1.0
    stall_s: float = 2.0
    stall_fraction: float = 0.5
    stall_min_speed: float = 0.3
    sim: SimConfig = field(default_factory=SimConfig)
    rough: TerrainConfig = field(default_factory=TerrainConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def __post_init__(self) -> None:
        check_kind(self.terrain)
        in_range("episode_length_s", self.episode_length_s, 0.0, 600.0, "a time in (0, 600] s", open_lo=True)
        in_range("init_height", self.init_height, 0.25, 0.5,
                 "a trunk height in [0.25, 0.5] m (the feet touch the ground at 0.32 m in the default pose)", unit="m")
        in_range("max_tilt", self.max_tilt, 0.0, math.pi / 2, "a lean in (0, pi/2) rad, as a deploy's safety.max_tilt",
                 open_lo=True, open_hi=True, unit="rad")
        at_least("stall_s", self.stall_s, 0.0, "a time >= 0 s (0: no stall ends)")
        in_range("stall_fraction", self.stall_fraction, 0.0, 1.0, open_lo=True)
        positive("stall_min_speed", self.stall_min_speed, "a speed > 0 m/s")
        require(self.clip_actions > 0, "clip_actions", self.clip_actions, "a bound > 0 on the actions")
        fault = action_scale_fault(self.joint_action_scale)
        if fault:
            raise ConfigError(f"action_scale = {self.action_scale!r}, hip_scale = {self.hip_scale!r}: {fault}, as a "
                              f"deploy's policy.json")
        if self.terrain == "rough" and self.spawn_span_m < 0:
            need = 2 * (self.reach_m + SPAWN_MARGIN_M)
            raise ConfigError(f"rough.size_m = {self.rough.size_m:g} m: too small for {self.episode_length_s:g} s episodes "
                              f"at up to {self.reach_m / self.episode_length_s:.2f} m/s, which leave the field (off it "
                              f"there is no ground); expected at least {need:.1f} m")

    @property
    def reach_m(self) -> float:
        """The farthest a robot can walk in one episode at the fastest command (m)."""
        c = self.commands
        return self.episode_length_s * math.hypot(max(map(abs, c.vx)), max(map(abs, c.vy)))

    @property
    def spawn_span_m(self) -> float:
        """Rough ground: robots spawn within +- this of the field's centre in x and y (m), so that a
        whole episode at the fastest command stays on the field; negative if the field is too small."""
        return self.rough.size_m / 2 - self.reach_m - SPAWN_MARGIN_M

    @property
    def policy_dt(self) -> float:
        return self.sim.timestep_s * self.sim.decimation

    @property
    def joint_action_scale(self) -> np.ndarray:
        """Radians per unit action of each joint (NUM_JOINTS,), in `robots.go2.JOINT_NAMES` order:
        action_scale, times hip_scale for the hip joints."""
        scale = np.full(NUM_JOINTS, self.action_scale)
        scale[JOINT_PARTS.index("hip")::len(JOINT_PARTS)] *= self.hip_scale
        return scale

    @property
    def command_defaults(self) -> np.ndarray:
        """The command vector (`commands.COMMAND_NAMES`) of standing still: zero velocity, the gait at
        the middle of its ranges (what evaluation holds, `CommandSampler.fixed`)."""
        return CommandSampler(self.commands, np.random.default_rng(0)).fixed(1, 0.0)[0]

    def evaluation(self) -> "EnvConfig":
        """A copy for evaluation: no randomization, no observation noise."""
        import copy

        cfg = copy.deepcopy(self)
        cfg.randomization.enabled = False
        cfg.observation.noise = False
        cfg.stall_s = 0.0
        return cfg

    @staticmethod
    def upgrade(data: dict) -> dict:
        """Runs saved before stalls ended episodes were trained without them."""
        return {"stall_s": 0.0, **data}
