"""Frequency weightings for the dB SPL of paper Sec. IV-A (hardware set-up): Z (flat) and A.

A-weighting follows IEC 61672-1: the analog filter with four zeros at 0 Hz and poles at
f1 = 20.598997 Hz (double), f2 = 107.65265 Hz, f3 = 737.86223 Hz, f4 = 12194.217 Hz
(double), mapped to the sample rate with the bilinear transform and normalised to 0 dB
at 1 kHz. The bilinear transform compresses the top of the band (at 44.1 kHz the
response at 10 kHz reads 1.5 dB below the analog curve); footstep sound lies
mostly well below that. Z-weighting is flat: the signal is returned unchanged.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from scipy import signal

Weighting = Literal["Z", "A"]
WEIGHTINGS: tuple[str, ...] = ("Z", "A")

# IEC 61672-1 A-weighting pole frequencies, Hz.
_F1, _F2, _F3, _F4 = 20.598997, 107.65265, 737.86223, 12194.217
_NORMALISE_HZ = 1000.0


def check_weighting(weighting: str) -> Weighting:
    """`weighting` itself if it is "Z" or "A", else ValueError naming it."""
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting {weighting!r} is not one of {list(WEIGHTINGS)}")
    return weighting  # type: ignore[return-value]


@lru_cache(maxsize=16)
def a_weighting_sos(sample_rate: float) -> np.ndarray:
    """Digital A-weighting filter at `sample_rate` (Hz) as second-order sections, 0 dB at 1 kHz."""
    if not np.isfinite(sample_rate) or sample_rate <= 2 * _NORMALISE_HZ:
        raise ValueError(
            f"sample rate {sample_rate!r} Hz is too low for A-weighting; expected > {2 * _NORMALISE_HZ:g} Hz"
        )
    w = 2 * np.pi * np.array([_F1, _F1, _F2, _F3, _F4, _F4])
    zeros_s, poles_s = np.zeros(4), -w
    z, p, k = signal.bilinear_zpk(zeros_s, poles_s, 1.0, sample_rate)
    sos = signal.zpk2sos(z, p, k)
    _, h = signal.sosfreqz(sos, worN=[_NORMALISE_HZ], fs=sample_rate)
    sos[0, :3] /= np.abs(h[0])
    return sos


def apply_weighting(x: np.ndarray, sample_rate: float, weighting: Weighting) -> np.ndarray:
    """The pressure signal `x` (Pa) filtered by `weighting` ("Z" flat, "A" IEC 61672)."""
    if check_weighting(weighting) == "Z":
        return x
    return signal.sosfilt(a_weighting_sos(float(sample_rate)), x)
