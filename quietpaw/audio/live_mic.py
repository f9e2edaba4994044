"""A live microphone on the robot's host as a level source for the noise governor (SPEC Sec. 5 audio;
paper Sec. IV-A: calibrated dB SPL with the background subtracted).

Samples arrive in blocks from an `AudioInput`: a sound card through `sounddevice` (the optional
`mic` extra, `pip install -e .[mic]`; the device chosen by name or index), or a WAV/FLAC file played
as if a microphone heard it in real time (`WavInput`, the virtual input of tests and dry runs).
Both push their blocks into the same queue, and `LiveMic` turns them into levels the way
`quietpaw audio` does a recording: pascals by a calibration (`Calibration`, from a reference tone
or a gain), A-weighting (the IEC 61672 filter of `quietpaw.audio.weighting`, run block by block
with its state carried over; its zeros at 0 Hz remove the recorder's DC offset), then a sliding
window's mean-square pressure with the background's subtracted before the log. The background is
measured when the microphone starts (`LiveMicConfig.background_s`), before the robot walks.
"""

from __future__ import annotations

import math
import os
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from quietpaw.audio.level_source import check_window
from quietpaw.audio.spl import CLIP_LEVEL, Calibration, level_db, load_audio
from quietpaw.audio.weighting import a_weighting_sos
from quietpaw.config import ConfigError
from quietpaw.validate import at_least, positive, require

Clock = Callable[[], float]  # seconds, monotonic
AUDIO_FILE_SUFFIXES = (".wav", ".flac")  # a --mic naming one of these is played as a virtual input


class AudioInput:
    """Blocks of one channel's samples (file units, full scale = 1) in the order they were heard."""

    def __init__(self, sample_rate_hz: float, source: str) -> None:
        self.sample_rate_hz, self.source = float(sample_rate_hz), source
        self._blocks: queue.SimpleQueue[np.ndarray] = queue.SimpleQueue()

    def push(self, block: np.ndarray) -> None:
        """Called with each new block (from the sound card's thread, or by a virtual input)."""
        self._blocks.put(np.array(block, dtype=np.float64).reshape(-1))

    def read(self) -> np.ndarray:
        """Every sample pushed since the last call."""
        self._poll()
        blocks = []
        while not self._blocks.empty():
            blocks.append(self._blocks.get_nowait())
        return np.concatenate(blocks) if blocks else np.zeros(0)

    def _poll(self) -> None:
        """Hook for inputs that produce their blocks when read."""

    def start(self) -> None:
        """Begin hearing."""

    def close(self) -> None:
        """Stop hearing and release the device."""


class SoundDeviceInput(AudioInput):
    """A sound card's input through `sounddevice` (PortAudio), `device` a name (or part of one) or an index."""

    def __init__(self, device: str | int, sample_rate_hz: float = 44100.0, channel: int = 0) -> None:
        try:
            import sounddevice
        except (ImportError, OSError) as exc:  # OSError: the PortAudio library is missing
            raise ConfigError(f"a live microphone needs the optional 'mic' extra (pip install -e .[mic]) and "
                              f"PortAudio: {exc}") from None
        try:
            info = sounddevice.query_devices(device, "input")
        except ValueError as exc:
            raise ConfigError(f"microphone {device!r}: {exc} (`python -m sounddevice` lists the devices)") from None
        if not 0 <= channel < info["max_input_channels"]:
            raise ConfigError(f"microphone {info['name']!r} has input channels 0..{info['max_input_channels'] - 1}, "
                              f"not {channel}")
        super().__init__(sample_rate_hz, f"microphone {info['name']!r}")
        self.channel, self.overflows = channel, 0
        try:
            self._stream = sounddevice.InputStream(device=device, channels=channel + 1, samplerate=sample_rate_hz,
                                                   dtype="float32", callback=self._callback)
        except sounddevice.PortAudioError as exc:
            raise ConfigError(f"{self.source} cannot record at {sample_rate_hz:g} Hz: {exc}") from None

    def _callback(self, indata, frames, time_info, status) -> None:
        if status.input_overflow:
            self.overflows += 1
        self.push(indata[:, self.channel])

    def start(self) -> None:
        self._stream.start()

    def close(self) -> None:
        if self._stream.active:
            self._stream.stop()
        self._stream.close()


class WavInput(AudioInput):
    """A recording heard in real time: by clock time t after `start`, its first t x rate samples have arrived,
    in blocks of `block_s` as a sound card delivers them."""

    def __init__(self, path: str | os.PathLike, channel: int | None = None, clock: Clock = time.monotonic,
                 block_s: float = 0.01) -> None:
        audio = load_audio(path, channel)
        super().__init__(audio.sample_rate_hz, f"virtual microphone {audio.source}")
        self._samples, self._clock = audio.samples, clock
        self._block = max(1, round(block_s * audio.sample_rate_hz))
        self._t0: float | None = None
        self._sent = 0

    @property
    def exhausted(self) -> bool:
        """True once every sample of the file has been heard."""
        return self._sent >= self._samples.size

    def start(self) -> None:
        self._t0, self._sent = self._clock(), 0

    def _poll(self) -> None:
        if self._t0 is None:
            return
        due = min(self._samples.size, int((self._clock() - self._t0) * self.sample_rate_hz))
        while due - self._sent >= self._block or (due == self._samples.size and self._sent < due):
            end = min(self._sent + self._block, due)
            self.push(self._samples[self._sent:end])
            self._sent = end


def open_input(spec: str, sample_rate_hz: float = 44100.0, channel: int | None = None,
               clock: Clock = time.monotonic) -> AudioInput:
    """`--mic SPEC`: a WAV/FLAC file (played as a virtual input, at its own rate), a device index, or a device
    name (recorded at `sample_rate_hz`)."""
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 2000):
        raise ConfigError(f"microphone sample rate {sample_rate_hz!r} Hz: expected more than 2000 Hz")
    if Path(spec).suffix.lower() in AUDIO_FILE_SUFFIXES:
        return WavInput(spec, channel, clock)
    device: str | int = int(spec) if spec.isdigit() else spec
    return SoundDeviceInput(device, sample_rate_hz, 0 if channel is None else channel)


BACKGROUND_MAX_S = 60.0  # longest background measurement at start (s)


@dataclass(frozen=True)
class LiveMicConfig:
    """How a live microphone becomes a footstep level."""

    window_s: float = 1.0  # sliding window of the level, s
    background_s: float = 3.0  # background (ambient) measured for this long at start, s
    warmup_s: float = 0.2  # audio dropped after start: the device's and the weighting filter's transients, s
    max_lag_s: float = 0.25  # newest audio older than this (a stalled input) gives no level, s
    start_timeout_s: float = 5.0  # the background must have arrived within background_s + warmup_s + this, s

    def __post_init__(self) -> None:
        check_window(self.window_s)
        for name in ("background_s", "max_lag_s", "start_timeout_s"):
            positive(f"LiveMicConfig.{name}", getattr(self, name), "a time > 0 s", unit="s")
        at_least("LiveMicConfig.warmup_s", self.warmup_s, 0.0, "a time >= 0 s", unit="s")
        # the robot waits, lying, while it is measured
        require(self.background_s <= BACKGROUND_MAX_S, "background", self.background_s,
                f"at most {BACKGROUND_MAX_S:g} s of background before the robot moves", unit="s")


class LiveMic:
    """A calibrated, A-weighted, background-subtracted sliding-window level of an `AudioInput`."""

    def __init__(self, source: AudioInput, calibration: Calibration, cfg: LiveMicConfig = LiveMicConfig(),
                 clock: Clock = time.monotonic) -> None:
        fs = source.sample_rate_hz
        if calibration.sample_rate_hz is not None and calibration.sample_rate_hz != fs:
            raise ConfigError(f"the calibration tone is sampled at {calibration.sample_rate_hz:g} Hz but "
                              f"{source.source} at {fs:g} Hz: record both at the same rate")
        self.source, self.calibration, self.cfg, self.window_s = source, calibration, cfg, cfg.window_s
        self._clock = clock
        self._sos = a_weighting_sos(fs)
        self._zi = np.zeros((self._sos.shape[0], 2))
        self._window = np.zeros(max(1, round(cfg.window_s * fs)))  # squared weighted pressure, a ring
        self._pos = self._filled = 0
        self._skip = round(cfg.warmup_s * fs)
        self._heard = 0  # samples since restart
        self._since = 0.0
        self.background_db: float | None = None
        self._background_ms = 0.0
        self.clipped = self.samples = 0  # counts over the whole run

    @property
    def clipped_fraction(self) -> float:
        return self.clipped / self.samples if self.samples else 0.0

    def start(self) -> float | None:
        """Start hearing, measure the background for `background_s` (blocking) and return its level, dB(A);
        None when it is digital silence."""
        cfg, fs = self.cfg, self.source.sample_rate_hz
        self.source.start()
        need = round(cfg.background_s * fs)
        deadline = self._clock() + cfg.warmup_s + cfg.background_s + cfg.start_timeout_s
        got, total = 0, 0.0
        while got < need:
            sq = self._weighted_squares()[: need - got]
            got, total = got + sq.size, total + float(sq.sum())
            if got < need:
                if self._clock() > deadline:
                    raise ConfigError(f"{self.source.source} delivered {got / fs:.2f} s of audio in "
                                      f"{cfg.warmup_s + cfg.background_s + cfg.start_timeout_s:g} s; expected "
                                      f"{cfg.background_s:g} s of background")
                time.sleep(0.005)
        self._background_ms = total / need
        self.background_db = level_db(self._background_ms) if self._background_ms > 0 else None
        self.restart(self._clock())
        return self.background_db

    def restart(self, t: float) -> None:
        self._weighted_squares()  # what arrived before t is dropped
        self._filled, self._heard, self._since = 0, 0, t

    def level_db(self, t: float) -> float | None:
        self._add(self._weighted_squares())
        fs = self.source.sample_rate_hz
        if self._filled < self._window.size or (t - self._since) - self._heard / fs > self.cfg.max_lag_s:
            return None
        footsteps = float(self._window.mean()) - self._background_ms
        return level_db(footsteps) if footsteps > 0 else -math.inf

    def close(self) -> None:
        self.source.close()

    def _weighted_squares(self) -> np.ndarray:
        """The squared A-weighted pressure (Pa^2) of every sample that arrived, the warm-up dropped."""
        x = self.source.read()
        if x.size == 0:
            return x
        self.samples += x.size
        self.clipped += int(np.count_nonzero(np.abs(x) >= CLIP_LEVEL))
        y, self._zi = signal.sosfilt(self._sos, self.calibration.gain * x, zi=self._zi)
        drop = min(self._skip, y.size)
        self._skip -= drop
        return np.square(y[drop:])

    def _add(self, sq: np.ndarray) -> None:
        n = self._window.size
        self._heard += sq.size
        if sq.size >= n:
            self._window[:], self._pos = sq[-n:], 0
        else:
            end = self._pos + sq.size
            first = min(end, n) - self._pos
            self._window[self._pos:self._pos + first] = sq[:first]
            self._window[: sq.size - first] = sq[first:]
            self._pos = end % n
        self._filled = min(n, self._filled + sq.size)
