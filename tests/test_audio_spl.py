"""dB SPL from recordings: calibration, background subtraction, timeline, weighting, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import soundfile

from quietpaw.audio.spl import (
    Audio,
    Calibration,
    SplConfig,
    level_db,
    load_audio,
    measure_spl,
    parse_segment,
)
from quietpaw.audio.weighting import apply_weighting

FS = 44100.0


def sine(freq_hz: float, rms: float, seconds: float = 1.0, fs: float = FS) -> np.ndarray:
    t = np.arange(round(seconds * fs)) / fs
    return math.sqrt(2) * rms * np.sin(2 * np.pi * freq_hz * t)


def noise(rms: float, seconds: float, seed: int, fs: float = FS) -> np.ndarray:
    return rms * np.random.default_rng(seed).standard_normal(round(seconds * fs))


def db_to_rms_pa(db: float) -> float:
    return 20e-6 * 10 ** (db / 20)


def test_one_pascal_rms_sine_reads_94_db_with_gain_calibration():
    # File samples have 0.1 RMS; +20 dB of gain makes them 1 Pa RMS.
    report = measure_spl(Audio(sine(1000, 0.1), FS, "tone"), Calibration.from_gain_db(20.0))
    assert report.spl_db == pytest.approx(94.0, abs=0.1)
    assert report.spl_db_raw == report.spl_db and report.background_db is None


def test_tone_calibration_scales_a_quieter_recording():
    cal = Calibration.from_tone(Audio(sine(1000, 0.3), FS, "cal.wav"), tone_db=94.0)
    assert cal.gain == pytest.approx(db_to_rms_pa(94.0) / 0.3, rel=1e-4)  # 94 dB is 1.0024 Pa RMS
    # Half the tone's amplitude is 6.02 dB below 94, whatever the frequency.
    report = measure_spl(Audio(sine(250, 0.15), FS, "walk.wav"), cal)
    assert report.spl_db == pytest.approx(94.0 - 20 * math.log10(2), abs=0.1)
    assert "reference tone cal.wav = 94 dB" in report.calibration


def test_uncalibrated_takes_samples_as_pascals_and_says_so():
    report = measure_spl(Audio(sine(1000, 0.02), FS, "x"))
    assert report.calibration == "uncalibrated (full scale = 1 Pa)"
    assert report.spl_db == pytest.approx(20 * math.log10(0.02 / 20e-6), abs=0.05)


def test_separate_background_recording_is_subtracted_energetically():
    fg, bg = db_to_rms_pa(70.0), db_to_rms_pa(66.0)
    recording = Audio(noise(fg, 2.0, seed=1) + noise(bg, 2.0, seed=2), FS, "walk")
    background = Audio(noise(bg, 2.0, seed=3), FS, "ambient")
    report = measure_spl(recording, background=background)
    assert report.background_db == pytest.approx(66.0, abs=0.1)
    assert report.spl_db_raw == pytest.approx(10 * math.log10(10**7 + 10**6.6), abs=0.15)
    assert report.spl_db == pytest.approx(70.0, abs=0.2)  # raw reads 71.5


def test_background_segment_is_subtracted_and_left_out_of_the_level():
    fg, bg = db_to_rms_pa(60.0), db_to_rms_pa(57.0)
    ambient = noise(bg, 3.0, seed=4)
    walking = np.concatenate([np.zeros(round(1.0 * FS)), noise(fg, 2.0, seed=5)])
    report = measure_spl(Audio(ambient + walking, FS, "rec"), background_segment=(0.0, 1.0))
    assert report.background_db == pytest.approx(57.0, abs=0.15)
    assert report.spl_db == pytest.approx(60.0, abs=0.3)
    assert report.background.startswith("segment 0:1 s")


def test_timeline_follows_the_level_over_time_and_subtracts_background():
    fg, bg = db_to_rms_pa(80.0), db_to_rms_pa(50.0)
    quiet_then_loud = noise(bg, 2.0, seed=6) + np.concatenate([np.zeros(round(FS)), noise(fg, 1.0, seed=7)])
    report = measure_spl(Audio(quiet_then_loud, FS, "rec"), background=Audio(noise(bg, 1.0, seed=8), FS, "bg"),
                         config=SplConfig(window_s=0.25))
    times = [t for t, _ in report.timeline]
    assert times == pytest.approx([0.125, 0.375, 0.625, 0.875, 1.125, 1.375, 1.625, 1.875])
    raw = [db for _, db in report.timeline_raw]
    assert raw[:4] == pytest.approx([50.0] * 4, abs=0.5) and raw[4:] == pytest.approx([80.0] * 4, abs=0.3)
    subtracted = [db for _, db in report.timeline[4:]]
    assert subtracted == pytest.approx([80.0] * 4, abs=0.3)


@pytest.mark.parametrize("freq_hz, expected_db", [(1000.0, 0.0), (100.0, -19.1), (31.5, -39.5)])
def test_a_weighting_gain_measured_on_a_sine(freq_hz, expected_db):
    x = sine(freq_hz, 1.0, seconds=2.0)
    y = apply_weighting(x, FS, "A")
    steady = slice(round(0.5 * FS), None)  # past the filter's start-up transient
    gain_db = 10 * math.log10(np.mean(y[steady] ** 2) / np.mean(x[steady] ** 2))
    assert gain_db == pytest.approx(expected_db, abs=0.3)


def test_a_weighting_is_used_by_the_level_and_z_is_flat():
    audio = Audio(sine(100, 0.1, seconds=2.0), FS, "hum")
    z = measure_spl(audio, config=SplConfig(weighting="Z"))
    a = measure_spl(audio, config=SplConfig(weighting="A"))
    assert z.spl_db == pytest.approx(level_db(0.01), abs=0.01)
    assert z.spl_db - a.spl_db == pytest.approx(19.1, abs=0.3)
    assert a.weighting == "A"


def test_recording_quieter_than_background_gives_no_level_and_a_message():
    rec = Audio(noise(db_to_rms_pa(60.0), 1.0, seed=9), FS, "rec")
    report = measure_spl(rec, background=Audio(noise(db_to_rms_pa(65.0), 1.0, seed=10), FS, "bg"))
    assert report.spl_db is None
    assert "not louder than its background" in report.message
    assert all(db is None for _, db in report.timeline)
    assert report.spl_db_raw == pytest.approx(60.0, abs=0.1)


def test_small_margin_over_background_warns():
    rec = Audio(noise(db_to_rms_pa(61.0), 1.0, seed=11), FS, "rec")
    report = measure_spl(rec, background=Audio(noise(db_to_rms_pa(60.0), 1.0, seed=12), FS, "bg"))
    assert report.spl_db is not None and any("uncertain" in w for w in report.warnings)


def test_clipping_is_detected_with_its_fraction():
    clipped = np.clip(sine(1000, 1.0), -1.0, 1.0)  # peak 1.41 cut at full scale
    report = measure_spl(Audio(clipped, FS, "hot.wav"))
    assert report.clipped_fraction == pytest.approx(0.5, abs=0.05)  # |sin| > 1/sqrt(2) half the time
    assert any("hot.wav" in w and "clipped" in w for w in report.warnings)
    assert measure_spl(Audio(sine(1000, 0.5), FS, "ok")).warnings == []


def test_bad_inputs_raise_clear_errors():
    audio = Audio(sine(1000, 0.1), FS, "rec")
    with pytest.raises(ValueError, match="silent"):
        measure_spl(Audio(np.zeros(1000), FS, "mute"))
    with pytest.raises(ValueError, match=r"segment 0.5:3 s is outside recording rec \(0 to 1.000 s\)"):
        measure_spl(audio, background_segment=(0.5, 3.0))
    with pytest.raises(ValueError, match="covers the whole recording"):
        measure_spl(audio, background_segment=(0.0, 1.0))
    with pytest.raises(ValueError, match="background bg is sampled at 48000 Hz but recording rec at 44100 Hz"):
        measure_spl(audio, background=Audio(sine(1000, 0.1, fs=48000), 48000, "bg"))
    tone_48k = Calibration.from_tone(Audio(sine(1000, 0.3, fs=48000), 48000, "tone"))
    with pytest.raises(ValueError, match="calibration tone is sampled at 48000 Hz"):
        measure_spl(audio, tone_48k)
    with pytest.raises(ValueError, match="clipped"):
        Calibration.from_tone(Audio(np.clip(sine(1000, 1.0), -1, 1), FS, "tone"))
    with pytest.raises(ValueError, match="shorter than one timeline window"):
        measure_spl(Audio(sine(1000, 0.1, seconds=0.05), FS, "blip"))
    with pytest.raises(ValueError, match="window_s"):
        SplConfig(window_s=0.0)
    with pytest.raises(ValueError, match="positive mean-square"):
        level_db(-1.0)
    for text in ("1", "a:b", "2:1"):
        with pytest.raises(ValueError, match="START:END"):
            parse_segment(text)
    assert parse_segment("0.5:2") == (0.5, 2.0)


def test_load_audio_reads_a_chosen_channel_and_rejects_bad_files(tmp_path):
    stereo = np.stack([sine(1000, 0.1), sine(1000, 0.4)], axis=1)
    soundfile.write(tmp_path / "st.flac", stereo, int(FS), subtype="PCM_24")
    right = load_audio(tmp_path / "st.flac", channel=1)
    assert right.sample_rate_hz == FS and np.sqrt(np.mean(right.samples**2)) == pytest.approx(0.4, rel=1e-3)
    with pytest.raises(ValueError, match="has 2 channels"):
        load_audio(tmp_path / "st.flac")
    with pytest.raises(ValueError, match="channel 2 is not in"):
        load_audio(tmp_path / "st.flac", channel=2)
    soundfile.write(tmp_path / "empty.wav", np.zeros(0), int(FS))
    with pytest.raises(ValueError, match="contains no samples"):
        load_audio(tmp_path / "empty.wav")
    (tmp_path / "junk.wav").write_bytes(b"not audio at all")
    with pytest.raises(ValueError, match="cannot read audio file"):
        load_audio(tmp_path / "junk.wav")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_audio(tmp_path / "missing.wav")
