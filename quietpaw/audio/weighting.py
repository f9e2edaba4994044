"""Frequency weightings for the dB SPL of paper Sec. IV-A (hardware set-up): Z (flat) and A.

A-weighting follows IEC 61672-1: the analog filter with four zeros at 0 Hz and poles at
f1 = 20.598997 Hz (double), f2 = 107.65265 Hz, f3 = 737.86223 Hz, f4 = 12194.217 Hz
(double), normalised to 0 dB at 1 kHz (`a_weighting_db` evaluates it).

Digital design (`a_weighting_sos`), three second-order sections at the signal's own rate:

- the zeros at 0 Hz and the poles f1, f1, f2, f3 go through the bilinear transform (two
  sections). These poles sit far below Nyquist, so the transform's frequency warping
  costs little (0.008 dB at most at 44.1 kHz, 0.06 dB at 16 kHz; the fit below takes
  up what is left).
- the double pole f4 is where the bilinear transform fails: it maps the analog curve's
  infinity onto Nyquist, so the top octave is squeezed (bare bilinear at 44.1 kHz:
  -1.50 dB at 10 kHz, -8.5 dB at 16 kHz). It is replaced by one biquad fitted to the
  magnitude the analog filter still needs on top of the two bilinear sections: a double
  pole at exp(-2 pi f4 / fs) (matched z) with a least-squares numerator (linear in
  |B|^2, then a spectral factor), refined by a nonlinear least-squares fit of poles and
  zeros in dB, weighted on 50 Hz .. min(21 kHz, 0.93 Nyquist). Poles and zeros are kept
  inside the unit circle (a stable, minimum-phase, causal filter) and the whole cascade
  is normalised to 0 dB at 1 kHz. The fit runs once per sample rate (a few tens of ms,
  cached) and filtering costs what the bare bilinear filter cost: three sections.

Measured deviation from the nominal curve, dB, sine at these exact frequencies through
`apply_weighting` (`python -m quietpaw.audio.weighting` prints it with the bare bilinear
design beside):

    fs        1 kHz   4 kHz   8 kHz   10 kHz  12.5 kHz  16 kHz
    44.1 kHz  +0.00   -0.03   -0.01   +0.02   +0.03     -0.03
    48 kHz    +0.00   -0.00   -0.01   +0.01   +0.02     -0.02

Guarantee, at every sample rate above 2 kHz: within `A_WEIGHTING_ACCURACY_DB` (0.15 dB)
of the nominal curve from 10 Hz up to `a_weighting_band_hz(fs)` = min(20 kHz,
0.9 x Nyquist), so inside the IEC 61672-1:2013 class 1 acceptance limits
(`IEC61672_CLASS1_LIMITS_DB`) at every nominal frequency in that band: to 19.8 kHz at
44.1 kHz (its 20 kHz point, 19953 Hz, is just past it and still inside class 1), to
20 kHz at 48 kHz, to 7.2 kHz at 16 kHz. Checked on 315 rates from 2 kHz to 384 kHz: at
most 0.10 dB off in that band; above it, up to Nyquist, not guaranteed (-0.3 .. +1.4 dB
off when measured). Z-weighting is flat: the signal is returned unchanged.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy import optimize, signal

Weighting = Literal["Z", "A"]
WEIGHTINGS: tuple[str, ...] = ("Z", "A")

# IEC 61672-1 A-weighting pole frequencies, Hz.
_F1, _F2, _F3, _F4 = 20.598997, 107.65265, 737.86223, 12194.217
_NORMALISE_HZ = 1000.0

# Accuracy promised between 10 Hz and a_weighting_band_hz(fs), dB (the designs reach
# 0.10 dB at most there, checked on 315 sample rates from 2 kHz to 384 kHz).
A_WEIGHTING_ACCURACY_DB = 0.15
_BAND_TOP_HZ = 20000.0
_BAND_NYQUIST_FRACTION = 0.9
# The fit weighs errors fully up to min(_FIT_TOP_HZ, _FIT_NYQUIST_FRACTION x Nyquist), a
# tenth above: a little past the guaranteed band so that its top edge is not the worst.
_FIT_TOP_HZ = 21000.0
_FIT_NYQUIST_FRACTION = 0.93

_INF = math.inf
# IEC 61672-1:2013 (Electroacoustics - Sound level meters - Part 1: Specifications),
# Table 3 "Frequency weightings and acceptance limits": class 1 acceptance limits on
# the deviation of the A (C, Z) weighting from its design goal, dB, at the nominal
# one-third-octave frequencies. Rows: (nominal Hz, upper limit, lower limit); a lower
# limit of -inf means only the upper one applies. (IEC 61672-1:2002 Table 2 had wider
# "tolerance limits", e.g. +-1.1 dB at 1 kHz and +3.5/-17 dB at 16 kHz.)
IEC61672_CLASS1_LIMITS_DB: tuple[tuple[float, float, float], ...] = (
    (10.0, 3.0, -_INF),
    (12.5, 2.5, -_INF),
    (16.0, 2.0, -4.0),
    (20.0, 2.0, -2.0),
    (25.0, 2.0, -1.5),
    (31.5, 1.5, -1.5),
    (40.0, 1.0, -1.0),
    (50.0, 1.0, -1.0),
    (63.0, 1.0, -1.0),
    (80.0, 1.0, -1.0),
    (100.0, 1.0, -1.0),
    (125.0, 1.0, -1.0),
    (160.0, 1.0, -1.0),
    (200.0, 1.0, -1.0),
    (250.0, 1.0, -1.0),
    (315.0, 1.0, -1.0),
    (400.0, 1.0, -1.0),
    (500.0, 1.0, -1.0),
    (630.0, 1.0, -1.0),
    (800.0, 1.0, -1.0),
    (1000.0, 0.7, -0.7),
    (1250.0, 1.0, -1.0),
    (1600.0, 1.0, -1.0),
    (2000.0, 1.0, -1.0),
    (2500.0, 1.0, -1.0),
    (3150.0, 1.0, -1.0),
    (4000.0, 1.0, -1.0),
    (5000.0, 1.5, -1.5),
    (6300.0, 1.5, -2.0),
    (8000.0, 1.5, -2.5),
    (10000.0, 2.0, -3.0),
    (12500.0, 2.0, -5.0),
    (16000.0, 2.5, -16.0),
    (20000.0, 3.0, -_INF),
)
NOMINAL_FREQUENCIES_HZ: tuple[float, ...] = tuple(row[0] for row in IEC61672_CLASS1_LIMITS_DB)


def check_weighting(weighting: str) -> Weighting:
    """`weighting` itself if it is "Z" or "A", else ValueError naming it."""
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting {weighting!r} is not one of {list(WEIGHTINGS)}")
    return weighting  # type: ignore[return-value]


def _analog_magnitude(freq_hz: float | np.ndarray) -> np.ndarray:
    f2 = np.asarray(freq_hz, dtype=float) ** 2
    return _F4**2 * f2**2 / ((f2 + _F1**2) * np.sqrt((f2 + _F2**2) * (f2 + _F3**2)) * (f2 + _F4**2))


def a_weighting_db(freq_hz: float | np.ndarray) -> np.ndarray:
    """IEC 61672-1 nominal A-weighting at `freq_hz` (Hz), dB: the analog formula, 0 dB at 1 kHz.

    (The standard subtracts a rounded A1000 = -2.000 dB; normalising at 1 kHz exactly, as
    the filter is, differs from it by 0.0003 dB.) 0 Hz gives -inf.
    """
    with np.errstate(divide="ignore"):
        return 20 * np.log10(_analog_magnitude(freq_hz) / _analog_magnitude(_NORMALISE_HZ))


def exact_frequency_hz(nominal_hz: float | np.ndarray) -> np.ndarray:
    """The base-10 one-third-octave frequency 1000 * 10**(n/10) Hz behind a nominal one.

    IEC 61672-1 computes the design goals of Table 3 at these (16 kHz nominal is 15849 Hz).
    """
    n = np.round(10 * np.log10(np.asarray(nominal_hz, dtype=float) / 1000.0))
    return 1000.0 * 10 ** (n / 10)


def class1_limits_db(nominal_hz: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(upper, lower) IEC 61672-1:2013 class 1 acceptance limits at nominal frequencies, dB.

    `nominal_hz` must hold frequencies of `NOMINAL_FREQUENCIES_HZ` (10 Hz .. 20 kHz), else
    ValueError naming the first that is not.
    """
    table = {f: (up, low) for f, up, low in IEC61672_CLASS1_LIMITS_DB}
    freqs = np.atleast_1d(np.asarray(nominal_hz, dtype=float))
    for f in freqs:
        if float(f) not in table:
            raise ValueError(f"{float(f)!r} Hz is not a nominal frequency of IEC 61672-1 Table 3")
    upper = np.array([table[float(f)][0] for f in freqs]).reshape(np.shape(nominal_hz))
    lower = np.array([table[float(f)][1] for f in freqs]).reshape(np.shape(nominal_hz))
    return upper, lower


def _check_sample_rate(sample_rate: float) -> float:
    if not np.isfinite(sample_rate) or sample_rate <= 2 * _NORMALISE_HZ:
        raise ValueError(
            f"sample rate {sample_rate!r} Hz is too low for A-weighting; expected > {2 * _NORMALISE_HZ:g} Hz"
        )
    return float(sample_rate)


def a_weighting_band_hz(sample_rate: float) -> float:
    """Highest frequency (Hz) up to which `a_weighting_sos(sample_rate)` is guaranteed within
    `A_WEIGHTING_ACCURACY_DB` of the nominal curve: min(20 kHz, 0.9 x Nyquist)."""
    return min(_BAND_TOP_HZ, _BAND_NYQUIST_FRACTION * _check_sample_rate(sample_rate) / 2)


def _bilinear_low_sos(fs: float) -> np.ndarray:
    """Zeros at 0 Hz and poles f1, f1, f2, f3 through the bilinear transform: two sections."""
    z, p, k = signal.bilinear_zpk(np.zeros(4), -2 * np.pi * np.array([_F1, _F1, _F2, _F3]), 1.0, fs)
    return signal.zpk2sos(z, p, k)


def _db(b: np.ndarray, a: np.ndarray, zinv: np.ndarray) -> np.ndarray:
    """Magnitude of b(z)/a(z) in dB on the unit-circle points `zinv` = exp(-jw)."""
    return 20 * np.log10(np.abs(np.polyval(b[::-1], zinv) / np.polyval(a[::-1], zinv)))


def _inside_unit_circle(coeffs: np.ndarray) -> np.ndarray:
    """A quadratic in z^-1 with the same magnitude shape and its roots reflected inside |z| = 1."""
    roots = np.roots(coeffs)
    roots = np.where(np.abs(roots) > 1, 1 / np.conj(roots), roots)
    monic = np.real(np.poly(roots))
    return np.pad(monic, (0, 3 - monic.size))  # a root lost with a zero leading coefficient sits at 0


def _high_section(fs: float, low_sos: np.ndarray) -> np.ndarray:
    """The biquad [b0, b1, b2, 1, a1, a2] standing in for the double pole f4 (see module doc)."""
    nyquist = fs / 2
    f = np.geomspace(50.0, 0.98 * nyquist, 300)
    w = 2 * np.pi * f / fs
    zinv = np.exp(-1j * w)
    _, h_low = signal.sosfreqz(low_sos, worN=f, fs=fs)
    target = _analog_magnitude(f) / np.abs(h_low)  # what the section must add, up to a constant
    weight = np.where(f <= min(_FIT_TOP_HZ, _FIT_NYQUIST_FRACTION * nyquist), 1.0, 0.1)

    # 1. Matched-z double pole; numerator by linear least squares on |B|^2, a cosine series
    #    n0 + n1 cos w + n2 cos 2w (relative error), then its minimum-phase spectral factor.
    pole = math.exp(-2 * np.pi * _F4 / fs)
    a = np.array([1.0, -2 * pole, pole**2])
    want = (target * np.abs(np.polyval(a[::-1], zinv))) ** 2
    basis = np.cos(np.outer(w, np.arange(3)))
    rows = np.sqrt(weight) / want
    n, *_ = np.linalg.lstsq(basis * rows[:, None], want * rows, rcond=None)
    laurent = np.array([n[2] / 2, n[1] / 2, n[0], n[1] / 2, n[2] / 2])
    roots = np.roots(laurent)
    b = np.real(np.poly(roots[np.argsort(np.abs(roots))][:2]))
    linear = np.r_[b, a]

    # 2. Nonlinear least squares on the dB error (gain left free: normalised at 1 kHz later).
    target_db = 20 * np.log10(target)

    def residual(x: np.ndarray) -> np.ndarray:
        err = _db(x[:3], np.r_[1.0, x[3:]], zinv) - target_db
        return weight * (err - np.average(err, weights=weight))

    def worst(section: np.ndarray) -> float:
        return float(np.max(np.abs(residual(np.r_[section[:3], section[4:]]))))

    try:
        x = optimize.least_squares(residual, np.r_[b, a[1:]], method="lm").x
        refined = np.r_[_inside_unit_circle(x[:3]), _inside_unit_circle(np.r_[1.0, x[3:]])]  # monic: a0 = 1
        stable = np.all(np.isfinite(refined)) and np.all(np.abs(np.roots(refined[3:])) < 1)
        if stable and worst(refined) <= worst(linear):  # keep the refinement only if it helps
            return refined
    except (ValueError, np.linalg.LinAlgError):
        pass
    return linear


@lru_cache(maxsize=16)
def a_weighting_sos(sample_rate: float) -> np.ndarray:
    """Digital A-weighting filter at `sample_rate` (Hz) as three second-order sections, 0 dB at 1 kHz.

    Bilinear transform for the low poles, a magnitude-fitted biquad for the 12.2 kHz double
    pole (module doc); ValueError naming the rate if it is not above 2 kHz. Don't modify the
    returned array: it is cached.
    """
    fs = _check_sample_rate(sample_rate)
    low = _bilinear_low_sos(fs)
    sos = np.vstack([low, _high_section(fs, low)])
    _, h = signal.sosfreqz(sos, worN=[_NORMALISE_HZ], fs=fs)
    sos[0, :3] /= np.abs(h[0])
    return sos


def apply_weighting(x: np.ndarray, sample_rate: float, weighting: Weighting) -> np.ndarray:
    """The pressure signal `x` (Pa) filtered by `weighting` ("Z" flat, "A" IEC 61672).

    Same length as `x` (last axis) and causal, like an analog meter's filter.
    """
    if check_weighting(weighting) == "Z":
        return x
    return signal.sosfilt(a_weighting_sos(float(sample_rate)), x)


def _bare_bilinear_sos(sample_rate: float) -> np.ndarray:
    """The earlier design, kept for comparison: all poles and zeros through the bilinear transform."""
    w = 2 * np.pi * np.array([_F1, _F1, _F2, _F3, _F4, _F4])
    z, p, k = signal.bilinear_zpk(np.zeros(4), -w, 1.0, sample_rate)
    sos = signal.zpk2sos(z, p, k)
    _, h = signal.sosfreqz(sos, worN=[_NORMALISE_HZ], fs=sample_rate)
    sos[0, :3] /= np.abs(h[0])
    return sos


def _sine_deviation_db(sos: np.ndarray, freq_hz: float, sample_rate: float) -> float:
    """Gain of `sos` on a 0.5 s sine (RMS after 0.2 s) minus the nominal A-weighting, dB."""
    t = np.arange(round(0.5 * sample_rate)) / sample_rate
    x = np.sin(2 * np.pi * freq_hz * t)
    steady = slice(round(0.2 * sample_rate), None)
    y = signal.sosfilt(sos, x)[steady]
    return 10 * math.log10(np.mean(y**2) / np.mean(x[steady] ** 2)) - float(a_weighting_db(freq_hz))


def _main() -> None:
    """Print the deviation table of the module doc, with the bare bilinear design beside."""
    freqs = (1000.0, 4000.0, 8000.0, 10000.0, 12500.0, 16000.0)
    print("deviation from nominal A-weighting, dB (sine RMS through the filter)")
    print(f"{'design':<14}{'fs':>9}" + "".join(f"{f / 1000:>9g}k" for f in freqs))
    for fs in (44100.0, 48000.0):
        for name, sos in (("fitted", a_weighting_sos(fs)), ("bare bilinear", _bare_bilinear_sos(fs))):
            print(f"{name:<14}{fs:>9g}" + "".join(f"{_sine_deviation_db(sos, f, fs):>+10.2f}" for f in freqs))


if __name__ == "__main__":
    _main()
