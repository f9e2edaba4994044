"""Gait-reward curriculum (paper Sec. IV-A): gait rewards on, then a sigmoid decay towards quiet walking."""

from __future__ import annotations

import math

from quietpaw.learn.config import CurriculumConfig


def gait_reward_scale(cfg: CurriculumConfig, iteration: int, iterations: int) -> float:
    """Multiplier in [final_scale, 1] of the gait reward terms at `iteration` of a run of `iterations`.

    1 - sigmoid((k - c) / w), c = centre_fraction * iterations, w = width_fraction * iterations,
    rescaled to end at `final_scale`; the centre moves with the run length (2k of the paper's 10k).
    """
    centre = cfg.centre_fraction * iterations
    width = max(cfg.width_fraction * iterations, 1e-9)
    z = (iteration - centre) / width
    decay = 1.0 / (1.0 + math.exp(z)) if z < 700 else 0.0
    return cfg.final_scale + (1.0 - cfg.final_scale) * decay
