"""The live-microphone level source against virtual inputs of known level: a WAV played in real time, and the
sound-card callback path fed the same blocks through a stand-in `sounddevice` (no audio hardware needed)."""

import math
import sys
import time
import types

import numpy as np
import pytest
import soundfile

from quietpaw.audio.live_mic import LiveMic, LiveMicConfig, SoundDeviceInput, WavInput, open_input
from quietpaw.audio.spl import P_REF_PA, Calibration, SplConfig, load_audio, measure_spl
from quietpaw.config import ConfigError

FS = 44100
GAIN_DB = 20.0  # pascals = samples * 10 (full scale = 10 Pa, 114 dB)
BACKGROUND_S, STEPS_DB = 1.0, 70.0  # ambient noise first, then a 1 kHz "footstep" tone at 70 dB SPL


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """1 s of white noise (the background), then 2.5 s of the same noise plus a 1 kHz tone at 70 dB SPL
    (A-weighting is 0 dB at 1 kHz), as a 24-bit WAV."""
    rng = np.random.default_rng(0)
    gain = 10 ** (GAIN_DB / 20)
    n = int(3.5 * FS)
    noise = rng.normal(0.0, 0.04 / gain, n)  # 0.04 Pa rms: 66 dB SPL unweighted, 4 dB under the tone
    tone = math.sqrt(2) * P_REF_PA * 10 ** (STEPS_DB / 20) / gain * np.sin(2 * np.pi * 1000 * np.arange(n) / FS)
    x = noise + np.where(np.arange(n) >= BACKGROUND_S * FS, tone, 0.0)
    path = tmp_path_factory.mktemp("mic") / "walk.wav"
    soundfile.write(path, x, FS, subtype="PCM_24")
    return path


@pytest.mark.slow
def test_wav_played_in_real_time_through_the_live_path_reads_the_known_level(recording):
    cfg = LiveMicConfig(window_s=0.5, background_s=0.6, warmup_s=0.2)
    mic = LiveMic(WavInput(recording), Calibration.from_gain_db(GAIN_DB), cfg)
    background = mic.start()  # blocks for the warm-up and the background: 0.8 s of the file
    offline = measure_spl(load_audio(recording), Calibration.from_gain_db(GAIN_DB), background_segment=(0.2, 0.8),
                          config=SplConfig(weighting="A"))
    assert background == pytest.approx(offline.background_db, abs=0.1)  # the file pipeline of `quietpaw audio`
    started = time.monotonic()
    assert mic.level_db(started) is None  # no whole window since start
    readings = []
    while time.monotonic() - started < 1.6:  # until 2.4 s into the file, in 20 ms ticks
        time.sleep(0.02)
        readings.append((0.8 + time.monotonic() - started, mic.level_db(time.monotonic())))
    steady = [db for t, db in readings if t > BACKGROUND_S + cfg.window_s + 0.05 and db is not None]
    assert len(steady) > 10 and np.allclose(steady, STEPS_DB, atol=0.2)  # the tone alone, background removed
    mic.restart(time.monotonic())
    assert mic.level_db(time.monotonic()) is None
    assert mic.clipped_fraction == 0.0
    time.sleep(1.5)  # the file is over: the newest audio grows old
    assert mic.level_db(time.monotonic()) is None
    mic.close()


def test_an_input_that_delivers_nothing_is_refused_at_start(recording):
    frozen = WavInput(recording, clock=lambda: 0.0)  # its clock never moves: no audio ever arrives
    mic = LiveMic(frozen, Calibration(), LiveMicConfig(background_s=0.5, warmup_s=0.0, start_timeout_s=0.05))
    with pytest.raises(ConfigError, match=r"delivered 0.00 s of audio in 0.55 s; expected 0.5 s of background"):
        mic.start()


def test_calibration_and_input_are_checked(recording, tmp_path):
    tone = Calibration(1.0, "tone", 48000.0)
    with pytest.raises(ConfigError, match="48000 Hz but virtual microphone walk.wav at 44100 Hz"):
        LiveMic(WavInput(recording), tone)
    with pytest.raises(ConfigError, match="expected more than 2000 Hz"):
        open_input(str(recording), float("nan"))
    with pytest.raises(FileNotFoundError):
        open_input(str(tmp_path / "missing.wav"))


def test_without_sounddevice_a_device_is_refused_in_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", None)  # as if the 'mic' extra were not installed
    with pytest.raises(ConfigError, match=r"optional 'mic' extra \(pip install -e \.\[mic\]\)"):
        open_input("USB microphone")


def _fake_sounddevice(devices):
    """A stand-in for the sounddevice module: query_devices by name or index, an InputStream that keeps its
    callback for the test to drive."""
    sd = types.ModuleType("sounddevice")
    sd.PortAudioError = RuntimeError
    sd.streams = []

    def query_devices(device, kind):
        for i, d in enumerate(devices):
            if device == i or (isinstance(device, str) and device in d["name"]):
                return d
        raise ValueError(f"No input device matching {device!r}")

    class InputStream:
        def __init__(self, device, channels, samplerate, dtype, callback):
            self.channels, self.callback, self.started = channels, callback, False
            sd.streams.append(self)

        def start(self):
            self.started = True

        @property
        def active(self):
            return self.started

        def stop(self):
            self.started = False

        def close(self):
            pass

    sd.query_devices, sd.InputStream = query_devices, InputStream
    return sd


def test_the_device_callback_path_reads_the_same_level(monkeypatch, recording):
    sd = _fake_sounddevice([{"name": "HDA Intel PCH: ALC", "max_input_channels": 2}])
    monkeypatch.setitem(sys.modules, "sounddevice", sd)
    with pytest.raises(ConfigError, match="microphone 'Zoom'.*No input device"):
        open_input("Zoom")
    with pytest.raises(ConfigError, match="input channels 0..1, not 2"):
        SoundDeviceInput("HDA", channel=2)
    source = open_input("0", channel=1)
    assert isinstance(source, SoundDeviceInput) and sd.streams[-1].channels == 2
    samples = load_audio(recording).samples
    stereo = np.column_stack([np.zeros_like(samples), samples]).astype(np.float32)  # the mic on channel 1
    fed = [0]

    def clock():  # the sound card delivers 10 ms blocks as time passes
        return fed[0] / FS

    def advance(seconds):
        end = fed[0] + int(seconds * FS)
        while fed[0] < end:
            block = stereo[fed[0]:fed[0] + 441]
            sd.streams[-1].callback(block, len(block), None, types.SimpleNamespace(input_overflow=False))
            fed[0] += len(block)

    cfg = LiveMicConfig(window_s=0.5, background_s=0.6, warmup_s=0.2)
    mic = LiveMic(source, Calibration.from_gain_db(GAIN_DB), cfg, clock=clock)
    advance(0.8)  # the warm-up and the background, there when start() reads
    mic.start()
    assert sd.streams[-1].started
    advance(BACKGROUND_S + cfg.window_s + 0.2 - 0.8)
    assert mic.level_db(clock()) == pytest.approx(STEPS_DB, abs=0.2)
    mic.close()
    assert not sd.streams[-1].started
