"""Configuration of the Go2 noise-aware locomotion task (paper Sec. III-A, IV-A) as data.

`EnvConfig` gathers the typed term configs: simulation, terrain, commands, observations,
rewards, the noise cost and domain randomization. It is saved with every run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from quietpaw.config import ConfigError
from quietpaw.sim.go2 import SimConfig
from quietpaw.sim.terrain import TerrainConfig, check_kind
from quietpaw.task.commands import CommandConfig
from quietpaw.task.cost import CostConfig
from quietpaw.task.observations import ObservationConfig
from quietpaw.task.randomization import RandomizationConfig
from quietpaw.task.rewards import RewardConfig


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
    """

    terrain: str = "flat"
    episode_length_s: float = 20.0
    action_scale: float = 0.25
    hip_scale: float = 0.5
    clip_actions: float = 10.0
    kappa: float = 0.07
    init_height: float = 0.34
    max_tilt: float = 1.0
    sim: SimConfig = field(default_factory=SimConfig)
    rough: TerrainConfig = field(default_factory=TerrainConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def __post_init__(self) -> None:
        check_kind(self.terrain)
        if self.episode_length_s <= 0:
            raise ConfigError(f"episode_length_s must be > 0 s, got {self.episode_length_s}")
        if self.action_scale <= 0 or self.clip_actions <= 0:
            raise ConfigError(f"action_scale and clip_actions must be > 0, got {self.action_scale}, {self.clip_actions}")

    @property
    def policy_dt(self) -> float:
        return self.sim.timestep_s * self.sim.decimation

    def evaluation(self) -> "EnvConfig":
        """A copy for evaluation: no randomization, no observation noise."""
        import copy

        cfg = copy.deepcopy(self)
        cfg.randomization.enabled = False
        cfg.observation.noise = False
        return cfg
