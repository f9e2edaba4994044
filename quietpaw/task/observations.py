"""Observations of the actor and the privileged critic (paper Sec. IV-A; SPEC Sec. 3).

Observations are raw SI quantities; the learner's running normalizer scales them, so an
exported policy takes exactly what a robot measures. Actor terms, in order:
projected_gravity (3), base_ang_vel (3, rad/s, body), command (10, `COMMAND_NAMES`),
joint_pos (NUM_JOINTS, rad, q - default), joint_vel (NUM_JOINTS, rad/s), last_action
(NUM_JOINTS, raw network output), gait_clock (NUM_FEET, sin 2 pi phase_i). The critic adds
base_lin_vel (3, m/s, body), foot_force (NUM_FEET, N), friction (1), payload (1, kg) and
base_height (1, m above ground).
Epsilon is appended by the learner's conditioning, not here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quietpaw.robots.go2 import NUM_FEET, NUM_JOINTS
from quietpaw.task.commands import COMMAND_NAMES
from quietpaw.validate import at_least

ACTOR_TERMS = (("projected_gravity", 3), ("base_ang_vel", 3), ("command", len(COMMAND_NAMES)),
               ("joint_pos", NUM_JOINTS), ("joint_vel", NUM_JOINTS), ("last_action", NUM_JOINTS),
               ("gait_clock", NUM_FEET))
PRIVILEGED_TERMS = (("base_lin_vel", 3), ("foot_force", NUM_FEET), ("friction", 1), ("payload", 1),
                    ("base_height", 1))


@dataclass
class ObservationConfig:
    """Observation noise (uniform, +- the value, in the term's units), training only.

    Set `noise` False to switch it off (evaluation always does).
    """

    noise: bool = True
    projected_gravity: float = 0.05
    base_ang_vel: float = 0.2
    joint_pos: float = 0.01
    joint_vel: float = 1.5

    def __post_init__(self) -> None:
        for name in ("projected_gravity", "base_ang_vel", "joint_pos", "joint_vel"):
            at_least(f"observation.{name}", getattr(self, name), 0.0, "a noise scale >= 0")


def layout_slices(terms) -> dict[str, slice]:
    """Name -> slice of each term in the concatenated vector."""
    out, start = {}, 0
    for name, size in terms:
        out[name] = slice(start, start + size)
        start += size
    return out


def build(terms, values: dict[str, np.ndarray], noise: dict[str, float] | None = None,
          rng: np.random.Generator | None = None) -> np.ndarray:
    """Concatenate `values` in the order of `terms`, adding uniform noise where given."""
    parts = []
    for name, _size in terms:
        v = values[name]
        if v.ndim == 1:
            v = v[:, None]
        if noise and noise.get(name):
            v = v + rng.uniform(-noise[name], noise[name], size=v.shape)
        parts.append(v)
    return np.concatenate(parts, axis=1)
