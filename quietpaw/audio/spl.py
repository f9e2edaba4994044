"""dB SPL of paper Sec. IV-A (hardware set-up): L = 20 log10(RMS / 20 uPa), background power removed.

Pipeline for a recording, all in pascals after calibration:
  1. p = gain * (x - mean(x)), x the file's samples (full scale = 1), the DC offset of
     the recorder removed; gain from a reference tone or a stated gain in dB.
  2. optional frequency weighting (Z flat, A per IEC 61672).
  3. mean-square pressures of the recording and of the background (ambient) noise;
     the background's is subtracted before the log (energetic subtraction):
         L = 10 log10((<p_rec^2> - <p_bg^2>) / p_ref^2),  p_ref = 20e-6 Pa,
     which equals 20 log10(RMS / p_ref) of the locomotion noise alone.
  4. the same per non-overlapping window gives the timeline of levels over time.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quietpaw.audio.weighting import Weighting, apply_weighting, check_weighting
from quietpaw.config import to_dict
from quietpaw.validate import at_least, one_of, positive

P_REF_PA = 20e-6  # reference pressure of dB SPL, Pa
CLIP_LEVEL = 0.999  # |sample| at or above this fraction of full scale counts as clipped
UNCALIBRATED = "uncalibrated (full scale = 1 Pa)"


@dataclass(frozen=True)
class SplConfig:
    """How a recording is turned into levels."""

    window_s: float = 0.1  # timeline window length, s (non-overlapping windows)
    weighting: Weighting = "Z"  # "Z" flat or "A" (IEC 61672)
    min_margin_db: float = 3.0  # warn when the recording is less than this above its background, dB

    def __post_init__(self) -> None:
        positive("window_s", self.window_s, "a positive number of seconds", unit="s")
        one_of("weighting", self.weighting, ("Z", "A"))
        at_least("min_margin_db", self.min_margin_db, 0.0, "a number >= 0 dB", unit="dB")


@dataclass(frozen=True)
class Audio:
    """One channel of sound in file units (full scale = 1) at `sample_rate_hz`."""

    samples: np.ndarray  # (n,) float
    sample_rate_hz: float  # Hz
    source: str  # where it came from (file name or a description)

    def __post_init__(self) -> None:
        samples = np.asarray(self.samples, dtype=np.float64)
        if samples.ndim != 1 or samples.size == 0:
            raise ValueError(f"{self.source}: expected a non-empty 1-D signal, got shape {samples.shape}")
        if not np.all(np.isfinite(samples)):
            raise ValueError(f"{self.source}: contains NaN or infinite samples")
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"{self.source}: sample rate {self.sample_rate_hz!r} Hz, expected > 0")
        object.__setattr__(self, "samples", samples)

    @property
    def duration_s(self) -> float:
        return self.samples.size / self.sample_rate_hz

    @property
    def clipped_fraction(self) -> float:
        """Fraction of samples at or near full scale (|x| >= CLIP_LEVEL)."""
        return float(np.mean(np.abs(self.samples) >= CLIP_LEVEL))

    def is_silent(self) -> bool:
        """True when every sample has the same value (no sound at all)."""
        return bool(np.ptp(self.samples) == 0.0)


@dataclass(frozen=True)
class Calibration:
    """Pascals per unit of file sample: p = gain * x."""

    gain: float = 1.0  # Pa per full-scale unit
    description: str = UNCALIBRATED
    sample_rate_hz: float | None = None  # rate of the reference tone it was taken from, Hz

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and self.gain > 0):
            raise ValueError(f"calibration gain {self.gain!r} Pa per full scale, expected a positive number")

    @property
    def gain_db(self) -> float:
        """The gain in dB: pascals = samples * 10**(gain_db / 20)."""
        return 20.0 * math.log10(self.gain)

    @classmethod
    def from_gain_db(cls, gain_db: float) -> Calibration:
        """pascals = samples * 10**(gain_db / 20)."""
        if not math.isfinite(gain_db):
            raise ValueError(f"gain {gain_db!r} dB, expected a finite number")
        return cls(10.0 ** (gain_db / 20.0), f"gain {gain_db:+.2f} dB")

    @classmethod
    def from_tone(cls, tone: Audio, tone_db: float = 94.0) -> Calibration:
        """Gain from a reference-tone recording of known level: tone_Pa_rms / tone_rms_in_file.

        A 94 dB calibrator gives 1 Pa RMS. The tone's RMS is taken unweighted after
        removing its DC offset (calibrators play 1 kHz, where A-weighting is 0 dB).
        """
        if not (math.isfinite(tone_db) and 0 < tone_db < 200):
            raise ValueError(f"tone level {tone_db!r} dB SPL, expected a number in (0, 200)")
        if tone.is_silent():
            raise ValueError(f"calibration tone {tone.source} is silent (all samples equal)")
        if tone.clipped_fraction > 0:
            raise ValueError(
                f"calibration tone {tone.source} is clipped ({tone.clipped_fraction:.2%} of samples at "
                "full scale): record it at a lower input gain"
            )
        tone_pa_rms = P_REF_PA * 10.0 ** (tone_db / 20.0)
        x = tone.samples - tone.samples.mean()
        gain = tone_pa_rms / math.sqrt(float(np.mean(x**2)))
        text = f"reference tone {tone.source} = {tone_db:g} dB SPL (gain {20 * math.log10(gain):+.2f} dB)"
        return cls(gain, text, tone.sample_rate_hz)


@dataclass
class SplReport:
    """Levels of one recording; `None` where a level does not exist (see `message`)."""

    source: str
    sample_rate_hz: float
    duration_s: float
    weighting: str
    calibration: str
    calibration_gain_db: float
    background: str | None  # where the background came from; None: nothing subtracted
    spl_db: float | None  # background-subtracted level, dB SPL
    spl_db_raw: float  # level of the recording as is, dB SPL
    background_db: float | None
    window_s: float
    timeline: list[tuple[float, float | None]]  # [window centre s, background-subtracted dB]
    timeline_raw: list[tuple[float, float | None]]  # [window centre s, dB as recorded]
    clipped_fraction: float
    message: str | None = None  # why spl_db is None
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return to_dict(self)


def load_audio(path: str | os.PathLike, channel: int | None = None) -> Audio:
    """Read a WAV/FLAC (anything libsndfile reads) as one channel in file units.

    A mono file is used as it is; a multi-channel file needs `channel` (0-based).
    """
    import soundfile

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"audio file {path} does not exist")
    try:
        data, rate = soundfile.read(str(path), dtype="float64", always_2d=True)
    except (soundfile.SoundFileError, RuntimeError, TypeError) as exc:
        raise ValueError(f"cannot read audio file {path}: {exc}") from None
    if data.shape[0] == 0:
        raise ValueError(f"audio file {path} contains no samples")
    n_channels = data.shape[1]
    if n_channels > 1 and channel is None:
        raise ValueError(f"audio file {path} has {n_channels} channels; choose one of 0..{n_channels - 1}")
    if channel is not None and n_channels > 1 and not 0 <= channel < n_channels:
        raise ValueError(f"channel {channel} is not in audio file {path}, which has channels 0..{n_channels - 1}")
    column = 0 if n_channels == 1 else channel
    return Audio(data[:, column], float(rate), path.name)


def parse_segment(text: str) -> tuple[float, float]:
    """"START:END" in seconds -> (start, end), with 0 <= start < end."""
    parts = text.split(":")
    try:
        start, end = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"segment {text!r}: expected START:END in seconds, e.g. 0:1.5") from None
    if not (math.isfinite(start) and math.isfinite(end) and 0 <= start < end):
        raise ValueError(f"segment {text!r}: expected START:END with 0 <= START < END seconds")
    return start, end


def level_db(mean_square_pa2: float) -> float:
    """10 log10(<p^2> / p_ref^2) = 20 log10(RMS / 20 uPa); defined for positive <p^2> only."""
    if not mean_square_pa2 > 0:
        raise ValueError(f"a level needs a positive mean-square pressure, got {mean_square_pa2!r} Pa^2")
    return 10.0 * math.log10(mean_square_pa2 / P_REF_PA**2)


def pressure(audio: Audio, calibration: Calibration, weighting: Weighting) -> np.ndarray:
    """Calibrated, DC-free, weighted pressure signal of `audio`, Pa."""
    pa = calibration.gain * (audio.samples - audio.samples.mean())
    return apply_weighting(pa, audio.sample_rate_hz, weighting)


def measure_spl(
    recording: Audio,
    calibration: Calibration = Calibration(),
    background: Audio | None = None,
    background_segment: tuple[float, float] | None = None,
    config: SplConfig = SplConfig(),
) -> SplReport:
    """dB SPL of `recording`, with the background's mean-square pressure subtracted.

    The background is either a separate recording (`background`, same sample rate and
    calibration) or a segment (start, end) s of the recording itself, which is then left
    out of the overall level (the timeline still covers the whole recording).
    """
    weighting = check_weighting(config.weighting)
    fs = recording.sample_rate_hz
    warnings = _clipping_warnings(recording)
    if recording.is_silent():
        raise ValueError(f"recording {recording.source} is silent (all samples equal): nothing to measure")
    if calibration.sample_rate_hz is not None:
        _check_same_rate(recording, calibration.sample_rate_hz, "calibration tone")
    if background is not None and background_segment is not None:
        raise ValueError("give either a background recording or a background segment, not both")

    p = pressure(recording, calibration, weighting)
    measured = np.ones(p.size, dtype=bool)
    p_bg, bg_source = None, None
    if background_segment is not None:
        i0, i1 = _segment_indices(background_segment, recording)
        p_bg, measured[i0:i1] = p[i0:i1], False
        bg_source = f"segment {background_segment[0]:g}:{background_segment[1]:g} s of {recording.source}"
        if not measured.any():
            raise ValueError(f"background {bg_source} covers the whole recording: nothing left to measure")
    elif background is not None:
        _check_same_rate(recording, background.sample_rate_hz, f"background {background.source}")
        warnings += _clipping_warnings(background)
        p_bg, bg_source = pressure(background, calibration, weighting), background.source

    ms_raw = float(np.mean(p[measured] ** 2))
    if ms_raw == 0:
        raise ValueError(f"the measured part of recording {recording.source} is silent: nothing to measure")
    ms_bg = 0.0 if p_bg is None else float(np.mean(p_bg**2))
    spl_db_raw = level_db(ms_raw)
    background_db = level_db(ms_bg) if ms_bg > 0 else None
    if p_bg is not None and background_db is None:
        warnings.append(f"background {bg_source} is digitally silent: nothing subtracted")
    spl_db, message = None, None
    if ms_raw > ms_bg:
        spl_db = level_db(ms_raw - ms_bg)
        if background_db is not None and spl_db_raw - background_db < config.min_margin_db:
            warnings.append(
                f"recording is only {spl_db_raw - background_db:.1f} dB above its background: "
                "the background-subtracted level is uncertain"
            )
    else:
        message = (
            f"recording ({spl_db_raw:.1f} dB) is not louder than its background ({background_db:.1f} dB): "
            "no locomotion noise above the ambient to measure"
        )
    window_ms, centres = _window_mean_squares(p, fs, config.window_s, recording.source)
    return SplReport(
        source=recording.source,
        sample_rate_hz=fs,
        duration_s=recording.duration_s,
        weighting=weighting,
        calibration=calibration.description,
        calibration_gain_db=calibration.gain_db,
        background=bg_source,
        spl_db=spl_db,
        spl_db_raw=spl_db_raw,
        background_db=background_db,
        window_s=config.window_s,
        timeline=_timeline(centres, window_ms - ms_bg),
        timeline_raw=_timeline(centres, window_ms),
        clipped_fraction=recording.clipped_fraction,
        message=message,
        warnings=warnings,
    )


def _clipping_warnings(audio: Audio) -> list[str]:
    frac = audio.clipped_fraction
    if frac == 0:
        return []
    return [
        f"{audio.source}: {frac:.3%} of samples are at or near full scale (|x| >= {CLIP_LEVEL}): "
        "it is clipped and its level is underestimated"
    ]


def _check_same_rate(recording: Audio, other_rate_hz: float, what: str) -> None:
    if other_rate_hz != recording.sample_rate_hz:
        raise ValueError(
            f"{what} is sampled at {other_rate_hz:g} Hz but recording {recording.source} at "
            f"{recording.sample_rate_hz:g} Hz: record both with the same sample rate"
        )


def _segment_indices(segment: tuple[float, float], recording: Audio) -> tuple[int, int]:
    start, end = segment
    half_sample = 0.5 / recording.sample_rate_hz
    if not (0 <= start < end <= recording.duration_s + half_sample):
        raise ValueError(
            f"background segment {start:g}:{end:g} s is outside recording {recording.source} "
            f"(0 to {recording.duration_s:.3f} s)"
        )
    i0, i1 = round(start * recording.sample_rate_hz), round(end * recording.sample_rate_hz)
    if i1 <= i0:
        raise ValueError(f"background segment {start:g}:{end:g} s holds no sample")
    return i0, i1


def _window_mean_squares(p: np.ndarray, fs: float, window_s: float, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Mean-square pressure per full window and the window centre times, s."""
    n = max(1, round(window_s * fs))
    n_windows = p.size // n
    if n_windows == 0:
        raise ValueError(
            f"recording {source} lasts {p.size / fs:.3f} s, shorter than one timeline window ({window_s:g} s)"
        )
    ms = np.mean(p[: n_windows * n].reshape(n_windows, n) ** 2, axis=1)
    return ms, (np.arange(n_windows) + 0.5) * n / fs


def _timeline(centres: np.ndarray, mean_squares: np.ndarray) -> list[tuple[float, float | None]]:
    return [(float(t), level_db(float(ms)) if ms > 0 else None) for t, ms in zip(centres, mean_squares)]

