"""Domain randomization for sim-to-real transfer (paper Sec. IV-D deployment; SPEC Sec. 3).

Per-environment physics drawn at every reset, pushes at intervals, and action latency.
Ranges follow the framework the paper builds on where it gives them (SPEC Sec. 7), with
friction narrowed for CPU training; all are documented in docs/environment.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quietpaw.validate import at_least, in_range, integer, low_high, positive, require


@dataclass
class RandomizationConfig:
    """Ranges (low, high), drawn uniformly per environment.

    Ground contact (friction, restitution) and payload are drawn once per environment
    when the batch is built (changing masses needs mj_setConst, too slow to do at every
    reset); motor strength, PD factors, gravity and latency are drawn at every reset.

    enabled: master switch (evaluation turns it off).
    friction: foot sliding friction.  restitution: 0 (dead) .. 0.4 (bouncy).
    payload_kg: mass added to the trunk.  motor_strength, kp_factor, kd_factor: multipliers.
    gravity_offset: added to each gravity component (m/s^2).
    push_interval_s / push_velocity: every push_interval_s the trunk gets a random
        horizontal velocity kick of up to push_velocity (m/s).
    latency_substeps: the first k (drawn from 0..latency_substeps) physics substeps of
        each policy step still track the previous targets (k * 5 ms of delay).
    elliptic_cone_share: share of the environments (drawn once, in [0, 1]) that simulate their
        contacts with the elliptic friction cone of the full model (scene.xml) instead of
        scene_mjx's pyramidal one. The cone is the largest difference between the two models for a
        quiet gait (docs/experiments/2026-12-17-friction-cone.md); 0 keeps every environment pyramidal.
    """

    enabled: bool = True
    friction: tuple[float, float] = (0.5, 1.25)
    restitution: tuple[float, float] = (0.0, 0.4)
    payload_kg: tuple[float, float] = (-1.0, 3.0)
    motor_strength: tuple[float, float] = (0.9, 1.1)
    kp_factor: tuple[float, float] = (0.9, 1.1)
    kd_factor: tuple[float, float] = (0.9, 1.1)
    gravity_offset: tuple[float, float] = (-1.0, 1.0)
    push_interval_s: float = 15.0
    push_velocity: float = 0.5
    latency_substeps: int = 1
    elliptic_cone_share: float = 0.0

    def __post_init__(self) -> None:
        for name in ("friction", "restitution", "payload_kg", "motor_strength", "kp_factor", "kd_factor",
                     "gravity_offset"):
            low_high(f"randomization.{name}", getattr(self, name))
        require(self.friction[0] > 0, "randomization.friction", self.friction, "a range > 0")
        require(0 <= self.restitution[0] and self.restitution[1] < 1, "randomization.restitution", self.restitution,
                "a range within [0, 1)")
        integer("randomization.latency_substeps", self.latency_substeps)
        positive("randomization.push_interval_s", self.push_interval_s, "a time > 0 s")
        at_least("randomization.push_velocity", self.push_velocity, 0.0, "a speed >= 0 m/s")
        in_range("randomization.elliptic_cone_share", self.elliptic_cone_share, 0.0, 1.0)


def sample_static(cfg: RandomizationConfig, k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Engine parameters drawn once per environment (see Engine.randomize)."""
    u = rng.uniform
    static: dict[str, np.ndarray] = {
        "friction": u(*cfg.friction, size=k),
        "restitution": u(*cfg.restitution, size=k),
        "payload": u(*cfg.payload_kg, size=k),
    }
    if cfg.elliptic_cone_share > 0:  # drawn only when used, so runs without it draw as before
        static["elliptic_cone"] = rng.random(k) < cfg.elliptic_cone_share
    return static


def sample_reset(cfg: RandomizationConfig, k: int, rng: np.random.Generator, decimation: int) -> dict[str, np.ndarray]:
    """Engine parameters and action latency (substeps) drawn at each reset."""
    u = rng.uniform
    g = np.array([0.0, 0.0, -9.81]) + u(*cfg.gravity_offset, size=(k, 3))
    return {
        "motor_strength": u(*cfg.motor_strength, size=k),
        "kp_factor": u(*cfg.kp_factor, size=k),
        "kd_factor": u(*cfg.kd_factor, size=k),
        "gravity": g,
        "latency": rng.integers(0, min(cfg.latency_substeps, decimation) + 1, size=k),
    }
