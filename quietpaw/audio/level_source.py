"""Footstep level over a sliding window, as the noise governor reads it (SPEC Sec. 5; paper Sec. IV-D): the
level-source interface and the simulated microphone's implementation.

A level source answers, every control period, one question: the A-weighted equivalent level
L_Aeq of the robot's footsteps over the last `window_s` seconds at the microphone, in dB, with the
background removed (the robot cannot quiet the room). It reads `-inf` when the window holds nothing
above the background, and None until a whole window has been heard since the last `restart`
(a part-window would read the start's drop or silence). Two implementations:

- `SimulatedMic` (here): the pulses of `quietpaw.audio.synth` from the contact quantities a
  simulation logs every policy step; footsteps only, so nothing needs subtracting;
- `quietpaw.audio.live_mic.LiveMic`: a calibrated microphone on the robot's host (or a WAV played
  through the same path), its background measured at the start and subtracted.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

import numpy as np

from quietpaw.audio.spl import level_db
from quietpaw.audio.synth import ContactLog, MicConfig, Surface, get_surface, pulse_energies
from quietpaw.validate import in_range


class LevelSource(Protocol):
    """What the governor's loop reads (see the module docstring)."""

    window_s: float

    def restart(self, t: float) -> None:
        """Forget what was heard before time `t` (s)."""

    def level_db(self, t: float) -> float | None:
        """Footstep L_Aeq over [t - window_s, t], dB; -inf: nothing above the background; None: not a whole
        window since `restart`."""


def check_window(window_s: float) -> float:
    """`window_s` if it is a usable level window (s), else ConfigError naming it."""
    in_range("level window", window_s, 0.1, 30.0, "a window of 0.1 to 30 s", unit="s")
    return float(window_s)


class SimulatedMic:
    """The simulated microphone as a level source: fed one policy step of contact quantities at a time."""

    def __init__(self, window_s: float = 1.0, surface: Surface | str = "hard", mic: MicConfig = MicConfig()) -> None:
        self.window_s = check_window(window_s)
        self.surface, self.mic = get_surface(surface), mic
        self._pulses: deque[tuple[float, float]] = deque()  # (time s, A-weighted exposure Pa^2 s)
        self._since = 0.0

    def restart(self, t: float) -> None:
        self._pulses.clear()
        self._since = t

    def hear(self, t0: float, dt: float, arrays: dict[str, np.ndarray]) -> None:
        """One policy step's ContactLog fields (substeps first, no env axis) from time `t0` (s), substep `dt` (s)."""
        if t0 < self._since - 1e-9:
            return
        times, energy = pulse_energies(ContactLog(dt, **arrays), self.surface, self.mic)
        order = np.argsort(times)
        self._pulses.extend(zip((t0 + times[order]).tolist(), energy[order].tolist()))

    def level_db(self, t: float) -> float | None:
        if t - self._since < self.window_s - 1e-9:
            return None
        start = t - self.window_s
        while self._pulses and self._pulses[0][0] < start:
            self._pulses.popleft()
        exposure = sum(e for time_s, e in self._pulses if time_s <= t)
        return level_db(exposure / self.window_s) if exposure > 0 else -math.inf
