"""Gait clock and desired foot contacts (the gait-conditioned framework the paper builds on,
Sec. IV-A; reward terms of SPEC Sec. 7).

Each foot's phase in [0, 1) advances at the commanded gait frequency f:
    phase_i = (t * f + offset_i) mod 1,
with the per-foot offsets of the commanded gait (FL, FR, RL, RR):
    offsets = (p + o + b, o, b, p)   for gait phase p, offset o and bound b,
so trot (p, o, b) = (0.5, 0, 0), pace (0, 0, 0.5), bound (0, 0.5, 0), pronk (0, 0, 0).
A foot is meant to be in stance for phase < duration and in swing after; the desired
contact state is that indicator smoothed with normal CDFs of width kappa.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

GAITS = {
    "trot": (0.5, 0.0, 0.0),
    "pace": (0.0, 0.0, 0.5),
    "bound": (0.0, 0.5, 0.0),
    "pronk": (0.0, 0.0, 0.0),
}


def foot_offsets(phase: np.ndarray, offset: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Per-foot phase offsets (N, 4) from the gait command's phase, offset and bound (N,)."""
    return np.stack([phase + offset + bound, offset, bound, phase], axis=-1) % 1.0


def foot_phases(clock: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """phase_i = (clock + offset_i) mod 1, with clock = t * f accumulated per env (N,)."""
    return (clock[:, None] + offsets) % 1.0


def clock_observation(phases: np.ndarray) -> np.ndarray:
    """The policy's gait clock input: sin(2 pi phase_i), (N, 4)."""
    return np.sin(2.0 * np.pi * phases)


def desired_contact(phases: np.ndarray, duration: np.ndarray, kappa: float) -> np.ndarray:
    """Smoothed stance indicator in [0, 1] (N, 4): ~1 for phase < duration, ~0 after.

    The phase is stretched so stance covers [0, 0.5) and swing [0.5, 1); the indicator is
    Phi(x / kappa) * (1 - Phi((x - 0.5) / kappa)) plus its copy one period later, so it
    is smooth across the wrap at phase 1.
    """
    d = duration[:, None]
    x = np.where(phases < d, 0.5 * phases / d, 0.5 + 0.5 * (phases - d) / (1.0 - d))
    return ndtr(x / kappa) * (1 - ndtr((x - 0.5) / kappa)) + ndtr((x - 1) / kappa) * (1 - ndtr((x - 1.5) / kappa))


def swing_progress(phases: np.ndarray, duration: np.ndarray) -> np.ndarray:
    """0 at lift-off and touchdown, 1 at mid-swing; 0 throughout stance (N, 4)."""
    d = duration[:, None]
    s = np.clip((phases - d) / (1.0 - d), 0.0, 1.0)
    return 1.0 - np.abs(1.0 - 2.0 * s)
