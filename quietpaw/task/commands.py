"""Velocity and gait commands (paper Sec. IV-A: velocity tracking with gait commands, as in
the framework it builds on; evaluation sweeps vx over 0.5 to 2.25 m/s, Sec. IV-B).

The command vector, in this order (units): vx, vy (m/s, body frame), yaw_rate (rad/s),
gait_frequency (Hz), gait_phase, gait_offset, gait_bound (cycles, see `gait`),
stance_duration (fraction of the cycle), swing_height (m, foot apex above ground),
body_height (m, offset from the nominal trunk height).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.task.gait import GAITS
from quietpaw.validate import in_range, low_high, require

COMMAND_NAMES = ("vx", "vy", "yaw_rate", "gait_frequency", "gait_phase", "gait_offset", "gait_bound",
                 "stance_duration", "swing_height", "body_height")
VX, VY, YAW, FREQ, PHASE, OFFSET, BOUND, DURATION, SWING, HEIGHT = range(len(COMMAND_NAMES))


@dataclass
class CommandConfig:
    """Command sampling. Each range is (low, high), sampled uniformly per environment.

    vx, vy (m/s), yaw_rate (rad/s): velocity command ranges.
    gait_frequency (Hz), swing_height (m), body_height (m offset), stance_duration (fraction).
    gaits: gaits sampled uniformly per resample (names from `gait.GAITS`). Default trot
        only: the noise trade-off is studied on one gait, and it learns fastest on a CPU.
    resample_s: seconds between command resamples (paper framework: 10 s).
    stand_fraction: fraction of resamples that command zero velocity.
    curriculum: start vx in `curriculum_start_vx` and widen it by `curriculum_step` (m/s)
        towards `vx` whenever the last `curriculum_episodes` ended episodes tracked their
        commands with a mean tracking_lin_vel kernel of at least `curriculum_threshold`
        (of its maximum 1).
        The framework the paper builds on grows its command ranges the same way: with the
        full range from the start, most commands are far from what an untrained policy
        does and the exp tracking kernel gives no gradient.
    curriculum_epsilon: only the episodes of environments with epsilon >= this count towards that
        mean (`set_judged`): the constraint slows the quiet end on purpose, so under it the mean
        over every epsilon can stay below the threshold although the louder half tracks every
        command (docs/experiments/2026-12-22-cap10-kl-slide.md;
        measured in 2026-12-24-curriculum-epsilon.md). Where no environment reaches it
        (one fixed epsilon below it, or a method without epsilon), every episode counts.
    """

    vx: tuple[float, float] = (-0.5, 2.25)
    vy: tuple[float, float] = (-0.4, 0.4)
    yaw_rate: tuple[float, float] = (-1.0, 1.0)
    gait_frequency: tuple[float, float] = (2.0, 4.0)
    stance_duration: tuple[float, float] = (0.5, 0.5)
    swing_height: tuple[float, float] = (0.06, 0.12)
    body_height: tuple[float, float] = (0.0, 0.0)
    gaits: tuple[str, ...] = ("trot",)
    resample_s: float = 10.0
    stand_fraction: float = 0.05
    curriculum: bool = True
    curriculum_start_vx: tuple[float, float] = (-0.5, 1.0)
    curriculum_step: float = 0.25
    curriculum_threshold: float = 0.7
    curriculum_episodes: int = 256
    curriculum_epsilon: float = 0.0

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "yaw_rate", "gait_frequency", "stance_duration", "swing_height", "body_height"):
            low_high(f"commands.{name}", getattr(self, name))
        require(self.gait_frequency[0] > 0, "commands.gait_frequency", self.gait_frequency, "a range > 0 Hz")
        require(0 < self.stance_duration[0] and self.stance_duration[1] < 1, "commands.stance_duration",
                self.stance_duration, "a range within (0, 1)")
        unknown = [g for g in self.gaits if g not in GAITS]
        if unknown or not self.gaits:
            raise ConfigError(f"commands.gaits: unknown gait(s) {unknown or self.gaits}; "
                              f"expected some of {list(GAITS)}")
        require(self.resample_s > 0, "commands.resample_s", self.resample_s, "a time > 0 s")
        in_range("commands.curriculum_epsilon", self.curriculum_epsilon, 0.0, 1.0)
        lo, hi = self.curriculum_start_vx
        if self.curriculum:
            require(self.vx[0] <= lo <= hi <= self.vx[1], "commands.curriculum_start_vx", self.curriculum_start_vx,
                    f"a range within vx = {self.vx}")


# Velocity commands no policy was trained beyond: the training command ranges (CommandConfig defaults).
COMMAND_LIMITS = {name: max(abs(v) for v in getattr(CommandConfig, name)) for name in ("vx", "vy", "yaw_rate")}


def check_speeds(name: str, speeds) -> None:
    """ConfigError (one line naming `name`) unless every forward speed (m/s) lies within the training
    command range, +-COMMAND_LIMITS["vx"]; NaN is refused too."""
    limit = COMMAND_LIMITS["vx"]
    bad = [v for v in speeds if not abs(v) <= limit]
    require(not bad, name, bad, f"speeds within +-{limit:g} m/s (the training command range)")


class CommandSampler:
    """Draws command vectors (k, len(COMMAND_NAMES)) for environments being (re)sampled."""

    def __init__(self, cfg: CommandConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.gait_table = np.array([GAITS[g] for g in cfg.gaits])
        self.vx_range = cfg.curriculum_start_vx if cfg.curriculum else cfg.vx
        self._tracking_sum, self._episodes = 0.0, 0
        self.judged: np.ndarray | None = None  # (N,) bool: whose episodes the curriculum counts; None: all

    def set_judged(self, epsilon: np.ndarray) -> None:
        """The constraint level of each environment (N,), NaN where it has none: from now on the
        curriculum counts the episodes of those with epsilon >= `curriculum_epsilon`, or of all
        when none has."""
        judged = np.asarray(epsilon, dtype=float) >= self.cfg.curriculum_epsilon
        self.judged = judged if judged.any() else None

    def record_episodes(self, ids: np.ndarray, tracking: np.ndarray) -> None:
        """Curriculum: take the mean tracking kernels (in [0, 1]) of the episodes of environments `ids`
        that just ended, those `set_judged` counts; every `curriculum_episodes` such episodes, widen
        the vx range one step if they tracked well."""
        c = self.cfg
        if not c.curriculum:
            return
        if self.judged is not None:
            tracking = tracking[self.judged[ids]]
        self._tracking_sum += float(np.sum(tracking))
        self._episodes += int(np.size(tracking))
        if self._episodes >= c.curriculum_episodes:
            if self._tracking_sum / self._episodes >= c.curriculum_threshold:
                lo, hi = self.vx_range
                self.vx_range = (max(c.vx[0], lo - c.curriculum_step), min(c.vx[1], hi + c.curriculum_step))
            self._tracking_sum, self._episodes = 0.0, 0

    def state_dict(self) -> dict:
        """The curriculum's progress, so that a resumed run goes on with the range it had reached."""
        return {"vx_range": list(self.vx_range), "tracking_sum": self._tracking_sum, "episodes": self._episodes}

    def load_state_dict(self, state: dict) -> None:
        lo, hi = (float(v) for v in state["vx_range"])
        if not (self.cfg.vx[0] <= lo <= hi <= self.cfg.vx[1]):
            raise ConfigError(f"saved curriculum vx range {(lo, hi)} must lie within commands.vx {self.cfg.vx}")
        self.vx_range = (lo, hi)
        self._tracking_sum, self._episodes = float(state["tracking_sum"]), int(state["episodes"])

    def sample(self, k: int) -> np.ndarray:
        c, u = self.cfg, self.rng.uniform
        cmd = np.empty((k, len(COMMAND_NAMES)))
        for col, rng in ((VX, self.vx_range), (VY, c.vy), (YAW, c.yaw_rate), (FREQ, c.gait_frequency),
                         (DURATION, c.stance_duration), (SWING, c.swing_height), (HEIGHT, c.body_height)):
            cmd[:, col] = u(rng[0], rng[1], size=k)
        cmd[:, PHASE:BOUND + 1] = self.gait_table[self.rng.integers(len(self.gait_table), size=k)]
        stand = self.rng.uniform(size=k) < c.stand_fraction
        cmd[stand, VX:YAW + 1] = 0.0
        return cmd

    def fixed(self, k: int, vx, vy=0.0, yaw_rate=0.0) -> np.ndarray:
        """Evaluation commands: the given velocity (numbers or (k,) arrays), the gait at the
        middle of its ranges."""
        c = self.cfg
        cmd = np.empty((k, len(COMMAND_NAMES)))
        cmd[:, VX], cmd[:, VY], cmd[:, YAW] = vx, vy, yaw_rate
        cmd[:, FREQ] = np.mean(c.gait_frequency)
        cmd[:, PHASE:BOUND + 1] = self.gait_table[0]
        cmd[:, DURATION] = np.mean(c.stance_duration)
        cmd[:, SWING] = np.mean(c.swing_height)
        cmd[:, HEIGHT] = np.mean(c.body_height)
        return cmd
